"""The QP controller's hard constraints, one class per file, and their registry.

:data:`CONSTRAINTS` maps a name to a factory ``factory(controller) -> list[Constraint]``
(one safe-speed row per POI; no trocar row without a trocar); the controller builds its
constraint list from it, in this order (the order of the rows), when it is created.
Adding a constraint: a :class:`Constraint` subclass in ``qpctrl/wbc/constraints/<name>.py``
and one entry here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from qpctrl.wbc.constraints.base import BOUNDS, EQUALITY, INEQUALITY, Constraint
from qpctrl.wbc.constraints.joint_bounds import JointViabilityBounds
from qpctrl.wbc.constraints.safe_speed import SafeSpeed
from qpctrl.wbc.constraints.torque import TorqueLimits
from qpctrl.wbc.constraints.trocar import TrocarEquality

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController

ConstraintFactory = Callable[["QPTrackingController"], list[Constraint]]

CONSTRAINTS: dict[str, ConstraintFactory] = {
    "torque": TorqueLimits.from_controller,
    "safe_speed": SafeSpeed.from_controller,
    "joint_bounds": JointViabilityBounds.from_controller,
    "trocar": TrocarEquality.from_controller,
}

__all__ = [
    "BOUNDS",
    "CONSTRAINTS",
    "EQUALITY",
    "INEQUALITY",
    "Constraint",
    "JointViabilityBounds",
    "SafeSpeed",
    "TorqueLimits",
    "TrocarEquality",
]
