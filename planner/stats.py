"""What a planner reports about its solve (:class:`PlanStats`), next to the Plan it returns.

The Plan's ``meta["planner_stats"]`` is ``PlanStats.to_json()``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

__all__ = ["PlanStats", "StartRecord"]


@dataclass(frozen=True)
class StartRecord:
    """One start of the OCP's multistart: its guess, IPOPT's outcome, the time [s] it took
    and its cycle time ``T_s`` [s]; ``feasible``: converged and every constraint group met."""

    guess: str
    status: str
    iterations: int
    solve_time_s: float
    T_s: float
    feasible: bool


@dataclass(frozen=True)
class PlanStats:
    """A planner's solve statistics.

    Attributes:
        solver: ``ipopt`` (or the scenario's NLP solver) or ``toppra``.
        status: the solver's status of the kept solution (toppra: ``ok``).
        solve_time_s: wall time of the whole plan (build, guesses, every start) [s].
        iterations: iterations of the kept start (toppra: its grid points).
        T_s: the cycle's motion time (segments only, no dwell) [s].
        durations_s: per segment [s].
        exposure: per segment and POI, the exposed faces (:func:`planner.ocp.exposure_table`).

    OCP only (None for toppra): ``safety`` (the safety curves were constraints),
    ``between_nodes``, ``refine`` (one record per dense check of ``between_nodes: refine``),
    ``build_time_s``, ``best_guess``, ``starts``, ``nodes_per_segment``, ``eval_time_s``
    (IPOPT's wall time per NLP function) [s], ``blocks`` (the detours solved first for the
    ``blocks`` start: segments, status, T_s, iterations, solve_time_s;
    :func:`planner.solve.detour_blocks`).
    """

    solver: str
    status: str
    solve_time_s: float
    iterations: int
    T_s: float
    durations_s: list[float]
    exposure: list[list[list[str]]]
    safety: bool | None = None
    between_nodes: str | None = None
    refine: list[dict[str, Any]] | None = None
    build_time_s: float | None = None
    best_guess: str | None = None
    starts: tuple[StartRecord, ...] | None = None
    nodes_per_segment: int | None = None
    eval_time_s: dict[str, float] | None = None
    blocks: list[dict[str, Any]] | None = None

    def to_json(self) -> dict[str, Any]:
        """The documented JSON (fields that do not apply to the planner left out)."""
        out = {k: v for k, v in dataclasses.asdict(self).items() if v is not None}
        if self.starts is not None:
            out["starts"] = [dataclasses.asdict(s) for s in self.starts]
        return out
