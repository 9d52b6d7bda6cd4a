"""The OCP's constraint groups (:class:`~planner.groups.base.ConstraintGroup`), one per file.

:data:`DEFAULT_GROUPS` is the registry: :class:`planner.ocp.TaskOcp` builds every active group
in this order (the order of ``g``); ``OcpOptions.extra_groups`` appends groups for one OCP.
Adding a group: a subclass of :class:`ConstraintGroup` in a new file here, and its class in
:data:`DEFAULT_GROUPS`.
"""

from __future__ import annotations

from planner.groups.base import ConstraintGroup, GroupContext, Nlp, Point, Rows
from planner.groups.cone import DirectionCone
from planner.groups.dynamics import Dynamics
from planner.groups.limits import MidpointPositionLimits
from planner.groups.lock import LockedNullSpace
from planner.groups.orientation import OrientationHold
from planner.groups.periodic import Periodic
from planner.groups.rcm import TrocarRcm
from planner.groups.safety import Safety
from planner.groups.torque import TorqueLimits
from planner.groups.tube import LineTube
from planner.groups.waypoint import WaypointPose

__all__ = [
    "DEFAULT_GROUPS",
    "ConstraintGroup",
    "GroupContext",
    "Nlp",
    "Point",
    "Rows",
    "default_groups",
]

DEFAULT_GROUPS: tuple[type[ConstraintGroup], ...] = (
    Dynamics,
    Periodic,
    TorqueLimits,
    WaypointPose,
    LineTube,
    OrientationHold,
    MidpointPositionLimits,
    LockedNullSpace,
    DirectionCone,
    TrocarRcm,
    Safety,
)


def default_groups() -> list[ConstraintGroup]:
    """One instance of every registered group, in registration order."""
    return [cls() for cls in DEFAULT_GROUPS]
