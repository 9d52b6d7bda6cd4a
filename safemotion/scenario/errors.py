"""Problem lines: ``<file>: <field.path>: <what is wrong> (expected <what was expected>)``,
and the rendering of pydantic's errors as such lines."""

from __future__ import annotations

import difflib
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Annotated, Any

from pydantic import BaseModel, ValidationError

from safemotion.scenario.schema import ScenarioSpec, shown


def problem_line(source: str, path: str, what: str, expected: str) -> str:
    """``<source>: <path>: <what> (expected <expected>)``: one problem of a file."""
    return f"{source}: {path}: {what} (expected {expected})"


def _path(loc: Sequence[Any]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int) and not isinstance(part, bool):
            out += f"[{part}]"
        elif part == "[key]":
            continue
        else:
            out += f".{part}" if out else str(part)
    return out or "(top level)"


def _unwrap(tp: Any) -> Any:
    """Strip Annotated and Optional from a type annotation."""
    while True:
        origin = typing.get_origin(tp)
        if origin is Annotated:
            tp = typing.get_args(tp)[0]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(args) != 1:
                return tp
            tp = args[0]
        else:
            return tp


def spec_at(loc: Sequence[Any]) -> type[BaseModel] | None:
    """The spec class a field path leads into (``["task", "waypoints", "a"]`` ->
    ``WaypointSpec``; list indices and mapping keys step into the item type), or None where
    the path leaves the schema or ends at a plain field."""
    tp: Any = ScenarioSpec
    for part in loc:
        tp = _unwrap(tp)
        origin = typing.get_origin(tp)
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            if part not in tp.model_fields:
                return None
            tp = tp.model_fields[part].annotation
        elif origin is list:
            tp = typing.get_args(tp)[0]
        elif origin is dict:
            tp = typing.get_args(tp)[1]
        else:
            return None
    tp = _unwrap(tp)
    return tp if isinstance(tp, type) and issubclass(tp, BaseModel) else None


def _field_type(loc: Sequence[Any]) -> Any:
    """The (unwrapped) annotation of the field at ``loc``, if it is a model field."""
    if not loc:
        return None
    model = spec_at(loc[:-1])
    if model is None or loc[-1] not in model.model_fields:
        return None
    return _unwrap(model.model_fields[loc[-1]].annotation)


def _bound(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


_TYPE_EXPECTED = {
    "float_type": "a number",
    "float_parsing": "a number",
    "int_type": "an integer",
    "int_parsing": "an integer",
    "int_from_float": "an integer",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
    "string_type": "a string",
    "list_type": "a list",
    "tuple_type": "a list",
    "dict_type": "a mapping (key: value)",
    "model_type": "a mapping (key: value)",
    "model_attributes_type": "a mapping (key: value)",
    "finite_number": "a finite number",
    "string_too_short": "a non-empty string",
}


def _describe(err: Mapping[str, Any]) -> tuple[str, str]:
    """(what is wrong, what was expected) for one pydantic error."""
    kind = err["type"]
    ctx = err.get("ctx") or {}
    loc = err["loc"]
    got = f"got {shown(err.get('input'))}"
    if kind == "safemotion":
        return str(ctx["what"]), str(ctx["expected"])
    if kind == "missing":
        return "missing required field", "a value for this required field"
    if kind == "extra_forbidden":
        key = str(loc[-1])
        model = spec_at(loc[:-1])
        if model is None:
            return f"unknown key {key!r}", "only the documented keys"
        valid = list(model.model_fields)
        close = difflib.get_close_matches(key, valid, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        return f"unknown key {key!r}", f"one of {', '.join(valid)}{hint}"
    if kind == "literal_error":
        return got, f"one of {ctx.get('expected', '')}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op, key = {
            "greater_than": (">", "gt"),
            "greater_than_equal": (">=", "ge"),
            "less_than": ("<", "lt"),
            "less_than_equal": ("<=", "le"),
        }[kind]
        kind_text = "an integer" if _field_type(loc) is int else "a number"
        text = f"{kind_text} {op} {_bound(ctx.get(key))}"
        return got, text
    if kind in ("too_short", "too_long"):
        n = ctx.get("actual_length")
        if kind == "too_short":
            return f"got {n} item(s)", f"at least {ctx.get('min_length')} item(s)"
        return f"got {n} item(s)", f"at most {ctx.get('max_length')} item(s)"
    if kind == "string_too_long":
        n = len(err["input"]) if isinstance(err.get("input"), str) else "too many"
        return f"got {n} characters", f"at most {ctx.get('max_length')} characters"
    if kind == "string_pattern_mismatch":
        if tuple(loc) == ("name",):
            return got, "lower-case letters, digits and underscores ([a-z0-9_]+)"
        return got, f"a string matching {ctx.get('pattern')}"
    if "[key]" in loc:
        return f"invalid name {shown(loc[-2] if len(loc) > 1 else '')}", "a string name"
    if kind not in _TYPE_EXPECTED:
        return f"{err.get('msg', kind)}; {got}", "a valid value"
    return got, _TYPE_EXPECTED[kind]


def schema_problems(exc: ValidationError, source: str, prefix: str = "") -> list[str]:
    """One problem line per pydantic error of ``exc`` (field paths under ``prefix``)."""
    out = []
    for err in exc.errors(include_url=False):
        what, expected = _describe(err)
        loc = (prefix, *err["loc"]) if prefix else err["loc"]
        out.append(problem_line(source, _path(loc), what, expected))
    return out
