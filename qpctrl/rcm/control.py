"""Cartesian control through the trocar with the RCM Jacobian of From et al. (§5), in MuJoCo.

Three controllers share one structure (the paper's Fig. 3-5):

1. a Cartesian law in the end-effector frame gives a desired body twist ``V_e`` [v; ω];
2. the RCM Jacobian maps it to the new variables ``u = (v1, v2, v_z, ω_z, q̇7, q̇8)``
   (inverse of eq. 39), then eq. 40 gives the robot twist ``V_r`` of the last link and the
   wrist rates, which by construction give zero lateral velocity at the entry point;
3. the "standard low-level robot controller": joint rates from ``V_r`` through the arm's
   body Jacobian (inverse for the 6-DoF UR5, pseudo-inverse plus a null-space posture pull
   for the 7-DoF Panda), integrated into a joint reference and tracked by a computed-torque
   joint servo (``τ = RNEA(q, q̇, q̈_ff + K_d (q̇_d - q̇) + K_p (q_d - q))``,
   ``K_p = ω²``, ``K_d = 2ω``, ``ω = joint_bandwidth``).

Controllers (``CONTROLLERS``):

* ``position`` (§5.1, eq. 49, Fig. 3): ``V_e = V_d + K (x_d ⊖ x)``, the outer position loop
  the paper asks for in trajectory following (position and orientation, gain ``ee_gain``).
* ``impedance`` (§5.3, eq. 50, Fig. 5): a compliant frame ``F_c = F_d + p_dc`` with
  ``M_c p̈_dc + D_c ṗ_dc + K_c p_dc = F_e`` (translational, world; the memory the paper asks
  for is the integrated state ``p_dc``, ``ṗ_dc``), tracked by the same stiff loop. Orientation
  stays stiff (eq. 50 is written for positions).
* ``hybrid`` (§5.2, Fig. 4): along the force axis ``n`` (default: the tissue normal)
  explicit force control, ``v_n = -(k_f e_F + k_i ∫ e_F)``, ``e_F = F_d - nᵀF``, motion
  control in the orthogonal directions and in orientation. Force control is selected where
  the reference lies inside the tissue (the task asks for contact there: the natural
  constraint); elsewhere the controller is the position controller.

Decisions (where the paper is silent):

* ``J_ep^m`` has rank 5 for this wrist (see :mod:`safemotion.rcm`): the inverse is the
  weighted pseudo-inverse :meth:`~safemotion.rcm.PaperRcm.solve`; the one self-motion of the
  wrist (three parallel pivots) is used to keep ``q7 ≈ q8`` (``wrist_balance_gain``), which
  keeps both wrist joints farthest from their limits. The twist component the wrist cannot
  produce is logged (``twist_residual``).
* Drift: eq. 40 gives zero lateral entry-point velocity only in continuous time; the lateral
  error measured from forward kinematics is fed back as a lateral entry-point velocity
  ``rcm_gain · e`` added to ``v_x^r, v_y^r`` (eq. 7: it moves the entry point and nothing
  else to first order).
* Force sensing: an ideal distal force sensor at the end effector (the tissue force of the
  previous simulation step, :class:`qpctrl.sim.bodywall.TissueSurface`); it does not see the
  body wall.
* The wrist reference is clipped at the joint limits; every clipping is an event
  ``wrist_limit`` (and the tracking error shows it): never a silent wrong answer.
* Wrist drives: the catalogue's wrist links weigh grams (q7 axis inertia ~1e-6 kg m²), so a
  bandwidth-scaled computed-torque servo would hold them with ~0.004 N m/rad and the tissue
  force would fold the wrist. Real instrument wrists are cable-driven by geared motors in
  the instrument base; their reflected rotor inertia :data:`WRIST_ARMATURE` is added to the
  wrist joints in the simulation *and* in the servo's inverse dynamics (a known, documented
  drive property, not a mismatch). The checker's reflected mass stays link side.
* The joint reference's feed-forward acceleration (a backward difference of the joint-rate
  command) is clipped to the joint acceleration limits: a step in the Cartesian command
  (a contact phase that ends) must not become a torque spike.
* Hybrid force loop: ``k_f``, ``k_i`` are tuned for tissue of about 500 N/m (force-loop
  ``ω ≈ sqrt(K k_i)``, ``2ζω ≈ K k_f``); when force control ends, the commanded position
  along ``n`` returns to the reference with the time constant ``release_time``.
* A simulation that diverges (MuJoCo resets its state) raises :class:`RcmError`.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from qpctrl.sim.simulator import StepOutput
from safemotion.artifacts import Log, Segment
from safemotion.exceptions import RcmError, unknown_choice
from safemotion.model import RobotModel
from safemotion.path import TimeLaw, task_lines
from safemotion.rcm import LOCAL, PaperRcm, RcmConstraint, RcmState, rcm_ik
from safemotion.scenario import Scenario

__all__ = [
    "CONTROLLERS",
    "run",
    "WRIST_ARMATURE",
    "RcmController",
    "RcmGains",
    "RcmHybridController",
    "RcmImpedanceController",
    "RcmPath",
    "RcmRun",
    "make_controller",
    "rcm_summary",
    "simulate",
    "waypoint_configurations",
]

CONTROLLERS: tuple[str, ...] = ("position", "impedance", "hybrid")
#: Reflected rotor inertia of each cable-driven wrist joint [kg m²] (module docstring).
WRIST_ARMATURE: float = 1e-3

ForceSensor = Callable[[], np.ndarray]


@dataclass(frozen=True)
class RcmGains:
    """Gains of the RCM controllers (fields of ``controller.rcm``, units in the scenario
    reference of :mod:`safemotion.scenario`)."""

    ee_gain: float = 20.0
    rcm_gain: float = 100.0
    joint_bandwidth: float = 60.0
    wrist_balance_gain: float = 2.0
    posture_gain: float = 1.0
    length_scale: float = 0.05
    impedance_stiffness: float = 300.0
    impedance_damping: float = 40.0
    impedance_mass: float = 1.0
    hybrid_force: float = 2.0
    force_gain: float = 0.03
    force_integral_gain: float = 0.3
    force_axis: tuple[float, float, float] | None = None

    @classmethod
    def from_spec(cls, spec: Any) -> RcmGains:
        if spec is None:
            return cls()
        values = {k: getattr(spec, k) for k in cls.__dataclass_fields__ if hasattr(spec, k)}
        if values.get("force_axis") is not None:
            values["force_axis"] = tuple(float(x) for x in values["force_axis"])
        return cls(**values)


# ------------------------------------------------------------------------------------------
# Reference
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PathSample:
    """Reference at one time: pose, world linear and angular velocity, segment index."""

    p: np.ndarray
    R: np.ndarray
    v: np.ndarray
    w: np.ndarray
    segment: int


class _FastLaw:
    """:class:`safemotion.path.TimeLaw` with its derived constants precomputed (the same
    equations; the control loop evaluates it every step). Tested against ``TimeLaw.at``."""

    __slots__ = ("L", "vc", "ta", "T", "w", "s_ramp")

    def __init__(self, law: TimeLaw) -> None:
        self.L = law.length
        self.vc, self.ta, self.T = law.cruise_speed, law.ramp_time, law.duration
        self.w = math.pi / self.ta if self.ta > 0 else 0.0
        self.s_ramp = 0.5 * self.vc * self.ta

    def _ramp(self, tau: float) -> tuple[float, float]:
        wt = self.w * tau
        return 0.5 * self.vc * (tau - math.sin(wt) / self.w), 0.5 * self.vc * (1 - math.cos(wt))

    def at(self, t: float) -> tuple[float, float]:
        """(s [m], ṡ [m/s]) at t [s]."""
        if self.L == 0:
            return 0.0, 0.0
        t = min(max(t, 0.0), self.T)
        if t <= self.ta:
            return self._ramp(t)
        if t >= self.T - self.ta:
            s, sd = self._ramp(self.T - t)
            return self.L - s, sd
        return self.s_ramp + self.vc * (t - self.ta), self.vc


class RcmPath:
    """The scenario's straight-line task as a function of time (stateless).

    ``rest_at_waypoints: true``: each segment runs its own rest-to-rest time law
    (:class:`safemotion.path.TimeLaw`), followed by ``dwell`` seconds of rest.
    ``false``: one time law over the whole polyline (arc length), through the corners.
    Segments of the Log span the motion of each line (``t0``..``t1``, dwell excluded).
    """

    def __init__(self, scenario: Scenario) -> None:
        task = scenario.spec.task
        self.lines = task_lines(scenario)
        self.names = list(scenario.segments)
        # per line: start, displacement, length, start rotation, rotation vector, direction,
        # angular rate per metre (precomputed: the control loop evaluates this every step)
        self._geo = [
            (
                ln.start.translation.copy(),
                ln.end.translation - ln.start.translation,
                ln.length,
                ln.start.rotation.copy(),
                ln.rotation_vector,
                ln.direction,
                ln.angular_rate(),
            )
            for ln in self.lines
        ]
        v, acc = float(scenario.nominal_speed), float(scenario.nominal_acceleration)
        self.rest = bool(task.rest_at_waypoints)
        dwell = float(task.dwell)
        self.segments: list[Segment] = []
        self._t0: list[float] = []
        if self.rest:
            self.laws = [TimeLaw(ln.length, v, acc) for ln in self.lines]
            self._fast = [_FastLaw(law) for law in self.laws]
            t = 0.0
            for (a, b), law in zip(self.names, self.laws, strict=True):
                self._t0.append(t)
                self.segments.append(Segment.between(a, b, t, t + law.duration))
                t += law.duration + dwell
            self.duration = t - dwell
        else:
            self.cum = np.r_[0.0, np.cumsum([ln.length for ln in self.lines])]
            self._cum_list = [float(c) for c in self.cum]
            self.law = TimeLaw(float(self.cum[-1]), v, acc)
            self._fast_all = _FastLaw(self.law)
            self.duration = self.law.duration
            times = [self._time_at_s(s) for s in self.cum]
            for i, (a, b) in enumerate(self.names):
                self.segments.append(Segment.between(a, b, times[i], times[i + 1]))

    def _time_at_s(self, s: float) -> float:
        lo, hi = 0.0, self.law.duration
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if self.law.at(mid)[0] < s:
                lo = mid
            else:
                hi = mid
        return hi

    def at(self, t: float) -> PathSample:
        if self.rest:
            i = max(0, bisect.bisect_right(self._t0, t) - 1)
            s, sd = self._fast[i].at(t - self._t0[i])
        else:
            s_tot, sd = self._fast_all.at(t)
            i = min(max(bisect.bisect_right(self._cum_list, s_tot) - 1, 0), len(self.lines) - 1)
            s = s_tot - self._cum_list[i]
        p0, dp, L, R0, rv, d, w = self._geo[i]
        lam = min(max(s / L, 0.0), 1.0) if L > 0 else 0.0
        return PathSample(p=p0 + lam * dp, R=R0 @ pin.exp3(lam * rv), v=d * sd, w=w * sd, segment=i)


# ------------------------------------------------------------------------------------------
# Controllers
# ------------------------------------------------------------------------------------------


class RcmController:
    """Position control through the inverse RCM Jacobian (eq. 49, Fig. 3) with an outer
    position loop; :class:`RcmImpedanceController` and :class:`RcmHybridController` change
    only the Cartesian law (module docstring).

    Args:
        robot: a robot built like ``ur5_rcm`` (shaft, wrist, ee; wrist joints about x).
        rcm: the trocar constraint (lateral error, insertion range).
        path: the reference.
        gains: the gains.
        frame: end-effector frame that follows the reference (``ee``).
        q_posture: posture of a redundant arm (null-space pull), default ``robot.q_home``.
        force_sensor: callable returning the world force [N] on the end effector.
    """

    name = "rcm_position"

    def __init__(
        self,
        robot: RobotModel,
        rcm: RcmConstraint,
        path: RcmPath,
        gains: RcmGains | None = None,
        frame: str = "ee",
        q_posture: np.ndarray | None = None,
        force_sensor: ForceSensor | None = None,
        tissue: Any = None,
    ) -> None:
        self.robot = robot
        self.rcm = rcm
        self.paper = PaperRcm(robot, rcm.position, ee_frame=frame)
        self.path = path
        self.gains = gains or RcmGains()
        self.frame = frame
        self.fid_e = robot.frame_id(frame)
        self.q_posture = robot.q_home.copy() if q_posture is None else np.asarray(q_posture, float)
        self.force_sensor = force_sensor
        self.tissue = tissue
        self.segments: list[Segment] = list(path.segments)
        self.events: list[dict[str, Any]] = []
        self.qp_status_names: dict[int, str] = {}
        self.data = robot.model.createData()
        self.arm = np.array(self.paper.arm)
        self.iw = np.array([self.paper.i7, self.paper.i8])
        self.redundant = len(self.arm) > 6
        w = self.gains.joint_bandwidth
        self.kp, self.kd = w * w, 2.0 * w
        self.lo, self.hi = robot.limits.q_min, robot.limits.q_max
        self.v_max = robot.limits.v_max
        self._neg_v_max = -self.v_max
        self.a_max = robot.limits.a_max
        self._neg_a_max = -self.a_max
        self._limit_flag = np.zeros(robot.n, dtype=bool)
        self._depth_flag = False
        self.dt = 1e-3
        self._axis_row = self.rcm.axis.copy()
        self._i7, self._i8 = self.paper.i7, self.paper.i8
        # the scenario's shaft line in F_r coordinates when both frames are on one link:
        # s = d_rᵀ (r_local - t_rs) (no second frame lookup in the loop)
        fr = robot.model.frames[self.paper.f_r]
        fs = robot.model.frames[self.rcm.fid]
        self._depth_from_r: tuple[np.ndarray, np.ndarray] | None = None
        if fr.parentJoint == fs.parentJoint:
            X = fr.placement.inverse() * fs.placement
            self._depth_from_r = (
                np.asarray(X.translation).copy(),
                np.asarray(X.rotation) @ self.rcm.axis,
            )
        self._depth_lo = -math.inf if rcm.depth_min is None else float(rcm.depth_min)
        self._depth_hi = math.inf if rcm.depth_max is None else float(rcm.depth_max)
        arm = list(self.paper.arm)
        contiguous = arm == list(range(arm[0], arm[0] + len(arm)))
        self._arm_slice = slice(arm[0], arm[-1] + 1) if contiguous else self.arm
        self.armature = np.zeros(robot.n)
        self.armature[self.iw] = WRIST_ARMATURE

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.robot.name!r}, gains={self.gains})"

    # ---------------------------------------------------------------------- loop
    def reset(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        self.q_d = np.array(q, dtype=float)
        self.qd_d = np.zeros(self.robot.n)
        self.t_prev: float | None = None
        self._reset_law()

    def _reset_law(self) -> None:
        pass

    def _cartesian(
        self, t: float, ref: PathSample, p: np.ndarray, R: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, float]]:
        """(v_cmd (world), ω_cmd (end-effector frame), commanded position, logged values):
        the position law (eq. 49 plus the outer loop)."""
        k = self.gains.ee_gain
        v = ref.v + k * (ref.p - p)
        w = R.T @ ref.w + k * pin.log3(R.T @ ref.R)  # body frame
        return v, w, ref.p, {}

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> StepOutput:
        if self.t_prev is not None and t <= self.t_prev:
            raise RcmError(
                f"the simulation diverged after t = {self.t_prev:.4f} s (MuJoCo reset its state)"
            )
        dt = self.dt if self.t_prev is None else t - self.t_prev
        self.t_prev = t
        model, data = self.robot.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        oMr = data.oMf[self.paper.f_r]
        oMe = data.oMf[self.fid_e]
        p_e, R_e = oMe.translation, oMe.rotation
        p_r, R_r = oMr.translation, oMr.rotation
        r_local = R_r.T @ (self.rcm.position - p_r)
        a = float(r_local[2])
        st = RcmState(
            a, self.paper.L - a, float(q[self.paper.i7]), float(q[self.paper.i8]), r_local[:2]
        )
        ref = self.path.at(t)
        v_w, w_b, p_cmd, extra = self._cartesian(t, ref, p_e, R_e, dt)
        V_e = (R_e.T @ v_w).tolist() + w_b.tolist()
        dq = 0.5 * (st.q7 - st.q8) * self.gains.wrist_balance_gain
        u, residual, _ = self.paper.solve_floats(
            st.a, st.b, st.q7, st.q8, V_e, self.gains.length_scale, (0.0, 0.0, 0.0, 0.0, -dq, dq)
        )
        # eq. 40 (rebuilt): V_r = (v1, v2, v_z, v2/a, -v1/a, ω_z), plus the lateral
        # entry-point correction rcm_gain * e added to (v_x, v_y) (eq. 7)
        k_rcm = self.gains.rcm_gain
        inv_a = 1.0 / st.a
        e1, e2 = st.lateral.tolist()
        V_r = np.array(
            [u[0] + k_rcm * e1, u[1] + k_rcm * e2, u[2], u[1] * inv_a, -u[0] * inv_a, u[3]]
        )
        Jr = pin.getFrameJacobian(model, data, self.paper.f_r, LOCAL)[:, self._arm_slice]
        qd_des = np.empty(self.robot.n)
        if self.redundant:
            # minimum-norm rates plus the posture pull projected on the null space:
            # Jᵀ (J Jᵀ)⁻¹ (V_r - J pull) + pull
            pull = self.gains.posture_gain * (self.q_posture[self._arm_slice] - q[self._arm_slice])
            qd_des[self._arm_slice] = Jr.T @ np.linalg.solve(Jr @ Jr.T, V_r - Jr @ pull) + pull
        else:
            qd_des[self._arm_slice] = np.linalg.solve(Jr, V_r)
        qd_des[self._i7] = u[4]
        qd_des[self._i8] = u[5]
        tau = self._servo(t, q, qd, qd_des, dt)
        if self._depth_from_r is not None:
            t_rs, d_r = self._depth_from_r
            depth = float(d_r @ (r_local - t_rs))
        else:
            oMs = data.oMf[self.rcm.fid]
            depth = float(self._axis_row @ (oMs.rotation.T @ (self.rcm.position - oMs.translation)))
        self._check_depth(t, depth)
        rp = ref.p.tolist()
        pc = p_cmd.tolist()
        values = {
            "rcm_e1": e1,
            "rcm_e2": e2,
            "a": st.a,
            "b": st.b,
            "depth": depth,
            "ref_x": rp[0],
            "ref_y": rp[1],
            "ref_z": rp[2],
            "cmd_x": pc[0],
            "cmd_y": pc[1],
            "cmd_z": pc[2],
            "twist_residual": residual,
            **extra,
        }
        return StepOutput(tau=tau, done=t >= self.path.duration, values=values)

    def _check_depth(self, t: float, s: float) -> float:
        inside = self._depth_lo <= s <= self._depth_hi
        if not inside and not self._depth_flag:
            self.events.append(
                {
                    "time": float(t),
                    "kind": "insertion_range",
                    "message": f"trocar at line coordinate {s:.4f} m, outside "
                    f"[{self.rcm.depth_min}, {self.rcm.depth_max}] m",
                }
            )
        self._depth_flag = not inside
        return s

    def _servo(
        self, t: float, q: np.ndarray, qd: np.ndarray, qd_des: np.ndarray, dt: float
    ) -> np.ndarray:
        qd_des = qd_des.clip(self._neg_v_max, self.v_max)
        q_next = self.q_d + qd_des * dt
        clipped = (q_next < self.lo) | (q_next > self.hi)
        if not clipped.any():
            self._limit_flag = clipped
            qdd_ff = ((qd_des - self.qd_d) / dt).clip(self._neg_a_max, self.a_max)
            self.q_d, self.qd_d = q_next, qd_des
            a = qdd_ff + self.kd * (qd_des - qd) + self.kp * (q_next - q)
            return pin.rnea(self.robot.model, self.data, q, qd, a) + self.armature * a
        for i in np.flatnonzero(clipped & ~self._limit_flag):
            kind = "wrist_limit" if i in self.iw else "joint_limit"
            self.events.append(
                {
                    "time": float(t),
                    "kind": kind,
                    "message": f"reference of joint {self.robot.joint_names[i]} reached its limit "
                    f"[{self.lo[i]:.4g}, {self.hi[i]:.4g}] rad: the path needs the joint past "
                    "its limit; the reference is clipped",
                }
            )
        self._limit_flag = clipped
        q_next = np.clip(q_next, self.lo, self.hi)
        qd_des = np.where(clipped, 0.0, qd_des)
        qdd_ff = ((qd_des - self.qd_d) / dt).clip(self._neg_a_max, self.a_max)
        self.q_d, self.qd_d = q_next, qd_des
        a = qdd_ff + self.kd * (self.qd_d - qd) + self.kp * (self.q_d - q)
        return pin.rnea(self.robot.model, self.data, q, qd, a) + self.armature * a


class RcmImpedanceController(RcmController):
    """Impedance control with insertion-point constraints (§5.3, eq. 50, Fig. 5)."""

    name = "rcm_impedance"

    def _reset_law(self) -> None:
        self.p_dc = np.zeros(3)
        self.pd_dc = np.zeros(3)

    def _cartesian(
        self, t: float, ref: PathSample, p: np.ndarray, R: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, float]]:
        g = self.gains
        F = np.zeros(3) if self.force_sensor is None else np.asarray(self.force_sensor(), float)
        # eq. 50, semi-implicit Euler: M p̈ + D ṗ + K p = F_e
        pdd = (F - g.impedance_damping * self.pd_dc - g.impedance_stiffness * self.p_dc) / (
            g.impedance_mass
        )
        self.pd_dc = self.pd_dc + pdd * dt
        self.p_dc = self.p_dc + self.pd_dc * dt
        p_c = ref.p + self.p_dc
        k = g.ee_gain
        v = ref.v + self.pd_dc + k * (p_c - p)
        w = R.T @ ref.w + k * pin.log3(R.T @ ref.R)  # body frame
        extra = {"F_x": float(F[0]), "F_y": float(F[1]), "F_z": float(F[2])}
        return v, w, p_c, extra


class RcmHybridController(RcmController):
    """Hybrid force/motion control (§5.2, Fig. 4): force along one axis, motion elsewhere."""

    name = "rcm_hybrid"

    #: time constant [s] of the return of the commanded position to the reference along the
    #: force axis when force control ends (no step in the motion loop's error)
    release_time: float = 0.2

    def _reset_law(self) -> None:
        self.integral = 0.0
        self.offset_n = 0.0
        axis = self.gains.force_axis
        if axis is None:
            if self.tissue is None:
                raise RcmError(
                    "hybrid control needs a force axis: give controller.rcm.force_axis or a "
                    "simulation.tissue (its normal is the default axis)"
                )
            axis = tuple(self.tissue.normal)
        n = np.asarray(axis, dtype=float)
        self.n = n / np.linalg.norm(n)
        self.force_mode = False

    def _wants_contact(self, ref: PathSample) -> bool:
        if self.tissue is None:
            return False
        return bool(self.tissue.penetration(ref.p) > 0.0)

    def _cartesian(
        self, t: float, ref: PathSample, p: np.ndarray, R: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, float]]:
        g = self.gains
        F = np.zeros(3) if self.force_sensor is None else np.asarray(self.force_sensor(), float)
        n = self.n
        Fn = float(n @ F)
        k = g.ee_gain
        w = R.T @ ref.w + k * pin.log3(R.T @ ref.R)  # body frame
        mode = self._wants_contact(ref)
        if mode and not self.force_mode:
            self.integral = 0.0
        self.force_mode = mode
        if mode:
            # force along n, motion in the orthogonal directions
            eF = g.hybrid_force - Fn
            self.integral = float(np.clip(self.integral + eF * dt, -20.0, 20.0))
            vn = -(g.force_gain * eF + g.force_integral_gain * self.integral)
            vn = float(np.clip(vn, -0.03, 0.03))
            v = ref.v + k * (ref.p - p)
            v = v - (n @ v) * n + vn * n
            self.offset_n = float(n @ (p - ref.p))
            p_cmd = ref.p + self.offset_n * n
        else:
            # motion everywhere; the commanded position returns to the reference smoothly
            decay = math.exp(-dt / self.release_time)
            rate = self.offset_n * (decay - 1.0) / dt
            self.offset_n *= decay
            p_cmd = ref.p + self.offset_n * n
            v = ref.v + rate * n + k * (p_cmd - p)
        extra = {
            "F_x": float(F[0]),
            "F_y": float(F[1]),
            "F_z": float(F[2]),
            "F_n": Fn,
            "force_mode": float(mode),
            "F_set": g.hybrid_force if mode else math.nan,
        }
        return v, w, p_cmd, extra


_CLASSES: dict[str, type[RcmController]] = {
    "position": RcmController,
    "impedance": RcmImpedanceController,
    "hybrid": RcmHybridController,
}


def make_controller(kind: str, *args: Any, **kwargs: Any) -> RcmController:
    """The controller called ``kind`` (one of :data:`CONTROLLERS`)."""
    if kind not in _CLASSES:
        raise RcmError(unknown_choice("RCM controller", kind, list(CONTROLLERS)))
    return _CLASSES[kind](*args, **kwargs)


# ------------------------------------------------------------------------------------------
# A run on a scenario
# ------------------------------------------------------------------------------------------

#: Waypoints farther than this from the parallel-axis wrist's reachable set are an error [m].
FEASIBILITY_TOL: float = 1e-4


@dataclass
class RcmRun:
    """A simulated RCM run: the Log and the RCM numbers (see :func:`rcm_summary`)."""

    log: Any
    summary: dict[str, Any]
    q_waypoints: dict[str, np.ndarray] = field(default_factory=dict)


def waypoint_configurations(
    scenario: Scenario, rcm: RcmConstraint, paper: PaperRcm
) -> dict[str, np.ndarray]:
    """IK through the trocar of every waypoint, in sequence order (each seeded by the last).

    Raises:
        RcmError: a waypoint the parallel-axis wrist cannot reach through the trocar
            (``x_eᵀ (p_e - p_t) != 0``), or one without a configuration within the joint
            limits and the insertion range (trocar out of reach, wrist past its limits).
    """
    frame = scenario.task_frame
    problems = []
    for name, X in scenario.waypoints.items():
        g = paper.pose_feasibility(X.translation, X.rotation)
        if abs(g) > FEASIBILITY_TOL:
            problems.append(
                f"waypoint {name!r}: x_e . (p_e - p_t) = {g * 1e3:.3g} mm; with both wrist axes "
                "parallel the end-effector x axis must be orthogonal to the trocar-to-tool "
                "vector (tolerance 0.1 mm)"
            )
    if problems:
        raise RcmError("pose not reachable through the trocar:\n" + "\n".join(problems))
    out: dict[str, np.ndarray] = {}
    q = scenario.q_home.copy()
    for name in scenario.sequence:
        if name in out:
            q = out[name]
            continue
        try:
            q = rcm_ik(
                scenario.robot,
                rcm,
                scenario.waypoints[name],
                frame,
                q,
                scenario.q_home,
                wrist_balance=(paper.i7, paper.i8),
            )
        except RcmError as exc:
            raise RcmError(f"waypoint {name!r}: {exc}") from None
        out[name] = q.copy()
    return out


def simulate(
    scenario: Scenario,
    kind: str,
    progress: Callable[[float, float], None] | None = None,
    duration_margin: float | None = None,
) -> RcmRun:
    """Simulate ``kind`` (one of :data:`CONTROLLERS`) on ``scenario`` in MuJoCo.

    The robot starts at rest at the IK solution of the first waypoint; the body wall
    (:class:`qpctrl.sim.bodywall.BodyWall`) and, if the scenario has one, the tissue
    (:class:`qpctrl.sim.bodywall.TissueSurface`) act on it.

    Raises:
        RcmError: no trocar, an unknown controller, or a waypoint that cannot be reached
            through the trocar (see :func:`waypoint_configurations`).
        ModelError: the robot is not built like ``ur5_rcm`` (shaft, wrist, ee).
    """
    from qpctrl.sim.bodywall import BodyWall, TissueSurface
    from qpctrl.sim.simulator import SimOptions, Simulator, run_closed_loop

    if kind not in CONTROLLERS:
        raise RcmError(unknown_choice("RCM controller", kind, list(CONTROLLERS)))
    if scenario.trocar is None:
        raise RcmError(f"scenario {scenario.name!r} has no trocar (the RCM controllers need one)")
    robot = scenario.robot
    rcm = RcmConstraint.from_trocar(robot, scenario.trocar)
    paper = PaperRcm(robot, rcm.position, ee_frame=scenario.task_frame)
    qs = waypoint_configurations(scenario, rcm, paper)
    q0 = qs[scenario.sequence[0]]
    path = RcmPath(scenario)
    options = SimOptions.from_scenario(scenario)
    sim = Simulator(scenario.bare_robot, scenario.task_frame, options)
    for j in (paper.i7, paper.i8):
        sim.model.dof_armature[sim.dadr[j]] += WRIST_ARMATURE
    tspec = scenario.spec.trocar
    wall = BodyWall.from_trocar(scenario.trocar)
    wall.damping = float(getattr(tspec, "lateral_damping", 0.0))
    sim.force_fields.append(wall)
    tissue = None
    tis = scenario.spec.simulation.tissue
    if tis is not None:
        frame = tis.frame or scenario.task_frame
        robot.frame_id(frame)
        tissue = TissueSurface(
            np.asarray(tis.point, float),
            np.asarray(tis.normal, float),
            tis.stiffness,
            tis.damping,
            frame,
        )
        sim.force_fields.append(tissue)
    gains = RcmGains.from_spec(scenario.spec.controller.rcm)

    def sensor() -> np.ndarray:
        return np.zeros(3) if tissue is None else tissue.last_force

    ctrl = make_controller(
        kind, robot, rcm, path, gains, scenario.task_frame, scenario.q_home, sensor, tissue
    )
    ctrl.dt = options.dt
    margin = (
        float(scenario.spec.simulation.duration_margin)
        if duration_margin is None
        else duration_margin
    )
    log = run_closed_loop(
        robot,
        sim,
        ctrl,
        q0,
        path.duration + margin + 1.0,
        scenario.pois,
        with_armature=scenario.with_armature,
        settle=margin,
        meta={
            "scenario": scenario.name,
            "scenario_sha256": scenario.hash,
            "rcm_controller": kind,
            "gains": gains.__dict__,
        },
        progress=progress,
    )
    log = _with_recomputed_series(scenario, log, rcm, wall, tissue)
    summary = rcm_summary(scenario, log, kind, gains, wall, tissue)
    return RcmRun(log, summary, qs)


def _with_recomputed_series(
    scenario: Scenario, log: Any, rcm: RcmConstraint, wall: Any, tissue: Any
) -> Any:
    """The Log with ``rcm_error`` (T, 2) and the series ``ee_x/y/z`` [m],
    ``trocar_force_n`` [N] (on the patient) and ``tissue_force_n`` [N], all recomputed from
    the true joint states (pinocchio), not from what the controller believed."""
    import dataclasses

    from qpctrl.sim.bodywall import tissue_force_series, wall_force_series

    robot = scenario.robot
    e = np.array([rcm.error(qk) for qk in log.q])
    p_e = np.array([robot.frame_pose(qk, scenario.task_frame)[0] for qk in log.q])
    f_wall = np.linalg.norm(wall_force_series(robot, wall, log.q, log.qd), axis=1)
    f_tis = np.zeros(len(log.t))
    if tissue is not None:
        f_tis = np.linalg.norm(tissue_force_series(robot, tissue, log.q, log.qd), axis=1)
    series = dict(log.series)
    series.update(
        ee_x=p_e[:, 0], ee_y=p_e[:, 1], ee_z=p_e[:, 2], trocar_force_n=f_wall, tissue_force_n=f_tis
    )
    return dataclasses.replace(log, rcm_error=e, series=series)


def rcm_summary(
    scenario: Scenario, log: Any, kind: str, gains: RcmGains, wall: Any, tissue: Any
) -> dict[str, Any]:
    """The RCM numbers of a run (JSON): lateral error, trocar force, tracking, step time,
    and per controller the measured contact stiffness (impedance) or force error (hybrid).

    Tracking is against the reference path (not the compliant frame): ``ee_tracking_rms_m``
    over the whole run, ``ee_tracking_rms_free_m`` over samples without tissue contact.
    Contact stiffness: least-squares slope of the normal tissue force over the normal
    displacement of the end effector from the desired frame, ``δ = nᵀ (p_e - p_d)`` (eq. 50
    in steady state: ``K_c p_dc = F_e``), ``K = Σ F δ / Σ δ²``, over the quasi-static contact
    samples (normal force > 0.2 N, ``|ṗ_dc| < 1 mm/s``). Hybrid: force error over the
    force-controlled samples after the first 0.3 s of each contact phase.
    """
    from qpctrl.sim.bodywall import tissue_force_series

    robot = scenario.robot
    e = np.asarray(log.rcm_error)
    lat = np.linalg.norm(e, axis=1)
    f_wall = np.asarray(log.series["trocar_force_n"])
    ref = np.column_stack([log.series[k] for k in ("ref_x", "ref_y", "ref_z")])
    p_e = np.column_stack([log.series[k] for k in ("ee_x", "ee_y", "ee_z")])
    err = np.linalg.norm(p_e - ref, axis=1)
    in_contact = np.zeros(len(err), dtype=bool)
    F_tis = np.zeros((len(err), 3))
    if tissue is not None:
        F_tis = tissue_force_series(robot, tissue, log.q, log.qd)
        in_contact = np.linalg.norm(F_tis, axis=1) > 1e-9
    step = np.asarray(log.controller_step_us)
    out: dict[str, Any] = {
        "controller": kind,
        "max_lateral_error_m": float(lat.max()),
        "max_lateral_error_time_s": float(log.t[int(np.argmax(lat))]),
        "lateral_error_rms_m": float(np.sqrt(np.mean(lat**2))),
        "lateral_error_tolerance_m": 1e-4,
        "lateral_error_within_tolerance": bool(lat.max() <= 1e-4),
        "max_trocar_force_n": float(f_wall.max()),
        "trocar_stiffness_n_m": float(wall.stiffness),
        "trocar_damping_n_s_m": float(wall.damping),
        "ee_tracking_rms_m": float(np.sqrt(np.mean(err**2))),
        "ee_tracking_max_m": float(err.max()),
        "ee_tracking_rms_free_m": float(np.sqrt(np.mean(err[~in_contact] ** 2)))
        if (~in_contact).any()
        else None,
        "max_tissue_force_n": float(np.linalg.norm(F_tis, axis=1).max()),
        "contact_samples": int(in_contact.sum()),
        "max_twist_residual": float(np.nanmax(log.series["twist_residual"])),
        "controller_step_median_us": float(np.median(step)),
        "controller_step_p99_us": float(np.percentile(step, 99)),
        "finished": bool(log.meta.get("finished", False)),
        "events": {},
    }
    for ev in log.events:
        out["events"][ev["kind"]] = out["events"].get(ev["kind"], 0) + 1
    if kind == "impedance" and tissue is not None:
        n = tissue.normal
        Fn = F_tis @ n
        delta = (p_e - ref) @ n  # displacement of the ee from F_d along n (pushed out)
        cmd = np.column_stack([log.series[k] for k in ("cmd_x", "cmd_y", "cmd_z")])
        pdc = cmd - ref
        pdc_rate = np.r_[0.0, np.linalg.norm(np.diff(pdc, axis=0), axis=1) / np.diff(log.t)]
        sel = (Fn > 0.2) & (pdc_rate < 1e-3)
        K = float((Fn[sel] @ delta[sel]) / (delta[sel] @ delta[sel])) if sel.sum() >= 10 else None
        out["impedance"] = {
            "commanded_stiffness_n_m": gains.impedance_stiffness,
            "measured_stiffness_n_m": K,
            "relative_error": None
            if K is None
            else abs(K - gains.impedance_stiffness) / gains.impedance_stiffness,
            "samples": int(sel.sum()),
        }
    if kind == "hybrid" and tissue is not None:
        mode = np.nan_to_num(log.series["force_mode"]) > 0.5
        Fn = F_tis @ tissue.normal
        since = np.zeros(len(mode))
        for k in range(1, len(mode)):
            since[k] = since[k - 1] + (log.t[k] - log.t[k - 1]) if mode[k] else 0.0
        settled = mode & (since > 0.3)
        out["hybrid"] = {
            "force_set_point_n": gains.hybrid_force,
            "force_mode_samples": int(mode.sum()),
            "force_rms_error_n": float(np.sqrt(np.mean((Fn[settled] - gains.hybrid_force) ** 2)))
            if settled.any()
            else None,
            "mean_force_n": float(Fn[settled].mean()) if settled.any() else None,
        }
    return out


def run(
    scenario: Scenario,
    kind: str,
    progress: Callable[[float, float], None] | None = None,
    duration_margin: float | None = None,
) -> Log:
    """:func:`simulate`, returning the Log with the RCM numbers in ``meta["rcm_summary"]``."""
    result = simulate(scenario, kind, progress, duration_margin)
    meta = dict(result.log.meta, rcm_summary=result.summary)
    return dataclasses.replace(result.log, meta=meta)
