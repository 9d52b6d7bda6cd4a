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

    Velocity: q̇ + q̈ dt within ±v_max (one step; the realised q̈ follows the command closely
    as long as the disturbance observer is fast, see ``WBCGains.observer_time_constant``).
    Position: q + q̇ T + ½ q̈ T² within [q_min, q_max] over the horizon T, and the velocity
    after the step within the braking curve ±√(2 a_b d) at the distance d to the limit after
    the step at q̈ = 0 (the robot can still stop at the limit braking with a_b; the horizon
    bound alone is underdamped and lets a joint that runs ahead of its plan overshoot a limit
    the plan reaches), but never asking for more deceleration than a (viability).
    Acceleration: |q̈| ≤ a. Then ub = min(a, velocity, max(position, −a)), lb the mirror,
    and ub ≥ lb (the box is never empty).

    Args:
        q_min, q_max: position limits [(n,)] [rad or m]; v_max: velocity limits [(n,)].
        a_max: acceleration bound a [(n,)] [rad/s²] (the controller's: scale · a_max).
        horizon: T [s]; dt: control period [s].
        a_brake: the braking deceleration a_b of the braking curve [(n,)] [rad/s²]
            (the plan's a_max: below a, a margin for the realised q̈'s error).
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
        a_brake: np.ndarray | None = None,
    ) -> None:
        super().__init__(len(q_min))
        self.q_min, self.q_max = np.asarray(q_min, float), np.asarray(q_max, float)
        self.v_max, self.a_max = np.asarray(v_max, float), np.asarray(a_max, float)
        self.horizon, self.dt = horizon, dt
        self.a_brake = self.a_max if a_brake is None else np.asarray(a_brake, float)

    @classmethod
    def from_controller(cls, ctrl: QPTrackingController) -> list[Constraint]:
        lim, g = ctrl.robot.limits, ctrl.gains
        a = g.acceleration_scale * lim.a_max
        return [
            cls(
                lim.q_min,
                lim.q_max,
                lim.v_max,
                a,
                g.viability_horizon,
                ctrl.dt,
                g.braking_scale * lim.a_max,
            )
        ]

    def _params(self) -> dict[str, Any]:
        return {"horizon": self.horizon}

    def rows(self, d: StepData, ops: Ops) -> Rows:
        T, dt = self.horizon, self.dt
        k = 2.0 / T**2
        a = ops.const(self.a_max)
        drift = d.q + T * d.qd  # where the joints go at q̈ = 0
        vel_hi = ops.fmin((ops.const(self.v_max) - d.qd) / dt, a)
        vel_lo = ops.fmax((ops.const(-self.v_max) - d.qd) / dt, -a)
        # the braking curve: q̇ + q̈ dt within ±√(2 a_b d), d the distance after the step
        q_next = d.q + dt * d.qd
        two_ab = ops.const(2.0 * self.a_brake)
        zero = ops.const(np.zeros(self.n_rows))
        # (signed: past the limit, back towards it with the speed of the same curve)
        d_hi, d_lo = ops.const(self.q_max) - q_next, q_next - ops.const(self.q_min)
        v_hi = ops.sqrt(two_ab * ops.fmax(d_hi, zero)) - ops.sqrt(two_ab * ops.fmax(-d_hi, zero))
        v_lo = ops.sqrt(two_ab * ops.fmax(d_lo, zero)) - ops.sqrt(two_ab * ops.fmax(-d_lo, zero))
        b_hi, b_lo = (v_hi - d.qd) / dt, (-v_lo - d.qd) / dt
        p_hi = ops.fmax(ops.fmin(k * (ops.const(self.q_max) - drift), b_hi), -a)
        p_lo = ops.fmin(ops.fmax(k * (ops.const(self.q_min) - drift), b_lo), a)
        ub, lb = ops.fmin(vel_hi, p_hi), ops.fmax(vel_lo, p_lo)
        return Rows(None, lb, ops.fmax(ub, lb))
