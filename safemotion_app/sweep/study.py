"""Study files: schema (version 1), validation and expansion into points.

A study is a base scenario and the parameters to vary over it. :func:`load_study` reads and
validates the file (nothing is written): the schema (pydantic, every mapping
``extra="forbid"``), then against the base scenario: every path resolves in it, every axis
value set into it gives a mapping the scenario schema knows (a misspelt field is a study error,
not a failed point), the metric and plot names. Problems are one
:class:`~safemotion.exceptions.ScenarioError` with one line each, as for scenarios::

    <file>: <field.path>: <what is wrong> (expected <what was expected>)

Reference
---------
``name`` *(required)*
    ``[a-z0-9_]+``, at most 64 characters; names the output folder ``results/<name>/``.
``description``
    Free text.
``base`` *(required)*
    A scenario YAML file, relative to the study file.
``overrides``
    Mapping of path -> value set into the base before any axis (e.g. a curve replaced by an
    equivalent one whose parameter an axis varies).
``axes`` (a grid; or ``random``, exactly one of the two)
    List of ``{path, name, values | linspace, relative}``: ``path`` is a dotted path into
    the scenario's YAML mapping, or a list of paths that all get the same value; integer
    components index lists (``pois.0.faces.0.curve``), other components are mapping keys as
    written (``task.waypoints.2.position.0``: waypoint ``2``, x); ``*`` matches every key or
    item (``task.waypoints.*.position.2``). ``values``: a list of values (numbers, lists,
    strings, mappings); ``linspace: {start, stop, num}``: ``num`` evenly spaced numbers.
    ``relative: true``: the values are added to the base's numbers at every path (a rigid
    shift of several waypoints). ``name``: the column name (default: the first path). The
    points are every combination of the axes' values (the first axis varies slowest).
``random``
    ``{samples, seed, ranges, relative}``: ``samples`` points with each path of ``ranges``
    (``path: [low, high]``) drawn uniformly from ``numpy.random.default_rng(seed)``.
``methods`` *(required)*
    Subset of :data:`~safemotion_app.sweep.tasks.METHODS`; one task per point and method.
``metrics``
    Dotted names into a record's metrics (the checker's
    :meth:`~safemotion.metric_types.Metrics.to_json` and the method's extras, e.g.
    ``rcm_max_lateral_error_m``, ``pois.gripper_tip.min_reflected_mass_kg``, ``m_min_kg``)
    shown as table columns; default: every scalar one. Records always hold all of them.
``plot``
    What the figures show (default ``[cycle_time_s]``): a metric name (one figure per method)
    or a ratio of two methods' values, ``cycle_time_s[ocp] / cycle_time_s[toppra]``.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictBool, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from safemotion.exceptions import ScenarioError
from safemotion.scenario import Number, ScenarioSpec
from safemotion_app.sweep.tasks import EXTRA_KEYS, METHODS, checker_keys

__all__ = ["Point", "Study", "StudySpec", "expand", "load_study", "scenario_digest"]

#: The study schema version this loader reads.
STUDY_VERSION = 1
#: Most points a study may expand to.
MAX_POINTS = 100_000
RATIO = re.compile(r"^\s*([\w.]+)\[([\w+]+)\]\s*/\s*([\w.]+)\[([\w+]+)\]\s*$")


class StudyFileError(ScenarioError):
    """A study file is invalid (one line per problem; the command line exits 2)."""


def _line(source: str, path: str, what: str, expected: str) -> str:
    return f"{source}: {path}: {what} (expected {expected})"


def _loc(loc: Sequence[Any]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int) and not isinstance(part, bool):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out or "(top level)"


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Linspace(_Model):
    """``num`` evenly spaced numbers from ``start`` to ``stop`` (both included)."""

    start: Number
    stop: Number
    num: Annotated[int, Field(ge=1, le=MAX_POINTS)]


Paths = Annotated[str, Field(min_length=1)] | Annotated[list[str], Field(min_length=1)]


class Axis(_Model):
    """One grid axis: the paths it sets and its values."""

    path: Paths
    name: Annotated[str, Field(min_length=1)] | None = None
    values: Annotated[list[Any], Field(min_length=1)] | None = None
    linspace: Linspace | None = None
    relative: StrictBool = False

    @model_validator(mode="after")
    def _one_source(self) -> Axis:
        if (self.values is None) == (self.linspace is None):
            raise _fail(
                "both or neither of values, linspace given", "exactly one of values, linspace"
            )
        if self.relative and not all(_is_number(v) for v in self.grid()):
            raise _fail("relative: true with values that are not all numbers", "numbers to add")
        return self

    @property
    def paths(self) -> list[str]:
        return [self.path] if isinstance(self.path, str) else list(self.path)

    @property
    def label(self) -> str:
        return self.name or self.paths[0]

    def grid(self) -> list[Any]:
        """The axis' values (linspace rounded to 12 significant digits)."""
        if self.values is not None:
            return list(self.values)
        assert self.linspace is not None
        lin = self.linspace
        return [float(f"{x:.12g}") for x in np.linspace(lin.start, lin.stop, lin.num)]


class RandomSpec(_Model):
    """``samples`` points, each path of ``ranges`` uniform in ``[low, high]``."""

    samples: Annotated[int, Field(ge=1, le=MAX_POINTS)]
    seed: Annotated[int, Field(ge=0)] = 0
    ranges: Annotated[
        dict[str, Annotated[list[Number], Field(min_length=2, max_length=2)]], Field(min_length=1)
    ]
    relative: StrictBool = False

    @model_validator(mode="after")
    def _ordered(self) -> RandomSpec:
        for path, (lo, hi) in self.ranges.items():
            if not lo <= hi:
                raise _fail(f"ranges.{path}: low {lo:g} above high {hi:g}", "[low, high]")
        return self


class StudySpec(_Model):
    """The whole study file (schema pass)."""

    version: Literal[1] = 1
    name: Annotated[str, Field(pattern=r"^[a-z0-9_]+$", max_length=64)]
    description: str = ""
    base: Annotated[str, Field(min_length=1)]
    overrides: dict[str, Any] = Field(default_factory=dict)
    axes: Annotated[list[Axis], Field(min_length=1)] | None = None
    random: RandomSpec | None = None
    methods: Annotated[list[Literal[METHODS]], Field(min_length=1)]  # type: ignore[valid-type]
    metrics: Annotated[list[Annotated[str, Field(min_length=1)]], Field(min_length=1)] | None = None
    plot: Annotated[list[Annotated[str, Field(min_length=1)]], Field(min_length=1)] = Field(
        default_factory=lambda: ["cycle_time_s"]
    )

    @model_validator(mode="after")
    def _grid_or_random(self) -> StudySpec:
        if (self.axes is None) == (self.random is None):
            raise _fail(
                "both or neither of axes, random given",
                "exactly one of axes (a grid), random (samples)",
            )
        if len(set(self.methods)) != len(self.methods):
            raise _fail("methods: a method is listed twice", "each method once")
        return self


@dataclass(frozen=True)
class Point:
    """One point of a study.

    Attributes:
        index: Position in the expansion (0-based).
        params: The axis values by column name.
        data: The substituted scenario mapping (None when the substitution failed).
        error: Why the substitution failed (then ``data`` is None).
        digest: sha256 of the canonical JSON of ``data`` (:func:`scenario_digest`).
    """

    index: int
    params: dict[str, Any]
    data: dict[str, Any] | None
    error: str | None
    digest: str


@dataclass(frozen=True)
class Study:
    """A validated study: its file, spec and base scenario mapping (overrides applied)."""

    path: Path
    spec: StudySpec
    base_path: Path
    base: dict[str, Any]

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def columns(self) -> list[str]:
        """The parameter columns, in axis order."""
        if self.spec.axes is not None:
            return [a.label for a in self.spec.axes]
        assert self.spec.random is not None
        return list(self.spec.random.ranges)

    def size(self) -> int:
        """Number of points."""
        if self.spec.axes is not None:
            return math.prod(len(a.grid()) for a in self.spec.axes)
        assert self.spec.random is not None
        return self.spec.random.samples


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


# ------------------------------------------------------------------------------- paths
class PathError(ValueError):
    """A dotted path does not resolve in a mapping."""


def resolve(data: Any, path: str) -> list[list[str | int]]:
    """The concrete component lists ``path`` stands for in ``data`` (``*`` expanded); a
    missing mapping key is allowed (it is created when set) but a missing list item, a path
    through a number or a ``*`` that matches nothing is a :class:`PathError`."""
    parts = path.split(".")
    if any(p == "" for p in parts):
        raise PathError(f"{path!r} has an empty component")
    out: list[list[str | int]] = []

    def walk(node: Any, i: int, prefix: list[str | int]) -> None:
        if i == len(parts):
            out.append(prefix)
            return
        part = parts[i]
        where = ".".join(str(p) for p in prefix) or "(top level)"
        if isinstance(node, list):
            if part == "*":
                if not node:
                    raise PathError(f"'*' at {where} matches nothing (an empty list)")
                for k, child in enumerate(node):
                    walk(child, i + 1, [*prefix, k])
                return
            if not part.isdigit() or int(part) >= len(node):
                raise PathError(f"{where} is a list of {len(node)}: {part!r} is not an index")
            walk(node[int(part)], i + 1, [*prefix, int(part)])
        elif isinstance(node, Mapping):
            if part == "*":
                if not node:
                    raise PathError(f"'*' at {where} matches nothing (an empty mapping)")
                for key, child in node.items():
                    walk(child, i + 1, [*prefix, str(key)])
                return
            walk(node.get(part, {}), i + 1, [*prefix, part])
        elif node is None and part != "*":
            walk({}, i + 1, [*prefix, part])
        else:
            raise PathError(f"{where} is {type(node).__name__} {node!r}, not a mapping or list")

    walk(data, 0, [])
    return out


def _get(data: Any, parts: Sequence[str | int]) -> Any:
    node = data
    for p in parts:
        if isinstance(node, list):
            node = node[int(p)]
        elif isinstance(node, Mapping) and p in node:
            node = node[p]
        else:
            return None
    return node


def _set(data: Any, parts: Sequence[str | int], value: Any) -> None:
    node = data
    for p in parts[:-1]:
        if isinstance(node, list):
            node = node[int(p)]
        else:
            if not isinstance(node.get(p), (Mapping, list)):
                node[p] = {}
            node = node[p]
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def substitute(data: dict[str, Any], path: str, value: Any, relative: bool = False) -> None:
    """Set ``value`` (added to the number there with ``relative``) at every match of
    ``path`` in ``data``, in place. Raises :class:`PathError`."""
    for parts in resolve(data, path):
        new = copy.deepcopy(value)
        if relative:
            old = _get(data, parts)
            if not _is_number(old):
                where = ".".join(map(str, parts))
                raise PathError(f"relative: {where} is {old!r}, not a number to add to")
            new = float(f"{old + value:.12g}")
        _set(data, parts, new)


def scenario_digest(data: Mapping[str, Any]) -> str:
    """sha256 of the canonical JSON of a scenario mapping (sorted keys, no spaces): the
    substituted scenario's identity, as a file's sha256 is a scenario file's."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


# ---------------------------------------------------------------------------- loading
def _read_yaml(path: Path, source: str) -> Any:
    """A YAML file read the way scenario files are (names as written, ``1e-3`` a number,
    duplicate keys and size limits reported): the scenario loader's own parser."""
    from safemotion.scenario import parse_yaml  # the kernel's reader: one YAML dialect

    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise StudyFileError(
            [_line(source, "(file)", "no such file", "an existing file")]
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyFileError(
            [_line(source, "(file)", f"cannot read: {exc}", "a UTF-8 YAML file")]
        ) from None
    data, problems = parse_yaml(text, source)
    if problems:
        raise StudyFileError(problems)
    return data


_TAG = re.compile(r"^(str|int|float|bool|list|dict|constrained-\w+|[\w-]+\[.*\])$")


def _fail(what: str, expected: str) -> PydanticCustomError:
    """A validator error with our own "what" and "expected" texts."""
    return PydanticCustomError("study", "{what}", {"what": what, "expected": expected})


def _shown(x: Any) -> str:
    text = repr(x)
    return text if len(text) <= 60 else text[:57] + "..."


def _schema_problems(exc: ValidationError, source: str) -> list[str]:
    """One problem line per pydantic error (union alternatives reported once)."""
    out: dict[str, str] = {}
    for err in exc.errors(include_url=False):
        loc = [p for p in err["loc"] if not (isinstance(p, str) and _TAG.match(p))]
        where, kind, ctx = _loc(loc), err["type"], err.get("ctx") or {}
        if where in out:
            continue
        if kind == "study":
            what, expected = str(ctx["what"]), str(ctx["expected"])
        elif kind == "extra_forbidden":
            model = _model_at(loc[:-1])
            valid = ", ".join(model.model_fields) if model else "the documented keys"
            what, expected = f"unknown key {loc[-1]!r}", f"one of {valid}"
        elif kind == "missing":
            what, expected = "missing required field", "a value for this required field"
        elif kind == "literal_error" and loc and loc[0] == "methods":
            what = f"unknown method {err.get('input')!r}"
            expected = f"one of {', '.join(METHODS)}"
        elif loc and loc[-1] == "path" or (len(loc) > 1 and loc[-2] == "path"):
            what, expected = f"got {_shown(err.get('input'))}", "a dotted path or a list of them"
        else:
            msg = str(err.get("msg", kind))
            what, expected = f"got {_shown(err.get('input'))}", msg[0].lower() + msg[1:]
        out[where] = _line(source, where, what, expected)
    return list(out.values())


def _model_at(loc: Sequence[Any]) -> type[BaseModel] | None:
    model: type[BaseModel] | None = StudySpec
    for part in loc:
        if isinstance(part, int) or model is None:
            continue
        field = model.model_fields.get(str(part))
        if field is None:
            return None
        text = str(field.annotation)
        model = next((m for m in (Axis, Linspace, RandomSpec) if m.__name__ in text), None)
    return model


def load_study(path: str | Path) -> Study:
    """Read and validate a study file and its base scenario. Writes nothing.

    Raises:
        StudyFileError: One line per problem (``<file>: <field.path>: ... (expected ...)``).
    """
    from safemotion.scenario import load_scenario_dict, with_absolute_paths

    path = Path(path)
    source = str(path)
    raw = _read_yaml(path, source)
    if not isinstance(raw, Mapping):
        raise StudyFileError(
            [_line(source, "(top level)", "not a mapping", "a mapping of study fields")]
        )
    try:
        spec = StudySpec.model_validate(dict(raw))
    except ValidationError as exc:
        raise StudyFileError(_schema_problems(exc, source)) from None
    problems: list[str] = []
    base_path = (path.parent / spec.base).resolve()
    base = _read_yaml(base_path, str(base_path))
    if not isinstance(base, dict):
        raise StudyFileError(
            [_line(source, "base", f"{spec.base} is not a mapping", "a scenario file")]
        )
    base = with_absolute_paths(base, base_path.parent)  # a URDF next to the base scenario
    for key, value in spec.overrides.items():
        try:
            substitute(base, key, value)
        except PathError as exc:
            problems.append(
                _line(source, f"overrides.{key}", str(exc), "a path into the base scenario")
            )
    if not problems:
        try:
            load_scenario_dict(
                base, f"{spec.base} (overrides applied)" if spec.overrides else spec.base
            )
        except ScenarioError as exc:
            where = "overrides" if spec.overrides else "base"
            problems += [_line(source, where, p, "a valid base scenario") for p in exc.problems[:5]]
    if not problems:
        problems += _check_paths(spec, base, source)
    problems += _check_names(spec, source)
    if problems:
        raise StudyFileError(problems)
    study = Study(path=path, spec=spec, base_path=base_path, base=base)
    if study.size() > MAX_POINTS:
        raise StudyFileError(
            [_line(source, "axes", f"{study.size()} points", f"at most {MAX_POINTS}")]
        )
    return study


def _unknown_fields(data: dict[str, Any], parts: Sequence[str | int]) -> str | None:
    """Why the scenario schema refuses a key along ``parts`` of ``data``, if it does."""
    try:
        ScenarioSpec.model_validate(data)
    except ValidationError as exc:
        for err in exc.errors(include_url=False):
            loc = [p for p in err["loc"] if not (isinstance(p, str) and _TAG.match(p))]
            if err["type"] == "extra_forbidden" and [str(p) for p in loc] == [
                str(p) for p in parts[: len(loc)]
            ]:
                return f"{'.'.join(map(str, loc))} is not a scenario field"
    return None


_FIELD_EXPECTED = (
    "a path to a scenario field; a path adds only fields the base leaves at their default, "
    "new waypoints, curves or parameters go in overrides"
)


def _created(base: dict[str, Any], parts: Sequence[str | int]) -> str | None:
    """Why ``parts`` may not create the key it misses in ``base``, if it misses one: only a
    scenario field the base leaves at its default may be added (not a new waypoint, curve or
    parameter: add those with ``overrides``, which are validated with the base)."""
    from safemotion.scenario import spec_at  # the scenario schema's own walker

    node: Any = base
    for k, part in enumerate(parts):
        if isinstance(node, list):
            node = node[int(part)]
            continue
        if isinstance(node, Mapping) and part in node:
            node = node[part]
            continue
        model = spec_at(list(parts[:k]))
        if model is None or part not in model.model_fields:
            where = ".".join(map(str, parts[: k + 1]))
            return f"{where} is not in the base scenario"
        return None
    return None


def _check_paths(spec: StudySpec, base: dict[str, Any], source: str) -> list[str]:
    """Every axis (range) path resolves in the base and names scenario fields."""
    out: list[str] = []
    entries: list[tuple[str, str, Any, bool]] = []
    if spec.axes is not None:
        for i, axis in enumerate(spec.axes):
            for j, p in enumerate(axis.paths):
                where = f"axes[{i}].path" + (f"[{j}]" if not isinstance(axis.path, str) else "")
                entries.append((where, p, axis.grid()[0], axis.relative))
        labels = [a.label for a in spec.axes]
        for label in {x for x in labels if labels.count(x) > 1}:
            out.append(_line(source, "axes", f"two axes named {label!r}", "unique axis names"))
    else:
        assert spec.random is not None
        for p, (lo, _) in spec.random.ranges.items():
            entries.append(
                (f"random.ranges.{p}", p, 0.0 if spec.random.relative else lo, spec.random.relative)
            )
    for where, p, value, relative in entries:
        trial = copy.deepcopy(base)
        try:
            matches = resolve(trial, p)
            substitute(trial, p, value, relative)
        except PathError as exc:
            out.append(_line(source, where, f"{p!r}: {exc}", "a path into the base scenario"))
            continue
        for parts in matches:
            why = _created(base, parts) or _unknown_fields(trial, parts)
            if why:
                out.append(_line(source, where, f"{p!r}: {why}", _FIELD_EXPECTED))
                break
    return out


def _check_names(spec: StudySpec, source: str) -> list[str]:
    known = checker_keys() | EXTRA_KEYS
    out = []
    for i, m in enumerate(spec.metrics or []):
        if m.split(".")[0] not in known:
            out.append(
                _line(
                    source,
                    f"metrics[{i}]",
                    f"unknown metric {m!r}",
                    f"a name starting with one of {', '.join(sorted(known))}",
                )
            )
    for i, p in enumerate(spec.plot):
        match = RATIO.match(p)
        names = [p] if match is None else [match.group(1), match.group(3)]
        methods = [] if match is None else [match.group(2), match.group(4)]
        for name in names:
            if name.split(".")[0] not in known:
                out.append(
                    _line(
                        source,
                        f"plot[{i}]",
                        f"unknown metric {name!r}",
                        "a metric name or metric[method] / metric[method]",
                    )
                )
        for m in methods:
            if m not in spec.methods:
                out.append(
                    _line(
                        source,
                        f"plot[{i}]",
                        f"method {m!r} is not in methods",
                        f"one of {', '.join(spec.methods)}",
                    )
                )
    return out


# -------------------------------------------------------------------------- expansion
def expand(study: Study) -> list[Point]:
    """Every point of the study, in order (grid: the first axis varies slowest)."""
    spec = study.spec
    combos: list[list[tuple[str, list[str], Any, bool]]] = []
    if spec.axes is not None:
        for values in itertools.product(*(a.grid() for a in spec.axes)):
            combos.append(
                [(a.label, a.paths, v, a.relative) for a, v in zip(spec.axes, values, strict=True)]
            )
    else:
        r = spec.random
        assert r is not None
        rng = np.random.default_rng(r.seed)
        for _ in range(r.samples):
            combos.append(
                [
                    (p, [p], float(f"{rng.uniform(lo, hi):.12g}"), r.relative)
                    for p, (lo, hi) in r.ranges.items()
                ]
            )
    points = []
    for index, combo in enumerate(combos):
        data = copy.deepcopy(study.base)
        error = None
        try:
            for _, paths, value, relative in combo:
                for p in paths:
                    substitute(data, p, value, relative)
        except PathError as exc:
            error = str(exc)
        params = {label: value for label, _, value, _ in combo}
        digest = (
            scenario_digest(data) if error is None else scenario_digest({"error": error, **params})
        )
        points.append(Point(index, params, None if error else data, error, digest))
    return points
