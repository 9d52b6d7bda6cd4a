"""``path: line``: the task frame within ``tube_radius`` of the segment's line at every node."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from planner.groups.base import ConstraintGroup, Nlp, Point, Rows
from planner.groups.waypoint import TASK_POSE

if TYPE_CHECKING:
    from planner.ocp import TaskOcp


class LineTube(ConstraintGroup):
    """Lateral distance within ``tube_radius`` and progress within [0, L] at the inner nodes
    (rows 0-2 of the task pose error; bounds from ``TaskOcp._node_references``)."""

    name = "tube"

    def active(self, ocp: TaskOcp) -> bool:
        return ocp.sc.spec.task.path == "line"

    def node_outputs(self, ocp: TaskOcp, pt: Point) -> dict[str, Any]:
        return {TASK_POSE: pt.task_pose_error}

    def rows(self, ocp: TaskOcp, nlp: Nlp) -> list[Rows]:
        k = nlp.inner_nodes
        lo, hi = nlp.pose_lo[:3, k], nlp.pose_hi[:3, k]
        return [Rows.at_nodes("straight-line tube", TASK_POSE, lo, hi, range(3), k)]
