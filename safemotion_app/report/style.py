"""What every figure shares: the colour of each run, the atomic PNG writer and the series of
the runs. Imports no matplotlib itself (the 3D view and the commands that load it need none)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from safemotion.artifacts import Log, Plan
from safemotion.io import atomic_path
from safemotion.metrics import CheckSeries, series
from safemotion.scenario import Scenario

COLOURS: dict[str, str] = {
    # the comparison's labels (safemotion_app.compare)
    "nominal": "black",
    "smu": "tab:blue",
    "smu+massmin": "tab:green",
    "toppra+qp": "tab:orange",
    "ocp+qp": "tab:red",
    # the local scheme's own Logs (safemotion local)
    "local_nominal": "black",
    "local_smu": "tab:blue",
    "local_smu+massmin_potential": "tab:green",
    "local_smu+massmin_gradient": "tab:olive",
}
"""Matplotlib colour of a run, by label."""


def save_png(fig: Any, out: Path, *, dpi: int = 120, pad_inches: float | None = None) -> Path:
    """Write ``fig`` to ``out`` (PNG, tight bounding box) atomically, close it; ``out``."""
    import matplotlib.pyplot as plt  # the figure modules chose the Agg backend

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    extra = {} if pad_inches is None else {"pad_inches": pad_inches}
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format="png", **extra)
    plt.close(fig)
    return out


def checked(
    scenario: Scenario,
    artifacts: Mapping[str, Plan | Log],
    given: Mapping[str, CheckSeries] | None = None,
) -> dict[str, CheckSeries]:
    """The checker's series of each artifact, by label: taken from ``given`` (what a run
    carries), computed only for the labels it lacks (artifacts read from files)."""
    given = given or {}
    return {k: given[k] if k in given else series(scenario, a) for k, a in artifacts.items()}
