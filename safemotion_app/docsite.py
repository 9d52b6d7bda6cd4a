"""The documentation site's generated pages, and the mkdocs hook that adds them at build time.

``mkdocs.yml`` names this file in ``hooks``; :func:`on_files` adds, without writing anything in
``docs/``:

* ``reference/cli.md``: every command and option, read from the argparse parsers
  (:func:`safemotion_app.cli.build_parser`), so a new command or option appears by itself;
* ``reference/scenario.md``: every field of the scenario schema with its type, default, range,
  unit, description and an example, read from the pydantic models
  (:class:`safemotion.scenario.ScenarioSpec`) and :mod:`safemotion.scenario.fields`;
* ``results.md``: the results tables of ``results/*/metrics.json``
  (:mod:`safemotion_app.readme`'s tables) and the claims table;
* ``benchmarks.md``: the JSON of ``bench/out/*.json`` (``make bench``), or that there is none;
* ``api/*.md``: one page per package with every module of it (mkdocstrings renders their
  docstrings), so a new module appears by itself;
* ``architecture.md`` and ``changelog.md``: ``CONTRIBUTING.md`` and ``CHANGELOG.md``;
* the studies' figures from ``results/<study>/``, so the studies page can show them.

Each page is also a plain function returning Markdown (tests call them).
"""

from __future__ import annotations

import argparse
import inspect
import json
import logging
import re
import typing
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]


GENERATED_NOTE = (
    "<!-- generated at build time by safemotion_app/docsite.py: edit the source, not this -->\n"
)


# --------------------------------------------------------------------------- CLI reference
def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, Any]]:
    """(name, help, sub-parser) of every sub-command, in the order they were added."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            return [(name, helps.get(name, ""), p) for name, p in action.choices.items()]
    return []


def _option_row(action: argparse.Action) -> str:
    if action.option_strings:
        names = ", ".join(f"`{o}`" for o in action.option_strings)
        if action.nargs != 0:
            metavar = action.metavar or (
                "{" + ",".join(map(str, action.choices)) + "}"
                if action.choices
                else action.dest.upper()
            )
            names += f" `{metavar}`"
    else:
        names = f"`{action.metavar or action.dest}`"
    helptext = (action.help or "").replace("|", "\\|").replace("\n", " ")
    if helptext == argparse.SUPPRESS:
        return ""
    helptext = helptext.replace("%(default)s", str(action.default)).replace("%%", "%")
    extras = []
    if action.choices and action.option_strings == [] and action.nargs != 0:
        extras.append("one of " + ", ".join(f"`{c}`" for c in action.choices))
    shows_default = action.default not in (None, False, argparse.SUPPRESS)
    if action.option_strings and action.nargs != 0 and shows_default:
        extras.append(f"default `{action.default}`")
    if isinstance(action, argparse._AppendAction):
        extras.append("repeatable")
    if action.required and action.option_strings:
        extras.append("required")
    cell = "; ".join(x for x in [helptext, *extras] if x)
    return f"| {names} | {cell} |"


def cli_reference() -> str:
    """Every command of ``safemotion`` with its usage and its options (Markdown)."""
    from safemotion_app.cli import build_parser

    parser = build_parser()
    parser.prog = "safemotion"
    out = [
        "# Command-line reference",
        "",
        GENERATED_NOTE,
        "Generated from the command line's own parsers: what `safemotion COMMAND --help` says. "
        "Exit codes and outputs, the same for every command: "
        "[Outputs and exit codes](outputs.md).",
        "",
        "| command | what it does |",
        "| --- | --- |",
    ]
    subs = _subcommands(parser)
    for name, helptext, _ in subs:
        out.append(f"| [`{name}`](#{name}) | {helptext.replace('|', chr(92) + '|')} |")
    for name, helptext, sub in subs:
        sub.prog = f"safemotion {name}"
        usage = " ".join(sub.format_usage().split())
        usage = usage.removeprefix("usage: ")
        out += ["", f"## {name}", "", helptext[:1].upper() + helptext[1:] + ".", ""]
        if sub.description and sub.description != helptext:
            out += [sub.description, ""]
        out += ["```", usage, "```", ""]
        rows = [
            r
            for a in sub._actions
            if not isinstance(a, argparse._HelpAction) and (r := _option_row(a))
        ]
        if rows:
            out += ["| argument | meaning |", "| --- | --- |", *rows]
        if sub.epilog:
            out += ["", sub.epilog]
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------- scenario reference
def _models(tp: Any) -> list[type]:
    """The pydantic models inside a type annotation (through Optional, list, dict)."""
    from pydantic import BaseModel

    found: list[type] = []
    for arg in typing.get_args(tp):
        found += _models(arg)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        found.append(tp)
    return found


def _metadata(tp: Any) -> list[Any]:
    """Every Annotated metadata item inside ``tp``, outermost first."""
    found: list[Any] = list(getattr(tp, "__metadata__", ()))
    for arg in typing.get_args(tp):
        found += _metadata(arg)
    return found


def _range_of(items: list[Any]) -> tuple[str, str]:
    """(range, unit) of a field from its validators: the schema's ``_range`` bounds, or
    pydantic's ``ge`` / ``gt`` / ``le`` / ``lt``."""
    from pydantic import AfterValidator

    for m in items:
        if isinstance(m, AfterValidator):
            try:
                expected = inspect.getclosurevars(m.func).nonlocals.get("expected")
            except TypeError:
                continue
            if isinstance(expected, str):
                hit = re.search(r" in ([\[(][^\]]*\])\s*(.*)$", expected)
                if hit:
                    return hit.group(1), hit.group(2)
    lo = hi = ""
    for m in items:
        for attr, left in (("ge", "["), ("gt", "(")):
            if getattr(m, attr, None) is not None:
                lo = f"{left}{getattr(m, attr):g}"
        for attr, right in (("le", "]"), ("lt", ")")):
            if getattr(m, attr, None) is not None:
                hi = f"{getattr(m, attr):g}{right}"
    if lo or hi:
        return f"{lo or '(-inf'}, {hi or 'inf)'}", ""
    return "", ""


def _type_text(tp: Any) -> str:
    """A short reader's name of a field's type."""
    origin = typing.get_origin(tp)
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    if origin is typing.Annotated:
        return _type_text(args[0])
    if origin is typing.Literal:
        return " \\| ".join(f"`{a}`" for a in typing.get_args(tp))
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        inner = [_type_text(a) for a in args]
        text = " \\| ".join(inner)
        if type(None) in typing.get_args(tp) and not text.endswith(" or null"):
            text += " or null"
        return text
    if origin is list:
        return f"list of {_type_text(args[0])}" if args else "list"
    if origin is dict:
        if len(args) == 2 and args[1] is not Any:
            return f"mapping of name -> {_type_text(args[1])}"
        return "mapping"
    if tp is bool:
        return "boolean"
    if tp is float:
        return "number"
    if tp is int:
        return "integer"
    if tp is str:
        return "text"
    name = getattr(tp, "__name__", str(tp))
    return "block" if name.endswith("Spec") or name == "DepthRange" else name


def schema_fields() -> list[dict[str, Any]]:
    """Every field of the scenario schema, depth first: path, type, required, default, range,
    unit (from the schema's validators)."""
    from pydantic_core import PydanticUndefined

    from safemotion.scenario import ScenarioSpec

    rows: list[dict[str, Any]] = []

    def walk(model: Any, prefix: str) -> None:
        for name, f in model.model_fields.items():
            path = prefix + name
            items = list(f.metadata) + _metadata(f.annotation)
            rng, unit = _range_of(items)
            if f.is_required():
                default = None
            elif f.default is not PydanticUndefined:
                default = f.default
            elif f.default_factory is not None:
                value = f.default_factory()  # type: ignore[call-arg]
                default = value.model_dump() if hasattr(value, "model_dump") else value
            else:
                default = None
            rows.append(
                {
                    "path": path,
                    "type": _type_text(f.annotation),
                    "required": f.is_required(),
                    "default": default,
                    "range": rng,
                    "unit": unit,
                }
            )
            for sub in _models(f.annotation):
                walk(sub, path + ".")

    walk(ScenarioSpec, "")
    return rows


def _examples(root: Path = ROOT) -> dict[str, Any]:
    """The first value of every field path in the shipped scenarios and examples."""
    found: dict[str, Any] = {}
    files = sorted((root / "scenarios").glob("*.yaml")) + sorted(
        (root / "docs" / "examples").glob("*.yaml")
    )

    def walk(value: Any, path: str, keyed: bool) -> None:
        if path:
            found.setdefault(path, value)
        if isinstance(value, dict):
            for k, v in value.items():
                if keyed:  # a value of a name -> value mapping: no key in the field path
                    walk(v, path, keyed=False)
                    continue
                sub = f"{path}.{k}" if path else str(k)
                walk(v, sub, keyed=sub in ("task.waypoints",))
        elif isinstance(value, list):
            for v in value:
                if isinstance(v, dict):
                    walk(v, path, keyed=False)

    for f in files:
        walk(yaml.safe_load(f.read_text()), "", keyed=False)
    return found


def _yaml_inline(value: Any) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, width=10_000, sort_keys=False).strip()
    return text.removesuffix("...").strip()


def scenario_reference() -> str:
    """The scenario file's reference: one table per block, every field of the schema."""
    from safemotion.scenario import SCHEMA_VERSION
    from safemotion.scenario.fields import FIELDS, GROUPS

    fields = schema_fields()
    _FIELDS_CACHE[:] = fields
    examples = _examples()
    out = [
        "# Scenario reference",
        "",
        GENERATED_NOTE,
        f"Schema version {SCHEMA_VERSION}, generated from the schema "
        "(`safemotion.scenario.ScenarioSpec`: type, default, range) and the field "
        "descriptions (`safemotion.scenario.fields`). SI units and radians throughout, world z "
        "up. Examples are taken from the shipped scenarios where one sets the field.",
        "",
        "How a file is read: [Scenario files](scenarios.md). Two fields a new scenario most "
        "often gets wrong: `robot.q_home` is the **seed of every inverse kinematics** (it picks "
        "the posture of every waypoint), and `task.nominal_speed` **drives the local scheme "
        "and the nominal path, not the planners**.",
    ]
    for prefix, title, intro in GROUPS:
        rows = [
            f
            for f in fields
            if (f["path"].split(".")[0] == prefix and "." in f["path"])
            or (prefix == "" and "." not in f["path"])
        ]
        out += ["", f"## {title}", "", intro]
        if not rows:
            continue
        out += ["", "| field | type | default | range | unit | meaning | example |"]
        out += ["| --- | --- | --- | --- | --- | --- | --- |"]
        for f in rows:
            doc = FIELDS.get(f["path"])
            text = doc.text if doc else "**(undocumented: add it to safemotion.scenario.fields)**"
            unit = f["unit"] or (doc.unit if doc else "")
            block = _models_at(f["path"])
            if f["required"]:
                default = "**required**"
            elif f["default"] is None:
                default = "none"
            elif isinstance(f["default"], dict) and f["default"]:
                default = "see below" if block else f"`{_yaml_inline(f['default'])}`"
            else:
                default = f"`{_yaml_inline(f['default'])}`"
            if doc and doc.example is not None:
                example = doc.example
            elif block:
                example = ""
            elif f["path"] in examples:
                example = _yaml_inline(examples[f["path"]])
            elif f["default"] is not None:
                example = _yaml_inline(f["default"])
            else:
                example = ""
            if len(example) > 60:
                example = example[:57] + "..."
            cells = [
                f"`{f['path']}`",
                f["type"],
                default,
                f["range"] or "–",
                unit or "–",
                text,
                f"`{example}`" if example else "–",
            ]
            out.append("| " + " | ".join(c.replace("\n", " ") for c in cells) + " |")
    out += [
        "",
        "## Limits of the file",
        "",
        "Every number must be finite (no `.nan`, `.inf`); `true`/`false` and quoted strings are "
        "not numbers; exponent notation without a dot (`1e-3`) is read as a number. A key "
        "given twice in one mapping is a problem. Positions are within ±100 m, `rpy` angles "
        "within ±2π, components of directions and quaternions within ±1000. The file is at "
        "most 1 MiB, 32 levels deep and 100,000 nodes once every alias is expanded.",
    ]
    return "\n".join(out) + "\n"


def _models_at(path: str) -> bool:
    """Whether the field at ``path`` is a block with fields of its own."""
    return any(f["path"].startswith(path + ".") for f in _FIELDS_CACHE or schema_fields())


_FIELDS_CACHE: list[dict[str, Any]] = []


def undocumented_fields() -> tuple[list[str], list[str]]:
    """(schema fields without a description, descriptions naming no schema field)."""
    from safemotion.scenario.fields import FIELDS

    paths = [f["path"] for f in schema_fields()]
    return [p for p in paths if p not in FIELDS], [p for p in FIELDS if p not in paths]


# ------------------------------------------------------------------------ results, bench
def results_page(root: Path = ROOT) -> str:
    """The committed results' tables (from ``results/*/metrics.json``) and the claims."""
    from safemotion_app import readme

    out = [
        "# Results",
        "",
        GENERATED_NOTE,
        "Generated from the committed `results/<scenario>/metrics.json` (`make results` "
        "writes them, with `report.md`, `metrics.csv` and the figures, for every shipped "
        "scenario). Every number is the independent checker's, with joint friction and rotor "
        "inertia in the simulated robot. What the numbers mean: [Results explained]"
        "(results-explained.md).",
        "",
    ]
    try:
        results = readme.load_results(root)
    except FileNotFoundError as e:
        return "\n".join([*out, f"No committed results: {e.filename} is missing.", ""])
    out += [
        "## Cycle times",
        "",
        "Cycle time per controller, with unsafe samples, samples over a joint limit and the "
        "largest lateral RCM error where there are any:",
        "",
        readme.results_table(results),
        "## The planner",
        "",
        "Plans as planned, before tracking; *tracked / plan* is the tracked cycle against the "
        "plan it tracked; *over limits* counts samples over a position, velocity, acceleration "
        "or torque limit:",
        "",
        readme.planner_table(results),
    ]
    for name, d in results.items():
        meta = [f"scenario hash `{str(d.get('scenario_hash', ''))[:12]}`"]
        for key in ("generated", "created", "timestamp"):
            if d.get(key):
                meta.append(f"written {d[key]}")
                break
        out += [f"* `{name}`: `results/{name}/report.md`; " + ", ".join(meta)]
    claims = root / "results" / "claims" / "claims.json"
    if claims.is_file():
        recs = json.loads(claims.read_text())["claims"]
        out += [
            "",
            "## The papers' claims",
            "",
            "`make claims` (`safemotion reproduce`): each claim of the two papers checked with "
            "the library (`results/claims/claims.md` has the numbers and reasons).",
            "",
            "| claim | paper | section | verdict |",
            "| --- | --- | --- | --- |",
        ]
        for r in recs:
            out.append(
                f"| {r['id']} | {r['paper'].split(' ')[0]} | {r['section']} | **{r['verdict']}** |"
            )
    return "\n".join(out) + "\n"


#: At most this many plain values per benchmark on the page (the JSON has them all).
MAX_BENCH_VALUES = 300

#: Keys whose value names a list item better than its index.
_ITEM_NAMES = ("name", "scenario", "label", "robot", "method", "section")


def _item_label(item: Any, i: int) -> str:
    if isinstance(item, dict):
        named = [str(item[k]) for k in _ITEM_NAMES if isinstance(item.get(k), str | int)]
        if named:
            return "[" + ", ".join(named[:2]) + "]"
    return f"[{i}]"


def _bench_rows(value: Any, path: str, rows: list[list[str]], scalars: list[str]) -> None:
    """Timing records (``median_us``...) as table rows, other values as ``path | value``;
    list items by their name where they have one, else by index."""
    if isinstance(value, list):
        if all(isinstance(v, float | int) and not isinstance(v, bool) for v in value):
            shown = ", ".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in value[:8])
            if len(value) > 8:
                shown += f", ... ({len(value)} values)"
            if len(scalars) < MAX_BENCH_VALUES:
                scalars.append(f"| `{path}` | [{shown}] |")
            return
        for i, item in enumerate(value):
            _bench_rows(item, path + _item_label(item, i), rows, scalars)
    elif isinstance(value, dict) and "median_us" in value:
        rows.append(
            [
                path,
                f"{value['median_us']:.1f}",
                f"{value.get('p95_us', float('nan')):.1f}",
                f"{value.get('p99_us', float('nan')):.1f}",
                str(value.get("repeats", "")),
            ]
        )
    elif isinstance(value, dict):
        for k, v in value.items():
            _bench_rows(v, f"{path}.{k}" if path else str(k), rows, scalars)
    elif isinstance(value, float | int | str | bool) and len(scalars) < MAX_BENCH_VALUES:
        shown = f"{value:.6g}" if isinstance(value, float) else str(value)
        scalars.append(f"| `{path}` | {shown.replace('|', chr(92) + '|')} |")


def benchmarks_page(root: Path = ROOT) -> str:
    """The benchmark results of ``bench/out/*.json`` (``make bench``), one section each."""
    out = [
        "# Benchmark results",
        "",
        GENERATED_NOTE,
        "Generated from `bench/out/*.json`, which `make bench` writes on the machine that "
        "builds this site (not committed: timings belong to a machine). What each benchmark "
        "measures: [Benchmarks](benchmarks-explained.md).",
        "",
    ]
    files = sorted((root / "bench" / "out").glob("*.json"))
    if not files:
        out.append(
            "**No benchmark results on this machine**: `bench/out/` is empty. Run `make bench` "
            "(or one `bench/bench_*.py`) and build the site again."
        )
        return "\n".join(out) + "\n"
    for f in files:
        try:
            data = json.loads(f.read_text())
        except json.JSONDecodeError as e:
            out += [f"## {f.stem}", "", f"`{f.name}` is not JSON: {e}", ""]
            continue
        machine = data.get("machine", {})
        out += [
            f"## {data.get('benchmark', f.stem)}",
            "",
            f"`bench/out/{f.name}`; "
            + ", ".join(f"{k} {v}" for k, v in machine.items() if v not in (None, "")),
            "",
        ]
        rows: list[list[str]] = []
        scalars: list[str] = []
        _bench_rows(data.get("results", data), "", rows, scalars)
        if rows:
            out += ["| timed | median [µs] | p95 [µs] | p99 [µs] | repeats |"]
            out += ["| --- | --- | --- | --- | --- |"]
            out += ["| " + " | ".join(r) + " |" for r in rows]
            out.append("")
        if scalars:
            out += ["| value | |", "| --- | --- |", *scalars, ""]
    return "\n".join(out) + "\n"


def _file_page(name: str, title: str) -> Any:
    """A page made of a file at the checkout's top (``CONTRIBUTING.md``, ``CHANGELOG.md``)."""

    def page() -> str:
        path = ROOT / name
        if not path.is_file():
            return f"# {title}\n\n`{name}` is not in this checkout.\n"
        return path.read_text()

    page.__doc__ = f"``{name}`` as a page."
    return page


#: The API pages: (page, package, title, introduction).
API_PAGES: tuple[tuple[str, str, str, str], ...] = (
    (
        "api/kernel.md",
        "safemotion",
        "Kernel API",
        "The kernel: robots and their three backends, reflected mass, self-motion, safety "
        "curves and POIs, RCM kinematics, the scenario schema, the artifacts and the checker.",
    ),
    (
        "api/planner.md",
        "planner",
        "Planner API",
        "The offline planner: the OCP, its constraint groups, the toppra baseline, the lower "
        "bound and the starts. `planner.api` is the one entry point the application uses.",
    ),
    (
        "api/qpctrl.md",
        "qpctrl",
        "Controllers API",
        "The online side: the QP whole-body controller, paper 1's local scheme, paper 2's RCM "
        "controllers and the MuJoCo simulation, each scheme with one `run(scenario, ...)`.",
    ),
    (
        "api/app.md",
        "safemotion_app",
        "Application API",
        "The application layer: the command line, the comparison and the studies, which "
        "compute, and the output wing `safemotion_app.report` (reports, figures, the 3D "
        "view), which renders what their runs carry.",
    ),
)


def package_modules(package: str) -> list[str]:
    """Every module of ``package`` (sub-packages included, depth first, private ones left
    out), found on disk without importing any."""
    root = ROOT / package
    found = []
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if any(p.startswith("_") for p in parts):
            continue
        found.append(".".join(parts))
    return sorted(found, key=lambda m: (m.split("."), m))


def api_page(package: str, title: str, intro: str) -> str:
    """One package's API reference: every module's docstring and public members."""
    out = [f"# {title} (`{package}`)", "", GENERATED_NOTE, intro + " Generated from the "
           "docstrings; every module of the package, found on disk.", ""]  # fmt: skip
    for module in package_modules(package):
        out += [f"::: {module}", ""]
    return "\n".join(out)


PAGE_FUNCTIONS = {
    "reference/cli.md": cli_reference,
    "reference/scenario.md": scenario_reference,
    "results.md": results_page,
    "benchmarks.md": benchmarks_page,
    "architecture.md": _file_page("CONTRIBUTING.md", "Architecture"),
    "changelog.md": _file_page("CHANGELOG.md", "Changelog"),
}
for _page, _package, _title, _intro in API_PAGES:
    PAGE_FUNCTIONS[_page] = lambda p=_package, t=_title, i=_intro: api_page(p, t, i)

#: Studies whose figures the studies page shows (``results/<study>/fig_*.png``).
STUDY_FIGURES = (
    "null_space_pays",
    "null_space_pays_panda",
    "curve_sensitivity",
    "trocar_placement",
)


# ------------------------------------------------------------------------------ the hook
class _UnitsAreNotReferences(logging.Filter):
    """The docstrings give shapes and units in brackets (``v [(3,)] [m/s]``), which Markdown
    reads as a reference link with the label ``m/s``; mkdocs-autorefs then warns that it found
    no Python object ``m/s``. A label without a dot is such a unit or shape, never a
    cross-reference (those name a dotted Python path), so only its warning is dropped: an
    unresolved ``[safemotion.x.Y][]`` still fails the strict build."""

    _MESSAGE = re.compile(r"Could not find cross-reference target '([^']*)'")

    def filter(self, record: logging.LogRecord) -> bool:
        hit = self._MESSAGE.search(record.getMessage())
        return not (hit and "." not in hit.group(1))


def on_startup(command: str, dirty: bool) -> None:
    """mkdocs hook: install the filter of unit labels on autorefs' logger."""
    for name in (
        "mkdocs.plugins.mkdocs_autorefs._internal.plugin",
        "mkdocs.plugins.mkdocs_autorefs._internal.references",
        "mkdocs.plugins.mkdocs_autorefs",
    ):
        logger = logging.getLogger(name)
        if not any(isinstance(f, _UnitsAreNotReferences) for f in logger.filters):
            logger.addFilter(_UnitsAreNotReferences())


def on_files(files: Any, config: Any) -> Any:
    """mkdocs hook: add the generated pages and the studies' figures to the site."""
    from mkdocs.structure.files import File

    for uri, make in PAGE_FUNCTIONS.items():
        files.append(File.generated(config, uri, content=make()))
    for study in STUDY_FIGURES:
        for png in sorted((ROOT / "results" / study).glob("fig_*.png")):
            uri = f"studies/{study}/{png.name}"
            files.append(File.generated(config, uri, abs_src_path=str(png)))
    return files
