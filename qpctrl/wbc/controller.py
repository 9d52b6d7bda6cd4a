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

Implementation: one pinocchio pass (computeAllTerms) per step; the arithmetic after it (the QP,
the observer, the POI beliefs) and the check of the solution (residuals, τ) are compiled C
generated from CasADi (``qpctrl.wbc.compiled``) reading pinocchio's data and the controller's
buffers in place (~50 µs a step instead of ~145 µs in numpy); :meth:`build_reference` is the
numpy reference they are tested against, and the path used with armature in the model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from qpctrl.sim.simulator import StepOutput
from qpctrl.wbc.qp import (
    FALLBACK,
    FEASIBILITY_TOL,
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
from safemotion.artifacts import Plan, Segment
from safemotion.model import LWA, RobotModel
from safemotion.reflected_mass import ReflectedMass
from safemotion.safety import POI

BIG = 1e20  # "no bound" for the QP (not inf)


@dataclass
class WBCGains:
    """Gains and weights of the QP controller (SI units), read once when the controller is
    built (its reference tables and constant QP parts include them)."""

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
    # the mass task's gradient ∇m_u is recomputed every this many steps (10: 100 Hz, against
    # a null-space posture loop of ~3 Hz) and held in between; the safety rows use this
    # step's m_u at every step. On pick_place_iiwa (w_mass = 1) 10 instead of 1 changes the
    # mean reflected mass by 0.04 % and neither the cycle time nor the tracking error.
    mass_gradient_period: int = 10
    grazing_cos: float = 0.05  # faces within ~3° of perpendicular to the motion: exposed
    safety_margin: float = 0.995  # v ≤ margin · v_safe in the QP row (absorbs the
    # linearisation: direction and reflected mass change within the step)


class _PoiRow:
    """A POI of the controller and the index of its frame."""

    def __init__(self, poi: POI, data: pin.Data, fid: int):
        self.poi, self.fid = poi, fid
        self.oMf = data.oMf[fid]  # a reference into data: the placement of the last update


@dataclass
class QPTrackingController:
    """Tracks ``plan`` on ``robot``; implements the qpctrl.sim.simulator Controller protocol.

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
    # the QP build and solution check as compiled C (qpctrl.wbc.compiled; same QP as
    # ``build_reference`` to rounding); without armature only, else the numpy reference
    compiled: bool = True

    def __post_init__(self) -> None:
        r, g_ = self.robot, self.gains
        self.model = r.model
        self.data = self.model.createData()
        self.ref_data = self.model.createData()
        self.fid = r.frame_id(self.task_frame)
        # placements in ``data`` (pinocchio returns references: they follow every update)
        self._oMf = self.data.oMf[self.fid]
        self.rows = [_PoiRow(p, self.data, r.frame_id(p.frame)) for p in self.pois]
        self.rm = ReflectedMass(r, self.with_armature)
        n = self._n = r.n
        self.rcm = None
        if self.trocar is not None:
            from safemotion.rcm import RcmConstraint

            self.rcm = RcmConstraint.from_trocar(r, self.trocar)
        n_eq, m_in = (0 if self.rcm is None else 2), n + len(self.pois)
        self._n_eq = n_eq
        self.solver = ProxQPSolver(n, n_eq, m_in)
        self.segments: list[Segment] = []
        self.events: list[dict[str, Any]] = []
        self.qp_status_names = dict(STATUS_NAMES)
        self.recorded: list[QPProblem] = []  # filled when record_qps is set
        self.record_qps = False
        self.backup_solves = 0
        self.lim = lim = r.limits
        self._tau_tol = lim.tau_max * (1 + 1e-6)
        self._tau_max, self._neg_tau_max = lim.tau_max, -lim.tau_max
        # the QP of the step, written in place by ``build`` (copy it to keep one)
        self._qp = QPProblem(
            H=np.zeros((n, n)),
            g=np.zeros(n),
            A=np.zeros((n_eq, n), order="F"),
            b=np.zeros(n_eq),
            C=np.zeros((m_in, n), order="F"),  # column-major: proxsuite and the C code
            l=np.full(m_in, -BIG),
            u=np.full(m_in, BIG),
            lb=np.zeros(n),
            ub=np.zeros(n),
        )
        self._diag = (g_.w_joint + g_.w_posture) * np.eye(n)  # tasks 2 and 4 on H
        self._mass_diag = g_.w_mass * np.eye(n)  # task 3 on H, per POI
        # task 1 as one product: −w_ee a_des = K z + (tabulated −w_ee (a_ref + Kd v_ref)) with
        # z = [e, ∫e, J q̇, J̇ q̇] (24,) and K = −w_ee [Kp I, Ki I, −Kd I, −I] (6, 24)
        I6 = np.eye(6)
        self._K_ee = -g_.w_ee * np.hstack((g_.kp_ee * I6, g_.ki_ee * I6, -g_.kd_ee * I6, -I6))
        self._z_ee = np.zeros(24)
        # the controller's memory: state = [d̂ (n), ∫e (6)]; the observer's record of the
        # last step prev = [q̇ (n), M/dt (n, n; column-major), h − τ (n)]
        self._state = np.zeros(n + 6)
        self.d_hat = self._state[:n]
        self._prev = np.zeros(2 * n + n * n)
        self._qd_prev = self._prev[:n]
        self._M_prev = self._prev[n : n + n * n].reshape((n, n), order="F")
        self._c_prev = self._prev[n + n * n :]
        self._flags = np.zeros(2)  # [observer on, integrate]
        self._i_clamp = np.full(6, g_.i_clamp)
        self._s = np.zeros(2 * n)  # the state [q, q̇]
        self._state_map, self._state_offset = self._state_terms()
        self._x_lo, self._x_hi = self._bound_clips()
        self._obs_alpha = self.dt / (g_.observer_time_constant + self.dt)
        self._obs_lim = g_.observer_limit * lim.tau_max
        # the fast reflected-mass gradient shares this step's M (no armature in it)
        self._fast_mass = not self.with_armature and not np.any(self.model.armature)
        self._tabulate_reference()
        self.h = np.zeros(n)
        self._zero = np.zeros(n)
        self.M = self.data.M  # a view of fixed address (pinocchio writes it in place)
        self._cbuild: Any = None
        if self.compiled and self._fast_mass:
            self._bind_compiled()

    # ------------------------------------------------------------------ protocol
    def reset(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        self.stopped = False
        self.t_ref = 0.0
        self._seg = 0
        self._seg_t0 = self.plan.segments[0].t0 if self.plan.segments else 0.0
        self.segments = []
        self.events = []
        self._z_ee[:] = 0.0
        self._state[:] = 0.0  # d̂ and ∫e
        self._has_prev = False  # the observer needs one applied torque
        self._mass_cache: dict[int, np.ndarray] = {}  # frame id -> held ∇m_u
        self._k_step = 0  # builds since reset

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> StepOutput:
        if not self.stopped:
            self.t_ref = t
        problem, poi_info = self.build(q, qd, self._ref_index(self.t_ref))
        if self.record_qps:
            self.recorded.append(problem.copy())
        status: int
        tau: np.ndarray | None
        recorded = False  # the observer's record of the step written (by the check)
        if self.stopped:
            tau, status = self.safe_stop(q, qd, problem)
        else:
            if self._cbuild is not None:
                sol, tau = self._solve_checked(problem)
                recorded = tau is not None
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
        if not recorded:  # for the observer of the next step: q̇, M/dt and h − τ of this one
            self._qd_prev[:] = qd
            np.multiply(self.M, 1.0 / self.dt, out=self._M_prev)
            np.subtract(self.data.nle, tau, out=self._c_prev)
        self._has_prev = True
        self._bookkeeping(t, q)
        if self.stopped:
            done = float(np.abs(qd).max()) < 1e-3
        else:
            done = t >= self._t_end and len(self.segments) == len(self.plan.segments)
        return StepOutput(
            tau=tau, done=bool(done), qp_status=status, poi=poi_info, values={"t_ref": self.t_ref}
        )

    def _tabulate_reference(self) -> None:
        """Sample the plan on the control grid once: joint reference and the task frame's
        reference pose, twist and classical acceleration (world), exact at the grid times
        under the plan's interpolation, and the parts of the QP that depend on the reference
        only (the gains are read here, once). Each step then only indexes these tables."""
        plan, model, g_ = self.plan, self.model, self.gains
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
        self._ref_p, self._ref_R, self._ref_v = p, R, v
        self._ref_a = -g_.w_ee * (a + g_.kd_ee * v)  # task 1's reference part (``build``)
        # task 2's gradient without its state terms: −w (q̈_ref + Kp q_ref + Kd q̇_ref)
        self._ref_joint = -g_.w_joint * (qdd + g_.kp_joint * q + g_.kd_joint * qd)
        self._ref_len = K
        self._t_end = float(plan.t[-1])
        # one row per grid time for the compiled build: [p (3), R (3, 3) column-major,
        # task 1's reference part (6), task 2's (n), v_ref linear (3)]
        self._ref_width = 21 + self._n
        self._ref_table = np.ascontiguousarray(
            np.hstack(
                (p, R.transpose(0, 2, 1).reshape(K, 9), self._ref_a, self._ref_joint, v[:, :3])
            )
        )

    def _ref_index(self, t: float) -> int:
        return min(int(round(t / self.dt)), self._ref_len - 1)

    def reference_pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Task-frame reference position (3,) and rotation (3, 3) at time t."""
        k = self._ref_index(t)
        return self._ref_p[k], self._ref_R[k]

    # ---------------------------------------------------------------------- QP
    def build(
        self, q: np.ndarray, qd: np.ndarray, k: int
    ) -> tuple[QPProblem, dict[str, dict[str, Any]]]:
        """The QP of this step at reference index k (module docstring), written in place into
        the controller's one QPProblem, and what the controller believes per POI (velocity,
        reflected mass, safe speed). One pinocchio pass (computeAllTerms) serves every task;
        the arithmetic after it is compiled C (``_build_compiled``) where available, else
        :meth:`build_reference`. Both update the observer and the pose-error integral."""
        if self._cbuild is not None:
            return self._build_compiled(q, qd, k)
        return self.build_reference(q, qd, k)

    def build_reference(
        self, q: np.ndarray, qd: np.ndarray, k: int
    ) -> tuple[QPProblem, dict[str, dict[str, Any]]]:
        """:meth:`build` in numpy and pinocchio: the reference of the compiled build."""
        g_, model, data, dt, n, qp = self.gains, self.model, self.data, self.dt, self._n, self._qp
        pin.computeAllTerms(model, data, q, qd)
        pin.updateFramePlacements(model, data)
        M = data.M
        self._observe(qd)
        # h: the model's bias forces minus the estimated disturbance torque (observer below)
        h = np.subtract(data.nle, self.d_hat, out=self.h)
        # 1. end-effector pose task: J q̈ = a_ref + Kp e + Ki ∫e + Kd (v_ref - J q̇) - J̇ q̇
        J = pin.getFrameJacobian(model, data, self.fid, LWA)
        oMf = self._oMf
        z = self._z_ee
        e, e_int = z[:6], self._state[n:]
        np.subtract(self._ref_p[k], oMf.translation, out=e[:3])
        e[3:] = pin.log3(self._ref_R[k] @ oMf.rotation.T)
        if not self.stopped:
            e_int += e * dt
            np.minimum(e_int, self._i_clamp, out=e_int)
            np.maximum(e_int, -self._i_clamp, out=e_int)
        z[6:12] = e_int
        np.dot(J, qd, out=z[12:18])
        z[18:] = pin.getFrameClassicalAcceleration(model, data, self.fid, LWA).vector
        a_w = self._K_ee @ z
        a_w += self._ref_a[k]  # −w_ee a_des
        H, grad = qp.H, qp.g
        np.dot(J.T, J, out=H)
        H *= g_.w_ee
        H += self._diag
        np.dot(a_w, J, out=grad)
        # 2. joint tracking and 4. posture damping; the state terms of the joint bounds
        s_ = self._s
        s_[:n] = q
        s_[n:] = qd
        terms = self._state_map @ s_
        terms += self._state_offset
        grad += terms[:n]
        grad += self._ref_joint[k]
        self._joint_bounds(terms[n:], qp.lb, qp.ub)
        # hard rows: torque limits, then one safe-speed row per POI
        C, lo, up = qp.C, qp.l, qp.u
        C[:n] = M
        np.subtract(self._neg_tau_max, h, out=lo[:n])
        np.subtract(self._tau_max, h, out=up[:n])
        info: dict[str, dict[str, Any]] = {}
        factored = False
        for i, row in enumerate(self.rows):
            J_poi = pin.getFrameJacobian(model, data, row.fid, LWA)
            Jp = J_poi[:3]
            v = pin.getFrameVelocity(model, data, row.fid, LWA).linear  # Jp q̇
            speed = math.sqrt(v @ v)
            if speed > 1e-6:
                u = v / speed
            else:  # at rest: the planned direction of motion (of the task frame)
                vr = self._ref_v[k, :3]
                nr = math.sqrt(vr @ vr)
                if nr <= 1e-9:
                    info[row.poi.name] = {"v": v, "m_u": np.nan, "v_safe": np.inf}
                    C[n + i] = 0.0
                    up[n + i] = BIG
                    continue
                u = vr / nr
            f = np.dot(u, Jp)
            if self._fast_mass:
                # m_u = 1 / (fᵀ M⁻¹ f), f = Jvᵀ u, with this step's M (Cholesky, once)
                if not factored:
                    pin.cholesky.decompose(model, data)
                    factored = True
                y = pin.cholesky.solve(model, data, f)
                m_u = 1.0 / float(f @ y)
                if g_.w_mass > 0:  # 3. reflected-mass task
                    H += self._mass_diag
                    grad += (g_.w_mass * g_.k_mass) * self._mass_gradient(
                        q, row.fid, u, J_poi, y, m_u
                    )
            elif g_.w_mass > 0:  # 3. with armature: the kernel's gradient
                m_u, dm = self.rm.mass_and_gradient_unchecked(q, row.fid, u)
                H += self._mass_diag
                grad += (g_.w_mass * g_.k_mass) * dm
            else:
                m_u = self.rm.mass_unchecked(q, row.fid, u)
            # a grazing face (motion nearly perpendicular to it) counts as exposed: the
            # checker's rule flips with the sign of a tiny velocity component, so the
            # controller is stricter by ``gains.grazing_cos`` (as the planner's exposure table)
            v_safe = row.poi.safe_speed_along(m_u, row.oMf.rotation, u, g_.grazing_cos)
            info[row.poi.name] = {"v": v, "m_u": m_u, "v_safe": v_safe}
            if v_safe < math.inf:
                # uᵀ (v + (Jp q̈ + J̇p q̇) dt) ≤ margin · v_safe
                dJp = pin.getFrameClassicalAcceleration(model, data, row.fid, LWA).linear
                # when a disturbance has already pushed the POI above the limit, ask for the
                # recovery deceleration instead of the impossible return within one step
                target = max(g_.safety_margin * v_safe, speed - g_.recovery_deceleration * dt)
                np.multiply(f, dt, out=C[n + i])
                up[n + i] = target - speed - dt * float(u @ dJp)
            else:  # no exposed face: no limit
                C[n + i] = 0.0
                up[n + i] = BIG
        if self.rcm is not None:
            self._rcm_rows(qd)
        self._k_step += 1
        return qp, info

    def _rcm_rows(self, qd: np.ndarray) -> None:
        """The trocar equality A q̈ = b, written in place, from this step's pinocchio pass."""
        g_, data, qp = self.gains, self.data, self._qp
        if self.rcm is not None:
            # trocar: with e the lateral error and ė = −J_rcm q̇ (safemotion.rcm), ask
            # ë = −Kp e − Kd ė, i.e. J_rcm q̈ = Kp e + Kd ė − J̇_rcm q̇ (hard equality)
            e_rcm, _, J_rcm = self.rcm.terms_from_data(data)
            qp.A[:] = J_rcm
            # the correction is saturated (``rcm_max_correction``) so that a plan that starts
            # off the trocar is pulled onto it, not made infeasible by one huge demand
            corr = g_.kp_rcm * e_rcm - g_.kd_rcm * (J_rcm @ qd)
            norm = math.sqrt(corr @ corr)
            if norm > g_.rcm_max_correction:
                corr *= g_.rcm_max_correction / norm
            np.subtract(corr, self.rcm.jdot_qdot_from_data(data), out=qp.b)

    # ------------------------------------------------------------- compiled path
    def _bind_compiled(self) -> None:
        """Compile (cached) and bind the build and check functions to the controller's
        buffers and pinocchio's data (views of fixed addresses)."""
        from qpctrl.wbc.compiled import POI_INFO, compile_controller

        n, data, qp = self._n, self.data, self._qp
        build, check = compile_controller(self)
        oMf = data.oMf[self.fid]
        for name, a in (
            ("M", data.M),
            ("nle", data.nle),
            ("J", data.J),
            ("dJ", data.dJ),
            ("p", oMf.translation),
            ("R", oMf.rotation),
            ("s", self._s),
            ("ref", self._ref_table[0]),
            ("state", self._state),
            ("prev", self._prev),
            ("flags", self._flags),
        ):
            build.bind_in(name, a)
        for i, row in enumerate(self.rows):
            build.bind_in(f"p{i}", data.oMf[row.fid].translation)
            build.bind_in(f"R{i}", data.oMf[row.fid].rotation)
        if self.rcm is not None:
            build.bind_in("p_rcm", data.oMf[self.rcm.fid].translation)
            build.bind_in("R_rcm", data.oMf[self.rcm.fid].rotation)
            build.bind_out("A", qp.A)
            build.bind_out("b", qp.b)
        self._state_out = np.zeros(n + 6)
        self._info = np.zeros((len(self.rows), POI_INFO + n))
        self._J_pois = [np.zeros((6, n), order="F") for _ in self.rows]
        for name, a in (
            ("H", qp.H),
            ("g", qp.g),
            ("lb", qp.lb),
            ("ub", qp.ub),
            ("C", qp.C),
            ("l", qp.l),
            ("u", qp.u),
            ("h", self.h),
            ("state_out", self._state_out),
            ("info", self._info.reshape(-1)),
        ):
            build.bind_out(name, a)
        for i, J in enumerate(self._J_pois):
            build.bind_out(f"J{i}", J)
        self._ref_arg = build.index_in["ref"]
        self._ref_base = build.address("ref")
        self._ref_stride = self._ref_table.strides[0]
        self._check_out = np.zeros(2)
        self._tau_buf = np.zeros(n)
        for name, a in (
            ("M", data.M),
            ("h", self.h),
            ("lb", qp.lb),
            ("ub", qp.ub),
            ("C", qp.C),
            ("l", qp.l),
            ("u", qp.u),
            ("A", qp.A),
            ("b", qp.b),
            ("s", self._s),
            ("nle", data.nle),
        ):
            check.bind_in(name, a)
        check.bind_out("r", self._check_out)
        check.bind_out("tau", self._tau_buf)
        check.bind_out("prev", self._prev)
        self._cbuild, self._ccheck = build, check
        self._check_qp: Any = None  # the proxsuite object whose results.x ``check`` reads
        self._mass_scale = self.gains.w_mass * self.gains.k_mass

    def _build_compiled(
        self, q: np.ndarray, qd: np.ndarray, k: int
    ) -> tuple[QPProblem, dict[str, dict[str, Any]]]:
        """:meth:`build` with the arithmetic in compiled C (``qpctrl.wbc.compiled``)."""
        model, data, n = self.model, self.data, self._n
        pin.computeAllTerms(model, data, q, qd)
        pin.updateFramePlacements(model, data)
        s_ = self._s
        s_[:n] = q
        s_[n:] = qd
        build = self._cbuild
        build.arg[self._ref_arg] = self._ref_base + k * self._ref_stride
        flags = self._flags
        flags[0] = self._has_prev and self.gains.observer_time_constant > 0
        flags[1] = not self.stopped
        build()
        self._state[:] = self._state_out
        info: dict[str, dict[str, Any]] = {}
        if self.rows:
            qp = self._qp
            for i, row in enumerate(self.rows):
                b = self._info[i]
                m_u, v_safe, active = b[3:6].tolist()
                if not active:
                    info[row.poi.name] = {"v": b[:3].copy(), "m_u": np.nan, "v_safe": np.inf}
                    continue
                info[row.poi.name] = {"v": b[:3].copy(), "m_u": m_u, "v_safe": v_safe}
                if self._mass_scale > 0:  # 3. reflected-mass task (H: in the C code)
                    grad = self._mass_gradient(q, row.fid, b[7:10], self._J_pois[i], b[10:], m_u)
                    qp.g += self._mass_scale * grad
        self._k_step += 1  # the trocar rows A, b: in the C code
        return self._qp, info

    def _solve_checked(self, problem: QPProblem) -> tuple[QPSolution, np.ndarray | None]:
        """Solve with proxsuite and check the solution in compiled C (the residuals of
        :meth:`QPProblem.residuals`, τ = M q̈ + h finite and within its limits); (solution,
        τ) or (solution, None) when either check fails. The check also records the step
        for the observer."""
        solver = self.solver
        status = solver.solve_status(problem)
        if solver.qp is not self._check_qp:  # first solve or a cold restart: a new result
            self._check_qp = solver.qp
            self._check_x = solver.qp.results.x
            self._ccheck.bind_in("x", self._check_x)
        self._ccheck()
        r, tau_ok = self._check_out.tolist()
        sol = QPSolution(x=self._check_x, status=status, iterations=0, residual=r)
        if status != SOLVED or r > FEASIBILITY_TOL or not tau_ok:
            sol.x = np.array(self._check_x)
            return sol, None
        return sol, self._tau_buf.copy()

    def _mass_gradient(
        self, q: np.ndarray, fid: int, u: np.ndarray, J: np.ndarray, y: np.ndarray, m_u: float
    ) -> np.ndarray:
        """∇_q m_u (n,) [kg/rad or kg/m] of frame ``fid`` in unit direction u (3,), without
        armature: the analytic gradient of safemotion.reflected_mass from this step's frame
        Jacobian J (6, n), y = M⁻¹ Jvᵀ u (n,) and m_u, with one RNEA-derivative pass
        (yᵀ ∂M/∂q y) and one kinematic-derivative pass (uᵀ ∂Jv/∂q y) on the zero-gravity
        model. Recomputed every ``gains.mass_gradient_period`` steps, held in between."""
        cached = self._mass_cache.get(fid)
        if cached is not None and self._k_step % self.gains.mass_gradient_period:
            return cached
        rm_model, rm_data, zero = self.rm.model, self.rm.data, self._zero
        dtau_dq = pin.computeRNEADerivatives(rm_model, rm_data, q, zero, y)[0]
        pin.computeForwardKinematicsDerivatives(rm_model, rm_data, q, y, zero)
        dv_dq = pin.getFrameVelocityDerivatives(rm_model, rm_data, fid, LWA)[0]
        # uᵀ ∂(Jv y)/∂q plus the frame origin's own motion, (u × ω)ᵀ Jv (kernel docstring)
        dA = u @ dv_dq[:3]
        dA += (pin.skew(u) @ (J[3:] @ y)) @ J[:3]
        dA *= 2.0
        dA -= y @ dtau_dq
        grad = dA * (-m_u * m_u)
        self._mass_cache[fid] = grad
        return grad

    def _state_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """The parts of the QP linear in the state s = [q, q̇] (2n,): ``terms = L s + o``
        (5n,) holds the gradient of tasks 2 and 4 without the reference (n,), then the four
        rows X (4, n) of the joint bounds (``_joint_bounds``). Returns L (5n, 2n), o (5n,)."""
        g_, lim, n = self.gains, self.lim, self._n
        T = g_.viability_horizon
        k = 2.0 / T**2
        I, Z = np.eye(n), np.zeros((n, n))
        c_q = g_.w_joint * g_.kp_joint
        c_qd = g_.w_joint * g_.kd_joint + g_.w_posture * g_.kd_posture
        L = np.block(
            [
                [c_q * I, c_qd * I],
                [Z, -I / self.dt],
                [-k * I, -k * T * I],
                [Z, -I / self.dt],
                [-k * I, -k * T * I],
            ]
        )
        vdt = lim.v_max / self.dt
        o = np.concatenate((np.zeros(n), vdt, k * lim.q_max, -vdt, k * lim.q_min))
        return L, o

    def _bound_clips(self) -> tuple[np.ndarray, np.ndarray]:
        """Clips (4n,) of the joint-bound rows X: the acceleration limit a = scale · a_max
        caps the velocity row from above and keeps the position row ≥ −a (viability); the
        mirror for the lower bound."""
        a = self.gains.acceleration_scale * self.lim.a_max
        big = np.full(self._n, BIG)
        return np.concatenate((-big, -a, -a, -big)), np.concatenate((a, big, big, a))

    def _joint_bounds(self, X: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> None:
        """Acceleration bounds lb, ub (n,) [rad/s²], written in place, from position,
        velocity and acceleration limits (viable).

        Position: q + q̇ T + ½ q̈ T² stays within the limits over the horizon T, but never asks
        for more deceleration than a_max (viability: the bound stays satisfiable). X (4n,) are
        the rows [v_max/dt − q̇/dt, k (q_max − q − q̇ T), −v_max/dt − q̇/dt, k (q_min − q − q̇ T)]
        with k = 2/T² (``_state_terms``), overwritten:
        ub = min(a, velocity row, max(position row, −a)), lb the mirror, then ub ≥ lb.
        """
        np.minimum(X, self._x_hi, out=X)
        np.maximum(X, self._x_lo, out=X)
        n = self._n
        np.minimum(X[:n], X[n : 2 * n], out=ub)
        np.maximum(X[2 * n : 3 * n], X[3 * n :], out=lb)
        np.maximum(ub, lb, out=ub)  # keep the box non-empty

    def _observe(self, qd: np.ndarray) -> None:
        """Disturbance-torque observer (first order): the rigid-body model predicts
        M q̈ + h = τ; the difference with the applied τ, at the measured q̈ (velocity
        difference over one step), is what the model does not know — joint friction, rotor
        inertia, a payload, a push. It is low-pass filtered (time constant
        ``gains.observer_time_constant``), clipped to ``observer_limit`` × τ_max, and
        compensated through h. Without it, friction on the light wrist joints (1 % of τ_max
        is several rad/s² there) defeats acceleration-level feedback."""
        if not self._has_prev or self.gains.observer_time_constant <= 0:
            return
        # residual = M_prev (q̇ − q̇_prev) / dt + h_prev − τ_prev (step stores M/dt, h − τ)
        residual = self._M_prev @ (qd - self._qd_prev)
        residual += self._c_prev
        residual -= self.d_hat
        residual *= self._obs_alpha
        d_hat = self.d_hat
        d_hat += residual
        np.minimum(d_hat, self._obs_lim, out=d_hat)
        np.maximum(d_hat, -self._obs_lim, out=d_hat)

    def _tau(self, sol: QPSolution) -> np.ndarray | None:
        """τ = M q̈ + h, or None when it is not finite or exceeds the torque limits."""
        tau = self.M @ sol.x
        tau += self.h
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
