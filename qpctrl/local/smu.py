"""Safe Motion Unit (paper 1, sec. II-C): time scaling of the reference so that every POI stays
at or below its safe speed for its current reflected mass in its direction of motion.

At every control step and for every POI:

1. its velocity if the reference ran at full rate: ``v_nom = J_poi J_task⁺ ξ_law`` (exactly
   ``ṡ_law · direction`` when the POI is the task frame's origin);
2. the reflected mass at the *current* configuration in that direction of motion,
   ``m_u(q, u)``, ``u = v_nom / |v_nom|``;
3. its safe speed ``v_safe = poi.safe_speed(m_u, R, v_nom)`` (the lowest curve of the exposed
   faces; ``inf`` if no face is exposed), the same definition the checker uses.

The rate of the path parameter is ``σ = min(1, min_poi margin · v_safe / |v_nom|)``: the path
is never bent, only traversed more slowly (:mod:`qpctrl.local.reference`). ``margin < 1`` (default
0.97) is the SMU's conservative offset of the paper ("the (conservative) permissible speed"):
it absorbs the tracking error of the impedance controller, whose actual speed lags and
overshoots the reference slightly.

Speeding up again is rate limited: the commanded path speed may rise by at most
``accel · dt`` per step (``accel`` = the scenario's nominal acceleration), so that a jump of the
safe speed (a lower mass, a face that stops being exposed) does not become a jump of the
reference velocity. Slowing down is never limited. Switched off (``enabled=False``) the unit
returns σ = 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from safemotion.model import LWA, RobotModel
from safemotion.reflected_mass import ReflectedMass
from safemotion.safety import POI


@dataclass
class SmuOutput:
    """σ and, per POI, what the unit believed: ``v`` (3,), ``m_u`` [kg], ``v_safe`` [m/s]."""

    sigma: float
    poi: dict[str, dict[str, object]]
    binding: bool


class SafeMotionUnit:
    """Velocity scaling of a reference for a set of POIs.

    Args:
        robot: the controller's model.
        pois: the points of interest.
        task_frame: the frame the reference moves.
        rm: reflected-mass evaluator (link side or with armature, as the scenario says).
        margin: fraction of the safe speed the unit commands at most [-].
        accel: largest increase of the path speed per second [m/s²].
        dt: control period [s].
        enabled: False: σ = 1 always.
    """

    def __init__(
        self,
        robot: RobotModel,
        pois: list[POI],
        task_frame: str,
        rm: ReflectedMass,
        margin: float = 0.97,
        accel: float = 2.0,
        dt: float = 1e-3,
        enabled: bool = True,
    ):
        self.robot, self.pois, self.rm = robot, list(pois), rm
        self.task_frame = task_frame
        self.margin, self.accel, self.dt, self.enabled = margin, accel, dt, enabled
        self.model = robot.model
        self.data = self.model.createData()
        self.task_fid = robot.frame_id(task_frame)
        self.poi_fids = [robot.frame_id(p.frame) for p in self.pois]
        self.sdot_prev = 0.0

    def __repr__(self) -> str:
        return (
            f"SafeMotionUnit(pois={[p.name for p in self.pois]}, margin={self.margin}, "
            f"enabled={self.enabled})"
        )

    def reset(self) -> None:
        self.sdot_prev = 0.0

    def scale(
        self,
        q: np.ndarray,
        twist_law: np.ndarray,
        sdot_law: float,
        new_segment: bool = False,
        task_jacobian: np.ndarray | None = None,
        task_rotation: np.ndarray | None = None,
    ) -> SmuOutput:
        """σ for the next step given the reference twist at full rate ``twist_law`` (6,).

        ``task_jacobian`` (6, n) and ``task_rotation`` (3, 3): the task frame's at q, if the
        caller has them (the controller's model update); computed here otherwise.
        """
        if new_segment:
            self.sdot_prev = 0.0
        info: dict[str, dict[str, object]] = {}
        sigma = 1.0
        binding = False
        v_law = twist_law[:3]
        speed_law = math.sqrt(float(v_law @ v_law))
        if speed_law > 1e-9:
            model, data = self.model, self.data
            qd_ref = None
            for poi, fid in zip(self.pois, self.poi_fids, strict=True):
                if fid == self.task_fid:
                    v = v_law.copy()
                    if task_jacobian is not None and task_rotation is not None:
                        J, R = task_jacobian, task_rotation
                    else:
                        J = pin.computeFrameJacobian(model, data, q, fid, LWA)  # sets oMf
                        R = data.oMf[fid].rotation
                else:
                    if qd_ref is None:
                        Jt = task_jacobian
                        if Jt is None:
                            Jt = pin.computeFrameJacobian(model, data, q, self.task_fid, LWA)
                        qd_ref = np.linalg.lstsq(Jt, twist_law, rcond=None)[0]
                    J = pin.computeFrameJacobian(model, data, q, fid, LWA)
                    R = data.oMf[fid].rotation
                    v = J[:3] @ qd_ref
                sp = math.sqrt(float(v @ v))
                if sp < 1e-9:
                    info[poi.name] = {"v": v, "m_u": math.nan, "v_safe": math.inf}
                    continue
                f = (v / sp) @ J[:3]
                y = pin.aba(self.rm.model, self.rm.data, q, self.rm._zero, f)
                m_u = 1.0 / float(f @ y)
                vs = poi.safe_speed(m_u, R, v)
                info[poi.name] = {"v": v, "m_u": m_u, "v_safe": vs}
                if math.isfinite(vs):
                    s_i = self.margin * vs / sp
                    if s_i < sigma:
                        sigma, binding = s_i, True
        if not self.enabled:
            self.sdot_prev = sdot_law
            return SmuOutput(1.0, info, False)
        # rate-limit speeding up: commanded path speed sigma * sdot_law
        if sdot_law > 1e-9:
            cap = (self.sdot_prev + self.accel * self.dt) / sdot_law
            if sigma > cap:
                sigma = max(cap, 0.0)
        sigma = min(max(sigma, 0.0), 1.0)
        self.sdot_prev = sigma * sdot_law
        return SmuOutput(sigma, info, binding)
