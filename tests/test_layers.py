"""The layers only point down: application -> planner | qpctrl -> kernel.

Walks every module's AST (imports inside functions and ``TYPE_CHECKING`` blocks included) and
fails on an upward or sideways import, naming the file and line.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
KERNEL, PLANNER, QPCTRL, APP = "safemotion", "planner", "qpctrl", "safemotion_app"
# What each layer may import among the project's own packages.
ALLOWED: dict[str, set[str]] = {
    KERNEL: {KERNEL},
    PLANNER: {KERNEL, PLANNER},
    QPCTRL: {KERNEL, QPCTRL},
    APP: {KERNEL, PLANNER, QPCTRL, APP},
}


def imported_packages(path: Path) -> list[tuple[int, str]]:
    """(line, top-level package) of every absolute import in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module.split(".")[0]))
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant | ast.JoinedStr)
        ):
            arg = node.args[0]
            text = arg.value if isinstance(arg, ast.Constant) else ast.unparse(arg).strip("f'\"")
            found.append((node.lineno, str(text).split(".")[0]))
    return found


def violations(package: str) -> list[str]:
    bad = []
    for path in sorted((ROOT / package).rglob("*.py")):
        for line, top in imported_packages(path):
            if top in ALLOWED and top not in ALLOWED[package]:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {top}")
    return bad


@pytest.mark.parametrize("package", list(ALLOWED))
def test_imports_only_point_down(package: str) -> None:
    assert (ROOT / package / "__init__.py").exists()
    assert violations(package) == []


def test_the_walker_sees_lazy_imports(tmp_path: Path) -> None:
    mod = tmp_path / "m.py"
    mod.write_text(
        "def f():\n    from planner.api import make_plan\n"
        "def g():\n    import qpctrl.wbc\n"
        "def h():\n    importlib.import_module('safemotion_app.cli')\n"
    )
    assert [top for _, top in imported_packages(mod)] == [PLANNER, QPCTRL, APP]
