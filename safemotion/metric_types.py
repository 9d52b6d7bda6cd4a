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
    "VERDICTS",
    "Consistency",
    "LimitBlock",
    "LimitViolations",
    "Metrics",
    "PoiMetrics",
    "SegmentMetrics",
]

#: The checker's verdicts, in order of precedence.
VERDICTS: tuple[str, ...] = ("inconsistent", "unsafe", "limit violations", "not finished", "safe")
#: Derivatives are consistent with positions when no step's mean rate leaves the bracket of
#: its end rates by more than this fraction of the joint's limit [-].
CONSISTENCY_TOL: float = 0.01


@dataclass(frozen=True)
class Consistency:
    """Do an artifact's stored derivatives integrate to its positions?

    Over each step ``[t_k, t_k+1]`` the mean velocity ``(q_k+1 - q_k) / h`` must lie between
    ``q̇_k`` and ``q̇_k+1`` (it does for every integrator between explicit and implicit Euler,
    for the trapezoidal rule and for a piecewise-constant acceleration), and, where the
    artifact has accelerations, ``(q̇_k+1 - q̇_k) / h`` between ``q̈_k`` and ``q̈_k+1``; an
    excess is measured as a fraction of the joint's velocity (acceleration) limit and may
    be at most :data:`CONSISTENCY_TOL`.

    Attributes:
        consistent: Both excesses within the tolerance.
        velocity_excess: Largest velocity excess [-] (fraction of v_max).
        acceleration_excess: Largest acceleration excess [-] (fraction of a_max); None
            without accelerations.
        joint: The joint of the larger excess; None if none.
        time_s: Start of the step of the larger excess [s]; None if none.
    """

    consistent: bool
    velocity_excess: float
    acceleration_excess: float | None
    joint: str | None
    time_s: float | None

    def describe(self) -> str:
        """One line for a note or an error message."""
        acc = (
            ""
            if self.acceleration_excess is None
            else (f", accelerations by {self.acceleration_excess:.3g} of a_max")
        )
        return (
            f"the stored derivatives do not integrate to the positions (velocities off by "
            f"{self.velocity_excess:.3g} of v_max{acc}; worst at joint {self.joint} at "
            f"t = {self.time_s:.4f} s; tolerance {CONSISTENCY_TOL:g})"
        )

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self) | {"tolerance": CONSISTENCY_TOL}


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
        }
