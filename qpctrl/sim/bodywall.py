"""The patient in the simulation: a compliant body wall at the trocar and a tissue surface.

Both are :data:`qpctrl.sim.simulator.ForceField` callables (``sim.force_fields.append(field)``) and
both also evaluate from a robot configuration alone (pinocchio), so a Log can be re-judged
without MuJoCo (:func:`wall_force_series`, :func:`tissue_force_series`).

Body wall (:class:`BodyWall`)
    A lateral spring-damper between the trocar point and the shaft point closest to it:
    ``F_shaft = k r - c v_lat`` [N, world], where ``r`` is the lateral vector from the shaft
    line to the trocar (the lateral RCM error of :mod:`safemotion.rcm`, in world
    coordinates) and ``v_lat`` the lateral velocity of that shaft point. Nothing acts along
    the shaft (a frictionless trocar sleeve). The force on the patient is ``-F_shaft``; its
    magnitude is the reported *trocar force*. Stiffness ``k`` is ``trocar.lateral_stiffness``
    [N/m], damping ``c`` ``trocar.lateral_damping`` [N s/m].

Tissue (:class:`TissueSurface`)
    A frictionless compliant half-space ``{x : nᵀ (x - p0) < 0}`` pushing on the end-effector
    point with ``F = max(0, K δ - D δ̇) n`` [N, world], penetration ``δ = nᵀ (p0 - p_ee)``
    (Kelvin-Voigt, never pulling). ``last_force`` is what an ideal distal force/torque
    sensor at the end effector reads (the body wall acts proximally, the sensor does not see
    it).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from safemotion.model import RobotModel
from safemotion.rcm import RcmConstraint, cross3

__all__ = ["BodyWall", "TissueSurface", "tissue_force_series", "wall_force_series"]


def _site_point_velocity(sim: Any, site: int, point: np.ndarray) -> np.ndarray:
    """World velocity (3,) of a point rigidly attached to a site's body."""
    res = np.zeros(6)
    mujoco.mj_objectVelocity(sim.model, sim.data, mujoco.mjtObj.mjOBJ_SITE, site, res, 0)
    w, v = res[:3], res[3:]
    return v + cross3(w, point - sim.data.site_xpos[site])


class BodyWall:
    """Compliant trocar: lateral spring-damper on the shaft (module docstring).

    Args:
        trocar_position: trocar point (3,) [m], world.
        shaft_frame: robot frame of the shaft line (a MuJoCo site of the same name).
        shaft_axis: unit axis of the shaft line in that frame (3,).
        stiffness: lateral stiffness k [N/m]; damping: lateral damping c [N s/m].
    """

    def __init__(
        self,
        trocar_position: np.ndarray,
        shaft_frame: str,
        shaft_axis: np.ndarray,
        stiffness: float,
        damping: float = 0.0,
    ) -> None:
        self.position = np.asarray(trocar_position, dtype=float).reshape(3)
        self.shaft_frame = shaft_frame
        axis = np.asarray(shaft_axis, dtype=float).reshape(3)
        self.axis = axis / np.linalg.norm(axis)
        self.stiffness = float(stiffness)
        self.damping = float(damping)
        self.last_force = np.zeros(3)
        self._site: int | None = None

    @classmethod
    def from_trocar(cls, trocar: Any) -> BodyWall:
        return cls(
            trocar.position,
            trocar.shaft_frame,
            trocar.shaft_axis,
            trocar.lateral_stiffness,
            float(getattr(trocar, "lateral_damping", 0.0)),
        )

    def __repr__(self) -> str:
        return (
            f"BodyWall(trocar={np.round(self.position, 4).tolist()}, k={self.stiffness:g} N/m, "
            f"c={self.damping:g} N s/m)"
        )

    def force(
        self, o: np.ndarray, d: np.ndarray, v_point: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(force on the shaft (3,) [N], application point (3,) [m]) from the shaft line
        (origin ``o``, world unit axis ``d``) and the velocity of the shaft point there."""
        rel = self.position - o
        point = o + (rel @ d) * d
        r = self.position - point
        v_lat = v_point - (v_point @ d) * d
        return self.stiffness * r - self.damping * v_lat, point

    def __call__(self, sim: Any) -> list[tuple[int, np.ndarray, np.ndarray]]:
        if self._site is None:
            self._site = int(sim.model.site(self.shaft_frame).id)
        s = self._site
        o = sim.data.site_xpos[s].copy()
        d = sim.data.site_xmat[s].reshape(3, 3) @ self.axis
        rel = self.position - o
        point = o + (rel @ d) * d
        f, point = self.force(o, d, _site_point_velocity(sim, s, point))
        self.last_force = f.copy()
        return [(int(sim.model.site_bodyid[s]), point, f)]


class TissueSurface:
    """Compliant frictionless tissue half-space acting on one robot point (module docstring).

    Args:
        point: a point p0 of the undeformed surface (3,) [m], world.
        normal: outward unit normal n (3,) (out of the tissue, toward the tool).
        stiffness: K [N/m]; damping: D [N s/m].
        frame: robot frame (MuJoCo site) of the contact point (the end effector).
    """

    def __init__(
        self,
        point: np.ndarray,
        normal: np.ndarray,
        stiffness: float,
        damping: float,
        frame: str = "ee",
    ) -> None:
        self.point = np.asarray(point, dtype=float).reshape(3)
        n = np.asarray(normal, dtype=float).reshape(3)
        self.normal = n / np.linalg.norm(n)
        self.stiffness = float(stiffness)
        self.damping = float(damping)
        self.frame = frame
        self.last_force = np.zeros(3)
        self._site: int | None = None

    def __repr__(self) -> str:
        return (
            f"TissueSurface(p0={np.round(self.point, 4).tolist()}, "
            f"n={np.round(self.normal, 3).tolist()}, K={self.stiffness:g} N/m, "
            f"D={self.damping:g} N s/m, frame={self.frame!r})"
        )

    def penetration(self, p: np.ndarray) -> float:
        """δ = nᵀ (p0 - p) [m] (> 0 inside the tissue)."""
        return float(self.normal @ (self.point - p))

    def force(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Force on the tool (3,) [N] at point p [m] moving with v [m/s]."""
        delta = self.penetration(p)
        if delta <= 0.0:
            return np.zeros(3)
        mag = self.stiffness * delta + self.damping * float(self.normal @ v)  # -D δ̇
        return max(mag, 0.0) * self.normal

    def __call__(self, sim: Any) -> list[tuple[int, np.ndarray, np.ndarray]]:
        if self._site is None:
            self._site = int(sim.model.site(self.frame).id)
        s = self._site
        p = sim.data.site_xpos[s].copy()
        f = self.force(p, _site_point_velocity(sim, s, p))
        self.last_force = f.copy()
        return [(int(sim.model.site_bodyid[s]), p, f)]


def wall_force_series(
    robot: RobotModel, wall: BodyWall, q: np.ndarray, qd: np.ndarray
) -> np.ndarray:
    """Force on the patient at the trocar (T, 3) [N] recomputed from joint states (T, n)."""
    rcm = RcmConstraint(robot, wall.position, wall.shaft_frame, wall.axis)
    out = np.zeros((len(q), 3))
    for k, (qk, qdk) in enumerate(zip(q, qd, strict=True)):
        e, _, J = rcm.terms(qk)
        _, R = robot.frame_pose(qk, wall.shaft_frame)
        r_world = R @ (rcm.B @ e)
        v_lat_world = R @ (rcm.B @ (J @ qdk))  # lateral velocity of the coincident point
        out[k] = -(wall.stiffness * r_world - wall.damping * v_lat_world)
    return out


def tissue_force_series(
    robot: RobotModel, tissue: TissueSurface, q: np.ndarray, qd: np.ndarray
) -> np.ndarray:
    """Tissue force on the tool (T, 3) [N] recomputed from joint states (T, n)."""
    out = np.zeros((len(q), 3))
    for k, (qk, qdk) in enumerate(zip(q, qd, strict=True)):
        p, _ = robot.frame_pose(qk, tissue.frame)
        v = robot.frame_jacobian(qk, tissue.frame)[:3] @ qdk
        out[k] = tissue.force(p, v)
    return out
