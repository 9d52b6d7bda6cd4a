"""The comparison report: ``report.md`` (tables, figures inline), ``metrics.json`` (schema
``safemotion.comparison/1``, see ``safemotion/data/comparison.schema.json``) and
``metrics.csv`` (long format: scenario, controller, metric, value), all written atomically,
from a :class:`~safemotion_app.compare.Comparison` and the checker's series its runs carry.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from safemotion.io import atomic_write_text
from safemotion.metrics import CheckSeries
from safemotion_app.compare import Comparison


def _num(x: Any, fmt: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return format(x, fmt)


def cycle_cell(m: dict[str, Any]) -> str:
    """Cycle time, or a plain statement that the run did not finish its task."""
    if m.get("finished") is False:
        return f"not finished ({m.get('completed_segments')}/{m.get('expected_segments')} segments)"
    return _num(m.get("cycle_time_s"))


def _finished_cycle(m: dict[str, Any] | None) -> float | None:
    """A run's cycle time [s], None when it did not finish (or did not run)."""
    if not m or m.get("finished") is False:
        return None
    t = m.get("cycle_time_s")
    return float(t) if t is not None else None


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or not b else a / b


def flatten(obj: Any, prefix: str = "") -> list[tuple[str, float]]:
    """Numeric leaves of a metrics dict as (dotted name, value); lists of segments by name."""
    out: list[tuple[str, float]] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            key = v.get("name", v.get("waypoint", str(i))) if isinstance(v, dict) else str(i)
            out += flatten(v, f"{prefix}[{key}]")
    elif isinstance(obj, (bool, int, float)):
        out.append((prefix, float(obj)))
    return out


def metrics_csv(data: dict[str, Any]) -> str:
    """Long-format CSV text: one row per (controller, metric)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["scenario", "controller", "metric", "value"])
    for label, m in data["controllers"].items():
        for name, value in flatten(m):
            if math.isfinite(value):
                w.writerow([data["scenario"], label, name, repr(value)])
    if data.get("lower_bound_s") is not None:
        w.writerow([data["scenario"], "lower_bound", "cycle_time_s", repr(data["lower_bound_s"])])
    return buf.getvalue()


LIMIT_KINDS = ("position", "velocity", "acceleration", "torque")
"""The checker's joint-limit kinds, in the order of the report's violation columns."""


def violation_cell(block: dict[str, Any] | None, short: bool = False) -> str:
    """One limit kind of one controller: ``n/a`` (not checked: a Log has no q̈), ``0``, or the
    violating samples with the worst joint and its excess over the limit (joint units),
    e.g. ``87 (joint7 +0.12)``; ``short``: ``87@joint7`` (the console)."""
    if block is None:
        return "n/a"
    n = int(block.get("samples") or 0)
    if not n:
        return "0"
    joint = block.get("max_excess_joint")
    if short:
        return f"{n}@{joint}"
    return f"{n} ({joint} +{float(block.get('max_excess') or 0.0):.3g})"


def deadline_cell(m: dict[str, Any], short: bool = False) -> str:
    """Controller steps longer than the control period: ``3 / 5012 (> 1000 µs)``; ``–``
    where the run logs no step times (plans)."""
    dm = m.get("deadline_misses")
    if not dm:
        return "-" if short else "–"
    if short:
        return str(dm["count"])
    return f"{dm['count']} / {dm['steps']} (> {dm['period_us']:.0f} µs)"


def _violation_table(data: dict[str, Any]) -> list[str]:
    """Every violation kind per controller: the checker's verdict, its four joint-limit
    blocks (samples, worst joint and excess) and the controller's deadline misses."""
    lines = [
        "",
        "## Violations",
        "",
        "Samples over each joint limit (worst joint and its largest excess over the limit, "
        "joint units: rad, rad/s, rad/s², N m; m for a prismatic joint); n/a: not checked "
        "(a Log has no accelerations). Deadline misses: controller steps whose measured time "
        "exceeded the control period.",
        "",
        "| controller | verdict | position | velocity | acceleration | torque | deadline misses |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, m in data["controllers"].items():
        lv = m.get("limit_violations") or {}
        cells = " | ".join(violation_cell(lv.get(k)) for k in LIMIT_KINDS)
        lines.append(f"| {label} | {m.get('verdict', '–')} | {cells} | {deadline_cell(m)} |")
    return lines


def finite_json(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by ``None`` (JSON has no inf or NaN: in
    metrics.json ``null`` stands for "no bound" or "not computed"; e.g. the kinematic bound's
    safe speed where the self-motion could not be traced, counted as unbounded)."""
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_json(v) for v in obj]
    return obj


def report_json(comp: Comparison) -> dict[str, Any]:
    """``metrics.json``'s object: :meth:`Comparison.as_json` with non-finite numbers as None."""
    return dict(finite_json(comp.as_json()))


def json_text(data: dict[str, Any]) -> str:
    """``metrics.json``'s text (what ``compare --json`` prints)."""
    return json.dumps(data, indent=2, allow_nan=False, default=float)


def write_report(
    comp: Comparison, out_dir: Path, figures: list[Path], data: dict[str, Any] | None = None
) -> dict[str, Path]:
    """Write report.md, metrics.json and metrics.csv into ``out_dir``; return their paths.
    ``data``: :func:`report_json` of ``comp`` when the caller has it already."""
    out_dir = Path(out_dir)
    data = report_json(comp) if data is None else data
    paths = {
        "json": atomic_write_text(out_dir / "metrics.json", json_text(data)),
        "csv": atomic_write_text(out_dir / "metrics.csv", metrics_csv(data)),
    }
    paths["md"] = atomic_write_text(out_dir / "report.md", _markdown(comp, data, figures, out_dir))
    return paths


ACTIVE = 0.92
"""Utilisation from which a limit counts as active in the report (below every plan's own
limit, 0.931, by less than the margins' spread)."""


def poi_segment_ratios(
    s: CheckSeries, segments: list[dict[str, Any]]
) -> dict[str, dict[str, float]]:
    """Per segment (metrics.json's ``segments``: name, ``t0_s``, ``t1_s``) and POI the
    largest speed ratio ‖v‖/v_safe of the checker's series ``s`` (the segment's ``safety``
    utilisation is the maximum of these over the POIs)."""
    t_end = max((seg["t1_s"] for seg in segments), default=0.0)
    out: dict[str, dict[str, float]] = {}
    for seg in segments:
        sel = (s.t >= seg["t0_s"] - 1e-9) & (s.t < seg["t1_s"] - 1e-9)
        if seg["t1_s"] >= t_end:
            sel |= np.isclose(s.t, seg["t1_s"])
        out[seg["name"]] = {
            ps.name: float(np.nanmax(np.nan_to_num(ps.ratio[sel], nan=np.inf), initial=0.0))
            for ps in s.pois
        }
    return out


def _utilisation_table(
    data: dict[str, Any], seg_names: list[str], comp: Comparison | None = None
) -> list[str]:
    """Which limits are active where: per plan and segment, the largest value / limit of the
    safety ratio (S), joint velocity (v), acceleration (a) and torque (τ); bold from
    ``ACTIVE`` on (every plan's own limit lies above it). With several POIs (and ``comp``
    given) S is split per POI, ``S[name]``, so the table says which POI binds where."""
    rows = []
    several = comp is not None and len(comp.scenario.pois) > 1
    for label, m in data["controllers"].items():
        if not label.startswith("plan:"):
            continue
        by_name = {s["name"]: s.get("utilisation") or {} for s in m.get("segments", [])}
        per_poi: dict[str, dict[str, float]] = {}
        if several and comp is not None:
            run = comp.plans.get(label.removeprefix("plan:"))
            if run is not None:
                per_poi = poi_segment_ratios(run.series, m.get("segments", []))
        cells = []
        for n in seg_names:
            u = by_name.get(n, {})
            vals: dict[str, float | None]
            if n in per_poi:
                vals = {f"S[{p}]": r for p, r in per_poi[n].items()}
            else:
                vals = {"S": u.get("safety")}
            vals.update(
                {
                    k[0]: (u.get(key) or {}).get("max")
                    for k, key in (("v", "velocity"), ("a", "acceleration"), ("τ", "torque"))
                }
            )
            cells.append(
                " ".join(
                    (f"**{k} {v:.2f}**" if v >= ACTIVE else f"{k} {v:.2f}")
                    for k, v in vals.items()
                    if v is not None
                )
            )
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    if not rows:
        return []
    return [
        "",
        "## Active limits (largest value / limit per segment; S: ‖v‖/v_safe)",
        "",
        *(
            [
                "S[POI]: the largest ‖v‖/v_safe of that POI in the segment (several POIs: "
                "the bold one binds there).",
                "",
            ]
            if several
            else []
        ),
        f"Bold: {ACTIVE:g} or more, i.e. at the limit the plan was made with (safety "
        "0.98 · 0.95 = 0.931; velocity and acceleration 0.95 for the OCP, 0.931 for toppra, "
        "which keeps its torque margin on them between its grid points; torque 0.98).",
        "",
        "| plan | " + " | ".join(seg_names) + " |",
        "|" + "---|" * (1 + len(seg_names)),
        *rows,
    ]


def _markdown(comp: Comparison, data: dict[str, Any], figures: list[Path], out_dir: Path) -> str:
    sc = comp.scenario
    lb = data["lower_bound_s"]
    lines = [
        f"# {sc.name}: comparison",
        "",
        f"Robot `{sc.robot.name}`, {len(sc.pois)} POI(s), segments "
        f"{', '.join(sc.segment_names())}; nominal speed {sc.nominal_speed} m/s. "
        f"Every number below is the independent checker's, on a 1 ms grid.",
        "",
        "| controller | cycle time [s] | / lower bound | / T_toppra | unsafe samples "
        "| unsafe time [s] | max ‖v‖/v_safe | "
        + " | ".join(f"mean m_u {p.name} [kg]" for p in sc.pois)
        + " | tracking rms [mm] | step median / p99 [µs] | plan solve [s] |",
        "|" + "---|" * (10 + len(sc.pois)),
    ]
    t_toppra = _finished_cycle(data["controllers"].get("plan:toppra"))
    for label, m in data["controllers"].items():
        tr = m.get("tracking") or {}
        rms = tr.get("rms_m")
        step = m.get("controller_step_us") or {}
        masses = " | ".join(
            _num((m.get("mean_reflected_mass_kg") or {}).get(p.name), ".2f") for p in sc.pois
        )
        lines.append(
            f"| {label} | {cycle_cell(m)} | {_num(m.get('ratio_to_lower_bound'))}"
            f" | {_num(_ratio(_finished_cycle(m), t_toppra))}"
            f" | {m.get('unsafe_samples', '–')} | {_num(m.get('unsafe_time_s'))}"
            f" | {_num(m.get('max_speed_ratio'))} | {masses}"
            f" | {_num(rms * 1e3 if rms is not None else None)}"
            f" | {_num(step.get('median'), '.0f')} / {_num(step.get('p99'), '.0f')}"
            f" | {_num(m.get('planner_solve_time_s'), '.1f')} |"
        )
    if data.get("certificate") == "not computed":
        bound = "Lower bound of the cycle time: not computed (see the notes)."
    else:
        bound = f"Lower bound of the cycle time: {_num(lb)} s."
    lines += [
        "",
        bound + " `/ T_toppra`: the cycle time over the toppra plan's (the `plan:ocp` row is "
        "T_ocp / T_toppra, as in the results table).",
    ]
    lines += _violation_table(data)
    lines += [""]
    seg_names = sc.segment_names()
    lines += [
        "## Segment durations [s]",
        "",
        "| controller | " + " | ".join(seg_names) + " |",
        "|" + "---|" * (1 + len(seg_names)),
    ]
    for label, m in data["controllers"].items():
        by_name = {s["name"]: s for s in m.get("segments", [])}
        cells = [_num(by_name.get(n, {}).get("duration_s")) for n in seg_names]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += _utilisation_table(data, seg_names, comp)
    if sc.trocar is not None:
        lines += [
            "",
            "## Trocar",
            "",
            "| controller | max lateral RCM error [mm] | max trocar force [N] |",
            "|---|---|---|",
        ]
        for label, m in data["controllers"].items():
            e = m.get("rcm_max_lateral_error_m")
            lines.append(
                f"| {label} | {_num(e * 1e3 if e is not None else None)} | "
                f"{_num(m.get('rcm_max_force_n'))} |"
            )
    if comp.notes:
        lines += ["", "## Notes", "", *[f"- {n}" for n in comp.notes]]
    lines += ["", "## Figures", ""]
    if (out_dir / "view.html").is_file():  # written first (safemotion_app.report.artifacts)
        lines += ["3D view of every run (opens offline in a browser): [view.html](view.html)", ""]
    for f in figures:
        lines.append(f"![{f.stem}]({Path(f).relative_to(out_dir)})")
        lines.append("")
    sw = data["software"]
    lines += [
        "## Provenance",
        "",
        f"Generated {data['generated_utc']} on {data['machine']['platform']} "
        f"({data['machine']['processor']}), Python {data['machine']['python']}; "
        + ", ".join(f"{k} {v}" for k, v in sw.items())
        + ".",
        f"Scenario hash `{data['scenario_hash'][:16]}`.",
        "",
    ]
    return "\n".join(lines)
