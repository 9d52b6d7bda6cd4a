"""The safe speed of one POI as a linear row on q̈."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from qpctrl.wbc.constraints.base import INEQUALITY, Constraint
from qpctrl.wbc.step import BIG, Ops, Rows, StepData

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController


class SafeSpeed(Constraint):
    """uᵀ (v + (Jv q̈ + J̇v q̇) dt) ≤ target [m/s] for POI ``index`` (one row), with u its
    direction of motion and target = max(margin · v_safe(m_u), ‖v‖ − a_rec dt): after a
    disturbance has pushed the POI above its limit, the recovery deceleration a_rec instead
    of an impossible return within one step. Linearised (direction and reflected mass change
    within the step; the checker checks exactly). No limit without a direction of motion or
    an exposed face.

    Args:
        index: the POI's position in the controller's POI list (``d.pois[index]``).
        margin: v ≤ margin · v_safe [-] (absorbs the linearisation).
        recovery_deceleration: a_rec [m/s²].
        dt: control period [s].
    """

    name = "safe_speed"
    kind = INEQUALITY

    def __init__(self, index: int, margin: float, recovery_deceleration: float, dt: float):
        super().__init__(1)
        self.index, self.margin, self.recovery, self.dt = index, margin, recovery_deceleration, dt

    @classmethod
    def from_controller(cls, ctrl: QPTrackingController) -> list[Constraint]:
        g = ctrl.gains
        return [
            cls(i, g.safety_margin, g.recovery_deceleration, ctrl.dt) for i in range(len(ctrl.pois))
        ]

    def _params(self) -> dict[str, Any]:
        return {"index": self.index, "margin": self.margin}

    def rows(self, d: StepData, ops: Ops) -> Rows:
        p, dt = d.pois[self.index], self.dt
        limited = ops.logic_and(p.active, p.v_safe < math.inf)
        target = ops.fmax(self.margin * p.v_safe, p.speed - self.recovery * dt)
        C = ops.if_else(limited, ops.row(p.f * dt), ops.zeros(1, d.qd.shape[0]))
        up = ops.if_else(limited, target - p.speed - dt * ops.dot(p.u, p.frame.acc[:3]), BIG)
        return Rows(C, ops.const([-BIG]), ops.vertcat(up))
