"""The wheel works outside the checkout: built from a copy of the sources, installed into a
fresh virtual environment in a temporary folder, its ``safemotion`` script runs ``check`` on
shipped scenarios from another directory (its package data, the robot parameter files,
included).

Nothing is downloaded when the venv has the dev extra: the wheel is built without build
isolation by the venv's own setuptools, installed with ``--no-deps --no-index``, and the new
venv reaches this venv's dependencies through a ``.pth`` file (``venv
--system-site-packages`` would give it the base interpreter's packages, not this venv's).
Only with an older setuptools is the wheel built in an isolated environment, which needs the
package registry; the test is skipped when that registry cannot be reached.
"""

from __future__ import annotations

import os
import re
import shutil
import site
import subprocess
import sys
import sysconfig
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("safemotion", "safemotion_app", "planner", "qpctrl")
#: The build backend's minimum (pyproject.toml's build-system.requires).
SETUPTOOLS_MIN = 77
#: pip's words when it cannot reach an index (the offline case, skipped).
OFFLINE = re.compile(
    r"Could not find a version that satisfies|Failed to establish a new connection|"
    r"Temporary failure in name resolution|Network is unreachable|No matching distribution",
)


def _pip(*args: str, python: str = sys.executable) -> subprocess.CompletedProcess[str]:
    cmd = [python, "-m", "pip", "--disable-pip-version-check", "--no-input", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180)


def _build_wheel(tmp: Path) -> Path:
    """The wheel of a clean copy of the sources (no ``build/`` of the checkout can leak in)."""
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    wheels = tmp / "wheels"
    major = int(metadata.version("setuptools").split(".")[0])
    offline = ["--no-build-isolation"] if major >= SETUPTOOLS_MIN else []
    build = _pip("wheel", str(src), "-w", str(wheels), "--no-deps", *offline)
    if build.returncode != 0 and not offline and OFFLINE.search(build.stdout + build.stderr):
        pytest.skip(f"no setuptools>={SETUPTOOLS_MIN} here and the package registry is unreachable")
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    (wheel,) = wheels.glob("safemotion-*.whl")
    return wheel


def _site_packages(venv: Path) -> Path:
    rel = Path(sysconfig.get_path("purelib")).relative_to(sysconfig.get_path("data"))
    return venv / rel


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A new venv in a temporary folder with the wheel installed, this venv's packages behind."""
    tmp = tmp_path_factory.mktemp("wheel")
    wheel = _build_wheel(tmp)
    env_dir = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    python = env_dir / "bin" / "python"
    parents = [p for p in site.getsitepackages() if Path(p).is_dir()]
    # appended after the new venv's own site-packages (which holds the wheel), with their
    # .pth files processed (pinocchio's cmeel prefix is one); a checkout's editable install
    # among them comes later on sys.path than the wheel
    lines = [f"import site; site.addsitedir({p!r})" for p in parents]
    (_site_packages(env_dir) / "_dependencies_of_the_test_venv.pth").write_text(
        "\n".join(lines) + "\n"
    )
    install = _pip("--python", str(python), "install", "--no-deps", "--no-index", str(wheel))
    assert install.returncode == 0, install.stdout[-3000:] + install.stderr[-3000:]
    return env_dir


def _run(cwd: Path, *cmd: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


def test_the_wheel_imports_from_its_own_venv(venv: Path, tmp_path: Path) -> None:
    code = (
        "import importlib.metadata as m, safemotion, safemotion_app, planner, qpctrl; "
        "print(m.version('safemotion')); "
        "[print(p.__file__) for p in (safemotion, safemotion_app, planner, qpctrl)]"
    )
    run = _run(tmp_path, str(venv / "bin" / "python"), "-c", code)
    assert run.returncode == 0, run.stderr[-3000:]
    version, *files = run.stdout.split()
    assert version == _pyproject_version()  # this checkout's metadata, not an older install
    site_dir = _site_packages(venv)
    for line in files:
        assert Path(line).is_relative_to(site_dir), line
    assert (site_dir / "safemotion" / "data" / "iiwa14.yaml").is_file()
    assert (site_dir / "safemotion" / "py.typed").is_file()


def _pyproject_version() -> str:
    hit = re.search(r'^version = "([^"]+)"', (ROOT / "pyproject.toml").read_text(), re.M)
    assert hit
    return hit.group(1)


@pytest.mark.parametrize("name", ["pick_place_iiwa", "rcm_ur5"])
def test_safemotion_check_runs_from_the_wheel(venv: Path, tmp_path: Path, name: str) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shutil.copy2(ROOT / "scenarios" / f"{name}.yaml", elsewhere / f"{name}.yaml")
    script = venv / "bin" / "safemotion"
    assert script.is_file(), "the wheel installs no safemotion script"
    run = _run(elsewhere, str(script), "check", f"{name}.yaml")
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.startswith(f"OK {name}.yaml"), run.stdout
    run = _run(elsewhere, str(script), "check", f"{name}.yaml", "--json")
    assert run.returncode == 0, run.stderr[-3000:]
    assert '"ok": true' in run.stdout
