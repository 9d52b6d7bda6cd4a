"""Figures of the local scheme, drawn from Logs through the checker (never from controller
beliefs):

* :func:`plot_fig5`: paper 1's Fig. 5 layout with the controllers overlaid: task-frame y and z
  position, speed with the safe speed, reflected mass in the current direction of motion, and
  one classification bar per controller (:data:`safemotion.metrics.CLASSES`);
* :func:`plot_fig6`: Fig. 6 for the linear axis: the m_u grid over (q_x, Δq3)
  (:func:`safemotion.selfmotion.mass_grid_linear_axis`) and m_u in y0 over time with and
  without minimisation.

PNG files are written atomically next to the Logs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safemotion.artifacts import Log  # noqa: E402
from safemotion.io import atomic_path  # noqa: E402
from safemotion.metrics import CLASSES, series  # noqa: E402
from safemotion.scenario import Scenario

COLOURS = {
    "local_nominal": "black",
    "local_smu": "tab:blue",
    "local_smu+massmin_potential": "tab:green",
    "local_smu+massmin_gradient": "tab:olive",
    # labels of the comparison (safemotion_app.compare)
    "nominal": "black",
    "smu": "tab:blue",
    "smu+massmin": "tab:green",
    "toppra+qp": "tab:orange",
    "ocp+qp": "tab:red",
}
CLASS_COLOURS = {"idle": "white", "nominal": "tab:green", "slowed": "gold", "unsafe": "tab:red"}


def _save(fig: Any, out: Path) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight", format="png")
    plt.close(fig)
    return out


def plot_fig5(scenario: Scenario, logs: dict[str, Log], out: Path) -> Path:
    """Fig. 5 layout for Logs by label (controller name); segments start at their own times."""
    n = len(logs)
    fig, axes = plt.subplots(
        4 + 1,
        1,
        figsize=(9, 10),
        sharex=True,
        gridspec_kw={"height_ratios": [1, 1, 1, 1, 0.25 * n + 0.2]},
    )
    for row, (label, log) in enumerate(logs.items()):
        s = series(scenario, log)
        c = COLOURS.get(label)
        p = s.task_position
        poi = s.pois[0]
        axes[0].plot(s.t, p[:, 1], color=c, label=label)
        axes[1].plot(s.t, p[:, 2], color=c)
        axes[2].plot(s.t, poi.speed, color=c)
        vs = np.where(np.isfinite(poi.v_safe), poi.v_safe, np.nan)
        axes[2].plot(s.t, vs, color=c, ls="--", lw=0.8)
        axes[3].plot(s.t, poi.m_u, color=c)
        cls = s.classification
        for k, name in enumerate(CLASSES):
            sel = cls == k
            if sel.any():
                axes[4].fill_between(
                    s.t,
                    row,
                    row + 0.8,
                    where=sel,
                    step="mid",
                    color=CLASS_COLOURS[name],
                    edgecolor="none",
                    label=name if row == 0 else None,
                )
        if row == 0:
            for seg in log.segments:
                axes[0].axvline(seg.t0, color="0.8", lw=0.5)
                axes[0].text(seg.t0, np.nanmax(p[:, 1]), seg.name, fontsize=7, va="bottom")
    axes[0].set_ylabel("$p_{EE,y}$ [m]")
    axes[1].set_ylabel("$p_{EE,z}$ [m]")
    axes[2].set_ylabel("speed [m/s]\n(dashed: $v_{safe}$)")
    axes[2].set_ylim(0, max(0.8, 1.3 * scenario.nominal_speed))
    axes[3].set_ylabel("$m_u$ [kg]\n(current u)")
    axes[4].set_yticks(np.arange(n) + 0.4, list(logs), fontsize=7)
    axes[4].set_xlabel("time [s]")
    axes[4].legend(fontsize=7, ncol=4, loc="upper right", bbox_to_anchor=(1, -0.6))
    axes[0].legend(fontsize=7)
    for ax in axes[:4]:
        ax.grid(alpha=0.3)
    fig.suptitle(f"{scenario.name}: {' | '.join(logs)} (checker values)")
    return _save(fig, out)


def plot_fig6(
    scenario: Scenario, logs: dict[str, Log], out: Path, n_qx: int = 9, n_q3: int = 48
) -> Path:
    """Fig. 6: m_u in the first segment's direction over (q_x, Δq3), and m_u(t) per Log."""
    from safemotion.selfmotion import mass_grid_linear_axis

    robot = scenario.robot
    q0 = scenario.waypoint_configuration(scenario.sequence[0])
    u = scenario.segment_direction(0)
    lo, hi = robot.limits.q_min[0], robot.limits.q_max[0]
    qx = np.linspace(max(lo, q0[0] - 0.4), min(hi, q0[0] + 0.4), n_qx)
    grid = mass_grid_linear_axis(robot, q0, u, qx, n_q3=n_q3)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 8))
    mesh = a1.pcolormesh(grid.dq3, grid.qx, grid.m_u, shading="nearest", cmap="viridis")
    masked = np.where(grid.reachable, np.nan, 1.0)
    a1.contourf(grid.dq3, grid.qx, masked, levels=[0.5, 1.5], colors="none", hatches=["//"])
    fig.colorbar(mesh, ax=a1, label="$m_u$ [kg]")
    a1.set_xlabel(r"$\Delta q_3$ [rad]")
    a1.set_ylabel("$q_x$ [m]")
    a1.set_title(
        f"m_u in u = {np.round(u, 2).tolist()} at the start pose (hatched: outside joint limits)"
    )
    for label, log in logs.items():
        s = series(scenario, log)
        a2.plot(s.t, s.pois[0].m_u, color=COLOURS.get(label), label=label)
    a2.set_xlabel("time [s]")
    a2.set_ylabel("$m_u$ in the direction of motion [kg]")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=8)
    fig.suptitle(f"{scenario.name}: reflected mass without / with minimisation")
    return _save(fig, out)


def figures_for(scenario: Scenario, out_dir: Path) -> list[Path]:
    """Draw the figures for the Logs ``local_*.npz`` found in ``out_dir``."""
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
        return [plot_fig6(scenario, logs, out_dir / "local_fig6.png")]
    return [plot_fig5(scenario, logs, out_dir / "local_fig5.png")]
