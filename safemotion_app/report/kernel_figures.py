"""Figures (PNG) of the kernel: safety curves (paper 1, Fig. 1), the reflected mass over a
self-motion (Fig. 2b) and over the (q_x, q3) grid of the linear axis (Fig. 6 upper).

Every figure states its axes with units, has a legend, and is written atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safemotion.safety import SafetyCurve  # noqa: E402
from safemotion.scenario import Scenario  # noqa: E402
from safemotion.selfmotion import MassGrid, SelfMotion  # noqa: E402
from safemotion_app.report.style import save_png  # noqa: E402


def plot_curves(
    curves: Sequence[SafetyCurve], out: Path, m_max: float = 20.0, title: str = "Safety curves"
) -> Path:
    """v_safe over the reflected mass for each curve (like paper 1, Fig. 1)."""
    m = np.linspace(0.1, m_max, 400)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for c in curves:
        ax.plot(m, c(m), label=c.name, lw=2)
    ax.set_xlabel("reflected mass $m_u$ [kg]")
    ax.set_ylabel("safe speed $v_{safe}$ [m/s]")
    ax.set_title(title)
    ax.set_xlim(0, m_max)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_png(fig, out, dpi=130)


def plot_self_motion(sm: SelfMotion, out: Path, title: str) -> Path:
    """m_u over Δq3 along one self-motion loop (like paper 1, Fig. 2b).

    Reachable samples in blue, samples outside the joint limits in grey; minima green dots,
    maxima red dots (hollow: outside the joint limits); the nominal posture (the loop's start,
    Δq3 = 0: the waypoint's own IK solution) a black star and a dotted line.
    """
    fig, ax = plt.subplots(figsize=(7, 4.5))
    m_reach = np.where(sm.reachable, sm.m_u, np.nan)
    m_out = np.where(~sm.reachable, sm.m_u, np.nan)
    ax.plot(sm.dq3, m_reach, color="tab:blue", lw=2, label="within the joint limits")
    ax.plot(sm.dq3, m_out, color="0.65", lw=2, ls="--", label="outside the joint limits")
    for kind, color in (("min", "tab:green"), ("max", "tab:red")):
        pts = [e for e in sm.extrema if e.kind == kind]
        if pts:
            ax.scatter(
                [e.dq3 for e in pts],
                [e.m_u_kg for e in pts],
                s=60,
                color=color,
                edgecolor="k",
                zorder=5,
                label=f"{'minimum' if kind == 'min' else 'maximum'} (hollow: outside the limits)",
            )
            for e in pts:
                if not e.reachable:
                    ax.scatter(
                        [e.dq3], [e.m_u_kg], s=60, facecolor="white", edgecolor=color, zorder=6
                    )
    if len(sm.dq3):
        ax.axvline(float(sm.dq3[0]), color="k", ls=":", lw=1)
        ax.scatter(
            [float(sm.dq3[0])],
            [float(sm.m_u[0])],
            marker="*",
            s=160,
            color="k",
            zorder=7,
            clip_on=False,
            label=f"nominal posture (waypoint IK), {float(sm.m_u[0]):.2f} kg",
        )
    ax.set_xlabel(r"$\Delta q_3 = q_3 - q_{3,0}$ [rad]  ($q_{3,0}$: nominal posture)")
    ax.set_ylabel("reflected mass $m_u$ [kg]")
    ax.set_xlim(-0.05, 2 * np.pi + 0.05)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_png(fig, out, dpi=130)


def plot_fig2b(scenario: Scenario, out_dir: Path) -> Path | None:
    """Fig. 2b at the scenario's pick pose (:func:`safemotion.selfmotion.pick_pose`): m_u of
    the first POI in the direction of that segment along the self-motion, written to
    ``fig2b_pick_pose.png``;
    None for a robot without a one-dimensional self-motion of a 7-joint arm (with at most
    one leading prismatic axis, held fixed)."""
    from safemotion.selfmotion import pick_pose, trace_self_motion

    robot = scenario.robot
    leading = robot.n - 7
    if leading not in (0, 1) or (leading == 1 and robot.joint_kind(0) != "prismatic"):
        return None
    wp, seg = pick_pose(scenario)
    u = scenario.segment_direction(seg)
    sm = trace_self_motion(
        robot,
        scenario.waypoint_configuration(wp),
        u,
        frame=scenario.task_frame,
        poi_frame=scenario.pois[0].frame,
        fixed=tuple(range(leading)),
        coordinate=leading + 2,
        with_armature=scenario.with_armature,
    )
    p = scenario.waypoints[wp].translation
    where = "end" if wp == scenario.sequence[seg + 1] else "start"  # no downward segment: start
    return plot_self_motion(
        sm,
        Path(out_dir) / "fig2b_pick_pose.png",
        f"{robot.name}: m_u of {scenario.pois[0].name} at waypoint {wp} "
        f"({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m, {where} of segment "
        f"{scenario.segment_names()[seg]}, u = [{u[0]:.2f}, {u[1]:.2f}, {u[2]:.2f}]",
    )


def draw_mass_grid(fig: Any, ax: Any, grid: MassGrid, label: str) -> None:
    """m_u over (Δq3, q_x) on ``ax``, hatched outside the joint limits, with a colour bar
    labelled ``label``."""
    mesh = ax.pcolormesh(grid.dq3, grid.qx, grid.m_u, shading="nearest", cmap="viridis")
    masked = np.where(grid.reachable, np.nan, 1.0)
    ax.contourf(grid.dq3, grid.qx, masked, levels=[0.5, 1.5], colors="none", hatches=["//"])
    fig.colorbar(mesh, ax=ax, label=label)


def plot_mass_grid(grid: MassGrid, out: Path, title: str) -> Path:
    """m_u over (q_x, Δq3) for the linear-axis robot (like paper 1, Fig. 6 upper)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    draw_mass_grid(fig, ax, grid, "reflected mass $m_u$ [kg]")
    ax.set_xlabel(r"$\Delta q_3$ [rad]")
    ax.set_ylabel("linear axis $q_x$ [m]")
    ax.set_title(title + " (hatched: outside joint limits)")
    return save_png(fig, out, dpi=130)
