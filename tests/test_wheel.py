"""The wheel works outside the checkout: built offline from a copy of the sources, installed
into a folder of its own, it runs ``safemotion check`` on shipped scenarios from another
directory (its package data, the robot parameter files, included), with only the venv's
dependencies besides."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("safemotion", "safemotion_app", "planner", "qpctrl")


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel built from a clean copy of the sources (so that no ``build/`` of the checkout
    can leak into it) and installed with ``pip install --target``."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    wheels = tmp / "wheels"
    build = subprocess.run(
        [*pip, "wheel", str(src), "-w", str(wheels), "--no-deps", "--no-build-isolation"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    (wheel,) = wheels.glob("safemotion-*.whl")
    target = tmp / "target"
    install = subprocess.run(
        [*pip, "install", "--no-deps", "--no-index", "--target", str(target), str(wheel)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert install.returncode == 0, install.stderr[-3000:]
    return target


def _run(target: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(target)  # ahead of the venv's editable install of a checkout
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )


def test_the_wheel_imports_from_its_own_folder(installed: Path, tmp_path: Path) -> None:
    run = _run(installed, tmp_path, "-c", "import safemotion, safemotion_app; "
               "print(safemotion.__file__); print(safemotion_app.__file__)")  # fmt: skip
    assert run.returncode == 0, run.stderr
    for line in run.stdout.split():
        assert Path(line).is_relative_to(installed), line
    assert (installed / "safemotion" / "data" / "iiwa14.yaml").is_file()
    assert (installed / "safemotion" / "py.typed").is_file()


@pytest.mark.parametrize("name", ["pick_place_iiwa", "rcm_ur5"])
def test_safemotion_check_runs_from_the_wheel(installed: Path, tmp_path: Path, name: str) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shutil.copy2(ROOT / "scenarios" / f"{name}.yaml", elsewhere / f"{name}.yaml")
    run = _run(installed, elsewhere, "-m", "safemotion_app.cli", "check", f"{name}.yaml")
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.startswith(f"OK {name}.yaml"), run.stdout
    script = installed / "bin" / "safemotion"
    assert script.is_file(), "the wheel installs no safemotion script"
    run = _run(installed, elsewhere, str(script), "check", f"{name}.yaml", "--json")
    assert run.returncode == 0, run.stderr[-3000:]
    assert '"ok": true' in run.stdout
