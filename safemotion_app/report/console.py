"""The terminal's tables: the checker's metrics of one run (:func:`format_metrics`), a run's
controller timing (:func:`format_step_time`) and a comparison (:func:`console_table`), all
from the objects the runs return."""

from __future__ import annotations

from typing import Any

from safemotion.metric_types import Metrics
from safemotion_app.compare import Comparison
from safemotion_app.report.comparison import (
    LIMIT_KINDS,
    deadline_cell,
    finite_json,
    violation_cell,
)


def _num(x: Any, fmt: str = ".3f", none: str = "-") -> str:
    return none if x is None else format(x, fmt)


def format_metrics(m: Metrics) -> str:
    """A compact plain-text table of the main numbers of :func:`safemotion.metrics.evaluate`
    (multi-line text, no trailing newline)."""
    lines: list[str] = []
    head = f"{m.scenario} [{m.artifact}]" if m.scenario else m.artifact
    cycle = m.cycle_time_s
    done = (
        f"cycle time {cycle:.3f} s"
        if cycle is not None
        else f"NOT FINISHED ({m.completed_segments} of {m.expected_segments} segments)"
    )
    lines.append(
        f"{head}: {m.samples} samples @ {m.dt_s * 1e3:g} ms, {done}, judged on {m.judged_robot}"
    )
    head, sep, rest = m.verdict.partition(" (")  # the qualifier is shown as it is
    verdict = (head if head == "safe" else head.upper()) + sep + rest
    if not m.consistent:
        lines.append(f"INCONSISTENT artifact: {m.consistency.describe()}")
    r = m.resolution
    if r is not None:
        how = {
            "piecewise_constant_acceleration": "the plan's piecewise-quadratic curve",
            "rows": "at the rows",
        }.get(r.interpolation, f"{r.interpolation} spline through the rows (assumed)")
        lines.append(
            f"resolution: {r.rows} rows, up to {r.max_row_spacing_s * 1e3:.4g} ms apart"
            + (f" ({r.rest_steps} rest steps)" if r.rest_steps else "")
            + f"; judged {how} on a {r.step_s * 1e3:g} ms grid"
        )
    if m.unfinished_reason:
        lines.append(f"not finished: {m.unfinished_reason}")
    c = m.closure
    if c is not None and c.get("required"):
        lines.append(
            f"cycle closure: |q_end - q_start| {_num(c['position_gap'], '.2e')}, "
            f"|qd_end - qd_start| {_num(c['velocity_gap'], '.2e')}"
            + ("" if c["closes"] else "  DOES NOT CLOSE")
        )
    lines.append(
        f"verdict: {verdict}  unsafe {m.unsafe_samples} samples ({m.unsafe_time_s:.3f} s)"
        f"  max speed ratio {_num(m.max_speed_ratio, '.3f', 'inf')} at "
        f"{m.max_speed_ratio_time_s:.3f} s"
    )
    total = sum(c["time_s"] for c in m.classification.values()) or 1.0
    lines.append(
        "classes: "
        + "  ".join(
            f"{k} {c['time_s']:.3f} s ({100.0 * c['time_s'] / total:.0f}%)"
            for k, c in m.classification.items()
        )
    )
    if m.pois:
        lines.append(
            f"  {'POI':<16}{'max v':>9}{'ratio':>8}{'unsafe':>8}{'m_u mean':>10}"
            f"{'min':>8}{'max':>8}"
        )
        for name, p in m.pois.items():
            lines.append(
                f"  {name:<16}{p.max_speed_m_s:>9.3f}"
                f"{_num(p.max_speed_ratio, '.3f', 'inf'):>8}"
                f"{p.unsafe_samples:>8d}{_num(p.mean_reflected_mass_kg, '.2f'):>10}"
                f"{_num(p.min_reflected_mass_kg, '.2f'):>8}"
                f"{_num(p.max_reflected_mass_kg, '.2f'):>8}"
            )
    if m.segments:
        lines.append(
            f"  {'segment':<16}{'time':>9}{'ratio':>8}{'unsafe':>8}"
            f"  max |q̇|/v_max  |q̈|/a_max  |τ|/τ_max"
        )
        for seg in m.segments:
            u = seg.utilisation
            cells = [
                f"{u[k]['max']:.2f} {u[k]['joint']}" if u.get(k) else "-"
                for k in ("velocity", "acceleration", "torque")
            ]
            lines.append(
                f"  {seg.name:<16}{seg.duration_s:>9.3f}"
                f"{_num(seg.max_speed_ratio, '.3f', 'inf'):>8}{seg.unsafe_samples:>8d}"
                f"  {cells[0]:<14} {cells[1]:<11} {cells[2]}"
            )
    parts = []
    for kind, b in m.limit_violations.blocks().items():
        if b is None:
            parts.append(f"{kind} n/a")
        elif b.samples:
            parts.append(f"{kind} {b.samples} ({b.max_excess_joint} +{b.max_excess:.3g})")
        else:
            parts.append(f"{kind} 0")
    lines.append("limits: " + ", ".join(parts))
    if m.waypoint_errors:
        lines.append(
            f"waypoints: max position error {_num(m.max_waypoint_position_error_m, '.2e')} m,"
            f" max rotation error {_num(m.max_waypoint_rotation_error_rad, '.2e')} rad"
        )
    if m.rcm_max_lateral_error_m is not None:
        lines.append(
            f"RCM: max lateral error {m.rcm_max_lateral_error_m * 1e3:.3f} mm, "
            f"max force {_num(m.rcm_max_force_n, '.2f')} N"
        )
    for note in m.notes:
        lines.append(f"note: {note}")
    return "\n".join(lines)


def format_step_time(extra: dict[str, Any]) -> str:
    """The controller-timing part of a run's output line, from a run's added keys
    (``controller_step_us``, ``deadline_misses``): median and p99 step time and the steps
    longer than the control period, e.g. ``controller step: median 215 us, p99 396 us,
    3 of 5012 steps over the 1000 us period``."""
    step = extra.get("controller_step_us") or {}
    text = (
        f"controller step: median {_num(step.get('median'), '.0f')} us, "
        f"p99 {_num(step.get('p99'), '.0f')} us"
    )
    dm = extra.get("deadline_misses")
    if dm:
        text += (
            f", {dm['count']} of {dm['steps']} steps over the {dm['period_us']:.0f} us period"
            " (deadline misses)"
        )
    return text


def console_table(comp: Comparison) -> str:
    """The table ``compare`` prints, from the comparison's runs: per controller the cycle
    time, its ratio to the lower bound, unsafe samples, the largest speed ratio and every
    violation kind (samples@worst joint for position, velocity, acceleration, torque;
    deadline misses of the controller step). Multi-line text, no trailing newline."""
    lb = comp.lower_bound_s
    controllers = finite_json(comp.controllers_json())
    kinds = ("pos", "vel", "acc", "tau")
    head = (
        f"{'controller':<14} {'cycle [s]':>9} {'/ bound':>8} {'unsafe':>7} {'max ratio':>9}  "
        + " ".join(f"{k:>12}" for k in kinds)
        + f" {'deadline':>8}"
    )
    lines = [head]
    for label, m in controllers.items():
        cycle = m.get("cycle_time_s")
        ratio = f"{cycle / lb:8.2f}" if (lb and cycle) else f"{'-':>8}"
        cyc = f"{cycle:9.3f}" if cycle is not None else f"{'-':>9}"
        lv = m.get("limit_violations") or {}
        cells = " ".join(f"{violation_cell(lv.get(k), short=True):>12}" for k in LIMIT_KINDS)
        lines.append(
            f"{label:<14} {cyc} {ratio} {m.get('unsafe_samples', 0):7d} "
            f"{m.get('max_speed_ratio') or 0:9.3f}  {cells} {deadline_cell(m, short=True):>8}"
        )
    lines.append(
        "violations: samples@worst joint per limit kind (n/a: not checked, a Log has no "
        "acceleration); deadline: controller steps longer than the control period"
    )
    return "\n".join(lines)
