"""Records of a study: one JSON file per (point, method), keyed so that a record is reused only
for the same scenario, method and code, and the tidy table built from them.

* :func:`record_key`: sha256 of (the substituted scenario's digest, the method, the code
  fingerprint :func:`~safemotion_app.sweep.tasks.code_fingerprint`), 24 hex digits.
* ``<out>/points/<key>.json``: written atomically (:func:`safemotion.io.atomic_write_text`)
  as each result arrives; schema ``safemotion.sweep.record/1``: ``key``, ``study``,
  ``point``, ``params``, ``method``, ``status`` (``ok``, ``infeasible``, ``invalid``,
  ``error``, ``lost``), ``scenario_sha256``, ``code_fingerprint``, ``metrics`` (the checker's
  :meth:`~safemotion.metric_types.Metrics.to_json`, or null), ``extra`` (solve statistics and
  the method's own numbers), ``diagnosis`` (null, or ``{type, message, ...}``),
  ``wall_time_s``, ``cpu_time_s`` (the worker process and its finished children), ``worker``
  (``host``, ``pid``, ``address``).
* A ``lost`` record (the task never returned: its workers died more often than the scheduler
  allows) is written for the report but is not reused: the next run submits it again; so is an
  ``infeasible`` one whose solver stopped at its time limit (``diagnosis.time_limit``: the
  outcome depends on the machine's load, not only on the scenario and the code).
* :func:`table_rows` / :func:`write_table`: one row per (point, method), Parquet and CSV.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from safemotion.io import atomic_path, atomic_write_text

SCHEMA = "safemotion.sweep.record/1"
#: Statuses a later run reuses (``lost`` is submitted again).
FINAL = ("ok", "infeasible", "invalid", "error")
#: The flattened columns every row has after the point, method, status and parameters.
CORE = (
    "cycle_time_s",
    "unsafe_samples",
    "max_speed_ratio",
    "limit_violations_total",
    "solve_time_s",
    "wall_time_s",
    "cpu_time_s",
    "verdict",
    "finished",
)
_TAIL = ("diagnosis", "key", "worker")


def reusable(record: dict[str, Any] | None) -> bool:
    """Whether a later run keeps ``record`` instead of running its task again."""
    if record is None or record.get("status") not in FINAL:
        return False
    return not (record.get("diagnosis") or {}).get("time_limit")


def record_key(digest: str, method: str, fingerprint: str) -> str:
    """The record's file name stem: a hash of the scenario digest, method and code."""
    return hashlib.sha256(f"{digest}\n{method}\n{fingerprint}".encode()).hexdigest()[:24]


def record_path(out_dir: Path, key: str) -> Path:
    return Path(out_dir) / "points" / f"{key}.json"


def write_record(out_dir: Path, record: dict[str, Any]) -> Path:
    """Write ``record`` atomically to ``points/<key>.json`` (strict JSON)."""
    text = json.dumps({"schema": SCHEMA, **record}, indent=1, allow_nan=False, sort_keys=False)
    return atomic_write_text(record_path(out_dir, record["key"]), text + "\n")


def read_record(out_dir: Path, key: str) -> dict[str, Any] | None:
    """The record stored under ``key``, or None (absent, unreadable, another schema)."""
    path = record_path(out_dir, key)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("schema") != SCHEMA or data.get("key") != key:
        return None
    return data


def lookup(record: dict[str, Any], name: str) -> Any:
    """A dotted metric name in a record's metrics and extras (``pois.tcp.max_speed_m_s``);
    None where it is absent."""
    node: Any = {**(record.get("metrics") or {}), **(record.get("extra") or {})}
    for part in name.split("."):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return None
    return node


def _scalar(x: Any) -> Any:
    if x is None or isinstance(x, (bool, int, float, str)):
        return x
    return json.dumps(x, sort_keys=True)


def _core(record: dict[str, Any], name: str) -> Any:
    if name == "cycle_time_s" and record.get("method") == "oracle":
        return lookup(record, "lower_bound_s")
    if name in ("wall_time_s", "cpu_time_s"):
        return record.get(name)
    return lookup(record, name)


def metric_columns(records: Sequence[dict[str, Any]], chosen: Sequence[str] | None) -> list[str]:
    """The metric columns: ``chosen``, or every top-level scalar metric or extra found."""
    if chosen is not None:
        return [c for c in chosen if c not in CORE]
    names: set[str] = set()
    for r in records:
        for part in (r.get("metrics") or {}, r.get("extra") or {}):
            names |= {k for k, v in part.items() if isinstance(v, (bool, int, float, str))}
    return sorted(names - set(CORE))


def table_rows(
    records: Sequence[dict[str, Any]], params: Sequence[str], chosen: Sequence[str] | None
) -> list[dict[str, Any]]:
    """One row per record, sorted by point and method order of the records given."""
    metrics = metric_columns(records, chosen)
    rows = []
    for r in records:
        row: dict[str, Any] = {"point": r["point"], "method": r["method"], "status": r["status"]}
        row.update({p: _scalar(r["params"].get(p)) for p in params})
        row.update({c: _scalar(_core(r, c)) for c in CORE})
        row.update({m: _scalar(lookup(r, m)) for m in metrics})
        d = r.get("diagnosis") or {}
        row["diagnosis"] = f"{d['type']}: {d['message']}" if d else None
        row["key"] = r["key"]
        w = r.get("worker") or {}
        row["worker"] = f"{w.get('host')}:{w.get('pid')}" if w else None
        rows.append(row)
    return rows


def _column(values: list[Any]) -> Any:
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.array(values, type=pa.bool_())
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.array(values, type=pa.int64())
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return pa.array([None if v is None else float(v) for v in values], type=pa.float64())
    return pa.array([None if v is None else str(v) for v in values], type=pa.string())


def write_table(out_dir: Path, rows: list[dict[str, Any]]) -> tuple[Path, Path]:
    """``table.parquet`` and ``table.csv`` (atomic), columns in the rows' key order."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = list(rows[0]) if rows else ["point", "method", "status"]
    table = pa.table({c: _column([r.get(c) for r in rows]) for c in columns})
    parquet = Path(out_dir) / "table.parquet"
    with atomic_path(parquet) as tmp:
        pq.write_table(table, tmp)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for r in rows:
        writer.writerow([_cell(r.get(c)) for c in columns])
    path_csv = atomic_write_text(Path(out_dir) / "table.csv", buf.getvalue())
    return parquet, path_csv


def _cell(x: Any) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        return repr(x) if math.isfinite(x) else ""
    return str(x)


def stale_records(out_dir: Path, keys: Iterable[str]) -> list[Path]:
    """Record files in ``points/`` that no point of this study run has (other code versions,
    other axis values): kept, counted in the report."""
    wanted = set(keys)
    folder = Path(out_dir) / "points"
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.glob("*.json") if p.stem not in wanted)
