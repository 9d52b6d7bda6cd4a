"""The scenario schema (version 1): the pydantic specs of every block, their field types and
the physically sensible ranges they accept (what validates runs in bounded time and memory)."""

from __future__ import annotations

import reprlib
from collections.abc import Mapping
from typing import Annotated, Any, Literal

import numpy as np
import pinocchio as pin
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from safemotion.safety import DEFAULT_CONE_DEG

SCHEMA_VERSION: int = 1
#: Valid ``planner.solver`` values.
PLANNER_SOLVERS: tuple[str, ...] = ("ipopt", "fatrop")
#: Valid ``planner.between_nodes`` values.
BETWEEN_NODES: tuple[str, ...] = ("check", "refine")
#: Valid ``controller.qp_solver`` values.
QP_SOLVERS: tuple[str, ...] = ("daqp", "proxqp", "quadprog")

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


def shown(value: Any, limit: int = 60) -> str:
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
        raise _fail(f"got {shown(value)} (a string)", "a number")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _integer_input(value: Any) -> Any:
    if isinstance(value, bool):
        raise _fail(f"got {value!r} (a boolean)", "an integer")
    if isinstance(value, str):
        raise _fail(f"got {shown(value)} (a string)", "an integer")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _vector_input(n: int, what: str) -> Any:
    def check(value: Any) -> Any:
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if not isinstance(value, (list, tuple)):
            raise _fail(f"got {shown(value)}", f"{what}: a list of {n} numbers")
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
        f"got {shown(value)}",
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
    raise _fail(f"got {shown(value)}", "a list of joint names, or a mapping joint name -> position")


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
    qp_solver: Literal[QP_SOLVERS] = "daqp"  # type: ignore[valid-type]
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
