"""``report.md`` of a study: what was varied, per method how many points ran and how long,
the results per point, the figures and every failure with its diagnosis. Built from the
records only (no run times of this invocation), so running the study again without new work
writes the same report."""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from safemotion.io import atomic_write_text
from safemotion_app.report.study_figures import series
from safemotion_app.sweep.records import FINAL
from safemotion_app.sweep.study import RATIO, Study

MAX_ROWS = 200
MAX_FAILURES = 50
STATUSES = (*FINAL, "lost")


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _hours(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


def _cell(record: dict[str, Any] | None) -> str:
    """A record in the results table: its cycle time (verdict when not safe), the self-motion's
    mass range, or its status."""
    if record is None:
        return ""
    if record["status"] != "ok":
        return record["status"]
    extra = record.get("extra") or {}
    if record["method"] == "selfmotion":
        return (
            f"m_u {extra['m_min_kg']:.2f}-{extra['m_max_kg']:.2f} kg, nominal "
            f"{extra['m_nominal_kg']:.2f}; gain {_fmt(extra.get('v_safe_gain'), 3)}"
        )
    if record["method"] == "oracle":
        return f"{extra['lower_bound_s']:.3f} s"
    metrics = record.get("metrics") or {}
    t = metrics.get("cycle_time_s")
    text = "-" if t is None else f"{t:.3f} s"
    if metrics.get("verdict") not in (None, "safe"):
        text += f" ({metrics['verdict']})"
    return text


def write_report(
    study: Study,
    records: Sequence[dict[str, Any]],
    rows: Sequence[dict[str, Any]],
    figures: Sequence[Path],
    out_dir: Path,
    stale: int = 0,
) -> Path:
    """Write ``<out_dir>/report.md`` (atomic); returns its path.

    Longer than most functions on purpose: the page's sections in the order a reader meets
    them, each a few lines of text."""
    spec = study.spec
    lines = [f"# Study `{study.name}`", ""]
    if spec.description:
        lines += [spec.description.strip(), ""]
    lines += [
        f"Base scenario: `{spec.base}`. Methods: {', '.join(f'`{m}`' for m in spec.methods)}. "
        f"{len({r['point'] for r in records})} points, {len(records)} tasks. Code fingerprint "
        f"`{(records[0].get('code_fingerprint') or '')[:12] if records else ''}`.",
        "",
    ]
    if spec.overrides:
        lines += [
            "Overrides of the base: "
            + "; ".join(f"`{k}` = `{v}`" for k, v in spec.overrides.items()),
            "",
        ]
    if spec.axes is not None:
        lines += ["| axis | path(s) | values |", "|---|---|---|"]
        for a in spec.axes:
            vals = ", ".join(_fmt(v) for v in a.grid())
            rel = " (added to the base)" if a.relative else ""
            lines.append(f"| {a.label} | {', '.join(f'`{p}`' for p in a.paths)} | {vals}{rel} |")
    else:
        rnd = spec.random
        assert rnd is not None
        lines += [f"{rnd.samples} random samples (seed {rnd.seed}), uniform in:", ""]
        lines += [f"* `{p}`: [{lo:g}, {hi:g}]" for p, (lo, hi) in rnd.ranges.items()]
    lines += ["", "## Tasks", ""]
    lines += [
        "| method | "
        + " | ".join(STATUSES)
        + " | median wall time per task [s] | median CPU time per task [s] | total wall [s] |"
    ]
    lines += ["|---" * (len(STATUSES) + 4) + "|"]
    total = 0.0

    def times(rs: list[dict[str, Any]], key: str) -> list[float]:
        return [float(r[key]) for r in rs if isinstance(r.get(key), (int, float))]

    for m in spec.methods:
        mine = [r for r in records if r["method"] == m]
        counts = [sum(1 for r in mine if r["status"] == s) for s in STATUSES]
        wall, cpu = times(mine, "wall_time_s"), times(mine, "cpu_time_s")
        total += sum(wall)
        med_wall = statistics.median(wall) if wall else None
        med_cpu = statistics.median(cpu) if cpu else None
        lines.append(
            f"| `{m}` | "
            + " | ".join(map(str, counts))
            + f" | {_fmt(med_wall, 3)} | {_fmt(med_cpu, 3)} | {sum(wall):.1f} |"
        )
    longest = max((r["wall_time_s"] for r in records if r.get("wall_time_s")), default=0.0)

    def on(n: int) -> str:  # no better than perfect scaling, no faster than the longest task
        return _hours(max(total / n, longest))

    lines += [
        "",
        f"Compute time of all tasks: {_hours(total)}, so about {on(1)} on one worker, {on(2)} "
        f"on 2 and {on(64)} on 64 (perfect scaling, but never less than the longest task, "
        f"{_hours(longest)}; each task's wall time as measured on the worker that ran it, "
        "under that machine's load; add the workers' start, about 10 s).",
    ]
    if stale:
        lines += [
            "",
            f"{stale} record(s) in `points/` belong to no point of this study at this code "
            "version (kept, not in the table).",
        ]
    lines += [
        "",
        "## Results",
        "",
        "Cycle time per point and method (the oracle's: the lower bound; the verdict when "
        "not safe; selfmotion: the reflected mass within the joint limits over the "
        "self-motion at the pick pose, at the nominal posture, and the safe-speed gain "
        "v_safe(m_min) / v_safe(m_nominal)); the status where the method gave no result.",
        "",
    ]
    ratios = [p for p in spec.plot if RATIO.match(p)]
    ratio_vals = {p: next(iter(series(study, rows, p).values())) for p in ratios}
    head = ["point", *study.columns, *spec.methods, *ratios]
    lines += ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    by = {(r["point"], r["method"]): r for r in rows}
    recs = {(r["point"], r["method"]): r for r in records}
    points = sorted({r["point"] for r in rows})
    for p in points[:MAX_ROWS]:
        first = by[(p, spec.methods[0])]
        cells = [str(p), *(_fmt(first[c]) for c in study.columns)]
        cells += [_cell(recs.get((p, m))) for m in spec.methods]
        cells += [_fmt(ratio_vals[x].get(p)) for x in ratios]
        lines.append("| " + " | ".join(cells) + " |")
    if len(points) > MAX_ROWS:
        lines += ["", f"({len(points) - MAX_ROWS} more points in `table.csv`.)"]
    if figures:
        lines += ["", "## Figures", ""]
        lines += [f"![{f.stem}]({f.name})" for f in figures]
    failed = [r for r in records if r["status"] != "ok"]
    if failed:
        lines += ["", "## Failures", ""]
        for r in failed[:MAX_FAILURES]:
            d = r.get("diagnosis") or {}
            msg = " ".join(str(d.get("message", "")).split())
            msg = msg if len(msg) <= 300 else msg[:297] + "..."
            prm = ", ".join(f"{k} = {_fmt(v)}" for k, v in r["params"].items())
            lines.append(
                f"* point {r['point']} ({prm}), `{r['method']}`: **{r['status']}**, "
                f"{d.get('type', '')}: {msg}"
            )
        if len(failed) > MAX_FAILURES:
            lines.append(
                f"* ... {len(failed) - MAX_FAILURES} more in `table.csv` (column diagnosis)"
            )
    lines += [
        "",
        "Records: `points/<key>.json`, one per point and method; table: `table.parquet`, "
        "`table.csv`.",
        "",
    ]
    return atomic_write_text(Path(out_dir) / "report.md", "\n".join(lines))
