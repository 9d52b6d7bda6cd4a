"""RobotModel: one robot description, three backends.

The single source of truth is a pinocchio ``Model`` (kinematic tree, joint placements, axes,
link inertias) plus the joint limits and named frames of :class:`RobotModel`. From it

* pinocchio evaluates numerically (this module),
* :mod:`safemotion.casadi_twin` builds the CasADi symbolic twin for the planner,
* :mod:`safemotion.mjcf` writes the MuJoCo model for simulation.

Conventions: SI units, world z up, frame Jacobians are ``LOCAL_WORLD_ALIGNED`` (rows 0-2:
linear velocity of the frame origin in world coordinates, rows 3-5: angular velocity in world
coordinates). Joint order is the pinocchio order; exchange with other backends goes by name.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from safemotion.exceptions import ModelError, unknown_choice

if TYPE_CHECKING:
    import mujoco

    from safemotion.casadi_twin import CasadiTwin

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, arrays of shape (n,), in joint order.

    Attributes:
        q_min, q_max: position limits [rad or m].
        v_max: symmetric velocity limit [rad/s or m/s].
        a_max: symmetric acceleration limit [rad/s^2 or m/s^2].
        tau_max: symmetric torque / force limit [N m or N].
    """

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    tau_max: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.q_min)
        for name in ("q_max", "v_max", "a_max", "tau_max"):
            if len(getattr(self, name)) != n:
                raise ModelError(
                    f"JointLimits.{name} has length {len(getattr(self, name))}, expected {n}"
                )
        if np.any(self.q_min >= self.q_max):
            raise ModelError("JointLimits: q_min must be < q_max for every joint")
        for name in ("v_max", "a_max", "tau_max"):
            if np.any(getattr(self, name) <= 0):
                raise ModelError(f"JointLimits.{name} must be positive")

    def replace(self, **arrays: np.ndarray) -> JointLimits:
        """Return a copy with some arrays replaced (scenario limit overrides)."""
        values = {k: getattr(self, k) for k in ("q_min", "q_max", "v_max", "a_max", "tau_max")}
        values.update({k: np.asarray(v, dtype=float) for k, v in arrays.items()})
        return JointLimits(**values)

    def as_dict(self) -> dict[str, list[float]]:
        return {
            k: np.asarray(getattr(self, k)).tolist()
            for k in ("q_min", "q_max", "v_max", "a_max", "tau_max")
        }


PAYLOAD_RADIUS = 0.02
"""Radius [m] of the solid sphere whose inertia a simulated payload has."""


def payload_inertia(mass_kg: float) -> float:
    """Principal moment of inertia [kg m²] of a payload: a solid sphere of
    :data:`PAYLOAD_RADIUS`, ``0.4 m r²`` (one definition for the simulation and the checker)."""
    return 0.4 * float(mass_kg) * PAYLOAD_RADIUS**2


@dataclass
class RobotModel:
    """A catalogue robot: pinocchio model, limits, named frames, backends.

    Attributes:
        name: catalogue name (e.g. ``"iiwa14"``).
        model: pinocchio model (fixed base, every joint 1-DoF, nq == nv).
        limits: joint limits.
        q_home: home configuration (n,).
        tcp_frame: name of the tool centre point frame.
        armature: reflected rotor inertia per joint (n,) [kg m^2 or kg]; used only where a
            caller asks for it (``with_armature=True``): link-side inertia is the default.
        params: the build parameters (dimensions and masses of added parts).
        description: one line for ``safemotion robots``.
        extra_frames: names of frames that matter (flange, shaft, wrist, ee, ...).
        urdf_path: the URDF file a robot of the scenario file (``robot.urdf`` or
            ``robot.example_robot_data``) was built from; None for catalogue robots.
        package_dirs: where that URDF's ``package://`` meshes are looked up.
        source_sha256: sha256 of the URDF's bytes ("" for catalogue robots): part of the
            scenario's hash, so that a Plan is made again when the URDF changes.
    """

    name: str
    model: pin.Model
    limits: JointLimits
    q_home: np.ndarray
    tcp_frame: str
    armature: np.ndarray
    params: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    extra_frames: tuple[str, ...] = ()
    urdf_path: Path | None = None
    package_dirs: tuple[Path, ...] = ()
    source_sha256: str = ""

    def __post_init__(self) -> None:
        if self.model.nq != self.model.nv:
            raise ModelError(f"{self.name}: only 1-DoF joints are supported (nq != nv)")
        self.data = self.model.createData()
        self._check_physical()
        if self.tcp_frame not in self.frame_names:
            raise ModelError(unknown_choice("frame", self.tcp_frame, self.frame_names))

    def __repr__(self) -> str:
        return (
            f"RobotModel({self.name!r}, n={self.n}, tcp={self.tcp_frame!r}, "
            f"joints={self.joint_names})"
        )

    def _check_physical(self) -> None:
        """Every link's inertia is physical: a finite mass >= 0 and a rotational inertia about
        the centre of mass that is symmetric positive semi-definite and satisfies the
        triangle inequality (a negative tool mass gives a negative reflected mass and NaN
        safe speeds, so it is refused here, by name)."""
        for i in range(1, self.model.njoints):
            inertia = self.model.inertias[i]
            name = str(self.model.names[i])
            m, I_c = float(inertia.mass), np.asarray(inertia.inertia, dtype=float)
            if not (np.isfinite(m) and m >= 0.0 and np.all(np.isfinite(I_c))):
                raise ModelError(f"{self.name}: link of joint {name!r} has mass {m:g} kg")
            eig = np.linalg.eigvalsh(0.5 * (I_c + I_c.T))
            tol = 1e-9 * max(1.0, float(np.abs(eig).max()))
            if eig.min() < -tol or 2 * eig.max() > eig.sum() + tol:
                raise ModelError(
                    f"{self.name}: link of joint {name!r} has a rotational inertia that is not "
                    f"physical (principal moments {np.array2string(eig, precision=4)} kg m²: "
                    "expected >= 0, each at most the sum of the other two)"
                )

    def with_payload(self, frame: str, mass_kg: float) -> RobotModel:
        """This robot carrying a point-like payload of ``mass_kg`` [kg] at ``frame``'s origin
        (the inertia of :func:`payload_inertia`), added to the link that carries the frame.
        The simulation adds the same body to the MuJoCo model; the checker judges a Log on
        this model, since the payload changes the reflected mass."""
        if not (mass_kg >= 0 and np.isfinite(mass_kg)):
            raise ModelError(f"payload mass must be a finite number >= 0 [kg], got {mass_kg!r}")
        if mass_kg == 0:
            return self
        f = self.model.frames[self.frame_id(frame)]
        model = self.model.copy()
        body = pin.Inertia(
            float(mass_kg),
            np.asarray(f.placement.translation, dtype=float),
            payload_inertia(mass_kg) * np.eye(3),
        )
        model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + body
        return replace(
            self,
            name=f"{self.name}+payload",
            model=model,
            params={**self.params, "payload_kg": float(mass_kg), "payload_frame": frame},
            description=f"{self.description} carrying {mass_kg:g} kg at {frame}",
        )

    # ----------------------------------------------------------------------------- names
    @property
    def n(self) -> int:
        """Number of joints (= nq = nv)."""
        return int(self.model.nv)

    @cached_property
    def joint_names(self) -> list[str]:
        return [str(self.model.names[i]) for i in range(1, self.model.njoints)]

    @cached_property
    def frame_names(self) -> list[str]:
        """Names of every frame a user can refer to (bodies, operational frames, joints)."""
        return [str(f.name) for f in self.model.frames if f.name != "universe"]

    def frame_id(self, frame: str) -> int:
        """Pinocchio frame index of ``frame``; ModelError listing the valid names otherwise."""
        if not self.model.existFrame(frame):
            raise ModelError(unknown_choice(f"frame of robot {self.name}", frame, self.frame_names))
        return int(self.model.getFrameId(frame))

    def joint_kind(self, i: int) -> str:
        """``"revolute"`` or ``"prismatic"`` for joint index i (0-based)."""
        return joint_axis(self.model, i + 1)[1]

    # --------------------------------------------------------------------------- numerics
    def check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ModelError(f"{self.name}: q has shape {q.shape}, expected ({self.n},)")
        return q

    def frame_pose(self, q: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) [m] and rotation (3, 3) of ``frame`` at q."""
        fid = self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, self.check_q(q))
        oMf = self.data.oMf[fid]
        return oMf.translation.copy(), oMf.rotation.copy()

    def frame_jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        """LOCAL_WORLD_ALIGNED Jacobian (6, n) of ``frame``: [linear; angular]."""
        fid = self.frame_id(frame)
        q = self.check_q(q)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, fid, LWA).copy()

    def mass_matrix(self, q: np.ndarray, with_armature: bool = False) -> np.ndarray:
        """Joint-space mass matrix M(q) (n, n), symmetric, link side unless asked."""
        M = pin.crba(self.model, self.data, self.check_q(q))
        M = np.triu(M) + np.triu(M, 1).T
        if with_armature:
            M = M + np.diag(self.armature)
        return M

    def bias_forces(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, v) v + g(q) (n,) [N m or N]."""
        return pin.nonLinearEffects(
            self.model, self.data, self.check_q(q), np.asarray(v, dtype=float)
        ).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) (n,) [N m or N]."""
        return pin.computeGeneralizedGravity(self.model, self.data, self.check_q(q)).copy()

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """tau = M(q) a + C(q, v) v + g(q) (n,), link side."""
        return pin.rnea(
            self.model, self.data, self.check_q(q), np.asarray(v, float), np.asarray(a, float)
        ).copy()

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        """Uniform sample inside [q_min + margin, q_max - margin] (n,)."""
        lo, hi = self.limits.q_min + margin, self.limits.q_max - margin
        return rng.uniform(lo, hi)

    # --------------------------------------------------------------------------- backends
    @cached_property
    def casadi(self) -> CasadiTwin:
        """The CasADi symbolic twin (built on first use)."""
        from safemotion.casadi_twin import CasadiTwin

        return CasadiTwin(self.model)

    def mjcf(self, **options: Any) -> str:
        """MuJoCo MJCF text of this robot (see :func:`safemotion.mjcf.to_mjcf`)."""
        from safemotion.mjcf import to_mjcf

        return to_mjcf(self, **options)

    def mujoco_model(self, **options: Any) -> mujoco.MjModel:
        """Compiled MuJoCo model (torque-controlled, 1 kHz by default)."""
        import mujoco

        return mujoco.MjModel.from_xml_string(self.mjcf(**options))


def joint_axis(model: pin.Model, joint_id: int) -> tuple[np.ndarray, str]:
    """Unit axis (3,) in the joint frame and kind (``revolute``/``prismatic``) of a joint."""
    jm = model.joints[joint_id]
    short = jm.shortname()
    unit = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}
    if short in ("JointModelRX", "JointModelRY", "JointModelRZ"):
        return unit[short[-1]], "revolute"
    if short in ("JointModelPX", "JointModelPY", "JointModelPZ"):
        return unit[short[-1]], "prismatic"
    if short == "JointModelRevoluteUnaligned":
        return np.asarray(jm.extract().axis, dtype=float), "revolute"
    if short == "JointModelPrismaticUnaligned":
        return np.asarray(jm.extract().axis, dtype=float), "prismatic"
    raise ModelError(
        f"joint {model.names[joint_id]!r}: type {short} is not supported "
        "(supported: revolute and prismatic 1-DoF joints)"
    )
