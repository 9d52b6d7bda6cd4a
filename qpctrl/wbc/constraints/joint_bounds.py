"""Joint position, velocity and acceleration limits as viable bounds on q̈."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from qpctrl.wbc.constraints.base import BOUNDS, Constraint
from qpctrl.wbc.step import Ops, Rows, StepData

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController


class JointViabilityBounds(Constraint):
    """lb ≤ q̈ ≤ ub [rad/s²] from the joint limits, always satisfiable (Del Prete, RA-L 2018).

    Velocity: q̇ + q̈ dt within ±v_max. Position: q + q̇ T + ½ q̈ T² within [q_min, q_max]
    over the horizon T, but never asking for more deceleration than a (viability).
    Acceleration: |q̈| ≤ a. Then ub = min(a, velocity, max(position, −a)), lb the mirror,
    and ub ≥ lb (the box is never empty).

    Args:
        q_min, q_max: position limits [(n,)] [rad or m]; v_max: velocity limits [(n,)].
        a_max: acceleration bound a [(n,)] [rad/s²] (the controller's: scale · a_max).
        horizon: T [s]; dt: control period [s].
    """

    name = "joint_bounds"
    kind = BOUNDS

    def __init__(
        self,
        q_min: np.ndarray,
        q_max: np.ndarray,
        v_max: np.ndarray,
        a_max: np.ndarray,
        horizon: float,
        dt: float,
    ) -> None:
        super().__init__(len(q_min))
        self.q_min, self.q_max = np.asarray(q_min, float), np.asarray(q_max, float)
        self.v_max, self.a_max = np.asarray(v_max, float), np.asarray(a_max, float)
        self.horizon, self.dt = horizon, dt

    @classmethod
    def from_controller(cls, ctrl: QPTrackingController) -> list[Constraint]:
        lim, g = ctrl.robot.limits, ctrl.gains
        a = g.acceleration_scale * lim.a_max
        return [cls(lim.q_min, lim.q_max, lim.v_max, a, g.viability_horizon, ctrl.dt)]

    def _params(self) -> dict[str, Any]:
        return {"horizon": self.horizon}

    def rows(self, d: StepData, ops: Ops) -> Rows:
        T, dt = self.horizon, self.dt
        k = 2.0 / T**2
        a = ops.const(self.a_max)
        drift = d.q + T * d.qd  # where the joints go at q̈ = 0
        v_hi = ops.fmin(ops.const(self.v_max / dt) - d.qd / dt, a)
        v_lo = ops.fmax(ops.const(-self.v_max / dt) - d.qd / dt, -a)
        p_hi = ops.fmax(k * (ops.const(self.q_max) - drift), -a)
        p_lo = ops.fmin(k * (ops.const(self.q_min) - drift), a)
        ub, lb = ops.fmin(v_hi, p_hi), ops.fmax(v_lo, p_lo)
        return Rows(None, lb, ops.fmax(ub, lb))
