"""Baseline: the nominal joint path retimed time-optimally by toppra (TOPP-RA).

The path: inverse kinematics along each Cartesian line with the null space held nominally
(waypoints by IK nearest the home posture, nodes seeded by their predecessor and pulled toward
the interpolation of the end configurations: :func:`safemotion.nominal.line_path`), as a cubic
spline ``q(s)`` over the arc length s of the line. With a trocar the IK is the trocar's
(:func:`safemotion.rcm.rcm_ik` at knots every 0.5 mm, each warm-started from the previous:
:func:`nominal_paths`), so the shaft passes through the trocar along the whole path. Each
segment is retimed rest to rest with

* joint velocity and acceleration limits,
* joint torque limits (pinocchio RNEA; with ``torque_margin``),
* the safety curve as a path-dependent speed limit for every POI and every face that is
  exposed on the segment (same exposure table as the OCP, grazing counts as exposed):
  ``ṡ <= (1 - margin) v_safe(m_u(q(s), u(s))) / |Jv(q(s)) q'(s)|`` with u the POI's direction
  of motion along the path; toppra takes it as a varying joint-velocity limit
  ``|q'_j(s) ṡ| <= |q'_j(s)| ṡ_max(s)`` (the same bound on ṡ for every joint).

This is the best a velocity-scaling safety layer can do without using the null space. toppra
constrains only its grid points: the result is sampled on the checker's 1 ms grid as a Plan
(``interpolation: linear`` between 1 ms knots) and judged there; a dense violation is reported,
not hidden (the grid is fine and the limits carry the same margins as the OCP's).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import toppra as ta
import toppra.algorithm as algo
import toppra.constraint as constraint

from planner.ocp import exposure_table
from planner.solve import segments_of
from planner.stats import PlanStats
from safemotion.artifacts import Plan, standard_meta
from safemotion.exceptions import PlannerError
from safemotion.nominal import line_path, rcm_of, trocar_cycle
from safemotion.reflected_mass import ReflectedMass
from safemotion.scenario import Scenario

__all__ = ["nominal_paths", "plan_toppra"]

ta.setup_logging("WARNING")


TROCAR_SPACING = 5e-4
"""Largest task-space spacing [m] of the knots of a trocar path: the cubic spline between
knots leaves the trocar manifold by O(spacing⁴); at 0.5 mm the 1 ms samples of ``rcm_ur5``
stay far below the checker's 0.01 mm."""


GRID_REFINEMENTS = 3
"""Local refinements of a segment's toppra grid where its 1 ms samples exceed an
acceleration limit (see :func:`plan_toppra`)."""


def _retime(cons: list[Any], path: Any, ss: np.ndarray) -> Any:
    """toppra's time-optimal rest-to-rest retiming of ``path`` on the grid ``ss`` (or None)."""
    for c in cons:
        c.discretization_type = constraint.DiscretizationType.Interpolation
    inst = algo.TOPPRA(cons, path, gridpoints=ss, parametrizer="ParametrizeConstAccel")
    return inst.compute_trajectory(0.0, 0.0)


def _accel_excess_positions(traj: Any, a_max: np.ndarray) -> np.ndarray:
    """Path positions s [m] of the 1 ms samples where |q̈| > a_max for some joint, q̈ the slope
    of q̇ between samples (what the Plan stores)."""
    tt = np.append(np.arange(0.0, float(traj.duration), 1e-3), float(traj.duration))
    qd = traj(tt, 1)
    qdd = np.diff(qd, axis=0) / np.diff(tt)[:, None]
    over = np.any(np.abs(qdd) > a_max, axis=1)
    s = traj._eval_params(tt)[0]  # toppra's t -> s map (no public accessor)
    return np.asarray(np.concatenate([s[:-1][over], s[1:][over]]))


def _refine(ss: np.ndarray, s_over: np.ndarray) -> np.ndarray:
    """``ss`` with each grid interval within one interval of an ``s_over`` split in four."""
    k = np.clip(np.searchsorted(ss, s_over) - 1, 0, len(ss) - 2)
    hit = np.unique(np.clip(np.concatenate([k - 1, k, k + 1]), 0, len(ss) - 2))
    new = [ss[j] + (ss[j + 1] - ss[j]) * f for j in hit for f in (0.25, 0.5, 0.75)]
    return np.unique(np.concatenate([ss, new]))


def nominal_paths(scenario: Scenario, samples: int = 20) -> list[np.ndarray]:
    """Nominal joint path per segment: (M_i + 1, n) configurations at equal arc length.

    Without a trocar M_i = ``samples`` (IK per node, :func:`safemotion.nominal.line_path`). With
    a trocar the path of every segment is :func:`safemotion.nominal.trocar_cycle`: IK through the
    trocar at every knot, warm-started from the previous one (the whole cycle is one
    continuous path; null space: home posture, wrist balanced), with
    ``M_i = max(samples, ceil(L_i / TROCAR_SPACING))`` knots.
    """
    rcm = rcm_of(scenario)
    if rcm is not None:
        counts = [
            max(samples, int(np.ceil(scenario.segment_length(i) / TROCAR_SPACING)))
            for i in range(len(scenario.segments))
        ]
        q, _ = trocar_cycle(scenario, counts, rcm)
        starts = np.concatenate([[0], np.cumsum(counts)])
        return [q[starts[i] : starts[i + 1] + 1] for i in range(len(counts))]
    wq = {w: scenario.waypoint_configuration(w) for w in dict.fromkeys(scenario.sequence)}
    return [
        line_path(scenario, i, wq[a], wq[b], samples) for i, (a, b) in enumerate(scenario.segments)
    ]


def _speed_cap(
    scenario: Scenario,
    path: ta.SplineInterpolator,
    ss: np.ndarray,
    seg: int,
    exposure: list[list[list[str]]],
    margin: float,
) -> np.ndarray:
    """ṡ_max(s) from the safety curves at the grid points (inf where nothing is exposed)."""
    robot = scenario.robot
    rm = ReflectedMass(robot, with_armature=bool(scenario.with_armature))
    cap = np.full(ss.shape, np.inf)
    q, dq = path(ss), path(ss, 1)
    for j, poi in enumerate(scenario.pois):
        kinds = exposure[seg][j]
        faces = [f for f, k in zip(poi.faces, kinds, strict=True) if k != "hidden"]
        if not faces:
            continue
        for i in range(ss.shape[0]):
            Jv = robot.frame_jacobian(q[i], poi.frame)[:3]
            dp = Jv @ dq[i]
            nrm = float(np.linalg.norm(dp))
            if nrm < 1e-9:
                continue
            m = rm.mass(q[i], poi.frame, dp / nrm)
            vs = min(float(f.curve(m)) for f in faces)
            cap[i] = min(cap[i], (1 - margin) * vs / nrm)
    return cap


def plan_toppra(
    scenario: Scenario, *, gridpoints: int = 200, samples: int = 20, margin: float | None = None
) -> tuple[Plan, PlanStats]:
    """Retime the nominal path with toppra (module docstring). Returns (plan, stats)."""
    t0 = time.perf_counter()
    robot = scenario.robot
    lim = robot.limits
    p = scenario.spec.planner
    margin = float(p.safety_margin if margin is None else margin)
    tmarg = float(p.torque_margin)
    exposure = exposure_table(scenario)
    paths = nominal_paths(scenario, samples)
    pieces_t, pieces_q, pieces_qd, pieces_qdd, durations = [], [], [], [], []
    dwell = float(scenario.spec.task.dwell)  # at rest at every intermediate waypoint, as the OCP
    armature = robot.armature if scenario.with_armature else np.zeros(robot.n)

    def inv_dyn(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return robot.inverse_dynamics(q, qd, qdd) + armature * qdd

    tau_lim = np.column_stack([-(1 - tmarg) * lim.tau_max, (1 - tmarg) * lim.tau_max])
    for i, qs in enumerate(paths):
        L = scenario.segment_length(i)
        s_knots = np.linspace(0.0, L, qs.shape[0])
        # not-a-knot, not "clamped": clamped forces q'(0) = q'(L) = 0, a path that bends away
        # from the IK samples near the ends and was 3-8 % slower (bench/crosscheck_locked.py)
        path = ta.SplineInterpolator(s_knots, qs, bc_type="not-a-knot")
        ss = np.linspace(0.0, L, gridpoints + 1)
        cap = _speed_cap(scenario, path, ss, i, exposure, margin)
        vm, am = (1 - tmarg) * lim.v_max, (1 - tmarg) * lim.a_max  # grid-point-only limits
        cons = [
            constraint.JointVelocityConstraint(np.column_stack([-vm, vm])),
            constraint.JointAccelerationConstraint(np.column_stack([-am, am])),
            constraint.JointTorqueConstraint(inv_dyn, tau_lim, np.zeros(robot.n)),
        ]
        if np.isfinite(cap).any():
            cap_f = np.where(np.isfinite(cap), cap, 1e6)

            def vlim(s: float, path: Any = path, ss: Any = ss, cap_f: Any = cap_f) -> Any:
                c = float(np.interp(s, ss, cap_f))
                v = np.abs(path(s, 1)) * c + 1e-9
                v = np.minimum(v, 1e3)
                return np.column_stack([-v, v])

            cons.append(constraint.JointVelocityConstraintVarying(vlim))
        # toppra bounds q̈ = q' s̈ + q'' ṡ² at its grid points only; where the spline's q''
        # changes fast between them (the trocar paths near the entry), the 1 ms samples can go
        # far over a_max (rcm_ur5). The grid is refined around every such sample and the
        # segment retimed, at most GRID_REFINEMENTS times (tightening the joint's bound instead
        # costs cycle time); what is left is reported by the checker.
        for attempt in range(GRID_REFINEMENTS + 1):
            traj = _retime(cons, path, ss)
            if traj is None:
                raise PlannerError(
                    f"toppra: segment {scenario.segment_names()[i]} has no feasible retiming "
                    f"(joint velocity/acceleration/torque limits or the safety speed limit)",
                    [("toppra path constraints", float("inf"))],
                )
            s_over = _accel_excess_positions(traj, lim.a_max)
            if attempt == GRID_REFINEMENTS or s_over.size == 0:
                break
            ss = _refine(ss, s_over)
        T = float(traj.duration)
        durations.append(T)
        tt = np.arange(0.0, T, 1e-3)
        tt = np.append(tt, T)
        off = float(sum(durations[:-1])) + dwell * i
        # the first knot repeats the previous segment's last one (same rest configuration):
        # dropped without a dwell, kept with one (the robot holds still in between)
        sl = slice(1, None) if i > 0 and dwell <= 0 else slice(None)
        pieces_t.append(tt[sl] + off)
        q_, qd_, qdd_ = traj(tt), traj(tt, 1), traj(tt, 2)
        qd_[0] = 0.0
        qd_[-1] = 0.0
        pieces_q.append(q_[sl])
        pieces_qd.append(qd_[sl])
        pieces_qdd.append(qdd_[sl])
    t = np.concatenate(pieces_t)
    q = np.vstack(pieces_q)
    qd = np.vstack(pieces_qd)
    qdd = np.vstack(pieces_qdd)
    # knots are strictly increasing: drop a duplicate at a segment junction if any
    keep = np.concatenate([[True], np.diff(t) > 1e-12])
    t, q, qd, qdd = t[keep], q[keep], qd[keep], qdd[keep]
    # The Plan's linear interpolation holds qdd[k] on [t_k, t_k+1) while q̇ goes linearly from
    # qd[k] to qd[k+1]: store the q̈ that makes the two agree (the mean of toppra's q̈ over
    # the step, within the range of its values there), so the artifact is self-consistent
    # (sampled q̈ differed from it by up to 1 % of a_max, and by the whole end deceleration
    # over a dwell); it ends at rest.
    qdd[:-1] = np.diff(qd, axis=0) / np.diff(t)[:, None]
    qdd[-1] = 0.0
    tau = np.array([inv_dyn(a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    stats = PlanStats(
        solver="toppra",
        status="ok",
        solve_time_s=time.perf_counter() - t0,
        iterations=gridpoints,
        T_s=float(sum(durations)),
        durations_s=durations,
        exposure=exposure,
    )
    plan = Plan(
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        tau=tau,
        joint_names=list(robot.joint_names),
        segments=segments_of(scenario, np.array(durations), dwell),
        interpolation="linear",
        meta=standard_meta(
            scenario=scenario.name,
            scenario_path=scenario.path,
            solver_stats=stats.to_json(),
            planner="toppra",
        ),
    )
    return plan, stats
