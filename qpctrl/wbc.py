"""QP whole-body controller: tracks a Plan at 1 kHz with one QP per step.

Decision variable: joint accelerations q̈ (n). The torque τ = M(q) q̈ + h(q, q̇) is affine in
q̈, so torque limits are linear rows and τ needs no variables of its own.

Tasks (weighted least squares; the weights give the priority order, each level ~10³ above the
next, so lower levels act in the null space of higher ones to first order):

1. end-effector pose (task frame) along the plan: J q̈ + J̇ q̇ = ẍ_ref + K_p e + K_d ė,
   weight ``w_ee`` (1e3);
2. joint-space plan tracking (feed-forward q̈_ref + PD), weight ``w_joint`` (1): it keeps the
   plan's null-space posture (the OCP's planned reconfiguration);
3. reflected-mass minimisation of each POI in its direction of motion: q̈ = −k ∇m_u (paper 1,
   eq. 7-8 in acceleration form), weight ``w_mass`` (0 = off); it pulls against task 2 only in
   the null space of task 1, so it improves a plan's posture where the plan leaves room;
4. posture regularisation q̈ = −K_d q̇ (1e-3).

Hard constraints: torque limits; joint position / velocity / acceleration limits as bounds on
q̈ that stay feasible (a position bound never asks for more deceleration than ``a_max``
allows: the viability bound of Del Prete, RA-L 2018); for every POI with an exposed face,
the speed in its current direction of motion after the step ≤ v_safe(m_u(q)) (linearised;
the checker checks exactly); the trocar equality on trocar scenarios (when the RCM module is
available).

When the QP fails (solver status or the independent residual check): the soft tasks cannot
make it infeasible, so the hard constraints are; the controller then brakes (safe stop):
q̈ = −q̇ / T_stop within the torque limits and the safety rows, or, if even that fails,
τ = g(q) − D q̇ saturated at the torque limits; the reference is frozen and an event logged.
No unchecked torque is ever applied: every τ is checked finite and within its limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from qpctrl.qp import (
    FALLBACK,
    NOT_RUN,
    SOLVED,
    SOLVED_BY_BACKUP,
    STATUS_NAMES,
    ProxQPSolver,
    QPError,
    QPProblem,
    QPSolution,
    solve_reference,
)
from qpctrl.sim import StepOutput
from safemotion.artifacts import Plan, Segment
from safemotion.model import LWA, RobotModel
from safemotion.reflected_mass import ReflectedMass
from safemotion.safety import POI

BIG = 1e20  # "no bound" for the QP (not inf)


@dataclass
class WBCGains:
    """Gains and weights of the QP controller (SI units)."""

    kp_ee: float = 900.0  # 1/s²
    kd_ee: float = 60.0  # 1/s
    # integral action on the pose error (1/s³) against unmodelled loads (payload, friction);
    # Routh: stable for ki < kp·kd. The integral is clamped at ``i_clamp`` [m s, rad s].
    ki_ee: float = 3000.0
    i_clamp: float = 0.005
    kp_rcm: float = 2500.0  # 1/s², trocar lateral error
    kd_rcm: float = 100.0  # 1/s
    rcm_max_correction: float = 2.0  # m/s², largest lateral acceleration asked of the shaft
    kp_joint: float = 400.0
    kd_joint: float = 40.0
    w_ee: float = 1e3
    w_joint: float = 1.0
    w_mass: float = 0.0  # reflected-mass task off by default
    k_mass: float = 50.0  # gradient gain [rad/s² per kg/rad]
    w_posture: float = 1e-3
    kd_posture: float = 10.0
    t_stop: float = 0.15  # braking time constant of the safe stop [s]
    viability_horizon: float = 0.05  # s, look-ahead of the position bounds
    # the acceleration limits are a planning quantity; rejecting a push may need more (the
    # torque limits stay hard): the controller's bound is this factor times a_max
    acceleration_scale: float = 3.0
    observer_time_constant: float = 0.002  # s, disturbance-torque observer (0: off)
    observer_limit: float = 0.3  # fraction of tau_max the observer may compensate
    recovery_deceleration: float = 5.0  # m/s², POI deceleration asked for above the limit
    grazing_cos: float = 0.05  # faces within ~3° of perpendicular to the motion: exposed
    safety_margin: float = 0.995  # v ≤ margin · v_safe in the QP row (absorbs the
    # linearisation: direction and reflected mass change within the step)


@dataclass
class _PoiRow:
    poi: POI
    fid: int


@dataclass
class QPTrackingController:
    """Tracks ``plan`` on ``robot``; implements the qpctrl.sim Controller protocol.

    Args:
        robot: the controller's model.
        plan: the plan to track.
        task_frame: end-effector frame of the pose task.
        pois: points of interest (safe-speed rows; mass task when ``gains.w_mass > 0``).
        waypoints: world poses of the segment ends, for the honest segment bookkeeping
            (a segment ends when the task frame is within ``arrive_tol`` of its waypoint).
        dt: control period [s].
    """

    robot: RobotModel
    plan: Plan
    task_frame: str
    pois: list[POI]
    waypoints: dict[str, pin.SE3]
    dt: float = 1e-3
    gains: WBCGains = field(default_factory=WBCGains)
    with_armature: bool = False
    arrive_tol: float = 1e-3
    trocar: Any = None  # a scenario Trocar: hard RCM equality (safemotion.rcm)
    name: str = "qp"

    def __post_init__(self) -> None:
        r = self.robot
        self.model = r.model
        self.data = self.model.createData()
        self.ref_data = self.model.createData()
        self.fid = r.frame_id(self.task_frame)
        self.rows = [_PoiRow(p, r.frame_id(p.frame)) for p in self.pois]
        self.rm = ReflectedMass(r, self.with_armature)
        n = r.n
        self.rcm = None
        if self.trocar is not None:
            from safemotion.rcm import RcmConstraint

            self.rcm = RcmConstraint.from_trocar(r, self.trocar)
        self.solver = ProxQPSolver(n, 0 if self.rcm is None else 2, n + len(self.pois))
        self.segments: list[Segment] = []
        self.events: list[dict[str, Any]] = []
        self.qp_status_names = dict(STATUS_NAMES)
        self.recorded: list[QPProblem] = []  # filled when record_qps is set
        self.record_qps = False
        self.backup_solves = 0
        self.lim = r.limits
        self._eye = np.eye(n)
        self._v_over_dt = self.lim.v_max / self.dt
        self._a_ctrl = self.gains.acceleration_scale * self.lim.a_max
        self._tau_tol = self.lim.tau_max * (1 + 1e-6)
        self._tabulate_reference()
        m_in = n + len(self.pois)
        self._lo0 = np.full(m_in, -BIG)
        self._up0 = np.full(m_in, BIG)
        self._C0 = np.zeros((m_in, n))
        self._A0, self._b0 = np.zeros((0, n)), np.zeros(0)
        self._faces = [[(f.axis, f.curve) for f in p.faces] for p in self.pois]

    # ------------------------------------------------------------------ protocol
    def reset(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        self.stopped = False
        self.t_ref = 0.0
        self._seg = 0
        self._seg_t0 = self.plan.segments[0].t0 if self.plan.segments else 0.0
        self.segments = []
        self.events = []
        self._e_int = np.zeros(6)
        self.d_hat = np.zeros(self.robot.n)
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> StepOutput:
        if not self.stopped:
            self.t_ref = t
        problem, poi_info = self.build(q, qd, self._ref_index(self.t_ref))
        if self.record_qps:
            self.recorded.append(problem.copy())
        status: int
        tau: np.ndarray | None
        if self.stopped:
            tau, status = self.safe_stop(q, qd, problem)
        else:
            sol = self.solver.solve(problem)
            tau = self._tau(sol)
            status = sol.status
            if not sol.ok or tau is None:
                # relaxation order, fixed: proxsuite warm start -> proxsuite from scratch
                # (inside ProxQPSolver) -> the active-set backup daqp -> safe stop; every
                # candidate passes the same independent residual and torque checks
                sol = self._backup(problem)
                tau = self._tau(sol) if sol.ok else None
                status = SOLVED_BY_BACKUP
            if tau is None:
                self.stopped = True
                self.events.append(
                    {
                        "time": t,
                        "kind": "qp_failure",
                        "message": "QP failed with proxsuite and daqp (backup residual "
                        f"{sol.residual:.2e}): safe stop, reference frozen",
                    }
                )
                tau, status = self.safe_stop(q, qd, problem)
        self._prev = (qd.copy(), self.M.copy(), np.array(self.data.nle), tau.copy())
        self._bookkeeping(t, q)
        done = (
            self.stopped
            and float(np.abs(qd).max()) < 1e-3
            or (
                not self.stopped
                and t >= self.plan.t[-1]
                and len(self.segments) == len(self.plan.segments)
            )
        )
        return StepOutput(
            tau=tau, done=bool(done), qp_status=status, poi=poi_info, values={"t_ref": self.t_ref}
        )

    def _tabulate_reference(self) -> None:
        """Sample the plan on the control grid once: joint reference and the task frame's
        reference pose, twist and classical acceleration (world), exact at the grid times
        under the plan's interpolation. Each step then only indexes these tables."""
        plan, model = self.plan, self.model
        t = np.arange(0.0, plan.t[-1] + 0.5 * self.dt, self.dt)
        q, qd, qdd = plan.sample(t)
        data = model.createData()
        K = len(t)
        p, R = np.empty((K, 3)), np.empty((K, 3, 3))
        v, a = np.empty((K, 6)), np.empty((K, 6))
        for k in range(K):
            pin.forwardKinematics(model, data, q[k], qd[k], qdd[k])
            pin.updateFramePlacements(model, data)
            oMf = data.oMf[self.fid]
            p[k], R[k] = oMf.translation, oMf.rotation
            v[k] = pin.getFrameVelocity(model, data, self.fid, LWA).vector
            a[k] = pin.getFrameClassicalAcceleration(model, data, self.fid, LWA).vector
        qdd[-1] = 0.0
        a[-1] = 0.0
        self._ref = (q, qd, qdd, p, R, v, a)
        self._ref_len = K

    def _ref_index(self, t: float) -> int:
        return min(int(round(t / self.dt)), self._ref_len - 1)

    def reference_pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Task-frame reference position (3,) and rotation (3, 3) at time t."""
        k = self._ref_index(t)
        return self._ref[3][k], self._ref[4][k]

    # ---------------------------------------------------------------------- QP
    def build(
        self, q: np.ndarray, qd: np.ndarray, k: int
    ) -> tuple[QPProblem, dict[str, dict[str, Any]]]:
        """The QP of this step at reference index k (module docstring), and what the
        controller believes per POI (velocity, reflected mass, safe speed)."""
        g_, model, data, dt = self.gains, self.model, self.data, self.dt
        n = self.robot.n
        q_ref, qd_ref, qdd_ref, p_ref, R_ref, v_ref, a_ref = (x[k] for x in self._ref)
        pin.computeAllTerms(model, data, q, qd)
        pin.updateFramePlacements(model, data)
        self.M = data.M
        self._observe(qd)
        # h: the model's bias forces minus the estimated disturbance torque (observer below)
        self.h = data.nle - self.d_hat
        # 1. end-effector pose task: J q̈ = a_ref + Kp e + Kd (v_ref - J q̇) - J̇ q̇
        J = pin.getFrameJacobian(model, data, self.fid, LWA)
        oMf = data.oMf[self.fid]
        e = np.concatenate((p_ref - oMf.translation, pin.log3(R_ref @ oMf.rotation.T)))
        a_des = a_ref - pin.getFrameClassicalAcceleration(model, data, self.fid, LWA).vector
        a_des += g_.kp_ee * e
        if not self.stopped:
            self._e_int += e * dt
            np.minimum(self._e_int, g_.i_clamp, out=self._e_int)
            np.maximum(self._e_int, -g_.i_clamp, out=self._e_int)
        a_des += g_.ki_ee * self._e_int
        a_des += g_.kd_ee * (v_ref - J @ qd)
        Jt = g_.w_ee * J.T
        H = Jt @ J
        grad = -(Jt @ a_des)
        # 2. joint tracking and 4. posture damping
        H.flat[:: n + 1] += g_.w_joint + g_.w_posture
        grad -= g_.w_joint * (qdd_ref + g_.kp_joint * (q_ref - q) + g_.kd_joint * (qd_ref - qd))
        grad += (g_.w_posture * g_.kd_posture) * qd
        # hard rows: torque limits, then one safe-speed row per POI
        C, lo, up = self._C0.copy(), self._lo0.copy(), self._up0.copy()
        C[:n] = self.M
        lo[:n] = -self.lim.tau_max - self.h
        up[:n] = self.lim.tau_max - self.h
        info: dict[str, dict[str, Any]] = {}
        factored = False
        for i, row in enumerate(self.rows):
            Jp = pin.getFrameJacobian(model, data, row.fid, LWA)[:3]
            v = Jp @ qd
            speed = math.sqrt(v @ v)
            if speed > 1e-6:
                u = v / speed
            else:  # at rest: the planned direction of motion (of the task frame)
                vr = v_ref[:3]
                nr = math.sqrt(vr @ vr)
                if nr <= 1e-9:
                    info[row.poi.name] = {"v": v, "m_u": np.nan, "v_safe": np.inf}
                    continue
                u = vr / nr
            if g_.w_mass > 0:  # 3. reflected-mass task
                m_u, dm = self.rm.mass_and_gradient_unchecked(q, row.fid, u)
                H.flat[:: n + 1] += g_.w_mass
                grad += (g_.w_mass * g_.k_mass) * dm
            elif self.with_armature:
                m_u = self.rm.mass_unchecked(q, row.fid, u)
            else:  # m_u = 1 / (fᵀ M⁻¹ f), f = Jvᵀ u, with this step's M (Cholesky, once)
                if not factored:
                    pin.cholesky.decompose(model, data)
                    factored = True
                f = u @ Jp
                m_u = 1.0 / float(f @ pin.cholesky.solve(model, data, f))
            # a grazing face (motion nearly perpendicular to it) counts as exposed: the
            # checker's rule flips with the sign of a tiny velocity component, so the
            # controller is stricter by ``gains.grazing_cos`` (as the planner's exposure table)
            v_safe = row.poi.safe_speed(m_u, data.oMf[row.fid].rotation, u, g_.grazing_cos)
            info[row.poi.name] = {"v": v, "m_u": m_u, "v_safe": v_safe}
            if v_safe < math.inf:
                # uᵀ (v + (Jp q̈ + J̇p q̇) dt) ≤ margin · v_safe
                dJp = pin.getFrameClassicalAcceleration(model, data, row.fid, LWA).linear
                # when a disturbance has already pushed the POI above the limit, ask for the
                # recovery deceleration instead of the impossible return within one step
                target = max(g_.safety_margin * v_safe, speed - g_.recovery_deceleration * dt)
                C[n + i] = dt * (u @ Jp)
                up[n + i] = target - speed - dt * (u @ dJp)
        lb, ub = self._joint_bounds(q, qd)
        A, b = self._A0, self._b0
        if self.rcm is not None:
            # trocar: with e the lateral error and ė = −J_rcm q̇ (safemotion.rcm), ask
            # ë = −Kp e − Kd ė, i.e. J_rcm q̈ = Kp e + Kd ė − J̇_rcm q̇ (hard equality)
            e_rcm, _, J_rcm = self.rcm.terms_from_data(data)
            A = J_rcm
            # the correction is saturated (``rcm_max_correction``) so that a plan that starts
            # off the trocar is pulled onto it, not made infeasible by one huge demand
            corr = g_.kp_rcm * e_rcm - g_.kd_rcm * (J_rcm @ qd)
            norm = math.sqrt(corr @ corr)
            if norm > g_.rcm_max_correction:
                corr *= g_.rcm_max_correction / norm
            b = corr - self.rcm.jdot_qdot_from_data(data)
            self.last_rcm_error = e_rcm
        return QPProblem(H=H, g=grad, A=A, b=b, C=C, l=lo, u=up, lb=lb, ub=ub), info

    def _joint_bounds(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Acceleration bounds from position, velocity and acceleration limits (viable).

        Position: q + q̇ T + ½ q̈ T² stays within the limits over the horizon T, but never asks
        for more deceleration than a_max (viability: the bound stays satisfiable).
        """
        a, vdt, T = self._a_ctrl, self._v_over_dt, self.gains.viability_horizon
        qd_dt = qd / self.dt
        k = 2.0 / T**2
        qdT = qd * T
        ub = np.minimum(a, vdt - qd_dt)
        np.minimum(ub, np.maximum(k * (self.lim.q_max - q - qdT), -a), out=ub)
        lb = np.maximum(-a, -vdt - qd_dt)
        np.maximum(lb, np.minimum(k * (self.lim.q_min - q - qdT), a), out=lb)
        return lb, np.maximum(ub, lb)  # keep the box non-empty

    def _observe(self, qd: np.ndarray) -> None:
        """Disturbance-torque observer (first order): the rigid-body model predicts
        M q̈ + h = τ; the difference with the applied τ, at the measured q̈ (velocity
        difference over one step), is what the model does not know — joint friction, rotor
        inertia, a payload, a push. It is low-pass filtered (time constant
        ``gains.observer_time_constant``), clipped to ``observer_limit`` × τ_max, and
        compensated through h. Without it, friction on the light wrist joints (1 % of τ_max
        is several rad/s² there) defeats acceleration-level feedback."""
        g_ = self.gains
        if self._prev is None or g_.observer_time_constant <= 0:
            return
        qd_prev, M_prev, h_prev, tau_prev = self._prev
        residual = M_prev @ ((qd - qd_prev) / self.dt) + h_prev - tau_prev
        alpha = self.dt / (g_.observer_time_constant + self.dt)
        self.d_hat += alpha * (residual - self.d_hat)
        lim = g_.observer_limit * self.lim.tau_max
        np.clip(self.d_hat, -lim, lim, out=self.d_hat)

    def _tau(self, sol: QPSolution) -> np.ndarray | None:
        """τ = M q̈ + h, or None when it is not finite or exceeds the torque limits."""
        tau = self.M @ sol.x + self.h
        if not (np.abs(tau) <= self._tau_tol).all():  # also False for NaN
            return None
        return tau

    def _backup(self, problem: QPProblem) -> QPSolution:
        try:
            x = solve_reference(problem, "daqp")
        except QPError:
            return QPSolution(np.full(self.robot.n, np.nan), NOT_RUN, 0, float("inf"))
        self.backup_solves += 1
        return QPSolution(x=x, status=SOLVED, iterations=0, residual=problem.residuals(x))

    # --------------------------------------------------------------- fallback
    def safe_stop(
        self, q: np.ndarray, qd: np.ndarray, problem: QPProblem
    ) -> tuple[np.ndarray, int]:
        """Brake: q̈ = −q̇ / T_stop within torque limits and safety rows; else damping."""
        n = self.robot.n
        stop = problem.copy()
        stop.H = np.eye(n)
        stop.g = qd / self.gains.t_stop
        stop.lb = np.full(n, -BIG)
        stop.ub = np.full(n, BIG)
        sol = ProxQPSolver(n, stop.b.shape[0], stop.l.shape[0]).solve(stop)
        tau = self._tau(sol) if sol.ok else None
        if tau is None:
            tau = np.clip(
                self.robot.gravity(q) - 2.0 * self.lim.tau_max / self.lim.v_max * qd,
                -self.lim.tau_max,
                self.lim.tau_max,
            )
            if not self.events or self.events[-1]["kind"] != "safe_stop_damping":
                self.events.append(
                    {
                        "time": float("nan"),
                        "kind": "safe_stop_damping",
                        "message": "braking QP infeasible: gravity + damping",
                    }
                )
        return tau, FALLBACK

    # ----------------------------------------------------------- segments
    def _bookkeeping(self, t: float, q: np.ndarray) -> None:
        """A segment ends once its planned end time has passed and the task frame is within
        ``arrive_tol`` of the segment's end waypoint (honest: not copied from the plan)."""
        segs = self.plan.segments
        if self._seg >= len(segs):
            return
        s = segs[self._seg]
        if self.t_ref < s.t1:
            return
        p = self.data.oMf[self.fid].translation
        if np.linalg.norm(p - self.waypoints[s.end].translation) <= self.arrive_tol:
            self.segments.append(
                Segment(name=s.name, start=s.start, end=s.end, t0=self._seg_t0, t1=t)
            )
            self._seg_t0 = t
            self._seg += 1
