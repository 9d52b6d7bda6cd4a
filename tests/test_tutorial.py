"""The tutorial's commands run as written: every ``bash`` block of ``docs/tutorial.md`` (and
the README's first-scenario block, the same steps), in order, in an empty folder, through
the command line's ``main``. A block whose first line is a ``# long`` comment (the OCP, the
whole comparison) is left to ``make results``; every other command must exit 0."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from safemotion_app import docsite
from safemotion_app.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "tutorial.md"
BLOCK = re.compile(r"^```bash\n(.*?)^```", re.M | re.S)


def commands(markdown: str) -> list[list[str]]:
    """The ``safemotion`` commands of the page's ``bash`` blocks, without ``# long`` blocks
    and comments, each as its argument list after ``safemotion``."""
    out = []
    for block in BLOCK.findall(markdown):
        lines = block.strip().splitlines()
        if lines and lines[0].lstrip().startswith("# long"):
            continue
        for line in lines:
            words = shlex.split(line, comments=True)
            if words:
                assert words[0] == "safemotion", line
                out.append(words[1:])
    return out


def _readme_block() -> list[list[str]]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Your first scenario", 1)[1]
    return commands(section.split("\n## ", 1)[0])


def test_the_readme_starts_as_the_tutorial_does() -> None:
    """The README's first scenario is the tutorial's: the same first three commands."""
    readme = _readme_block()
    assert readme[:3] == commands(TUTORIAL.read_text())[:3]
    assert readme[0][:2] == ["init", "demo_arm"]


def test_the_tutorial_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if "init" not in {name for name, _, _ in docsite._subcommands(build_parser())}:
        pytest.skip("`safemotion init` is not in this build (the tutorial starts from it)")
    monkeypatch.chdir(tmp_path)
    steps = commands(TUTORIAL.read_text())
    assert steps[0][:1] == ["init"] and len(steps) >= 5
    for argv in steps:
        assert main(argv) == 0, argv
    assert (tmp_path / "demo_arm.yaml").is_file()
    assert (tmp_path / "results" / "demo_arm" / "plan_toppra.npz").is_file()
    assert (tmp_path / "plan_toppra.csv").is_file()
    assert (tmp_path / "demo_arm_view.html").is_file()
