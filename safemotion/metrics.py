"""The independent checker: judge a Plan or a Log on a dense time grid from the robot model.

Nothing the optimiser or the controller *claimed* enters the verdict. A Plan's ``tau`` is
recomputed by inverse dynamics; a Log's ``poi`` series (the controller's own ``v``, ``m_u``,
``v_safe``) are only compared with the checker's values and reported under
``claimed_vs_checked``. Every quantity is recomputed from the scenario's robot model, POIs and
safety curves (the one definition of safety of :mod:`safemotion.safety` and
:mod:`safemotion.reflected_mass`).

What is judged
--------------
* A Log on the robot that was simulated: the scenario's robot plus the payload its
  simulation recorded (:func:`judged_robot`); a Plan on the scenario's robot.
* Only artifacts whose derivatives integrate to their positions (:func:`consistency`,
  tolerance :data:`CONSISTENCY_TOL`); an inconsistent one gets the verdict ``inconsistent``
  and is judged on derivatives reconstructed from its positions (:func:`reconstructed`).

Time grid and its resolution
----------------------------
* Plan: ``plan.sample(t)`` (exact under the plan's interpolation) on the uniform grid
  ``t[0] + k dt`` that includes ``t[-1]``, plus every knot, plus the closed-form extrema of
  the positions inside each knot interval (:func:`plan_grid`); then, around every sample where
  a speed ratio or a ``|τ|/τ_max`` exceeds ``1 - NEAR_LIMIT``, a grid refined to
  ``dt / REFINE``. So: positions, velocities and accelerations are checked exactly (their
  extrema are at knots or at the closed-form points); the safety ratio and the torque, which
  are nonlinear in the state, are resolved to ``dt`` away from their limits and to
  ``dt / REFINE`` (0.1 ms) within 1 % of them: an excursion over a limit shorter than that,
  that starts from below 99 % of the limit at both neighbouring samples, can still be missed.
* Log: its samples as they are (a Log has nothing between its samples). If the log's
  median step differs from ``dt`` by more than 1 %, q, q̇ and τ are resampled linearly onto
  the uniform grid and a note says so.

Every sample carries a time weight: half the step before plus half the step after it
(trapezoidal), so the weights of all samples sum to the duration. ``*_time_s`` values are
sums of these weights.

Per sample and POI
------------------
``v = Jv(q) q̇`` (world, LOCAL_WORLD_ALIGNED Jacobian of the POI frame), ``speed = |v|``,
``u = v / |v|``, ``m_u = (uᵀ Jv M⁻¹ Jvᵀ u)⁻¹`` (M⁻¹f by pinocchio's ABA, link side unless
``scenario.with_armature``), ``v_safe = poi.safe_speed(m_u, R, v)`` (``inf`` when no face is
exposed) and ``ratio = speed / v_safe`` (0 when ``v_safe`` is ``inf``). Below
:data:`MOVING_SPEED` the direction of motion is undefined: ``m_u`` and ``v_safe`` are NaN in
the series, ``ratio`` is 0 and the POI counts as idle for that sample.

A sample is *unsafe* when ``ratio > 1 + UNSAFE_TOL`` for any POI. :data:`UNSAFE_TOL` only
absorbs rounding of a trajectory that rides exactly on the limit (an optimiser's active
constraint); it is never loosened to hide a finding. A Log sample with non-finite q or q̇
cannot be verified and counts as unsafe (a note says how many).

Classification (paper 1, Fig. 5), exclusive, in this order of precedence:

* ``unsafe``: some POI's ratio exceeds ``1 + UNSAFE_TOL`` (even if the task frame rests: a
  finding is never hidden behind "idle");
* ``idle``: the task frame moves slower than :data:`IDLE_SPEED`;
* ``slowed``: some moving POI has an exposed face whose curve does not allow the nominal speed
  here (``v_safe < scenario.nominal_speed``);
* ``nominal``: otherwise.

Limits
------
Position, velocity, acceleration (Plan only; a Log has no accelerations) and torque are
checked against ``scenario.robot.limits``. A value violates its limit when it exceeds it by
more than ``LIMIT_RTOL * max(|limit|, 1)`` (joint units). Torque: a Plan's is recomputed,
``τ = RNEA(q, q̇, q̈)`` (+ armature ``q̈`` with ``scenario.with_armature``); a Log's is the
commanded torque it recorded (what the robot was asked to apply).

Joint columns are matched to the robot by name, never by index.

Finished or not
---------------
A segment is completed when the artifact's segments follow the scenario's sequence and the
task frame comes within ``task.arrival_tolerance`` of the segment's end waypoint (the
checker's own positions) before the end of the next segment. An artifact that does not
complete every segment is ``finished: false`` and has no cycle time (``null``).

Output
------
:func:`evaluate` returns a typed :class:`~safemotion.metric_types.Metrics`; its ``to_json()``
holds the contract keys (see its docstring) plus ``verdict`` (``safe``,
``unsafe``, ``limit violations``, ``not finished``, ``inconsistent``), ``consistent``,
``consistency``, ``judged_robot``, ``finished``, ``completed_segments``,
``expected_segments``, ``scenario``,
``duration_s``, ``unsafe_tolerance`` and ``claimed_vs_checked`` (Plan: largest difference
between the plan's ``tau`` and the recomputed torque at its knots; Log, per POI of the log:
largest differences of the controller's ``m_u``, ``v_safe`` and ``v`` from the checker's and
the number of unsafe samples the controller believed safe). Segments also carry ``t0_s``,
``t1_s`` and ``samples``; a segment holds the samples with ``t`` in ``[t0, t1)``, the last
segment also its end sample, so that every sample of a fully segmented artifact is in one
segment. Each limit block holds ``samples`` (samples with any joint over the limit),
``max_excess`` (joint units, 0 if none), ``max_excess_joint``, ``max_excess_time_s``,
``first_time_s`` and ``joints`` (names of the violating joints, robot order). Mass
statistics are over the samples where the POI moves; None where it never does.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from safemotion.artifacts import Log, Plan, Segment
from safemotion.exceptions import ArtifactError, SafemotionError
from safemotion.metric_types import (
    CONSISTENCY_TOL,
    Consistency,
    LimitBlock,
    LimitViolations,
    Metrics,
    PoiMetrics,
    SegmentMetrics,
)
from safemotion.model import LWA, RobotModel
from safemotion.reflected_mass import ReflectedMass
from safemotion.scenario import Scenario

__all__ = [
    "CLASSES",
    "IDLE_SPEED",
    "LIMIT_RTOL",
    "LOG_DT_RTOL",
    "MOVING_SPEED",
    "UNSAFE_TOL",
    "CheckSeries",
    "Consistency",
    "Metrics",
    "PoiSeries",
    "evaluate",
    "metrics_from_series",
    "series",
]

FloatArray = NDArray[np.float64]

#: A sample is unsafe iff ``speed / v_safe > 1 + UNSAFE_TOL`` [-]. Numerical only.
UNSAFE_TOL: float = 1e-6
#: Below this POI speed [m/s] the direction of motion is undefined (POI idle).
MOVING_SPEED: float = 1e-6
#: Below this task-frame speed [m/s] a sample is idle.
IDLE_SPEED: float = 1e-3
#: Relative tolerance of the joint-limit checks [-] (times ``max(|limit|, 1)``).
LIMIT_RTOL: float = 1e-9
#: A Log is resampled when its step differs from the requested ``dt`` by more than this [-].
LOG_DT_RTOL: float = 0.01
#: Sample classes; :attr:`CheckSeries.classification` holds indices into this tuple.
CLASSES: tuple[str, ...] = ("idle", "nominal", "slowed", "unsafe")
_IDLE, _NOMINAL, _SLOWED, _UNSAFE = range(4)
#: A Plan's grid is refined where a speed ratio or |τ|/τ_max exceeds ``1 - NEAR_LIMIT`` [-].
NEAR_LIMIT: float = 0.01
#: The refined grid has this many steps per step of the uniform grid.
REFINE: int = 10
_SEG_TOL = 1e-9  # [s] tolerance of segment boundaries on the grid


# --------------------------------------------------------------------------------------
# Series
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class PoiSeries:
    """The checker's per-sample quantities of one POI (T samples).

    Attributes:
        name: POI name.
        frame: Robot frame of the POI.
        v: POI velocity in world, shape (T, 3) [m/s].
        speed: ``|v|``, shape (T,) [m/s].
        moving: ``speed >= MOVING_SPEED`` (and the sample is finite), shape (T,) bool.
        m_u: Reflected mass in the direction of motion, shape (T,) [kg]; NaN where not
            moving.
        v_safe: Safe speed, shape (T,) [m/s]; ``inf`` where no face is exposed, NaN where
            not moving.
        ratio: ``speed / v_safe``, shape (T,) [-]; 0 where not moving or not exposed, NaN
            for an unverifiable (non-finite) sample.
    """

    name: str
    frame: str
    v: FloatArray
    speed: FloatArray
    moving: NDArray[np.bool_]
    m_u: FloatArray
    v_safe: FloatArray
    ratio: FloatArray

    @property
    def exposed(self) -> NDArray[np.bool_]:
        """Moving with some face exposed (finite ``v_safe``), shape (T,) bool."""
        return self.moving & np.isfinite(self.v_safe)

    @property
    def unsafe(self) -> NDArray[np.bool_]:
        """``ratio > 1 + UNSAFE_TOL`` or NaN (unverifiable), shape (T,) bool."""
        return np.isnan(self.ratio) | (np.nan_to_num(self.ratio, nan=0.0) > 1.0 + UNSAFE_TOL)


@dataclasses.dataclass(frozen=True, eq=False)
class CheckSeries:
    """Everything the checker computed, per sample (T samples, n joints in robot order).

    Attributes:
        artifact: ``"plan"`` or ``"log"``.
        t: Sample times, shape (T,) [s].
        weights: Time weight of each sample (trapezoidal), shape (T,) [s]; sums to the
            duration.
        dt: Nominal grid step [s].
        joint_names: The robot's joint names (column order of q, qd, qdd, tau).
        q: Joint positions, shape (T, n) [rad | m].
        qd: Joint velocities, shape (T, n) [rad/s | m/s].
        qdd: Joint accelerations, shape (T, n) [rad/s² | m/s²]; None for a Log.
        tau: Joint torques, shape (T, n) [N m | N]: recomputed (Plan) or commanded (Log).
        valid: Sample is finite (q and q̇), shape (T,) bool.
        task_position: Task-frame origin in world, shape (T, 3) [m].
        task_speed: Task-frame speed, shape (T,) [m/s].
        pois: Per-POI series, in ``scenario.pois`` order.
        unsafe: Unsafe samples (any POI, or unverifiable), shape (T,) bool.
        classification: Index into :data:`CLASSES` per sample, shape (T,) int.
        rcm_lateral_error: Distance of the trocar point from the shaft line, shape (T,)
            [m]; None without a trocar.
        notes: What the checker did that a reader should know (resampling, NaNs, ...).
        consistency: Whether the artifact's derivatives integrate to its positions.
        judged_robot: Name of the model it was judged on (``+payload`` for a simulated one).
    """

    artifact: str
    t: FloatArray
    weights: FloatArray
    dt: float
    joint_names: list[str]
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray | None
    tau: FloatArray
    valid: NDArray[np.bool_]
    task_position: FloatArray
    task_speed: FloatArray
    pois: list[PoiSeries]
    unsafe: NDArray[np.bool_]
    classification: NDArray[np.int64]
    rcm_lateral_error: FloatArray | None
    notes: list[str]
    consistency: Consistency
    judged_robot: str

    @property
    def n_samples(self) -> int:
        """Number of samples T."""
        return int(self.t.shape[0])

    @property
    def max_ratio(self) -> FloatArray:
        """Largest speed ratio over the POIs per sample, shape (T,) [-] (NaN if unverifiable)."""
        if not self.pois:
            return np.where(self.valid, 0.0, np.nan)
        return np.max(np.stack([p.ratio for p in self.pois]), axis=0)

    def poi(self, name: str) -> PoiSeries:
        """The series of the POI called ``name``."""
        for p in self.pois:
            if p.name == name:
                return p
        raise KeyError(f"no POI {name!r}; POIs: {[p.name for p in self.pois]}")

    def __repr__(self) -> str:
        return (
            f"CheckSeries({self.artifact}, {self.n_samples} samples, dt={self.dt:g} s, "
            f"pois={[p.name for p in self.pois]}, unsafe={int(self.unsafe.sum())})"
        )


# --------------------------------------------------------------------------------------
# Resampling
# --------------------------------------------------------------------------------------


def _check_dt(dt: float) -> float:
    if (
        isinstance(dt, bool)
        or not isinstance(dt, (int, float))
        or not (math.isfinite(dt) and dt > 0)
    ):
        raise SafemotionError(f"metrics: dt must be a positive finite number [s], got {dt!r}")
    return float(dt)


def _uniform_grid(t0: float, t1: float, dt: float) -> FloatArray:
    """``t0 + k dt`` up to and including ``t1`` (shorter last step; one within 1e-6 dt merged)."""
    n_steps = int(math.floor((t1 - t0) / dt + 1e-9))
    grid = t0 + np.arange(n_steps + 1, dtype=np.float64) * dt
    if t1 - grid[-1] > 1e-6 * dt:
        grid = np.append(grid, t1)
    else:
        grid[-1] = t1
    return grid


def _weights(t: FloatArray) -> FloatArray:
    """Trapezoidal time weights [s], shape (T,): half the steps on either side."""
    w = np.zeros_like(t)
    if t.shape[0] > 1:
        h = np.diff(t)
        w[:-1] += 0.5 * h
        w[1:] += 0.5 * h
    return w


def _column_order(names: Sequence[str], robot: RobotModel, what: str) -> NDArray[np.intp]:
    """Indices ``idx`` such that ``arr[:, idx]`` has the robot's joint order."""
    missing = [n for n in robot.joint_names if n not in names]
    extra = [n for n in names if n not in robot.joint_names]
    if missing or extra:
        raise ArtifactError(
            f"{what}: joint names do not match robot {robot.name!r}: missing {missing}, "
            f"unknown {extra}; robot joints: {robot.joint_names}"
        )
    pos = {n: i for i, n in enumerate(names)}
    return np.array([pos[n] for n in robot.joint_names], dtype=np.intp)


def _interp_columns(t_new: FloatArray, t: FloatArray, arr: FloatArray) -> FloatArray:
    """Linear interpolation of each column of ``arr`` (T, n) at ``t_new``."""
    return np.column_stack([np.interp(t_new, t, arr[:, j]) for j in range(arr.shape[1])])


# --------------------------------------------------------------------------------------
# What is judged: the simulated robot, consistent derivatives, the grid
# --------------------------------------------------------------------------------------


def judged_robot(scenario: Scenario, artifact: Plan | Log, notes: list[str]) -> RobotModel:
    """The robot an artifact is judged on: for a Log, the robot that was simulated.

    A payload changes the reflected mass, so a Log is judged on the scenario's robot plus
    the payload its simulation recorded (``meta["sim_options"]``: ``payload_kg`` at
    ``payload_frame``), or, for a Log that records none, the scenario's
    ``simulation.payload_kg`` at the task frame, added to the robot without the task's
    payload (``Scenario.bare_robot``: the simulated robot carries what it actually carries).
    A Plan is judged on the scenario's robot, the planner's model (which carries
    ``task.payload_kg``, the heaviest load, so a safe Plan is safe for any lighter one). The
    rotor inertia a simulation adds (``armature``) is on the motor
    side and does not enter the link-side reflected mass (paper 1, footnote 1).
    """
    if not isinstance(artifact, Log):
        return scenario.robot
    robot = scenario.bare_robot
    sim = artifact.meta.get("sim_options")
    if isinstance(sim, dict) and "payload_kg" in sim:
        mass = float(sim["payload_kg"])
        frame = str(sim.get("payload_frame") or scenario.task_frame)
        if mass != float(scenario.spec.simulation.payload_kg):
            notes.append(
                f"the log was simulated with a {mass:g} kg payload, the scenario says "
                f"{scenario.spec.simulation.payload_kg:g} kg: judged on what was simulated"
            )
    else:
        mass, frame = float(scenario.spec.simulation.payload_kg), scenario.task_frame
    if mass > 0:
        notes.append(f"judged on the simulated robot: {mass:g} kg payload at {frame!r}")
        return robot.with_payload(frame, mass)
    return robot


def _bracket_excess(mean: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """How far ``mean`` lies outside ``[min(a, b), max(a, b)]`` (elementwise, >= 0)."""
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return np.maximum(np.maximum(lo - mean, mean - hi), 0.0)


def consistency(artifact: Plan | Log, robot: RobotModel) -> Consistency:
    """Check that ``artifact``'s velocities (and accelerations) integrate to its positions
    (:class:`Consistency`); joints matched by name, limits of ``robot``."""
    idx = _column_order(artifact.joint_names, robot, type(artifact).__name__)
    t = np.asarray(artifact.t, dtype=float)
    q, qd = artifact.q[:, idx], artifact.qd[:, idx]
    qdd = artifact.qdd[:, idx] if isinstance(artifact, Plan) else None
    lim = robot.limits
    if t.shape[0] < 2:
        return Consistency(True, 0.0, None if qdd is None else 0.0, None, None)
    h = np.diff(t)[:, None]
    with np.errstate(invalid="ignore"):
        ev = _bracket_excess(np.diff(q, axis=0) / h, qd[:-1], qd[1:]) / lim.v_max[None, :]
        ea = (
            None
            if qdd is None
            else _bracket_excess(np.diff(qd, axis=0) / h, qdd[:-1], qdd[1:]) / lim.a_max[None, :]
        )
    # a step with a non-finite value cannot be checked here; such samples count as unsafe
    ev = np.nan_to_num(ev, nan=0.0, posinf=0.0)
    ea = None if ea is None else np.nan_to_num(ea, nan=0.0, posinf=0.0)
    worst = ev if ea is None or ev.max() >= ea.max() else ea
    k, j = np.unravel_index(int(np.argmax(worst)), worst.shape)
    v_ex = float(ev.max())
    a_ex = None if ea is None else float(ea.max())
    ok = v_ex <= CONSISTENCY_TOL and (a_ex is None or a_ex <= CONSISTENCY_TOL)
    return Consistency(ok, v_ex, a_ex, robot.joint_names[int(j)], float(t[k]))


def velocities_from_positions(t: FloatArray, q: FloatArray) -> FloatArray:
    """q̇ (T, n) at the samples of a not-a-knot cubic spline through ``(t, q)``."""
    from scipy.interpolate import CubicSpline

    return np.asarray(CubicSpline(t, q, axis=0)(t, 1))


def accelerations_from_velocities(t: FloatArray, qd: FloatArray) -> FloatArray:
    """q̈ (T, n) consistent with q̇ linear between samples: on each step the slope of q̇
    (the last sample repeats the last step's)."""
    qdd = np.zeros_like(qd)
    qdd[:-1] = np.diff(qd, axis=0) / np.diff(t)[:, None]
    qdd[-1] = qdd[-2] if t.shape[0] > 1 else 0.0
    return qdd


def reconstructed(artifact: Plan | Log) -> Plan | Log:
    """The artifact with its derivatives rebuilt from its positions
    (:func:`velocities_from_positions`; for a Plan also :func:`accelerations_from_velocities`,
    stored with linear interpolation so that the result is consistent)."""
    t = np.asarray(artifact.t, dtype=float)
    qd = velocities_from_positions(t, artifact.q)
    if isinstance(artifact, Log):
        return dataclasses.replace(artifact, qd=qd)
    qdd = accelerations_from_velocities(t, qd)
    return dataclasses.replace(artifact, qd=qd, qdd=qdd, interpolation="linear")


def plan_grid(plan: Plan, dt: float) -> FloatArray:
    """The times a Plan is checked at: the uniform grid, every knot, and for piecewise-
    constant acceleration the closed-form position extrema ``t_k - q̇_k / q̈_k`` inside each
    knot interval (velocities are piecewise linear and accelerations piecewise constant, so
    their extrema are at knots)."""
    t = np.asarray(plan.t, dtype=float)
    parts = [_uniform_grid(float(t[0]), float(t[-1]), dt), t]
    if plan.interpolation == "piecewise_constant_acceleration" and t.shape[0] > 1:
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = -plan.qd[:-1] / plan.qdd[:-1]
        h = np.diff(t)[:, None]
        inside = np.isfinite(tau) & (tau > 0) & (tau < h)
        parts.append((t[:-1, None] + np.where(inside, tau, 0.0))[inside])
    return np.unique(np.concatenate(parts))


def _refined_grid(s: CheckSeries, robot: RobotModel, dt: float) -> FloatArray:
    """``s.t`` plus ``REFINE - 1`` points in every step next to a sample within
    :data:`NEAR_LIMIT` of the safety or the torque limit."""
    near = np.nan_to_num(s.max_ratio, nan=1.0) > 1.0 - NEAR_LIMIT
    near |= np.any(np.abs(s.tau) > (1.0 - NEAR_LIMIT) * robot.limits.tau_max[None, :], axis=1)
    if not near.any() or s.t.shape[0] < 2:
        return s.t
    step = near[:-1] | near[1:]
    a, b = s.t[:-1][step], s.t[1:][step]
    frac = np.arange(1, REFINE) / REFINE
    extra = (a[:, None] + (b - a)[:, None] * frac[None, :]).ravel()
    return np.unique(np.concatenate([s.t, extra]))


# --------------------------------------------------------------------------------------
# The per-sample loop
# --------------------------------------------------------------------------------------


def series(scenario: Scenario, artifact: Plan | Log, dt: float = 1e-3) -> CheckSeries:
    """Recompute every checked quantity of ``artifact`` on the dense grid.

    A Plan is evaluated on the uniform grid, at every knot and at the closed-form extrema of
    its positions, then again on a grid refined to ``dt / REFINE`` around every sample where
    a POI's speed ratio or a joint's torque is within :data:`NEAR_LIMIT` of its limit. A Log
    is evaluated at its samples (there is nothing between them). A Log is judged on the robot
    that was simulated (its recorded payload added, :func:`judged_robot`). An artifact whose
    derivatives do not integrate to its positions (:func:`consistency`) is judged on
    derivatives reconstructed from its positions, and says so.

    Args:
        scenario: The scenario the artifact was made for.
        artifact: The Plan or Log to judge.
        dt: Grid step [s] (Plan) or expected log step [s] (Log).

    Returns:
        The per-sample series.

    Raises:
        ArtifactError: The artifact's joints do not match the robot's by name.
        ModelError: A POI, task or shaft frame is not a frame of the robot.
        SafemotionError: ``dt`` is not a positive finite number.
    """
    dt = _check_dt(dt)
    notes: list[str] = []
    robot = judged_robot(scenario, artifact, notes)
    check = consistency(artifact, scenario.robot)
    if not check.consistent:
        notes.append(
            f"INCONSISTENT: {check.describe()}; judged on derivatives reconstructed from the "
            "positions"
        )
        artifact = reconstructed(artifact)
    if isinstance(artifact, Plan):
        grid = plan_grid(artifact, dt)
        s = _series_on(scenario, robot, artifact, grid, dt, notes, check)
        fine = _refined_grid(s, robot, dt)
        if fine.shape[0] > grid.shape[0]:
            s = _series_on(scenario, robot, artifact, fine, dt, notes, check)
        return s
    return _series_on(scenario, robot, artifact, None, dt, notes, check)


def _series_on(
    scenario: Scenario,
    robot: RobotModel,
    artifact: Plan | Log,
    grid: FloatArray | None,
    dt: float,
    notes: list[str],
    check: Consistency,
) -> CheckSeries:
    """The per-sample quantities of ``artifact`` on ``grid`` (a Plan) or at its samples."""
    notes = list(notes)
    qdd: FloatArray | None
    if isinstance(artifact, Plan):
        assert grid is not None
        kind = "plan"
        idx = _column_order(artifact.joint_names, robot, "Plan")
        t = grid
        q_raw, qd_raw, qdd_raw = artifact.sample(t)
        q, qd, qdd = q_raw[:, idx], qd_raw[:, idx], qdd_raw[:, idx]
        tau_log = None
    elif isinstance(artifact, Log):
        kind = "log"
        idx = _column_order(artifact.joint_names, robot, "Log")
        t = np.array(artifact.t, dtype=float)
        q, qd, tau_log = artifact.q[:, idx], artifact.qd[:, idx], artifact.tau[:, idx]
        qdd = None
        log_dt = artifact.dt
        if t.shape[0] > 1 and abs(log_dt - dt) > LOG_DT_RTOL * dt:
            t_new = _uniform_grid(float(t[0]), float(t[-1]), dt)
            q, qd, tau_log = (_interp_columns(t_new, t, a) for a in (q, qd, tau_log))
            notes.append(
                f"log step {log_dt * 1e3:.4g} ms differs from dt = {dt * 1e3:.4g} ms by more "
                f"than {LOG_DT_RTOL:.0%}: q, qd and tau resampled linearly onto "
                f"{t_new.shape[0]} samples"
            )
            t = t_new
        elif t.shape[0] > 1 and np.max(np.abs(np.diff(t) - log_dt)) > LOG_DT_RTOL * log_dt:
            notes.append("log samples are not uniformly spaced; used as they are")
        q, qd, tau_log = (np.array(a, dtype=float) for a in (q, qd, tau_log))
    else:
        raise ArtifactError(f"metrics: expected a Plan or a Log, got {type(artifact).__name__}")
    q = np.ascontiguousarray(q, dtype=float)
    qd = np.ascontiguousarray(qd, dtype=float)
    T, n = q.shape
    valid = np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(qd), axis=1)
    if not valid.all():
        notes.append(
            f"{int((~valid).sum())} samples have non-finite q or qd: they cannot be verified "
            f"and count as unsafe"
        )

    pois = list(scenario.pois)
    model = robot.model
    data = model.createData()
    rm = ReflectedMass(robot, with_armature=bool(scenario.with_armature))
    m_model, m_data = rm.model, rm.data
    zero = np.zeros(n)

    # Unique frames to evaluate each sample: the POI frames, the task frame, the shaft.
    frames: list[str] = []
    for name in [p.frame for p in pois] + [scenario.task_frame]:
        if name not in frames:
            frames.append(name)
    trocar = scenario.trocar
    if trocar is not None and trocar.shaft_frame not in frames:
        frames.append(trocar.shaft_frame)
    fids = [robot.frame_id(f) for f in frames]
    poi_slot = [frames.index(p.frame) for p in pois]
    task_slot = frames.index(scenario.task_frame)
    F = len(frames)

    pos = np.full((F, T, 3), np.nan)
    rot = np.full((F, T, 3, 3), np.nan)
    vel = np.full((F, T, 3), np.nan)
    m_u = np.full((len(pois), T), np.nan)
    tau = np.full((T, n), np.nan) if tau_log is None else tau_log
    armature = robot.armature if scenario.with_armature else None

    for k in range(T):
        if not valid[k]:
            continue
        qk = q[k]
        qdk = qd[k]
        pin.computeJointJacobians(model, data, qk)
        pin.updateFramePlacements(model, data)
        jvs = []
        for s, fid in enumerate(fids):
            Jv = pin.getFrameJacobian(model, data, fid, LWA)[:3]
            jvs.append(Jv)
            oMf = data.oMf[fid]
            pos[s, k] = oMf.translation
            rot[s, k] = oMf.rotation
            vel[s, k] = Jv @ qdk
        for i, s in enumerate(poi_slot):
            v = vel[s, k]
            sp = math.sqrt(float(v @ v))
            if sp >= MOVING_SPEED:
                f = (v / sp) @ jvs[s]
                y = pin.aba(m_model, m_data, qk, zero, f)
                m_u[i, k] = 1.0 / float(f @ y)
        if qdd is not None:
            tau[k] = pin.rnea(model, data, qk, qdk, qdd[k])
    if qdd is not None and armature is not None:
        tau = tau + qdd * armature[None, :]

    # Vectorised safety over the series.
    poi_series: list[PoiSeries] = []
    for i, (poi, s) in enumerate(zip(pois, poi_slot, strict=True)):
        v = vel[s]
        speed = np.linalg.norm(v, axis=1)
        moving = valid & (speed >= MOVING_SPEED)
        v_safe = np.full(T, np.nan)
        if moving.any():
            v_safe[moving] = poi.safe_speed_series(m_u[i, moving], rot[s, moving], v[moving])
        ratio = np.zeros(T)
        exposed = moving & np.isfinite(v_safe)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio[exposed] = speed[exposed] / v_safe[exposed]
        # a safe speed that is NaN (a negative mass, a broken curve) or a reflected mass that
        # is not a positive number cannot be verified: NaN ratio, counted unsafe
        broken = moving & (np.isnan(v_safe) | ~(m_u[i] > 0))
        v_safe[broken] = np.nan
        ratio[broken | ~valid] = np.nan
        for arr in (v, speed, m_u[i], v_safe, ratio, moving):
            arr.setflags(write=False)
        poi_series.append(PoiSeries(poi.name, poi.frame, v, speed, moving, m_u[i], v_safe, ratio))

    unsafe = ~valid.copy()
    slowed = np.zeros(T, dtype=bool)
    nominal = float(scenario.nominal_speed)
    for ps in poi_series:
        unsafe |= ps.unsafe
        slowed |= ps.exposed & (np.nan_to_num(ps.v_safe, nan=math.inf) < nominal)
    task_speed = np.linalg.norm(vel[task_slot], axis=1)
    idle = valid & (task_speed < IDLE_SPEED)
    cls = np.full(T, _NOMINAL, dtype=np.int64)
    cls[slowed] = _SLOWED
    cls[idle] = _IDLE
    cls[unsafe] = _UNSAFE

    rcm: FloatArray | None = None
    if trocar is not None:
        s = frames.index(trocar.shaft_frame)
        axis_local = np.asarray(trocar.shaft_axis, dtype=float).reshape(3)
        axis_local = axis_local / np.linalg.norm(axis_local)
        axis_w = np.einsum("tij,j->ti", rot[s], axis_local)
        d = np.asarray(trocar.position, dtype=float).reshape(1, 3) - pos[s]
        lateral = d - np.sum(d * axis_w, axis=1, keepdims=True) * axis_w
        rcm = np.linalg.norm(lateral, axis=1)

    return CheckSeries(
        artifact=kind,
        t=t,
        weights=_weights(t),
        dt=dt,
        joint_names=list(robot.joint_names),
        q=q,
        qd=qd,
        qdd=None if qdd is None else np.ascontiguousarray(qdd, dtype=float),
        tau=np.ascontiguousarray(tau, dtype=float),
        valid=valid,
        task_position=pos[task_slot],
        task_speed=task_speed,
        pois=poi_series,
        unsafe=unsafe,
        classification=cls,
        rcm_lateral_error=rcm,
        notes=notes,
        consistency=check,
        judged_robot=robot.name,
    )


# --------------------------------------------------------------------------------------
# Summaries
# --------------------------------------------------------------------------------------


def _f(x: Any) -> float | None:
    """A plain float, or None for NaN/inf (strict JSON has neither)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _stats(values: FloatArray) -> tuple[float | None, float | None, float | None]:
    """(mean, min, max) of the finite values, None if there are none."""
    v = values[np.isfinite(values)]
    if v.size == 0:
        return None, None, None
    return float(v.mean()), float(v.min()), float(v.max())


def _max_ratio(ratio: FloatArray) -> tuple[float, int]:
    """Largest ratio (NaN ignored; 0 if all NaN) and its index."""
    r = np.nan_to_num(ratio, nan=-1.0)
    if r.size == 0:
        return 0.0, 0
    k = int(np.argmax(r))
    return max(float(r[k]), 0.0), k


def _limit_block(
    values: FloatArray | None,
    limit_lo: FloatArray,
    limit_hi: FloatArray,
    names: list[str],
    t: FloatArray,
) -> LimitBlock | None:
    """Violations of ``limit_lo <= values <= limit_hi`` (values (T, n))."""
    if values is None:
        return None
    lo = np.asarray(limit_lo, dtype=float)
    hi = np.asarray(limit_hi, dtype=float)
    tol = LIMIT_RTOL * np.maximum(np.maximum(np.abs(lo), np.abs(hi)), 1.0)
    with np.errstate(invalid="ignore"):
        excess = np.nan_to_num(np.maximum(values - hi, lo - values), nan=-math.inf)
    bad = excess > tol
    rows = bad.any(axis=1)
    joints = tuple(names[j] for j in range(len(names)) if bad[:, j].any())
    if not rows.any():
        return LimitBlock(samples=0, joints=joints)
    masked = np.where(bad, excess, -math.inf)
    k, j = np.unravel_index(int(np.argmax(masked)), masked.shape)
    return LimitBlock(
        samples=int(rows.sum()),
        max_excess=float(masked[k, j]),
        max_excess_joint=names[int(j)],
        max_excess_time_s=float(t[k]),
        first_time_s=float(t[int(np.argmax(rows))]),
        joints=joints,
    )


def _utilisation(
    values: FloatArray | None, limit: FloatArray, sel: NDArray[np.bool_], names: list[str]
) -> dict[str, Any] | None:
    """Largest ``|value| / limit`` over the selected samples and the joint where it occurs."""
    if values is None or not sel.any():
        return None
    u = np.nan_to_num(np.abs(values[sel]) / np.asarray(limit, float)[None, :], nan=0.0)
    k, j = np.unravel_index(int(np.argmax(u)), u.shape)
    return {"max": float(u[k, j]), "joint": names[int(j)]}


def _q_at(artifact: Plan | Log, robot: RobotModel, times: FloatArray) -> FloatArray:
    """Joint positions (len(times), n) in robot order at exact times."""
    idx = _column_order(artifact.joint_names, robot, type(artifact).__name__)
    if isinstance(artifact, Plan):
        return artifact.sample(times)[0][:, idx]
    q = artifact.q[:, idx]
    return _interp_columns(times, artifact.t, q)


def _waypoint_errors(
    scenario: Scenario, artifact: Plan | Log, segments: list[Segment], notes: list[str]
) -> list[dict[str, Any]]:
    """Task-frame pose error at the first segment's start and every segment's end."""
    if not segments:
        return []
    robot: RobotModel = scenario.robot
    ordered = sorted(segments, key=lambda s: s.t0)
    checks = [(ordered[0].start, ordered[0].t0)] + [(s.end, s.t1) for s in ordered]
    qs = _q_at(artifact, robot, np.array([c[1] for c in checks], dtype=float))
    model = robot.model
    data = model.createData()
    fid = robot.frame_id(scenario.task_frame)
    waypoints = scenario.waypoints
    out: list[dict[str, Any]] = []
    for (name, time), qk in zip(checks, qs, strict=True):
        entry: dict[str, Any] = {
            "waypoint": name,
            "time_s": float(time),
            "position_error_m": None,
            "rotation_error_rad": None,
        }
        target = waypoints.get(name) if hasattr(waypoints, "get") else None
        if target is None:
            notes.append(f"waypoint {name!r} of the artifact's segments is not in the scenario")
        elif np.all(np.isfinite(qk)):
            pin.framesForwardKinematics(model, data, qk)
            oMf = data.oMf[fid]
            entry["position_error_m"] = float(np.linalg.norm(oMf.translation - target.translation))
            entry["rotation_error_rad"] = float(
                np.linalg.norm(pin.log3(target.rotation.T @ oMf.rotation))
            )
        out.append(entry)
    return out


def _completed_segments(scenario: Scenario, segments: list[Segment], s: CheckSeries) -> int:
    """How many of the scenario's segments the artifact completed, in order: its segments
    (sorted by time) follow the scenario's sequence, and the task frame comes within
    ``task.arrival_tolerance`` of each segment's end waypoint (the checker's own positions)
    between the segment's start and the end of the next segment (or of the artifact: a
    controller may end its segment on the reference's clock and arrive a few ms later)."""
    tol = float(scenario.spec.task.arrival_tolerance)
    done = 0
    for i, (seg, (a, b)) in enumerate(zip(segments, scenario.segments, strict=False)):
        if (seg.start, seg.end) != (a, b) or b not in scenario.waypoints:
            break
        t_end = segments[i + 1].t1 if i + 1 < len(segments) else s.t[-1]
        window = (s.t >= seg.t0 - _SEG_TOL) & (s.t <= t_end + _SEG_TOL) & s.valid
        dist = np.linalg.norm(s.task_position[window] - scenario.waypoints[b].translation, axis=1)
        # (1e-9 relative: the controller's test of the same number may round the other way)
        if dist.size == 0 or dist.min() > tol * (1 + 1e-9):
            break
        done += 1
    return done


def _in_segment(t: FloatArray, seg: Segment, last: bool) -> NDArray[np.bool_]:
    """Samples with ``t`` in ``[t0, t1)`` (``[t0, t1]`` for the last segment)."""
    lo = t >= seg.t0 - _SEG_TOL
    hi = (t <= seg.t1 + _SEG_TOL) if last else (t < seg.t1 - _SEG_TOL)
    return lo & hi


def _max_where(values: FloatArray, mask: NDArray[np.bool_]) -> float | None:
    """Largest ``values[mask]`` as a plain float, None if the mask is empty."""
    return _f(values[mask].max()) if mask.any() else None


def _claimed_vs_checked(
    artifact: Plan | Log, s: CheckSeries, robot: RobotModel, armature: FloatArray | None
) -> Any:
    """Disagreement between what the artifact claims and what the checker computed."""
    if isinstance(artifact, Plan):
        idx = _column_order(artifact.joint_names, robot, "Plan")
        model = robot.model
        data = model.createData()
        q, qd, qdd = artifact.q[:, idx], artifact.qd[:, idx], artifact.qdd[:, idx]
        tau = np.array([pin.rnea(model, data, *row) for row in zip(q, qd, qdd, strict=True)])
        if armature is not None:
            tau = tau + qdd * armature[None, :]
        diff = np.abs(tau - artifact.tau[:, idx])
        return {"plan_tau_max_abs_diff_at_knots": _f(diff.max()) if diff.size else 0.0}
    if s.t.shape[0] != artifact.t.shape[0]:
        return {"note": "log was resampled; controller beliefs not compared"}
    out: dict[str, Any] = {}
    for ps in s.pois:
        belief = artifact.poi.get(ps.name)
        if belief is None:
            continue
        m_b = np.asarray(belief["m_u"], dtype=float)
        vs_b = np.asarray(belief["v_safe"], dtype=float)
        v_b = np.asarray(belief["v"], dtype=float)
        both_m = ps.moving & np.isfinite(m_b)
        both_v = ps.moving & np.isfinite(vs_b) & np.isfinite(ps.v_safe)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio_b = np.where(np.isinf(vs_b), 0.0, np.linalg.norm(v_b, axis=1) / vs_b)
        missed = ps.unsafe & ~(np.nan_to_num(ratio_b, nan=0.0) > 1.0 + UNSAFE_TOL)
        v_diff = np.linalg.norm(v_b - ps.v, axis=1)
        with np.errstate(invalid="ignore"):  # inf - inf where both say "no face exposed"
            m_diff, vs_diff = np.abs(m_b - ps.m_u), np.abs(vs_b - ps.v_safe)
        out[ps.name] = {
            "max_abs_m_u_diff_kg": _max_where(m_diff, both_m),
            "max_abs_v_safe_diff_m_s": _max_where(vs_diff, both_v),
            "max_v_diff_m_s": _max_where(v_diff, np.isfinite(v_diff)),
            "unsafe_samples_controller_believed_safe": int(missed.sum()),
        }
    return out


def metrics_from_series(scenario: Scenario, artifact: Plan | Log, s: CheckSeries) -> Metrics:
    """Summarise precomputed series (see :func:`evaluate` for the keys).

    Args:
        scenario: The scenario the series were computed for.
        artifact: The artifact the series were computed from (segments, claims).
        s: Output of :func:`series`.

    Returns:
        The checker's :class:`~safemotion.metric_types.Metrics`.
    """
    robot: RobotModel = scenario.robot
    notes = list(s.notes)
    t, w = s.t, s.weights
    segments = sorted(artifact.segments, key=lambda seg: seg.t0)

    max_ratio_series = s.max_ratio
    mr, mr_k = _max_ratio(max_ratio_series)
    pois: dict[str, PoiMetrics] = {}
    for ps in s.pois:
        mean, mn, mx = _stats(ps.m_u)
        pr, _ = _max_ratio(ps.ratio)
        speeds = ps.speed[s.valid]
        pois[ps.name] = PoiMetrics(
            frame=ps.frame,
            max_speed_m_s=float(speeds.max()) if speeds.size else 0.0,
            max_speed_ratio=_f(pr),
            unsafe_samples=int(ps.unsafe.sum()),
            moving_samples=int(ps.moving.sum()),
            exposed_samples=int(ps.exposed.sum()),
            mean_reflected_mass_kg=mean,
            min_reflected_mass_kg=mn,
            max_reflected_mass_kg=mx,
        )

    lim = robot.limits
    names = s.joint_names
    seg_out = []
    for seg in segments:
        last = seg.t1 >= max(x.t1 for x in segments)
        sel = _in_segment(t, seg, last)
        seg_ratio, _ = _max_ratio(max_ratio_series[sel])
        seg_out.append(
            SegmentMetrics(
                name=seg.name,
                start=seg.start,
                end=seg.end,
                t0_s=float(seg.t0),
                t1_s=float(seg.t1),
                duration_s=float(seg.duration),
                samples=int(sel.sum()),
                unsafe_samples=int((s.unsafe & sel).sum()),
                max_speed_ratio=_f(seg_ratio),
                mean_reflected_mass_kg={ps.name: _stats(ps.m_u[sel])[0] for ps in s.pois},
                # which limits are active where: largest value / limit over the segment
                utilisation={
                    "safety": _f(seg_ratio),
                    "velocity": _utilisation(s.qd, lim.v_max, sel, names),
                    "acceleration": _utilisation(s.qdd, lim.a_max, sel, names),
                    "torque": _utilisation(s.tau, lim.tau_max, sel, names),
                },
            )
        )

    classification = {
        name: {
            "samples": int((s.classification == c).sum()),
            "time_s": float(w[s.classification == c].sum()),
        }
        for c, name in enumerate(CLASSES)
    }

    position = _limit_block(s.q, lim.q_min, lim.q_max, names, t)
    velocity = _limit_block(s.qd, -lim.v_max, lim.v_max, names, t)
    assert position is not None and velocity is not None  # every artifact has q and q̇
    limits = LimitViolations(
        position=position,
        velocity=velocity,
        acceleration=_limit_block(s.qdd, -lim.a_max, lim.a_max, names, t),
        torque=_limit_block(s.tau, -lim.tau_max, lim.tau_max, names, t),
    )
    total = limits.total

    wp = _waypoint_errors(scenario, artifact, segments, notes)
    pos_err = [e["position_error_m"] for e in wp if e["position_error_m"] is not None]
    rot_err = [e["rotation_error_rad"] for e in wp if e["rotation_error_rad"] is not None]
    completed = _completed_segments(scenario, segments, s)
    finished = completed == len(scenario.segments)
    cycle: float | None = None
    if finished:
        cycle = segments[completed - 1].t1 - segments[0].t0 if completed else 0.0
    else:
        notes.append(
            f"not finished: {completed} of {len(scenario.segments)} segments completed (a "
            f"segment ends within task.arrival_tolerance = "
            f"{scenario.spec.task.arrival_tolerance:g} m of its waypoint): no cycle time"
        )

    trocar = scenario.trocar
    rcm_max = rcm_force = None
    if trocar is not None and s.rcm_lateral_error is not None:
        finite = s.rcm_lateral_error[np.isfinite(s.rcm_lateral_error)]
        rcm_max = float(finite.max()) if finite.size else None
        if rcm_max is not None:
            rcm_force = float(trocar.lateral_stiffness) * rcm_max

    if mr == math.inf:
        notes.append("a POI moved while its safe speed was 0: max_speed_ratio is infinite (null)")
    if isinstance(artifact, Log):
        stops = [e for e in artifact.events if e.get("kind") == "hard stop"]
        if stops:
            notes.append(
                f"the simulated robot reached a hard stop {len(stops)} times (first: "
                f"{stops[0]['message']} at t = {float(stops[0]['time']):.3f} s)"
            )

    unsafe_samples = int(s.unsafe.sum())
    if not s.consistency.consistent:
        verdict = "inconsistent"
    elif unsafe_samples:
        verdict = "unsafe"
    elif total:
        verdict = "limit violations"
    elif not finished:
        verdict = "not finished"
    else:
        verdict = "safe"
    return Metrics(
        scenario=scenario.name,
        artifact=s.artifact,
        verdict=verdict,
        consistency=s.consistency,
        judged_robot=s.judged_robot,
        finished=finished,
        completed_segments=completed,
        expected_segments=len(scenario.segments),
        samples=s.n_samples,
        dt_s=float(s.dt),
        duration_s=float(t[-1] - t[0]),
        cycle_time_s=None if cycle is None else float(cycle),
        unsafe_samples=unsafe_samples,
        unsafe_time_s=float(w[s.unsafe].sum()),
        unsafe_tolerance=UNSAFE_TOL,
        max_speed_ratio=_f(mr),
        max_speed_ratio_time_s=float(t[mr_k]),
        segments=tuple(seg_out),
        classification=classification,
        pois=pois,
        limit_violations=limits,
        waypoint_errors=wp,
        max_waypoint_position_error_m=max(pos_err) if pos_err else None,
        max_waypoint_rotation_error_rad=max(rot_err) if rot_err else None,
        rcm_max_lateral_error_m=rcm_max,
        rcm_max_force_n=rcm_force,
        claimed_vs_checked=_claimed_vs_checked(
            artifact, s, robot, robot.armature if scenario.with_armature else None
        ),
        notes=notes,
    )


def evaluate(scenario: Scenario, artifact: Plan | Log, dt: float = 1e-3) -> Metrics:
    """Judge a Plan or Log on a dense grid from the robot model only.

    Args:
        scenario: Scenario (duck-typed: ``name``, ``robot``, ``pois``, ``task_frame``,
            ``waypoints`` (name -> ``pin.SE3``), ``nominal_speed`` [m/s], ``with_armature``,
            ``trocar`` (None or ``position`` (3,) [m], ``shaft_frame``, ``shaft_axis`` (3,),
            ``lateral_stiffness`` [N/m])).
        artifact: The Plan or Log.
        dt: Grid step [s].

    Returns:
        The :class:`~safemotion.metric_types.Metrics`; its ``to_json()`` (plain floats, ints,
        strings, lists, None) holds ``cycle_time_s``,
        ``segments``, ``unsafe_samples``, ``unsafe_time_s``, ``max_speed_ratio``,
        ``max_speed_ratio_time_s``, ``samples``, ``dt_s``, ``classification``, ``pois``,
        ``mean_reflected_mass_kg``, ``limit_violations``, ``limit_violations_total``,
        ``waypoint_errors``, ``max_waypoint_position_error_m``,
        ``max_waypoint_rotation_error_rad``, ``rcm_max_lateral_error_m``, ``rcm_max_force_n``,
        ``tracking``, ``artifact``, ``notes`` and more (module docstring). Infinite or NaN
        numbers are given as None.
    """
    return metrics_from_series(scenario, artifact, series(scenario, artifact, dt))
