"""Multi-segment free-time optimal control of a scenario's task (CasADi + IPOPT).

Formulation
-----------
The task has S segments (waypoint to waypoint); each has its own free duration ``T_i`` and
``N`` intervals. Decision variables:

* states at the K = S N + 1 nodes: joint positions ``q_k`` and velocities ``q̇_k``;
* control: a joint acceleration ``q̈_k`` constant on each interval (normalised by ``a_max``);
* the segment durations ``T_i``;
* lifted variables ``y`` (one n-vector per POI and evaluation point) with ``M(q) y = Jvᵀ v``;
* with ``interval_ratio`` r > 1 (the default, 2), the length ``h_k`` of every interval.

Free interval lengths: the intervals of segment i sum to ``T_i`` and each lies in
``[T_i / (r N), r T_i / N]`` (the ``interval lengths`` rows); with r = 1 there are no ``h``
variables and ``h_k = T_i / N`` (the uniform grid). Why: a time-optimal profile switches
between the acceleration limits, the safety curve and the velocity limits several times per
segment; on a uniform grid each switch falls inside an interval whose single acceleration
must compromise, so the cycle time depends on N more than it should. With free lengths the
nodes move to the switches, and the default N comes closer to the finer grids' cycle time
(``bench/bench_planner.py --sections N`` measures T against N on both meshes; ``compare``
reports the default N's discretisation error). The bounds keep the grid from collapsing (an
interval of length -> 0 is a degenerate node; a long one spaces the check points apart).

Why piecewise-constant acceleration: it is the Plan artifact's own interpolation
(``piecewise_constant_acceleration``), so the discretisation is *exact*: the double
integrator ``q_{k+1} = q_k + h q̇_k + h²/2 q̈_k``, ``q̇_{k+1} = q̇_k + h q̈_k`` is the trajectory
the checker samples, with no integration error. Velocity is linear on an interval, so its
limits at the nodes hold everywhere; acceleration limits are exact. Only the nonlinear
quantities (torque, Cartesian pose, safety) can differ between nodes; they are handled below.

Constraints
-----------
Bounds on ``x``: joint positions and velocities at the nodes (exact, see above; zero velocity
at rest: every waypoint with ``rest_at_waypoints``, else the first and last node),
accelerations (box), durations. The rows of ``g`` are *constraint groups*
(:mod:`planner.groups`, one class per file, registered in ``DEFAULT_GROUPS``, in this order):

* ``dynamics``: the exact double integrator;
* ``torque``: ``RNEA(q, q̇, q̈)`` of the CasADi twin at both ends of every interval (q̈ jumps
  at nodes), within ``(1 − torque_margin) τ_max``;
* ``waypoint``: the task pose at the segment ends (equalities: position and orientation);
* ``tube`` (``path: line``): the task frame within ``tube_radius`` of the segment's line and
  its progress within [0, L] at every node;
* ``orientation`` (``orientation: hold``): within ``orientation_tolerance`` of the line's
  orientation at the frame's own progress s, ``R_ref(s) = R_start exp(s/L · log(R_startᵀ
  R_end))`` (the error is the sine-vector ``½ vee(R_refᵀ R − Rᵀ R_ref)``). The reference
  follows the progress, not the node index, so that the OCP and toppra follow the same path
  constraint;
* ``limits``: joint positions at the interval midpoints;
* ``lock`` (cross-check only): one joint tied to a nominal path;
* ``cone`` (``path: line``): the task frame's velocity in a cone of half-angle
  ``direction_cone`` around the line direction, at the moving nodes and the check points
  (else the optimiser zig-zags inside the tube toward directions of low reflected mass at
  the check points only);
* ``rcm`` (trocar scenarios): zero lateral RCM error ``e(q)`` of
  :class:`safemotion.rcm.RcmConstraint` at the nodes (a 5 µm band at the waypoints and the
  check points), insertion depth ``s(q)`` within ``[depth_min, depth_max]`` at the nodes;
* ``safety``: for every POI and its faces, at every node that is not at rest and at every
  check point between the nodes: the face's curve as a division-free row
  ``r(k s, k w) <= 0`` (its root form where it has one) with ``s = |v|²``, ``w = yᵀ M y``,
  ``M y = Jvᵀ v`` and ``k = (1 − safety_margin)⁻²`` (the curve's condition at speed
  ``|v| / (1 − margin)``: same mass ``s / w``, see ``ShiftedCurve``). At rest nodes the
  constraint is left off: its gradient vanishes there (constraint qualification) and it holds
  trivially.

A violated row is reported under its group's label (``OcpResult.violations``,
:func:`raise_infeasible`).

Face exposure: fixed per segment from the scenario's direction of motion, by the checker's
rule (:mod:`safemotion.safety.poi`: a face is exposed when the motion lies in its cone,
``cos(angle(v, a)) > c_f`` with ``c_f = face.exposure_cos``). For a POI at the task frame, the
frame moves along the segment direction ``d`` (tube) with its orientation held, so a face with
world axis ``a`` is *exposed* when ``d·a > c_f + grazing_cos``, *hidden* when
``d·a < c_f − grazing_cos`` and *grazing* otherwise. Hidden faces get no speed limit but the
prediction is enforced: ``v·a <= (c_f − grazing_cos) n(v)`` at the same evaluation points, with
``n(v)`` a smooth bound of ``|v|`` from the safe side (``sqrt(|v|² + ε²) − ε`` below it when
the factor is positive, ``sqrt(|v|² + ε²)`` above it when negative; ε = 1 mm/s), so the
motion stays ``grazing_cos`` outside the cone, the controller's margin. Grazing faces are
treated as exposed: a motion that close to the cone's edge may enter it by tracking error
alone, so anything else would be a plan that only looks safe. POIs at other frames move in
directions the task does not prescribe: all their faces count as exposed. A smooth exposure
weighting was rejected because it makes the safety constraint non-smooth at the switching
cosine and either exposes too much or admits exposures the checker counts.

Cost: ``Σ T_i + regularisation · Σ_i h_i Σ_k |q̈_k / a_max|² / n`` (small, documented: it
removes the acceleration chattering of a pure minimum-time problem on the singular arcs where
no limit is active; at the default 1e-3 s it changes the time by well under 1 %).

Implementation (timings: ``bench/bench_planner.py``): the groups' named point outputs are
stacked into one SX ``casadi.Function`` per kind of point (``f_node`` at the nodes, ``f_mid``
at the check points) mapped over the points; the NLP's ``f`` and ``g`` are assembled on MX
from these few calls and expanded to SX. IPOPT's constraint Jacobian and Hessian of the
Lagrangian are not CasADi's automatic ones: each point function is written as a function of
its own decision variables ``z`` (``f_node_z``, ``f_mid_z``), its dense Jacobian and its
Hessian ``∇²_z (λᵀ F)`` are generated as C, compiled once (``safemotion.codegen``, cached)
and scatter-added into the NLP's sparse matrices (:mod:`planner.compiled`); the rows written
on the decision variables directly (dynamics, midpoint positions, locked path) and the cost
are differentiated as SX. MUMPS runs with the AMF ordering. Several starts are solved in
forked worker processes (one per core, on machines with enough cores:
``planner.solve.RACE_MIN_CORES``) that inherit the built NLP.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
import time
from collections.abc import Iterator
from typing import Any

import casadi as ca
import numpy as np

from planner.budget import IterationMonitor, SharedCaps
from planner.groups import ConstraintGroup, Nlp, Point, default_groups
from planner.groups.base import REF_ROWS, GroupContext
from planner.layout import VariableLayout
from safemotion.exceptions import PlannerError
from safemotion.path import Line, task_lines
from safemotion.scenario import Scenario

__all__ = ["OcpOptions", "OcpResult", "TaskOcp", "exposure_table"]

FloatArray = np.ndarray


@dataclasses.dataclass(frozen=True)
class OcpOptions:
    """Options of :class:`TaskOcp`. The fields of the scenario's ``planner`` block have no
    default here (:class:`safemotion.scenario.PlannerSpec` holds them): build the options with
    :meth:`from_scenario`.

    Attributes:
        nodes_per_segment: Intervals N per segment.
        max_iter: Solver iteration limit.
        safety_margin: Speed margin [-] (module docstring).
        torque_margin: Torque margin [-].
        tube_radius: Tube radius [m]; 0 makes the line an equality at the nodes.
        orientation_tolerance: Orientation tolerance [rad]; 0: equality.
        regularisation: Weight [s] of the acceleration regularisation.
        solver: The NLP solver: ``ipopt`` (this NLP, IPOPT + MUMPS, compiled derivatives) or
            ``fatrop`` (the same NLP in stage order, :mod:`planner.stage_nlp`; no time limit,
            patience or progress lines: FATROP takes no iteration callback here).
        between_nodes: ``check`` or ``refine`` (:func:`planner.solve.plan_ocp`).
        interval_ratio: Free interval lengths within [1 / r, r] x T_i / N (module
            docstring); 1: the uniform grid.
        safety: Enforce the safety constraints (False: the no-safety optimum).
        grazing_cos: Margin [-] in cosine around a face's cone edge: grazing (treated as
            exposed) within it, and a hidden face's motion is kept this far outside the cone.
        midpoints: Intermediate checks between the nodes (safety, cone, RCM; positions at
            the interval midpoints).
        checks_per_interval: Check points per interval (at fractions j / (m + 1)); the
            default 1 (the midpoint) is chosen by measurement on every shipped scenario: the
            checker's 1 ms grid finds no unsafe sample in their plans, and each check point
            costs its lifted mass rows and their negative curvature (``bench_planner``).
        jerk_regularisation: Weight [s] of the squared acceleration steps.
        tol: IPOPT tolerance.
        verbose: IPOPT print level 5 (on stderr) instead of 0.
        lock_path: Optional nominal joint path per segment, each (M, n) samples over the
            segment's progress [0, 1]: joint ``lock_joint`` is then tied to it, which with the
            six task equalities locks the null space (cross-check with toppra).
        lock_joint: Joint index tied to the nominal path in ``lock_path`` mode.
        jit: Compile the NLP's functions with the C compiler (CasADi JIT).
        expand: Expand the NLP's MX functions to SX (not with ``compiled`` derivatives:
            see ``_build``).
        hessian: IPOPT's ``hessian_approximation`` (``exact`` or ``limited-memory``).
        ipopt_options: Further IPOPT options (name, value).
        direction_cone: Half-angle [rad] of the cone around the line direction that holds the
            task frame's velocity (``path: line``; :mod:`planner.groups.cone`).
        compiled: Constraint Jacobian and Hessian of the Lagrangian from compiled per-point
            derivatives (:mod:`planner.compiled`; off with ``jit``).
        extra_groups: Constraint groups added to the registered ones
            (:data:`planner.groups.DEFAULT_GROUPS`) for this OCP, after them.
        start_time_limit_s, start_patience: A start's budget (:mod:`planner.budget`).
        stop_beaten_starts: End a start whose cost is not below the objective of one that
            converged (:mod:`planner.budget`); off for the lower bound's relaxations.
        barrier_target: IPOPT's ``mu_target``: 0 solves for the optimum, a positive value
            for the point of the barrier's central path at that barrier (strictly inside
            every inequality, its cost a little above the optimum's; :data:`SAFE_PLAN_BARRIER`).
    """

    nodes_per_segment: int
    max_iter: int
    safety_margin: float
    torque_margin: float
    tube_radius: float
    orientation_tolerance: float
    regularisation: float
    solver: str
    between_nodes: str
    interval_ratio: float
    safety: bool = True
    grazing_cos: float = 0.05
    midpoints: bool = True
    checks_per_interval: int = 1
    jerk_regularisation: float = 1e-3
    tol: float = 1e-7
    verbose: bool = False
    lock_path: tuple[FloatArray, ...] | None = None
    lock_joint: int = 2
    jit: bool = False
    expand: bool = True
    hessian: str = "exact"
    ipopt_options: tuple[tuple[str, Any], ...] = ()
    direction_cone: float = 0.02
    compiled: bool = True
    extra_groups: tuple[ConstraintGroup, ...] = ()
    start_time_limit_s: float = 600.0
    start_patience: float = 4.0
    stop_beaten_starts: bool = True
    barrier_target: float = 0.0

    @classmethod
    def from_scenario(cls, scenario: Scenario, **overrides: Any) -> OcpOptions:
        """The scenario's ``planner`` block, then ``overrides`` (any field)."""
        p = scenario.spec.planner
        base: dict[str, Any] = {
            "nodes_per_segment": int(p.nodes_per_segment),
            "max_iter": int(p.max_iter),
            "safety_margin": float(p.safety_margin),
            "torque_margin": float(p.torque_margin),
            "tube_radius": float(p.tube_radius),
            "orientation_tolerance": float(p.orientation_tolerance),
            "regularisation": float(p.regularisation),
            "solver": str(p.solver),
            "between_nodes": str(p.between_nodes),
            "interval_ratio": float(p.interval_ratio),
            "start_time_limit_s": float(p.start_time_limit_s),
            "start_patience": float(p.start_patience),
        }
        base.update(overrides)
        return cls(**base)


@dataclasses.dataclass
class OcpResult:
    """Solution (or last iterate) of a :class:`TaskOcp`.

    Attributes:
        t: Node times (K,) [s]; q, qd (K, n); qdd (K, n) (the last row repeats the last
            interval's acceleration); durations (S,) [s].
        success: IPOPT converged.
        status: IPOPT return status.
        iterations: IPOPT iterations.
        solve_time_s: Wall time of the solve [s] (build excluded).
        build_time_s: Wall time to build the NLP [s].
        objective: Final cost [s].
        violations: Largest violation per constraint group (last iterate).
        t_wall_eval: IPOPT's function-evaluation times per kind [s].
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    durations: FloatArray
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    build_time_s: float
    objective: float
    violations: dict[str, float]
    t_wall_eval: dict[str, float]

    @property
    def total_time(self) -> float:
        return float(np.sum(self.durations))

    def worst_groups(self, tol: float = 1e-6) -> list[tuple[str, float]]:
        bad = [(k, v) for k, v in self.violations.items() if v > tol]
        return sorted(bad, key=lambda kv: -kv[1])


def _perp_basis(d: FloatArray) -> tuple[FloatArray, FloatArray]:
    a = np.eye(3)[int(np.argmin(np.abs(d)))]
    e1 = np.cross(d, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(d, e1)


#: Every segment may take at least this long [s] (:func:`duration_caps`).
MIN_DURATION_CAP: float = 60.0
#: A segment may take this many times the time it needs at the slowest speed the scenario
#: allows (:func:`duration_caps`).
DURATION_CAP_FACTOR: float = 10.0


def duration_caps(scenario: Scenario) -> FloatArray:
    """Upper bound of every segment's duration T_i [s] (S,), from the scenario: the segment
    at the slowest speed the task allows, ``L_i / min(nominal speed, every face's curve at
    100 kg)``, times :data:`DURATION_CAP_FACTOR`, and at least :data:`MIN_DURATION_CAP`
    (a fixed 60 s cap made a scenario whose safe speed is low run for 600 s undiagnosed)."""
    speeds = [float(scenario.spec.task.nominal_speed)]
    for poi in scenario.pois:
        speeds += [float(face.curve(100.0)) for face in poi.faces]
    slow = max(min(speeds), 1e-6)
    lengths = np.array([scenario.segment_length(i) for i in range(len(scenario.segments))])
    return np.maximum(MIN_DURATION_CAP, DURATION_CAP_FACTOR * lengths / slow)


def exposure_table(scenario: Scenario, grazing_cos: float = 0.05) -> list[list[list[str]]]:
    """Exposure of every face per segment: ``table[i][p][f]`` in {exposed, hidden, grazing}.

    See the module docstring (POIs at the task frame only can be hidden or grazing).
    """
    out: list[list[list[str]]] = []
    for i, (a, _b) in enumerate(scenario.segments):
        d = scenario.segment_direction(i)
        R_task = scenario.waypoints[a].rotation
        seg: list[list[str]] = []
        for poi in scenario.pois:
            faces = []
            for face in poi.faces:
                if face.axis is None or poi.frame != scenario.task_frame:
                    faces.append("exposed")
                    continue
                c = float(d @ (R_task @ face.axis)) - face.exposure_cos
                faces.append(
                    "exposed" if c > grazing_cos else "hidden" if c < -grazing_cos else "grazing"
                )
            seg.append(faces)
        out.append(seg)
    return out


#: The safe plan's barrier target (``OcpOptions.barrier_target``). Why a positive one: IPOPT
#: spends about half of a start's iterations taking the barrier from 3e-5 to 1e-9 while the
#: cycle shortens by about 0.5 %; stopping on the central path at 3e-6 keeps nine tenths of
#: that and ends with every row strictly met. Measured on the toppra start of every shipped
#: scenario (against 0; CHANGELOG): 1.1 to 1.8 times fewer iterations, cycles 0.02-0.06 %
#: longer than the optimum. The lower bound's relaxations and the no-safety optimum solve for
#: their optimum (0): a relaxation ended above it would not bound anything.
SAFE_PLAN_BARRIER: float = 3e-6

#: Starts that are already a solved motion of the task (a plan, or its restriction to a
#: segment, packed exactly: ``from_plan``, ``cycle``) run IPOPT's adaptive barrier rule
#: (:data:`WARM_IPOPT`): they start at a point that meets the constraints, often on its
#: bounds, and the adaptive rule takes the barrier from that point's own complementarity
#: instead of re-centring it at the monotone rule's first barrier.
WARM_STARTS = frozenset({"from_plan", "cycle"})
WARM_IPOPT: dict[str, Any] = {"mu_strategy": "adaptive", "mu_init": 0.1}


def ipopt_options(opt: OcpOptions) -> dict[str, Any]:
    """IPOPT's options of the OCP (then ``opt.ipopt_options``)."""
    return {
        "max_iter": int(opt.max_iter),
        "tol": opt.tol,
        "acceptable_tol": 1e-5,
        "constr_viol_tol": 1e-9,
        "print_level": 0,  # progress: one line per start (planner.budget)
        "max_wall_time": float(opt.start_time_limit_s),
        # monotone (Fiacco-McCormick) from 1e-2, chosen by measurement with one check point
        # per interval on every shipped scenario: the same optima as the adaptive rule at less
        # CPU time (bench_planner's whole section compares them side by side)
        "mu_strategy": "monotone",
        "mu_init": 1e-2,
        "linear_solver": "mumps",
        "mumps_pivot_order": 2,  # AMF: faster KKT factorisations than MUMPS' automatic choice
        # MUMPS' work space: IPOPT's default (1000 % above MUMPS' estimate) is allocated anew
        # at every factorisation and faulted in page by page (about 15 % of a solve's CPU in
        # system time); 200 % keeps it in the heap, and IPOPT doubles it if MUMPS asks
        "mumps_mem_percent": 200,
        "mu_target": float(opt.barrier_target),
        "nlp_scaling_method": "gradient-based",
        "bound_relax_factor": 1e-10,
        "hessian_approximation": opt.hessian,
        "sb": "yes",
        **dict(opt.ipopt_options),
    }


def _jit_dir() -> str:
    """Directory of CasADi's JIT sources (never the working directory)."""
    import tempfile

    d = os.path.join(tempfile.gettempdir(), "safemotion_planner_jit")
    os.makedirs(d, exist_ok=True)
    return d + os.sep


@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Redirect the C-level stdout (IPOPT's output) to stderr for the duration."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _layout(outputs: dict[str, Any]) -> dict[str, tuple[int, int]]:
    """Start row and size of every named output in the stacked point function."""
    out, start = {}, 0
    for name, expr in outputs.items():
        out[name] = (start, int(expr.numel()))
        start += int(expr.numel())
    return out


def _bound(value: Any, m: int) -> FloatArray:
    """A bound (scalar, or an array in its expression's shape: column-major) as (m,)."""
    a = np.asarray(value, float)
    return np.broadcast_to(a.reshape(-1, order="F") if np.ndim(value) else a, (m,)).copy()


class TaskOcp:
    """The free-time OCP of a scenario's task (module docstring).

    Args:
        scenario: The scenario (robot, task, POIs, limits).
        options: The options.
    """

    def __init__(self, scenario: Scenario, options: OcpOptions):
        t0 = time.perf_counter()
        self.sc = scenario
        self.opt = options
        self.robot = scenario.robot
        self.lines: list[Line] = task_lines(scenario)
        self.S = len(self.lines)
        self.N = int(options.nodes_per_segment)
        self.n = self.robot.n
        self.K = self.S * self.N + 1
        self.exposure = exposure_table(scenario, options.grazing_cos)
        self.duration_caps = duration_caps(scenario)
        self.use_safety = options.safety and len(scenario.pois) > 0
        if not 1.0 <= options.interval_ratio <= 10.0:
            raise PlannerError(f"planner.interval_ratio {options.interval_ratio}: valid: [1, 10]")
        #: Free interval lengths (``interval_ratio`` > 1, module docstring).
        self.free_mesh = options.interval_ratio > 1.0
        if self.free_mesh and options.solver == "fatrop":
            raise PlannerError(
                "planner.solver fatrop runs on the uniform grid: set planner.interval_ratio: 1"
            )
        groups = [*default_groups(), *options.extra_groups]
        names = [grp.name for grp in groups]
        dup = sorted({nm for nm in names if names.count(nm) > 1})
        if dup or "" in names:
            raise PlannerError(f"constraint group names must be unique and set: {names}")
        #: what the constraint groups see (planner.groups.base.GroupContext)
        self.context = GroupContext(
            sc=scenario,
            robot=self.robot,
            opt=options,
            n=self.n,
            lines=tuple(self.lines),
            exposure=self.exposure,
            use_safety=self.use_safety,
        )
        self.constraint_groups: list[ConstraintGroup] = [
            g for g in groups if g.active(self.context)
        ]
        self._build()
        self.build_time_s = time.perf_counter() - t0

    def __repr__(self) -> str:
        return f"TaskOcp({self.sc.name!r}, S={self.S}, N={self.N}, n={self.n})"

    def group(self, name: str) -> ConstraintGroup:
        """The active constraint group ``name``."""
        for grp in self.constraint_groups:
            if grp.name == name:
                return grp
        valid = ", ".join(g.name for g in self.constraint_groups)
        raise PlannerError(f"no active constraint group {name!r}; valid: {valid}")

    @property
    def has_checks(self) -> bool:
        """Whether there are check points between the nodes (and outputs to evaluate there)."""
        return bool(self.fractions()) and self.f_mid is not None

    # ------------------------------------------------------------------ point functions
    def _point_functions(self) -> None:
        """One SX function per kind of evaluation point (node, check point), stacking the
        active groups' named outputs (ordered by ``point_rank``, then registration), shared
        by all points; the same as functions of the point's own decision variables ``z``
        (``f_node_z``, ``f_mid_z``: compiled derivatives)."""
        n, sc, use = self.n, self.sc, self.use_safety
        ys = [ca.SX.sym(f"y{j}", n) for j in range(len(sc.pois))] if use else []
        pt = Point(self.context, ys)
        node_out: dict[str, Any] = {}
        mid_out: dict[str, Any] = {}
        order = sorted(enumerate(self.constraint_groups), key=lambda ig: (ig[1].point_rank, ig[0]))
        for _, grp in order:
            for outs, new in (
                (node_out, grp.node_outputs(self.context, pt)),
                (mid_out, grp.mid_outputs(self.context, pt)),
            ):
                for name, expr in new.items():
                    if name in outs and outs[name] is not expr:
                        raise PlannerError(
                            f"constraint group {grp.name!r} declares point output {name!r} "
                            "with another expression than an earlier group (share it through "
                            "Point.shared)"
                        )
                    outs.setdefault(name, expr)
        if not node_out:
            raise PlannerError("no constraint group has a node output (the waypoint group?)")
        q, v, a_in, a_out, ref = pt.q, pt.v, pt.a_in, pt.a_out, pt.ref
        self._node_outputs = _layout(node_out)
        #: row offsets of the outputs in the stacked node (check-point) function, (outputs + 1,)
        self.node_output_rows = np.cumsum([0] + [int(o.numel()) for o in node_out.values()])
        self.f_node = ca.Function("node", [q, v, a_in, a_out, ref, *ys], list(node_out.values()))
        self.f_node_z = ca.Function(
            "node_z", [ca.vertcat(q, v, a_in, a_out, *ys), ref], [ca.vertcat(*node_out.values())]
        )
        self.f_mid: ca.Function | None = None
        self.f_mid_z: ca.Function | None = None
        self._mid_outputs = _layout(mid_out)
        self.mid_output_rows = np.cumsum([0] + [int(o.numel()) for o in mid_out.values()])
        if mid_out:
            mid_in = [q, v, ref, *ys]
            self.f_mid = ca.Function("mid", mid_in, list(mid_out.values()))
            amax = ca.DM(self.robot.limits.a_max)
            # the check's time in its interval, c T: c the fraction of the interval and T its
            # length (free mesh), or c = fraction / N and T = T_i (uniform grid)
            T_seg, c = ca.SX.sym("T"), ca.SX.sym("c")
            ch = c * T_seg
            a_phys = a_in * amax
            mid_at = ca.Function("mid_at", mid_in, [ca.vertcat(*mid_out.values())])
            args = [q + ch * v + 0.5 * ch**2 * a_phys, v + ch * a_phys, ref, *ys]
            self.f_mid_z = ca.Function(
                "mid_z", [ca.vertcat(q, v, a_in, T_seg, *ys), ca.vertcat(ref, c)], [mid_at(*args)]
            )

    # ----------------------------------------------------------------------- the NLP
    def _node_references(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Per node: reference (REF_ROWS, K) and pose bounds (6, K) lo/hi (module docstring)."""
        N, K, sc, opt = self.N, self.K, self.sc, self.opt
        ref = np.zeros((REF_ROWS, K))
        lo = np.full((6, K), -np.inf)
        hi = np.full((6, K), np.inf)
        for i, line in enumerate(self.lines):
            d = line.direction
            e1, e2 = _perp_basis(d)
            rv = np.asarray(line.rotation_vector, float)  # start frame, over the whole line
            theta = float(np.linalg.norm(rv))
            axis = rv / theta if theta > 1e-12 else np.zeros(3)
            kappa = theta / line.length if line.length > 0 else 0.0  # rad per metre
            col = np.concatenate(
                [
                    line.start.translation,
                    e1,
                    e2,
                    d,
                    np.asarray(line.start.rotation).reshape(-1, order="F"),
                    axis,
                    [kappa],
                ]
            )
            for k in range(i * N, (i + 1) * N + 1):
                if k == i * N and i > 0:
                    continue  # the previous segment's end node (same waypoint)
                ref[:, k] = col
                if k == 0 or k == (i + 1) * N:
                    prog = 0.0 if k == 0 else line.length
                    lo[:, k] = hi[:, k] = [0, 0, prog, 0, 0, 0]
                    continue
                if sc.spec.task.path == "line":
                    r = opt.tube_radius
                    lo[:3, k] = [-r, -r, -r]
                    hi[:3, k] = [r, r, line.length + r]
                if sc.spec.task.orientation == "hold":
                    lo[3:, k] = -opt.orientation_tolerance
                    hi[3:, k] = opt.orientation_tolerance
        return ref, lo, hi

    def _build(self) -> None:
        """The NLP: x, the point functions at every node and check point, the rows of every
        active group, the bounds, the cost and the IPOPT instance.

        Longer than most functions on purpose: the steps share the symbols of x and the
        point outputs (a dozen names); split, each part would take most of them as
        arguments. The point functions, the references and the compiled derivatives are
        helpers."""
        self._point_functions()
        n, N, S, K = self.n, self.N, self.S, self.K
        opt, sc, lim = self.opt, self.sc, self.robot.limits
        Q = ca.MX.sym("Q", n, K)
        V = ca.MX.sym("V", n, K)
        A = ca.MX.sym("A", n, S * N)
        T = ca.MX.sym("T", S)
        P = len(sc.pois)
        use_safety = self.use_safety
        fr = self.fractions()
        Mmid = S * N * len(fr)
        Yn = [ca.MX.sym(f"Yn{j}", n, K) for j in range(P)] if use_safety else []
        Ym = [ca.MX.sym(f"Ym{j}", n, Mmid) for j in range(P)] if use_safety and Mmid else []
        free = self.free_mesh
        Hv = ca.MX.sym("H", 1, S * N)  # interval lengths (in x on the free mesh only)
        parts = [Q, V, A, T, *Yn, *Ym] + ([Hv] if free else [])
        self._shapes = [(x.shape, x.name()) for x in parts]
        x = ca.vertcat(*[ca.vec(p) for p in parts])
        self.nx = x.shape[0]
        #: where every variable lies in x (shared with the stage-ordered NLP)
        self.layout = VariableLayout(
            n=n,
            N=N,
            S=S,
            K=K,
            P=len(Yn),
            C=len(fr) if Ym else 0,
            free_mesh=free,
        )
        assert self.layout.nx == self.nx, (self.layout.nx, self.nx)

        seg_of_int = np.repeat(np.arange(S), N)  # segment of each interval
        sel = np.zeros((S, S * N))
        sel[seg_of_int, np.arange(S * N)] = 1.0 / N
        h_uniform = (ca.DM(sel).T @ T).T  # (1, S N): T_i / N on segment i's intervals
        h_int = Hv if free else h_uniform
        amax = ca.DM(lim.a_max)
        Aphys = A * ca.repmat(amax, 1, S * N)
        Hn = ca.repmat(h_int, n, 1)
        ref, pose_lo, pose_hi = self._node_references()
        wp = np.isfinite(pose_lo[0]) & (pose_lo[0] == pose_hi[0])
        rest_k = self.rest_nodes()
        nlp = Nlp(
            Q=Q,
            V=V,
            A=A,
            T=T,
            h=h_int,
            Hn=Hn,
            Aphys=Aphys,
            ref=ref,
            pose_lo=pose_lo,
            pose_hi=pose_hi,
            waypoint_nodes=np.flatnonzero(wp).tolist(),
            inner_nodes=np.flatnonzero(~wp).tolist(),
            has_checks=self.has_checks,
            nodes=list(range(K)),
            first_node=0,
            last_node=K - 1,
            rest_nodes=rest_k,
            moving_nodes=[k for k in range(K) if k not in set(rest_k)],
            closing_node=K - 1 if sc.is_cycle else None,
            segment_nodes=[list(range(i * N, (i + 1) * N + 1)) for i in range(S)],
            segment_checks=[
                [c * S * N + j for c in range(len(fr)) for j in range(i * N, (i + 1) * N)]
                for i in range(S)
            ],
        )

        # the point functions at every node and check point, by output name
        zero_col = ca.MX.zeros(n, 1)
        A_in = ca.horzcat(zero_col, A)
        A_out = ca.horzcat(A, zero_col)
        at_nodes = self.f_node.map(K).call([Q, V, A_in, A_out, ca.DM(ref), *Yn])
        values = {"node": dict(zip(self._node_outputs, at_nodes, strict=True))}
        if self.has_checks:
            assert self.f_mid is not None
            q0, v0 = Q[:, :-1], V[:, :-1]
            Qm = ca.horzcat(*[q0 + c * Hn * v0 + 0.5 * (c * Hn) ** 2 * Aphys for c in fr])
            Vm = ca.horzcat(*[v0 + c * Hn * Aphys for c in fr])
            ref_int = np.tile(ref[:, 1:], (1, len(fr)))  # an interval's end node carries its line
            at_checks = self.f_mid.map(Mmid).call([Qm, Vm, ca.DM(ref_int), *Ym])
            values["mid"] = dict(zip(self._mid_outputs, at_checks, strict=True))
        layout = {"node": (self._node_outputs, K), "mid": (self._mid_outputs, Mmid)}

        g: list[Any] = []
        lbg: list[FloatArray] = []
        ubg: list[FloatArray] = []
        self.blocks: list[tuple[str, int, int]] = []
        count = 0
        rest: list[tuple[int, Any]] = []  # rows not from a point function: (start, expr)
        srcs: list[tuple[str, FloatArray, list[int], int]] = []
        if free:  # the intervals of a segment sum to T_i, each within [1 / r, r] T_i / N
            ratio = float(opt.interval_ratio)
            for e_mesh, lo_, hi_ in (
                (ca.DM(sel * N) @ Hv.T - T, 0.0, 0.0),
                (ca.vec(Hv - h_uniform / ratio), 0.0, np.inf),
                (ca.vec(ratio * h_uniform - Hv), 0.0, np.inf),
            ):
                rest.append((count, e_mesh))
                g.append(e_mesh)
                lbg.append(_bound(lo_, e_mesh.shape[0]))
                ubg.append(_bound(hi_, e_mesh.shape[0]))
                self.blocks.append(("interval lengths", count, count + e_mesh.shape[0]))
                count += e_mesh.shape[0]
        for grp in self.constraint_groups:
            for r in grp.rows(self.context, nlp):
                if r.kind is None:
                    e = ca.vec(r.expr)
                    rest.append((count, e))
                else:
                    names, npts = layout[r.kind]
                    if r.output not in names:
                        raise PlannerError(
                            f"constraint group {grp.name!r}: no {r.kind} output {r.output!r}; "
                            f"valid: {', '.join(names)}"
                        )
                    start, size = names[r.output]
                    val = values[r.kind][r.output]
                    rows = list(range(size)) if r.rows is None else list(r.rows)
                    pts = list(range(npts)) if r.points is None else list(r.points)
                    if r.rows is not None or r.points is not None:
                        val = val[rows, pts]
                    e = ca.vec(val)
                    srcs.append((r.kind, start + np.asarray(rows, int), pts, count))
                m = e.shape[0]
                g.append(e)
                lbg.append(_bound(r.lo, m))
                ubg.append(_bound(r.hi, m))
                self.blocks.append((r.label, count, count + m))
                count += m

        # bounds on x
        vmax = np.tile(lim.v_max, K).reshape(K, n).T.copy()
        vlo = -vmax.copy()
        for k in self.rest_nodes():
            vmax[:, k] = 0.0
            vlo[:, k] = 0.0
        lb = [
            np.tile(lim.q_min, K),
            vlo.reshape(-1, order="F"),
            -np.ones(n * S * N),
            np.full(S, 0.02),
        ]
        ub = [
            np.tile(lim.q_max, K),
            vmax.reshape(-1, order="F"),
            np.ones(n * S * N),
            self.duration_caps,
        ]
        # the lifted y = M⁻¹ Jvᵀ Jv v are fixed by their equalities: unbounded (a box of ±1e3
        # capped the speed of the light trocar wrists, whose y reach 3e3 at toppra's speed)
        for y in [*Yn, *Ym]:
            lb.append(np.full(y.numel(), -np.inf))
            ub.append(np.full(y.numel(), np.inf))
        if free:  # positive (the rows above bound them relative to T_i)
            lb.append(np.full(S * N, 1e-4))
            ub.append(np.full(S * N, np.inf))
        self.lbx, self.ubx = np.concatenate(lb), np.concatenate(ub)

        dA = A[:, 1:] - A[:, :-1]
        cost = (
            ca.sum1(T)
            + opt.regularisation * ca.sum2(h_int * ca.sum1(A**2)) / n
            + opt.jerk_regularisation * ca.sumsqr(dA) / (n * N)
        )
        self.g = ca.vertcat(*g)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.point_rows = srcs  # (kind, stacked output rows, points, first row of g)
        self._x = x
        self._parts = parts
        problem = {"x": x, "f": cost, "g": self.g}
        ipopt = ipopt_options(opt)
        if opt.solver not in ("ipopt", "fatrop"):
            raise PlannerError(f"planner.solver {opt.solver!r}: valid: ipopt, fatrop")
        self.caps = SharedCaps()
        self.monitor = IterationMonitor(
            x.numel(),
            self.g.numel(),
            self.lbg,
            self.ubg,
            self.caps,
            float(opt.start_time_limit_s),
            opt.verbose,
            opt.stop_beaten_starts,
        )
        solver_opts: dict[str, Any] = {
            opt.solver: ipopt,
            "print_time": False,
            "error_on_fail": False,
            "expand": opt.expand,
            "iteration_callback": self.monitor,
        }
        self.g_fun = ca.Function("g", [x], [self.g])
        self.stage_nlp = None
        if opt.solver == "fatrop":  # the same NLP in stage order (planner.stage_nlp)
            from planner.stage_nlp import StageNlp

            self.stage_nlp = StageNlp(self, "fatrop")
            return
        self._compiled = opt.compiled and opt.hessian == "exact" and not opt.jit
        if self._compiled:
            hess, jac = self._compiled_derivatives(x, cost, rest, srcs, fr)
            solver_opts["hess_lag"], solver_opts["jac_g"] = hess, jac
            # IPOPT then calls only f, g and the cost gradient of the NLP itself: their MX
            # graph runs about as fast as its expansion, and expanding it took most of the
            # build, for the same iterates (the build time is in bench/bench_planner.py)
            solver_opts["expand"] = False
        if opt.jit:
            solver_opts.update(
                {
                    "jit": True,
                    "compiler": "shell",
                    "jit_options": {"flags": ["-O1"], "verbose": False, "directory": _jit_dir()},
                }
            )
        self.solver = ca.nlpsol("ocp", opt.solver, problem, solver_opts)
        self._problem, self._solver_opts = problem, solver_opts
        self._warm_solver: Any = None

    def _solver_for(self, start: str) -> Any:
        """The IPOPT instance for the start named ``start``: :data:`WARM_IPOPT`'s barrier rule
        for the :data:`WARM_STARTS` (built on first use; options the caller gave win)."""
        if start not in WARM_STARTS or self.opt.solver != "ipopt":
            return self.solver
        if self._warm_solver is None:
            given = dict(self.opt.ipopt_options)
            warm = {k: v for k, v in WARM_IPOPT.items() if k not in given}
            opts = {**self._solver_opts, "ipopt": {**self._solver_opts["ipopt"], **warm}}
            self._warm_solver = ca.nlpsol("ocp_warm", "ipopt", self._problem, opts)
        return self._warm_solver

    def _compiled_derivatives(
        self,
        x: Any,
        cost: Any,
        rest: list[tuple[int, Any]],
        srcs: list[tuple[str, FloatArray, list[int], int]],
        fr: list[float],
    ) -> tuple[ca.Function, ca.Function]:
        """IPOPT's ``nlp_hess_l`` and ``nlp_jac_g`` from compiled per-point derivatives.

        The point functions' part is scattered from compiled per-point Jacobians and Hessians
        (:mod:`planner.compiled`); the rest (cost, dynamics, midpoint positions: low-degree
        polynomials) is differentiated as SX.
        """
        from planner.compiled import points_hessian, points_jacobian

        n, K, nx = self.n, self.K, self.nx
        ng = self.g.shape[0]
        Mmid = self.S * self.N * len(fr)
        lam: dict[str, Any] = {
            "node": np.full((int(self.node_output_rows[-1]), K), -1),
            "mid": np.full((int(self.mid_output_rows[-1]), Mmid), -1) if Mmid else None,
        }
        for kind, rows, cols, start in srcs:
            idx = start + np.arange(len(rows) * len(cols)).reshape(len(cols), len(rows))
            lam[kind][np.ix_(np.asarray(rows, dtype=int), np.asarray(cols, dtype=int))] = idx.T
        kinds = self.point_kinds(self.index, nx, lam["node"], lam["mid"])
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", ng)
        l_rest = lam_f * cost
        for start, e in rest:
            l_rest = l_rest + ca.dot(lam_g[start : start + e.shape[0]], e)
        f_rest = ca.Function("l_rest", [x, lam_f, lam_g], [l_rest]).expand()
        xs, lfs, lgs = ca.SX.sym("x", nx), ca.SX.sym("lf"), ca.SX.sym("lg", ng)
        h_rest = ca.Function(
            "h_rest", [xs, lfs, lgs], [ca.triu(ca.hessian(f_rest(xs, lfs, lgs), xs)[0])]
        )
        H = h_rest(x, lam_f, lam_g) + points_hessian(
            kinds, x, lam_g, nx, f"ocp{n}", self.point_flags
        )
        p = ca.MX.sym("p", 0, 1)
        hess = ca.Function(
            "nlp_hess_l",
            [x, p, lam_f, lam_g],
            [ca.triu(H)],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )
        # rows of g outside the point functions: an SX Jacobian, placed by a selection matrix
        r_rows = [start + np.arange(e.shape[0]) for start, e in rest]
        rr = np.concatenate(r_rows) if r_rows else np.zeros(0, int)
        place = ca.DM(ca.Sparsity.triplet(ng, len(rr), rr.tolist(), list(range(len(rr)))), 1.0)
        g_rest = ca.Function("g_rest", [x], [ca.vertcat(*[e for _, e in rest])]).expand()
        gs = g_rest(xs)
        j_rest = ca.Function("j_rest", [xs], [place @ gs, place @ ca.jacobian(gs, xs)])
        g_p, J_p = points_jacobian(kinds, x, nx, ng, f"ocp{n}", self.point_flags)
        g_r, J_r = j_rest(x)
        jac = ca.Function(
            "nlp_jac_g", [x, p], [ca.densify(g_p + g_r), J_p + J_r], ["x", "p"], ["g", "jac_g_x"]
        )
        return hess, jac

    @property
    def point_flags(self) -> tuple[str, ...]:
        """Compiler flags of the point functions: :data:`planner.compiled.RELAXATION_FLAGS`
        without safety rows, else the default."""
        from planner.compiled import RELAXATION_FLAGS
        from safemotion.codegen import FLAGS

        return FLAGS if self.use_safety else RELAXATION_FLAGS

    def index(self, block: str, k: int, p: int = 0, c: int = 0) -> np.ndarray | None:
        """Indices into ``x`` of one block at node or interval ``k``
        (:meth:`planner.layout.VariableLayout.index`)."""
        return self.layout.index(block, k, p, c)

    def point_kinds(
        self,
        at: Any,
        zero: int,
        lam_node: np.ndarray,
        lam_mid: np.ndarray | None,
    ) -> list[Any]:
        """The node and check-point functions as :class:`planner.compiled.PointKind` on a
        layout of the variables: ``at(block, k, p, c)`` gives the indices of a block
        (:meth:`index`'s names and meaning), ``zero`` the index of the constant 0 (read
        where ``at`` gives None); ``lam_node`` (rows, K) and
        ``lam_mid`` (rows, S N C) the rows of ``g`` of every output (-1: none)."""
        from planner.compiled import PointKind

        S, N, K = self.S, self.N, self.K
        P = len(self.sc.pois) if self.use_safety else 0

        def or_zero(i: np.ndarray | None) -> np.ndarray:
            return np.full(self.n, zero) if i is None else i

        ref, _, _ = self._node_references()
        zn = [
            np.concatenate(
                [at("q", k), at("v", k), or_zero(at("a_in", k)), or_zero(at("a_out", k))]
                + [at("yn", k, p) for p in range(P)]
            )
            for k in range(K)
        ]
        kinds = [PointKind(self.f_node_z, np.array(zn).T, ref, lam_node)]
        fr = self.fractions()
        if lam_mid is None or not fr or self.f_mid_z is None:
            return kinds
        # f_mid_z's time input times its parameter is the check's time in the interval:
        # the interval's length and the fraction, or (uniform grid) T_i and fraction / N
        length, per = ("h", 1.0) if self.free_mesh else ("tau", 1.0 / N)
        zm, pm = [], []
        for c, frac in enumerate(fr):
            for i in range(S * N):
                zm.append(
                    np.concatenate(
                        [at("q", i), at("v", i), at("a_out", i), at(length, i)]
                        + [at("ym", i, p, c) for p in range(P)]
                    )
                )
                pm.append(np.concatenate([ref[:, i + 1], [frac * per]]))
        kinds.append(PointKind(self.f_mid_z, np.array(zm).T, np.array(pm).T, lam_mid))
        return kinds

    def fractions(self) -> list[float]:
        """Fractions of an interval where the safety is checked between the nodes."""
        if not self.opt.midpoints or self.opt.checks_per_interval < 1:
            return []
        m = int(self.opt.checks_per_interval)
        return [(j + 1) / (m + 1) for j in range(m)]

    def rest_nodes(self) -> list[int]:
        if self.sc.spec.task.rest_at_waypoints:
            return [i * self.N for i in range(self.S + 1)]
        return [0, self.K - 1]

    # ------------------------------------------------------------------- guesses / solve
    def pack(
        self,
        q: FloatArray,
        durations: FloatArray,
        qd: FloatArray | None = None,
        qdd: FloatArray | None = None,
        h: FloatArray | None = None,
    ) -> FloatArray:
        """Initial guess vector from node configurations q (K, n) and durations (S,).

        Without ``qd`` (K, n) and ``qdd`` (S N, n, per interval), velocities and accelerations
        are finite differences of q on the guess' time grid (consistent with the dynamics up
        to O(h)), and a segment whose finite-difference velocities exceed the joint limits is
        slowed down until they are at 90 % of them (a guess that moves a branch change in the
        nominal time starts IPOPT far from feasible). The lifted y solve M y = Jvᵀ v
        numerically. ``h`` (S N,) [s]: the intervals' lengths of ``qd``, ``qdd`` (free mesh
        only; default the uniform grid ``T_i / N``).
        """
        n, N, S, K = self.n, self.N, self.S, self.K
        durations = np.asarray(durations, float).copy()
        v_max = self.robot.limits.v_max
        if h is not None and not self.free_mesh:
            raise PlannerError("interval lengths given to a uniform-grid OCP (interval_ratio 1)")
        if h is not None and (qd is None or qdd is None):
            raise PlannerError("interval lengths are the grid of qd and qdd: give all three")
        lengths = np.repeat(durations / N, N)
        if qd is not None and qdd is not None:
            if h is not None:
                lengths = np.asarray(h, float).reshape(-1)
            vel, acc = np.asarray(qd, float), np.asarray(qdd, float)
        else:
            for _ in range(3):
                lengths = np.repeat(durations / N, N)
                t = np.concatenate([[0.0], np.cumsum(lengths)])
                vel = np.gradient(q, t, axis=0)
                ratio = np.max(np.abs(vel) / v_max, axis=1)  # (K,)
                seg = np.array([ratio[i * N : (i + 1) * N + 1].max() for i in range(S)])
                if np.all(seg <= 1.0):
                    break
                durations *= np.maximum(seg / 0.9, 1.0)
            for k in self.rest_nodes():
                vel[k] = 0.0
            acc = np.diff(vel, axis=0) / lengths[:, None]
        qd, qdd = vel, acc
        a = np.clip(qdd / self.robot.limits.a_max, -1, 1)
        vals = [q.T, qd.T, a.T, np.asarray(durations, float).reshape(S, 1)]
        P = len(self.sc.pois)
        if self.opt.safety and P:
            fr = self.fractions()
            qm = (
                np.vstack(
                    [
                        q[:-1]
                        + c * lengths[:, None] * qd[:-1]
                        + 0.5 * (c * lengths[:, None]) ** 2 * qdd
                        for c in fr
                    ]
                )
                if fr
                else None
            )
            vm = np.vstack([qd[:-1] + c * lengths[:, None] * qdd for c in fr]) if fr else None
            Yn, Ym = [], []
            for poi in self.sc.pois:
                Yn.append(self._y(q, qd, poi.frame))
                if qm is not None and vm is not None:
                    Ym.append(self._y(qm, vm, poi.frame))
            vals += Yn + Ym
        if self.free_mesh:
            vals.append(lengths.reshape(1, -1))
        out = [np.asarray(v, float).reshape(-1, order="F") for v in vals]
        x0 = np.concatenate(out)
        assert x0.shape[0] == self.nx, (x0.shape, self.nx)
        del n, K
        return x0

    def _y(self, q: FloatArray, qd: FloatArray, frame: str) -> FloatArray:
        rob = self.robot
        out = np.zeros((rob.n, q.shape[0]))
        for k in range(q.shape[0]):
            Jv = rob.frame_jacobian(q[k], frame)[:3]
            M = rob.mass_matrix(q[k], with_armature=bool(self.sc.with_armature))
            out[:, k] = np.linalg.solve(M, Jv.T @ (Jv @ qd[k]))
        return out

    def unpack(self, x: FloatArray) -> dict[str, FloatArray]:
        out, i = {}, 0
        for shape, name in self._shapes:
            m = shape[0] * shape[1]
            out[name] = np.asarray(x[i : i + m]).reshape(shape, order="F")
            i += m
        return out

    def violations(self, x: FloatArray) -> dict[str, float]:
        """Largest violation per constraint group and of the variable bounds at x."""
        gval = np.asarray(self.g_fun(x)).reshape(-1)
        viol = np.maximum(self.lbg - gval, gval - self.ubg)
        viol = np.nan_to_num(viol, nan=np.inf)
        out: dict[str, float] = {}
        for name, a, b in self.blocks:
            if b > a:
                out[name] = max(out.get(name, 0.0), float(np.max(viol[a:b])))
        xb = np.maximum(self.lbx - x, x - self.ubx)
        parts = self.unpack(xb)
        for key, label in (
            ("Q", "joint position limits"),
            ("V", "joint velocity limits / rest"),
            ("A", "joint acceleration limits"),
            ("T", "segment durations"),
            ("H", "interval lengths"),
        ):
            if key in parts:
                out[label] = max(out.get(label, 0.0), float(np.max(parts[key])))
        return out

    def solve(self, x0: FloatArray, name: str = "start") -> OcpResult:
        """Run IPOPT from x0 (the start ``name``, for progress lines and the budget of
        :mod:`planner.budget`); never raises on non-convergence (see ``success``)."""
        if self.stage_nlp is not None:
            return self.stage_nlp.solve(x0)[0]
        t0 = time.perf_counter()
        self.monitor.begin(name)
        solver = self._solver_for(name)
        with _stdout_to_stderr():
            sol = solver(x0=x0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        wall = time.perf_counter() - t0
        st = solver.stats()
        x = np.asarray(sol["x"]).reshape(-1)
        parts = self.unpack(x)
        T = parts["T"].reshape(-1)
        h = parts["H"].reshape(-1) if self.free_mesh else np.repeat(T / self.N, self.N)
        t = np.concatenate([[0.0], np.cumsum(h)])
        a = parts["A"].T * self.robot.limits.a_max[None, :]
        qdd = np.vstack([a, a[-1:]])
        evals = {
            k.replace("t_wall_", ""): float(v)
            for k, v in st.items()
            if k.startswith("t_wall_") and isinstance(v, float)
        }
        return OcpResult(
            t=t,
            q=parts["Q"].T.copy(),
            qd=parts["V"].T.copy(),
            qdd=qdd,
            durations=T,
            success=bool(st.get("success", False)) and self.monitor.stop_reason is None,
            status=(
                f"stopped: {self.monitor.stop_reason}"
                if self.monitor.stop_reason
                else str(st.get("return_status", "?"))
            ),
            iterations=int(st.get("iter_count", -1)),
            solve_time_s=wall,
            build_time_s=self.build_time_s,
            objective=float(sol["f"]),
            violations=self.violations(x),
            t_wall_eval=evals,
        )


def raise_infeasible(res: OcpResult, what: str, first: list[str] | None = None) -> None:
    """Raise :class:`PlannerError` naming the constraint groups that were not met.

    ``first``: groups a necessary-condition check or a hint identified as the cause (listed
    first, also with no measured violation: a duration at its cap violates nothing).
    """
    groups = res.worst_groups()
    if first:
        named = [(g, res.violations.get(g, 0.0)) for g in first if g not in dict(groups)]
        groups = sorted(groups + named, key=lambda gv: (gv[0] not in first, -gv[1]))
    if not groups:
        groups = [("(no group violated: the solver stopped for another reason)", 0.0)]
    listing = "; ".join(f"{g}: {v:.3g}" for g, v in groups[:4])
    raise PlannerError(
        f"{what}: IPOPT status {res.status} after {res.iterations} iterations; "
        f"constraint groups not met (largest violation): {listing}",
        groups,
    )
