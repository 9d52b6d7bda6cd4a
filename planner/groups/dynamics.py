"""Exact double-integrator dynamics between the nodes (piecewise-constant acceleration)."""

from __future__ import annotations

from planner.groups.base import ConstraintGroup, GroupContext, Nlp, Rows


class Dynamics(ConstraintGroup):
    """``q_{k+1} = q_k + h q̇_k + h²/2 q̈_k`` and ``q̇_{k+1} = q̇_k + h q̈_k`` on every interval."""

    name = "dynamics"

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        Q, V, Hn, Ap = nlp.Q, nlp.V, nlp.Hn, nlp.Aphys
        q0, v0 = Q[:, :-1], V[:, :-1]
        return [
            Rows.of("dynamics (position)", Q[:, 1:] - (q0 + Hn * v0 + 0.5 * Hn**2 * Ap), 0, 0),
            Rows.of("dynamics (velocity)", V[:, 1:] - (v0 + Hn * Ap), 0, 0),
        ]
