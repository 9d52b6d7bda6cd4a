"""Waypoint poses: the task frame at every waypoint node (position and orientation equalities)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from planner.groups.base import ConstraintGroup, Nlp, Point, Rows

if TYPE_CHECKING:
    from planner.ocp import TaskOcp

TASK_POSE = "task pose"
"""The node output shared by the waypoint, tube and orientation groups:
:attr:`Point.task_pose_error`."""


class WaypointPose(ConstraintGroup):
    """Task pose error zero at the waypoint nodes (the segment ends)."""

    name = "waypoint"

    def node_outputs(self, ocp: TaskOcp, pt: Point) -> dict[str, Any]:
        return {TASK_POSE: pt.task_pose_error}

    def rows(self, ocp: TaskOcp, nlp: Nlp) -> list[Rows]:
        wp = nlp.waypoint_nodes
        return [
            Rows.at_nodes(
                "waypoint pose", TASK_POSE, nlp.pose_lo[:, wp], nlp.pose_hi[:, wp], points=wp
            )
        ]
