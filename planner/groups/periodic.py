"""A cycle returns to where it started: the last node's configuration (and velocity) equal the
first's, so the plan can be run again and again (``Scenario.is_cycle``: the sequence closes and
``task.periodic`` is true)."""

from __future__ import annotations

from planner.groups.base import ConstraintGroup, GroupContext, Nlp, Rows


class Periodic(ConstraintGroup):
    """``q_{K-1} = q_0`` and, unless the robot rests at both (both fixed at 0 by the bounds:
    a second row would be linearly dependent), ``q̇_{K-1} = q̇_0``.

    The waypoint equalities alone fix only the task frame's pose at the closing waypoint; a
    redundant arm reaches it in a one-parameter family of postures, and a free-time optimum
    ends the cycle in whichever one is fastest to reach."""

    name = "periodic"

    def active(self, ctx: GroupContext) -> bool:
        return ctx.sc.is_cycle

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        Q, V = nlp.Q, nlp.V
        first, last = nlp.first_node, nlp.last_node
        out = [Rows.of("periodic (position)", Q[:, last] - Q[:, first], 0, 0)]
        if not (first in nlp.rest_nodes and last in nlp.rest_nodes):
            out.append(Rows.of("periodic (velocity)", V[:, last] - V[:, first], 0, 0))
        return out
