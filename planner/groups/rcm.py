"""Trocar scenarios: the tool shaft through the trocar (remote centre of motion) and the
insertion depth within its range."""

from __future__ import annotations

from typing import Any

import casadi as ca

from planner.groups.base import ConstraintGroup, GroupContext, Nlp, Point, Rows
from safemotion.rcm import RcmConstraint

RCM = "rcm"
"""Output (3,): lateral RCM error e(q) [m] (2) and insertion depth s(q) [m] (1) of
:class:`safemotion.rcm.RcmConstraint`."""

RCM_BAND = 5e-6
"""Half-width [m] of the lateral band where an equality is not used: half the checker's
0.01 mm."""


class TrocarRcm(ConstraintGroup):
    """Zero lateral error at every node but the waypoints, within :data:`RCM_BAND` at the
    waypoints and the check points, depth in ``[depth_min, depth_max]`` at the nodes.

    At the waypoints the pose equalities already fix the shaft: [J_rcm; J_task] has rank
    n − 1 there on both trocar robots, so an RCM equality on top is redundant (IPOPT's
    multipliers diverged). Between the nodes, equalities at every check point would
    over-determine the accelerations.
    """

    name = "rcm"
    point_rank = 1  # after the safety outputs in the point functions

    def active(self, ctx: GroupContext) -> bool:
        return ctx.sc.trocar is not None

    def _rcm(self, ctx: GroupContext, pt: Point) -> Any:
        def build() -> Any:
            assert ctx.sc.trocar is not None
            rc = RcmConstraint.from_trocar(ctx.robot, ctx.sc.trocar)
            e, depth, _ = rc.error_expr(pt.q)
            return ca.vertcat(e, depth)

        return pt.shared(RCM, build)

    def node_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        return {RCM: self._rcm(ctx, pt)}

    def mid_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        return {RCM: self._rcm(ctx, pt)}

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        tr = ctx.sc.trocar
        assert tr is not None
        wpk = nlp.waypoint_nodes
        eqk = [k for k in nlp.nodes if k not in set(wpk)]
        lat = "RCM lateral error"
        out = [
            Rows.at_nodes(lat, RCM, 0, 0, range(2), eqk),
            Rows.at_nodes(lat, RCM, -RCM_BAND, RCM_BAND, range(2), wpk),
            Rows.at_nodes("insertion depth", RCM, tr.depth_min, tr.depth_max, [2]),
        ]
        if nlp.has_checks:
            out.append(Rows.at_checks(lat, RCM, -RCM_BAND, RCM_BAND, range(2)))
        return out
