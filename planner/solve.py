"""Orchestration: scenario -> OCP multi-start -> Plan (with solver statistics in ``meta``).

``plan_ocp(scenario)`` builds one :class:`~planner.ocp.TaskOcp` for the whole cycle, solves it
from every initial guess of :mod:`planner.guesses` (nominal and reflected-mass-minimum
branches), keeps the feasible solution of least total time (ties: the first guess, so the
result is deterministic) and returns it as a :class:`~safemotion.artifacts.Plan` whose
interpolation (piecewise-constant acceleration) is exactly the OCP's dynamics. An infeasible
problem raises :class:`~safemotion.exceptions.PlannerError` naming the constraint groups of the
best last iterate that were not met. With ``planner.between_nodes: refine`` the kept solution
is checked on the dense grid (:func:`safemotion.metrics.evaluate`) and, where that fails,
solved again with more nodes (:func:`_refine`).
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from planner.guesses import (
    Guess,
    guess_from_blocks,
    guess_from_plan,
    guesses,
    plan_on_grid,
)
from planner.ocp import (
    DURATION_CAP_FACTOR,
    SAFE_PLAN_BARRIER,
    OcpOptions,
    OcpResult,
    TaskOcp,
    duration_caps,
    raise_infeasible,
)
from planner.progress import current, problem
from planner.stats import PlanStats, StartRecord
from safemotion.artifacts import Plan, Segment, standard_meta
from safemotion.exceptions import PlannerError
from safemotion.metric_types import Metrics
from safemotion.nominal import rcm_of
from safemotion.scenario import Scenario

__all__ = ["plan_from_result", "plan_ocp", "segments_of"]


def segments_of(scenario: Scenario, durations: np.ndarray, dwell: float = 0.0) -> list[Segment]:
    """Plan segments from the moving durations (S,) [s], the robot resting ``dwell`` [s] at
    every intermediate waypoint (a segment keeps its moving time only)."""
    d = np.asarray(durations, float)
    t0 = np.concatenate([[0.0], np.cumsum(d)[:-1]]) + dwell * np.arange(len(d))
    return [
        Segment.between(a, b, float(t0[i]), float(t0[i] + d[i]))
        for i, (a, b) in enumerate(scenario.segments)
    ]


def _with_dwell(scenario: Scenario, res: OcpResult) -> tuple[np.ndarray, ...]:
    """Knots with the scenario's dwell inserted at every intermediate waypoint (at rest).

    Returns (t, q, qd, qdd).
    """
    dwell = float(scenario.spec.task.dwell)
    S = len(res.durations)
    N = (res.t.shape[0] - 1) // S
    if dwell <= 0 or S < 2:
        return res.t, res.q, res.qd, res.qdd
    tt, qq, vv, aa = [], [], [], []
    shift = 0.0
    for k in range(res.t.shape[0]):
        tt.append(res.t[k] + shift)
        qq.append(res.q[k])
        vv.append(res.qd[k])
        if k % N == 0 and 0 < k < res.t.shape[0] - 1:
            aa.append(np.zeros_like(res.q[k]))  # hold still for the dwell
            shift += dwell
            tt.append(res.t[k] + shift)
            qq.append(res.q[k])
            vv.append(res.qd[k])
        aa.append(res.qdd[k])
    return np.array(tt), np.array(qq), np.array(vv), np.array(aa)


def plan_from_result(scenario: Scenario, res: OcpResult, method: str, meta: dict[str, Any]) -> Plan:
    """The Plan of an OCP solution (torques recomputed by pinocchio's RNEA at the knots).

    The scenario's ``dwell`` is inserted at rest at every intermediate waypoint (the
    segments keep their moving time only).
    """
    robot = scenario.robot
    t, q, qd, qdd = _with_dwell(scenario, res)
    tau = np.array([robot.inverse_dynamics(a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    if scenario.with_armature:
        tau = tau + qdd * robot.armature[None, :]
    segments = segments_of(scenario, res.durations, float(scenario.spec.task.dwell))
    return Plan(
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        tau=tau,
        joint_names=list(robot.joint_names),
        segments=segments,
        interpolation="piecewise_constant_acceleration",
        meta=standard_meta(
            scenario=scenario.name,
            scenario_path=scenario.path,
            solver_stats=meta,
            planner=method,
        ),
    )


_OCP: TaskOcp | None = None  # the problem the forked workers solve (inherited by fork)


def _start_worker(parent_pid: int) -> None:
    """Pool initializer of the forked starts and blocks: Ctrl-C goes to the parent only,
    which terminates the pool (the ``with`` block), so no worker prints a traceback; and a
    worker dies with its parent. A parent killed without a chance to clean up (SIGKILL, e.g.
    a Dask worker's nanny ending it mid-solve) would otherwise leave its starts solving on
    under PID 1 while the task is retried elsewhere: Linux's parent-death signal ends them
    (``prctl(PR_SET_PDEATHSIG)``; it is sent when the forking thread ends, and the pool is
    created and used in one call), and a parent already gone before the signal was armed is
    caught by comparing ``getppid``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        PR_SET_PDEATHSIG = 1
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)


#: The safe plan's starts race in forked processes on a machine with at least this many
#: cores; on fewer, one after another (the detour blocks and their start only when no start
#: converged). The relaxations, whose starts all run to their end, fork on any machine. Why:
#: on 2 cores the racing blocks slowed the winning toppra start by their share of the cache
#: and memory bandwidth, for a plan the toppra start alone gave (``pick_place_iiwa``, this
#: planner, alternating runs: 15.3 and 17.8 s wall racing, 14.5 and 13.4 s one after
#: another, at half the CPU time; CHANGELOG). Machines with more cores were not measured.
RACE_MIN_CORES: int = 3


def _can_fork() -> bool:
    return "fork" in mp.get_all_start_methods()


def _pool(workers: int) -> Any:
    """A pool of ``workers`` forked processes that inherit this one's state (the built NLP)
    and die with it (:func:`_start_worker`)."""
    return mp.get_context("fork").Pool(workers, initializer=_start_worker, initargs=(os.getpid(),))


def _solve_here(ocp: TaskOcp, x0: np.ndarray, name: str = "start") -> OcpResult:
    """``ocp.solve`` in this process, Ctrl-C kept: CasADi turns a SIGINT during IPOPT into a
    failed solve (``NonIpopt_Exception_Thrown``), which would read as a start that did not
    converge; a flag set by our handler raises KeyboardInterrupt once the solve returns."""
    if threading.current_thread() is not threading.main_thread():
        return ocp.solve(x0, name)
    hit: list[int] = []
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum: int, frame: Any) -> None:
        hit.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        res = ocp.solve(x0, name)
    finally:
        signal.signal(signal.SIGINT, previous)
    if hit:
        raise KeyboardInterrupt
    return res


def _solve_one(name: str, x0: np.ndarray) -> OcpResult:
    assert _OCP is not None
    return _OCP.solve(x0, name)


def _pack(ocp: TaskOcp, g: Guess) -> np.ndarray:
    """The NLP's start of guess ``g``: a solved motion (velocities and accelerations given)
    exactly, its interval lengths too on a free mesh; else its positions, re-timed."""
    if g.qd is None:
        return ocp.pack(g.q, g.durations)
    return ocp.pack(g.q, g.durations, qd=g.qd, qdd=g.qdd, h=g.h if ocp.free_mesh else None)


def _feasible(r: OcpResult) -> bool:
    return r.success and not r.worst_groups(1e-6)


@dataclasses.dataclass(frozen=True)
class _Detours:
    """The detour blocks of a cycle (:func:`detour_blocks`) solved beside its starts: the
    scenario, the options of :func:`plan_ocp`, the blocks' segment ranges, and ``more``,
    which gives the starts made from the solved blocks (Plans by first segment)."""

    scenario: Scenario
    kw: dict[str, Any]
    spans: list[tuple[int, int]]
    more: Callable[[dict[int, Plan]], list[Guess]]

    def cancelled(self, span: tuple[int, int]) -> dict[str, Any]:
        names = self.scenario.segments_scenario(*span).segment_names()
        return {"segments": names, "status": "not needed: a start converged first"}


def _solve_all(
    ocp: TaskOcp, starts: list[Guess], parallel: bool, detours: _Detours | None = None
) -> tuple[list[Guess], list[OcpResult], list[dict[str, Any]]]:
    """Solve from every start, in forked processes (built NLP inherited) where it pays. The
    first start that converges sets the others' patience and ends the beaten ones
    (:mod:`planner.budget`).

    ``detours``: the detour blocks are solved beside the starts (in one process: after them),
    and with ``stop_beaten_starts`` only while no start has converged; the starts made from
    them join when they are done (``detours.more``). Returns the starts (with those), their
    results and one record per block."""
    global _OCP, _BLOCKS
    caps, patience, t0 = ocp.caps, ocp.opt.start_patience, time.time()
    caps.reset()
    starts, records = list(starts), []
    won: list[OcpResult] = []  # the starts that converged, when they end the race

    def note(r: OcpResult) -> None:
        if _feasible(r):
            caps.set_after_converged(r.iterations, r.solve_time_s, patience, t0, r.objective)
            if ocp.opt.stop_beaten_starts:
                won.append(r)

    spans = detours.spans if detours else []
    cores = os.cpu_count() or 1
    workers = min(len(starts) + len(spans), cores)
    # a relaxation runs every start to its end: forked, they share the cores; a race usually
    # has one winner, whose rivals only slow it on few cores (RACE_MIN_CORES)
    few_cores = ocp.opt.stop_beaten_starts and cores < RACE_MIN_CORES
    if not parallel or few_cores or workers < 2 or not _can_fork():
        out = []
        for g in starts:
            out.append(_solve_here(ocp, _pack(ocp, g), g.name))
            note(out[-1])
        if detours and won:
            records = [detours.cancelled(span) for span in spans]
        elif detours:
            solved, records = _solve_blocks(detours.scenario, detours.kw, parallel)
            for g in detours.more(solved):
                starts.append(g)
                out.append(_solve_here(ocp, _pack(ocp, g), g.name))
                note(out[-1])
        return starts, out, records
    _OCP = ocp
    _BLOCKS = (detours.scenario, detours.kw, False) if detours else None
    try:
        with _pool(workers) as pool:
            jobs = [pool.apply_async(_solve_one, (g.name, _pack(ocp, g))) for g in starts]
            blocks = [pool.apply_async(_solve_block, span) for span in spans] if detours else None
            results: list[OcpResult | None] = [None] * len(jobs)
            while blocks is not None or any(r is None for r in results):
                for i, job in enumerate(jobs):
                    if results[i] is None and job.ready():
                        results[i] = done = job.get()
                        note(done)
                if detours and blocks is not None and (won or all(b.ready() for b in blocks)):
                    finished = [b.get() if b.ready() else None for b in blocks]
                    records = [
                        o[1] if o else detours.cancelled(span)
                        for o, span in zip(finished, spans, strict=True)
                    ]
                    if not won:
                        solved = {
                            i: o[0] for (i, _), o in zip(spans, finished, strict=True) if o and o[0]
                        }
                        for g in detours.more(solved):
                            starts.append(g)
                            jobs.append(pool.apply_async(_solve_one, (g.name, _pack(ocp, g))))
                            results.append(None)
                    blocks = None  # the pool's exit ends the blocks still solving
                time.sleep(0.05)
            return starts, [r for r in results if r is not None], records
    finally:
        _OCP = _BLOCKS = None


def diagnose(
    scenario: Scenario, waypoint_q: dict[str, np.ndarray], opt: OcpOptions
) -> list[tuple[str, float]]:
    """Necessary conditions checked after a failed solve, to name the group that cannot be met.

    * torque limits: the gravity torque at rest at a waypoint configuration exceeds
      ``(1 - torque_margin) tau_max`` (value: largest ratio - 1);
    * segment durations: even at the joint velocity limits the task frame cannot cover a
      segment within its longest allowed duration (:func:`planner.ocp.duration_caps`):
      ``L / (Σ_j |J_j| v_max_j) > cap``.
    """
    robot = scenario.robot
    lim = robot.limits
    out: list[tuple[str, float]] = []
    worst = 0.0
    for q in waypoint_q.values():
        g = robot.gravity(q)
        worst = max(worst, float(np.max(np.abs(g) / ((1 - opt.torque_margin) * lim.tau_max))))
    if worst > 1.0:
        out.append(("torque limits", worst - 1.0))
    caps = duration_caps(scenario)
    for i, (a, _b) in enumerate(scenario.segments):
        J = robot.frame_jacobian(waypoint_q[a], scenario.task_frame)[:3]
        v_cap = float(np.sum(np.linalg.norm(J, axis=0) * lim.v_max))
        t_min = scenario.segment_length(i) / max(v_cap, 1e-12)
        if t_min > caps[i]:
            out.append(("segment durations", t_min - float(caps[i])))
            break
    return out


def _capped(scenario: Scenario, res: OcpResult, ocp: TaskOcp, tol: float = 1e-6) -> list[str]:
    """The segments whose duration in ``res`` is at its cap (:func:`planner.ocp.duration_caps`)."""
    return [
        scenario.segment_names()[i]
        for i, (T, cap) in enumerate(zip(res.durations, ocp.duration_caps, strict=True))
        if T / cap >= 1 - tol
    ]


def plan_ocp(
    scenario: Scenario,
    *,
    safety: bool = True,
    nodes_per_segment: int | None = None,
    multistart: int | None = None,
    verbose: bool = False,
    parallel: bool = True,
    start_from: Plan | None = None,
    extra_starts: Sequence[Guess] = (),
    **overrides: Any,
) -> tuple[Plan, PlanStats]:
    """Solve the scenario's OCP from several starts and return the best Plan and statistics.

    Args:
        scenario: The scenario.
        safety: False gives the no-safety optimum (lower bound (b), price of safety).
        nodes_per_segment: Override of ``planner.nodes_per_segment``.
        multistart: Override of ``planner.multistart`` (number of initial guesses).
        verbose: IPOPT progress on stderr.
        parallel: Solve the starts (and the detour blocks beside them) in forked worker
            processes, one per core, when there are several (and, for the safe plan, at
            least :data:`RACE_MIN_CORES` cores). Which of two starts
            is kept can depend on it and on their timing: a start ends when it is beaten by
            one that converged first (:mod:`planner.budget`), and the detour blocks' start
            runs only when no start converged before the blocks were solved.
        start_from: A plan of the same task used as one more start (``from_plan``): the
            no-safety optimum is started from the safe one too, which is feasible for it.
        extra_starts: More starts of the same task (:func:`planner.guesses.guess_from_blocks`).
        **overrides: Further :class:`OcpOptions` fields.

    Returns:
        ``(plan, stats)``, :class:`planner.stats.PlanStats` (``refine``: with
        ``between_nodes: refine`` one record per dense check, :func:`_refine`; else empty).

    Raises:
        PlannerError: No start converged to a feasible point.

    Longer than most functions on purpose: the multistart in the order it runs (starts,
    the solves beside the detour blocks, the choice, the diagnosis of a failure, the
    refinement, the statistics), each step a helper; what is left is their hand-over and
    the failure's message.
    """
    t0 = time.perf_counter()
    # a beaten start ends (planner.budget) in the safe plan's multistart, never in a relaxation
    kw: dict[str, Any] = {
        "safety": safety,
        "verbose": verbose,
        "stop_beaten_starts": safety,
        "barrier_target": SAFE_PLAN_BARRIER if safety else 0.0,
        **overrides,
    }
    if nodes_per_segment is not None:
        kw["nodes_per_segment"] = int(nodes_per_segment)
    opt = OcpOptions.from_scenario(scenario, **kw)
    ocp = TaskOcp(scenario, opt)
    count = int(multistart if multistart is not None else scenario.spec.planner.multistart)
    spans = detour_blocks(scenario) if scenario.spec.planner.block_starts else []
    N = opt.nodes_per_segment
    try:
        starts = guesses(scenario, ocp.exposure, N, BLOCK_STARTS if spans else count)
    except Exception as exc:  # noqa: BLE001 - IK failures of an unreachable waypoint
        raise PlannerError(
            f"initial guess: inverse kinematics failed ({exc}); constraint group not met: "
            f"waypoint pose (a waypoint is out of reach)",
            [("waypoint pose", float("inf"))],
        ) from None
    if start_from is not None:
        starts.append(guess_from_plan(start_from, N, "from_plan", exact=True))
    starts.extend(extra_starts)

    def after_blocks(solved: dict[int, Plan]) -> list[Guess]:
        """The ``blocks`` start, else (no block solved) the branches left out for it; none
        where their inverse kinematics fails (the starts already made stand)."""
        if solved:
            return [guess_from_blocks(scenario, solved, N, "blocks")]
        try:
            return guesses(scenario, ocp.exposure, N, count)[BLOCK_STARTS:]
        except Exception:  # noqa: BLE001 - as above: IK failures of a branch
            return []

    detours = _Detours(scenario, kw, spans, after_blocks) if spans else None
    starts, results, blocks = _solve_all(ocp, starts, parallel, detours)
    runs: list[tuple[str, OcpResult]] = [(g.name, r) for g, r in zip(starts, results, strict=True)]
    feasible = [(name, r) for name, r in runs if _feasible(r)]
    start_stats = tuple(
        StartRecord(
            guess=name,
            status=r.status,
            iterations=r.iterations,
            solve_time_s=r.solve_time_s,
            T_s=r.total_time,
            feasible=(name, r) in feasible,
        )
        for name, r in runs
    )
    if opt.verbose:
        for rec in start_stats:
            print(
                f"  [ocp] {current()}: start {rec.guess:<10} {rec.status}: "
                f"{rec.iterations} iterations, {rec.solve_time_s:.1f} s, T = {rec.T_s:.3f} s"
                + ("" if rec.feasible else " (not feasible)"),
                file=sys.stderr,
                flush=True,
            )
    if not feasible:
        best = min(runs, key=lambda nr: max([v for _, v in nr[1].worst_groups()] or [0.0]))
        diag = diagnose(scenario, starts[0].waypoint_q, ocp.opt)
        toppra = starts[0].name == "toppra" and not diag
        at_cap = _capped(scenario, best[1], ocp, tol=0.01)
        if at_cap:
            diag.insert(0, (f"segment durations (at their cap: {', '.join(at_cap)})", 0.0))
        names, durations = scenario.segment_names(), starts[0].durations
        over = [
            (name, dur - cap)
            for name, dur, cap in zip(names, durations, ocp.duration_caps, strict=True)
            if toppra and dur > cap
        ]
        if over:  # not a necessary condition (the OCP may leave the nominal path): a hint
            diag.append(
                (
                    "segment durations (toppra needs more than their cap on the nominal path: "
                    + ", ".join(f"{name} by {dt:.1f} s" for name, dt in over)
                    + ")",
                    float(max(dt for _, dt in over)),
                )
            )
        if diag:
            best[1].violations = {**best[1].violations, **dict(diag)}
        raise_infeasible(
            best[1],
            f"OCP of {scenario.name!r} infeasible from all {len(runs)} starts (best: {best[0]}; "
            + "; ".join(f"{rec.guess}: {rec.status}" for rec in start_stats)
            + ")",
            first=[g for g, _ in diag],
        )
    name, res = min(feasible, key=lambda nr: nr[1].total_time)
    capped = _capped(scenario, res, ocp)
    if capped:
        raise PlannerError(
            f"OCP of {scenario.name!r}: segments {', '.join(capped)} reached their duration cap "
            f"(planner.ocp.duration_caps: {DURATION_CAP_FACTOR:g} x the segment at the slowest "
            "speed the scenario allows): the task is slower than the planner's time bound",
            [("segment durations", 0.0)],
        )
    method = "ocp" if safety else "nosafety"
    rounds: list[dict[str, Any]] = []
    if opt.between_nodes == "refine":
        res, opt, rounds = _refine(scenario, res, opt, method)
    total = time.perf_counter() - t0
    stats = PlanStats(
        solver=opt.solver,
        status=res.status,
        solve_time_s=total,
        iterations=res.iterations,
        T_s=res.total_time,
        durations_s=res.durations.tolist(),
        exposure=ocp.exposure,
        safety=safety,
        between_nodes=opt.between_nodes,
        refine=rounds,
        build_time_s=ocp.build_time_s,
        best_guess=name,
        starts=start_stats,
        nodes_per_segment=opt.nodes_per_segment,
        eval_time_s=res.t_wall_eval,
        blocks=blocks or None,
    )
    return plan_from_result(scenario, res, method, stats.to_json()), stats


def detour_blocks(scenario: Scenario) -> list[tuple[int, int]]:
    """The detours of the sequence, ``a -> b -> a``, as segment ranges ``(i, i + 2)``, left to
    right, not overlapping; none unless the robot rests at the waypoints (then a block's
    solution joins the rest of the cycle at rest), and none with a trocar (the start's other
    segments follow lines of plain IK, which miss the trocar; the trocar scenarios' OCP is
    already at its lower bound).

    Why: at a detour's far waypoint (the pick) one posture serves the way there and the way
    back; solved from the whole cycle's starts, the posture is a compromise of the starts'
    branches. On pick_place_panda (as ``compare`` plans it, with the control margin) the
    cycle started from its two detours solved alone ends shorter than from either of the
    whole cycle's own starts (``results/pick_place_panda/plan_ocp.npz``:
    ``meta["planner_stats"]``, ``starts`` and ``blocks``, records each).
    """
    if (
        not scenario.spec.task.rest_at_waypoints
        or len(scenario.segments) <= 2
        or rcm_of(scenario) is not None
    ):
        return []
    seq, out, i = scenario.sequence, [], 0
    while i + 2 < len(seq):
        if seq[i] == seq[i + 2]:
            out.append((i, i + 2))
            i += 2
        else:
            i += 1
    return out


BLOCK_STARTS = 1
"""Starts of each detour block alone, and the cycle's starts besides ``blocks`` (toppra's):
the minimum-mass branches are left out where detour blocks exist. Why: on the shipped
pick-and-place scenarios they never won there (the toppra or the blocks start did, to the
same plans) and cost about half the whole cycle's solve time
(``bench/bench_planner.py --sections whole`` measures both). Without any solved block, the
scenario's ``multistart`` holds."""


_BLOCKS: tuple[Scenario, dict[str, Any], bool] | None = None
"""The scenario, options and ``parallel`` flag of the blocks being solved (inherited by fork)."""


def _solve_block(i: int, j: int) -> tuple[Plan | None, dict[str, Any]]:
    """The detour block of segments i..j-1 alone: its Plan (None when it failed) and record."""
    assert _BLOCKS is not None
    scenario, kw, parallel = _BLOCKS
    sub = scenario.segments_scenario(i, j)
    t0 = time.perf_counter()
    rec: dict[str, Any] = {"segments": sub.segment_names()}
    plan = None
    try:
        with problem("detour " + "->".join(str(w) for w in scenario.sequence[i : j + 1])):
            plan, st = plan_ocp(sub, multistart=BLOCK_STARTS, parallel=parallel, **kw)
    except PlannerError as exc:
        rec.update(status="failed", error=str(exc).splitlines()[0])
    else:
        rec.update(status=st.status, T_s=st.T_s, iterations=st.iterations)
    rec["solve_time_s"] = time.perf_counter() - t0
    return plan, rec


def _solve_blocks(
    scenario: Scenario, kw: dict[str, Any], parallel: bool
) -> tuple[dict[int, Plan], list[dict[str, Any]]]:
    """Each detour block alone (:func:`detour_blocks`) with the cycle's options, from
    :data:`BLOCK_STARTS` start(s), the blocks in forked processes (one per core) with
    ``parallel``: the solved Plans by first segment, and one record per block (a block that
    fails is recorded and left out: the start then follows the lines there)."""
    global _BLOCKS
    spans = detour_blocks(scenario)
    workers = min(len(spans), os.cpu_count() or 1)
    forked = parallel and workers > 1 and _can_fork()
    _BLOCKS = (scenario, kw, parallel and not forked)
    try:
        if forked:
            with _pool(workers) as pool:
                out = pool.starmap(_solve_block, spans)
        else:
            out = [_solve_block(i, j) for i, j in spans]
    finally:
        _BLOCKS = None
    solved = {i: plan for (i, _), (plan, _) in zip(spans, out, strict=True) if plan is not None}
    return solved, [rec for _, rec in out]


REFINE_ROUNDS = 2
"""Re-solves of ``between_nodes: refine`` at most (each doubles the nodes per segment)."""


def dense_failures(metrics: Metrics, safety: bool = True) -> list[str]:
    """What the dense check (:func:`safemotion.metrics.evaluate`) of a plan found: ``safety``
    (unsafe samples; only when the plan was made with ``safety``), ``limits`` (joint limit
    violations); empty when it passes."""
    out = []
    if safety and metrics.unsafe_samples:
        out.append("safety")
    if metrics.limit_violations_total:
        out.append("limits")
    return out


def finer_start(res: OcpResult, factor: int) -> tuple[np.ndarray, ...]:
    """The solution ``res`` on a grid of ``factor`` times as many intervals, exactly (its
    acceleration is constant on every old interval, each split into equal parts):
    ``(q, qd, qdd per interval, durations, interval lengths)`` for :meth:`TaskOcp.pack`."""
    K = res.t.shape[0]
    q, qd, acc, lengths = [], [], [], []
    for k in range(K - 1):
        h = res.t[k + 1] - res.t[k]
        for s in range(factor):
            tau = s * h / factor
            q.append(res.q[k] + tau * res.qd[k] + 0.5 * tau**2 * res.qdd[k])
            qd.append(res.qd[k] + tau * res.qdd[k])
            acc.append(res.qdd[k])
            lengths.append(h / factor)
    q.append(res.q[-1])
    qd.append(res.qd[-1])
    return np.array(q), np.array(qd), np.array(acc), res.durations.copy(), np.array(lengths)


def refined_cycle(
    scenario: Scenario, plan: Plan, factor: int = 2, verbose: bool = False
) -> tuple[Plan | None, OcpResult]:
    """The OCP at ``factor`` times ``planner.nodes_per_segment``, from one start: ``plan``
    (a Plan of this scenario at the default N; its dwell is skipped) on the finer grid, exactly
    (its acceleration is constant on every old interval), so that it refines the same local
    optimum: the default N's discretisation error is ``T(plan) / T(refined) - 1``. The finer
    OCP is solved to its optimum, while the plan ended on the barrier's central path
    (:data:`planner.ocp.SAFE_PLAN_BARRIER`): the error includes that gap (a few 1e-4), so it
    can only overstate the grid's. Solved for the plan's barrier instead, from the plan (the
    warm starts' adaptive barrier), ``pick_place_iiwa`` took 1393 iterations instead of 196.

    Returns the refined Plan (None when IPOPT did not converge to a feasible point) and the
    solver's result. ``verbose``: progress lines on stderr (problem ``discretisation N=...``).
    """
    N = int(scenario.spec.planner.nodes_per_segment) * int(factor)
    ocp = TaskOcp(
        scenario, OcpOptions.from_scenario(scenario, nodes_per_segment=N, verbose=verbose)
    )
    q, qd, acc, durations, h = plan_on_grid(plan, N, on_knots=ocp.free_mesh)
    x0 = ocp.pack(q, durations, qd=qd, qdd=acc, h=h if ocp.free_mesh else None)
    with problem(f"discretisation N={N}"):
        res = ocp.solve(x0, "from_plan")
    if not _feasible(res):
        return None, res
    meta = {"nodes_per_segment": N, "status": res.status, "iterations": res.iterations}
    return plan_from_result(scenario, res, "ocp", meta), res


def _refine(
    scenario: Scenario, res: OcpResult, opt: OcpOptions, method: str
) -> tuple[OcpResult, OcpOptions, list[dict[str, Any]]]:
    """``between_nodes: refine``: check the solution densely; where the check fails, solve
    again with twice the nodes per segment, warm-started from the solution (exactly, see
    :func:`finer_start`), at most :data:`REFINE_ROUNDS` times. A re-solve that does not
    converge to a feasible point ends the refinement with the last good solution.

    Returns the kept solution, its options and one record per dense check.
    """
    from safemotion.metrics import evaluate

    rounds: list[dict[str, Any]] = []
    for r in range(REFINE_ROUNDS + 1):
        m = evaluate(scenario, plan_from_result(scenario, res, method, {}))
        fails = dense_failures(m, opt.safety)
        rounds.append(
            {
                "nodes_per_segment": opt.nodes_per_segment,
                "T_s": res.total_time,
                "status": res.status,
                "iterations": res.iterations,
                "solve_time_s": res.solve_time_s,
                "dense_failures": fails,
                "unsafe_samples": m.unsafe_samples,
                "max_speed_ratio": m.max_speed_ratio,
                "limit_violations_total": m.limit_violations_total,
            }
        )
        if not fails or r == REFINE_ROUNDS:
            break
        finer = dataclasses.replace(opt, nodes_per_segment=2 * opt.nodes_per_segment)
        ocp = TaskOcp(scenario, finer)
        q, qd, qdd, durations, h = finer_start(res, 2)
        x0 = ocp.pack(q, durations, qd=qd, qdd=qdd, h=h if ocp.free_mesh else None)
        with problem(f"refine N={finer.nodes_per_segment}"):
            new = _solve_here(ocp, x0)
        if not new.success or new.worst_groups(1e-6):
            rounds[-1]["refine_failed"] = {
                "nodes_per_segment": finer.nodes_per_segment,
                "status": new.status,
                "iterations": new.iterations,
                "worst_groups": new.worst_groups()[:4],
            }
            break
        res, opt = new, finer
    return res, opt, rounds
