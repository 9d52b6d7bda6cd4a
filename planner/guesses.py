"""Initial guesses of the OCP: inverse kinematics at the waypoints and along the lines.

Null-space branches (the first paper's self-motion, Fig. 2b):

* ``nominal``: every waypoint by IK nearest the home posture (``Scenario.waypoint_configuration``);
  the first start is this path at toppra's timing (``toppra``: :func:`toppra_guess`), the
  nominal time law only where toppra fails;
* ``min_mass``: at every waypoint that starts or ends a segment whose faces are exposed, the
  global minimum of the reflected mass (in that segment's direction of motion, at the POI)
  over the self-motion within the joint limits; other waypoints nominal;
* ``min_mass_k``: the k-th lowest reachable local minimum (another branch: elbow left/right);
* ``blocks`` (:func:`guess_from_blocks`, made by :func:`planner.solve.plan_ocp`): the
  solutions of the sequence's detours a -> b -> a, joined by the lines.

Between the waypoints the guess follows the line: IK at each node, seeded by the previous node
and pulled toward the interpolation of the two end configurations, so that it stays on the
chosen branch. Times come from the nominal time law (``path.TimeLaw``).

Trocar scenarios (``scenario.trocar``): IK without the trocar gives a shaft that misses it by
centimetres, a guess the OCP's RCM equalities then have to repair. There every node of the
whole cycle is solved by :func:`safemotion.rcm.rcm_ik` (task pose *and* zero lateral error), in
sequence order, each node warm-started from the previous one, so the guess is one continuous
trocar-consistent path (:func:`safemotion.nominal.trocar_cycle`). The null space left by the
trocar and the task (one DOF for ``ur5_rcm``: the parallel-axis wrist; two for ``panda_rcm``:
elbow and wrist) is chosen by a posture: ``nominal`` pulls toward ``q_home`` with the wrist
balanced (``q7 = q8``, where the robot has the paper's wrist joints); ``min_mass`` pulls
toward, at every waypoint that touches an exposed segment, the configuration of least reflected
mass (first POI, segment direction) reached by projected-gradient descent on that self-motion
(:func:`trocar_min_mass`), interpolated along the lines.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from safemotion.exceptions import PlannerError, SafemotionError
from safemotion.nominal import line_path, null_projector, rcm_of, trocar_cycle
from safemotion.path import TimeLaw
from safemotion.rcm import RcmConstraint, rcm_ik
from safemotion.reflected_mass import ReflectedMass
from safemotion.scenario import Scenario
from safemotion.selfmotion import trace_self_motion, wrap_into_limits

__all__ = [
    "Guess",
    "branch_configurations",
    "guess_from_blocks",
    "guess_from_plan",
    "guesses",
    "plan_on_grid",
    "toppra_guess",
    "trocar_min_mass",
]


@dataclasses.dataclass(frozen=True)
class Guess:
    """An initial guess: node configurations (K, n), segment durations (S,), a label; for a
    solved motion also its node velocities (K, n), interval accelerations (K - 1, n) and
    interval lengths (K - 1,), so that it is packed exactly (:meth:`TaskOcp.pack`)."""

    name: str
    q: np.ndarray
    durations: np.ndarray
    waypoint_q: dict[str, np.ndarray]
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    h: np.ndarray | None = None


def _critical_direction(scenario: Scenario, name: str, exposure: list[list[list[str]]]) -> Any:
    """Direction of motion of the first exposed segment that touches waypoint ``name``."""
    for i, (a, b) in enumerate(scenario.segments):
        if name in (a, b) and any(k != "hidden" for faces in exposure[i] for k in faces):
            return scenario.segment_direction(i)
    return None


#: self-motion loops already traced, by robot (identity), waypoint configuration, direction
#: and frames: the certificate's one-segment problems and the guesses' ranks ask for the same
#: waypoint's loop again (a trace takes 0.3 s). Bounded; the robot is kept with its entry so
#: that its id is not reused.
_LOOPS: dict[tuple[Any, ...], tuple[Any, Any]] = {}
_LOOPS_MAX = 256


def _self_motion(scenario: Scenario, q_nom: np.ndarray, u: np.ndarray, poi_frame: str) -> Any:
    """The self-motion loop through ``q_nom`` (:func:`trace_self_motion`, memoised), or None
    when it cannot be traced."""
    robot = scenario.robot
    key = (
        id(robot),
        q_nom.tobytes(),
        np.asarray(u, float).tobytes(),
        scenario.task_frame,
        poi_frame,
        bool(scenario.with_armature),
    )
    hit = _LOOPS.get(key)
    if hit is not None and hit[0] is robot:
        return hit[1]
    try:
        sm = trace_self_motion(
            robot,
            q_nom,
            u,
            frame=scenario.task_frame,
            poi_frame=poi_frame,
            step=0.02,
            with_armature=bool(scenario.with_armature),
        )
    except SafemotionError:
        sm = None
    if len(_LOOPS) >= _LOOPS_MAX:
        _LOOPS.clear()
    _LOOPS[key] = (robot, sm)
    return sm


def branch_configurations(
    scenario: Scenario, exposure: list[list[list[str]]], rank: int = 0
) -> dict[str, np.ndarray]:
    """Waypoint configurations at the ``rank``-th lowest reachable mass minimum (module doc)."""
    robot = scenario.robot
    poi_frame = scenario.pois[0].frame if scenario.pois else scenario.task_frame
    out: dict[str, np.ndarray] = {}
    for name in dict.fromkeys(scenario.sequence):
        q_nom = scenario.waypoint_configuration(name)
        u = _critical_direction(scenario, name, exposure)
        sm = None if u is None or robot.n - 6 != 1 else _self_motion(scenario, q_nom, u, poi_frame)
        if sm is None:
            out[name] = q_nom
            continue
        mins = sorted(
            (e for e in sm.extrema if e.kind == "min" and e.reachable), key=lambda e: e.m_u_kg
        )
        if not mins:
            reach = np.flatnonzero(sm.reachable)
            if reach.size == 0:
                out[name] = q_nom
                continue
            k = int(reach[np.argmin(sm.m_u[reach])])
            out[name] = wrap_into_limits(robot, sm.q[k])
            continue
        # the trace is continuous in q: a reachable extremum may lie 2π off the limit range
        out[name] = wrap_into_limits(robot, mins[min(rank, len(mins) - 1)].q)
    return out


def trocar_min_mass(
    scenario: Scenario,
    rcm: RcmConstraint,
    exposure: list[list[list[str]]],
    wq: dict[str, np.ndarray],
    max_iter: int = 60,
    radius: float = 0.3,
) -> dict[str, np.ndarray]:
    """Per waypoint: the least reflected mass on its trocar self-motion (module docstring).

    Projected-gradient descent of m_u (first POI, direction of the first exposed segment at
    the waypoint) in the null space of [J_rcm; J_task], each trial put back on the pose and
    the trocar by :func:`rcm_ik`; waypoints without an exposed segment keep ``wq``. The descent
    stays within ``radius`` [rad] (max norm) of ``wq``: on the trocar robots the global minimum
    sits at the wrist's extremes and flips sides with the direction of motion (q7 from -1.4 to
    +1.3 rad between c0 and c6 of ``rcm_ur5``), which would make a discontinuous guess.
    """
    robot, frame = scenario.robot, scenario.task_frame
    lo, hi = robot.limits.q_min, robot.limits.q_max
    if not scenario.pois:
        return dict(wq)
    poi_frame = scenario.pois[0].frame
    rm = ReflectedMass(robot, with_armature=bool(scenario.with_armature))
    out: dict[str, np.ndarray] = {}
    for name, q0 in wq.items():
        u = _critical_direction(scenario, name, exposure)
        if u is None:
            out[name] = q0.copy()
            continue
        target = scenario.waypoints[name]
        q = q0.copy()
        m, g = rm.mass_and_gradient(q, poi_frame, u)
        step = 0.1
        for _ in range(max_iter):
            d = -null_projector(robot, rcm, q, frame) @ g
            nd = float(np.linalg.norm(d))
            if nd < 1e-9 or step < 1e-3:
                break
            trial = np.clip(q + step * d / nd, lo, hi)
            try:
                trial = rcm_ik(robot, rcm, target, frame, trial, trial, posture_gain=0.0)
            except SafemotionError:
                step *= 0.5
                continue
            if float(np.max(np.abs(trial - q0))) > radius:
                step *= 0.5
                continue
            mt, gt = rm.mass_and_gradient(trial, poi_frame, u)
            if mt < m - 1e-6:
                q, m, g = trial, mt, gt
                step *= 1.5
            else:
                step *= 0.5
        out[name] = q
    return out


def _trocar_guesses(
    scenario: Scenario, exposure: list[list[list[str]]], N: int, count: int, rcm: RcmConstraint
) -> list[Guess]:
    """Trocar-consistent guesses: ``nominal`` and (count >= 2) ``min_mass`` (module doc)."""
    durations = nominal_durations(scenario)
    q, wq = trocar_cycle(scenario, N, rcm)
    out = [Guess("nominal", q, durations, wq)]
    if count >= 2:
        mins = trocar_min_mass(scenario, rcm, exposure, wq)
        moved = max(float(np.linalg.norm(mins[w] - wq[w])) for w in wq)
        if moved > 1e-3:
            qm, wqm = trocar_cycle(scenario, N, rcm, postures=mins)
            out.append(Guess("min_mass", qm, durations, wqm))
    return out


def nominal_durations(scenario: Scenario) -> np.ndarray:
    return np.array(
        [
            TimeLaw(
                scenario.segment_length(i), scenario.nominal_speed, scenario.nominal_acceleration
            ).duration
            for i in range(len(scenario.segments))
        ]
    )


def guess_from_waypoints(scenario: Scenario, name: str, wq: dict[str, np.ndarray], N: int) -> Guess:
    """Nodes along the lines between the given waypoint configurations."""
    rows = []
    for i, (a, b) in enumerate(scenario.segments):
        seg = line_path(scenario, i, wq[a], wq[b], N)
        rows.append(seg if i == 0 else seg[1:])
    return Guess(name, np.vstack(rows), nominal_durations(scenario), wq)


def toppra_guess(scenario: Scenario, N: int) -> Guess | None:
    """The nominal path at toppra's timing: the baseline's plan sampled at N equal time steps
    per segment (None when toppra finds no retiming). Same branch as ``nominal``, but IPOPT
    starts at the baseline's time and feasible up to the discretisation (fewer iterations to
    the same optimum)."""
    from planner.toppra_baseline import plan_toppra

    try:
        plan, _ = plan_toppra(scenario)
    except PlannerError:
        return None
    return guess_from_plan(plan, N, "toppra")


def plan_on_grid(
    plan: Any, N: int, segments: slice = slice(None), on_knots: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A Plan's moving segments (a dwell between them skipped; ``segments``: only these) on
    N intervals each: node positions and velocities (S N + 1, n), the acceleration at every
    interval's midpoint (S N, n: exact where the plan's acceleration is constant on the
    interval), the durations (S,) and the intervals' lengths (S N,), for
    :meth:`TaskOcp.pack`. The intervals are equal, or with ``on_knots`` the plan's own knot
    intervals of the segment split into equal parts when their number divides N (a plan on
    a free mesh refined exactly, :func:`planner.solve.refined_cycle`; otherwise a
    :class:`~safemotion.exceptions.PlannerError`: the refinement would not be exact)."""
    q, qd, acc, h = [], [], [], []
    for i, seg in enumerate(plan.segments[segments]):
        t = seg.t0 + np.arange(N + 1) * seg.duration / N
        if on_knots:
            end = seg.t0 + seg.duration
            knots = plan.t[(plan.t >= seg.t0 - 1e-9) & (plan.t <= end + 1e-9)]
            m = len(knots) - 1
            if m < 1 or N % m:
                raise PlannerError(
                    f"segment {i} of the plan has {m} knot intervals, which do not divide N = {N}"
                )
            f = N // m
            t = np.append(knots[:-1, None] + np.diff(knots)[:, None] * np.arange(f) / f, end)
        qs, qds, _ = plan.sample(t)
        acc.append(plan.sample(0.5 * (t[:-1] + t[1:]))[2])
        q.append(qs if i == 0 else qs[1:])
        qd.append(qds if i == 0 else qds[1:])
        h.append(np.diff(t))
    durations = np.array([seg.duration for seg in plan.segments[segments]])
    return np.vstack(q), np.vstack(qd), np.vstack(acc), durations, np.concatenate(h)


def guess_from_plan(
    plan: Any, N: int, name: str, segments: slice = slice(None), exact: bool = False
) -> Guess:
    """A Plan of the same task sampled at N equal time steps per segment
    (:func:`plan_on_grid`); ``segments``: only these of the plan's segments (a start of
    :meth:`Scenario.segments_scenario`). ``exact``: the plan is a solved motion of this task
    (the safe cycle starting its relaxations): it keeps its velocities, accelerations and,
    where its knots divide N, its own intervals, so that the start is the plan itself (a
    point that meets the dynamics), not positions to be re-timed."""
    try:
        q, qd, qdd, durations, h = plan_on_grid(plan, N, segments, on_knots=exact)
    except PlannerError:  # knots that do not divide N: equal steps, still the plan's motion
        q, qd, qdd, durations, h = plan_on_grid(plan, N, segments)
    wq: dict[str, np.ndarray] = {}
    for i, seg in enumerate(plan.segments[segments]):
        wq.setdefault(seg.start, q[i * N].copy())
        wq.setdefault(seg.end, q[(i + 1) * N].copy())
    if not exact:
        return Guess(name, q, durations, wq)
    return Guess(name, q, durations, wq, qd=qd, qdd=qdd, h=h)


def guess_from_blocks(scenario: Scenario, blocks: dict[int, Any], N: int, name: str) -> Guess:
    """A start of the whole task from solutions of some of its consecutive segments.

    ``blocks`` maps a segment index to a Plan of the scenario's segments from that index on
    (:meth:`Scenario.segments_scenario`), non-overlapping. Their nodes are kept; a segment no
    block covers follows the line from the configuration its neighbours end and start at (the
    waypoint's nominal IK where neither is solved); where two blocks meet, the first one's
    end configuration is kept and the second's start is moved to it (IPOPT repairs the jump).
    Durations: the blocks' and the nominal time law's.
    """
    S = len(scenario.segments)
    seg_q: list[np.ndarray | None] = [None] * S
    durations = nominal_durations(scenario)
    for first, plan in blocks.items():
        for j, seg in enumerate(plan.segments):
            seg_q[first + j] = plan.sample(seg.t0 + np.arange(N + 1) * seg.duration / N)[0]
            durations[first + j] = seg.duration
    nominal = {w: scenario.waypoint_configuration(w) for w in dict.fromkeys(scenario.sequence)}
    rows: list[np.ndarray] = []
    for i, (a, b) in enumerate(scenario.segments):
        qa = rows[-1][-1] if rows else None
        q = seg_q[i]
        if q is None:
            nxt = seg_q[i + 1] if i + 1 < S else None
            qa = nominal[a] if qa is None else qa
            qb = nominal[b] if nxt is None else nxt[0]
            q = line_path(scenario, i, qa, qb, N)
        elif qa is not None:
            q = q.copy()
            q[0] = qa
        rows.append(q if i == 0 else q[1:])
    q_all = np.vstack(rows)
    ends = np.cumsum([0] + [N] * S)
    wq: dict[str, np.ndarray] = {}
    for k, w in zip(ends, scenario.sequence, strict=True):
        wq.setdefault(w, q_all[k].copy())
    return Guess(name, q_all, durations, wq)


def guesses(scenario: Scenario, exposure: list[list[list[str]]], N: int, count: int) -> list[Guess]:
    """Up to ``count`` distinct guesses: toppra (else nominal), min_mass, min_mass_1, ...
    (module doc)."""
    first = toppra_guess(scenario, N)
    rcm = rcm_of(scenario)
    if rcm is not None:
        out = _trocar_guesses(scenario, exposure, N, count, rcm)
        return ([first] + out[1:]) if first is not None else out
    nominal = {w: scenario.waypoint_configuration(w) for w in dict.fromkeys(scenario.sequence)}
    out = [first or guess_from_waypoints(scenario, "nominal", nominal, N)]
    rank = 0
    seen = [np.concatenate(list(nominal.values()))]
    while len(out) < count and rank < 4:
        wq = branch_configurations(scenario, exposure, rank)
        key = np.concatenate(list(wq.values()))
        rank += 1
        if any(np.linalg.norm(key - s) < 1e-3 for s in seen):
            continue
        seen.append(key)
        label = "min_mass" if rank == 1 else f"min_mass_{rank - 1}"
        out.append(guess_from_waypoints(scenario, label, wq, N))
    return out
