"""Lower bounds on the cycle time of a scenario (the ``oracle``).

(a) Kinematic safety bound. On a segment whose faces are exposed (exposure table of
    :mod:`planner.ocp`) the task frame moves along the line (tube of radius r: its progress
    covers at least L - 2r), and at every point its speed is at most
    ``v_safe_max(s) = max over the self-motion of the pose at s (within the joint limits) of
    min over exposed faces v_safe(m_u(q, d))``, i.e. the curve at the *minimum* reflected
    mass in the direction of motion d over every configuration that could be there. Hence
    ``T_i >= ∫ ds / v_safe_max(s)``; segments with no exposed face contribute 0 (a valid,
    weak bound), and the bound is the sum. Assumptions: the POI is the task frame moving in the
    segment direction (true up to the tube; the integral is taken over L - 2r), the curve is
    non-increasing in m (all shipped curves), and the self-motion is sampled at ``samples``
    points per segment and ``step`` rad along the loop: the minimum over a sampled loop is an
    upper estimate of the true minimum, so between samples the bound is approximate to the
    sampling (reported). Acceleration limits are ignored (the bound stays valid without them).
(b) The no-safety optimum: the same OCP with every safety constraint removed. Its optimum is a
    lower bound of the safe optimum when IPOPT finds the global optimum of the relaxed problem
    (it is local: we solve it from the same starts and keep the best).

(c) The separated bound (when the robot rests at every waypoint): every segment alone, as a
    one-segment problem (:meth:`Scenario.segment_scenario`) from rest to rest between the same
    waypoints, with the same limits and path constraints, without safety, its configuration
    at both ends free on the self-motion. The restriction of any feasible cycle to segment i
    is feasible for that problem (the cycle only adds the coupling: the configuration shared
    with the neighbouring segments), so its duration is at least the segment's optimum b_i;
    it is also at least a_i. Hence ``T >= Σ_i max(a_i, b_i) + dwell``. Same caveat as (b):
    b_i is IPOPT's best of the scenario's starts, a local optimum. This bound is the one that
    counts where different limits bind on different segments (the curve while approaching the
    table, the joint limits while moving up or sideways), which (a) and (b) each miss.

(d) The separated bound with safety: as (c), each segment's one-segment problem, now with the
    safety curves too (everything the cycle has but the coupling at shared waypoints). Its
    optimum s_i is at least max(a_i, b_i) wherever IPOPT finds it (a relaxation of it is
    each of those), so d_i = max(a_i, b_i, s_i) and ``T >= Σ_i d_i + dwell``. Same caveat
    as (b) and (c): s_i is IPOPT's best of the scenario's starts (its toppra start on the
    nominal branch and its minimum-mass start on the waypoints' low-mass branch), a local
    optimum. This is the bound that sees the safe approach's acceleration and braking,
    which (a) takes as instantaneous.

Every solve of (b)-(d) also starts from the planner's safe cycle (its restriction to the
segment for (c), (d)), which is feasible for the relaxation: each relaxed optimum kept is at
most the plan's own time, so no part of the bound is a worse local optimum than the plan it
bounds. Why: on pick_place_panda, segment 3->1 alone and the no-safety cycle each stopped
several percent higher from their own starts than started from the safe plan. A local optimum
of a relaxation is not a lower bound, and a bound built from such optima measured the plan
against the wrong number.
The bounds stay what IPOPT finds: a local optimum of each relaxation, the lowest of its starts.

``lower_bound_s = max(a, b, c, d)``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.ocp import exposure_table
from planner.progress import problem, say
from safemotion.exceptions import PlannerError, SafemotionError
from safemotion.nominal import line_path
from safemotion.scenario import Scenario
from safemotion.selfmotion import trace_self_motion

__all__ = ["LowerBound", "kinematic_bound", "lower_bound"]


@dataclass(frozen=True)
class LowerBound:
    """The cycle-time lower bound and its parts (module docstring) [s].

    Attributes:
        a_kinematic_s, a_segments_s: bound (a), total and per segment.
        a_v_safe_max_m_s: per segment, v_safe_max along the line [m/s] (the samples of (a)).
        b_nosafety_s: bound (b).
        c_separated_s, c_segments_s, b_segments_s: bound (c), its per-segment max(a_i, b_i)
            and the one-segment no-safety optima b_i; None when the robot does not rest at
            the waypoints.
        c_failed_segments: segments whose no-safety solve did not converge (b_i = 0).
        d_separated_safe_s, d_segments_s, s_segments_s, d_failed_segments: bound (d), its
            per-segment max(a_i, b_i, s_i), the one-segment safe optima s_i and the segments
            whose safe solve did not converge (s_i = 0); None when (c) is.
        lower_bound_s: ``max(a, b, c, d)``.
        time_s: wall time of the computation.
    """

    a_kinematic_s: float
    a_segments_s: list[float]
    a_v_safe_max_m_s: list[list[float]]
    b_nosafety_s: float
    c_separated_s: float | None
    c_segments_s: list[float] | None
    b_segments_s: list[float] | None
    c_failed_segments: list[str] | None
    d_separated_safe_s: float | None
    d_segments_s: list[float] | None
    s_segments_s: list[float] | None
    d_failed_segments: list[str] | None
    lower_bound_s: float
    time_s: float

    def to_json(self) -> dict[str, Any]:
        """The ``lower_bound`` object of ``metrics.json``."""
        return dataclasses.asdict(self)


def kinematic_bound(
    scenario: Scenario, samples: int = 7, step: float = 0.02, verbose: bool = False
) -> dict[str, Any]:
    """Bound (a) (module docstring): per-segment times and the sum [s]; ``verbose``: one
    progress line per exposed segment (each traces ``samples`` self-motions per POI)."""
    exposure = exposure_table(scenario)
    robot = scenario.robot
    r = float(scenario.spec.planner.tube_radius)
    out: list[float] = []
    vmax_series: list[list[float]] = []
    wq = {w: scenario.waypoint_configuration(w) for w in dict.fromkeys(scenario.sequence)}
    for i, (a, b) in enumerate(scenario.segments):
        faces = [
            (poi, f)
            for j, poi in enumerate(scenario.pois)
            for f, kind in zip(poi.faces, exposure[i][j], strict=True)
            if kind != "hidden"
        ]
        if not faces or robot.n - 6 != 1:
            out.append(0.0)
            vmax_series.append([])
            continue
        say(f"  [bound (a)] segment {a}->{b}: {samples} samples x {len(faces)} faces", verbose)
        d = scenario.segment_direction(i)
        L = scenario.segment_length(i)
        qs = line_path(scenario, i, wq[a], wq[b], samples - 1)
        vs = []
        for q in qs:
            best = np.inf
            for poi, _ in faces:
                try:
                    sm = trace_self_motion(
                        robot,
                        q,
                        d,
                        frame=scenario.task_frame,
                        poi_frame=poi.frame,
                        step=step,
                        with_armature=bool(scenario.with_armature),
                    )
                    m = sm.m_u[sm.reachable]
                    m_min = float(m.min()) if m.size else float(sm.m_u.min())
                except SafemotionError:
                    m_min = 0.0
                best = min(best, min(float(f.curve(m_min)) for p2, f in faces if p2 is poi))
            vs.append(best)
        vs_arr = np.array(vs)
        # ∫ ds / v over L - 2r with the trapezoid rule on 1/v
        inv = 1.0 / vs_arr
        ds = (L - 2 * r) / (len(vs) - 1)
        out.append(float(np.sum(0.5 * (inv[1:] + inv[:-1]) * ds)))
        vmax_series.append(vs_arr.tolist())
    return {"segments_s": out, "total_s": float(sum(out)), "v_safe_max_m_s": vmax_series}


def separated_bound(
    scenario: Scenario,
    floors: list[float],
    safety: bool = False,
    cycle: Any = None,
    **kw: Any,
) -> dict[str, Any] | None:
    """Bound (c) (``safety`` False) or (d) (module docstring): per segment the one-segment
    optimum and its max with ``floors`` (a_i for (c), max(a_i, b_i) for (d)) [s]; None when
    the robot does not rest at the waypoints (then a segment alone is not a relaxation of
    the cycle). ``cycle``: a safe Plan of the whole cycle (the planner's), whose restriction
    to segment i is one more start of segment i and a feasible point of it: the optimum
    kept is at most that segment's duration in the cycle. ``kw``:
    :func:`planner.solve.plan_ocp` options (``verbose``: one progress line per segment, the
    solves' lines labelled ``bound (c|d) segment a->b``)."""
    from planner.guesses import guess_from_plan
    from planner.solve import plan_ocp

    if not scenario.spec.task.rest_at_waypoints:
        return None
    N = int(kw.get("nodes_per_segment") or scenario.spec.planner.nodes_per_segment)
    part = "(d)" if safety else "(c)"
    verbose = bool(kw.get("verbose"))
    # every start runs to its end, to the optimum: a relaxation stopped early, or on the
    # barrier's central path, may end higher than its optimum
    relax = {**kw, "stop_beaten_starts": False, "barrier_target": 0.0}
    opt: list[float] = []
    failed: list[str] = []
    for i, name in enumerate(scenario.segment_names()):
        sub = scenario.segment_scenario(i)
        extra = [guess_from_plan(cycle, N, "cycle", slice(i, i + 1), exact=True)] if cycle else []
        known = [float(cycle.segments[i].duration)] if cycle else []
        t0 = time.perf_counter()
        say(f"  [bound {part}] segment {name} {'with' if safety else 'without'} safety", verbose)
        try:
            with problem(f"bound {part} segment {name}"):
                T_i = float(plan_ocp(sub, safety=safety, extra_starts=extra, **relax)[1].T_s)
            opt.append(min([T_i, *known]))
        except PlannerError:  # no converged start: the cycle's, else 0 (valid, weaker)
            opt.append(min(known, default=0.0))
            failed.append(name)
        say(
            f"  [bound {part}] segment {name}: {opt[-1]:.3f} s"
            + (" (no converged solve)" if name in failed else "")
            + f", {time.perf_counter() - t0:.1f} s",
            verbose,
        )
    per = [max(f, x) for f, x in zip(floors, opt, strict=True)]
    dwell = float(scenario.spec.task.dwell) * (len(scenario.segments) - 1)
    return {
        "optima_s": opt,
        "segments_s": per,
        "total_s": float(sum(per) + dwell),
        "failed_segments": failed,
    }


def lower_bound(
    scenario: Scenario, nosafety_T: float | None = None, cycle: Any = None, **kw: Any
) -> LowerBound:
    """The largest of bounds (a)-(d) (module docstring). ``cycle``: the planner's safe Plan of
    the cycle, one more start of every relaxation (:func:`separated_bound`; the no-safety
    cycle too when ``nosafety_T`` is not given). ``kw``: :func:`planner.solve.plan_ocp`
    options of the one-segment and no-safety solves (``verbose``: a line per part and
    segment)."""
    from planner.solve import plan_ocp

    verbose = bool(kw.get("verbose"))
    t0 = time.perf_counter()
    say("  [bound (a)] kinematic safety bound (self-motion of every sample)", verbose)
    a = kinematic_bound(scenario, verbose=verbose)
    say(f"  [bound (a)] {a['total_s']:.3f} s, {time.perf_counter() - t0:.1f} s", verbose)
    if nosafety_T is None:  # the cycle: motion (PlanStats.T_s) and the dwells
        with problem("bound (b) no-safety cycle"):
            nosafety_T = plan_ocp(scenario, safety=False, start_from=cycle, **kw)[0].duration
    c = separated_bound(scenario, a["segments_s"], cycle=cycle, **kw)
    d = separated_bound(scenario, c["segments_s"], safety=True, cycle=cycle, **kw) if c else None
    return LowerBound(
        a_kinematic_s=float(a["total_s"]),
        a_segments_s=[float(x) for x in a["segments_s"]],
        a_v_safe_max_m_s=a["v_safe_max_m_s"],
        b_nosafety_s=float(nosafety_T),
        c_separated_s=c["total_s"] if c else None,
        c_segments_s=c["segments_s"] if c else None,
        b_segments_s=c["optima_s"] if c else None,
        c_failed_segments=c["failed_segments"] if c else None,
        d_separated_safe_s=d["total_s"] if d else None,
        d_segments_s=d["segments_s"] if d else None,
        s_segments_s=d["optima_s"] if d else None,
        d_failed_segments=d["failed_segments"] if d else None,
        lower_bound_s=max(
            a["total_s"], float(nosafety_T), c["total_s"] if c else 0.0, d["total_s"] if d else 0.0
        ),
        time_s=time.perf_counter() - t0,
    )
