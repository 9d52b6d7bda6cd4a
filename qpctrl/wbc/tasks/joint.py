"""Task 2: joint-space tracking of the plan (keeps the plan's null-space posture)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from qpctrl.wbc.step import Cost, Ops, PlanSamples, StepData
from qpctrl.wbc.tasks.base import Task

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController


class JointTask(Task):
    """q̈ = q̈_ref + Kp (q_ref − q) + Kd (q̇_ref − q̇) [rad/s²] (feed-forward plus PD).

    Args:
        weight: w [-].
        kp, kd: gains [1/s², 1/s].
    """

    name = "joint"

    def __init__(self, weight: float, kp: float, kd: float, n: int) -> None:
        super().__init__(weight)
        self.kp, self.kd = kp, kd
        self.ref_width = n  # q̈_ref + Kp q_ref + Kd q̇_ref (n)

    @classmethod
    def from_controller(cls, ctrl: QPTrackingController) -> list[Task]:
        g = ctrl.gains
        return [cls(g.w_joint, g.kp_joint, g.kd_joint, ctrl.robot.n)]

    def _params(self) -> dict[str, Any]:
        return {"kp": self.kp, "kd": self.kd}

    def reference(self, samples: PlanSamples) -> np.ndarray:
        return samples.qdd + self.kp * samples.q + self.kd * samples.qd

    def cost(self, d: StepData, ops: Ops) -> Cost:
        a_des = d.ref[self.ref_slice] - self.kp * d.q - self.kd * d.qd
        return Cost(H=self.weight * ops.eye(self.ref_width), g=-self.weight * a_des)
