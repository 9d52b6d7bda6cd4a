"""Figures (PNG) of the kernel: safety curves (paper 1, Fig. 1), the reflected mass over a
self-motion (Fig. 2b) and over the (q_x, q3) grid of the linear axis (Fig. 6 upper).

Every figure states its axes with units, has a legend, and is written atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safemotion.io import atomic_path  # noqa: E402
from safemotion.safety import SafetyCurve  # noqa: E402
from safemotion.selfmotion import MassGrid, SelfMotion  # noqa: E402


def _save(fig: plt.Figure, out: Path) -> Path:
    out = Path(out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=130, bbox_inches="tight", format="png")
    plt.close(fig)
    return out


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
    return _save(fig, out)


def plot_self_motion(sm: SelfMotion, out: Path, title: str) -> Path:
    """m_u over Δq3 along one self-motion loop (like paper 1, Fig. 2b).

    Reachable samples in blue, samples outside the joint limits in red; minima green dots,
    maxima red dots.
    """
    fig, ax = plt.subplots(figsize=(7, 4.5))
    m_reach = np.where(sm.reachable, sm.m_u, np.nan)
    m_out = np.where(~sm.reachable, sm.m_u, np.nan)
    ax.plot(sm.dq3, m_reach, color="tab:blue", lw=2, label="reachable")
    ax.plot(sm.dq3, m_out, color="tab:red", lw=2, label="outside joint limits")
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
                label=f"{'minimum' if kind == 'min' else 'maximum'} (hollow: unreachable)",
            )
            for e in pts:
                if not e.reachable:
                    ax.scatter(
                        [e.dq3], [e.m_u_kg], s=60, facecolor="white", edgecolor=color, zorder=6
                    )
    ax.set_xlabel(r"$\Delta q_3 = q_3 - q_{3,0}$ [rad]")
    ax.set_ylabel("reflected mass $m_u$ [kg]")
    ax.set_xlim(0, 2 * np.pi)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, out)


def plot_mass_grid(grid: MassGrid, out: Path, title: str) -> Path:
    """m_u over (q_x, Δq3) for the linear-axis robot (like paper 1, Fig. 6 upper)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    mesh = ax.pcolormesh(grid.dq3, grid.qx, grid.m_u, shading="nearest", cmap="viridis")
    masked = np.where(grid.reachable, np.nan, 1.0)
    ax.contourf(grid.dq3, grid.qx, masked, levels=[0.5, 1.5], colors="none", hatches=["//"])
    fig.colorbar(mesh, ax=ax, label="reflected mass $m_u$ [kg]")
    ax.set_xlabel(r"$\Delta q_3$ [rad]")
    ax.set_ylabel("linear axis $q_x$ [m]")
    ax.set_title(title + " (hatched: outside joint limits)")
    return _save(fig, out)
