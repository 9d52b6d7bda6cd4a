"""What a user needs to know about a robot before writing a scenario for it.

* :func:`tool_axis`: which axis of the TCP frame points out of the hand (the approach axis),
  read from the kinematics at the home posture, not from a per-robot table;
* :func:`gripper_down`: the orientation nearest the home posture's with that axis pointing
  down (world -z), and its ``rpy``, the form a scenario's waypoints take;
* :func:`example_robot_data_arm`: an arm of example-robot-data built for inspection, with
  its fingers locked and an acceleration limit left open (a URDF has none: a scenario must
  give ``robot.limits.a_max``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from safemotion.model import RobotModel
from safemotion.robots.urdf import (
    EXAMPLE_ROBOT_DATA,
    MOVABLE_JOINTS,
    UrdfOptions,
    build_example_robot_data,
)

__all__ = [
    "ToolAxis",
    "example_robot_data_arm",
    "example_robot_data_joints",
    "gripper_down",
    "tool_axis",
]

#: A joint origin closer than this to the TCP [m] does not say where the hand points (a TCP
#: placed on the last joint's origin): the joint before it is used.
MIN_LEVER = 0.005

#: rpy angles [rad] this close to a multiple of pi/4 are rounded to it (:func:`gripper_down`).
SNAP_RAD = 1e-3

_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class ToolAxis:
    """The approach axis of a frame.

    Attributes:
        name: ``+x``, ``-x``, ``+y``, ... (in the frame's own coordinates).
        local: The unit vector [(3,)] in the frame.
        world: The same axis in the world at the posture it was read at [(3,)].
    """

    name: str
    local: np.ndarray
    world: np.ndarray


def tool_axis(robot: RobotModel, frame: str | None = None, q: np.ndarray | None = None) -> ToolAxis:
    """The axis of ``frame`` (default: the TCP) that points out of the hand.

    The direction from the nearest joint origin up the chain that is at least
    :data:`MIN_LEVER` from the frame's origin to the frame's origin, at ``q`` (default
    ``q_home``), snapped to the nearest signed axis of the frame. For a TCP at the tip of a
    hand, a flange or a tool shaft this is the direction a gripper closes toward its object.
    """
    frame = frame or robot.tcp_frame
    q = robot.q_home if q is None else robot.check_q(q)
    model, data = robot.model, robot.data
    pin.forwardKinematics(model, data, q)
    p, R = robot.frame_pose(q, frame)
    j = model.frames[robot.frame_id(frame)].parentJoint
    lever = np.zeros(3)
    while j > 0:
        lever = p - data.oMi[j].translation
        if np.linalg.norm(lever) >= MIN_LEVER:
            break
        j = model.parents[j]
    local = R.T @ lever
    if np.linalg.norm(local) < MIN_LEVER:  # pragma: no cover - a TCP at the base
        k, sign = 2, 1.0
    else:
        k = int(np.argmax(np.abs(local)))
        sign = float(np.sign(local[k]))
    axis = np.zeros(3)
    axis[k] = sign
    return ToolAxis(("+" if sign > 0 else "-") + _AXES[k], axis, R @ axis)


def gripper_down(
    robot: RobotModel, frame: str | None = None, q: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The world orientation [(3, 3)] of ``frame`` nearest its orientation at ``q`` (default
    ``q_home``) with its :func:`tool_axis` pointing down, and that orientation's ``rpy``
    [(3,)] (``R = Rz(y) Ry(p) Rx(r)``, the scenario's form). An angle within
    :data:`SNAP_RAD` of a multiple of pi/4 is rounded to it (a home posture a hair off the
    world's axes still gives the round orientation a user would write)."""
    frame = frame or robot.tcp_frame
    q = robot.q_home if q is None else robot.check_q(q)
    _, R0 = robot.frame_pose(q, frame)
    a = tool_axis(robot, frame, q).world
    down = np.array([0.0, 0.0, -1.0])
    c = float(np.clip(a @ down, -1.0, 1.0))
    axis = np.cross(a, down)
    if np.linalg.norm(axis) < 1e-9:
        # pointing down already, or straight up: half a turn about a horizontal axis
        horizontal = np.cross(R0[:, 0], down)
        if np.linalg.norm(horizontal) < 1e-9:
            horizontal = np.array([1.0, 0.0, 0.0])
        axis, angle = horizontal, (0.0 if c > 0 else np.pi)
    else:
        angle = float(np.arctan2(np.linalg.norm(axis), c))
    R = pin.AngleAxis(angle, axis / np.linalg.norm(axis)).matrix() @ R0
    rpy = np.asarray(pin.rpy.matrixToRpy(R), dtype=float)
    round_rpy = np.round(rpy / (np.pi / 4)) * (np.pi / 4)
    near = np.abs(rpy - round_rpy) < SNAP_RAD
    rpy[near] = round_rpy[near]
    rpy[np.abs(rpy) < 1e-9] = 0.0
    rpy[np.abs(rpy + np.pi) < 1e-9] = np.pi  # the same angle, written as users write it
    return np.asarray(pin.rpy.rpyToMatrix(rpy), dtype=float), rpy


def example_robot_data_joints(name: str) -> int:
    """The number of joints of an arm of example-robot-data with its fingers locked (the
    length of the ``robot.limits`` lists of its scenario, before a shaft adds two).

    Raises:
        UrdfError: Unknown name (the valid ones listed).
    """
    import xml.etree.ElementTree as ET

    from safemotion.robots.build import example_robot_data_dir

    arm = EXAMPLE_ROBOT_DATA.get(name)
    if arm is None:  # the builder raises the error that lists the valid names
        build_example_robot_data(name, UrdfOptions())
        raise AssertionError("unreachable")  # pragma: no cover
    root = ET.parse(example_robot_data_dir() / arm.urdf).getroot()
    return sum(
        1
        for j in root.findall("joint")
        if j.get("type") in MOVABLE_JOINTS and j.get("name") not in arm.fingers
    )


def example_robot_data_arm(
    name: str, a_max: float = 1.0, shaft: bool = False, wrist_a_max: float = 1.0
) -> RobotModel:
    """An arm of example-robot-data as ``safemotion robots`` lists it: fingers locked, the
    default TCP, the reference posture; every joint's ``limits.a_max`` is ``a_max`` (a
    placeholder: the URDF has none, a scenario gives ``robot.limits.a_max``). ``shaft``: with
    the trocar robots' tool shaft and 2-DoF wrist (``wrist_a_max`` for its two joints).

    Raises:
        UrdfError: Unknown name (the valid ones listed) or a URDF that does not build.
    """
    n = example_robot_data_joints(name)
    arm = EXAMPLE_ROBOT_DATA[name]
    lock: dict[str, float | None] = {f: None for f in arm.fingers}
    accel = [a_max] * n + ([wrist_a_max] * 2 if shaft else [])
    return build_example_robot_data(
        name, UrdfOptions(lock_joints=lock, a_max=accel, shaft={} if shaft else None)
    )
