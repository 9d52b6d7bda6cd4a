"""``orientation: hold``: the task frame within ``orientation_tolerance`` of the line's
orientation at its own progress, at every inner node."""

from __future__ import annotations

from typing import Any

from planner.groups.base import ConstraintGroup, GroupContext, Nlp, Point, Rows
from planner.groups.waypoint import TASK_POSE


class OrientationHold(ConstraintGroup):
    """Rows 3-5 (sine-vector orientation error) of the task pose error at the inner nodes."""

    name = "orientation"

    def active(self, ctx: GroupContext) -> bool:
        return ctx.sc.spec.task.orientation == "hold"

    def node_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        return {TASK_POSE: pt.task_pose_error}

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        k = nlp.inner_nodes
        lo, hi = nlp.pose_lo[3:, k], nlp.pose_hi[3:, k]
        return [Rows.at_nodes("orientation hold", TASK_POSE, lo, hi, range(3, 6), k)]
