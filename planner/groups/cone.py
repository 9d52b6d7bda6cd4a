"""``path: line``: the task frame's velocity in a cone of half-angle ``direction_cone`` around
the line direction, at the moving nodes and at the check points.

Without it the optimiser zig-zags inside the tube so that the direction of motion at the check
points is one of low reflected mass while between them it is not."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from planner.groups.base import ConstraintGroup, GroupContext, Nlp, Point, Rows

CONE = "direction cone"


class DirectionCone(ConstraintGroup):
    """Four rows ``±e_i·v_t − tan(cone) d·v_t <= 0`` (lateral task velocity v_t against the
    velocity along the line d), off at the rest nodes (v = 0)."""

    name = "cone"

    def active(self, ctx: GroupContext) -> bool:
        return ctx.sc.spec.task.path == "line"

    def _cone(self, ctx: GroupContext, pt: Point) -> Any:
        def build() -> Any:
            Jt = ctx.robot.casadi.frame_jacobian_expr(pt.q, ctx.sc.task_frame)[:3, :]
            vt = Jt @ pt.v
            kc = float(np.tan(ctx.opt.direction_cone))
            along = ca.dot(pt.d, vt)
            return ca.vertcat(
                ca.dot(pt.e1, vt) - kc * along,
                -ca.dot(pt.e1, vt) - kc * along,
                ca.dot(pt.e2, vt) - kc * along,
                -ca.dot(pt.e2, vt) - kc * along,
            )

        return pt.shared(CONE, build)

    def node_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        return {CONE: self._cone(ctx, pt)}

    def mid_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        return {CONE: self._cone(ctx, pt)}

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        ck = nlp.moving_nodes
        out = [Rows.at_nodes("direction of motion (cone)", CONE, -np.inf, 0.0, points=ck)]
        if nlp.has_checks:
            out.append(Rows.at_checks("direction of motion (cone)", CONE, -np.inf, 0.0))
        return out
