"""QP whole-body controller: tracks a Plan with one QP per control step (period ``dt``).

Decision variable: joint accelerations q̈ (n). The torque τ = M(q) q̈ + h(q, q̇) is affine in
q̈, so torque limits are linear rows and τ needs no variables of its own.

Tasks (weighted least squares, ``qpctrl.wbc.tasks``; the weights give the priority order,
each level ~10³ above the next, so lower levels act in the null space of higher ones to first
order):

1. end-effector pose (task frame) along the plan, with integral action (``PoseTask``),
   weight ``w_ee`` (1e3);
2. joint-space plan tracking, feed-forward q̈_ref + PD (``JointTask``), weight ``w_joint``
   (1): it keeps the plan's null-space posture (the OCP's planned reconfiguration);
3. reflected-mass minimisation of each POI in its direction of motion: q̈ = −k ∇m_u
   (``ReflectedMassTask``), weight ``w_mass`` (0 = off); it pulls against task 2 only in the
   null space of task 1, so it improves a plan's posture where the plan leaves room;
4. posture regularisation q̈ = −K_d q̇ (``PostureTask``), weight ``w_posture`` (1e-3).

Hard constraints (``qpctrl.wbc.constraints``): torque limits (``TorqueLimits``); joint
position / velocity / acceleration limits as bounds on q̈ that stay feasible
(``JointViabilityBounds``); for every POI with an exposed face, the speed in its current
direction of motion after the step ≤ v_safe(m_u(q)) (``SafeSpeed``, linearised; the checker
checks exactly); the trocar equality on trocar scenarios (``TrocarEquality``).

When the QP fails (solver status or the independent residual check): the soft tasks cannot
make it infeasible, so the hard constraints are; the controller then tries the backup solver
(proxsuite from scratch behind daqp, daqp behind proxsuite), then brakes (safe stop):
q̈ = −q̇ / T_stop within the torque limits and the safety rows, or, if even that fails,
τ = g(q) − D q̇ saturated at the torque limits; the reference is frozen and an event
logged. No unchecked torque is ever applied: every τ is checked finite
and within its limits.

Implementation: the tasks and constraints are objects created from the registries
``qpctrl.wbc.tasks.TASKS`` and ``qpctrl.wbc.constraints.CONSTRAINTS``, each writing its terms
once against ``qpctrl.wbc.step.StepData`` for numpy and CasADi. One pinocchio pass
(computeAllTerms) per step; the arithmetic after it (the QP, the observer, the POI beliefs)
and the check of the solution (residuals, τ) are compiled C generated from the same objects
(``qpctrl.wbc.compiled``) reading pinocchio's data and the controller's buffers in place;
:meth:`QPTrackingController.build_reference` loops over the objects in numpy: it is the
reference the compiled build is tested against, and the path used with armature in the model.
The QP solver is daqp (called on buffers the compiled build writes: the fast path) or, by
choice, proxsuite (warm-started, also on the fast path) or quadprog.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
import scipy.linalg

from qpctrl.sim.simulator import StepOutput
from qpctrl.wbc.constraints.base import BOUNDS, EQUALITY, INEQUALITY, Constraint
from qpctrl.wbc.qp import (
    FALLBACK,
    FEASIBILITY_TOL,
    QP_SOLVERS,
    SOLVED,
    SOLVED_BY_BACKUP,
    STATUS_NAMES,
    DaqpSolver,
    ProxQPSolver,
    QPError,
    QPProblem,
    QPSolution,
    make_solver,
)
from qpctrl.wbc.step import (
    BIG,
    NUMPY,
    FrameData,
    Layout,
    PlanSamples,
    PoiData,
    StepData,
    monitor_terms,
    observe,
    poi_direction,
    poi_safe_speed,
)
from qpctrl.wbc.tasks.base import Task
from safemotion.artifacts import Plan, Segment
from safemotion.model import LWA, RobotModel
from safemotion.reflected_mass import ReflectedMass
from safemotion.safety import POI
from safemotion.scenario import Trocar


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
    # s, overload monitor (0: off): a disturbance estimate held at the observer's cap
    # (observer_limit) on some joint for this long is a load the controller cannot carry (a
    # payload, a push, a collision; the momentum-observer detection of the literature), and
    # the safe stop takes over. 20 kg unknown at the flange held it from the first move; the
    # pushes of the disturbance matrix (up to 100 N for 0.1 s) do not reach it for this long.
    overload_time: float = 0.05
    # excess-load monitor (load_time 0: off): the load at the task frame that the observer
    # sees beyond the model's (which carries task.payload_kg, the heaviest load the scenario
    # declares), read as a point mass from d̂'s gravity component, above load_margin [kg]
    # for load_time [s]: every reflected mass is then larger than the safety rows assume, so
    # the safe stop takes over. The margin covers the reading's bias by the joint friction
    # the model does not know (pick_place_iiwa: -0.8 to +1.0 kg with no load; 1.46 kg of
    # 2 kg, static friction holding the rest); the time lets a push pass (50 N for 0.1 s
    # reads as 5 kg while it lasts).
    load_margin: float = 1.5
    load_time: float = 0.25
    viability_horizon: float = 0.05  # s, look-ahead of the position bounds
    # the position bounds' braking curve decelerates with this factor times a_max
    braking_scale: float = 1.0
    # the acceleration limits are a planning quantity; rejecting a push may need more (the
    # torque limits stay hard): the controller's bound is this factor times a_max
    acceleration_scale: float = 3.0
    # s, the disturbance-torque observer's filter (0: off). It also carries the rotor inertia
    # the model does not know (armature · q̈, fed back one step late). On a joint whose rotor
    # inertia dwarfs its link inertia (the iiwa's joint7) a slow filter lets the realised q̈
    # lag the command and the 6-D pose loop oscillates on that joint, over its velocity limit
    # on pick_place_iiwa; the tracked runs of results/ track better the shorter the filter
    # (also with joint noise), and 0.5 ms keeps some filtering.
    observer_time_constant: float = 0.0005
    # the controller's dynamics include the rotor inertia (armature) the catalogue lists for
    # the robot, as an industrial controller knows its motors (run_tracking sets it when the
    # simulated robot has them, simulation.armature); the reflected mass stays link-side
    # (paper 1, footnote 1) unless the scenario says with_armature. Without it the observer
    # alone carried armature · q̈ (one step late): tracking an OCP plan with joints near
    # v_max (pick_place_iiwa's sideways moves) the arm lagged, passed a waypoint millimetres
    # off and went over joint 7's velocity limit.
    model_armature: bool = False
    observer_limit: float = 0.3  # fraction of tau_max the observer may compensate
    recovery_deceleration: float = 5.0  # m/s², POI deceleration asked for above the limit
    # the mass task's gradient ∇m_u is recomputed every this many steps (10: 100 Hz, against
    # a null-space posture loop of ~3 Hz) and held in between; the safety rows use this
    # step's m_u at every step. On pick_place_iiwa (w_mass = 1) 10 instead of 1 changes the
    # mean reflected mass by a small fraction of a percent, the cycle time and the tracking
    # error not at all.
    mass_gradient_period: int = 10
    grazing_cos: float = 0.05  # faces within ~3° outside their exposure cone count as exposed
    safety_margin: float = 0.995  # v ≤ margin · v_safe in the QP row (absorbs the
    # linearisation: direction and reflected mass change within the step)


def _hold_steps(hold: float, dt: float) -> int:
    """The least number of steps k ≥ 1 with k · dt ≥ ``hold`` [s] (0 when ``hold`` ≤ 0)."""
    if hold <= 0:
        return 0
    k = max(1, int(np.ceil(hold / dt)) - 2)
    while k * dt < hold:
        k += 1
    return k


@dataclass
class QPTrackingController:
    """Tracks ``plan`` on ``robot``; implements the qpctrl.sim.simulator Controller protocol.

    The QP is assembled from the objects of :data:`qpctrl.wbc.tasks.TASKS` and
    :data:`qpctrl.wbc.constraints.CONSTRAINTS` (``tasks``, ``constraints``), created here.

    Args:
        robot: the controller's model.
        plan: the plan to track.
        task_frame: end-effector frame of the pose task.
        pois: points of interest (safe-speed rows; mass task when ``gains.w_mass > 0``).
        waypoints: world poses of the segment ends, for the honest segment bookkeeping
            (a segment ends when the task frame is within ``arrive_tol`` of its waypoint).
        dt: control period [s].
        gains: gains and weights, read once here.
        with_armature: reflected mass with rotor inertia (then the numpy build).
        arrive_tol: segment arrival tolerance [m].
        trocar: a scenario trocar: the hard RCM equality (``safemotion.rcm``).
        name: the controller's name in the Log.
        compiled: the QP build and solution check as compiled C (``qpctrl.wbc.compiled``;
            the same QP as :meth:`build_reference` to rounding); without armature only,
            else the numpy reference.
        qp_solver: ``"daqp"`` (the default) or ``"proxqp"`` (warm-started proxsuite), both
            on the fast path (the compiled build writes the QP into the solver's buffers),
            or ``"quadprog"`` (through qpsolvers); every solution gets the same residual
            and torque checks.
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
    trocar: Trocar | None = None
    name: str = "qp"
    compiled: bool = True
    qp_solver: str = "daqp"

    def __post_init__(self) -> None:
        from qpctrl.wbc.constraints import CONSTRAINTS
        from qpctrl.wbc.tasks import TASKS

        r, g_ = self.robot, self.gains
        self.model = r.model
        # the link-side part of M is M − diag(armature): the POI beliefs' reflected mass
        self._armature_M = np.zeros((r.n, r.n))  # diag(armature) of the model's dynamics
        if g_.model_armature and np.any(r.armature):
            self.model = r.model.copy()
            self.model.armature = np.asarray(r.armature, dtype=float)
            self._armature_M = np.diag(self.model.armature)
        self.data = self.model.createData()
        self.fid = r.frame_id(self.task_frame)
        self.rm = ReflectedMass(r, self.with_armature)
        n = self._n = r.n
        self.rcm = None
        if self.trocar is not None:
            from safemotion.rcm import RcmConstraint

            self.rcm = RcmConstraint.from_trocar(r, self.trocar)
        # the fast reflected mass uses this step's M less the armature (link side)
        self.fast_mass = not self.with_armature
        self.tasks: list[Task] = [t for make in TASKS.values() for t in make(self)]
        self.constraints: list[Constraint] = [
            c for make in CONSTRAINTS.values() for c in make(self)
        ]
        offsets = {EQUALITY: 0, INEQUALITY: 0, BOUNDS: 0}
        for c in self.constraints:
            if c.kind not in offsets:
                raise QPError(f"{c!r}: unknown kind {c.kind!r}; valid: {', '.join(offsets)}")
            if c.kind == BOUNDS:
                c.row_slice = slice(0, n)
            else:
                c.row_slice = slice(offsets[c.kind], offsets[c.kind] + c.n_rows)
                offsets[c.kind] += c.n_rows
        n_eq, m_in = offsets[EQUALITY], offsets[INEQUALITY]
        ref_width, state_width = 3, n  # [v_ref (3), tasks' columns]; [d̂ (n), tasks' memories]
        for t in self.tasks:
            t.ref_slice = slice(ref_width, ref_width + t.ref_width)
            t.state_slice = slice(state_width, state_width + t.state_size)
            ref_width += t.ref_width
            state_width += t.state_size
        self._poi_fids = [r.frame_id(p.frame) for p in self.pois]
        frames = [f for t in self.tasks for f in t.frames]
        frames += [f for c in self.constraints for f in c.frames]
        frames.append(self.fid)  # the load monitor reads the task frame's Jacobian
        lim = self.lim = r.limits
        self._tau_tol = lim.tau_max * (1 + 1e-6)
        self.layout = Layout(
            n=n,
            n_eq=n_eq,
            n_in=m_in,
            frames=tuple(dict.fromkeys([*frames, *self._poi_fids])),
            ref_width=ref_width,
            v_ref=slice(0, 3),
            state_width=state_width,
            dt=self.dt,
            observer_alpha=self.dt / (g_.observer_time_constant + self.dt),
            observer_limit=g_.observer_limit * lim.tau_max,
            tau_tol=self._tau_tol,
            grazing_cos=g_.grazing_cos,
        )
        self._overload_at = self.layout.observer_limit * (1.0 - 1e-9)  # d̂ clipped at its cap
        # the monitors' constants: a hold time as the number of consecutive steps k with
        # k dt ≥ the time (0: the monitor is off)
        self._observing = g_.observer_time_constant > 0
        self._overload_hold = _hold_steps(g_.overload_time, self.dt)
        self._load_hold = _hold_steps(g_.load_time, self.dt)
        self._load_margin = float(g_.load_margin)
        self._monitor = np.zeros(2)  # this step's [m̂, capped] (qpctrl.wbc.step.monitor_terms)
        if self.qp_solver not in QP_SOLVERS:
            raise QPError(f"unknown QP solver {self.qp_solver!r}; valid: {', '.join(QP_SOLVERS)}")
        self.solver = make_solver(self.qp_solver, n, n_eq, m_in)
        self.segments: list[Segment] = []
        self.events: list[dict[str, Any]] = []
        self.qp_status_names = dict(STATUS_NAMES)
        self.recorded: list[QPProblem] = []  # filled when record_qps is set
        self.record_qps = False
        self.backup_solves = 0
        # the QP of the step, written in place by ``build`` (copy it to keep one)
        self._qp = QPProblem(
            H=np.zeros((n, n), order="F"),  # column-major: proxsuite takes it without a copy
            g=np.zeros(n),
            A=np.zeros((n_eq, n), order="F"),
            b=np.zeros(n_eq),
            C=np.zeros((m_in, n), order="F"),  # column-major: proxsuite and the C code
            l=np.full(m_in, -BIG),
            u=np.full(m_in, BIG),
            lb=np.zeros(n),
            ub=np.zeros(n),
        )
        # the controller's memory: state = [d̂ (n), the tasks' memories]; the observer's
        # record of the last step prev = [q̇ (n), M/dt (n, n; column-major), h − τ (n)]
        self._state = np.zeros(state_width)
        self.d_hat = self._state[:n]
        self._prev = np.zeros(2 * n + n * n)
        self._qd_prev = self._prev[:n]
        self._M_prev = self._prev[n : n + n * n].reshape((n, n), order="F")
        self._c_prev = self._prev[n + n * n :]
        self._flags = np.zeros(2)  # [observer on, integrate]
        self._flag_values: tuple[bool, bool] | None = None  # what _flags holds
        self._s = np.zeros(2 * n)  # the state [q, q̇]
        self._s_q, self._s_qd = self._s[:n], self._s[n:]
        self._tabulate_reference()
        self.h = np.zeros(n)
        self.M = self.data.M  # a view of fixed address (pinocchio writes it in place)
        self._host_tasks = [t for t in self.tasks if type(t).host_cost is not Task.host_cost]
        self._cbuild: Any = None
        if self.compiled and self.fast_mass:
            self._bind_compiled()
        # daqp's or proxsuite's solution checked in compiled C; else the numpy checks
        self._fast_check = self._cbuild is not None and isinstance(
            self.solver, (DaqpSolver, ProxQPSolver)
        )

    def __repr__(self) -> str:
        return (
            f"QPTrackingController({self.robot.name!r}, n={self._n}, solver={self.qp_solver!r}, "
            f"tasks={self.tasks!r}, constraints={self.constraints!r})"
        )

    # ------------------------------------------------------------------ protocol
    def reset(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        self.stopped = False
        self._stop_d: np.ndarray | None = None  # the safe stop's disturbance estimate
        self._q_hold: np.ndarray | None = None  # where the safe stop holds the arm
        self.t_ref = 0.0
        self._delay = 0.0  # [s] the reference's wait at waypoints not yet reached
        self._overload_steps = 0  # consecutive steps with the disturbance estimate at its cap
        self._load_steps = 0  # consecutive steps with an excess load above load_margin
        self.load_estimate = 0.0  # [kg] the excess load at the task frame d̂ reads (last step)
        self._seg = 0
        self._seg_t0 = self.plan.segments[0].t0 if self.plan.segments else 0.0
        self._seg_t1 = self._segment_end(0)  # the current segment's planned end [s]
        self.segments = []
        self.events = []
        self._state[:] = 0.0  # d̂ and the tasks' memories
        self._has_prev = False  # the observer needs one applied torque
        for task in self.tasks:
            task.reset()

    def memory(self) -> Any:
        """A copy of everything a build changes (restored by :meth:`restore`)."""
        return self._state.copy(), self._prev.copy(), [t.memory() for t in self.tasks]

    def restore(self, memory: Any) -> None:
        """Restore a copy of :meth:`memory` (e.g. to build one step twice)."""
        state, prev, tasks = memory
        self._state[:], self._prev[:] = state, prev
        for task, m in zip(self.tasks, tasks, strict=True):
            task.restore(m)

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> StepOutput:
        if not self.stopped:
            self.t_ref = self._reference_time(t)
        problem, poi_info = self.build(q, qd, self._ref_index(self.t_ref))
        if not self.stopped:
            self._monitor_overload(t)
        if self.record_qps:
            self.recorded.append(problem.copy())
        status: int
        tau: np.ndarray | None
        recorded = False  # the observer's record of the step written (by the check)
        if self.stopped:
            tau, status = self.safe_stop(t, q, qd, problem)
        else:
            if self._fast_check:
                status, tau = self._solve_checked(problem)
                recorded = ok = tau is not None
            else:
                sol = self.solver.solve(problem)
                tau = self._tau(sol)
                status, ok = sol.status, sol.ok and tau is not None
            if not ok:
                # relaxation order, fixed: the solver (proxsuite: warm start, then from
                # scratch inside ProxQPSolver) -> the other method (_backup) -> safe stop;
                # every candidate passes the same independent residual and torque checks
                sol = self._backup(problem)
                tau = self._tau(sol) if sol.ok else None
                status = SOLVED_BY_BACKUP
            if tau is None:
                self.stopped = True
                self.events.append(
                    {
                        "time": t,
                        "kind": "qp_failure",
                        "message": f"QP failed with {self.qp_solver} and {self._backup_name} "
                        f"(backup residual {sol.residual:.2e}): safe stop, reference frozen",
                    }
                )
                tau, status = self.safe_stop(t, q, qd, problem)
        if not recorded:  # for the observer of the next step: q̇, M/dt and h − τ of this one
            self._qd_prev[:] = qd
            np.multiply(self.M, 1.0 / self.dt, out=self._M_prev)
            np.subtract(self.data.nle, tau, out=self._c_prev)
        self._has_prev = True
        self._bookkeeping(t, q)
        if self.stopped:
            done = float(np.abs(qd).max()) < 1e-3
        else:
            done = t >= self._t_end + self._delay and self._seg == self._n_segments
        # positional (tau, done, qp_status, poi, values): cheaper than keywords at 1 kHz
        return StepOutput(tau, bool(done), status, poi_info, {"t_ref": self.t_ref})

    def _tabulate_reference(self) -> None:
        """Sample the plan on the control grid once (exact at the grid times under the plan's
        interpolation) into one table: a row per grid time, [the task frame's planned linear
        velocity (3), each task's reference columns (:meth:`Task.reference`)], so that each
        step only indexes it."""
        plan = self.plan
        t = np.arange(0.0, plan.t[-1] + 0.5 * self.dt, self.dt)
        q, qd, qdd = plan.sample(t)
        qdd[-1] = 0.0
        samples = PlanSamples(t, q, qd, qdd, self.model)
        p, R, v, _ = samples.frame(self.fid)
        self._ref_p, self._ref_R = p, R
        self._ref_len = len(t)
        self._t_end = float(plan.t[-1])
        self._n_segments = len(plan.segments)
        ends = np.array([seg.t1 for seg in plan.segments])
        self._rest_at_end = (
            np.abs(plan.sample(ends)[1]).max(axis=1) < 1e-9 if ends.size else np.zeros(0, bool)
        )
        columns = [v[:, :3], *(task.reference(samples) for task in self.tasks)]
        self._ref_table = np.ascontiguousarray(np.hstack(columns))
        assert self._ref_table.shape[1] == self.layout.ref_width

    def _ref_index(self, t: float) -> int:
        """The reference table's row nearest to plan time ``t`` ≥ 0 [s] (ties to even, as
        ``round``; the last row past the plan's end)."""
        x = t / self.dt
        k = int(x)
        frac = x - k  # exact
        if frac > 0.5 or (frac == 0.5 and k & 1):
            k += 1
        return k if k < self._ref_len else self._ref_len - 1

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
        :meth:`build_reference`. Both update the observer and the tasks' memories."""
        if self._cbuild is not None:
            return self._build_compiled(q, qd, k)
        return self.build_reference(q, qd, k)

    def step_data(self, q: np.ndarray, qd: np.ndarray, k: int) -> StepData:
        """This step's :class:`StepData` in numpy at reference index k: one pinocchio pass
        (computeAllTerms), the frames' kinematics, the observer's update (written into the
        controller's memory) and the POI beliefs."""
        model, data, lay = self.model, self.data, self.layout
        pin.computeAllTerms(model, data, q, qd)
        pin.updateFramePlacements(model, data)
        frames = {
            fid: FrameData(
                fid,
                pin.getFrameJacobian(model, data, fid, LWA),
                pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector,
                data.oMf[fid].translation,
                data.oMf[fid].rotation,
            )
            for fid in lay.frames
        }
        observed = self._has_prev and self.gains.observer_time_constant > 0
        if observed:
            self.d_hat[:] = observe(
                self.d_hat, self._prev, qd, lay.observer_alpha, lay.observer_limit, NUMPY
            )
        # h: the model's bias forces minus the estimated disturbance torque
        h = np.subtract(data.nle, self.d_hat, out=self.h)
        ref = self._ref_table[k]
        d = StepData(
            q=q,
            qd=qd,
            M=data.M,
            h=h,
            ref=ref,
            state=self._state.copy(),
            integrate=not self.stopped,
            frames=frames,
            pois=[PoiData(p, frames[f]) for p, f in zip(self.pois, self._poi_fids, strict=True)],
            v_ref=ref[lay.v_ref],
        )
        factored = False
        with np.errstate(invalid="ignore", divide="ignore"):
            for poi in d.pois:
                poi_direction(poi, qd, d.v_ref, NUMPY)
                if not poi.active:
                    poi.m_u, poi.v_safe = np.nan, np.inf
                    continue
                if self.fast_mass:
                    # m_u = 1 / (fᵀ M⁻¹ f), f = Jvᵀ u, with this step's link-side M
                    # (M − diag(armature); one Cholesky factorisation per step)
                    if not factored:
                        chol = scipy.linalg.cho_factor(data.M - self._armature_M)
                        factored = True
                    poi.y = scipy.linalg.cho_solve(chol, poi.f)
                    poi.m_u = 1.0 / float(poi.f @ poi.y)
                else:
                    poi.m_u = self.rm.mass_unchecked(q, poi.fid, poi.u)
                poi_safe_speed(poi, lay.grazing_cos, NUMPY)
                poi.v_safe = float(poi.v_safe)
        return d

    def build_reference(
        self, q: np.ndarray, qd: np.ndarray, k: int
    ) -> tuple[QPProblem, dict[str, dict[str, Any]]]:
        """:meth:`build` in numpy and pinocchio: the reference of the compiled build. Fills
        :class:`StepData` (:meth:`step_data`) and writes every task's and constraint's terms
        into the QP."""
        qp = self._qp
        d = self.step_data(q, qd, k)
        with np.errstate(invalid="ignore", divide="ignore"):
            qp.H[:] = 0.0
            qp.g[:] = 0.0
            for task in self.tasks:
                c = task.cost(d, NUMPY)
                if c.H is not None:
                    qp.H += c.H
                if c.g is not None:
                    qp.g += c.g
                if c.state is not None:
                    self._state[task.state_slice] = c.state
            qp.lb[:], qp.ub[:] = -BIG, BIG
            for con in self.constraints:
                rows, sl = con.rows(d, NUMPY), con.row_slice
                if con.kind == BOUNDS:
                    np.maximum(qp.lb, rows.lo, out=qp.lb)
                    np.minimum(qp.ub, rows.up, out=qp.ub)
                elif con.kind == EQUALITY:
                    qp.A[sl], qp.b[sl] = rows.C, rows.lo
                else:
                    qp.C[sl], qp.l[sl], qp.u[sl] = rows.C, rows.lo, rows.up
        for task in self._host_tasks:
            task.host_cost(q, d.pois, qp.g)
        self._monitor[:] = monitor_terms(
            d.frames[self.fid].J, self.d_hat, self.model.gravity.linear, self._overload_at, NUMPY
        )
        info: dict[str, dict[str, Any]] = {}
        for poi in d.pois:
            info[poi.poi.name] = {"v": poi.v, "m_u": float(poi.m_u), "v_safe": poi.v_safe}
        return qp, info

    # ------------------------------------------------------------- compiled path
    def _bind_compiled(self) -> None:
        """Compile (cached) and bind the build and check functions to the controller's
        buffers and pinocchio's data (views of fixed addresses)."""
        from qpctrl.wbc.compiled import POI_INFO, compile_controller

        n, data, qp = self._n, self.data, self._qp
        build, check, daqp_lib = compile_controller(self)
        if daqp_lib is not None and isinstance(self.solver, DaqpSolver):
            self.solver.bind_compiled(daqp_lib, self._qp.H, self._qp.g)
        for name, a in (
            ("M", data.M),
            ("nle", data.nle),
            ("J", data.J),
            ("dJ", data.dJ),
            ("s", self._s),
            ("ref", self._ref_table[0]),
            ("state", self._state),
            ("prev", self._prev),
            ("flags", self._flags),
        ):
            build.bind_in(name, a)
        for j, fid in enumerate(self.layout.frames):
            build.bind_in(f"p_f{j}", data.oMf[fid].translation)
            build.bind_in(f"R_f{j}", data.oMf[fid].rotation)
        self._state_out = np.zeros(self._state.size)
        self._info = np.zeros((len(self.pois), POI_INFO + n))
        # the POI beliefs for the tasks' host parts: views of the C code's outputs
        self._host_pois = []
        for i, (poi, fid) in enumerate(zip(self.pois, self._poi_fids, strict=True)):
            J = np.zeros((6, n), order="F")
            build.bind_out(f"J{i}", J)
            b = self._info[i]
            frame = FrameData(fid, J, None, None, None)
            self._host_pois.append(PoiData(poi, frame, v=b[:3], u=b[7:10], y=b[10:]))
        # per POI: its name, its beliefs and views of its info row (v; m_u, v_safe, active)
        self._host_rows = [
            (p.poi.name, p, b[:3], b[3:6]) for p, b in zip(self._host_pois, self._info, strict=True)
        ]
        outputs = [
            ("H", qp.H),
            ("g", qp.g),
            ("lb", qp.lb),
            ("ub", qp.ub),
            ("C", qp.C),
            ("l", qp.l),
            ("u", qp.u),
            ("h", self.h),
            ("state_out", self._state_out),
            ("monitor", self._monitor),
            ("info", self._info.reshape(-1)),
        ]
        if self.layout.n_eq:
            outputs += [("A", qp.A), ("b", qp.b)]
        for name, a in outputs:
            build.bind_out(name, a)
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
        # called straight through ctypes on the 1 kHz path (status 0: done); the build then
        # copies its memory into the state it reads and, once the solver exists, the QP's
        # rows and bounds into the solver's model (_bind_solver_model)
        build.set_copies([(self._state_out, self._state)])
        self._build_entry, self._build_arg = build.copy_entry
        self._check_entry, self._check_arg = check.entry
        self._check_gen: int | None = None  # the solver generation whose x ``check`` reads
        self._rows_gen: int | None = None  # the solver generation whose rows the build writes

    def _build_compiled(
        self, q: np.ndarray, qd: np.ndarray, k: int
    ) -> tuple[QPProblem, dict[str, dict[str, Any]]]:
        """:meth:`build` with the arithmetic in compiled C (``qpctrl.wbc.compiled``), then
        the tasks' host parts."""
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, q, qd)
        pin.updateFramePlacements(model, data)
        self._s_q[...] = q  # views of fixed address (``[...]``: no view made per step)
        self._s_qd[...] = qd
        self._cbuild.arg[self._ref_arg] = self._ref_base + k * self._ref_stride
        flags = (self._has_prev and self._observing, not self.stopped)
        if flags != self._flag_values:  # written when they change (twice a run, or a stop)
            self._flags[:] = self._flag_values = flags
        if self._build_entry(self._build_arg):
            raise QPError("the compiled build failed")
        info: dict[str, dict[str, Any]] = {}
        for name, poi, v, scalars in self._host_rows:
            m_u, v_safe, active = scalars.tolist()
            if active:
                info[name] = {"v": v.copy(), "m_u": m_u, "v_safe": v_safe}
            else:
                info[name] = {"v": v.copy(), "m_u": np.nan, "v_safe": np.inf}
            poi.m_u, poi.active = m_u, active
        for task in self._host_tasks:
            task.host_cost(q, self._host_pois, self._qp.g)
        return self._qp, info

    def _solve_checked(self, problem: QPProblem) -> tuple[int, np.ndarray | None]:
        """Solve (daqp or proxsuite) and check the solution in compiled C (the residuals of
        :meth:`QPProblem.residuals`, τ = M q̈ + h finite and within its limits); (status, τ),
        τ None when the solver or either check fails. The check also records the step for
        the observer."""
        solver: DaqpSolver | ProxQPSolver = self.solver  # type: ignore[assignment]  # _fast_check
        status = solver.solve_status(problem, rows_written=solver.generation == self._rows_gen)
        if solver.generation != self._check_gen:  # first solve or a cold restart: new buffers
            self._check_gen = solver.generation
            self._ccheck.bind_in("x", solver.solution_buffer())
            self._bind_solver_model(solver)
        if self._check_entry(self._check_arg):
            raise QPError("the compiled check failed")
        r, tau_ok = self._check_out.tolist()
        if status != SOLVED or r > FEASIBILITY_TOL or not tau_ok:
            return status, None
        return status, self._tau_buf.copy()

    def _bind_solver_model(self, solver: DaqpSolver | ProxQPSolver) -> None:
        """Let the compiled build write the QP's rows and bounds (A, b, C, l, u, lb, ub) into
        the solver's buffers too (``solver.model_views()``), so that its solve reads them
        there (``rows_written``)."""
        qp = self._qp
        copies = [(self._state_out, self._state)]
        copies += [(getattr(qp, name), v) for name, v in solver.model_views() if v.size]
        self._cbuild.set_copies(copies)
        self._rows_gen = solver.generation

    def _tau(self, sol: QPSolution) -> np.ndarray | None:
        """τ = M q̈ + h, or None when it is not finite or exceeds the torque limits."""
        tau = self.M @ sol.x
        tau += self.h
        if not (np.abs(tau) <= self._tau_tol).all():  # also False for NaN
            return None
        return tau

    @property
    def _backup_name(self) -> str:
        return "daqp" if self.qp_solver == "proxqp" else "proxqp"

    def _backup(self, problem: QPProblem) -> QPSolution:
        """The same QP by the other method, from scratch: daqp behind proxsuite, proxsuite
        behind daqp or quadprog."""
        n, (n_eq, n_in) = self.robot.n, (problem.b.shape[0], problem.l.shape[0])
        backup = DaqpSolver if self._backup_name == "daqp" else ProxQPSolver
        sol = backup(n, n_eq, n_in).solve(problem)
        if sol.status == SOLVED:
            self.backup_solves += 1
        return sol

    # --------------------------------------------------------------- fallback
    def safe_stop(
        self, t: float, q: np.ndarray, qd: np.ndarray, problem: QPProblem
    ) -> tuple[np.ndarray, int]:
        """Brake at time ``t`` [s] and hold: q̈ = −2 q̇ / T − (q − q_hold) / T² (T = T_stop,
        critically damped, q_hold the configuration where the stop began) within the torque
        limits and the safety rows; else gravity + damping, declared in the Log.

        The torque the arm needs is the model's plus a disturbance estimate of its own: the
        observer's update without the cap the tracking observer has (``observer_limit``
        guards the tracking loop against wind-up; a stop must carry an unknown payload with
        all the torque there is). With 20 kg at the iiwa's flange (47.5 % of the torque
        limits) the capped estimate let the arm fold onto joint 4's stop."""
        n, lay = self.robot.n, self.layout
        if self._stop_d is None or self._q_hold is None:
            self._stop_d, self._q_hold = self.d_hat.copy(), q.copy()
        elif self._has_prev:
            self._stop_d = observe(
                self._stop_d, self._prev, qd, lay.observer_alpha, self.lim.tau_max, NUMPY
            )
        shift = self.d_hat - self._stop_d  # h_stop = nle − d_stop = h + shift
        h_stop = self.h + shift
        T = self.gains.t_stop
        target = -2.0 * qd / T - (q - self._q_hold) / T**2
        stop = problem.copy()
        stop.H = np.eye(n)
        stop.g = -target
        stop.lb = np.full(n, -BIG)
        stop.ub = np.full(n, BIG)
        for c in self.constraints:
            if c.name == "torque":
                stop.l[c.row_slice] -= shift
                stop.u[c.row_slice] -= shift
        sol = ProxQPSolver(n, stop.b.shape[0], stop.l.shape[0]).solve(stop)
        tau = self.M @ sol.x + h_stop if sol.ok else None
        if tau is None or not (np.abs(tau) <= self._tau_tol).all():
            tau = np.clip(
                h_stop - 2.0 * self.lim.tau_max / self.lim.v_max * qd,
                -self.lim.tau_max,
                self.lim.tau_max,
            )
            if not self.events or self.events[-1]["kind"] != "safe_stop_damping":
                self.events.append(
                    {
                        "time": float(t),
                        "kind": "safe_stop_damping",
                        "message": "braking QP infeasible (the torque limits cannot brake and "
                        "hold the arm): gravity and disturbance estimate + damping",
                    }
                )
        return tau, FALLBACK

    def _monitor_overload(self, t: float) -> None:
        """Safe stop when the disturbance estimate (this step's, written by :meth:`build`) has
        been at the observer's cap on some joint for ``overload_time``, or has read a load at
        the task frame beyond the model's by more than ``load_margin`` for ``load_time``.

        What it reads of d̂ (:func:`qpctrl.wbc.step.monitor_terms`: the excess load m̂ and
        whether d̂ is at its cap) the build computed with the QP (in the compiled C where
        compiled); the thresholds are step counts computed once."""
        if not self._observing:
            return
        m_hat, capped = self._monitor.tolist()
        if self._load_hold:
            self.load_estimate = m_hat
            self._load_steps = self._load_steps + 1 if m_hat > self._load_margin else 0
            if self._load_steps >= self._load_hold:
                self._load_stop(t)
        if not self._overload_hold or self.stopped:
            return
        self._overload_steps = self._overload_steps + 1 if capped else 0
        if self._overload_steps >= self._overload_hold:
            cap = self.layout.observer_limit
            j = int(np.argmax(np.abs(self.d_hat) / cap))
            self.stopped = True
            self.events.append(
                {
                    "time": t,
                    "kind": "overload",
                    "message": f"disturbance torque at the observer's cap on "
                    f"{self.robot.joint_names[j]} ({self.d_hat[j]:+.1f} N m) for "
                    f"{1e3 * self.gains.overload_time:.0f} ms: a load the controller cannot "
                    "carry; safe stop, reference frozen",
                }
            )

    def _load_stop(self, t: float) -> None:
        """The excess-load monitor's stop (``WBCGains.load_margin``)."""
        hold = self.gains.load_time
        self.stopped = True
        self.events.append(
            {
                "time": t,
                "kind": "overload",
                "message": f"the load at {self.task_frame!r} reads {self.load_estimate:.1f} "
                f"kg above the model's (task.payload_kg, the heaviest declared) for "
                f"{1e3 * hold:.0f} ms: every reflected mass is larger than the safety rows "
                "assume; safe stop, reference frozen",
            }
        )

    # ----------------------------------------------------------- segments
    def _reference_time(self, t: float) -> float:
        """The plan time the reference is at: ``t`` less the waits so far. At a waypoint where
        the plan rests, the reference waits (at rest, on the waypoint) until the task frame
        has arrived within ``arrive_tol``, as a cell controller waits for "in position";
        where the plan does not rest it goes on (a moving reference cannot wait)."""
        t_ref = t - self._delay
        if t_ref > self._seg_t1 and self._rest_at_end[self._seg]:  # inf after the last
            self._delay = t - self._seg_t1
            t_ref = self._seg_t1
        return t_ref

    def _bookkeeping(self, t: float, q: np.ndarray) -> None:
        """A segment ends once its planned end time has passed and the task frame is within
        ``arrive_tol`` of the segment's end waypoint (honest: not copied from the plan)."""
        if self.t_ref < self._seg_t1:  # also after the last segment (inf)
            return
        s = self.plan.segments[self._seg]
        p = self.data.oMf[self.fid].translation
        if np.linalg.norm(p - self.waypoints[s.end].translation) <= self.arrive_tol:
            self.segments.append(
                Segment(name=s.name, start=s.start, end=s.end, t0=self._seg_t0, t1=t)
            )
            self._seg_t0 = t
            self._seg += 1
            self._seg_t1 = self._segment_end(self._seg)

    def _segment_end(self, i: int) -> float:
        """The planned end time [s] of segment i (inf past the last one)."""
        segs = self.plan.segments
        return float(segs[i].t1) if i < len(segs) else np.inf
