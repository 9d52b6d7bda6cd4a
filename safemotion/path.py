"""Cartesian task paths shared by planner and controllers: straight lines between waypoint
poses with the orientation interpolated on SO(3) (held when both ends agree), and the
time law that moves along a line at the nominal speed.

Time law: a trapezoidal speed profile with sinusoidal ("cosine") acceleration ramps, so the
acceleration is continuous (a smooth velocity profile): path speed ``ṡ`` rises from 0 to the
cruise speed ``v`` over ``t_a = 2 v / a`` with peak acceleration ``a`` (mean a/2), cruises,
and falls symmetrically. For short lines the cruise speed is lowered so that the ramps meet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from safemotion.exceptions import SafemotionError

if TYPE_CHECKING:
    from safemotion.scenario import Scenario


@dataclass(frozen=True)
class Line:
    """Straight-line motion of a frame from pose ``start`` to pose ``end`` (world).

    The parameter s ∈ [0, L] is the arc length of the position [m]; the orientation is
    R(s) = R0 exp((s / L) log(R0ᵀ R1)).
    """

    start: pin.SE3
    end: pin.SE3

    @property
    def length(self) -> float:
        """Position path length L [m]."""
        return float(np.linalg.norm(self.end.translation - self.start.translation))

    @property
    def direction(self) -> np.ndarray:
        """Unit direction (3,) of the position path (world)."""
        d = self.end.translation - self.start.translation
        n = np.linalg.norm(d)
        if n < 1e-12:
            raise SafemotionError("a line between two equal positions has no direction")
        return d / n

    @property
    def rotation_vector(self) -> np.ndarray:
        """log(R0ᵀ R1) (3,) [rad], in the start frame."""
        return pin.log3(self.start.rotation.T @ self.end.rotation)

    def position(self, s: float | np.ndarray) -> np.ndarray:
        """Position(s) (3,) or (K, 3) [m] at arc length s (clamped to [0, L])."""
        L = self.length
        lam = np.clip(np.asarray(s, float) / L, 0.0, 1.0) if L > 0 else np.zeros_like(s)
        p0, p1 = self.start.translation, self.end.translation
        return p0 + np.multiply.outer(lam, p1 - p0)

    def pose(self, s: float) -> pin.SE3:
        """Pose at arc length s [m]."""
        L = self.length
        lam = float(np.clip(s / L, 0.0, 1.0)) if L > 0 else 0.0
        R = self.start.rotation @ pin.exp3(lam * self.rotation_vector)
        return pin.SE3(R, self.position(lam * L))

    def angular_rate(self) -> np.ndarray:
        """Angular velocity per metre of path (3,) [rad/m], world."""
        L = self.length
        return self.start.rotation @ self.rotation_vector / L if L > 0 else np.zeros(3)

    def distance_to(self, p: np.ndarray) -> float:
        """Distance [m] of a point (3,) from the segment."""
        d = self.end.translation - self.start.translation
        L2 = float(d @ d)
        lam = 0.0 if L2 == 0 else float(np.clip((p - self.start.translation) @ d / L2, 0, 1))
        return float(np.linalg.norm(p - self.start.translation - lam * d))


@dataclass(frozen=True)
class TimeLaw:
    """Smooth rest-to-rest motion over a length L [m] with cruise speed v [m/s] and peak
    acceleration a [m/s²] (module docstring). Evaluate with :meth:`at`."""

    length: float
    v: float
    a: float

    def __post_init__(self) -> None:
        if self.length < 0 or self.v <= 0 or self.a <= 0:
            raise SafemotionError(f"TimeLaw needs L >= 0, v > 0, a > 0; got {self}")

    @property
    def cruise_speed(self) -> float:
        """Cruise speed reached [m/s] (lower than v on short paths)."""
        # ramp distance at speed v: v * t_a / 2 = v² / a; two ramps: 2 v² / a
        return min(self.v, math.sqrt(self.length * self.a / 2.0))

    @property
    def ramp_time(self) -> float:
        return 2.0 * self.cruise_speed / self.a if self.length > 0 else 0.0

    @property
    def duration(self) -> float:
        """Total time [s]."""
        if self.length == 0:
            return 0.0
        vc, ta = self.cruise_speed, self.ramp_time
        return 2 * ta + (self.length - vc * ta) / vc

    def at(self, t: float) -> tuple[float, float, float]:
        """(s [m], ṡ [m/s], s̈ [m/s²]) at time t [s] (clamped to [0, duration])."""
        if self.length == 0:
            return 0.0, 0.0, 0.0
        vc, ta, T = self.cruise_speed, self.ramp_time, self.duration
        t = min(max(t, 0.0), T)

        def ramp(tau: float) -> tuple[float, float, float]:
            # ṡ = vc/2 (1 - cos(pi tau / ta)), tau in [0, ta]
            w = math.pi / ta
            sd = 0.5 * vc * (1 - math.cos(w * tau))
            s = 0.5 * vc * (tau - math.sin(w * tau) / w)
            sdd = 0.5 * vc * w * math.sin(w * tau)
            return s, sd, sdd

        if t <= ta:
            return ramp(t)
        if t >= T - ta:
            s, sd, sdd = ramp(T - t)
            return self.length - s, sd, -sdd
        s_ramp = 0.5 * vc * ta
        return s_ramp + vc * (t - ta), vc, 0.0


def task_lines(scenario: Scenario) -> list[Line]:
    """The straight lines of a scenario's segments (``scenario.waypoints``/``segments``)."""
    wps = scenario.waypoints  # type: ignore[attr-defined]
    return [Line(wps[a], wps[b]) for a, b in scenario.segments]  # type: ignore[attr-defined]
