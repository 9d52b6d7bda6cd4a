"""The trocar (remote centre of motion) as an equality on q̈."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from qpctrl.wbc.constraints.base import EQUALITY, Constraint
from qpctrl.wbc.step import Ops, Rows, StepData
from safemotion.rcm import RcmConstraint, lateral_terms

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController


class TrocarEquality(Constraint):
    """J_rcm q̈ = Kp e + Kd ė − J̇_rcm q̇ (2 rows): the shaft's lateral error e [(2,)] [m] at
    the trocar (``safemotion.rcm``; ė = −J_rcm q̇) follows ë = −Kp e − Kd ė, with the
    correction saturated at ``max_correction`` so that a plan that starts off the trocar is
    pulled onto it instead of made infeasible by one huge demand.

    Args:
        rcm: the trocar constraint of the robot.
        kp, kd: gains [1/s², 1/s]; max_correction: [m/s²].
    """

    name = "trocar"
    kind = EQUALITY

    def __init__(self, rcm: RcmConstraint, kp: float, kd: float, max_correction: float):
        super().__init__(2, (rcm.fid,))
        self.rcm, self.kp, self.kd, self.max_correction = rcm, kp, kd, max_correction

    @classmethod
    def from_controller(cls, ctrl: QPTrackingController) -> list[Constraint]:
        if ctrl.rcm is None:
            return []
        g = ctrl.gains
        return [cls(ctrl.rcm, g.kp_rcm, g.kd_rcm, g.rcm_max_correction)]

    def _params(self) -> dict[str, Any]:
        return {"fid": self.rcm.fid, "kp": self.kp, "kd": self.kd}

    def rows(self, d: StepData, ops: Ops) -> Rows:
        fr, rc, qd = d.frames[self.rcm.fid], self.rcm, d.qd
        p_t, B = ops.const(rc.position), ops.const(rc.B)
        Jv, Jw = fr.J[:3, :], fr.J[3:, :]
        e, _, J_r = lateral_terms(fr.p, fr.R, Jv, Jw, p_t, B, ops.const(rc.axis), ops.skew)
        corr = self.kp * e - self.kd * (J_r @ qd)
        norm = ops.sqrt(ops.dot(corr, corr))
        corr = corr * (self.max_correction / ops.fmax(norm, self.max_correction))
        # J̇_rcm q̇ (RcmConstraint.jdot_qdot_from_data): Bᵀ Rᵀ (a_o + α × r − ω × (v_o + w))
        r = p_t - fr.p
        v_o, w_ = Jv @ qd, Jw @ qd
        w = v_o + ops.cross(w_, r)
        acc = fr.acc
        jdot = B.T @ (fr.R.T @ (acc[:3] + ops.cross(acc[3:], r) - ops.cross(w_, v_o + w)))
        return Rows(J_r, corr - jdot)
