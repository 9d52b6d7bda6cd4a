"""Points of interest (POIs): robot points that may hit a human, with directional faces.

A POI sits at a frame of a robot model. Its surface is described by :class:`Face` objects:
each has an outward axis in the POI frame, a safety curve (a sharp edge gets a lower curve
than a blunt flange) and an exposure cone. A face is *exposed* when the direction of motion
lies inside its cone, within ``cone_deg`` of the face's world axis -- only then is the face
driven into a human. The safe speed of the POI is the minimum of the exposed faces' curves at
the reflected mass in the direction of motion, and ``+inf`` if no face is exposed.

The exposure cone. A knife edge at 90° (exposed for any cosine > 0) counted a
sideways move that deviates by 0.001° toward the face's axis as a motion *into* the human with
the face's curve, although the face then approaches at 1.7e-5 of the speed: the checker and
the plans disagreed with the scenario's words ("not exposed on the horizontal moves") by
rounding. The cone makes the rule physical: a motion at angle θ from the axis approaches with
the normal speed ``|v| cos θ``; outside the default cone of ``DEFAULT_CONE_DEG`` = 85° that is
below cos 85° = 8.7 % of the speed, i.e. below 0.8 % of the kinetic energy in the face's
normal direction -- a glancing, sliding contact, which is what the non-edge curve of the POI
(an omnidirectional face, if the scenario gives one) is for. ``cone_deg: 90`` restores the
knife edge. The same rule, with the same per-face cosine, is applied by the planner (the
exposure table and the hidden faces' prediction of :mod:`planner.ocp`), the controller
(:func:`qpctrl.wbc.step.poi_safe_speed`, stricter by its grazing margin) and the checker.

Conventions:
    * ``R_world_frame`` [(3, 3)] rotates POI-frame vectors into the world frame
      (``a_world = R @ a_local``).
    * A face is exposed iff ``u . (R a_local) > face.exposure_cos`` with ``u = v / ||v||`` and
      ``exposure_cos = max(cos(cone_deg), EXPOSURE_TOL)``.
    * Below ``ZERO_SPEED_THRESHOLD`` [m/s] the direction of motion is undefined and every face
      counts as exposed (conservative).
    * A face with ``axis=None`` is exposed in every direction (a blunt all-round face).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from safemotion.exceptions import CurveError
from safemotion.safety.curves import SafetyCurve, curve_from_spec

__all__ = ["Face", "POI", "ZERO_SPEED_THRESHOLD", "EXPOSURE_TOL", "DEFAULT_CONE_DEG"]

#: Below this speed ||v|| [m/s] every face counts as exposed (direction undefined).
ZERO_SPEED_THRESHOLD: float = 1e-9
#: Smallest exposure cosine [-]: with ``cone_deg = 90`` a face is exposed iff
#: ``u . a_world > EXPOSURE_TOL`` (a face exactly perpendicular to the motion is not).
EXPOSURE_TOL: float = 1e-9
#: Default half-angle [deg] of a face's exposure cone (module docstring).
DEFAULT_CONE_DEG: float = 85.0


class Face:
    """One face of a point of interest.

    Args:
        axis: Outward axis in the POI frame [(3,)], normalised here; ``None`` for a face that
            is exposed in every direction.
        curve: Safety curve of a contact with this face.
        name: Optional label (e.g. ``"edge"``).
        cone_deg: Half-angle [deg] of the exposure cone around the axis, in (0, 90].

    Raises:
        CurveError: ``axis`` is not a finite 3-vector or has (near) zero length, ``curve``
            is not a :class:`SafetyCurve`, or ``cone_deg`` is outside (0, 90].
    """

    def __init__(
        self,
        axis: ArrayLike | None,
        curve: SafetyCurve,
        name: str = "",
        cone_deg: float = DEFAULT_CONE_DEG,
    ) -> None:
        if not isinstance(curve, SafetyCurve):
            raise CurveError(f"a face needs a SafetyCurve, got {type(curve).__name__}")
        cone = float(cone_deg)
        if not 0.0 < cone <= 90.0:
            raise CurveError(f"face cone_deg must be in (0, 90], got {cone_deg!r}")
        self._curve = curve
        self._name = str(name)
        self._cone_deg = cone
        self._exposure_cos = max(math.cos(math.radians(cone)), EXPOSURE_TOL)
        if axis is None:
            self._axis: np.ndarray | None = None
            return
        try:
            a = np.asarray(axis, dtype=float)
        except (TypeError, ValueError) as exc:
            raise CurveError(f"face axis must be a 3-vector of numbers, got {axis!r}") from exc
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise CurveError(f"face axis must be a finite 3-vector, got {axis!r}")
        norm = float(np.linalg.norm(a))
        if norm < 1e-12:
            raise CurveError(
                f"face axis {a.tolist()} has zero length; give a direction, or axis=None for "
                f"a face exposed in every direction"
            )
        self._axis = a / norm
        self._axis.setflags(write=False)

    @property
    def axis(self) -> np.ndarray | None:
        """Unit outward axis in the POI frame [(3,)], or ``None`` (omnidirectional)."""
        return self._axis

    @property
    def cone_deg(self) -> float:
        """Half-angle [deg] of the exposure cone around the axis."""
        return self._cone_deg

    @property
    def exposure_cos(self) -> float:
        """The face is exposed iff ``cos(angle(motion, world axis)) > exposure_cos`` [-]."""
        return self._exposure_cos

    @property
    def curve(self) -> SafetyCurve:
        """Safety curve of this face."""
        return self._curve

    @property
    def name(self) -> str:
        """Label of the face (may be empty)."""
        return self._name

    @property
    def omnidirectional(self) -> bool:
        """True if the face is exposed in every direction (``axis is None``)."""
        return self._axis is None

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any]) -> Face:
        """Build a face from ``{axis: [x, y, z] | null, curve: {...}, name: str, cone_deg}``.

        Raises:
            CurveError: Missing ``curve``, unknown keys or invalid values.
        """
        if not isinstance(spec, Mapping):
            raise CurveError(f"a face spec must be a mapping, got {type(spec).__name__}")
        keys = ("axis", "curve", "name", "cone_deg")
        extra = sorted(str(k) for k in spec if k not in keys)
        if extra:
            raise CurveError(
                f"face spec has unknown key(s) {', '.join(extra)}; valid keys: {', '.join(keys)}"
            )
        if "curve" not in spec:
            raise CurveError("face spec needs a 'curve'")
        return cls(
            spec.get("axis"),
            curve_from_spec(spec["curve"]),
            name=spec.get("name", ""),
            cone_deg=spec.get("cone_deg", DEFAULT_CONE_DEG),
        )

    def __repr__(self) -> str:
        axis = "None" if self._axis is None else np.array2string(self._axis, precision=4)
        label = f", name={self._name!r}" if self._name else ""
        cone = "" if self._cone_deg == DEFAULT_CONE_DEG else f", cone_deg={self._cone_deg:g}"
        return f"Face(axis={axis}, curve={self._curve.name!r}{label}{cone})"


class POI:
    """A point of interest at a frame of a robot model, with one or more faces.

    Args:
        name: Name of the POI.
        frame: Name of the robot-model frame the POI is attached to.
        faces: Non-empty list of faces.

    Raises:
        CurveError: Empty name/frame, empty face list or a non-Face element.
    """

    def __init__(self, name: str, frame: str, faces: Sequence[Face]) -> None:
        if not isinstance(name, str) or not name:
            raise CurveError(f"a POI needs a non-empty name, got {name!r}")
        if not isinstance(frame, str) or not frame:
            raise CurveError(f"POI {name!r} needs a non-empty frame name, got {frame!r}")
        faces = list(faces)
        if not faces:
            raise CurveError(f"POI {name!r} needs at least one face")
        for i, f in enumerate(faces):
            if not isinstance(f, Face):
                raise CurveError(f"POI {name!r}: face {i} is a {type(f).__name__}, not a Face")
        self._name = name
        self._frame = frame
        self._faces = tuple(faces)
        # (F, 3) local axes; omnidirectional faces get a zero row and are masked separately.
        self._axes = np.array(
            [np.zeros(3) if f.axis is None else f.axis for f in faces], dtype=float
        )
        self._omni = np.array([f.omnidirectional for f in faces], dtype=bool)
        self._exposure_cos = np.array([f.exposure_cos for f in faces], dtype=float)  # (F,)

    @property
    def name(self) -> str:
        """Name of the POI."""
        return self._name

    @property
    def frame(self) -> str:
        """Name of the robot-model frame."""
        return self._frame

    @property
    def faces(self) -> tuple[Face, ...]:
        """The faces."""
        return self._faces

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any]) -> POI:
        """Build a POI from ``{name: str, frame: str, faces: [face spec, ...]}``.

        See :meth:`Face.from_spec` for a face spec.

        Raises:
            CurveError: Missing or unknown keys, or invalid faces.
        """
        if not isinstance(spec, Mapping):
            raise CurveError(f"a POI spec must be a mapping, got {type(spec).__name__}")
        extra = sorted(str(k) for k in spec if k not in ("name", "frame", "faces"))
        if extra:
            raise CurveError(
                f"POI spec has unknown key(s) {', '.join(extra)}; valid keys: faces, frame, name"
            )
        for key in ("name", "frame", "faces"):
            if key not in spec:
                raise CurveError(f"POI spec needs key {key!r}")
        faces = spec["faces"]
        if not isinstance(faces, (list, tuple)):
            raise CurveError(f"POI {spec['name']!r}: 'faces' must be a list")
        return cls(spec["name"], spec["frame"], [Face.from_spec(f) for f in faces])

    # ------------------------------------------------------------------------------------

    def exposed(self, R_world_frame: ArrayLike, v_world: ArrayLike) -> np.ndarray:
        """Which faces are exposed by a motion.

        Args:
            R_world_frame: Orientation of the POI frame in the world [(3, 3)].
            v_world: Velocity of the POI in the world [(3,)] [m/s].

        Returns:
            Boolean mask over the faces [(F,)]. All True if ``||v|| < ZERO_SPEED_THRESHOLD``.
        """
        R = np.asarray(R_world_frame, dtype=float)
        v = np.asarray(v_world, dtype=float)
        if R.shape != (3, 3) or v.shape != (3,):
            raise CurveError(
                f"POI {self._name!r}: expected R (3, 3) and v (3,), got {R.shape} and {v.shape}"
            )
        return self._exposed_series(R[None], v[None])[0]

    def _exposed_series(self, R: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Exposure mask [(T, F)] for R [(T, 3, 3)] and v [(T, 3)]."""
        speed = np.linalg.norm(v, axis=1)  # (T,)
        moving = speed >= ZERO_SPEED_THRESHOLD
        u = np.zeros_like(v)
        u[moving] = v[moving] / speed[moving, None]
        # cos between u and world axis R a:  u . (R a) = (R^T u) . a
        u_local = np.einsum("tji,tj->ti", R, u)  # (T, 3)
        cos = u_local @ self._axes.T  # (T, F)
        return (cos > self._exposure_cos[None, :]) | self._omni[None, :] | ~moving[:, None]

    def safe_speed(
        self, m_u: float, R_world_frame: ArrayLike, v_world: ArrayLike, grazing_cos: float = 0.0
    ) -> float:
        """Safe speed of the POI for a motion.

        Args:
            m_u: Reflected mass [kg] of the robot at the POI in the direction of motion.
            R_world_frame: Orientation of the POI frame in the world [(3, 3)].
            v_world: Velocity of the POI in the world [(3,)] [m/s]; only its direction is
                used (below ``ZERO_SPEED_THRESHOLD`` every face counts as exposed).
            grazing_cos: Also count a face as exposed when the motion's cosine is within this
                margin below the face's ``exposure_cos`` (0: the checker's rule; a controller
                may be stricter).

        Returns:
            ``min`` over exposed faces of ``face.curve(m_u)`` [m/s]; ``inf`` if none is
            exposed.
        """
        v = np.asarray(v_world, dtype=float)
        speed = math.sqrt(float(v @ v))
        if speed < ZERO_SPEED_THRESHOLD:
            return min(float(face.curve(float(m_u))) for face in self._faces)
        return self.safe_speed_along(
            float(m_u), np.asarray(R_world_frame, float), v / speed, grazing_cos
        )

    def safe_speed_along(
        self, m_u: float, R_world_frame: np.ndarray, u_world: np.ndarray, grazing_cos: float = 0.0
    ) -> float:
        """:meth:`safe_speed` for a unit direction of motion ``u_world`` (3,), without input
        checks: the scalar path of the exposure rule of ``_exposed_series``, run every control
        step (a face is exposed when ``cos(angle(R a, u)) = a · (Rᵀ u) > face.exposure_cos −
        grazing_cos``; omnidirectional faces always are)."""
        best = math.inf
        cosines = (self._axes @ (R_world_frame.T @ u_world)).tolist()
        for cos, omni, face in zip(cosines, self._omni.tolist(), self._faces, strict=True):
            if omni or cos > face.exposure_cos - grazing_cos:
                best = min(best, float(face.curve(m_u)))
        return best

    def safe_speed_series(
        self, m_u: ArrayLike, R_world_frame: ArrayLike, v_world: ArrayLike
    ) -> np.ndarray:
        """Vectorised :meth:`safe_speed` over a time series.

        Args:
            m_u: Reflected masses [(T,)] [kg].
            R_world_frame: Orientations of the POI frame [(T, 3, 3)].
            v_world: Velocities of the POI [(T, 3)] [m/s].

        Returns:
            Safe speeds [(T,)] [m/s]; ``inf`` where no face is exposed.

        Raises:
            CurveError: Shapes do not match.
        """
        m = np.asarray(m_u, dtype=float)
        R = np.asarray(R_world_frame, dtype=float)
        v = np.asarray(v_world, dtype=float)
        T = m.shape[0] if m.ndim == 1 else -1
        if m.ndim != 1 or R.shape != (T, 3, 3) or v.shape != (T, 3):
            raise CurveError(
                f"POI {self._name!r}: expected m_u (T,), R (T, 3, 3), v (T, 3); got "
                f"{m.shape}, {R.shape}, {v.shape}"
            )
        mask = self._exposed_series(R, v)  # (T, F)
        out = np.full(T, math.inf)
        cache: dict[int, np.ndarray] = {}
        for j, face in enumerate(self._faces):
            if not mask[:, j].any():
                continue
            key = id(face.curve)
            if key not in cache:
                cache[key] = np.asarray(face.curve(m), dtype=float)
            out = np.where(mask[:, j], np.minimum(out, cache[key]), out)
        return out

    def __repr__(self) -> str:
        faces = ", ".join(repr(f) for f in self._faces)
        return f"POI(name={self._name!r}, frame={self._frame!r}, faces=[{faces}])"
