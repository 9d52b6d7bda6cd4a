"""Figures of an RCM run (matplotlib, Agg, atomic PNG writes).

* :func:`plot_rcm_error`: lateral RCM error (both cross-section components and the norm) and
  the force on the patient at the trocar over time, with the 0.1 mm tolerance; the tissue
  force when there is one.
* :func:`plot_rcm_path`: end-effector path vs reference in the task plane (the vertical
  plane through the trocar, world x-z) and the tracking error over time.

Both read the Log written by :func:`qpctrl.rcm.control.simulate` (``rcm_error``, series
``ee_*``, ``ref_*``, ``cmd_*``, ``trocar_force_n``, ``tissue_force_n``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safemotion_app.report.style import save_png  # noqa: E402

__all__ = ["plot_rcm_error", "plot_rcm_path"]


def _segment_marks(ax: Any, log: Any) -> None:
    for seg in log.segments:
        ax.axvline(seg.t0, color="0.85", lw=0.6, zorder=0)


def plot_rcm_error(log: Any, out: Path, title: str, tolerance_m: float = 1e-4) -> Path:
    """Lateral RCM error [mm] and trocar (and tissue) force [N] over time."""
    t = np.asarray(log.t)
    e = np.asarray(log.rcm_error) * 1e3
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax1.plot(t, e[:, 0], lw=1, label="$e_1$ (cross-section)")
    ax1.plot(t, e[:, 1], lw=1, label="$e_2$ (cross-section)")
    ax1.plot(t, np.linalg.norm(e, axis=1), color="k", lw=1.5, label="|e|")
    ax1.axhline(tolerance_m * 1e3, color="tab:red", ls="--", lw=1, label="tolerance 0.1 mm")
    ax1.set_ylabel("lateral RCM error [mm]")
    ax1.set_title(title)
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8, loc="upper right")
    _segment_marks(ax1, log)
    ax2.plot(
        t, log.series["trocar_force_n"], color="tab:purple", lw=1.2, label="body wall at the trocar"
    )
    if "tissue_force_n" in log.series and np.any(log.series["tissue_force_n"] > 0):
        ax2b = ax2.twinx()
        ax2b.plot(t, log.series["tissue_force_n"], color="tab:green", lw=1, label="tissue")
        ax2b.set_ylabel("tissue force [N]", color="tab:green")
        ax2b.legend(fontsize=8, loc="upper left")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("force on the patient at the trocar [N]", color="tab:purple")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8, loc="upper right")
    _segment_marks(ax2, log)
    return save_png(fig, out, dpi=130)


def plot_rcm_path(log: Any, out: Path, title: str, tissue_height_m: float | None = None) -> Path:
    """End-effector path vs reference (world x-z plane) and tracking error over time;
    ``tissue_height_m``: world z of a horizontal tissue surface to draw."""
    t = np.asarray(log.t)
    p = np.column_stack([log.series[k] for k in ("ee_x", "ee_y", "ee_z")])
    r = np.column_stack([log.series[k] for k in ("ref_x", "ref_y", "ref_z")])
    c = np.column_stack([log.series[k] for k in ("cmd_x", "cmd_y", "cmd_z")])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax1.plot(r[:, 0] * 1e3, r[:, 2] * 1e3, color="k", lw=2.5, alpha=0.35, label="reference")
    if np.max(np.abs(c - r)) > 1e-6:
        ax1.plot(
            c[:, 0] * 1e3,
            c[:, 2] * 1e3,
            color="tab:orange",
            lw=1,
            ls="--",
            label="commanded (compliant / force axis)",
        )
    ax1.plot(p[:, 0] * 1e3, p[:, 2] * 1e3, color="tab:blue", lw=1, label="end effector")
    if tissue_height_m is not None:
        ax1.axhline(tissue_height_m * 1e3, color="tab:green", lw=1, ls=":", label="tissue surface")
    ax1.set_xlabel("world x [mm]")
    ax1.set_ylabel("world z [mm]")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.set_title(title)
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    err = np.linalg.norm(p - r, axis=1) * 1e3
    ax2.semilogy(t, np.maximum(err, 1e-6), lw=1)
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("|p_ee - p_ref| [mm]")
    ax2.set_title("end-effector tracking error")
    ax2.grid(alpha=0.3, which="both")
    _segment_marks(ax2, log)
    return save_png(fig, out, dpi=130)
