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

    Velocity: q̇ + q̈ T_v within ±v_max: the velocity approaches its limit with the time
    constant T_v (≥ dt), not in one step. The realised q̈ lags the commanded one on a robot
    with rotor inertia the model does not know (the disturbance observer feeds the unmodelled
    ``armature · q̈`` back one filtered step late; on the iiwa's joint7 the armature is ~10×
    the link inertia): a one-step bound is met by the command and overshot by the robot.
    With the lag prediction T_a > 0 the bound reads v = q̇ + T_a q̈_r (q̈_r the last step's
    realised q̈, only its part towards the limit): off by default, see ``WBCGains``.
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
        velocity_time_constant: T_v [s] (at least dt: 0 is the one-step bound).
        velocity_lag: T_a [s] (0: off).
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
        velocity_time_constant: float = 0.0,
        velocity_lag: float = 0.0,
        a_brake: np.ndarray | None = None,
    ) -> None:
        super().__init__(len(q_min))
        self.q_min, self.q_max = np.asarray(q_min, float), np.asarray(q_max, float)
        self.v_max, self.a_max = np.asarray(v_max, float), np.asarray(a_max, float)
        self.horizon, self.dt = horizon, dt
        self.t_v = max(float(velocity_time_constant), dt)
        self.t_a = float(velocity_lag)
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
                g.velocity_time_constant,
                g.velocity_lag,
                g.braking_scale * lim.a_max,
            )
        ]

    def _params(self) -> dict[str, Any]:
        return {"horizon": self.horizon, "t_v": self.t_v, "t_a": self.t_a}

    def rows(self, d: StepData, ops: Ops) -> Rows:
        T, dt, t_v = self.horizon, self.dt, self.t_v
        k = 2.0 / T**2
        a = ops.const(self.a_max)
        drift = d.q + T * d.qd  # where the joints go at q̈ = 0
        # the velocity where the joint is heading: q̇ + T_a q̈_realised (the last step's)
        v_up = v_down = d.qd
        if self.t_a > 0 and d.qd_prev is not None:
            dv = (self.t_a / dt) * (d.qd - d.qd_prev)
            zero_v = ops.const(np.zeros(self.n_rows))
            v_up, v_down = d.qd + ops.fmax(dv, zero_v), d.qd + ops.fmin(dv, zero_v)
        vel_hi = ops.fmin((ops.const(self.v_max) - v_up) / t_v, a)
        vel_lo = ops.fmax((ops.const(-self.v_max) - v_down) / t_v, -a)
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
