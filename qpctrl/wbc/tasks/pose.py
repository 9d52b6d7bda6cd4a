"""Task 1: the end-effector pose along the plan, with integral action."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from qpctrl.wbc.step import Cost, Ops, PlanSamples, StepData
from qpctrl.wbc.tasks.base import Task

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController


class PoseTask(Task):
    """J q̈ + J̇ q̇ = ẍ_ref + Kd (ẋ_ref − J q̇) + Kp e + Ki ∫e of the task frame (world,
    LOCAL_WORLD_ALIGNED; e = [p_ref − p; log3(R_ref Rᵀ)] [m; rad]).

    The integral of e (the task's memory, 6) is clamped at ±``i_clamp`` [m s; rad s] and
    held while the reference is frozen.

    Args:
        fid: task frame index.
        weight: w [-].
        kp, kd, ki: gains [1/s², 1/s, 1/s³] (stable for ki < kp·kd).
        i_clamp: integral clamp [m s, rad s].
        dt: control period [s].
    """

    name = "pose"
    ref_width = 18  # p (3), R (9, column-major), ẍ_ref + Kd ẋ_ref (6)
    state_size = 6

    def __init__(
        self, fid: int, weight: float, kp: float, kd: float, ki: float, i_clamp: float, dt: float
    ) -> None:
        super().__init__(weight, (fid,))
        self.fid, self.kp, self.kd, self.ki, self.dt = fid, kp, kd, ki, dt
        self.i_clamp = np.full(6, i_clamp)

    @classmethod
    def from_controller(cls, ctrl: QPTrackingController) -> list[Task]:
        g = ctrl.gains
        return [cls(ctrl.fid, g.w_ee, g.kp_ee, g.kd_ee, g.ki_ee, g.i_clamp, ctrl.dt)]

    def _params(self) -> dict[str, Any]:
        return {"fid": self.fid, "kp": self.kp, "kd": self.kd, "ki": self.ki}

    def reference(self, samples: PlanSamples) -> np.ndarray:
        p, R, v, a = samples.frame(self.fid)
        K = len(samples.t)
        return np.hstack((p, R.transpose(0, 2, 1).reshape(K, 9), a + self.kd * v))

    def cost(self, d: StepData, ops: Ops) -> Cost:
        fr, ref = d.frames[self.fid], d.ref[self.ref_slice]
        e = ops.vertcat(ref[:3] - fr.p, ops.log3(ops.reshape(ref[3:12], 3, 3) @ fr.R.T))
        e_int = d.state[self.state_slice]
        clamp = ops.const(self.i_clamp)
        integrated = ops.fmax(ops.fmin(e_int + e * self.dt, clamp), -clamp)
        e_int = ops.if_else(d.integrate, integrated, e_int)
        a_des = ref[12:18] + self.kp * e + self.ki * e_int - self.kd * (fr.J @ d.qd) - fr.acc
        cost = self.least_squares(fr.J, a_des, self.weight)
        cost.state = e_int
        return cost
