"""The layers only point down: application -> planner | qpctrl -> kernel, and the
application's files import each other without a circle.

Walks every module's AST (imports inside functions and ``TYPE_CHECKING`` blocks included) and
fails on an upward or sideways import, naming the file and line, or on a circle of imports
between files of the application, naming them.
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


def module_imports(package: str) -> dict[str, set[str]]:
    """Each module of ``package`` (dotted name) -> the modules of ``package`` it imports."""
    modules = {
        ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__"): p
        for p in (ROOT / package).rglob("*.py")
    }

    def owner(name: str) -> str | None:  # the module that defines ``name``
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        targets: set[str | None] = set()
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                targets |= {owner(a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                targets |= {owner(f"{node.module}.{a.name}") for a in node.names}
        graph[name] = {m for m in targets if m is not None and m != name}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles of ``graph``: its strongly connected parts of two or more modules."""
    reach = {m: _reachable(graph, m) for m in graph}
    found: list[list[str]] = []
    for m in sorted(graph):
        part = sorted(n for n in reach[m] if m in reach[n])
        if len(part) > 1 and part not in found:
            found.append(part)
    return found


def _reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    """``start`` and every module it imports, directly or not."""
    seen, todo = {start}, [start]
    while todo:
        for m in graph[todo.pop()] - seen:
            seen.add(m)
            todo.append(m)
    return seen


def test_no_import_circle_in_the_application() -> None:
    assert circles(module_imports(APP)) == []


def test_the_circle_finder_finds_a_circle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert circles(graph) == [["a", "b", "c"]]


def test_the_walker_sees_lazy_imports(tmp_path: Path) -> None:
    mod = tmp_path / "m.py"
    mod.write_text(
        "def f():\n    from planner.api import make_plan\n"
        "def g():\n    import qpctrl.wbc\n"
        "def h():\n    importlib.import_module('safemotion_app.cli')\n"
    )
    assert [top for _, top in imported_packages(mod)] == [PLANNER, QPCTRL, APP]
