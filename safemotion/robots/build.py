"""Building blocks of the catalogue: arms from parameter files and URDFs, tools, axes, wrists.

Everything here produces or extends a pinocchio ``Model``; the three backends are derived from
that model only (see :mod:`safemotion.model`).
"""

from __future__ import annotations

import copy
import sys
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import yaml

from safemotion.exceptions import ModelError


def data_file(name: str) -> Any:
    """Parsed YAML of a reference data file shipped in ``safemotion/data``."""
    with resources.files("safemotion.data").joinpath(name).open("r") as fh:
        return yaml.safe_load(fh)


def example_robot_data_dir() -> Path:
    """Directory of the robots shipped inside the ``example-robot-data`` wheel."""
    candidates = [Path(p) / "cmeel.prefix/share/example-robot-data/robots" for p in sys.path]
    candidates.append(Path(sys.prefix) / "share/example-robot-data/robots")
    for c in candidates:
        if c.is_dir():
            return c
    raise ModelError("example-robot-data is not installed (pip install example-robot-data)")


def _se3(pos: Any, quat_wxyz: Any = (1, 0, 0, 0)) -> pin.SE3:
    w, x, y, z = (float(v) for v in quat_wxyz)
    quat = pin.Quaternion(w, x, y, z)
    quat.normalize()
    return pin.SE3(quat.matrix(), np.asarray(pos, dtype=float))


def add_frame(
    model: pin.Model,
    name: str,
    joint_id: int,
    placement: pin.SE3,
    kind: Any = pin.FrameType.OP_FRAME,
) -> int:
    """Add an operational frame attached to ``joint_id``."""
    parent_frame = 0
    for fid, f in enumerate(model.frames):
        if f.parentJoint == joint_id and f.type == pin.FrameType.JOINT:
            parent_frame = fid
    return int(model.addFrame(pin.Frame(name, joint_id, parent_frame, placement, kind)))


def add_body(model: pin.Model, joint_id: int, inertia: pin.Inertia, placement: pin.SE3) -> None:
    """Rigidly attach an inertia to a joint's link (placement of the body in the joint frame)."""
    model.appendBodyToJoint(joint_id, inertia, placement)


def iiwa14_model(
    parent: pin.Model | None = None, parent_joint: int = 0, mount: pin.SE3 | None = None
) -> tuple[pin.Model, int]:
    """KUKA LBR iiwa 14 R820 from ``iiwa14.yaml`` (every joint about its local z).

    Args:
        parent: model to extend (a new one when None).
        parent_joint: joint the base is mounted on (0: the world).
        mount: placement of the iiwa base in the parent joint frame.

    Returns:
        The model and the id of joint 7.
    """
    spec = data_file("iiwa14.yaml")
    model = parent if parent is not None else pin.Model()
    mount = pin.SE3.Identity() if mount is None else mount
    add_frame(model, "iiwa_base", parent_joint, mount, pin.FrameType.BODY)
    jid = parent_joint
    for k, b in enumerate(spec["bodies"]):
        placement = _se3(b["pos"], b["quat"])
        if k == 0:
            placement = mount * placement
        jid = model.addJoint(jid, pin.JointModelRZ(), placement, b["joint"])
        inertia = pin.Inertia(
            float(b["mass"]), np.asarray(b["com"], float), np.diag(np.asarray(b["inertia"], float))
        )
        add_body(model, jid, inertia, pin.SE3.Identity())
        add_frame(model, b["name"], jid, pin.SE3.Identity(), pin.FrameType.BODY)
    add_frame(model, "flange", jid, _se3(spec["flange"]["pos"]))
    return model, int(jid)


def iiwa14_limits() -> dict[str, np.ndarray]:
    """Datasheet limits of the iiwa 14 (acceleration: our documented choice, see catalogue)."""
    spec = data_file("iiwa14.yaml")
    rng = np.asarray(spec["joint_range"], float)
    return {
        "q_min": -rng,
        "q_max": rng,
        "v_max": np.deg2rad(np.asarray(spec["joint_velocity_deg_s"], float)),
        "tau_max": np.asarray(spec["joint_torque"], float),
    }


def add_gripper(
    model: pin.Model,
    joint_id: int,
    flange: pin.SE3,
    mass: float,
    length: float,
    radius: float,
    tcp_frame: str = "tcp",
    com: np.ndarray | None = None,
) -> None:
    """A gripper-like tool: a solid cylinder along the flange z axis, TCP at its far end.

    Args:
        flange: placement of the flange in the joint frame.
        mass: tool mass [kg]; length: flange to TCP [m]; radius: cylinder radius [m].
        tcp_frame: name of the frame added at the TCP.
        com: centre of mass in the flange frame [(3,)] [m] (default: the cylinder's middle,
            ``length / 2`` along z); the rotational inertia is the cylinder's about it.
    """
    c = np.array([0.0, 0.0, length / 2]) if com is None else np.asarray(com, dtype=float)
    com_placement = flange * pin.SE3(np.eye(3), c)
    add_body(model, joint_id, pin.Inertia.FromCylinder(mass, radius, length), com_placement)
    add_frame(model, tcp_frame, joint_id, flange * pin.SE3(np.eye(3), np.array([0, 0, length])))


def add_shaft_and_wrist(
    model: pin.Model, joint_id: int, mount: pin.SE3, p: dict[str, float]
) -> None:
    """Straight tool shaft plus a 2-DoF wrist, as in the second paper (Fig. 1, eq. 13-17).

    The shaft is rigid and runs along the mount's z axis for ``shaft_length``; frames:
    ``shaft`` (at the mount, z along the shaft), ``wrist`` (shaft tip). Joint ``wrist_q7``
    rotates about the wrist frame's x axis; a link of length ``l7`` along its z axis carries
    joint ``wrist_q8``, again about x (both wrist axes are parallel to the shaft's x axis, as
    in the paper's eq. 13); the end-effector frame ``ee`` sits on the q8 axis (the paper's
    l8 = 0).
    """
    L = p["shaft_length"]
    add_body(
        model,
        joint_id,
        pin.Inertia.FromCylinder(p["shaft_mass"], p["shaft_radius"], L),
        mount * pin.SE3(np.eye(3), np.array([0, 0, L / 2])),
    )
    add_frame(model, "shaft", joint_id, mount)
    wrist = mount * pin.SE3(np.eye(3), np.array([0, 0, L]))
    add_frame(model, "wrist", joint_id, wrist)
    j7 = model.addJoint(joint_id, pin.JointModelRX(), wrist, "wrist_q7")
    l7 = p["l7"]
    add_body(
        model,
        j7,
        pin.Inertia.FromCylinder(p["wrist_link_mass"], 0.003, l7),
        pin.SE3(np.eye(3), np.array([0, 0, l7 / 2])),
    )
    j8 = model.addJoint(
        j7, pin.JointModelRX(), pin.SE3(np.eye(3), np.array([0, 0, l7])), "wrist_q8"
    )
    add_body(
        model,
        j8,
        pin.Inertia.FromCylinder(p["jaw_mass"], 0.003, 0.01),
        pin.SE3(np.eye(3), np.array([0, 0, 0.005])),
    )
    add_frame(model, "ee", j8, pin.SE3.Identity())


def urdf_model(relative_path: str, drop_links: tuple[str, ...] = ()) -> pin.Model:
    """Pinocchio model of a URDF of example-robot-data, without some links (and their joints).

    Visual and collision meshes are irrelevant here: only kinematics and inertia are read.
    """
    path = example_robot_data_dir() / relative_path
    return model_from_urdf_root(ET.parse(path).getroot(), drop_links)


def model_from_urdf_root(root: ET.Element, drop_links: tuple[str, ...] = ()) -> pin.Model:
    """Pinocchio model of a parsed URDF (``<robot>`` element, not modified), without some
    links (and their joints), visual and collision geometry stripped (only kinematics and
    inertia are read)."""
    root = copy.deepcopy(root)
    for link in list(root.findall("link")):
        if link.get("name") in drop_links:
            root.remove(link)
    for joint in list(root.findall("joint")):
        child = joint.find("child")
        if child is not None and child.get("link") in drop_links:
            root.remove(joint)
    for tag in ("visual", "collision"):
        for link in root.findall("link"):
            for el in list(link.findall(tag)):
                link.remove(el)
    return pin.buildModelFromXML(ET.tostring(root, encoding="unicode"))


def lock_joints(model: pin.Model, names: list[str], values: list[float]) -> pin.Model:
    """Reduced model with some joints locked at given positions (inertias merged)."""
    q_ref = pin.neutral(model)
    ids = []
    for name, value in zip(names, values, strict=True):
        jid = find_joint(model, name)
        q_ref[model.idx_qs[jid]] = value
        ids.append(jid)
    return pin.buildReducedModel(model, ids, q_ref)


def find_joint(model: pin.Model, name: str) -> int:
    if not model.existJointName(name):
        raise ModelError(f"joint {name!r} not in model")
    return int(model.getJointId(name))
