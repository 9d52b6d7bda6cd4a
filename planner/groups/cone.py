"""``path: line``: the task frame's velocity in a cone of half-angle ``direction_cone`` around
the line direction, at the moving nodes and at the check points.

Without it the optimiser zig-zags inside the tube so that the direction of motion at the check
points is one of low reflected mass while between them it is not."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from planner.groups.base import ConstraintGroup, Nlp, Point, Rows

if TYPE_CHECKING:
    from planner.ocp import TaskOcp

CONE = "direction cone"


class DirectionCone(ConstraintGroup):
    """Four rows ``±e_i·v_t − tan(cone) d·v_t <= 0`` (lateral task velocity v_t against the
    velocity along the line d), off at the rest nodes (v = 0)."""

    name = "cone"

    def active(self, ocp: TaskOcp) -> bool:
        return ocp.sc.spec.task.path == "line"

    def _cone(self, ocp: TaskOcp, pt: Point) -> Any:
        def build() -> Any:
            Jt = ocp.robot.casadi.frame_jacobian_expr(pt.q, ocp.sc.task_frame)[:3, :]
            vt = Jt @ pt.v
            kc = float(np.tan(ocp.opt.direction_cone))
            along = ca.dot(pt.d, vt)
            return ca.vertcat(
                ca.dot(pt.e1, vt) - kc * along,
                -ca.dot(pt.e1, vt) - kc * along,
                ca.dot(pt.e2, vt) - kc * along,
                -ca.dot(pt.e2, vt) - kc * along,
            )

        return pt.shared(CONE, build)

    def node_outputs(self, ocp: TaskOcp, pt: Point) -> dict[str, Any]:
        return {CONE: self._cone(ocp, pt)}

    def mid_outputs(self, ocp: TaskOcp, pt: Point) -> dict[str, Any]:
        return {CONE: self._cone(ocp, pt)}

    def rows(self, ocp: TaskOcp, nlp: Nlp) -> list[Rows]:
        moving = np.ones(ocp.K, bool)
        moving[ocp.rest_nodes()] = False
        ck = np.flatnonzero(moving).tolist()
        out = [Rows.at_nodes("direction of motion (cone)", CONE, -np.inf, 0.0, points=ck)]
        if ocp.has_checks:
            out.append(Rows.at_checks("direction of motion (cone)", CONE, -np.inf, 0.0))
        return out
