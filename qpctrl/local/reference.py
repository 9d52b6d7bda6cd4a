"""Cartesian point-to-point reference of a scenario, with a path parameter the SMU may slow.

The task frame moves on the straight lines between the scenario's waypoints
(:class:`safemotion.path.Line`), orientation interpolated by the line (held when both ends
agree), with the scenario's smooth rest-to-rest time law (:class:`safemotion.path.TimeLaw`,
``nominal_speed``, ``nominal_acceleration``).

Time scaling (paper 1, sec. II-C: the SMU slows the motion, it never bends the path): each
segment has a *law clock* ``τ`` that advances with rate ``σ ∈ [0, 1]`` (``τ̇ = σ``). The path
position is the time law's ``s(τ)``, so the path is always the same line; the path speed is
``ṡ = σ ṡ_law(τ)`` and the path acceleration ``s̈ = σ² s̈_law(τ) + σ̇ ṡ_law(τ)`` (``σ̇`` by a
backward difference). ``σ = 1`` reproduces the nominal reference exactly.

Decisions (where the issue is silent):

* A segment ends when its law clock reaches the law's duration; the next segment starts at the
  same instant (after ``task.dwell`` seconds of rest). No waiting for the robot to settle: the
  durations of unscaled segments are then exactly equal for every controller, and a tracking
  lag shows up honestly in the checker's waypoint errors.
* Segment bookkeeping: a :class:`~safemotion.artifacts.Segment` named ``"A->B"`` with the
  times of the reference's start and end is appended when a segment ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from safemotion.artifacts import Segment
from safemotion.path import TimeLaw, task_lines
from safemotion.scenario import Scenario


@dataclass
class ReferenceState:
    """The reference at one control step.

    Attributes:
        pose: desired pose of the task frame (world).
        twist: desired [v; ω] (6,) [m/s, rad/s] (world).
        accel: desired [a; α] (6,) [m/s², rad/s²] (world).
        direction: unit direction (3,) of the current (or, at rest, the next) line.
        segment: index of the current segment (len(segments) when done).
        s: path position on the current line [m]; sdot: path speed [m/s].
        sigma: the rate σ used in this step [-].
        sdot_law: the law's path speed at the current clock [m/s] (what σ = 1 would give).
        moving: the current segment is running (not dwelling or done).
    """

    pose: pin.SE3
    twist: np.ndarray
    accel: np.ndarray
    direction: np.ndarray
    segment: int
    s: float
    sdot: float
    sigma: float
    sdot_law: float
    moving: bool


class CartesianReference:
    """Straight-line, orientation-held point-to-point reference over a scenario's sequence.

    Args:
        scenario: the scenario (``waypoints``, ``segments``, ``nominal_speed``,
            ``nominal_acceleration``, ``spec.task.dwell``).
        dt: control period [s].
    """

    def __init__(self, scenario: Scenario, dt: float = 1e-3):
        self.dt = float(dt)
        self.pairs: list[tuple[str, str]] = list(scenario.segments)  # type: ignore[attr-defined]
        self.lines = task_lines(scenario)
        v = float(scenario.nominal_speed)  # type: ignore[attr-defined]
        a = float(scenario.nominal_acceleration)  # type: ignore[attr-defined]
        self.laws = [TimeLaw(line.length, v, a) for line in self.lines]
        self._dir = [line.direction for line in self.lines]
        self._rate = [line.angular_rate() for line in self.lines]
        # per line: start position, start rotation, rotation vector (zero: orientation held)
        self._p0 = [line.start.translation.copy() for line in self.lines]
        self._R0 = [line.start.rotation.copy() for line in self.lines]
        self._rv = [line.rotation_vector for line in self.lines]
        self._turns = [bool(rv.any()) for rv in self._rv]
        #: per line: the unit twist [direction; angular rate per metre] (6,): ξ = xi · ṡ
        self.xi = [np.concatenate((d, w)) for d, w in zip(self._dir, self._rate, strict=True)]
        self._len = [line.length for line in self.lines]
        # time-law constants (cruise speed, ramp time, duration): TimeLaw recomputes them on
        # every call, which costs ~10 µs per step in the 1 kHz loop
        self._law = [
            (law.length, law.cruise_speed, law.ramp_time, law.duration) for law in self.laws
        ]
        self.dwell = float(scenario.spec.task.dwell)
        self.reset(0.0)

    def __repr__(self) -> str:
        names = ", ".join(f"{a}->{b}" for a, b in self.pairs)
        return f"CartesianReference([{names}], dt={self.dt:g})"

    def reset(self, t: float) -> None:
        self.index = 0
        self.tau = 0.0
        self.t_start = float(t)
        self.dwell_until: float | None = None
        self.sigma_prev = 1.0
        self.segments: list[Segment] = []

    @property
    def done(self) -> bool:
        return self.index >= len(self.lines)

    @property
    def direction(self) -> np.ndarray:  # noqa: D401
        """Direction of the current line (the last one when done)."""
        return self._dir[min(self.index, len(self.lines) - 1)]

    def law_speed(self) -> float:
        """ṡ_law at the current clock [m/s]: the path speed σ = 1 would command."""
        if self.done or self.dwell_until is not None:
            return 0.0
        return self._at(self.index, self.tau)[1]

    def _at(self, i: int, t: float) -> tuple[float, float, float]:
        """:meth:`TimeLaw.at` of line i with its constants cached (same formula)."""
        L, vc, ta, T = self._law[i]
        if L == 0:
            return 0.0, 0.0, 0.0
        t = min(max(t, 0.0), T)
        w = math.pi / ta
        if t <= ta:
            return (
                0.5 * vc * (t - math.sin(w * t) / w),
                0.5 * vc * (1 - math.cos(w * t)),
                0.5 * vc * w * math.sin(w * t),
            )
        if t >= T - ta:
            r = T - t
            return (
                L - 0.5 * vc * (r - math.sin(w * r) / w),
                0.5 * vc * (1 - math.cos(w * r)),
                -0.5 * vc * w * math.sin(w * r),
            )
        return 0.5 * vc * ta + vc * (t - ta), vc, 0.0

    def _pose(self, i: int, s: float) -> pin.SE3:
        """Line i's pose at arc length s (= :meth:`Line.pose`, with cached line data)."""
        L = self._len[i]
        lam = min(max(s / L, 0.0), 1.0) if L > 0 else 0.0
        R = self._R0[i] @ pin.exp3(lam * self._rv[i]) if self._turns[i] else self._R0[i]
        return pin.SE3(R, self._p0[i] + (lam * L) * self._dir[i])

    def step(self, t: float, sigma: float = 1.0) -> ReferenceState:
        """Advance the clock by ``sigma * dt`` and return the reference at ``t + dt``'s clock.

        The reference returned is the one to track during this control period.
        """
        sigma = min(max(float(sigma), 0.0), 1.0)
        if self.dwell_until is not None and t >= self.dwell_until - 1e-12:
            self.dwell_until = None
            self.t_start = t
        if self.done or self.dwell_until is not None:
            i = min(self.index, len(self.lines) - 1)
            line = self.lines[i] if self.done else self.lines[self.index]
            pose = line.end if self.done else line.start
            d = self.lines[self.index].direction if not self.done else line.direction
            return ReferenceState(
                pose, np.zeros(6), np.zeros(6), d, self.index, 0.0, 0.0, sigma, 0.0, False
            )
        T = self._law[self.index][3]
        self.tau = min(self.tau + sigma * self.dt, T)
        s, sd_law, sdd_law = self._at(self.index, self.tau)
        sigma_dot = (sigma - self.sigma_prev) / self.dt
        self.sigma_prev = sigma
        sd = sigma * sd_law
        sdd = sigma * sigma * sdd_law + sigma_dot * sd_law
        xi = self.xi[self.index]
        state = ReferenceState(
            self._pose(self.index, s),
            xi * sd,
            xi * sdd,
            self._dir[self.index],
            self.index,
            s,
            sd,
            sigma,
            sd_law,
            True,
        )
        if self.tau >= T - 1e-12:
            a, b = self.pairs[self.index]
            t_end = t + self.dt
            self.segments.append(Segment.between(a, b, self.t_start, t_end))
            self.index += 1
            self.tau = 0.0
            self.sigma_prev = 1.0
            self.t_start = t_end
            if self.dwell > 0 and not self.done:
                self.dwell_until = t_end + self.dwell
        return state
