"""``path: line``: the task frame within ``tube_radius`` of the segment's line at every node."""

from __future__ import annotations

from typing import Any

from planner.groups.base import ConstraintGroup, GroupContext, Nlp, Point, Rows
from planner.groups.waypoint import TASK_POSE


class LineTube(ConstraintGroup):
    """Lateral distance within ``tube_radius`` and progress within [0, L] at the inner nodes
    (rows 0-2 of the task pose error; bounds: ``Nlp.pose_lo``, ``Nlp.pose_hi``)."""

    name = "tube"

    def active(self, ctx: GroupContext) -> bool:
        return ctx.sc.spec.task.path == "line"

    def node_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        return {TASK_POSE: pt.task_pose_error}

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        k = nlp.inner_nodes
        lo, hi = nlp.pose_lo[:3, k], nlp.pose_hi[:3, k]
        return [Rows.at_nodes("straight-line tube", TASK_POSE, lo, hi, range(3), k)]
