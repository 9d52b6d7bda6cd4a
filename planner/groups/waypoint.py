"""Waypoint poses: the task frame at every waypoint node (position and orientation equalities)."""

from __future__ import annotations

from typing import Any

from planner.groups.base import ConstraintGroup, GroupContext, Nlp, Point, Rows

TASK_POSE = "task pose"
"""The node output shared by the waypoint, tube and orientation groups:
:attr:`Point.task_pose_error`."""


class WaypointPose(ConstraintGroup):
    """Task pose error zero at the waypoint nodes (the segment ends). In a cycle
    (``Scenario.is_cycle``) the last node is left out: the ``periodic`` group makes its
    configuration the first node's, whose pose is held here, and six rows implied by others
    would make the constraint Jacobian rank-deficient (IPOPT then regularises every KKT
    system and crawls)."""

    name = "waypoint"

    def node_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        return {TASK_POSE: pt.task_pose_error}

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        wp = [k for k in nlp.waypoint_nodes if k != nlp.closing_node]
        return [
            Rows.at_nodes(
                "waypoint pose", TASK_POSE, nlp.pose_lo[:, wp], nlp.pose_hi[:, wp], points=wp
            )
        ]
