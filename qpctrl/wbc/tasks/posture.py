"""Task 4: posture regularisation (joint damping)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from qpctrl.wbc.step import Cost, Ops, StepData
from qpctrl.wbc.tasks.base import Task

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController


class PostureTask(Task):
    """q̈ = −Kd q̇ [rad/s²]: damps what the higher tasks leave free.

    Args:
        weight: w [-].
        kd: damping gain [1/s].
    """

    name = "posture"

    def __init__(self, weight: float, kd: float) -> None:
        super().__init__(weight)
        self.kd = kd

    @classmethod
    def from_controller(cls, ctrl: QPTrackingController) -> list[Task]:
        return [cls(ctrl.gains.w_posture, ctrl.gains.kd_posture)]

    def _params(self) -> dict[str, Any]:
        return {"kd": self.kd}

    def cost(self, d: StepData, ops: Ops) -> Cost:
        n = d.qd.shape[0]
        return Cost(H=self.weight * ops.eye(n), g=(self.weight * self.kd) * d.qd)
