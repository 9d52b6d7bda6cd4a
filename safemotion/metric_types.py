"""The checker's result as typed objects: what :func:`safemotion.metrics.evaluate` returns.

Each object is frozen and has ``to_json()``, the documented JSON of ``metrics.json``
(``docs/comparison.schema.json``): plain floats, ints, strings, lists and None (an infinite
or NaN number is None). Code reads the attributes; files and the CLI's ``--json`` get
``to_json()``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "CONSISTENCY_ATOL_A",
    "CONSISTENCY_ATOL_V",
    "CONSISTENCY_RTOL",
    "CONSISTENCY_RTOL_A",
    "KNOT_ATOL_Q",
    "KNOT_ATOL_V",
    "KNOT_RTOL",
    "VERDICTS",
    "Consistency",
    "Resolution",
    "LimitBlock",
    "LimitViolations",
    "Metrics",
    "PoiMetrics",
    "SegmentMetrics",
]

#: The checker's verdicts, in order of precedence. A verdict may carry a qualifier in
#: parentheses, ``safe (rows 10 ms apart, cubic assumed)``: what it rests on beyond the
#: artifact itself (an assumed interpolation, a heavier payload than recorded).
VERDICTS: tuple[str, ...] = ("inconsistent", "unsafe", "limit violations", "not finished", "safe")
#: Stored derivatives agree with the positions' when they differ from the checker's
#: reconstruction by at most this fraction of the local motion [-] (plus the floors below).
CONSISTENCY_RTOL: float = 0.01
#: The same for accelerations against the stored velocities [-].
CONSISTENCY_RTOL_A: float = 0.01
#: Absolute floor of the velocity comparison [rad/s | m/s].
CONSISTENCY_ATOL_V: float = 1e-6
#: Absolute floor of the acceleration comparison [rad/s² | m/s²].
CONSISTENCY_ATOL_A: float = 1e-3
#: A piecewise-constant-acceleration Plan is continuous at its knots when each interval's
#: integration lands on the next knot within this fraction of the interval's motion [-] ...
KNOT_RTOL: float = 1e-6
#: ... plus this [rad | m] (positions) ...
KNOT_ATOL_Q: float = 1e-9
#: ... and this [rad/s | m/s] (velocities).
KNOT_ATOL_V: float = 1e-7


@dataclass(frozen=True)
class Consistency:
    """Do an artifact's stored derivatives agree with the motion its positions describe?

    Rows (a Log, a CSV, a ``linear`` Plan): at every row the stored q̇ is compared with the
    checker's reconstruction from the positions (the 3-point parabola,
    :func:`safemotion.metrics.derivatives_from_positions`); the difference may be at most
    ``CONSISTENCY_RTOL`` times the largest reconstructed |q̇| of the row and its neighbours,
    plus the row step times their largest |q̈| (what an honest integrator or a switch of
    the acceleration between rows differs by), plus ``CONSISTENCY_ATOL_V``. Stored q̈ (a
    Plan's) against the stored q̇ so vouched for: over each step the mean acceleration
    ``(q̇_k+1 - q̇_k) / h`` must lie between ``q̈_k`` and ``q̈_k+1`` (as for any integrator
    between explicit and implicit Euler and for a piecewise-constant acceleration), within
    ``CONSISTENCY_RTOL_A`` of the step's largest |q̈| plus ``CONSISTENCY_ATOL_A``.
    (Second differences of the positions amplify their rounding too much to compare q̈
    with directly: a position error δ moves them by 4 δ / h².)

    A piecewise-constant-acceleration Plan (its positions are its piecewise-quadratic
    curve): integrating each interval must land on the next knot, in position within
    ``KNOT_RTOL`` of the interval's |Δq| plus ``KNOT_ATOL_Q`` and in velocity within
    ``KNOT_RTOL`` of the local |q̇| plus ``KNOT_ATOL_V``: the curve is then C¹ and its
    derivatives are the positions' own.

    Attributes:
        consistent: Every difference within its tolerance.
        velocity_excess: Largest velocity (for a piecewise-constant-acceleration Plan: knot
            position or velocity) difference divided by its tolerance [-] (<= 1: consistent).
        acceleration_excess: Largest acceleration difference over its tolerance [-]; None
            without stored accelerations or for a piecewise-constant-acceleration Plan.
        joint: The joint of the larger excess; None if none.
        time_s: The row (knot) of the larger excess [s]; None if none.
        method: ``"rows"`` or ``"knots"`` (see above).
    """

    consistent: bool
    velocity_excess: float
    acceleration_excess: float | None
    joint: str | None
    time_s: float | None
    method: str = "rows"

    def describe(self) -> str:
        """One line for a note or an error message."""
        acc = (
            ""
            if self.acceleration_excess is None
            else f", accelerations {self.acceleration_excess:.3g} times their tolerance"
        )
        what = (
            "the plan's pieces do not join at its knots"
            if self.method == "knots"
            else "the stored derivatives disagree with the positions"
        )
        when = "" if self.time_s is None else f" at t = {self.time_s:.4f} s"
        return (
            f"{what} (velocities {self.velocity_excess:.3g} times their tolerance{acc}; worst "
            f"at joint {self.joint}{when}; tolerance {CONSISTENCY_RTOL:g} of the motion)"
        )

    def to_json(self) -> dict[str, Any]:
        tol = (
            {"rtol": KNOT_RTOL, "atol_q": KNOT_ATOL_Q, "atol_v": KNOT_ATOL_V}
            if self.method == "knots"
            else {
                "rtol": CONSISTENCY_RTOL,
                "rtol_a": CONSISTENCY_RTOL_A,
                "atol_v": CONSISTENCY_ATOL_V,
                "atol_a": CONSISTENCY_ATOL_A,
            }
        )
        return dataclasses.asdict(self) | {"tolerance": tol}


@dataclass(frozen=True)
class Resolution:
    """How finely the artifact describes its motion, and how the checker read it.

    Attributes:
        rows: Rows (knots) of the artifact.
        max_row_spacing_s: Largest step between two rows whose positions differ [s].
        rest_steps: Steps whose two rows hold the same positions (a rest, exempt).
        interpolation: What the checker judged between the rows:
            ``"piecewise_constant_acceleration"`` (the Plan's own curve, exact on the
            grid), ``"rows"`` (rows at most the checker's step apart, judged at the rows)
            or ``"cubic"`` (a not-a-knot cubic spline through rows farther apart, named by
            the user).
        assumed: The interpolation was assumed (named by the user), not the artifact's.
        step_s: The checker's step [s].
    """

    rows: int
    max_row_spacing_s: float
    rest_steps: int
    interpolation: str
    assumed: bool
    step_s: float

    def qualifier(self) -> str | None:
        """``"rows 10 ms apart, cubic assumed"`` for an assumed interpolation, else None."""
        if not self.assumed:
            return None
        return f"rows {self.max_row_spacing_s * 1e3:.3g} ms apart, {self.interpolation} assumed"

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class LimitBlock:
    """Violations of one kind of joint limit.

    Attributes:
        samples: Samples with any joint over the limit.
        max_excess: Largest excess [joint units] (0 if none).
        max_excess_joint, max_excess_time_s: Where and when [s] (None if none).
        first_time_s: First violating sample [s] (None if none).
        joints: The violating joints, robot order.
    """

    samples: int
    max_excess: float = 0.0
    max_excess_joint: str | None = None
    max_excess_time_s: float | None = None
    first_time_s: float | None = None
    joints: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self) | {"joints": list(self.joints)}


@dataclass(frozen=True)
class LimitViolations:
    """The four limit checks; ``acceleration`` is None for a Log (it has no q̈)."""

    position: LimitBlock
    velocity: LimitBlock
    acceleration: LimitBlock | None
    torque: LimitBlock | None

    def blocks(self) -> dict[str, LimitBlock | None]:
        """``{"position": ..., "velocity": ..., "acceleration": ..., "torque": ...}``."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @property
    def total(self) -> int:
        """Violating samples summed over the kinds (a sample may count more than once)."""
        return sum(b.samples for b in self.blocks().values() if b is not None)

    def to_json(self) -> dict[str, Any]:
        return {k: None if b is None else b.to_json() for k, b in self.blocks().items()}


@dataclass(frozen=True)
class PoiMetrics:
    """One POI over the artifact; mass statistics [kg] over its moving samples (None if it
    never moves)."""

    frame: str
    max_speed_m_s: float
    max_speed_ratio: float | None
    unsafe_samples: int
    moving_samples: int
    exposed_samples: int
    mean_reflected_mass_kg: float | None
    min_reflected_mass_kg: float | None
    max_reflected_mass_kg: float | None

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SegmentMetrics:
    """One segment: the samples with ``t`` in ``[t0, t1)`` (the last one's end included).

    ``utilisation``: per limit (``safety``, ``velocity``, ``acceleration``, ``torque``) the
    largest value / limit over the segment (and the joint), None where not available."""

    name: str
    start: str
    end: str
    t0_s: float
    t1_s: float
    duration_s: float
    samples: int
    unsafe_samples: int
    max_speed_ratio: float | None
    mean_reflected_mass_kg: dict[str, float | None]
    utilisation: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Metrics:
    """The checker's judgement of one Plan or Log (module :mod:`safemotion.metrics`).

    The headline numbers: ``verdict`` (one of :data:`VERDICTS`), ``finished`` with
    ``completed_segments`` of ``expected_segments``, ``cycle_time_s`` [s] (None when not
    finished), ``unsafe_samples`` and ``unsafe_time_s`` [s], ``max_speed_ratio`` [-] (None if
    infinite), ``limit_violations`` (``limit_violations_total``), ``consistency``.
    ``waypoint_errors``, ``classification`` and ``claimed_vs_checked`` are JSON blocks.
    ``resolution`` (:class:`Resolution`), ``closure`` (does the motion return to its first
    configuration and velocity), ``unfinished_reason``, ``recorded_segments`` (the
    artifact's own segment table against the checker's arrivals) and
    ``simulation_mismatch`` (a Log's recorded simulation options that differ from the
    scenario's) say what the verdict rests on.
    """

    scenario: str
    artifact: str
    verdict: str
    consistency: Consistency
    judged_robot: str
    finished: bool
    completed_segments: int
    expected_segments: int
    samples: int
    dt_s: float
    duration_s: float
    cycle_time_s: float | None
    unsafe_samples: int
    unsafe_time_s: float
    unsafe_tolerance: float
    max_speed_ratio: float | None
    max_speed_ratio_time_s: float
    segments: tuple[SegmentMetrics, ...]
    classification: dict[str, dict[str, float]]
    pois: dict[str, PoiMetrics]
    limit_violations: LimitViolations
    waypoint_errors: list[dict[str, Any]]
    max_waypoint_position_error_m: float | None
    max_waypoint_rotation_error_rad: float | None
    rcm_max_lateral_error_m: float | None
    rcm_max_force_n: float | None
    claimed_vs_checked: dict[str, Any]
    notes: list[str] = field(default_factory=list)
    resolution: Resolution | None = None
    closure: dict[str, Any] | None = None
    unfinished_reason: str | None = None
    recorded_segments: dict[str, Any] | None = None
    simulation_mismatch: list[str] = field(default_factory=list)

    @property
    def consistent(self) -> bool:
        return self.consistency.consistent

    @property
    def limit_violations_total(self) -> int:
        return self.limit_violations.total

    @property
    def mean_reflected_mass_kg(self) -> dict[str, float | None]:
        """Per POI, the mean reflected mass over its moving samples [kg]."""
        return {name: p.mean_reflected_mass_kg for name, p in self.pois.items()}

    def to_json(self) -> dict[str, Any]:
        """The documented JSON object (the keys of ``metrics.json``'s controllers)."""
        return {
            "scenario": self.scenario,
            "artifact": self.artifact,
            "verdict": self.verdict,
            "consistent": self.consistent,
            "consistency": self.consistency.to_json(),
            "judged_robot": self.judged_robot,
            "finished": self.finished,
            "completed_segments": self.completed_segments,
            "expected_segments": self.expected_segments,
            "samples": self.samples,
            "dt_s": self.dt_s,
            "duration_s": self.duration_s,
            "cycle_time_s": self.cycle_time_s,
            "unsafe_samples": self.unsafe_samples,
            "unsafe_time_s": self.unsafe_time_s,
            "unsafe_tolerance": self.unsafe_tolerance,
            "max_speed_ratio": self.max_speed_ratio,
            "max_speed_ratio_time_s": self.max_speed_ratio_time_s,
            "segments": [s.to_json() for s in self.segments],
            "classification": self.classification,
            "pois": {k: p.to_json() for k, p in self.pois.items()},
            "mean_reflected_mass_kg": self.mean_reflected_mass_kg,
            "limit_violations": self.limit_violations.to_json(),
            "limit_violations_total": self.limit_violations_total,
            "waypoint_errors": self.waypoint_errors,
            "max_waypoint_position_error_m": self.max_waypoint_position_error_m,
            "max_waypoint_rotation_error_rad": self.max_waypoint_rotation_error_rad,
            "rcm_max_lateral_error_m": self.rcm_max_lateral_error_m,
            "rcm_max_force_n": self.rcm_max_force_n,
            "tracking": None,
            "claimed_vs_checked": self.claimed_vs_checked,
            "notes": list(self.notes),
            "resolution": None if self.resolution is None else self.resolution.to_json(),
            "closure": self.closure,
            "unfinished_reason": self.unfinished_reason,
            "recorded_segments": self.recorded_segments,
            "simulation_mismatch": list(self.simulation_mismatch),
        }
