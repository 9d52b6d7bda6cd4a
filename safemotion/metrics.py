"""The independent checker: judge a Plan or a Log on a dense time grid from the robot model.

Nothing the optimiser or the controller *claimed* enters the verdict. A Plan's ``tau`` is
recomputed by inverse dynamics; a Log's ``poi`` series (the controller's own ``v``, ``m_u``,
``v_safe``) are only compared with the checker's values and reported under
``claimed_vs_checked``. Every quantity is recomputed from the scenario's robot model, POIs and
safety curves (the one definition of safety of :mod:`safemotion.safety` and
:mod:`safemotion.reflected_mass`).

What is judged: the motion the positions describe
-------------------------------------------------
What a file says about itself (stored derivatives, its segment table, its simulation
options) is only compared with what its positions show, never believed.

* **Velocities, accelerations, speeds, torques from the positions.** A
  piecewise-constant-acceleration Plan (the planners' own) is its piecewise-quadratic curve,
  sampled exactly (``plan.sample``), once its pieces are found to join at every knot in
  position and velocity (:func:`consistency`, ``"knots"``). Any other artifact (a Log, a CSV,
  a ``linear`` Plan) is judged at its rows, with q̇ and q̈ from the positions: at each row the
  derivatives of the parabola through it and its two neighbours
  (:func:`derivatives_from_positions`; exact for a piecewise-quadratic motion away from its
  switching instants, never above the motion's own largest |q̇|, |q̈| nearby). Stored q̇ and
  q̈ are compared with these (:func:`consistency`, ``"rows"``; tolerances relative to the
  motion with absolute floors, :mod:`safemotion.metric_types`). Stored derivatives that
  disagree make the verdict ``inconsistent`` (the numbers are then those of the positions
  alone); stored velocities that agree are not trusted either: each POI is judged, per
  row, on the worse of the stored and the reconstructed velocity.
* **Resolution.** Rows whose positions differ may lie at most the checker's step ``dt``
  (1 ms) apart (steps of rest are exempt): farther apart, what happens between them is not
  in the file, and :func:`series` refuses them (:class:`ArtifactError`) unless an
  interpolation is named (``interpolation="cubic"``: a not-a-knot cubic spline through the
  rows on the ``dt`` grid); the verdict then says so (``safe (rows 10 ms apart, cubic
  assumed)``) and :class:`~safemotion.metric_types.Resolution` reports the spacing.
* **Bounded work.** An artifact that needs more than ``max_samples``
  (:data:`MAX_SAMPLES`) samples on the checker's grid is refused before anything is
  allocated.
* **The robot that was simulated.** A Log is judged on the scenario's robot carrying the
  heavier of its recorded and the scenario's simulation payload (:func:`judged_robot`); a
  Log whose recorded simulation options differ from the scenario's has the fields named in
  its verdict (:func:`simulation_mismatch`; ``safemotion evaluate`` refuses it without
  ``--force``). A Plan is judged on the scenario's robot (with ``task.payload_kg``).
* **Times from arrivals.** Segments, cycle time and dwell come from the checker's own
  detection of when the task frame reaches and leaves each waypoint, in position *and*
  orientation (:func:`arrivals`); the artifact's segment table is only compared with them
  (``recorded_segments``, a note when it differs).

Time grid of a Plan
-------------------
``plan.sample(t)`` on the uniform grid ``t[0] + k dt`` that includes ``t[-1]``, plus every
knot, plus the closed-form extrema of the positions inside each knot interval
(:func:`plan_grid`); then, around every sample where a speed ratio or a ``|τ|/τ_max``
exceeds ``1 - NEAR_LIMIT``, a grid refined to ``dt / REFINE``. Positions, velocities and
accelerations are checked exactly (their extrema are at knots or at the closed-form
points); the safety ratio and the torque, nonlinear in the state, are resolved to ``dt``
away from their limits and to ``dt / REFINE`` (0.1 ms) within 1 % of them: an excursion
over a limit shorter than that, that starts from below 99 % of the limit at both
neighbouring samples, can still be missed.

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
Position, velocity (the worse of stored and reconstructed where the stored one is vouched
for), acceleration (Plans and CSVs; a Log's torque is what it commanded, so its
accelerations are not checked) and torque are checked against ``scenario.robot.limits``.
A value violates its limit when it exceeds it by more than ``LIMIT_RTOL * max(|limit|, 1)``
(joint units). Torque: a Plan's is recomputed, ``τ = RNEA(q, q̇, q̈)`` (+ armature ``q̈``
with ``scenario.with_armature``); a Log's is the commanded torque it recorded (what the
robot was asked to apply).

Joint columns are matched to the robot by name, never by index.

Finished or not
---------------
Finished means the task: every waypoint of the scenario's sequence reached in order, the
task frame within ``task.arrival_tolerance`` of its position *and* within
``task.arrival_rotation_tolerance`` of its orientation (:func:`arrivals`; the rotation error
of each waypoint is in ``waypoint_errors``, with when it was reached and left, ``time_s``,
``leave_s``, and the dwell between, ``dwell_s``). A run that is not finished has no cycle time
(``null``) and ``unfinished_reason`` says which waypoint was missed and by how much. The
cycle time runs from leaving the first waypoint to reaching the last; each segment from
leaving a waypoint to reaching the next, at the closest approaches (:func:`arrivals`).

Closure: for a scenario whose sequence is a cycle (``Scenario.is_cycle``) a Plan should end
in its first configuration and velocity (``closure``, within :data:`CLOSURE_TOL_Q` and
:data:`CLOSURE_TOL_V`). It is reported (``closure.closes``, a note when it does not), not
counted against ``finished``: plans made before ``task.periodic`` reach every waypoint and
are judged on that; running such a plan again needs a return move its cycle time leaves out.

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

from safemotion.artifacts import Log, Plan, Segment, uniform_grid
from safemotion.exceptions import ArtifactError, SafemotionError, unknown_choice
from safemotion.metric_types import (
    CONSISTENCY_ATOL_A,
    CONSISTENCY_ATOL_V,
    CONSISTENCY_RTOL,
    CONSISTENCY_RTOL_A,
    KNOT_ATOL_Q,
    KNOT_ATOL_V,
    KNOT_RTOL,
    Consistency,
    LimitBlock,
    LimitViolations,
    Metrics,
    PoiMetrics,
    Resolution,
    SegmentMetrics,
)
from safemotion.model import LWA, RobotModel
from safemotion.reflected_mass import ReflectedMass
from safemotion.scenario import Scenario

__all__ = [
    "ARRIVAL_ROTATION_TOL",
    "ASSUMABLE_INTERPOLATIONS",
    "CLASSES",
    "CLOSURE_TOL_Q",
    "CLOSURE_TOL_V",
    "MAX_SAMPLES",
    "ROW_STEP_RTOL",
    "IDLE_SPEED",
    "LIMIT_RTOL",
    "MOVING_SPEED",
    "UNSAFE_TOL",
    "CheckSeries",
    "Consistency",
    "Metrics",
    "PoiSeries",
    "Resolution",
    "arrivals",
    "consistency",
    "derivatives_from_positions",
    "evaluate",
    "metrics_from_series",
    "series",
    "simulation_mismatch",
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
#: Sample classes; :attr:`CheckSeries.classification` holds indices into this tuple.
CLASSES: tuple[str, ...] = ("idle", "nominal", "slowed", "unsafe")
_IDLE, _NOMINAL, _SLOWED, _UNSAFE = range(4)
#: A Plan's grid is refined where a speed ratio or |τ|/τ_max exceeds ``1 - NEAR_LIMIT`` [-].
NEAR_LIMIT: float = 0.01
#: The refined grid has this many steps per step of the uniform grid.
REFINE: int = 10
_SEG_TOL = 1e-9  # [s] tolerance of segment boundaries on the grid
_PCA = "piecewise_constant_acceleration"
#: Rows may be up to the checker's step times ``1 + ROW_STEP_RTOL`` apart [-] (rounding).
ROW_STEP_RTOL: float = 1e-6
#: A step whose rows differ by at most this times ``max(1, |q|)`` in every joint is a rest [-].
REST_TOL: float = 1e-12
#: Interpolations a user may name for rows farther apart than the checker's step.
ASSUMABLE_INTERPOLATIONS: tuple[str, ...] = ("cubic",)
#: The checker refuses an artifact that needs more samples than this (duration / step
#: plus rows): about 33 min at 1 ms, ~1.5 GB and a few minutes of CPU.
MAX_SAMPLES: int = 2_000_000
#: A cycle closes when its last configuration is within this of its first [rad | m] ...
CLOSURE_TOL_Q: float = 1e-6
#: ... and its last velocity within this of its first [rad/s | m/s].
CLOSURE_TOL_V: float = 1e-6
#: Orientation tolerance of an arrival [rad] when the scenario states none
#: (``task.arrival_rotation_tolerance``).
ARRIVAL_ROTATION_TOL: float = 0.05
#: A waypoint is reached at the first sample within this distance [m] of the closest
#: approach inside its arrival window (and left at the last such sample).
CLOSEST_APPROACH_TOL: float = 1e-12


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
        consistency: Whether the artifact's stored derivatives agree with its positions.
        judged_robot: Name of the model it was judged on (``+payload`` for a simulated one).
        task_rotation: Task-frame orientation in world, shape (T, 3, 3).
        resolution: How finely the artifact describes its motion.
        simulation_mismatch: A Log's recorded simulation options that differ from the
            scenario's (:func:`simulation_mismatch`).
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
    task_rotation: FloatArray | None = None
    resolution: Resolution | None = None
    simulation_mismatch: list[str] = dataclasses.field(default_factory=list)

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


def _payload(meta_sim: Any) -> tuple[float, str | None] | None:
    """``(payload_kg, payload_frame)`` recorded in a Log's ``sim_options``, None if none."""
    if isinstance(meta_sim, dict) and "payload_kg" in meta_sim:
        frame = meta_sim.get("payload_frame")
        return float(meta_sim["payload_kg"]), None if frame is None else str(frame)
    return None


#: The recorded simulation options a Log is compared with, and the scenario's field of each.
SIMULATION_FIELDS: tuple[str, ...] = ("payload_kg", "friction", "armature", "dt")


def simulation_mismatch(scenario: Scenario, artifact: Plan | Log) -> list[str]:
    """The recorded simulation options of a Log (``meta["sim_options"]``: ``payload_kg``,
    ``friction``, ``armature``, ``dt``) that differ from the scenario's ``simulation`` block,
    one line each (``"payload_kg: recorded 0, scenario 2"``); empty for a Plan or a Log that
    records none."""
    if not isinstance(artifact, Log):
        return []
    sim = artifact.meta.get("sim_options")
    if not isinstance(sim, dict):
        return []
    spec = scenario.spec.simulation
    out = []
    for name in SIMULATION_FIELDS:
        if name not in sim:
            continue
        rec, want = sim[name], getattr(spec, name)
        if isinstance(want, bool):
            differs = bool(rec) != want
        else:
            try:
                differs = not math.isclose(float(rec), float(want), rel_tol=1e-9, abs_tol=1e-12)
            except (TypeError, ValueError):
                differs = True
        if differs:
            out.append(f"{name}: recorded {rec!r}, scenario {want!r}")
    return out


def judged_robot(scenario: Scenario, artifact: Plan | Log, notes: list[str]) -> RobotModel:
    """The robot an artifact is judged on: for a Log, the robot that was simulated.

    A payload changes the reflected mass, so a Log is judged on the scenario's robot without
    the task's payload (``Scenario.bare_robot``) carrying the *heavier* of the payload its
    simulation recorded (``meta["sim_options"]``: ``payload_kg`` at ``payload_frame``) and
    the scenario's ``simulation.payload_kg`` (at the task frame): a record cannot make the
    robot lighter than the scenario says it was simulated; a Log that records none is judged
    with the scenario's. Where the two differ the verdict says so
    (:func:`simulation_mismatch`; ``safemotion evaluate`` refuses such a Log without
    ``--force``). A Plan is judged on the scenario's robot, the planner's model (which
    carries ``task.payload_kg``, the heaviest load, so a safe Plan is safe for any lighter
    one). The rotor inertia a simulation adds (``armature``) is on the motor side and does
    not enter the link-side reflected mass (paper 1, footnote 1).
    """
    if not isinstance(artifact, Log):
        return scenario.robot
    robot = scenario.bare_robot
    scen_mass = float(scenario.spec.simulation.payload_kg)
    mass, frame = scen_mass, scenario.task_frame
    rec = _payload(artifact.meta.get("sim_options"))
    if rec is not None:
        rec_mass, rec_frame = rec
        if rec_mass > scen_mass:
            mass, frame = rec_mass, rec_frame or scenario.task_frame
        if rec_mass != scen_mass:
            notes.append(
                f"the log records a {rec_mass:g} kg payload, the scenario says {scen_mass:g} kg:"
                f" judged with the heavier, {mass:g} kg"
            )
    if mass > 0:
        notes.append(f"judged on the simulated robot: {mass:g} kg payload at {frame!r}")
        return robot.with_payload(frame, mass)
    return robot


# --------------------------------------------------------------------------------------
# The motion from the positions
# --------------------------------------------------------------------------------------


def derivatives_from_positions(t: FloatArray, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """q̇ and q̈ (T, n) at the rows ``(t, q)`` from the positions alone: at each row the
    first and second derivative of the parabola through it and its two neighbours (the
    first and the last row: of the parabola through the first and the last three).

    With ``h0``, ``h1`` the steps before and after row k and ``s0``, ``s1`` the mean
    velocities over them, ``q̇_k = (h1 s0 + h0 s1) / (h0 + h1)`` and
    ``q̈_k = 2 (s1 - s0) / (h0 + h1)``: convex combinations of the trajectory's own
    velocities (accelerations) over the two steps, so for any C¹ motion through the rows
    they never exceed its largest |q̇| (|q̈|) there, and they are exact for a
    piecewise-quadratic motion away from its switching instants. Two rows: the mean
    velocity and zero acceleration.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    T = t.shape[0]
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    if T < 2:
        return qd, qdd
    h = np.diff(t)[:, None]
    s = np.diff(q, axis=0) / h
    if T == 2:
        qd[:] = s[0]
        return qd, qdd
    h0, h1, s0, s1 = h[:-1], h[1:], s[:-1], s[1:]
    qd[1:-1] = (h1 * s0 + h0 * s1) / (h0 + h1)
    qdd[1:-1] = 2.0 * (s1 - s0) / (h0 + h1)
    qdd[0], qdd[-1] = qdd[1], qdd[-2]
    qd[0] = qd[1] - qdd[1] * h[0]
    qd[-1] = qd[-2] + qdd[-2] * h[-1]
    return qd, qdd


def _local_max(a: FloatArray) -> FloatArray:
    """Elementwise max over each row and its two neighbours (T, n)."""
    out = a.copy()
    out[1:] = np.maximum(out[1:], a[:-1])
    out[:-1] = np.maximum(out[:-1], a[1:])
    return out


def _row_steps(t: FloatArray) -> FloatArray:
    """The larger of the two steps next to each row (T, 1) [s]."""
    h = np.diff(t)
    if h.size == 0:
        return np.zeros((t.shape[0], 1))
    left = np.concatenate([[h[0]], h])
    right = np.concatenate([h, [h[-1]]])
    return np.maximum(left, right)[:, None]


def consistency(artifact: Plan | Log, robot: RobotModel) -> Consistency:
    """Do ``artifact``'s stored derivatives agree with the motion its positions describe
    (:class:`~safemotion.metric_types.Consistency`)? Joints matched by name."""
    idx = _column_order(artifact.joint_names, robot, type(artifact).__name__)
    t = np.asarray(artifact.t, dtype=float)
    q, qd = artifact.q[:, idx], artifact.qd[:, idx]
    names = robot.joint_names
    if t.shape[0] < 2:
        return Consistency(True, 0.0, None, None, None)
    with np.errstate(invalid="ignore", over="ignore"):
        if isinstance(artifact, Plan) and artifact.interpolation == _PCA:
            qdd = artifact.qdd[:, idx]
            h = np.diff(t)[:, None]
            q_end = q[:-1] + qd[:-1] * h + 0.5 * qdd[:-1] * h**2
            v_end = qd[:-1] + qdd[:-1] * h
            tol_q = KNOT_RTOL * np.abs(np.diff(q, axis=0)) + KNOT_ATOL_Q
            tol_v = KNOT_RTOL * np.maximum(np.abs(qd[:-1]), np.abs(qd[1:])) + KNOT_ATOL_V
            ex = np.maximum(np.abs(q[1:] - q_end) / tol_q, np.abs(qd[1:] - v_end) / tol_v)
            ex = np.nan_to_num(ex, nan=0.0, posinf=0.0)
            k, j = np.unravel_index(int(np.argmax(ex)), ex.shape)
            top = float(ex.max())
            return Consistency(top <= 1.0, top, None, names[int(j)], float(t[k + 1]), "knots")
        qd_r, qdd_r = derivatives_from_positions(t, q)
        hloc = _row_steps(t)
        a_loc = _local_max(np.abs(qdd_r))
        tol_v = CONSISTENCY_RTOL * _local_max(np.abs(qd_r)) + hloc * a_loc + CONSISTENCY_ATOL_V
        ev = np.nan_to_num(np.abs(qd - qd_r) / tol_v, nan=0.0, posinf=0.0)
        ea = None
        if isinstance(artifact, Plan):
            qdd = artifact.qdd[:, idx]
            # the stored q̈ against the stored q̇ (which the positions vouch for): the mean
            # acceleration of each step lies between the step's two stored accelerations
            mean_a = np.diff(qd, axis=0) / np.diff(t)[:, None]
            a0, a1 = qdd[:-1], qdd[1:]
            outside = np.maximum(
                np.maximum(np.minimum(a0, a1) - mean_a, mean_a - np.maximum(a0, a1)), 0.0
            )
            scale = np.maximum(np.maximum(np.abs(a0), np.abs(a1)), np.abs(mean_a))
            tol_a = CONSISTENCY_RTOL_A * scale + CONSISTENCY_ATOL_A
            ea = np.nan_to_num(outside / tol_a, nan=0.0, posinf=0.0)
    worst = ev if ea is None or ev.max() >= ea.max() else ea
    k, j = np.unravel_index(int(np.argmax(worst)), worst.shape)
    v_ex = float(ev.max())  # (ea has one entry per step, ev one per row: k is a row either way)
    a_ex = None if ea is None else float(ea.max())
    ok = v_ex <= 1.0 and (a_ex is None or a_ex <= 1.0)
    return Consistency(ok, v_ex, a_ex, names[int(j)], float(t[k]))


def _rest_steps(q: FloatArray) -> NDArray[np.bool_]:
    """Steps (T-1,) whose two rows hold the same positions (every joint within
    :data:`REST_TOL` times ``max(1, |q|)``): a rest, exact under any interpolation."""
    dq = np.abs(np.diff(q, axis=0))
    scale = np.maximum(1.0, np.abs(q[:-1]))
    with np.errstate(invalid="ignore"):
        return np.all(dq <= REST_TOL * scale, axis=1)


def resolution(artifact: Plan | Log, dt: float, interpolation: str | None = None) -> Resolution:
    """How finely ``artifact`` describes its motion (:class:`Resolution`); raises
    :class:`ArtifactError` when rows whose positions differ lie farther apart than the
    checker's step ``dt`` and no ``interpolation`` is named."""
    t = np.asarray(artifact.t, dtype=float)
    rows = int(t.shape[0])
    if rows < 2:
        return Resolution(rows, 0.0, 0, "rows", False, dt)
    rest = _rest_steps(np.asarray(artifact.q, dtype=float))
    h = np.diff(t)
    moving = h[~rest]
    spacing = float(moving.max()) if moving.size else 0.0
    if isinstance(artifact, Plan) and artifact.interpolation == _PCA:
        return Resolution(rows, float(h.max()), int(rest.sum()), _PCA, False, dt)
    if spacing <= dt * (1.0 + ROW_STEP_RTOL):
        return Resolution(rows, spacing, int(rest.sum()), "rows", False, dt)
    if interpolation is None:
        k = int(np.flatnonzero(~rest)[int(np.argmax(moving))])
        raise ArtifactError(
            f"rows up to {spacing * 1e3:.4g} ms apart (t = {t[k]:.6g} s to {t[k + 1]:.6g} s), "
            f"above the checker's step of {dt * 1e3:g} ms: what happens between them is not "
            f"in the file. Sample the trajectory at {dt * 1e3:g} ms or finer, or name the "
            "interpolation to judge between the rows (safemotion evaluate --interpolation "
            "cubic; metrics.evaluate(..., interpolation='cubic')): the verdict then says it "
            "was assumed"
        )
    return Resolution(rows, spacing, int(rest.sum()), interpolation, True, dt)


def plan_grid(plan: Plan, dt: float) -> FloatArray:
    """The times a piecewise-constant-acceleration Plan is checked at: the uniform grid,
    every knot, and the closed-form position extrema ``t_k - q̇_k / q̈_k`` inside each knot
    interval (velocities are piecewise linear and accelerations piecewise constant, so
    their extrema are at knots)."""
    t = np.asarray(plan.t, dtype=float)
    parts = [uniform_grid(float(t[0]), float(t[-1]), dt), t]
    if plan.interpolation == _PCA and t.shape[0] > 1:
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


def _check_budget(artifact: Plan | Log, dt: float, res: Resolution, max_samples: int) -> None:
    """Refuse, before any allocation, an artifact that needs more than ``max_samples``
    samples on the checker's grid (its duration over ``dt``, plus its rows)."""
    t = artifact.t
    span = float(t[-1] - t[0])
    dense = res.interpolation in (_PCA, *ASSUMABLE_INTERPOLATIONS)
    need = float(t.shape[0]) + (span / dt if dense else 0.0)
    if need > max_samples:
        raise ArtifactError(
            f"judging this trajectory needs about {need:.3g} samples ({span:.6g} s at "
            f"{dt * 1e3:g} ms, {t.shape[0]} rows), more than the checker's limit of "
            f"{max_samples} samples (safemotion evaluate --max-samples N; "
            "metrics.evaluate(..., max_samples=N) to raise it)"
        )


# --------------------------------------------------------------------------------------
# The per-sample loop
# --------------------------------------------------------------------------------------


def series(
    scenario: Scenario,
    artifact: Plan | Log,
    dt: float = 1e-3,
    *,
    interpolation: str | None = None,
    max_samples: int = MAX_SAMPLES,
) -> CheckSeries:
    """Recompute every checked quantity of ``artifact`` from its positions.

    The motion is the one the positions describe (module docstring, "The motion"): a
    piecewise-constant-acceleration Plan's curve on the uniform grid, at every knot and at
    the closed-form extrema of its positions, then again on a grid refined to
    ``dt / REFINE`` around every sample where a POI's speed ratio or a joint's torque is
    within :data:`NEAR_LIMIT` of its limit; any other artifact (a Log, a CSV, a ``linear``
    Plan) at its rows, with q̇ and q̈ from the positions
    (:func:`derivatives_from_positions`), or, for rows farther apart than ``dt``, on the
    uniform grid of the ``interpolation`` named. Stored derivatives are only compared with
    these (:func:`consistency`). A Log is judged on the robot that was simulated
    (:func:`judged_robot`).

    Args:
        scenario: The scenario the artifact was made for.
        artifact: The Plan or Log to judge.
        dt: The checker's step [s].
        interpolation: ``"cubic"`` to judge rows farther apart than ``dt`` on a not-a-knot
            cubic spline through them (the verdict says it was assumed); None refuses them.
        max_samples: Refuse an artifact that needs more samples than this.

    Returns:
        The per-sample series.

    Raises:
        ArtifactError: The artifact's joints do not match the robot's by name, its rows lie
            farther apart than ``dt`` (no ``interpolation``), or it needs more than
            ``max_samples`` samples.
        ModelError: A POI, task or shaft frame is not a frame of the robot.
        SafemotionError: ``dt``, ``interpolation`` or ``max_samples`` is invalid.
    """
    dt = _check_dt(dt)
    if interpolation is not None and interpolation not in ASSUMABLE_INTERPOLATIONS:
        raise SafemotionError(
            "metrics: " + unknown_choice("interpolation", interpolation, ASSUMABLE_INTERPOLATIONS)
        )
    if isinstance(max_samples, bool) or not isinstance(max_samples, int) or max_samples < 2:
        raise SafemotionError(f"metrics: max_samples must be an int >= 2, got {max_samples!r}")
    if not isinstance(artifact, (Plan, Log)):
        raise ArtifactError(f"metrics: expected a Plan or a Log, got {type(artifact).__name__}")
    res = resolution(artifact, dt, interpolation)
    _check_budget(artifact, dt, res, max_samples)
    notes: list[str] = []
    robot = judged_robot(scenario, artifact, notes)
    mismatch = simulation_mismatch(scenario, artifact)
    check = consistency(artifact, scenario.robot)
    if not check.consistent:
        notes.append(
            f"INCONSISTENT: {check.describe()}; judged on the positions (derivatives "
            "reconstructed from them on the grid)"
        )
    if res.assumed:
        notes.append(
            f"rows up to {res.max_row_spacing_s * 1e3:.4g} ms apart: judged on a "
            f"{res.interpolation} spline through them on the {dt * 1e3:g} ms grid (assumed)"
        )
    kind = "plan" if isinstance(artifact, Plan) else "log"
    idx = _column_order(artifact.joint_names, robot, type(artifact).__name__)
    extra: dict[str, Any] = {"resolution": res, "simulation_mismatch": mismatch}
    if res.interpolation == _PCA:
        assert isinstance(artifact, Plan)

        def on(grid: FloatArray) -> CheckSeries:
            q, qd, qdd = (a[:, idx] for a in artifact.sample(grid))
            if not check.consistent:  # pieces that do not join: judge the positions only
                qd, qdd = derivatives_from_positions(grid, q)
            return _series_on(
                scenario, robot, kind, grid, q, qd, qdd, None, dt, notes, check, **extra
            )

        grid = plan_grid(artifact, dt)
        s = on(grid)
        fine = _refined_grid(s, robot, dt)
        if fine.shape[0] > grid.shape[0]:
            s = on(fine)
        return s
    t = np.array(artifact.t, dtype=float)
    q = np.array(artifact.q[:, idx], dtype=float)
    tau_log = np.array(artifact.tau[:, idx], dtype=float) if isinstance(artifact, Log) else None
    if res.assumed:
        from scipy.interpolate import CubicSpline

        grid = np.unique(np.concatenate([uniform_grid(float(t[0]), float(t[-1]), dt), t]))
        good = np.all(np.isfinite(q), axis=1)
        spline = CubicSpline(t[good], q[good], axis=0)
        q_g, qd_g, qdd_g = spline(grid), spline(grid, 1), spline(grid, 2)
        if tau_log is not None:
            tau_log = _interp_columns(grid, t, tau_log)
        t, q, qd, qdd = grid, q_g, qd_g, qdd_g
    else:
        qd, qdd = derivatives_from_positions(t, q)
        stored = "qd" not in (artifact.meta.get("reconstructed") or ())
        if check.consistent and stored:  # judged on the worse of stored and reconstructed
            extra["qd_stored"] = np.array(artifact.qd[:, idx], dtype=float)
    return _series_on(
        scenario,
        robot,
        kind,
        t,
        q,
        qd,
        None if tau_log is not None else qdd,
        tau_log,
        dt,
        notes,
        check,
        **extra,
    )


def _poi_fields(
    poi: Any, v: FloatArray, m_u: FloatArray, rot: FloatArray, valid: NDArray[np.bool_]
) -> tuple[Any, ...]:
    """``(v, speed, moving, m_u, v_safe, ratio)`` of one POI from its velocity (T, 3),
    reflected mass (T,) and frame rotation (T, 3, 3) (:class:`PoiSeries`)."""
    T = v.shape[0]
    speed = np.linalg.norm(v, axis=1)
    moving = valid & (speed >= MOVING_SPEED)
    v_safe = np.full(T, np.nan)
    if moving.any():
        v_safe[moving] = poi.safe_speed_series(m_u[moving], rot[moving], v[moving])
    ratio = np.zeros(T)
    exposed = moving & np.isfinite(v_safe)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio[exposed] = speed[exposed] / v_safe[exposed]
    # a safe speed that is NaN (a negative mass, a broken curve) or a reflected mass that
    # is not a positive number cannot be verified: NaN ratio, counted unsafe
    broken = moving & (np.isnan(v_safe) | ~(m_u > 0))
    v_safe[broken] = np.nan
    ratio[broken | ~valid] = np.nan
    return v, speed, moving, m_u.copy(), v_safe, ratio


def _frames_to_check(scenario: Scenario) -> list[str]:
    """The frames each sample evaluates, once each: the POI frames, the task frame, the
    trocar scenario's shaft frame."""
    frames: list[str] = []
    for name in [p.frame for p in scenario.pois] + [scenario.task_frame]:
        if name not in frames:
            frames.append(name)
    trocar = scenario.trocar
    if trocar is not None and trocar.shaft_frame not in frames:
        frames.append(trocar.shaft_frame)
    return frames


def _poi_series(
    poi: Any,
    vel: FloatArray,
    m_u: FloatArray,
    vel2: FloatArray | None,
    m_u2: FloatArray | None,
    rot: FloatArray,
    valid: NDArray[np.bool_],
) -> PoiSeries:
    """One POI's safety over the series: velocity (T, 3) [m/s], reflected mass (T,) [kg] and
    rotation (T, 3, 3) of its frame; with the stored velocities' ``vel2``, ``m_u2``, per
    sample the worse of the two (the larger speed ratio)."""
    fields = _poi_fields(poi, vel, m_u, rot, valid)
    if vel2 is not None and m_u2 is not None:  # the worse of stored and reconstructed
        alt = _poi_fields(poi, vel2, m_u2, rot, valid)
        r0, r1 = fields[-1], alt[-1]
        pick = np.isnan(r1) | (np.nan_to_num(r1, nan=0.0) > np.nan_to_num(r0, nan=0.0))
        fields = tuple(
            np.where(pick[:, None] if a.ndim == 2 else pick, b, a)
            for a, b in zip(fields, alt, strict=True)
        )
    v, speed, moving, mu, v_safe, ratio = fields
    for arr in fields:
        arr.setflags(write=False)
    return PoiSeries(poi.name, poi.frame, v, speed, moving, mu, v_safe, ratio)


def _lateral_error(trocar: Any, pos: FloatArray, rot: FloatArray) -> FloatArray:
    """Distance [m] of the trocar point from the shaft line per sample, shape (T,), from the
    shaft frame's positions (T, 3) [m] and rotations (T, 3, 3)."""
    axis_local = np.asarray(trocar.shaft_axis, dtype=float).reshape(3)
    axis_local = axis_local / np.linalg.norm(axis_local)
    axis_w = np.einsum("tij,j->ti", rot, axis_local)
    d = np.asarray(trocar.position, dtype=float).reshape(1, 3) - pos
    lateral = d - np.sum(d * axis_w, axis=1, keepdims=True) * axis_w
    return np.asarray(np.linalg.norm(lateral, axis=1))


def _series_on(
    scenario: Scenario,
    robot: RobotModel,
    kind: str,
    t: FloatArray,
    q: FloatArray,
    qd: FloatArray,
    qdd: FloatArray | None,
    tau_given: FloatArray | None,
    dt: float,
    notes: list[str],
    check: Consistency,
    resolution: Resolution,
    simulation_mismatch: list[str],
    qd_stored: FloatArray | None = None,
) -> CheckSeries:
    """The per-sample quantities of the motion ``(t, q, q̇, q̈)`` (robot joint order); the
    torque is recomputed (``tau_given`` None) or the one a Log commanded.

    ``qd_stored``: the artifact's own velocities at the same samples (already found
    consistent with ``qd``): each POI is then judged, per sample, on whichever of the two
    gives the larger speed ratio, and each joint's velocity on the larger in magnitude (the
    worse of the two, so a stored q̇ can neither hide nor add a finding below what its
    positions imply).

    Longer than most functions on purpose: one loop over the samples fills every per-frame
    array at once (positions, rotations, velocities, reflected masses, torques); split, the
    parts would hand a dozen arrays to each other.
    """
    notes = list(notes)
    q = np.ascontiguousarray(q, dtype=float)
    qd = np.ascontiguousarray(qd, dtype=float)
    T, n = q.shape
    valid = np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(qd), axis=1)
    qd2 = None
    if qd_stored is not None:
        qd2 = np.ascontiguousarray(qd_stored, dtype=float)
        valid &= np.all(np.isfinite(qd2), axis=1)
    if not valid.all():
        notes.append(
            f"{int((~valid).sum())} samples have non-finite q or qd: they cannot be verified "
            f"and count as unsafe"
        )
    tau_log = tau_given

    pois = list(scenario.pois)
    model = robot.model
    data = model.createData()
    rm = ReflectedMass(robot, with_armature=bool(scenario.with_armature))
    m_model, m_data = rm.model, rm.data
    zero = np.zeros(n)

    frames = _frames_to_check(scenario)
    trocar = scenario.trocar
    fids = [robot.frame_id(f) for f in frames]
    poi_slot = [frames.index(p.frame) for p in pois]
    task_slot = frames.index(scenario.task_frame)
    F = len(frames)

    pos = np.full((F, T, 3), np.nan)
    rot = np.full((F, T, 3, 3), np.nan)
    vel = np.full((F, T, 3), np.nan)
    m_u = np.full((len(pois), T), np.nan)
    vel2 = np.full((F, T, 3), np.nan) if qd2 is not None else None
    m_u2 = np.full((len(pois), T), np.nan) if qd2 is not None else None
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
            if vel2 is not None and qd2 is not None:
                vel2[s, k] = Jv @ qd2[k]
        for vv, mm in ((vel, m_u), (vel2, m_u2)):
            if vv is None or mm is None:
                continue
            for i, s in enumerate(poi_slot):
                v = vv[s, k]
                sp = math.sqrt(float(v @ v))
                if sp >= MOVING_SPEED:
                    f = (v / sp) @ jvs[s]
                    y = pin.aba(m_model, m_data, qk, zero, f)
                    mm[i, k] = 1.0 / float(f @ y)
        if qdd is not None:
            tau[k] = pin.rnea(model, data, qk, qdk, qdd[k])
    if qdd is not None and armature is not None:
        tau = tau + qdd * armature[None, :]

    # Vectorised safety over the series.
    poi_series = [
        _poi_series(
            poi,
            vel[s],
            m_u[i],
            None if vel2 is None else vel2[s],
            None if m_u2 is None else m_u2[i],
            rot[s],
            valid,
        )
        for i, (poi, s) in enumerate(zip(pois, poi_slot, strict=True))
    ]
    unsafe = ~valid.copy()
    slowed = np.zeros(T, dtype=bool)
    nominal = float(scenario.nominal_speed)
    for ps in poi_series:
        unsafe |= ps.unsafe
        slowed |= ps.exposed & (np.nan_to_num(ps.v_safe, nan=math.inf) < nominal)
    task_speed = np.linalg.norm(vel[task_slot], axis=1)
    if vel2 is not None and qd2 is not None:
        task_speed = np.fmax(task_speed, np.linalg.norm(vel2[task_slot], axis=1))
        qd = np.where(np.abs(qd2) > np.abs(qd), qd2, qd)
    idle = valid & (task_speed < IDLE_SPEED)
    cls = np.full(T, _NOMINAL, dtype=np.int64)
    cls[slowed] = _SLOWED
    cls[idle] = _IDLE
    cls[unsafe] = _UNSAFE

    rcm: FloatArray | None = None
    if trocar is not None:
        s = frames.index(trocar.shaft_frame)
        rcm = _lateral_error(trocar, pos[s], rot[s])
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
        task_rotation=rot[task_slot],
        resolution=resolution,
        simulation_mismatch=list(simulation_mismatch),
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


@dataclasses.dataclass(frozen=True)
class Visit:
    """The checker's detection of one waypoint of the sequence (sample indices into the
    series): ``arrive`` and ``leave`` (:func:`arrivals`), and the position [m] and rotation
    [rad] errors at the visit's closest approach."""

    waypoint: str
    arrive: int
    leave: int
    position_error_m: float
    rotation_error_rad: float


def _rotation_angles(R: FloatArray, target: FloatArray) -> FloatArray:
    """Angle [rad] of ``targetᵀ R`` for each R (T, 3, 3); NaN rows stay NaN."""
    c = (np.einsum("ij,tij->t", target, R) - 1.0) / 2.0
    with np.errstate(invalid="ignore"):
        return np.arccos(np.clip(c, -1.0, 1.0))


def arrival_rotation_tolerance(scenario: Scenario) -> float:
    """The orientation tolerance of an arrival [rad]: ``task.arrival_rotation_tolerance``,
    :data:`ARRIVAL_ROTATION_TOL` where the scenario states none."""
    return float(getattr(scenario.spec.task, "arrival_rotation_tolerance", ARRIVAL_ROTATION_TOL))


def arrivals(scenario: Scenario, s: CheckSeries) -> tuple[list[Visit], dict[str, Any] | None]:
    """When the motion reaches and leaves each waypoint of the scenario's sequence, in
    order: a waypoint is *within reach* at a sample where the task frame is within
    ``task.arrival_tolerance`` of its position and within :func:`arrival_rotation_tolerance`
    of its orientation. Of the first stretch of such samples after the previous waypoint
    was left, the waypoint is reached at the first sample within
    :data:`CLOSEST_APPROACH_TOL` of the stretch's closest approach and left at the last such
    sample (a rest at the waypoint lies between the two). A Plan reaches its waypoints
    exactly, at its knots; a tracked run (a Log) comes closest where its approach ends, and
    one still creeping closer when its record ends is timed at the end of its record: a
    cycle is never shorter than the motion shows (the controllers' own tables, which wait
    for the plan's time, may end a few ms earlier).

    Returns:
        The visits, in sequence order, up to the first waypoint never within reach, and for
        that one (None if all were reached) its closest approach after the last visit:
        ``waypoint``, ``time_s``, ``position_error_m`` and the ``rotation_error_rad`` there.
    """
    tol = float(scenario.spec.task.arrival_tolerance) * (1 + 1e-9)
    rtol = arrival_rotation_tolerance(scenario)
    pos, rot = s.task_position, s.task_rotation
    assert rot is not None
    visits: list[Visit] = []
    k0 = 0
    for name in scenario.sequence:
        wp = scenario.waypoints[name]
        with np.errstate(invalid="ignore"):
            dist = np.linalg.norm(pos[k0:] - wp.translation, axis=1)
            ang = _rotation_angles(rot[k0:], np.asarray(wp.rotation))
            ok = s.valid[k0:] & (dist <= tol) & (ang <= rtol)
        inside = np.flatnonzero(ok)
        if inside.size == 0:
            finite = np.where(np.isfinite(dist), dist, np.inf)
            if finite.size == 0 or not np.isfinite(finite.min()):
                return visits, {
                    "waypoint": name,
                    "time_s": None,
                    "position_error_m": None,
                    "rotation_error_rad": None,
                }
            k = int(np.argmin(finite))
            return visits, {
                "waypoint": name,
                "time_s": float(s.t[k0 + k]),
                "position_error_m": float(finite[k]),
                "rotation_error_rad": _rotation_error(rot[k0 + k], wp.rotation),
            }
        a = int(inside[0])
        gaps = np.flatnonzero(np.diff(inside) > 1)
        b = int(inside[gaps[0]]) if gaps.size else int(inside[-1])
        window = dist[a : b + 1]
        close = np.flatnonzero(window <= window.min() + CLOSEST_APPROACH_TOL)
        arrive, leave = k0 + a + int(close[0]), k0 + a + int(close[-1])
        best = k0 + a + int(np.argmin(window))  # the errors: at the closest approach
        visits.append(
            Visit(
                name, arrive, leave, float(dist[best - k0]), _rotation_error(rot[best], wp.rotation)
            )
        )
        k0 = leave
    return visits, None


def _rotation_error(R: FloatArray, target: Any) -> float:
    """``|log3(targetᵀ R)|`` [rad]."""
    return float(np.linalg.norm(pin.log3(np.asarray(target).T @ np.asarray(R))))


def _closure(artifact: Plan | Log, s: CheckSeries, required: bool) -> dict[str, Any]:
    """Does the motion return to its first configuration and velocity?"""
    dq = np.abs(s.q[-1] - s.q[0])
    dv = np.abs(s.qd[-1] - s.qd[0])
    gap_q = float(np.nan_to_num(dq, nan=math.inf).max())
    gap_v = float(np.nan_to_num(dv, nan=math.inf).max())
    closes = gap_q <= CLOSURE_TOL_Q and gap_v <= CLOSURE_TOL_V
    return {
        "position_gap": _f(gap_q),
        "velocity_gap": _f(gap_v),
        "tolerance_position": CLOSURE_TOL_Q,
        "tolerance_velocity": CLOSURE_TOL_V,
        "required": bool(required),
        "closes": bool(closes),
    }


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
        return {"note": "judged on an interpolation between the rows: beliefs not compared"}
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


#: A recorded segment boundary further than this [s] from the checker's arrivals is noted.
RECORD_TOL: float = 0.01


def _recorded_segments(
    recorded: list[Segment], detected: list[Segment], notes: list[str]
) -> dict[str, Any] | None:
    """The artifact's own segment table against the checker's arrivals (it is not used)."""
    if not recorded:
        return None
    same = [(r.start, r.end) for r in recorded] == [(d.start, d.end) for d in detected]
    diffs = [
        max(abs(r.t0 - d.t0), abs(r.t1 - d.t1)) for r, d in zip(recorded, detected, strict=False)
    ]
    worst = max(diffs) if diffs else None
    rec_cycle = recorded[-1].t1 - recorded[0].t0
    out = {
        "segments": len(recorded),
        "same_waypoints": same,
        "max_time_diff_s": worst,
        "cycle_time_s": float(rec_cycle),
        "used": False,
    }
    if not same or worst is None or worst > RECORD_TOL:
        what = (
            "names other waypoints than the checker's arrivals"
            if not same
            else f"differs from the checker's arrivals by up to {worst:.4g} s"
        )
        notes.append(
            f"the artifact's own segment table ({len(recorded)} segments, cycle "
            f"{rec_cycle:.4g} s) {what}: ignored (times are measured from the arrivals)"
        )
    return out


def metrics_from_series(scenario: Scenario, artifact: Plan | Log, s: CheckSeries) -> Metrics:
    """Summarise precomputed series (see :func:`evaluate` for the keys).

    Segments, cycle time and waypoint errors come from the checker's own arrivals
    (:func:`arrivals`); the artifact's segment table is only compared with them.

    Args:
        scenario: The scenario the series were computed for.
        artifact: The artifact the series were computed from (its claims).
        s: Output of :func:`series`.

    Returns:
        The checker's :class:`~safemotion.metric_types.Metrics`.
    """
    robot: RobotModel = scenario.robot
    notes = list(s.notes)
    t, w = s.t, s.weights

    visits, missing = arrivals(scenario, s)
    seq = list(scenario.sequence)
    segments = [  # from leaving a waypoint to reaching the next (dwells lie between them)
        Segment.between(
            seq[i], seq[i + 1], float(t[visits[i].leave]), float(t[visits[i + 1].arrive])
        )
        for i in range(len(visits) - 1)
    ]
    recorded = _recorded_segments(
        sorted(artifact.segments, key=lambda seg: seg.t0), segments, notes
    )

    max_ratio_series = s.max_ratio
    mr, mr_k = _max_ratio(max_ratio_series)
    pois = {ps.name: _poi_metrics(ps, s.valid) for ps in s.pois}
    lim = robot.limits
    seg_out = [
        _segment_metrics(s, seg, _in_segment(t, seg, seg is segments[-1]), max_ratio_series, lim)
        for seg in segments
    ]

    classification = {
        name: {
            "samples": int((s.classification == c).sum()),
            "time_s": float(w[s.classification == c].sum()),
        }
        for c, name in enumerate(CLASSES)
    }

    limits = _limit_violations(s, lim)
    total = limits.total

    wp = _waypoint_entries(t, visits, missing)
    pos_err = [e["position_error_m"] for e in wp if e["position_error_m"] is not None]
    rot_err = [e["rotation_error_rad"] for e in wp if e["rotation_error_rad"] is not None]
    completed = len(segments)
    expected = len(scenario.segments)
    is_plan = isinstance(artifact, Plan)
    closure = _closure(artifact, s, is_plan and bool(getattr(scenario, "is_cycle", False)))
    reason = None if missing is None else _missed(scenario, missing, len(visits))
    if closure["required"] and not closure["closes"]:
        notes.append(
            f"the scenario's sequence is a cycle (task.periodic) but the motion does not "
            f"return to its first configuration (max |q_end - q_start| = "
            f"{_num(closure['position_gap'])}, max |qd_end - qd_start| = "
            f"{_num(closure['velocity_gap'])}; tolerance {CLOSURE_TOL_Q:g}, {CLOSURE_TOL_V:g}):"
            " cycle_time_s covers the waypoints only, running it again needs a return move"
        )
    finished = reason is None and completed == expected
    cycle: float | None = None
    if finished:
        cycle = float(segments[-1].t1 - segments[0].t0) if segments else 0.0
    else:
        notes.append(
            f"not finished: {completed} of {expected} segments completed"
            + (f"; {reason}" if reason else "")
            + ": no cycle time"
        )

    rcm_max, rcm_force = _rcm_extremes(scenario, s)
    notes += _run_notes(artifact, s, mr)
    unsafe_samples = int(s.unsafe.sum())
    verdict = _verdict(s, unsafe_samples, total, finished)
    return Metrics(
        scenario=scenario.name,
        artifact=s.artifact,
        verdict=verdict,
        consistency=s.consistency,
        judged_robot=s.judged_robot,
        finished=finished,
        completed_segments=completed,
        expected_segments=expected,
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
        resolution=s.resolution,
        closure=closure,
        unfinished_reason=reason,
        recorded_segments=recorded,
        simulation_mismatch=list(s.simulation_mismatch),
    )


def _poi_metrics(ps: PoiSeries, valid: NDArray[np.bool_]) -> PoiMetrics:
    """One POI's summary of its series (``valid``: the finite samples)."""
    mean, mn, mx = _stats(ps.m_u)
    pr, _ = _max_ratio(ps.ratio)
    speeds = ps.speed[valid]
    return PoiMetrics(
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


def _segment_metrics(
    s: CheckSeries,
    seg: Segment,
    sel: NDArray[np.bool_],
    max_ratio: FloatArray,
    lim: Any,
) -> SegmentMetrics:
    """One segment's summary over its samples ``sel`` (``max_ratio``: :attr:`CheckSeries.max_ratio`;
    ``lim``: the robot's limits)."""
    seg_ratio, _ = _max_ratio(max_ratio[sel])
    names = s.joint_names
    return SegmentMetrics(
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


def _waypoint_entries(
    t: FloatArray, visits: list[Visit], missing: dict[str, Any] | None
) -> list[dict[str, Any]]:
    """``waypoint_errors``: every visit in sequence order, then the waypoint never reached."""
    wp: list[dict[str, Any]] = [
        {
            "waypoint": v.waypoint,
            "reached": True,
            "time_s": float(t[v.arrive]),
            "leave_s": float(t[v.leave]),
            "dwell_s": float(t[v.leave] - t[v.arrive]),
            "position_error_m": v.position_error_m,
            "rotation_error_rad": v.rotation_error_rad,
        }
        for v in visits
    ]
    if missing is not None:
        wp.append({**missing, "reached": False, "leave_s": None, "dwell_s": None})
    return wp


def _run_notes(artifact: Plan | Log, s: CheckSeries, max_ratio: float) -> list[str]:
    """The notes on what the run did: an infinite speed ratio, hard stops, a simulation that
    differs from the scenario."""
    notes = []
    if max_ratio == math.inf:
        notes.append("a POI moved while its safe speed was 0: max_speed_ratio is infinite (null)")
    if isinstance(artifact, Log):
        stops = [e for e in artifact.events if e.get("kind") == "hard stop"]
        if stops:
            notes.append(
                f"the simulated robot reached a hard stop {len(stops)} times (first: "
                f"{stops[0]['message']} at t = {float(stops[0]['time']):.3f} s)"
            )
    if s.simulation_mismatch:
        notes.append(
            "the log's recorded simulation differs from the scenario's: "
            + "; ".join(s.simulation_mismatch)
        )
    return notes


def _verdict(s: CheckSeries, unsafe_samples: int, violations: int, finished: bool) -> str:
    """The verdict: the first of inconsistent, unsafe, limit violations, not finished, safe;
    with its qualifiers (resolution, a simulation that differs from the scenario)."""
    if not s.consistency.consistent:
        verdict = "inconsistent"
    elif unsafe_samples:
        verdict = "unsafe"
    elif violations:
        verdict = "limit violations"
    elif not finished:
        verdict = "not finished"
    else:
        verdict = "safe"
    qualifiers = []
    if s.resolution is not None and s.resolution.qualifier():
        qualifiers.append(s.resolution.qualifier())
    if s.simulation_mismatch:
        fields = ", ".join(m.split(":")[0] for m in s.simulation_mismatch)
        qualifiers.append(f"simulation differs from the scenario: {fields}")
    if qualifiers:
        verdict = f"{verdict} ({'; '.join(str(q) for q in qualifiers)})"
    return verdict


def _limit_violations(s: CheckSeries, lim: Any) -> LimitViolations:
    """The joint-limit blocks of the series against the robot's limits ``lim``."""
    names, t = s.joint_names, s.t
    position = _limit_block(s.q, lim.q_min, lim.q_max, names, t)
    velocity = _limit_block(s.qd, -lim.v_max, lim.v_max, names, t)
    assert position is not None and velocity is not None  # every artifact has q and q̇
    return LimitViolations(
        position=position,
        velocity=velocity,
        acceleration=_limit_block(s.qdd, -lim.a_max, lim.a_max, names, t),
        torque=_limit_block(s.tau, -lim.tau_max, lim.tau_max, names, t),
    )


def _rcm_extremes(scenario: Scenario, s: CheckSeries) -> tuple[float | None, float | None]:
    """The largest lateral RCM error [m] and its body-wall force [N]; None without a trocar."""
    trocar = scenario.trocar
    if trocar is None or s.rcm_lateral_error is None:
        return None, None
    finite = s.rcm_lateral_error[np.isfinite(s.rcm_lateral_error)]
    if not finite.size:
        return None, None
    rcm_max = float(finite.max())
    return rcm_max, float(trocar.lateral_stiffness) * rcm_max


def _missed(scenario: Scenario, missing: dict[str, Any], i: int) -> str:
    """Why the run did not finish: waypoint number ``i + 1`` of the sequence is not reached."""
    return (
        f"waypoint {missing['waypoint']!r} (number {i + 1} of the sequence) is never "
        f"reached within task.arrival_tolerance = {scenario.spec.task.arrival_tolerance:g} m"
        f" and {arrival_rotation_tolerance(scenario):g} rad (closest: "
        f"{_num(missing['position_error_m'])} m, {_num(missing['rotation_error_rad'])} rad)"
    )


def _num(x: float | None) -> str:
    return "-" if x is None else f"{x:.3g}"


def evaluate(
    scenario: Scenario,
    artifact: Plan | Log,
    dt: float = 1e-3,
    *,
    interpolation: str | None = None,
    max_samples: int = MAX_SAMPLES,
) -> Metrics:
    """Judge a Plan or Log from its positions on a dense grid, from the robot model only.

    Args:
        scenario: Scenario (duck-typed: ``name``, ``robot``, ``pois``, ``task_frame``,
            ``waypoints`` (name -> ``pin.SE3``), ``sequence``, ``segments``,
            ``nominal_speed`` [m/s], ``with_armature``, ``is_cycle``, ``spec`` (``task``,
            ``simulation``), ``trocar`` (None or ``position`` (3,) [m], ``shaft_frame``,
            ``shaft_axis`` (3,), ``lateral_stiffness`` [N/m])).
        artifact: The Plan or Log.
        dt: The checker's step [s].
        interpolation: ``"cubic"`` to judge rows farther apart than ``dt`` (:func:`series`).
        max_samples: The largest number of samples the checker takes on.

    Returns:
        The :class:`~safemotion.metric_types.Metrics`; its ``to_json()`` (plain floats, ints,
        strings, lists, None) holds ``cycle_time_s``,
        ``segments``, ``unsafe_samples``, ``unsafe_time_s``, ``max_speed_ratio``,
        ``max_speed_ratio_time_s``, ``samples``, ``dt_s``, ``classification``, ``pois``,
        ``mean_reflected_mass_kg``, ``limit_violations``, ``limit_violations_total``,
        ``waypoint_errors``, ``max_waypoint_position_error_m``,
        ``max_waypoint_rotation_error_rad``, ``rcm_max_lateral_error_m``, ``rcm_max_force_n``,
        ``tracking``, ``artifact``, ``resolution``, ``closure``, ``notes`` and more (module
        docstring). Infinite or NaN numbers are given as None.

    Raises:
        ArtifactError: See :func:`series` (rows too far apart, too many samples, joints).
    """
    return metrics_from_series(
        scenario,
        artifact,
        series(scenario, artifact, dt, interpolation=interpolation, max_samples=max_samples),
    )
