"""Scenario files: schema (version 1), loader and validation.

A scenario is one YAML file that says which robot does which task, and which of its points
may hit a person with which safety curve. :func:`load_scenario` reads it in two passes and
never writes anything:

1. **schema** (pydantic, every mapping ``extra="forbid"``): keys, types, signs, list lengths
   that do not depend on the robot, exactly one orientation form per waypoint, ...
2. **semantics** (needs the robot): robot name and parameters, frame names, per-joint list
   lengths, curve specs, references from faces to curves and from the sequence to the
   waypoints. No inverse kinematics runs here: reachability is not a schema matter.

Every problem of a pass is collected (not only the first) and reported in one
:class:`~safemotion.exceptions.ScenarioError`, one line per problem::

    <file>: <field.path>: <what is wrong> (expected <what was expected>)

Field paths use dots and ``[i]`` for list items; keys of a name -> value mapping are
path parts (``task.waypoints.2.position``, ``curves.edge_forearm``). Problems of the file
itself use ``line N`` (YAML syntax errors, duplicate keys), ``(file)`` or ``(top level)`` in
place of the field path. Pass 2 runs only when pass 1 found nothing.

What every field means, with its unit, default, range and an example: the documentation's
scenario reference, generated from this schema (types, defaults, the ``_range`` bounds) and
the descriptions of :mod:`safemotion.scenario_doc` (``make docs``). The schema is the one
place a default or a range lives; the loader (``_Loader``) also bounds the file itself:
at most :data:`MAX_FILE_BYTES`, :data:`MAX_DEPTH` levels of nested lists and mappings and
:data:`MAX_NODES` nodes once every alias is expanded (a recursive alias is a problem).
PyYAML has no such limits.
"""

from __future__ import annotations

import difflib
import hashlib
import re
import reprlib
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pinocchio as pin
import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from safemotion.exceptions import (
    CurveError,
    IKError,
    ModelError,
    SafemotionError,
    ScenarioError,
    UrdfError,
)
from safemotion.ik import solve_ik
from safemotion.model import RobotModel
from safemotion.path import TimeLaw
from safemotion.robots import DEFAULT_PARAMS, load_robot, robot_names
from safemotion.robots.urdf import (
    TcpMount,
    Tool,
    UrdfOptions,
    build_example_robot_data,
    build_urdf_robot,
)
from safemotion.safety import DEFAULT_CONE_DEG, POI, Face, SafetyCurve, curve_from_spec

__all__ = [
    "BETWEEN_NODES",
    "PLANNER_SOLVERS",
    "QP_SOLVERS",
    "SCHEMA_VERSION",
    "Scenario",
    "ScenarioSpec",
    "Trocar",
    "load_scenario",
    "load_scenario_dict",
    "scenario_problems",
    "with_absolute_paths",
]

#: The schema version this loader reads.
SCHEMA_VERSION: int = 1
#: Valid ``planner.solver`` values.
PLANNER_SOLVERS: tuple[str, ...] = ("ipopt", "fatrop")
#: Valid ``planner.between_nodes`` values.
BETWEEN_NODES: tuple[str, ...] = ("check", "refine")
#: Valid ``controller.qp_solver`` values.
QP_SOLVERS: tuple[str, ...] = ("proxqp", "quadprog", "daqp")

#: Tolerance of the orthonormality check of a ``rotation`` matrix [-].
ROTATION_TOL: float = 1e-5
#: Consecutive waypoints closer than this [m] make a zero-length segment (a problem).
MIN_SEGMENT_LENGTH: float = 1e-6

# Physically sensible ranges (module docstring, "Ranges"): what the schema accepts is what
# the planners, controllers and the checker can handle in bounded time and memory.
#: Largest coordinate [m] of a world point (waypoints, trocar, tissue): a room around the robot.
POSITION_BOUND: float = 100.0
#: Largest component of a direction before it is normalised (axes, normals, quaternions).
DIRECTION_BOUND: float = 1e3
#: Lowest speed [m/s] a nominal speed or a safety curve may give (0.1 mm/s).
MIN_SPEED: float = 1e-4
#: Reflected masses [kg] over which every safety curve must give at least MIN_SPEED.
CURVE_MASS_RANGE: tuple[float, float] = (0.1, 100.0)
#: Longest nominal cycle [s]: the nominal time law over every segment plus the dwells (the
#: checker samples every trajectory at 1 ms).
MAX_CYCLE_S: float = 600.0
#: Ranges of ``robot.params`` by name ending [SI]: (lowest, highest).
PARAM_RANGES: dict[str, tuple[float, float]] = {
    "_mass": (0.0, 100.0),
    "_length": (0.0, 10.0),
    "_radius": (0.0, 10.0),
    "_height": (-10.0, 10.0),
    "_range": (0.0, 10.0),
    "_velocity": (0.0, 100.0),
    "_acceleration": (0.0, 1e4),
    "_force": (0.0, 1e5),
    "_torque": (0.0, 1e5),
    "l7": (0.0, 10.0),
}

# ----------------------------------------------------------------------------------------
# Field types
# ----------------------------------------------------------------------------------------


def _fail(what: str, expected: str) -> PydanticCustomError:
    """A pydantic error that carries our own "what" and "expected" texts."""
    return PydanticCustomError("safemotion", "{what}", {"what": what, "expected": expected})


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxstring, _REPR.maxlong, _REPR.maxother = 3, 80, 40, 80
_REPR.maxtuple = _REPR.maxlist = _REPR.maxdict = _REPR.maxset = _REPR.maxfrozenset = 4


def _show(value: Any, limit: int = 60) -> str:
    """A short repr of an input value: bounded while it is built (``reprlib``: a few items
    per level, a few levels), never the whole of a large or deeply nested input, then cut
    to ``limit`` characters."""
    try:
        text = _REPR.repr(value)
    except Exception:  # noqa: BLE001 - a message must not fail on a strange value
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _number_input(value: Any) -> Any:
    """Reject booleans and strings before pydantic's (lax) number parsing."""
    if isinstance(value, bool):
        raise _fail(f"got {value!r} (a boolean)", "a number")
    if isinstance(value, str):
        raise _fail(f"got {_show(value)} (a string)", "a number")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _integer_input(value: Any) -> Any:
    if isinstance(value, bool):
        raise _fail(f"got {value!r} (a boolean)", "an integer")
    if isinstance(value, str):
        raise _fail(f"got {_show(value)} (a string)", "an integer")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _vector_input(n: int, what: str) -> Any:
    def check(value: Any) -> Any:
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if not isinstance(value, (list, tuple)):
            raise _fail(f"got {_show(value)}", f"{what}: a list of {n} numbers")
        if len(value) != n:
            raise _fail(f"got {len(value)} numbers", f"{what}: a list of {n} numbers")
        return list(value)

    return BeforeValidator(check)


def _nonzero(value: list[float]) -> list[float]:
    if float(np.linalg.norm(value)) < 1e-12:
        raise _fail("vector has zero length", "a non-zero 3-vector")
    return value


def _name_input(value: Any) -> Any:
    """Names: strings; YAML integer keys (``1:``) become ``"1"``."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return str(value)
    return value


def _names_mapping(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {_name_input(k): v for k, v in value.items()}
    return value


Number = Annotated[float, BeforeValidator(_number_input), Field(allow_inf_nan=False)]
NonNegativeInt = Annotated[int, BeforeValidator(_integer_input), Field(ge=0)]
Text = Annotated[str, Field(min_length=1)]
Name = Annotated[str, BeforeValidator(_name_input), Field(min_length=1)]
Vec3 = Annotated[list[Number], _vector_input(3, "a 3-vector")]


def _in_range(
    lo: float, hi: float, unit: str = "", *, strict_lo: bool = False, integer: bool = False
) -> AfterValidator:
    """Reject a value outside [lo, hi] ((lo, hi] with ``strict_lo``), naming the range."""
    left = "(" if strict_lo else "["
    expected = f"{'an integer' if integer else 'a number'} in {left}{lo:g}, {hi:g}]"
    expected += f" {unit}" if unit else ""

    def check(value: Any) -> Any:
        if (value <= lo if strict_lo else value < lo) or value > hi:
            raise _fail(f"got {value:g}", expected)
        return value

    return AfterValidator(check)


def _range(lo: float, hi: float, unit: str = "", *, strict_lo: bool = False) -> Any:
    """A finite number in [lo, hi] ((lo, hi] with ``strict_lo``) [unit]."""
    return Annotated[Number, _in_range(lo, hi, unit, strict_lo=strict_lo)]


def _int_range(lo: int, hi: int) -> Any:
    return Annotated[int, BeforeValidator(_integer_input), _in_range(lo, hi, integer=True)]


def _vector(bound: float, unit: str, n: int = 3, what: str = "a 3-vector") -> Any:
    """n numbers, each within +-bound."""
    return Annotated[list[_range(-bound, bound, unit)], _vector_input(n, what)]  # type: ignore[misc]


def _joint_list(lo: float, hi: float) -> Any:
    return Annotated[list[_range(lo, hi)], Field(min_length=1)]  # type: ignore[misc]


Quaternion = Annotated[
    list[Annotated[Number, _in_range(-DIRECTION_BOUND, DIRECTION_BOUND)]],
    _vector_input(4, "a quaternion (w, x, y, z)"),
]
Matrix3 = Annotated[list[Vec3], _vector_input(3, "a 3x3 matrix (3 rows)")]
#: A world point [m], each coordinate within +-POSITION_BOUND.
Position = Annotated[
    list[Annotated[Number, _in_range(-POSITION_BOUND, POSITION_BOUND, "m")]],
    _vector_input(3, "a 3-vector"),
]
#: A direction (normalised by the loader), each component within +-DIRECTION_BOUND.
Direction = Annotated[
    list[Annotated[Number, _in_range(-DIRECTION_BOUND, DIRECTION_BOUND)]],
    _vector_input(3, "a 3-vector"),
]
#: Roll, pitch, yaw [rad], each within +-2 pi.
Angles = Annotated[
    list[Annotated[Number, _in_range(-2 * np.pi, 2 * np.pi, "rad")]],
    _vector_input(3, "a 3-vector"),
]
#: A joint limit factor [-].
LimitFactor = Annotated[Number, _in_range(1e-4, 1.0)]


class _Spec(BaseModel):
    """Base of every schema block: unknown keys are errors, values are not re-assigned."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _string_keys(cls, data: Any) -> Any:
        """Non-string keys (YAML ``1:``, ``true:``) are reported as unknown keys by name."""
        if isinstance(data, Mapping) and not all(isinstance(k, str) for k in data):
            return {str(k): v for k, v in data.items()}
        return data


# ----------------------------------------------------------------------------------------
# Schema
# ----------------------------------------------------------------------------------------


class LimitsSpec(_Spec):
    """``robot.limits``: per-joint lists or factors (one of the two per quantity)."""

    v_max: _joint_list(1e-4, 100.0) | None = None  # type: ignore[valid-type]
    a_max: _joint_list(1e-4, 1e4) | None = None  # type: ignore[valid-type]
    tau_max: _joint_list(1e-4, 1e5) | None = None  # type: ignore[valid-type]
    v_scale: LimitFactor | None = None
    a_scale: LimitFactor | None = None
    tau_scale: LimitFactor | None = None


class TcpSpec(_Spec):
    """``robot.tcp`` of a URDF robot: an existing ``frame``, or a new frame ``name`` at
    ``offset`` [m] / ``rpy`` [rad] from a ``link``."""

    frame: Text | None = None
    link: Text | None = None
    offset: _vector(10.0, "m") | None = None  # type: ignore[valid-type]
    rpy: Angles | None = None
    name: Text | None = None

    @model_validator(mode="after")
    def _one_form(self) -> TcpSpec:
        if (self.frame is None) == (self.link is None):
            what = "both frame and link given" if self.frame is not None else "no frame or link"
            raise _fail(
                what,
                "exactly one of frame (an existing frame) or link (a new frame at offset, "
                "rpy from that link)",
            )
        extra = [k for k in ("offset", "rpy", "name") if getattr(self, k) is not None]
        if self.frame is not None and extra:
            raise _fail(
                f"{', '.join(extra)} given with frame",
                "offset, rpy and name only with link (a new frame)",
            )
        return self


class ToolSpec(_Spec):
    """``robot.tool`` of a URDF robot: a cylinder on the TCP mount, its tip the new TCP."""

    mass: _range(0.0, 100.0, "kg")  # type: ignore[valid-type]
    length: _range(0.0, 10.0, "m")  # type: ignore[valid-type]
    com: _vector(10.0, "m") | None = None  # type: ignore[valid-type]
    radius: _range(0.0, 10.0, "m", strict_lo=True) = 0.04  # type: ignore[valid-type]
    frame: Text = "tcp"


def _shaft_input(value: Any) -> Any:
    """``robot.shaft``: ``true`` -> the defaults ({}), ``false`` -> none, or a mapping."""
    if value is None or value is False:
        return None
    if value is True:
        return {}
    if isinstance(value, Mapping):
        return dict(value)
    raise _fail(
        f"got {_show(value)}",
        "true, false or a mapping of shaft and wrist parameters (e.g. {shaft_length: 0.3})",
    )


def _lock_input(value: Any) -> Any:
    """``robot.lock_joints``: a list of names (each locked at 0, or the nearest end of its
    range) or a mapping name -> position."""
    if value is None:
        return None
    if isinstance(value, (list, tuple)):
        names = [_name_input(v) for v in value]
        if len(set(map(str, names))) != len(names):
            raise _fail("a joint is named twice", "each joint once")
        return {n: None for n in names}
    if isinstance(value, Mapping):
        return {_name_input(k): v for k, v in value.items()}
    raise _fail(f"got {_show(value)}", "a list of joint names, or a mapping joint name -> position")


#: ``robot`` fields of a robot described in the scenario (``urdf`` / ``example_robot_data``).
DESCRIBED_ROBOT_FIELDS: tuple[str, ...] = (
    "urdf",
    "example_robot_data",
    "package_dirs",
    "tcp",
    "tool",
    "shaft",
    "lock_joints",
)
_ROBOT_SOURCES = "exactly one of name (a catalogue robot), urdf (a URDF file), example_robot_data"


class RobotSpec(_Spec):
    """``robot``: a catalogue name, a URDF file or an example-robot-data arm; build
    parameters, TCP, tool, shaft, locked joints, home posture, limit overrides."""

    urdf: Text | None = None
    example_robot_data: Text | None = None
    name: Annotated[Text | None, Field(validate_default=True)] = None
    package_dirs: Annotated[list[Text], Field(max_length=32)] | None = None
    tcp: TcpSpec | None = None
    tool: ToolSpec | None = None
    shaft: Annotated[dict[Text, Number] | None, BeforeValidator(_shaft_input)] = None
    lock_joints: Annotated[dict[Text, Number | None] | None, BeforeValidator(_lock_input)] = None
    params: dict[Text, Number] = Field(default_factory=dict)
    q_home: Annotated[list[Number], Field(min_length=1)] | None = None
    with_armature: StrictBool = False
    limits: LimitsSpec = Field(default_factory=LimitsSpec)

    @field_validator("name")
    @classmethod
    def _one_source(cls, v: str | None, info: ValidationInfo) -> str | None:
        given = ["name"] if v is not None else []
        given += [k for k in ("urdf", "example_robot_data") if info.data.get(k) is not None]
        if not given:
            raise _fail(
                "missing required field (no name, urdf or example_robot_data)", _ROBOT_SOURCES
            )
        if len(given) > 1:
            raise _fail(f"{' and '.join(given)} given", _ROBOT_SOURCES)
        return v


class FaceSpec(_Spec):
    """One face of a POI: outward axis in the POI frame (or null) and a curve name."""

    axis: Direction | None = None
    curve: Name
    name: str = ""
    cone_deg: _range(0.0, 90.0, "deg", strict_lo=True) = DEFAULT_CONE_DEG  # type: ignore[valid-type]

    @field_validator("axis")
    @classmethod
    def _axis_nonzero(cls, v: list[float] | None) -> list[float] | None:
        return None if v is None else _nonzero(v)


class POISpec(_Spec):
    """A point of interest: name, robot frame, faces."""

    name: Text
    frame: Text
    faces: Annotated[list[FaceSpec], Field(min_length=1)]


class WaypointSpec(_Spec):
    """A world pose: position and exactly one of ``rpy``, ``rotation``, ``quat_wxyz``."""

    position: Position
    rpy: Angles | None = None
    rotation: Matrix3 | None = None
    quat_wxyz: Quaternion | None = None

    @field_validator("rotation")
    @classmethod
    def _rotation_proper(cls, v: list[list[float]] | None) -> list[list[float]] | None:
        if v is None:
            return None
        R = np.asarray(v, dtype=float)
        err = float(np.max(np.abs(R.T @ R - np.eye(3))))
        det = float(np.linalg.det(R))
        if err > ROTATION_TOL or det <= 0:
            raise _fail(
                f"not a rotation matrix (|R^T R - I| = {err:.2g}, det = {det:.4g})",
                f"an orthonormal 3x3 matrix with determinant +1 (tolerance {ROTATION_TOL:g})",
            )
        return v

    @field_validator("quat_wxyz")
    @classmethod
    def _quat_nonzero(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and float(np.linalg.norm(v)) < 1e-9:
            raise _fail("quaternion has zero norm", "a non-zero quaternion (w, x, y, z)")
        return v

    @model_validator(mode="after")
    def _one_orientation(self) -> WaypointSpec:
        given = [k for k in ("rpy", "rotation", "quat_wxyz") if getattr(self, k) is not None]
        if len(given) != 1:
            what = (
                "no orientation given"
                if not given
                else f"{len(given)} orientation forms given ({', '.join(given)})"
            )
            raise _fail(what, "exactly one of rpy, rotation, quat_wxyz")
        return self

    def rotation_matrix(self) -> np.ndarray:
        """World rotation (3, 3) of the pose, a proper rotation."""
        if self.rpy is not None:
            return np.asarray(pin.rpy.rpyToMatrix(*map(float, self.rpy)), dtype=float)
        if self.quat_wxyz is not None:
            w, x, y, z = np.asarray(self.quat_wxyz, dtype=float) / np.linalg.norm(self.quat_wxyz)
            return np.asarray(pin.Quaternion(w, x, y, z).toRotationMatrix(), dtype=float)
        assert self.rotation is not None
        U, _, Vt = np.linalg.svd(np.asarray(self.rotation, dtype=float))
        return U @ Vt

    def se3(self) -> pin.SE3:
        """The pose as a ``pin.SE3`` (world)."""
        return pin.SE3(self.rotation_matrix(), np.asarray(self.position, dtype=float))


class TaskSpec(_Spec):
    """``task``: waypoints, the sequence that visits them and how to move between them."""

    frame: Text | None = None
    waypoints: Annotated[dict[Name, WaypointSpec], BeforeValidator(_names_mapping)] = Field(
        min_length=2
    )
    sequence: Annotated[list[Name], Field(min_length=2)]
    path: Literal["line", "free"] = "line"
    orientation: Literal["hold", "free"] = "hold"
    nominal_speed: _range(MIN_SPEED, 10.0, "m/s")  # type: ignore[valid-type]
    nominal_acceleration: _range(1e-3, 100.0, "m/s^2")  # type: ignore[valid-type]
    rest_at_waypoints: StrictBool = True
    dwell: _range(0.0, 60.0, "s") = 0.0  # type: ignore[valid-type]
    #: A closed sequence is a cycle: plans return to their first configuration and velocity.
    periodic: StrictBool = True
    #: A segment is complete when the task frame comes within this distance [m] of its end
    #: waypoint (controllers' bookkeeping and the checker's ``finished``).
    arrival_tolerance: _range(1e-6, 0.1, "m") = 1e-3  # type: ignore[valid-type]
    #: ... and within this angle [rad] of its orientation (the checker's ``finished``).
    arrival_rotation_tolerance: _range(1e-6, np.pi, "rad") = 0.05  # type: ignore[valid-type]
    #: The heaviest load at the task frame [kg] (ISO/TS 15066 m_L), in every model's robot.
    payload_kg: _range(0.0, 100.0, "kg") = 0.0  # type: ignore[valid-type]


class DepthRange(_Spec):
    """``trocar.insertion_depth``: ``min < max`` [m]."""

    min: _range(-10.0, 10.0, "m")  # type: ignore[valid-type]
    max: _range(-10.0, 10.0, "m")  # type: ignore[valid-type]

    @model_validator(mode="after")
    def _ordered(self) -> DepthRange:
        if not self.min < self.max:
            raise _fail(f"min = {self.min:g} m is not below max = {self.max:g} m", "min < max")
        return self


class TrocarSpec(_Spec):
    """``trocar``: entry point, shaft line, body-wall stiffness, insertion range."""

    position: Position
    shaft_frame: Text
    shaft_axis: Direction = Field(default_factory=lambda: [0.0, 0.0, 1.0])
    lateral_stiffness: _range(0.0, 1e5, "N/m", strict_lo=True) = 500.0  # type: ignore[valid-type]
    insertion_depth: DepthRange
    #: Body-wall damping against lateral shaft motion in simulation [N s/m].
    lateral_damping: _range(0.0, 1e4, "N s/m") = 5.0  # type: ignore[valid-type]

    @field_validator("shaft_axis")
    @classmethod
    def _axis_nonzero(cls, v: list[float]) -> list[float]:
        return _nonzero(v)


class PlannerSpec(_Spec):
    """``planner``: discretisation and solver settings of the offline planner."""

    nodes_per_segment: _int_range(1, 500) = 20  # type: ignore[valid-type]
    solver: Literal[PLANNER_SOLVERS] = "ipopt"  # type: ignore[valid-type]
    max_iter: _int_range(1, 100_000) = 3000  # type: ignore[valid-type]
    multistart: _int_range(1, 8) = 2  # type: ignore[valid-type]  # see the module docstring
    between_nodes: Literal[BETWEEN_NODES] = "check"  # type: ignore[valid-type]
    #: Free interval lengths [-]: each interval of segment i lasts between T_i / (r N) and
    #: r T_i / N (planner.ocp, "Free interval lengths"); 1: the uniform grid T_i / N.
    interval_ratio: _range(1.0, 10.0, "-") = 2.0  # type: ignore[valid-type]
    #: Radius [m] of the straight-line tube around each segment's line (path: line).
    tube_radius: _range(0.0, 0.1, "m") = 1e-3  # type: ignore[valid-type]
    #: Orientation tolerance [rad] of the held orientation between waypoints.
    orientation_tolerance: _range(0.0, np.pi, "rad") = 5e-3  # type: ignore[valid-type]
    #: Speed margin [-] of the planner's safety constraint: |v| <= (1 - margin) v_safe.
    safety_margin: Annotated[Number, Field(ge=0, lt=1)] = 0.02
    #: Torque margin [-] of the planner's torque limits: |tau| <= (1 - margin) tau_max.
    torque_margin: Annotated[Number, Field(ge=0, lt=1)] = 0.02
    #: Weight [s] of the acceleration regularisation added to the total time.
    regularisation: _range(0.0, 10.0, "s") = 1e-3  # type: ignore[valid-type]
    #: Fraction [-] of the velocity and acceleration limits (and of the safe speed) a plan
    #: leaves to the tracking controller (planner.api.with_control_margin); 0: none.
    control_margin: Annotated[Number, Field(ge=0, lt=1)] = 0.05
    #: Wall-time limit [s] of one start of the OCP's multistart (planner.budget).
    start_time_limit_s: _range(1.0, 86400.0, "s") = 600.0  # type: ignore[valid-type]
    #: Once a start has converged after k iterations and t seconds, every other start ends at
    #: patience × k iterations or patience × t seconds (floors 100 and 60 s; planner.budget).
    start_patience: _range(1.0, 100.0, "-") = 4.0  # type: ignore[valid-type]
    #: Solve the detours a -> b -> a first and start the cycle from them too (plan_ocp).
    block_starts: bool = True


class RcmControlSpec(_Spec):
    """``controller.rcm``: gains of the RCM controllers (``safemotion rcm``), SI units."""

    ee_gain: _range(0.0, 1e4, "1/s", strict_lo=True) = 20.0  # type: ignore[valid-type]
    rcm_gain: _range(0.0, 1e4, "1/s", strict_lo=True) = 100.0  # type: ignore[valid-type]
    joint_bandwidth: _range(0.0, 1e4, "rad/s", strict_lo=True) = 60.0  # type: ignore[valid-type]
    wrist_balance_gain: _range(0.0, 1e4, "1/s") = 2.0  # type: ignore[valid-type]
    posture_gain: _range(0.0, 1e4, "1/s") = 1.0  # type: ignore[valid-type]
    length_scale: _range(0.0, 10.0, "m", strict_lo=True) = 0.05  # type: ignore[valid-type]
    impedance_stiffness: _range(0.0, 1e5, "N/m", strict_lo=True) = 300.0  # type: ignore[valid-type]
    impedance_damping: _range(0.0, 1e4, "N s/m", strict_lo=True) = 40.0  # type: ignore[valid-type]
    impedance_mass: _range(1e-3, 100.0, "kg") = 1.0  # type: ignore[valid-type]
    hybrid_force: _range(0.0, 1e3, "N", strict_lo=True) = 2.0  # type: ignore[valid-type]
    force_gain: _range(0.0, 10.0, "m/(N s)", strict_lo=True) = 0.03  # type: ignore[valid-type]
    force_integral_gain: _range(0.0, 1e3, "m/(N s^2)") = 0.3  # type: ignore[valid-type]
    force_axis: Direction | None = None

    @field_validator("force_axis")
    @classmethod
    def _force_axis_nonzero(cls, v: list[float] | None) -> list[float] | None:
        return None if v is None else _nonzero(v)


class ControllerSpec(_Spec):
    """``controller``: rate and QP solver of the online controller."""

    rate_hz: _range(100.0, 1e4, "Hz") = 1000.0  # type: ignore[valid-type]
    qp_solver: Literal[QP_SOLVERS] = "proxqp"  # type: ignore[valid-type]
    rcm: RcmControlSpec = Field(default_factory=RcmControlSpec)


class ForcePulseSpec(_Spec):
    """``simulation.force_pulse``: an external force [N] on a frame for a while."""

    t: _range(0.0, 3600.0, "s")  # type: ignore[valid-type]
    duration: _range(0.0, 60.0, "s", strict_lo=True)  # type: ignore[valid-type]
    force: _vector(1e4, "N")  # type: ignore[valid-type]
    frame: Text | None = None


class TissueSpec(_Spec):
    """``simulation.tissue``: a compliant tissue surface acting on the tool tip."""

    point: Position
    normal: Direction = Field(default_factory=lambda: [0.0, 0.0, 1.0])
    stiffness: _range(0.0, 1e6, "N/m", strict_lo=True) = 500.0  # type: ignore[valid-type]
    damping: _range(0.0, 1e4, "N s/m") = 5.0  # type: ignore[valid-type]
    frame: Text | None = None

    @field_validator("normal")
    @classmethod
    def _normal_nonzero(cls, v: list[float]) -> list[float]:
        return _nonzero(v)


class SimulationSpec(_Spec):
    """``simulation``: MuJoCo step, margin and disturbances."""

    dt: _range(1e-4, 0.01, "s") = 0.001  # type: ignore[valid-type]
    duration_margin: _range(0.0, 60.0, "s") = 1.0  # type: ignore[valid-type]
    friction: StrictBool = False
    armature: StrictBool = False
    #: Hard stops at the position limits in the simulated robot (MuJoCo joint limits).
    hard_stops: StrictBool = True
    joint_noise_std: _range(0.0, 0.1, "rad or m") = 0.0  # type: ignore[valid-type]
    payload_kg: _range(0.0, 100.0, "kg") = 0.0  # type: ignore[valid-type]
    force_pulse: ForcePulseSpec | None = None
    tissue: TissueSpec | None = None


class ScenarioSpec(_Spec):
    """The whole file, validated against the schema (pass 1); see the module docstring."""

    version: Literal[1] = 1
    name: Annotated[str, Field(pattern=r"^[a-z0-9_]+$", max_length=64)]
    description: str = ""
    seed: NonNegativeInt = 0
    robot: RobotSpec
    curves: Annotated[
        dict[Name, dict[str, Any]], BeforeValidator(_names_mapping), Field(min_length=1)
    ]
    pois: Annotated[list[POISpec], Field(min_length=1)]
    task: TaskSpec
    trocar: TrocarSpec | None = None
    planner: PlannerSpec = Field(default_factory=PlannerSpec)
    controller: ControllerSpec = Field(default_factory=ControllerSpec)
    simulation: SimulationSpec = Field(default_factory=SimulationSpec)


# ----------------------------------------------------------------------------------------
# Result
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True, repr=False)
class Trocar:
    """The trocar of a scenario (remote centre of motion).

    Attributes:
        position: Trocar point in the world [(3,)] [m].
        shaft_frame: Robot frame of the shaft line ``origin + s * shaft_axis``.
        shaft_axis: Unit direction of the shaft line in the shaft frame [(3,)].
        lateral_stiffness: Body-wall stiffness against lateral shaft motion [N/m].
        depth_min: Lowest line coordinate ``s`` of the trocar point [m].
        depth_max: Highest line coordinate ``s`` of the trocar point [m].
    """

    position: np.ndarray
    shaft_frame: str
    shaft_axis: np.ndarray
    lateral_stiffness: float
    depth_min: float
    depth_max: float

    def __repr__(self) -> str:
        p = np.array2string(self.position, precision=4)
        a = np.array2string(self.shaft_axis, precision=4)
        return (
            f"Trocar(position={p}, shaft_frame={self.shaft_frame!r}, shaft_axis={a}, "
            f"depth=[{self.depth_min:g}, {self.depth_max:g}] m, k={self.lateral_stiffness:g})"
        )


PLAN_RELEVANT: tuple[str, ...] = ("robot", "curves", "pois", "task", "trocar")
"""The top-level blocks a Plan depends on (the planner, controller and simulation blocks
change how a plan is made or run, not what it must do)."""


def _diff(a: Any, b: Any, path: str, out: list[str], limit: int = 20) -> None:
    """Append ``path: plan A, scenario B`` for every leaf where ``a`` and ``b`` differ."""
    if len(out) >= limit:
        return
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=str):
            _diff(a.get(key), b.get(key), f"{path}.{key}" if path else str(key), out, limit)
    elif (
        isinstance(a, list)
        and isinstance(b, list)
        and len(a) == len(b)
        and any(isinstance(x, dict | list) for x in a)
    ):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _diff(x, y, f"{path}[{i}]", out, limit)
    elif a != b:
        out.append(f"{path}: plan {_show(a)}, scenario {_show(b)}")


IK_POSTURE_GAIN = 0.05
"""Null-space pull toward q_home in waypoint IK: strong enough to stay on q_home's branch of the
self-motion (an SRS arm has several disjoint ones per pose), weak enough to converge."""


@dataclass(repr=False)
class Scenario:
    """A validated scenario, ready for the planner and the controllers.

    Attributes:
        name: Scenario name.
        path: The file it was read from (None when built from a dict).
        hash: sha256 hex digest of the file's bytes ("" when built from a dict); for a
            robot built from a URDF, of the file's digest and the URDF's
            (:func:`scenario_hash`).
        spec: The validated schema model (planner, controller, simulation settings, ...).
        robot: The robot, built with ``robot.params``; limit overrides and ``q_home``
            applied; carrying ``task.payload_kg`` at the task frame (the model of the
            planner, the controllers and the checker of Plans).
        curves: Safety curves by name.
        pois: Points of interest with their faces.
        task_frame: Frame that visits the waypoints.
        waypoints: World poses of the task frame by waypoint name.
        sequence: Waypoint names in visiting order.
        segments: Consecutive pairs of ``sequence``.
        nominal_speed: Cruise speed along the path [m/s].
        nominal_acceleration: Acceleration to and from the cruise speed [m/s^2].
        with_armature: Reflected mass with rotor inertia (False: link side).
        seed: Seed of all randomness.
        trocar: The trocar, or None.
        q_home: IK seed and posture [(n,)] (``robot.q_home``).
        unloaded_robot: ``robot`` without ``task.payload_kg`` (None: the same robot): the
            robot a simulation starts from (it adds ``simulation.payload_kg``).
    """

    name: str
    path: Path | None
    hash: str
    spec: ScenarioSpec
    robot: RobotModel
    curves: dict[str, SafetyCurve]
    pois: list[POI]
    task_frame: str
    waypoints: dict[str, pin.SE3]
    sequence: list[str]
    segments: list[tuple[str, str]]
    nominal_speed: float
    nominal_acceleration: float
    with_armature: bool
    seed: int
    trocar: Trocar | None = None
    q_home: np.ndarray = field(default_factory=lambda: np.zeros(0))
    unloaded_robot: RobotModel | None = None
    _ik_cache: dict[str, np.ndarray] = field(default_factory=dict, init=False)

    def __repr__(self) -> str:
        return (
            f"Scenario({self.name!r}, robot={self.robot.name!r}, "
            f"sequence={'-'.join(self.sequence)}, pois={[p.name for p in self.pois]}, "
            f"v_nominal={self.nominal_speed:g} m/s, source={str(self.path or '<dict>')!r})"
        )

    @property
    def bare_robot(self) -> RobotModel:
        """The robot without ``task.payload_kg``: what a simulation starts from (it adds
        the load the simulated robot actually carries, ``simulation.payload_kg``)."""
        return self.unloaded_robot if self.unloaded_robot is not None else self.robot

    @property
    def is_cycle(self) -> bool:
        """True when plans must return to their first configuration and velocity: the
        sequence closes (its last waypoint is its first) and ``task.periodic`` is true."""
        return (
            self.spec.task.periodic
            and len(self.sequence) > 2
            and (self.sequence[0] == self.sequence[-1])
        )

    def segment_scenario(self, i: int) -> Scenario:
        """The one-segment scenario of segment ``i`` (:meth:`segments_scenario`)."""
        return self.segments_scenario(i, i + 1)

    def segments_scenario(self, start: int, stop: int) -> Scenario:
        """The scenario of segments ``start`` to ``stop - 1`` (sequence ``[a, ..., b]`` of their
        waypoints; everything else, waypoints, robot, POIs, limits, planner settings, the same;
        ``hash`` "": not a file). A proper part of the sequence is never periodic, even when it
        closes (a detour ``a -> b -> a``): a cycle's restriction to it need not return to its
        first posture, so the part stays a relaxation of the cycle.

        Raises:
            IndexError: not ``0 <= start < stop <= len(segments)``.
        """
        if not 0 <= start < stop <= len(self.segments):
            raise IndexError(f"segments {start}..{stop - 1} of {len(self.segments)}")
        seq = [a for a, _ in self.segments[start:stop]] + [self.segments[stop - 1][1]]
        whole = (start, stop) == (0, len(self.segments))
        task = self.spec.task.model_copy(
            update={"sequence": seq, "periodic": self.spec.task.periodic and whole}
        )
        spec = self.spec.model_copy(update={"task": task})
        return replace(
            self,
            name=f"{self.name}[{'->'.join(seq)}]",
            hash="",
            spec=spec,
            sequence=seq,
            segments=list(self.segments[start:stop]),
        )

    def with_planner(self, **overrides: Any) -> Scenario:
        """A copy whose ``spec.planner`` has ``overrides`` (None values are ignored), validated
        like the file: a bad value raises :class:`ScenarioError` naming ``planner.<field>``.
        ``hash`` stays the file's; Plans record the planner options they were made with."""
        given = {k: v for k, v in overrides.items() if v is not None}
        if not given:
            return self
        try:
            planner = PlannerSpec.model_validate({**self.spec.planner.model_dump(), **given})
        except ValidationError as exc:
            source = f"{self.path or '<dict>'} (command-line override)"
            raise ScenarioError(_pydantic_problems(exc, source, prefix="planner")) from None
        return replace(self, spec=self.spec.model_copy(update={"planner": planner}))

    def plan_relevant_spec(self) -> dict[str, Any]:
        """The parts of the file a Plan depends on (robot, curves, POIs, task, trocar), as
        JSON: stored in every Plan, compared by :meth:`differences_from`. The robot fields a
        catalogue robot leaves unset are left out (its record is what it was before robots
        could be described in the file); a robot built from a URDF adds ``urdf_sha256``, the
        sha256 of the URDF's bytes."""
        out = self.spec.model_dump(mode="json", include=set(PLAN_RELEVANT))
        robot = out["robot"]
        for key in (*DESCRIBED_ROBOT_FIELDS, "name"):
            if robot.get(key) is None:
                robot.pop(key, None)
        if self.robot.source_sha256:
            robot["urdf_sha256"] = self.robot.source_sha256
        if not out["task"].get("payload_kg"):  # likewise, before task.payload_kg existed
            out["task"].pop("payload_kg", None)
        out["task"].pop("arrival_rotation_tolerance", None)  # the checker's, not the plan's
        return out

    def differences_from(self, stored: dict[str, Any]) -> list[str]:
        """Where :meth:`plan_relevant_spec` differs from ``stored`` (a Plan's record), one
        line per dotted field path (``task.waypoints.2.position: plan [..], scenario [..]``);
        empty when they agree."""
        out: list[str] = []
        _diff(stored, self.plan_relevant_spec(), "", out)
        return out

    def mismatch(self, meta: dict[str, Any]) -> list[str]:
        """Why an artifact with metadata ``meta`` was not made for this scenario (empty: it
        was): the recorded ``scenario_spec`` compared field by field, else the recorded
        scenario file sha256, else the artifact records no scenario."""
        stored = meta.get("scenario_spec")
        if isinstance(stored, dict):
            return self.differences_from(stored)
        digest = meta.get("scenario_sha256") or meta.get("scenario_hash")
        if digest:
            if digest == self.hash:
                return []
            return [
                f"made for a scenario file with sha256 {str(digest)[:12]}..., this one is "
                f"{self.hash[:12]}... (the artifact records no fields to compare)"
            ]
        return ["the artifact records no scenario (no scenario_spec, no scenario_sha256)"]

    def segment_names(self) -> list[str]:
        """Names of the segments, ``["1->2", "2->1", ...]``."""
        return [f"{a}->{b}" for a, b in self.segments]

    def segment_direction(self, i: int) -> np.ndarray:
        """Unit vector [(3,)] (world) from the start to the end waypoint of segment ``i``.

        Raises:
            IndexError: ``i`` is not a segment index.
        """
        a, b = self.segments[i]
        d = self.waypoints[b].translation - self.waypoints[a].translation
        return d / np.linalg.norm(d)

    def segment_length(self, i: int) -> float:
        """Straight-line distance [m] between the waypoints of segment ``i``."""
        a, b = self.segments[i]
        return float(np.linalg.norm(self.waypoints[b].translation - self.waypoints[a].translation))

    def waypoint_configuration(self, name: str, q_seed: np.ndarray | None = None) -> np.ndarray:
        """Joint configuration [(n,)] that puts the task frame at a waypoint.

        Inverse kinematics (:func:`safemotion.ik.solve_ik`) from ``q_seed`` (default
        ``q_home``) with a posture pull toward ``q_home``; deterministic (the result for the
        default seed is cached).

        Raises:
            ScenarioError: Unknown waypoint name (lists the valid ones).
            IKError: IK did not converge: the message names the waypoint, its position and
                the frame (invalid input: the command line exits 2).
        """
        if name not in self.waypoints:
            raise ScenarioError(
                [
                    _line(
                        str(self.path or "<dict>"),
                        "task.waypoints",
                        f"unknown waypoint {name!r}",
                        f"one of {', '.join(self.waypoints)}",
                    )
                ]
            )
        if q_seed is None and name in self._ik_cache:
            return self._ik_cache[name].copy()
        seed = self.q_home if q_seed is None else np.asarray(q_seed, dtype=float)
        target = self.waypoints[name]
        try:
            q = solve_ik(
                self.robot,
                target,
                seed,
                frame=self.task_frame,
                q_posture=self.q_home,
                posture_gain=IK_POSTURE_GAIN,
            )
        except IKError as exc:
            p = np.round(target.translation, 4).tolist()
            raise IKError(
                f"waypoint {name!r} (task.waypoints.{name}, position {p} m) is out of reach of "
                f"robot {self.robot.name}: {exc} from "
                f"{'robot.q_home' if q_seed is None else 'the given seed'}"
            ) from None
        if q_seed is None:
            self._ik_cache[name] = q.copy()
        return q

    def rng(self) -> np.random.Generator:
        """A fresh random generator seeded from ``seed`` (same file, same numbers)."""
        return np.random.default_rng(self.seed)


# ----------------------------------------------------------------------------------------
# Problem lines
# ----------------------------------------------------------------------------------------


def _line(source: str, path: str, what: str, expected: str) -> str:
    return f"{source}: {path}: {what} (expected {expected})"


def _path(loc: Sequence[Any]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int) and not isinstance(part, bool):
            out += f"[{part}]"
        elif part == "[key]":
            continue
        else:
            out += f".{part}" if out else str(part)
    return out or "(top level)"


def _unwrap(tp: Any) -> Any:
    """Strip Annotated and Optional from a type annotation."""
    while True:
        origin = typing.get_origin(tp)
        if origin is Annotated:
            tp = typing.get_args(tp)[0]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(args) != 1:
                return tp
            tp = args[0]
        else:
            return tp


def _model_at(loc: Sequence[Any]) -> type[BaseModel] | None:
    """The schema model class at a location of the document, if there is one."""
    tp: Any = ScenarioSpec
    for part in loc:
        tp = _unwrap(tp)
        origin = typing.get_origin(tp)
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            if part not in tp.model_fields:
                return None
            tp = tp.model_fields[part].annotation
        elif origin is list:
            tp = typing.get_args(tp)[0]
        elif origin is dict:
            tp = typing.get_args(tp)[1]
        else:
            return None
    tp = _unwrap(tp)
    return tp if isinstance(tp, type) and issubclass(tp, BaseModel) else None


def _field_type(loc: Sequence[Any]) -> Any:
    """The (unwrapped) annotation of the field at ``loc``, if it is a model field."""
    if not loc:
        return None
    model = _model_at(loc[:-1])
    if model is None or loc[-1] not in model.model_fields:
        return None
    return _unwrap(model.model_fields[loc[-1]].annotation)


def _bound(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


_TYPE_EXPECTED = {
    "float_type": "a number",
    "float_parsing": "a number",
    "int_type": "an integer",
    "int_parsing": "an integer",
    "int_from_float": "an integer",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
    "string_type": "a string",
    "list_type": "a list",
    "tuple_type": "a list",
    "dict_type": "a mapping (key: value)",
    "model_type": "a mapping (key: value)",
    "model_attributes_type": "a mapping (key: value)",
    "finite_number": "a finite number",
    "string_too_short": "a non-empty string",
}


def _describe(err: Mapping[str, Any]) -> tuple[str, str]:
    """(what is wrong, what was expected) for one pydantic error."""
    kind = err["type"]
    ctx = err.get("ctx") or {}
    loc = err["loc"]
    got = f"got {_show(err.get('input'))}"
    if kind == "safemotion":
        return str(ctx["what"]), str(ctx["expected"])
    if kind == "missing":
        return "missing required field", "a value for this required field"
    if kind == "extra_forbidden":
        key = str(loc[-1])
        model = _model_at(loc[:-1])
        if model is None:
            return f"unknown key {key!r}", "only the documented keys"
        valid = list(model.model_fields)
        close = difflib.get_close_matches(key, valid, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        return f"unknown key {key!r}", f"one of {', '.join(valid)}{hint}"
    if kind == "literal_error":
        return got, f"one of {ctx.get('expected', '')}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op, key = {
            "greater_than": (">", "gt"),
            "greater_than_equal": (">=", "ge"),
            "less_than": ("<", "lt"),
            "less_than_equal": ("<=", "le"),
        }[kind]
        kind_text = "an integer" if _field_type(loc) is int else "a number"
        text = f"{kind_text} {op} {_bound(ctx.get(key))}"
        return got, text
    if kind in ("too_short", "too_long"):
        n = ctx.get("actual_length")
        if kind == "too_short":
            return f"got {n} item(s)", f"at least {ctx.get('min_length')} item(s)"
        return f"got {n} item(s)", f"at most {ctx.get('max_length')} item(s)"
    if kind == "string_too_long":
        n = len(err["input"]) if isinstance(err.get("input"), str) else "too many"
        return f"got {n} characters", f"at most {ctx.get('max_length')} characters"
    if kind == "string_pattern_mismatch":
        if tuple(loc) == ("name",):
            return got, "lower-case letters, digits and underscores ([a-z0-9_]+)"
        return got, f"a string matching {ctx.get('pattern')}"
    if "[key]" in loc:
        return f"invalid name {_show(loc[-2] if len(loc) > 1 else '')}", "a string name"
    if kind not in _TYPE_EXPECTED:
        return f"{err.get('msg', kind)}; {got}", "a valid value"
    return got, _TYPE_EXPECTED[kind]


def _pydantic_problems(exc: ValidationError, source: str, prefix: str = "") -> list[str]:
    out = []
    for err in exc.errors(include_url=False):
        what, expected = _describe(err)
        loc = (prefix, *err["loc"]) if prefix else err["loc"]
        out.append(_line(source, _path(loc), what, expected))
    return out


# ----------------------------------------------------------------------------------------
# YAML
# ----------------------------------------------------------------------------------------

#: Largest scenario file read [bytes] (the shipped ones are under 20 KiB).
MAX_FILE_BYTES: int = 1 << 20
#: Deepest nesting of collections in a scenario document, aliases expanded (the schema
#: needs 6: ``task.waypoints.<name>.rotation[i][j]``).
MAX_DEPTH: int = 32
#: Most nodes (scalars and collections) of a scenario document with every alias expanded
#: (the shipped ones have under 1,000).
MAX_NODES: int = 100_000

_STR_TAG = "tag:yaml.org,2002:str"
_MERGE_TAG = "tag:yaml.org,2002:merge"


class _LimitError(yaml.YAMLError):
    """The document exceeds one of the loader's limits (depth, expanded size)."""

    def __init__(self, what: str, expected: str, mark: Any) -> None:
        super().__init__(what)
        self.what, self.expected, self.mark = what, expected, mark


class _Loader(yaml.SafeLoader):
    """SafeLoader with limits, names read as written, ``1e-3`` read as a float, and duplicate
    keys recorded.

    Limits: PyYAML has none (no bound on alias expansion, nesting depth or size; its
    composer recurses once per nesting level), so a 10-line "billion laughs" file (aliases of
    aliases, 9**9 nodes once expanded) or a 2000-deep ``[[[...`` would exhaust memory, time
    or the Python stack further down (pydantic, error messages). The composer therefore
    counts, while it builds the node graph, the nodes of the document with every alias
    expanded (an alias costs the size of the node it names) and the nesting depth (through
    aliases too), and stops at :data:`MAX_NODES` and :data:`MAX_DEPTH`; the file size is
    bounded before parsing (:data:`MAX_FILE_BYTES`).

    Names: a plain mapping key that YAML 1.1 would resolve to a boolean, a number or null
    (``yes:``, ``no:``, ``on:``, ``010:`` (octal 8), ``1_000:``, ``1:30`` (base 60), ``~:``)
    is kept as the text written, and so are such items of ``task.sequence`` and the
    ``curve`` of a face: waypoint ``010`` is ``"010"``, not ``"8"``.
    """

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self.duplicates: list[tuple[str, int]] = []
        self._depth = 0
        self._nodes = 0
        # per composed node: (expanded node count, expanded height); aliases reuse them
        self._sizes: dict[int, tuple[int, int]] = {}
        self._heights: list[int] = [0]

    def _too_deep(self) -> _LimitError:
        return _LimitError(
            f"collections nested deeper than {MAX_DEPTH} levels",
            f"at most {MAX_DEPTH} levels of nested lists and mappings",
            self.get_mark(),
        )

    def fetch_flow_collection_start(self, TokenClass: Any) -> None:  # noqa: N803 - PyYAML's name
        # the scanner looks ahead over every open "[" / "{" (possible simple keys): stop it
        # before the composer's depth count would, or a 2000-deep "[[[" costs a second
        if self.flow_level >= MAX_DEPTH:
            raise self._too_deep()
        super().fetch_flow_collection_start(TokenClass)  # type: ignore[misc]

    def add_indent(self, column: int) -> bool:
        added = bool(super().add_indent(column))  # type: ignore[misc]
        if len(self.indents) > MAX_DEPTH:
            raise self._too_deep()
        return added

    def _charge(self, count: int, height: int, mark: Any) -> None:
        self._nodes += count
        if self._nodes > MAX_NODES:
            raise _LimitError(
                f"the document expands to more than {MAX_NODES} nodes (aliases expanded)",
                f"a scenario of at most {MAX_NODES} nodes; fewer or no aliases",
                mark,
            )
        if self._depth + height > MAX_DEPTH:
            raise _LimitError(
                f"collections nested deeper than {MAX_DEPTH} levels"
                + (" (aliases expanded)" if height else ""),
                f"at most {MAX_DEPTH} levels of nested lists and mappings",
                mark,
            )
        self._heights[-1] = max(self._heights[-1], height)

    def compose_node(self, parent: Any, index: Any) -> Any:
        mark = self.peek_event().start_mark
        if self.check_event(yaml.AliasEvent):
            node = super().compose_node(parent, index)
            if id(node) not in self._sizes:  # the alias names a node still being composed
                raise _LimitError(
                    "an alias inside the collection it names (a recursive structure)",
                    "aliases of complete nodes only",
                    mark,
                )
            count, height = self._sizes[id(node)]
            self._charge(count, height, mark)
            return node
        self._depth += 1
        self._heights.append(0)
        before = self._nodes
        try:
            self._charge(1, 0, mark)
            node = super().compose_node(parent, index)
            height = 1 + self._heights[-1]
        finally:
            self._depth -= 1
            self._heights.pop()
        self._sizes[id(node)] = (self._nodes - before, height)
        self._heights[-1] = max(self._heights[-1], height)
        return node

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == _MERGE_TAG:
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                if key in seen:
                    self.duplicates.append((str(key), key_node.start_mark.line + 1))
                seen.add(key)
            except TypeError:  # unhashable key: SafeLoader reports it
                pass
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _as_written(node: Any) -> None:
    """Retag a plain scalar that YAML 1.1 resolves to a non-string as the string written."""
    if isinstance(node, yaml.ScalarNode) and node.style is None and node.tag != _MERGE_TAG:
        node.tag = _STR_TAG


def _child(node: Any, key: str) -> Any:
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            if isinstance(k, yaml.ScalarNode) and k.value == key:
                return v
    return None


def _names_as_written(root: Any) -> None:
    """Mapping keys everywhere, ``task.sequence`` items and faces' ``curve``: as written."""
    stack, seen = [root], set()
    while stack:
        node = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                _as_written(k)
                stack.append(v)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)
    sequence = _child(_child(root, "task"), "sequence")
    if isinstance(sequence, yaml.SequenceNode):
        for item in sequence.value:
            _as_written(item)
    pois = _child(root, "pois")
    for poi in pois.value if isinstance(pois, yaml.SequenceNode) else []:
        faces = _child(poi, "faces")
        for face in faces.value if isinstance(faces, yaml.SequenceNode) else []:
            curve = _child(face, "curve")
            if curve is not None:
                _as_written(curve)


def _parse_yaml(text: str, source: str) -> tuple[Any, list[str]]:
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None, []
        _names_as_written(node)
        data = loader.construct_document(node)
    except _LimitError as exc:
        where = f"line {exc.mark.line + 1}" if exc.mark is not None else "(file)"
        return None, [_line(source, where, exc.what, exc.expected)]
    except RecursionError:  # pragma: no cover - the depth limit comes first
        return None, [_line(source, "(file)", "nested too deeply", "a flatter document")]
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "(file)"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        detail = f"{problem} at column {mark.column + 1}" if mark is not None else str(problem)
        context, cmark = getattr(exc, "context", None), getattr(exc, "context_mark", None)
        if context:
            detail += f" ({context}" + (
                f" started at line {cmark.line + 1})" if cmark is not None else ")"
            )
        return None, [_line(source, where, f"YAML syntax error: {detail}", "valid YAML")]
    finally:
        loader.dispose()
    problems = [
        _line(source, f"line {ln}", f"duplicate key {key!r}", "each key once per mapping")
        for key, ln in loader.duplicates
    ]
    return data, problems


# ----------------------------------------------------------------------------------------
# Semantic pass
# ----------------------------------------------------------------------------------------


def _frame_hint(robot: RobotModel, name: str) -> str:
    frames = robot.frame_names
    picks = difflib.get_close_matches(name, frames, n=3, cutoff=0.5)
    picks += [robot.tcp_frame, *robot.extra_frames, *frames]
    shown = list(dict.fromkeys(f for f in picks if f in frames))[:6]
    if len(shown) < len(frames):
        shown.append("...")
    return f"a frame of robot {robot.name}, e.g. {', '.join(shown)} ({len(frames)} frames in all)"


class _Semantics:
    """Pass 2: checks that need the robot or cross-references between blocks."""

    def __init__(self, spec: ScenarioSpec, source: str, base_dir: Path) -> None:
        self.spec = spec
        self.source = source
        self.base_dir = base_dir
        self.problems: list[str] = []
        self.robot: RobotModel | None = None
        self.curves: dict[str, SafetyCurve] = {}
        self.pois: list[POI] = []
        self.waypoints: dict[str, pin.SE3] = {}
        self.trocar: Trocar | None = None

    def add(self, path: str, what: str, expected: str) -> None:
        self.problems.append(_line(self.source, path, what, expected))

    def run(self) -> None:
        self.build_robot()
        self.check_curves()
        self.check_pois()
        self.check_task()
        self.check_trocar()
        self.check_simulation()

    # ------------------------------------------------------------------------ robot
    def build_robot(self) -> None:
        rs = self.spec.robot
        robot = self.catalogue_robot() if rs.name is not None else self.described_robot()
        if robot is None:
            return
        # Kept even if the overrides below are wrong, so that frames can still be checked;
        # any problem makes the whole load fail, so a half-applied robot never escapes.
        self.robot = robot
        n = robot.n
        robot_label = rs.name or robot.name
        if rs.q_home is not None:
            q = np.asarray(rs.q_home, dtype=float)
            if q.shape != (n,):
                self.add(
                    "robot.q_home",
                    f"got {len(q)} values",
                    f"{n} joint positions (robot {robot_label} has n = {n} joints)",
                )
            else:
                lo, hi = robot.limits.q_min, robot.limits.q_max
                outside = np.flatnonzero((q < lo) | (q > hi))
                for i in outside:
                    self.add(
                        f"robot.q_home[{i}]",
                        f"{q[i]:g} is outside the limits of joint {robot.joint_names[i]}",
                        f"a value in [{lo[i]:g}, {hi[i]:g}]",
                    )
                if outside.size == 0:
                    robot.q_home = q.copy()
        overrides = self.limit_overrides(robot)
        if overrides:
            try:
                robot.limits = robot.limits.replace(**overrides)
            except ModelError as exc:  # pragma: no cover - values are checked above
                self.add("robot.limits", str(exc), "valid joint limits")

    def described_robot(self) -> RobotModel | None:
        """The robot of ``robot.urdf`` or ``robot.example_robot_data``, or None (problems
        added: the URDF's, at the field they concern)."""
        rs = self.spec.robot
        if rs.params:
            self.add(
                "robot.params",
                "build parameters given for a URDF robot",
                "robot.tool and robot.shaft (robot.params is for catalogue robots)",
            )
            return None
        if rs.shaft and not self.numbers_in_range("robot.shaft", rs.shaft):
            return None
        tcp = None
        if rs.tcp is not None:
            tcp = TcpMount(
                frame=rs.tcp.frame,
                link=rs.tcp.link,
                offset=tuple(rs.tcp.offset or (0.0, 0.0, 0.0)),  # type: ignore[arg-type]
                rpy=tuple(rs.tcp.rpy or (0.0, 0.0, 0.0)),  # type: ignore[arg-type]
                name=rs.tcp.name,
            )
        tool = None
        if rs.tool is not None:
            t = rs.tool
            com = None if t.com is None else tuple(t.com)
            tool = Tool(t.mass, t.length, com, t.radius, t.frame)  # type: ignore[arg-type]
        lim = rs.limits
        options = UrdfOptions(
            package_dirs=tuple(self.base_dir / d for d in rs.package_dirs or ()),
            tcp=tcp,
            tool=tool,
            shaft=rs.shaft,
            lock_joints=dict(rs.lock_joints or {}),
            v_max=lim.v_max,
            a_max=lim.a_max,
            tau_max=lim.tau_max,
        )
        try:
            if rs.urdf is not None:
                return build_urdf_robot(self.base_dir / rs.urdf, options)
            assert rs.example_robot_data is not None
            return build_example_robot_data(rs.example_robot_data, options)
        except UrdfError as exc:
            self.problems.append(f"{self.source}: robot.{exc.field}: {exc}")
        except (ModelError, ValueError, ArithmeticError) as exc:
            where = "robot.urdf" if rs.urdf is not None else "robot.example_robot_data"
            self.problems.append(f"{self.source}: {where}: {exc}")
        return None

    def catalogue_robot(self) -> RobotModel | None:
        """The catalogue robot ``robot.name`` with ``robot.params``, or None (problems added)."""
        rs = self.spec.robot
        assert rs.name is not None
        given = [k for k in DESCRIBED_ROBOT_FIELDS if getattr(rs, k) is not None]
        for k in given:
            self.add(
                f"robot.{k}",
                f"given for the catalogue robot {rs.name}",
                "robot.urdf or robot.example_robot_data in place of robot.name (a catalogue "
                "robot takes robot.params)",
            )
        if given:
            return None
        names = robot_names()
        if rs.name not in names:
            self.add("robot.name", f"unknown robot {rs.name!r}", f"one of {', '.join(names)}")
            return None
        valid = DEFAULT_PARAMS.get(rs.name)
        if valid is not None:
            bad = [k for k in rs.params if k not in valid]
            for k in bad:
                expected = (
                    f"one of {', '.join(sorted(valid))}"
                    if valid
                    else f"no params: robot {rs.name} takes none"
                )
                self.add(
                    f"robot.params.{k}", f"unknown parameter {k!r} of robot {rs.name}", expected
                )
            if bad:
                return None
        if not self.numbers_in_range("robot.params", rs.params):
            return None
        try:
            return load_robot(rs.name, **rs.params)
        except (ModelError, ValueError, ArithmeticError) as exc:
            self.add("robot.params", str(exc), f"parameters that build robot {rs.name}")
            return None

    def numbers_in_range(self, path: str, values: Mapping[str, float]) -> bool:
        """Every value of ``robot.params`` (or ``robot.shaft``) within the range of its name
        ending (PARAM_RANGES)."""
        ok = True
        for key, value in values.items():
            bounds = next((b for end, b in PARAM_RANGES.items() if key.endswith(end)), None)
            if bounds is not None and not bounds[0] <= value <= bounds[1]:
                self.add(
                    f"{path}.{key}",
                    f"got {value:g}",
                    f"a value in [{bounds[0]:g}, {bounds[1]:g}] (SI units)",
                )
                ok = False
        return ok

    def limit_overrides(self, robot: RobotModel) -> dict[str, np.ndarray] | None:
        lim = self.spec.robot.limits
        out: dict[str, np.ndarray] = {}
        ok = True
        for key in ("v_max", "a_max", "tau_max"):
            values = getattr(lim, key)
            scale_key = key.split("_")[0] + "_scale"
            scale = getattr(lim, scale_key)
            if values is not None and scale is not None:
                self.add(
                    f"robot.limits.{scale_key}",
                    f"both {key} and {scale_key} given",
                    f"either a list {key} or a factor {scale_key}, not both",
                )
                ok = False
            elif values is not None:
                if len(values) != robot.n:
                    self.add(
                        f"robot.limits.{key}",
                        f"got {len(values)} values",
                        f"{robot.n} positive numbers (robot {robot.name} has n = {robot.n} joints)",
                    )
                    ok = False
                else:
                    out[key] = np.asarray(values, dtype=float)
            elif scale is not None:
                out[key] = scale * np.asarray(getattr(robot.limits, key), dtype=float)
        return out if ok else None

    def has_frame(self, path: str, frame: str) -> bool:
        if self.robot is None:
            return False
        if frame in self.robot.frame_names:
            return True
        self.add(path, f"unknown frame {frame!r}", _frame_hint(self.robot, frame))
        return False

    # ----------------------------------------------------------------------- curves
    def check_curves(self) -> None:
        for name, cspec in self.spec.curves.items():
            try:
                curve = curve_from_spec(cspec)
            except CurveError as exc:
                self.add(
                    f"curves.{name}", str(exc), "a valid spec of safemotion.safety.curve_from_spec"
                )
                continue
            if self.curve_feasible(name, curve):
                self.curves[name] = curve

    def curve_feasible(self, name: str, curve: SafetyCurve) -> bool:
        """The curve gives at least MIN_SPEED over CURVE_MASS_RANGE (a safe speed <= 0 at a
        reflected mass the robot may have leaves no safe motion: no planner or controller
        can move there)."""
        lo, hi = CURVE_MASS_RANGE
        masses = np.geomspace(lo, hi, 61)
        with np.errstate(all="ignore"):
            speeds = np.array([float(curve(float(m))) for m in masses])
        bad = ~np.isfinite(speeds) | (speeds < MIN_SPEED)
        if not bad.any():
            return True
        k = int(np.flatnonzero(bad)[0])
        self.add(
            f"curves.{name}",
            f"safe speed {speeds[k]:.3g} m/s at a reflected mass of {masses[k]:.3g} kg",
            f"a curve of at least {MIN_SPEED:g} m/s for every reflected mass in "
            f"[{lo:g}, {hi:g}] kg (check scale and offset)",
        )
        return False

    # ------------------------------------------------------------------------- pois
    def check_pois(self) -> None:
        seen: set[str] = set()
        for i, ps in enumerate(self.spec.pois):
            if ps.name in seen:
                self.add(f"pois[{i}].name", f"duplicate POI name {ps.name!r}", "unique names")
            seen.add(ps.name)
            self.has_frame(f"pois[{i}].frame", ps.frame)
            faces: list[Face] = []
            for j, fs in enumerate(ps.faces):
                path = f"pois[{i}].faces[{j}].curve"
                if fs.curve in self.curves:
                    faces.append(
                        Face(fs.axis, self.curves[fs.curve], name=fs.name, cone_deg=fs.cone_deg)
                    )
                elif fs.curve not in self.spec.curves:
                    valid = ", ".join(self.spec.curves)
                    self.add(path, f"unknown curve {fs.curve!r}", f"a name from curves: {valid}")
            if len(faces) == len(ps.faces):
                self.pois.append(POI(ps.name, ps.frame, faces))

    # ------------------------------------------------------------------------- task
    def check_task(self) -> None:
        ts = self.spec.task
        if ts.frame is not None:
            self.has_frame("task.frame", ts.frame)
        self.waypoints = {name: wp.se3() for name, wp in ts.waypoints.items()}
        valid = ", ".join(self.waypoints)
        seq = ts.sequence
        for i, name in enumerate(seq):
            if name not in self.waypoints:
                self.add(
                    f"task.sequence[{i}]",
                    f"unknown waypoint {name!r}",
                    f"a name from task.waypoints: {valid}",
                )
            elif i > 0 and seq[i - 1] == name:
                self.add(
                    f"task.sequence[{i}]",
                    f"waypoint {name!r} repeats the previous one",
                    "a different waypoint than the previous entry",
                )
            elif i > 0 and seq[i - 1] in self.waypoints:
                a, b = self.waypoints[seq[i - 1]], self.waypoints[name]
                dist = float(np.linalg.norm(b.translation - a.translation))
                if dist < MIN_SEGMENT_LENGTH:
                    self.add(
                        f"task.sequence[{i}]",
                        f"waypoints {seq[i - 1]!r} and {name!r} are at the same position",
                        f"consecutive waypoints at least {MIN_SEGMENT_LENGTH:g} m apart",
                    )
        if ts.dwell > 0 and not ts.rest_at_waypoints:
            self.add(
                "task.dwell",
                f"a pause of {ts.dwell:g} s while rest_at_waypoints is false",
                "dwell 0, or rest_at_waypoints: true",
            )
        if all(name in self.waypoints for name in seq):
            self.check_cycle()

    def check_cycle(self) -> None:
        """The nominal cycle (nominal time law over every segment, plus the dwells) is at
        most MAX_CYCLE_S."""
        ts = self.spec.task
        seq = ts.sequence
        moving = sum(
            TimeLaw(
                float(
                    np.linalg.norm(self.waypoints[b].translation - self.waypoints[a].translation)
                ),
                float(ts.nominal_speed),
                float(ts.nominal_acceleration),
            ).duration
            for a, b in zip(seq[:-1], seq[1:], strict=True)
        )
        cycle = moving + float(ts.dwell) * (len(seq) - 2)
        if cycle > MAX_CYCLE_S:
            self.add(
                "task.nominal_speed",
                f"the nominal cycle lasts {cycle:.4g} s ({moving:.4g} s moving at "
                f"nominal_speed {ts.nominal_speed:g} m/s, nominal_acceleration "
                f"{ts.nominal_acceleration:g} m/s^2, plus dwells)",
                f"a nominal cycle of at most {MAX_CYCLE_S:g} s",
            )

    # ----------------------------------------------------------------------- trocar
    def check_trocar(self) -> None:
        tr = self.spec.trocar
        if tr is None:
            return
        self.has_frame("trocar.shaft_frame", tr.shaft_frame)
        axis = np.asarray(tr.shaft_axis, dtype=float)
        self.trocar = Trocar(
            position=np.asarray(tr.position, dtype=float),
            shaft_frame=tr.shaft_frame,
            shaft_axis=axis / np.linalg.norm(axis),
            lateral_stiffness=float(tr.lateral_stiffness),
            depth_min=float(tr.insertion_depth.min),
            depth_max=float(tr.insertion_depth.max),
        )

    # ------------------------------------------------------------------- simulation
    def check_simulation(self) -> None:
        sim, rate = self.spec.simulation, self.spec.controller.rate_hz
        # the controllers run once per simulation step (zero-order hold in between would
        # be a second clock to document and test): the two numbers must agree
        if abs(rate * sim.dt - 1.0) > 1e-9:
            self.add(
                "controller.rate_hz",
                f"{rate:g} Hz with simulation.dt = {sim.dt:g} s (the controllers run once per "
                "simulation step)",
                f"rate_hz = 1 / simulation.dt = {1.0 / sim.dt:g} Hz",
            )
        pulse = sim.force_pulse
        if pulse is not None and pulse.frame is not None:
            self.has_frame("simulation.force_pulse.frame", pulse.frame)


# ----------------------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------------------


def scenario_hash(file_sha256: str, robot: RobotModel) -> str:
    """The scenario's ``hash``: the sha256 of the file's bytes, and for a robot built from a
    URDF (``robot.urdf``, ``robot.example_robot_data``) the sha256 of the file's digest and the
    URDF's, so that editing either makes plans again ("" stays "": not a file)."""
    if not file_sha256 or not robot.source_sha256:
        return file_sha256
    return hashlib.sha256(f"{file_sha256} urdf {robot.source_sha256}".encode()).hexdigest()


def _build(
    data: Any, source: str, path: Path | None, digest: str, base_dir: Path | None = None
) -> Scenario:
    if not isinstance(data, Mapping):
        what = "the document is empty" if data is None else f"got a {type(data).__name__}"
        raise ScenarioError(
            [_line(source, "(top level)", what, "a mapping of scenario fields (name, robot, ...)")]
        )
    try:
        spec = ScenarioSpec.model_validate(dict(data))
    except ValidationError as exc:
        raise ScenarioError(_pydantic_problems(exc, source)) from None
    if base_dir is None:
        base_dir = path.parent if path is not None else Path.cwd()
    sem = _Semantics(spec, source, base_dir)
    sem.run()
    if sem.problems:
        raise ScenarioError(sem.problems)
    assert sem.robot is not None
    unloaded = sem.robot
    task = spec.task
    task_frame = task.frame or unloaded.tcp_frame
    robot = unloaded.with_payload(task_frame, float(task.payload_kg))
    seq = list(task.sequence)
    return Scenario(
        name=spec.name,
        path=path,
        hash=scenario_hash(digest, unloaded),
        spec=spec,
        robot=robot,
        curves=sem.curves,
        pois=sem.pois,
        task_frame=task_frame,
        waypoints=sem.waypoints,
        sequence=seq,
        segments=list(zip(seq[:-1], seq[1:], strict=True)),
        nominal_speed=float(task.nominal_speed),
        nominal_acceleration=float(task.nominal_acceleration),
        with_armature=bool(spec.robot.with_armature),
        seed=int(spec.seed),
        trocar=sem.trocar,
        q_home=np.asarray(robot.q_home, dtype=float).copy(),
        unloaded_robot=unloaded if robot is not unloaded else None,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read, validate and build a scenario file. Writes nothing.

    Args:
        path: The YAML file.

    Returns:
        The scenario.

    Raises:
        ScenarioError: The file cannot be read, is not valid YAML, or fails the schema or
            the semantic checks; ``problems`` holds one line per problem,
            ``<file>: <field.path>: <what is wrong> (expected <what was expected>)``.
    """
    path = Path(path)
    source = str(path)
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ScenarioError(
            [_line(source, "(file)", "no such file", "an existing scenario file")]
        ) from None
    except OSError as exc:
        raise ScenarioError(
            [_line(source, "(file)", f"cannot read: {exc.strerror or exc}", "a readable file")]
        ) from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(
            [
                _line(
                    source,
                    "(file)",
                    f"larger than {MAX_FILE_BYTES} bytes",
                    f"a scenario file of at most {MAX_FILE_BYTES // 1024} KiB",
                )
            ]
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            [_line(source, "(file)", f"not UTF-8 text ({exc.reason})", "a UTF-8 YAML file")]
        ) from None
    data, problems = _parse_yaml(text, source)
    if problems:
        raise ScenarioError(problems)
    return _build(data, source, path, hashlib.sha256(raw).hexdigest())


def load_scenario_dict(
    data: Mapping[str, Any], source: str = "<dict>", base_dir: str | Path | None = None
) -> Scenario:
    """Validate and build a scenario from an already parsed mapping (same checks as a file).

    Args:
        data: The mapping (as ``yaml.safe_load`` of a scenario file would give).
        source: Name used in place of the file name in problem lines.
        base_dir: The folder that relative paths (``robot.urdf``, ``robot.package_dirs``) are
            relative to (default: the working directory).

    Returns:
        The scenario (``path`` None, ``hash`` "").

    Raises:
        ScenarioError: As :func:`load_scenario`.
    """
    return _build(data, source, None, "", None if base_dir is None else Path(base_dir))


def with_absolute_paths(data: Mapping[str, Any], base_dir: str | Path) -> dict[str, Any]:
    """A copy of a scenario mapping whose relative ``robot.urdf`` and ``robot.package_dirs``
    are made absolute against ``base_dir`` (the scenario file's folder): for a mapping that is
    loaded elsewhere (a study's points, :func:`load_scenario_dict` in a worker)."""
    out = dict(data)
    robot = out.get("robot")
    if not isinstance(robot, Mapping):
        return out
    robot = dict(robot)
    base = Path(base_dir)
    if isinstance(robot.get("urdf"), str):
        robot["urdf"] = str(base / robot["urdf"])
    dirs = robot.get("package_dirs")
    if isinstance(dirs, list):
        robot["package_dirs"] = [str(base / d) if isinstance(d, str) else d for d in dirs]
    out["robot"] = robot
    return out


def scenario_problems(path: str | Path) -> list[str]:
    """The problem lines of a scenario file; empty when it is valid.

    Args:
        path: The YAML file.

    Returns:
        One line per problem (see :func:`load_scenario`).
    """
    try:
        load_scenario(path)
    except ScenarioError as exc:
        return list(exc.problems)
    except SafemotionError as exc:  # pragma: no cover - a builder error not caught above
        return [_line(str(path), "(file)", str(exc), "a scenario the library can build")]
    return []
