"""The robot catalogue: ``load_robot(name, **params)``.

| name                 | joints | built from                                               |
|----------------------|--------|----------------------------------------------------------|
| `iiwa14`             | 7      | `iiwa14.yaml` (KUKA LBR iiwa 14 R820) + gripper-like tool |
| `panda`              | 7      | example-robot-data Panda URDF, fingers locked closed      |
| `iiwa14_linear_axis` | 8      | prismatic axis along world y carrying the iiwa14 + tool   |
| `ur5_rcm`            | 8      | example-robot-data UR5 + tool shaft + 2-DoF wrist         |
| `panda_rcm`          | 9      | Panda without hand + the same shaft and wrist             |

Every parameter of an added part (mass, length, ...) has a documented default in
``DEFAULT_PARAMS`` and may be overridden by keyword (scenario field ``robot.params``).

Choices made where no data file gives a value (and why):

* iiwa14 acceleration limits: KUKA publishes none; 10 rad/s^2 on joints 1-4 and 15 rad/s^2 on
  5-7 are typical of what the controller reaches in practice and leave the torque limits as the
  binding constraint in fast motions.
* UR5 acceleration limits: 10 rad/s^2 (UR's published limit is a software setting).
* Shaft and wrist: a 5 mm laparoscopic instrument: 0.40 m shaft of 0.25 kg, l7 = 9 mm
  (the paper's l7 << b), wrist joint limits +-90 deg.
* Armature (rotor inertia reflected through the gear) is listed per robot but off by default
  (paper 1, footnote 1: link-side inertia during impacts).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from safemotion.exceptions import ModelError, unknown_choice
from safemotion.model import JointLimits, RobotModel
from safemotion.robots.build import (
    add_gripper,
    add_shaft_and_wrist,
    data_file,
    find_joint,
    iiwa14_limits,
    iiwa14_model,
    lock_joints,
    urdf_model,
)

# the tool shaft and 2-DoF wrist of paper 2 (lengths m, masses kg, range rad, velocity rad/s,
# acceleration rad/s², torque N m), shared by the trocar robots
SHAFT_AND_WRIST: dict[str, float] = {
    "shaft_length": 0.40,
    "shaft_mass": 0.25,
    "shaft_radius": 0.0025,
    "l7": 0.009,
    "wrist_link_mass": 0.01,
    "jaw_mass": 0.005,
    "wrist_range": 1.5708,
    "wrist_velocity": 3.0,
    "wrist_acceleration": 20.0,
    "wrist_torque": 0.5,
}

DEFAULT_PARAMS: dict[str, dict[str, float]] = {
    "iiwa14": {"tool_mass": 0.9, "tool_length": 0.15, "tool_radius": 0.04},
    "panda": {},
    "iiwa14_linear_axis": {
        "tool_mass": 0.9,
        "tool_length": 0.15,
        "tool_radius": 0.04,
        "carriage_mass": 15.0,
        "axis_range": 1.0,
        "axis_velocity": 1.0,
        "axis_acceleration": 5.0,
        "axis_force": 1000.0,
        "carriage_height": 0.0,
    },
    "ur5_rcm": dict(SHAFT_AND_WRIST),
    "panda_rcm": dict(SHAFT_AND_WRIST),
}

IIWA_ACCEL = np.array([10.0, 10.0, 10.0, 10.0, 15.0, 15.0, 20.0])
IIWA_ARMATURE = np.array([0.4, 0.4, 0.2, 0.2, 0.1, 0.05, 0.05])
PANDA_ARMATURE = np.array([0.1] * 7)
UR5_ARMATURE = np.array([0.2, 0.2, 0.2, 0.05, 0.05, 0.05])
PANDA_HOME = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])
PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]


def _merge(name: str, params: dict[str, Any]) -> dict[str, float]:
    defaults = DEFAULT_PARAMS[name]
    unknown = set(params) - set(defaults)
    if unknown:
        raise ModelError(
            f"robot {name}: unknown parameter(s) {sorted(unknown)}; valid: "
            f"{sorted(defaults) or 'none'}"
        )
    out = dict(defaults)
    out.update({k: float(v) for k, v in params.items()})
    for k, v in out.items():
        if not np.isfinite(v):
            raise ModelError(f"robot {name}: parameter {k} = {v!r} is not a finite number")
        if k.endswith("_mass") and v < 0:
            raise ModelError(f"robot {name}: parameter {k} = {v:g} kg: a mass must be >= 0")
        if k.endswith(_POSITIVE) and v <= 0:
            raise ModelError(f"robot {name}: parameter {k} = {v:g}: it must be > 0")
    return out


# parameter name endings of sizes and limits, which must be positive
_POSITIVE = ("_length", "_radius", "_range", "_velocity", "_acceleration", "_force", "_torque")


def _iiwa_tool(model: pin.Model, j7: int, p: dict[str, float]) -> None:
    flange = model.frames[model.getFrameId("flange")].placement
    add_gripper(model, j7, flange, p["tool_mass"], p["tool_length"], p["tool_radius"])


def build_iiwa14(**params: Any) -> RobotModel:
    p = _merge("iiwa14", params)
    model, j7 = iiwa14_model()
    _iiwa_tool(model, j7, p)
    lim = iiwa14_limits()
    return RobotModel(
        name="iiwa14",
        model=model,
        limits=JointLimits(a_max=IIWA_ACCEL.copy(), **lim),
        q_home=np.asarray(data_file("iiwa14.yaml")["home"], float),
        tcp_frame="tcp",
        armature=IIWA_ARMATURE.copy(),
        params=p,
        description="KUKA LBR iiwa 14 R820 (7-DOF SRS) with a gripper-like tool",
        extra_frames=("flange", "tcp"),
    )


def build_iiwa14_linear_axis(**params: Any) -> RobotModel:
    p = _merge("iiwa14_linear_axis", params)
    model = pin.Model()
    jx = model.addJoint(0, pin.JointModelPY(), pin.SE3.Identity(), "axis_y")
    model.appendBodyToJoint(
        jx,
        pin.Inertia.FromBox(p["carriage_mass"], 0.4, 0.4, 0.1),
        pin.SE3(np.eye(3), np.array([0, 0, -0.05])),
    )
    mount = pin.SE3(np.eye(3), np.array([0, 0, p["carriage_height"]]))
    model, j7 = iiwa14_model(model, jx, mount)
    _iiwa_tool(model, j7, p)
    lim = iiwa14_limits()
    r = p["axis_range"]
    return RobotModel(
        name="iiwa14_linear_axis",
        model=model,
        limits=JointLimits(
            q_min=np.r_[-r, lim["q_min"]],
            q_max=np.r_[r, lim["q_max"]],
            v_max=np.r_[p["axis_velocity"], lim["v_max"]],
            a_max=np.r_[p["axis_acceleration"], IIWA_ACCEL],
            tau_max=np.r_[p["axis_force"], lim["tau_max"]],
        ),
        q_home=np.r_[0.0, data_file("iiwa14.yaml")["home"]],
        tcp_frame="tcp",
        armature=np.r_[0.0, IIWA_ARMATURE],
        params=p,
        description="iiwa14 on a prismatic linear axis along world y (8-DOF, paper 1 sec. V)",
        extra_frames=("flange", "tcp"),
    )


def _panda_limits(n_extra: int = 0, p: dict[str, float] | None = None) -> JointLimits:
    spec = data_file("panda_limits.yaml")
    model = urdf_model("panda_description/urdf/panda.urdf")
    ids = [model.getJointId(j) for j in PANDA_JOINTS]
    qmin = np.array([model.lowerPositionLimit[model.idx_qs[i]] for i in ids])
    qmax = np.array([model.upperPositionLimit[model.idx_qs[i]] for i in ids])
    lim = {
        "q_min": qmin,
        "q_max": qmax,
        "v_max": np.asarray(spec["joint_velocity"], float),
        "a_max": np.asarray(spec["joint_acceleration"], float),
        "tau_max": np.asarray(spec["joint_torque"], float),
    }
    if n_extra:
        assert p is not None
        lim = _append_wrist(lim, p)
    return JointLimits(**lim)


def _append_wrist(lim: dict[str, np.ndarray], p: dict[str, float]) -> dict[str, np.ndarray]:
    w = p["wrist_range"]
    return {
        "q_min": np.r_[lim["q_min"], -w, -w],
        "q_max": np.r_[lim["q_max"], w, w],
        "v_max": np.r_[lim["v_max"], p["wrist_velocity"], p["wrist_velocity"]],
        "a_max": np.r_[lim["a_max"], p["wrist_acceleration"], p["wrist_acceleration"]],
        "tau_max": np.r_[lim["tau_max"], p["wrist_torque"], p["wrist_torque"]],
    }


def build_panda(**params: Any) -> RobotModel:
    p = _merge("panda", params)
    full = urdf_model("panda_description/urdf/panda.urdf")
    model = lock_joints(full, ["panda_finger_joint1", "panda_finger_joint2"], [0.0, 0.0])
    return RobotModel(
        name="panda",
        model=model,
        limits=_panda_limits(),
        q_home=PANDA_HOME.copy(),
        tcp_frame="panda_hand_tcp",
        armature=PANDA_ARMATURE.copy(),
        params=p,
        description="Franka Panda (example-robot-data), fingers locked closed",
        extra_frames=("panda_link8", "panda_hand", "panda_hand_tcp"),
    )


def build_panda_rcm(**params: Any) -> RobotModel:
    p = _merge("panda_rcm", params)
    hand = ("panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_hand_tcp")
    model = urdf_model("panda_description/urdf/panda.urdf", drop_links=hand)
    j7 = find_joint(model, "panda_joint7")
    flange = model.frames[model.getFrameId("panda_link8")].placement
    add_shaft_and_wrist(model, j7, flange, p)
    return RobotModel(
        name="panda_rcm",
        model=model,
        limits=_panda_limits(2, p),
        q_home=np.r_[PANDA_HOME, 0.0, 0.0],
        tcp_frame="ee",
        armature=np.r_[PANDA_ARMATURE, 0.0, 0.0],
        params=p,
        description="Panda without hand + tool shaft + 2-DoF wrist (9 joints, paper 2)",
        extra_frames=("shaft", "wrist", "ee"),
    )


def build_ur5_rcm(**params: Any) -> RobotModel:
    p = _merge("ur5_rcm", params)
    model = urdf_model("ur_description/urdf/ur5_robot.urdf")
    names = [str(model.names[i]) for i in range(1, model.njoints)]
    j6 = find_joint(model, names[-1])
    tool0 = model.frames[model.getFrameId("tool0")].placement
    add_shaft_and_wrist(model, j6, tool0, p)
    q_min = np.array(model.lowerPositionLimit[:6])
    q_max = np.array(model.upperPositionLimit[:6])
    lim = {
        "q_min": q_min,
        "q_max": q_max,
        "v_max": np.array(model.velocityLimit[:6]),
        "a_max": np.full(6, 10.0),
        "tau_max": np.array(model.effortLimit[:6]),
    }
    return RobotModel(
        name="ur5_rcm",
        model=model,
        limits=JointLimits(**_append_wrist(lim, p)),
        q_home=np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0, 0.0, 0.0]),
        tcp_frame="ee",
        armature=np.r_[UR5_ARMATURE, 0.0, 0.0],
        params=p,
        description="UR5 (example-robot-data) + tool shaft + 2-DoF wrist (8 joints, paper 2)",
        extra_frames=("shaft", "wrist", "ee"),
    )


CATALOGUE: dict[str, Callable[..., RobotModel]] = {
    "iiwa14": build_iiwa14,
    "panda": build_panda,
    "iiwa14_linear_axis": build_iiwa14_linear_axis,
    "ur5_rcm": build_ur5_rcm,
    "panda_rcm": build_panda_rcm,
}


def robot_names() -> list[str]:
    """Names of the catalogue robots."""
    return list(CATALOGUE)


def load_robot(name: str, **params: Any) -> RobotModel:
    """Build a catalogue robot; ModelError listing the valid names or parameters otherwise."""
    if name not in CATALOGUE:
        raise ModelError(unknown_choice("robot", name, robot_names()))
    return CATALOGUE[name](**params)
