"""Figures of the local scheme, drawn from Logs through the checker (never from controller
beliefs):

* :func:`plot_fig5`: paper 1's Fig. 5 layout with the controllers overlaid: task-frame position
  along every axis that moves, speed with the safe speed, reflected mass in the current
  direction of motion, and one classification bar per controller
  (:data:`safemotion.metrics.CLASSES`; the class ``nominal`` is labelled "unrestricted", see
  :data:`CLASS_LABELS`) with that controller's own segment boundaries;
* :func:`plot_fig6`: Fig. 6 for the linear axis: the m_u grid over (q_x, Δq3)
  (:func:`safemotion.selfmotion.mass_grid_linear_axis`) and m_u in y0 over time with and
  without minimisation.

PNG files are written atomically next to the Logs.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safemotion.artifacts import Log, Plan  # noqa: E402
from safemotion.metrics import CLASSES, CheckSeries  # noqa: E402
from safemotion.scenario import Scenario  # noqa: E402
from safemotion_app.report.kernel_figures import draw_mass_grid  # noqa: E402
from safemotion_app.report.style import COLOURS, checked, save_png  # noqa: E402

CLASS_COLOURS = {"idle": "0.82", "nominal": "tab:green", "slowed": "gold", "unsafe": "tab:red"}
#: Legend labels of the checker's classes (:data:`safemotion.metrics.CLASSES`) in Fig. 5. The
#: class ``nominal`` (the nominal speed is allowed) is shown as "unrestricted" so that it does
#: not read as the controller ``nominal``; metrics.json keeps the checker's key ``nominal``.
CLASS_LABELS = {
    "idle": "idle",
    "nominal": "unrestricted (nominal speed allowed)",
    "slowed": "slowed (v_safe < nominal speed)",
    "unsafe": "unsafe",
}
#: A world axis is plotted in Fig. 5 when the task's waypoints span more than this on it [m].
MOVING_AXIS_M = 1e-3


def task_axes(scenario: Scenario) -> list[int]:
    """The world axes (0 x, 1 y, 2 z) along which the task moves: the waypoints of its
    sequence span more than :data:`MOVING_AXIS_M` on them (z if none does)."""
    p = np.array([scenario.waypoints[w].translation for w in scenario.sequence], dtype=float)
    return [k for k in range(3) if np.ptp(p[:, k]) > MOVING_AXIS_M] or [2]


def segment_marks(logs: Mapping[str, Log | Plan]) -> dict[str, list[tuple[str, float, float]]]:
    """Each run's own segments as (name, t0, t1) [s], by label: Fig. 5 draws every run's
    boundaries and labels at its own times (the runs' segment times differ)."""
    return {
        label: [(seg.name, float(seg.t0), float(seg.t1)) for seg in log.segments]
        for label, log in logs.items()
    }


def fig5_figure(
    scenario: Scenario,
    logs: Mapping[str, Log | Plan],
    series: Mapping[str, CheckSeries] | None = None,
) -> Any:
    """The Fig. 5 figure (not saved): task-frame position along every axis that moves, speed
    of the first POI with its safe speed (dashed; the speed axis reaches every run's peak),
    m_u in the current direction of motion, and one classification bar per run with that
    run's own segment boundaries (black ticks, gid ``segment|<label>|<segment>``) and names.
    ``series``: the checker's series of the runs where known (computed for the others).
    """
    n = len(logs)
    data = checked(scenario, logs, series)
    moving = task_axes(scenario)
    rows = len(moving) + 2
    fig, axes = plt.subplots(
        rows + 1,
        1,
        figsize=(9, 1.9 * rows + 0.25 * n + 0.9),
        sharex=True,
        gridspec_kw={"height_ratios": [1.0] * rows + [0.22 * n + 0.15]},
        layout="constrained",
    )
    pos_axes, ax_v, ax_m, ax_c = axes[: len(moving)], axes[-3], axes[-2], axes[-1]
    v_top = 1.3 * float(scenario.nominal_speed)
    marks = segment_marks(logs)
    for row, (label, s) in enumerate(data.items()):
        c = COLOURS.get(label)
        p = s.task_position
        poi = s.pois[0]
        for a, k in zip(pos_axes, moving, strict=True):
            a.plot(s.t, p[:, k], color=c, label=label)
        ax_v.plot(s.t, poi.speed, color=c)
        vs = np.where(np.isfinite(poi.v_safe), poi.v_safe, np.nan)
        ax_v.plot(s.t, vs, color=c, ls="--", lw=0.8)
        if len(s.t) and np.isfinite(poi.speed).any():
            v_top = max(v_top, float(np.nanmax(poi.speed)))
        ax_m.plot(s.t, poi.m_u, color=c)
        cls = s.classification
        for k, name in enumerate(CLASSES):
            sel = cls == k
            if sel.any():
                ax_c.fill_between(
                    s.t,
                    row,
                    row + 0.8,
                    where=sel,
                    step="mid",
                    color=CLASS_COLOURS[name],
                    edgecolor="none",
                    label=CLASS_LABELS[name] if row == 0 else None,
                )
        for name, t0, t1 in marks[label]:
            ax_c.plot(
                [t0, t0], [row - 0.05, row + 0.85], color="k", lw=0.8, gid=f"segment|{label}|{name}"
            )
            ax_c.text(
                0.5 * (t0 + t1), row + 0.4, name, fontsize=6, ha="center", va="center", clip_on=True
            )
        if marks[label]:
            t_end = marks[label][-1][2]
            ax_c.plot([t_end, t_end], [row - 0.05, row + 0.85], color="k", lw=0.8)
    for a, k in zip(pos_axes, moving, strict=True):
        a.set_ylabel(f"$p_{{{'xyz'[k]}}}$ [m]\n({scenario.task_frame})")
    ax_v.set_ylabel(f"{scenario.pois[0].name}: speed [m/s]\n(dashed: $v_{{safe}}$)")
    # up to every run's peak speed (a safe speed above it is cut at the top)
    ax_v.set_ylim(0, 1.08 * v_top)
    ax_m.set_ylabel("$m_u$ [kg]\n(current u)")
    ax_c.set_yticks(np.arange(n) + 0.4, list(logs), fontsize=7)
    ax_c.set_ylim(-0.15, n - 0.05)
    ax_c.set_xlabel("time [s]   (black ticks: each run's own segment boundaries)", fontsize=9)
    fig.legend(*ax_c.get_legend_handles_labels(), fontsize=7, ncol=4, loc="outside lower center")
    pos_axes[0].legend(fontsize=7, ncol=min(n, 5), loc="best")
    for a in axes[:-1]:
        a.grid(alpha=0.3)
    fig.suptitle(f"{scenario.name}: {' | '.join(logs)} (checker values)", fontsize=10)
    return fig


def plot_fig5(
    scenario: Scenario,
    logs: Mapping[str, Log | Plan],
    out: Path,
    series: Mapping[str, CheckSeries] | None = None,
) -> Path:
    """Fig. 5 layout for Logs (or Plans) by label (controller name), written to ``out``; see
    :func:`fig5_figure`."""
    return save_png(fig5_figure(scenario, logs, series), out, pad_inches=0.05)


def plot_fig6(
    scenario: Scenario,
    logs: Mapping[str, Log | Plan],
    out: Path,
    n_qx: int = 9,
    n_q3: int = 48,
    *,
    series: Mapping[str, CheckSeries] | None = None,
) -> Path:
    """Fig. 6: m_u in the first segment's direction over (q_x, Δq3), and m_u(t) per Log
    (``series``: the checker's series of the Logs where known)."""
    from safemotion.selfmotion import mass_grid_linear_axis

    robot = scenario.robot
    q0 = scenario.waypoint_configuration(scenario.sequence[0])
    u = scenario.segment_direction(0)
    lo, hi = robot.limits.q_min[0], robot.limits.q_max[0]
    qx = np.linspace(max(lo, q0[0] - 0.4), min(hi, q0[0] + 0.4), n_qx)
    grid = mass_grid_linear_axis(robot, q0, u, qx, n_q3=n_q3)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 8))
    draw_mass_grid(fig, a1, grid, "$m_u$ [kg]")
    a1.set_xlabel(r"$\Delta q_3$ [rad]")
    a1.set_ylabel("$q_x$ [m]")
    a1.set_title(
        f"m_u in u = {np.round(u, 2).tolist()} at the start pose (hatched: outside joint limits)"
    )
    for label, s in checked(scenario, logs, series).items():
        a2.plot(s.t, s.pois[0].m_u, color=COLOURS.get(label), label=label)
    a2.set_xlabel("time [s]")
    a2.set_ylabel("$m_u$ in the direction of motion [kg]")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=8)
    fig.suptitle(f"{scenario.name}: reflected mass without / with minimisation")
    return save_png(fig, out, pad_inches=0.05)


def figures_for(
    scenario: Scenario, out_dir: Path, series: Mapping[str, CheckSeries] | None = None
) -> list[Path]:
    """Draw the figures for the Logs ``local_*.npz`` found in ``out_dir`` (``series``: the
    checker's series of those already judged, by controller label)."""
    out_dir = Path(out_dir)
    logs: dict[str, Log] = {}
    for path in sorted(out_dir.glob("local_*.npz")):
        log = Log.load(path)
        logs[str(log.meta.get("controller", path.stem))] = log
    order = [
        "local_nominal",
        "local_smu",
        "local_smu+massmin_potential",
        "local_smu+massmin_gradient",
    ]
    logs = {k: logs[k] for k in order if k in logs} | {
        k: v for k, v in logs.items() if k not in order
    }
    if not logs:
        return []
    if scenario.robot.n - 6 == 2:
        return [plot_fig6(scenario, logs, out_dir / "local_fig6.png", series=series)]
    return [plot_fig5(scenario, logs, out_dir / "local_fig5.png", series)]
