"""The comparison's figures (PNG): cycle times per controller, speed against safe speed and
reflected mass per POI, the RCM error and trocar force, and, through the other figure modules,
Fig. 5, Fig. 2b at the pick pose and Fig. 6 for a linear axis (:func:`comparison_figures`).
Every curve is the checker's, from the series the runs carry.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safemotion_app.compare import Comparison  # noqa: E402
from safemotion_app.report.style import COLOURS, save_png  # noqa: E402

MASS_CLIP_FACTOR = 3.0
"""The m_u axis of ``speed_mass_*`` is clipped at this many times the 99th percentile of the
moving samples' m_u when the peak exceeds it (a near-singular direction can reach hundreds of
kg and squash the useful range); the axis label says so and triangles mark the clipped
samples."""


def mass_axis_top(m_u: np.ndarray) -> float | None:
    """Upper limit [kg] of the m_u axis, or None when the peak needs no clipping: the peak
    above :data:`MASS_CLIP_FACTOR` × the 99th percentile of the finite values."""
    m = np.asarray(m_u, dtype=float)
    m = m[np.isfinite(m)]
    if not m.size:
        return None
    top = MASS_CLIP_FACTOR * float(np.percentile(m, 99))
    return top if float(m.max()) > top > 0 else None


def plot_speed_and_mass(comp: Comparison, out_dir: Path) -> list[Path]:
    """Speed against safe speed and reflected mass over time, per POI, all controllers (the
    m_u axis clipped, and labelled so, when a spike would squash it: :func:`mass_axis_top`)."""
    sc = comp.scenario
    paths = []
    runs = {label: run.series for label, run in comp.runs.items()}
    for i, poi in enumerate(sc.pois):
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
        for label, s in runs.items():
            ps = s.pois[i]
            c = COLOURS.get(label)
            a1.plot(s.t, ps.speed, color=c, lw=1.2, label=f"{label}: ‖v‖")
            vs = np.where(np.isfinite(ps.v_safe), ps.v_safe, np.nan)
            a1.plot(s.t, vs, color=c, lw=0.8, ls="--")
            a2.plot(s.t, ps.m_u, color=c, lw=1.2, label=label)
        m_label = f"{poi.name}: m_u in direction\nof motion [kg]"
        m_cat = np.concatenate([s.pois[i].m_u for s in runs.values()] or [np.zeros(0)])
        top = mass_axis_top(m_cat)
        if top is not None:
            a2.set_ylim(0, top)
            peak = float(np.nanmax(m_cat))
            m_label += f"\n(clipped at {top:.3g} kg, ▲; peak {peak:.4g} kg)"
            for label, s in runs.items():
                m_u = s.pois[i].m_u
                over = np.isfinite(m_u) & (m_u > top)
                if over.any():
                    a2.scatter(
                        s.t[over],
                        np.full(int(over.sum()), top),
                        marker="^",
                        s=12,
                        color=COLOURS.get(label),
                        clip_on=False,
                        zorder=5,
                    )
        a1.set_ylabel(f"{poi.name}: speed [m/s]\n(dashed: safe speed)")
        a2.set_ylabel(m_label)
        a2.set_xlabel("time [s]")
        a1.legend(fontsize=7, ncol=2)
        a2.legend(fontsize=7, ncol=3)
        for a in (a1, a2):
            a.grid(alpha=0.3)
        a1.set_title(f"{sc.name}: speed vs safe speed and reflected mass ({poi.name})")
        paths.append(save_png(fig, out_dir / f"speed_mass_{poi.name}.png"))
    return paths


def plot_rcm(comp: Comparison, out_dir: Path) -> Path:
    """Lateral RCM error [mm] and the body wall's force [N] over time, all controllers."""
    sc = comp.scenario
    if sc.trocar is None:
        raise ValueError(f"scenario {sc.name!r} has no trocar: no RCM figure")
    k = float(sc.trocar.lateral_stiffness)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for label, run in comp.runs.items():
        s = run.series
        if s.rcm_lateral_error is None:
            continue
        c = COLOURS.get(label)
        a1.plot(s.t, s.rcm_lateral_error * 1e3, color=c, lw=1.2, label=label)
        a2.plot(s.t, k * s.rcm_lateral_error, color=c, lw=1.2, label=label)
    a1.set_ylabel("lateral RCM error [mm]")
    a2.set_ylabel(f"trocar force [N]\n(body wall {k:g} N/m)")
    a2.set_xlabel("time [s]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    a1.set_title(f"{sc.name}: distance of the shaft line from the trocar, and its force")
    return save_png(fig, out_dir / "rcm_error_force.png")


def plot_cycle_times(comp: Comparison, out_dir: Path) -> Path:
    """Bar chart: cycle time per controller (value on each bar), unsafe ones hatched, lower
    bound as a line."""
    labels = list(comp.runs)
    times = [comp.runs[k].metrics.cycle_time_s or 0.0 for k in labels]
    unsafe = [comp.runs[k].metrics.unsafe_samples > 0 for k in labels]
    fig, ax = plt.subplots(figsize=(7, 4))
    bars = ax.bar(labels, times, color=[COLOURS.get(k, "grey") for k in labels])
    for b, u in zip(bars, unsafe, strict=True):
        if u:
            b.set_hatch("//")
            b.set_edgecolor("white")
    ax.bar_label(
        bars,
        labels=[
            f"{t:.3f} s" if comp.runs[k].metrics.cycle_time_s is not None else "not finished"
            for k, t in zip(labels, times, strict=True)
        ],
        fontsize=8,
        padding=2,
    )
    ax.margins(y=0.12)
    if comp.lower_bound_s:
        ax.axhline(comp.lower_bound_s, color="k", ls=":", label="lower bound")
        ax.legend()
    ax.set_ylabel("cycle time [s]")
    ax.set_title(f"{comp.scenario.name}: cycle time (hatched: unsafe samples)")
    ax.grid(axis="y", alpha=0.3)
    return save_png(fig, out_dir / "cycle_times.png")


def comparison_figures(comp: Comparison, out_dir: Path) -> list[Path]:
    """Every figure of the comparison report (files in ``out_dir``)."""
    from safemotion_app.report.kernel_figures import plot_fig2b
    from safemotion_app.report.local_figures import plot_fig5, plot_fig6

    sc = comp.scenario
    logs = {label: run.artifact for label, run in comp.runs.items()}
    checked = {label: run.series for label, run in comp.runs.items()}
    paths = [plot_cycle_times(comp, out_dir)]
    paths.append(plot_fig5(sc, logs, out_dir / "fig5.png", checked))
    paths += plot_speed_and_mass(comp, out_dir)
    if sc.trocar is not None:
        paths.append(plot_rcm(comp, out_dir))
    robot = sc.robot
    fig2b = plot_fig2b(sc, out_dir)  # at the pick pose (safemotion_app.reach.pick_pose)
    if fig2b is not None:
        paths.append(fig2b)
    if robot.n - 7 == 1 and robot.joint_kind(0) == "prismatic":
        pair = {k: v for k, v in logs.items() if k in ("smu", "smu+massmin")}
        if pair:
            paths.append(plot_fig6(sc, pair, out_dir / "fig6.png", series=checked))
    return paths
