"""The 3D view of every run: one self-contained HTML file (``safemotion view``).

:func:`build_view_html` turns a scenario and its artifacts (Plans and Logs, any mix) into one
HTML page that opens offline (``file://``, no network): the robot of each run is animated
on one time axis, side by side (offset along world y, each labelled) or overlaid (every run
after the first as a translucent ghost); the trail of every POI is coloured by the checker's
``‖v‖ / v_safe`` (:func:`safemotion.metrics.series`, the same per-sample ratio every report
number comes from: viridis from 0 to 1, red above ``1 + UNSAFE_TOL``, magenta where the
sample cannot be verified); a panel shows, for the current time, each POI's speed, reflected
mass ``m_u``, safe speed ``v_safe`` and their ratio; on a trocar scenario the trocar point is
drawn and each robot's shaft line (its axis extended beyond the shaft, so that a shaft
leaving the trocar shows).

How the page is made. It is meshcat's viewer (the ``meshcat`` package, 0.3): its three.js
bundle ``main.min.js`` is inlined and the scene is a list of meshcat commands (``SetObject``,
``SetTransform``, ``SetProperty``, ``SetAnimation``), lowered and msgpack-packed exactly as
:class:`meshcat.Visualizer` sends them. We do not go through ``Visualizer.static_html()``,
which asks meshcat's ZMQ/websocket server (a subprocess on local ports) for the scene it was
sent; we write what that server writes for it, with two changes: the commands are decoded
synchronously in order (the server's template ``fetch``-es each one, asynchronously), and a
small script is added for the panel, the labels and the time links. meshcat's own
animation player gives the time slider, play / pause and the speed (controls panel, top
right: Animations); its scene tree toggles each run (Scene → meshcat → runs), and so does a
click on a run's name in the panel. The page opens at ``?t=SECONDS`` or ``#t=SECONDS``
paused at that time (the browser test uses this); otherwise it plays in a loop.

Robots. The catalogue builds its pinocchio models without visual geometry
(:func:`safemotion.robots.build.urdf_model` drops it). For robots built from an
example-robot-data URDF (``panda``, ``panda_rcm``, ``ur5_rcm``) or from a URDF named in the
scenario file (``robot.urdf``, ``robot.example_robot_data``), the URDF's *collision*
meshes (binary STL, about 140 KB for the Panda and 270 KB for the UR5, where the visual
``.dae`` meshes are 11 MB and 6.7 MB) are placed on the links of the same name; each mesh is
stored once in the page and copied for every run. A robot with no mesh (``iiwa14`` and
``iiwa14_linear_axis`` are built from a parameter file) and every part added to a URDF
(gripper-like tool, shaft, wrist) is drawn as cylinders between consecutive joint frames
(and from the last joint to the TCP), a sphere at every joint, and a box for a prismatic
carriage on its rail.

Size. The 1 kHz artifacts are sampled at ``fps`` (default 40 frames per second) for the
animation, the trails and the panel; a trail colour is the largest ratio of the samples the
frame stands for (a short unsafe burst between two frames is not lost). Key frames are
float32 arrays (three.js's flat ``times``/``values`` tracks), not meshcat's per-key dicts. The
page is 0.86 MB of meshcat bundle plus, per run and second of motion, about 2 KB per moving
joint and 3 KB per POI (measured: 1.6 MB for the five runs of ``pick_place_iiwa``, 5-8 s
each; 3.1 MB for ``rcm_ur5``'s five 9-25 s runs with meshes).
"""

from __future__ import annotations

import base64
import html
import json
import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
import umsgpack

with warnings.catch_warnings():  # meshcat imports its ZMQ server, which pyzmq calls deprecated
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat.geometry as g
    from meshcat.commands import SetObject, SetProperty, SetTransform
    from meshcat.path import Path as MeshcatPath

from safemotion.artifacts import Log, Plan
from safemotion.exceptions import SafemotionError
from safemotion.metrics import UNSAFE_TOL, CheckSeries
from safemotion.model import RobotModel
from safemotion.scenario import Scenario
from safemotion_app.report.style import COLOURS
from safemotion_app.report.style import checked as _checked

if TYPE_CHECKING:
    from safemotion_app.compare import Comparison

__all__ = [
    "DEFAULT_FPS",
    "LAYOUTS",
    "Visual",
    "build_view_html",
    "robot_visuals",
    "write_comparison_view",
    "write_view",
]

DEFAULT_FPS = 40.0
"""Frames per second of the animation, the trails and the panel [1/s]."""

LAYOUTS = ("side", "overlay")
"""``side``: one robot per run, offset along world y; ``overlay``: all at the robot's own
place, every run after the first translucent."""

#: Catalogue robots built from an example-robot-data URDF (relative to its ``robots/``).
URDF_OF: dict[str, str] = {
    "panda": "panda_description/urdf/panda.urdf",
    "panda_rcm": "panda_description/urdf/panda.urdf",
    "ur5_rcm": "ur_description/urdf/ur5_robot.urdf",
}

_LINK_RADIUS = 0.05  # [m] cylinders of a robot without meshes
_JOINT_RADIUS = 0.06  # [m] spheres at its joints
_PART_RADIUS = 0.012  # [m] cylinders of parts added to a URDF arm
_SHAFT_RADIUS_MIN = 0.004  # [m] thinner shafts are drawn this thick to be seen
_MARGIN_Y = 0.5  # [m] between two robots side by side
_GHOST_OPACITY = 0.35
_UNVERIFIABLE_RGB = (1.0, 0.0, 1.0)
_UNSAFE_RGB = (0.9, 0.05, 0.05)


# --------------------------------------------------------------------------------------
# Robot geometry
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Visual:
    """One piece of a robot's drawing, rigidly attached to a joint's body.

    Attributes:
        joint: Pinocchio joint index in ``robot.model`` (0: the world).
        placement: Pose of the piece in that joint's frame [(4, 4)]; a cylinder's axis is the
            piece's y axis (three.js convention).
        shape: ``"mesh"``, ``"cylinder"``, ``"sphere"`` or ``"box"``.
        size: Cylinder ``(length, radius)``, sphere ``(radius,)``, box ``(x, y, z)``, mesh
            scale ``(sx, sy, sz)`` [m or -].
        mesh: STL file of a mesh, else None.
    """

    joint: int
    placement: np.ndarray
    shape: str
    size: tuple[float, ...]
    mesh: Path | None = None

    def __repr__(self) -> str:
        what = self.mesh.name if self.mesh is not None else self.shape
        return f"Visual({what}, joint={self.joint}, size={self.size})"


def _se3_matrix(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = translation
    return m


def _segment(joint: int, a: np.ndarray, b: np.ndarray, radius: float) -> Visual | None:
    """A cylinder from ``a`` to ``b`` (points in the joint frame [m]); None when shorter than
    a millimetre."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    length = float(np.linalg.norm(d))
    if length < 1e-3:
        return None
    rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 1.0, 0.0]), d / length).matrix()
    return Visual(
        joint, _se3_matrix(rot, (np.asarray(a) + np.asarray(b)) / 2), "cylinder", (length, radius)
    )


def _urdf_meshes(
    robot: RobotModel, urdf: Path, package_dirs: tuple[Path, ...]
) -> tuple[list[Visual], set[str]]:
    """The URDF's collision meshes (STL) and primitives on the robot's links of the same
    name, and the names of the links found (links the catalogue dropped are left out);
    ``package://`` meshes are looked up in ``package_dirs``."""
    from safemotion.robots.urdf import resolve_mesh

    model = robot.model
    out: list[Visual] = []
    found: set[str] = set()
    for link in ET.parse(urdf).getroot().findall("link"):
        name = link.get("name", "")
        if not model.existFrame(name, pin.FrameType.BODY):
            continue
        frame = model.frames[model.getFrameId(name, pin.FrameType.BODY)]
        for col in link.findall("collision"):
            origin = col.find("origin")
            xyz = _numbers(origin.get("xyz") if origin is not None else None, 0.0)
            rpy = _numbers(origin.get("rpy") if origin is not None else None, 0.0)
            placement = frame.placement.homogeneous @ _se3_matrix(pin.rpy.rpyToMatrix(*rpy), xyz)
            joint = int(frame.parentJoint)
            mesh, box = col.find("geometry/mesh"), col.find("geometry/box")
            cyl, sphere = col.find("geometry/cylinder"), col.find("geometry/sphere")
            if mesh is not None:
                path = resolve_mesh(mesh.get("filename", ""), urdf.parent, package_dirs)
                if path is None or path.suffix.lower() != ".stl":
                    continue
                scale = tuple(_numbers(mesh.get("scale"), 1.0))
                out.append(Visual(joint, placement, "mesh", scale, path))
            elif box is not None:
                out.append(Visual(joint, placement, "box", tuple(_numbers(box.get("size"), 0.0))))
            elif cyl is not None:  # URDF cylinders are along z, three.js's along y
                along_z = _se3_matrix(pin.rpy.rpyToMatrix(np.pi / 2, 0.0, 0.0), np.zeros(3))
                size = (float(cyl.get("length", 0)), float(cyl.get("radius", 0)))
                out.append(Visual(joint, placement @ along_z, "cylinder", size))
            elif sphere is not None:
                out.append(Visual(joint, placement, "sphere", (float(sphere.get("radius", 0)),)))
            else:
                continue
            found.add(name)
    return out, found


def _numbers(text: str | None, default: float) -> np.ndarray:
    """The three numbers of a URDF attribute (``"0 0 1"``), ``default`` when absent."""
    if not text:
        return np.full(3, default)
    return np.array([float(x) for x in text.split()])


def robot_visuals(robot: RobotModel) -> list[Visual]:
    """The pieces that draw ``robot`` (see the module docstring).

    Robots built from a URDF (an example-robot-data one, or the scenario's ``robot.urdf``) get
    its collision meshes and primitives on their links;
    the rest of the robot, and every robot without a visual model, is drawn as cylinders
    between joint frames: for each joint, from its parent joint's origin to its own (in the
    parent's body), spheres at the joints (robots without meshes), from the TCP's joint to
    the TCP, and a box for a prismatic joint carried by the world.

    Args:
        robot: A catalogue robot.

    Returns:
        The pieces, each attached to one joint's body.
    """
    model = robot.model
    urdf_rel = URDF_OF.get(robot.name)
    visuals: list[Visual] = []
    urdf_joints: set[str] = set()
    urdf, package_dirs = robot.urdf_path, robot.package_dirs  # a robot of the scenario file
    if urdf is None and urdf_rel is not None:
        from safemotion.robots.build import example_robot_data_dir

        urdf = example_robot_data_dir() / urdf_rel
        package_dirs = (example_robot_data_dir().parent.parent,)  # holds example-robot-data
    if urdf is not None:
        meshes, _ = _urdf_meshes(robot, urdf, package_dirs)
        visuals += meshes
        if meshes:  # a URDF without collision geometry is drawn as cylinders
            urdf_joints = {j.get("name", "") for j in ET.parse(urdf).getroot().findall("joint")}
    has_meshes = bool(visuals)
    radius = _PART_RADIUS if has_meshes else _LINK_RADIUS
    shaft_r = max(float(robot.params.get("shaft_radius", 0.0)), _SHAFT_RADIUS_MIN)
    for j in range(1, model.njoints):
        name = str(model.names[j])
        parent = int(model.parents[j])
        placement = model.jointPlacements[j]
        if name in urdf_joints:
            continue
        if robot.joint_kind(j - 1) == "prismatic" and parent == 0:
            visuals.append(
                Visual(
                    j, _se3_matrix(np.eye(3), np.array([0.0, 0.0, -0.05])), "box", (0.4, 0.4, 0.1)
                )
            )
            lo, hi = float(robot.limits.q_min[j - 1]), float(robot.limits.q_max[j - 1])
            axis = np.abs(_axis(model, j))
            size = 0.1 + (hi - lo + 0.4) * axis
            centre = placement.translation + (lo + hi) / 2 * (placement.rotation @ _axis(model, j))
            visuals.append(
                Visual(0, _se3_matrix(np.eye(3), centre + [0, 0, -0.12]), "box", tuple(size))
            )
            continue
        r = shaft_r if name.startswith("wrist_q") else radius
        seg = _segment(parent, np.zeros(3), placement.translation, r)
        if seg is not None:
            visuals.append(seg)
        if not has_meshes:
            visuals.append(Visual(j, np.eye(4), "sphere", (_JOINT_RADIUS,)))
    tcp = model.frames[robot.frame_id(robot.tcp_frame)]
    tool_r = float(robot.params.get("tool_radius", radius))
    seg = _segment(int(tcp.parentJoint), np.zeros(3), tcp.placement.translation, tool_r)
    added_tool = "tool_length" in robot.params  # a tool the catalogue or the scenario added
    if seg is not None and (added_tool or str(model.names[tcp.parentJoint]) not in urdf_joints):
        visuals.append(seg)  # (the URDF's own hand is a mesh)
    return visuals


def _axis(model: pin.Model, j: int) -> np.ndarray:
    from safemotion.model import joint_axis

    return joint_axis(model, j)[0]


# --------------------------------------------------------------------------------------
# Sampling the runs
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Frames:
    """One run sampled at the animation's frames (K frames)."""

    label: str
    t: np.ndarray  # (K,) [s]
    joint_poses: np.ndarray  # (K, njoints, 4, 4) world poses of the joints (0: the world)
    poi_positions: dict[str, np.ndarray]  # name -> (K, 3) [m]
    ratio_max: dict[str, np.ndarray]  # name -> (K,) largest ratio within each frame
    speed: dict[str, np.ndarray]
    m_u: dict[str, np.ndarray]
    v_safe: dict[str, np.ndarray]
    ratio: dict[str, np.ndarray]
    shaft_pose: np.ndarray | None  # (K, 4, 4)
    rcm_error: np.ndarray | None  # (K,) [m]


def _window_max(t_samples: np.ndarray, values: np.ndarray, t_frames: np.ndarray) -> np.ndarray:
    """Largest value of the samples each frame stands for (NaN if any of them is NaN)."""
    if len(t_frames) == 1:
        edges = np.array([0], dtype=np.intp)
    else:
        mids = (t_frames[1:] + t_frames[:-1]) / 2
        edges = np.r_[0, np.searchsorted(t_samples, mids)].astype(np.intp)
    edges = np.minimum(edges, len(values) - 1)
    edges = np.maximum.accumulate(edges)
    nan = np.isnan(values)
    filled = np.where(nan, np.inf, values)
    out = np.maximum.reduceat(filled, edges)
    return np.where(np.isinf(out) & (out > 0), np.nan, out)


def _nearest(t_samples: np.ndarray, values: np.ndarray, t_frames: np.ndarray) -> np.ndarray:
    i = np.clip(np.searchsorted(t_samples, t_frames), 1, len(t_samples) - 1)
    left = t_frames - t_samples[i - 1] <= t_samples[i] - t_frames
    return values[np.where(left, i - 1, i)]


def _sample(scenario: Scenario, label: str, s: CheckSeries, fps: float) -> _Frames:
    robot = scenario.robot
    t0, t1 = float(s.t[0]), float(s.t[-1])
    k = max(1, int(math.floor((t1 - t0) * fps + 1e-9)) + 1)
    t = t0 + np.arange(k) / fps
    if t[-1] < t1 - 1e-9:
        t = np.r_[t, t1]
    q = np.column_stack([np.interp(t, s.t, s.q[:, j]) for j in range(robot.n)])
    model, data = robot.model, robot.model.createData()
    poses = np.empty((len(t), model.njoints, 4, 4))
    fids = {p.name: robot.frame_id(p.frame) for p in scenario.pois}
    poi_pos = {name: np.empty((len(t), 3)) for name in fids}
    trocar = scenario.trocar
    shaft_id = robot.frame_id(trocar.shaft_frame) if trocar is not None else None
    shaft = np.empty((len(t), 4, 4)) if trocar is not None else None
    for i, qi in enumerate(q):
        pin.forwardKinematics(model, data, qi)
        pin.updateFramePlacements(model, data)
        for j in range(model.njoints):
            poses[i, j] = data.oMi[j].homogeneous
        for name, fid in fids.items():
            poi_pos[name][i] = data.oMf[fid].translation
        if shaft is not None and shaft_id is not None:
            shaft[i] = data.oMf[shaft_id].homogeneous
    by = {p.name: p for p in s.pois}
    rcm = None
    if s.rcm_lateral_error is not None:
        rcm = _nearest(s.t, s.rcm_lateral_error, t)
    return _Frames(
        label=label,
        t=t,
        joint_poses=poses,
        poi_positions=poi_pos,
        ratio_max={n: _window_max(s.t, by[n].ratio, t) for n in fids},
        speed={n: _nearest(s.t, by[n].speed, t) for n in fids},
        m_u={n: _nearest(s.t, by[n].m_u, t) for n in fids},
        v_safe={n: _nearest(s.t, by[n].v_safe, t) for n in fids},
        ratio={n: _nearest(s.t, by[n].ratio, t) for n in fids},
        shaft_pose=shaft,
        rcm_error=rcm,
    )


def ratio_colours(ratio: np.ndarray) -> np.ndarray:
    """RGB in [0, 1] per sample [(T, 3)]: viridis over ``[0, 1]``, red above
    ``1 + UNSAFE_TOL``, magenta for NaN (unverifiable)."""
    from matplotlib import colormaps

    r = np.asarray(ratio, dtype=float)
    rgb = np.asarray(colormaps["viridis"](np.clip(np.nan_to_num(r, nan=0.0), 0.0, 1.0)))[:, :3]
    rgb[np.nan_to_num(r, nan=0.0) > 1.0 + UNSAFE_TOL] = _UNSAFE_RGB
    rgb[np.isnan(r)] = _UNVERIFIABLE_RGB
    return rgb


# --------------------------------------------------------------------------------------
# The page
# --------------------------------------------------------------------------------------


def _colour(label: str, k: int) -> tuple[float, float, float]:
    """The run's colour: the report's (:data:`safemotion_app.report.style.COLOURS`), lightened so
    that a black one shows on the dark background."""
    from matplotlib import colormaps
    from matplotlib.colors import to_rgb

    base = COLOURS.get(label) or colormaps["tab10"](k % 10)
    rgb = np.asarray(to_rgb(base))
    return tuple(float(x) for x in 0.55 * rgb + 0.45 * np.ones(3))  # type: ignore[return-value]


def _hex(rgb: Sequence[float]) -> int:
    r, g, b = (int(round(255 * min(max(x, 0.0), 1.0))) for x in rgb)
    return (r << 16) | (g << 8) | b


def _node(label: str) -> str:
    return label.replace("/", "_") or "run"


class _Scene:
    """The meshcat commands of the page, and the mesh copies the page script makes."""

    def __init__(self) -> None:
        self.commands: list[Any] = []
        self.copies: list[dict[str, Any]] = []  # {path, mesh, colour, opacity}
        self.meshes: dict[Path, str] = {}

    def set_object(self, path: tuple[str, ...], obj: Any) -> None:
        self.commands.append(SetObject(obj, path=MeshcatPath(path)))

    def set_transform(self, path: tuple[str, ...], matrix: np.ndarray) -> None:
        self.commands.append(SetTransform(np.asarray(matrix, dtype=float), MeshcatPath(path)))

    def set_property(self, path: tuple[str, ...], key: str, value: Any) -> None:
        self.commands.append(SetProperty(key, value, MeshcatPath(path)))

    def mesh_copy(self, path: tuple[str, ...], stl: Path, colour: int, opacity: float) -> None:
        """A copy of the STL mesh ``stl`` at ``path`` (stored once under ``/meshcat/library``)."""
        if stl not in self.meshes:
            key = f"m{len(self.meshes)}"
            self.meshes[stl] = key
            self.set_object(
                ("meshcat", "library", key),
                g.Mesh(_StlGeometry(stl), g.MeshPhongMaterial(color=0xFFFFFF)),
            )
        self.copies.append(
            {"path": list(path), "mesh": self.meshes[stl], "colour": colour, "opacity": opacity}
        )

    def packed(self) -> list[str]:
        return [
            base64.b64encode(umsgpack.packb(c.lower(), force_float_precision="single")).decode()
            for c in self.commands
        ]


class _StlGeometry(g.Geometry):  # type: ignore[misc]
    """An STL file as meshcat geometry, lowered as ``_meshfile_geometry`` (meshcat's
    ``StlMeshGeometry`` lowers to ``_meshfile``, which its bundle warns is deprecated)."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.data = umsgpack.Ext(0x12, Path(path).read_bytes())  # Uint8Array

    def lower(self, object_data: Any) -> dict[str, Any]:
        return {"type": "_meshfile_geometry", "uuid": self.uuid, "format": "stl", "data": self.data}


def _material(colour: int, opacity: float) -> Any:
    return g.MeshPhongMaterial(color=colour, opacity=opacity, transparent=opacity < 1)


def _draw_robot(
    scene: _Scene,
    root: tuple[str, ...],
    robot: RobotModel,
    visuals: list[Visual],
    colour: int,
    opacity: float,
) -> None:
    for k, v in enumerate(visuals):
        path = (*root, _joint_node(robot, v.joint), f"v{k}")
        scale = np.diag([*v.size, 1.0]) if v.shape == "mesh" else np.eye(4)
        scene.set_transform(path, v.placement @ scale)
        if v.shape == "mesh" and v.mesh is not None:
            scene.mesh_copy((*path, "<object>"), v.mesh, colour, opacity)
            continue
        if v.shape == "cylinder":
            geom: Any = g.Cylinder(v.size[0], v.size[1])
        elif v.shape == "sphere":
            geom = g.Sphere(v.size[0])
        else:
            geom = g.Box(list(v.size))
        scene.set_object(path, g.Mesh(geom, _material(colour, opacity)))


def _joint_node(robot: RobotModel, j: int) -> str:
    return "world" if j == 0 else str(robot.model.names[j])


def _track(name: str, jstype: str, times: np.ndarray, values: np.ndarray) -> dict[str, Any]:
    """A three.js keyframe track in its flat form (``times``, ``values``), as float32
    arrays (msgpack extension 0x17, which meshcat's bundle decodes to a Float32Array)."""

    def f32(x: np.ndarray) -> Any:
        return umsgpack.Ext(0x17, np.ascontiguousarray(x, dtype="<f4").tobytes())

    return {"name": f".{name}", "type": jstype, "times": f32(times), "values": f32(values.ravel())}


class _Animation:
    """meshcat's ``set_animation`` command with flat float32 tracks (meshcat's
    :class:`meshcat.animation.Animation` lowers every key to a dict of Python floats,
    about 8 times larger)."""

    def __init__(self, duration: float) -> None:
        self.duration = duration
        self.clips: list[dict[str, Any]] = []

    def add(self, path: tuple[str, ...], t: np.ndarray, poses: np.ndarray) -> None:
        """Animate ``path`` through ``poses`` [(K, 4, 4)] at times ``t`` [s], held to the end."""
        if t[-1] < self.duration - 1e-9:
            t = np.r_[t, self.duration]
            poses = np.concatenate([poses, poses[-1:]])
        pos = poses[:, :3, 3]
        quat = np.array([pin.Quaternion(m[:3, :3]).coeffs() for m in poses])  # x, y, z, w
        # the shortest way between consecutive keys
        for i in range(1, len(quat)):
            if np.dot(quat[i], quat[i - 1]) < 0:
                quat[i] = -quat[i]
        self.clips.append(
            {
                "path": "/" + "/".join(path),
                "clip": {
                    "fps": 1.0,  # times are in seconds
                    "name": "default",
                    "tracks": [
                        _track("position", "vector3", t, pos),
                        _track("quaternion", "quaternion", t, quat),
                    ],
                },
            }
        )

    def lower(self) -> dict[str, Any]:
        return {
            "type": "set_animation",
            "animations": self.clips,
            "options": {"play": True, "repetitions": float("inf")},
            "path": "",
        }


def _json_series(x: np.ndarray) -> list[Any]:
    """Four significant digits; NaN -> null, inf -> "inf" (JSON has neither)."""
    out: list[Any] = []
    for v in np.asarray(x, dtype=float):
        if math.isnan(v):
            out.append(None)
        elif math.isinf(v):
            out.append("inf" if v > 0 else "-inf")
        else:
            out.append(float(f"{v:.4g}"))
    return out


def _draw_trails(scene: _Scene, node: str, f: _Frames, offset: np.ndarray) -> list[dict[str, Any]]:
    """The POI trails of one run, coloured by the checker's ratio (the page grows them with
    the time); where passes overlap (down and back up the same line) the samples at half the
    safe speed or more are drawn again over the others, and the unsafe ones larger over
    everything (the page draws trails without depth test, in this order: never hidden by a
    robot). Returns the page's trail entries (scene path, frames each point stands for)."""
    trails: list[dict[str, Any]] = []
    for name, pos in f.poi_positions.items():
        xyz = (pos + offset).T.astype(np.float32)
        worst = f.ratio_max[name]
        col = ratio_colours(worst).T.astype(np.float32)
        trail = ("meshcat", "runs", node, "trails", name)
        scene.set_object(
            (*trail, "line"),
            g.Line(g.PointsGeometry(xyz, col), g.LineBasicMaterial(vertexColors=True)),
        )
        trails.append({"path": [*trail, "line"], "frames": None})
        unsafe = np.isnan(worst) | (np.nan_to_num(worst) > 1.0 + UNSAFE_TOL)
        for part, keep, size in (
            ("points", None, 0.02),
            ("high", np.isnan(worst) | (np.nan_to_num(worst) >= 0.5), 0.02),
            ("unsafe", unsafe, 0.035),
        ):
            idx = np.arange(len(worst)) if keep is None else np.flatnonzero(keep)
            if not len(idx):
                continue
            scene.set_object(
                (*trail, part),
                g.Points(
                    g.PointsGeometry(np.ascontiguousarray(xyz[:, idx]), col[:, idx]),
                    g.PointsMaterial(size=size),
                ),
            )
            frames_ = None if keep is None else idx.tolist()
            trails.append({"path": [*trail, part], "frames": frames_})
    return trails


def _draw_trocar(
    scene: _Scene,
    anim: _Animation,
    root: tuple[str, ...],
    trocar: Any,
    t: np.ndarray,
    shaft_pose: np.ndarray,
    shift: np.ndarray,
) -> None:
    """The trocar point and one robot's shaft line (its axis extended beyond the shaft),
    animated with the shaft's poses (K, 4, 4) at the frame times ``t`` (K,) [s]."""
    scene.set_transform((*root, "trocar"), _se3_matrix(np.eye(3), trocar.position + shift[:3, 3]))
    scene.set_object((*root, "trocar"), g.Mesh(g.Sphere(0.01), g.MeshPhongMaterial(color=0xFF8800)))
    axis = np.asarray(trocar.shaft_axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    a, b = (min(trocar.depth_min, 0.0) - 0.1) * axis, (trocar.depth_max + 0.1) * axis
    seg = _segment(0, a, b, 0.0015)
    if seg is None:
        return
    line = (*root, "shaft_line")
    scene.set_transform((*line, "axis"), seg.placement)
    scene.set_object(
        (*line, "axis"),
        g.Mesh(
            g.Cylinder(seg.size[0], seg.size[1]),
            g.MeshBasicMaterial(color=0xFFEE00, opacity=0.7, transparent=True),
        ),
    )
    anim.add(line, t, shift @ shaft_pose)


def _offsets(frames: list[_Frames], visuals: list[Visual], layout: str) -> list[np.ndarray]:
    """Where each run stands [m]: side by side along world y, spaced by the motion's own
    extent (and what stands in the world, a linear axis's rail); all at 0 for ``overlay``."""
    ys = np.concatenate(
        [f.joint_poses[:, 1:, 1, 3].ravel() for f in frames]
        + [p[:, 1] for f in frames for p in f.poi_positions.values()]
    )
    for v in visuals:
        if v.joint == 0 and v.shape == "box":
            half = 0.5 * np.abs(v.placement[:3, :3]) @ np.asarray(v.size)
            ys = np.r_[ys, v.placement[1, 3] - half[1], v.placement[1, 3] + half[1]]
    spacing = float(ys.max() - ys.min()) + _MARGIN_Y if layout == "side" else 0.0
    n = len(frames)
    return [np.array([0.0, (k - (n - 1) / 2) * spacing, 0.0]) for k in range(n)]


def _camera(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eye and target [m] of a view from +x, a little from -y and above, that fits the box
    ``lo``..``hi`` of the whole layout."""
    centre = (lo + hi) / 2
    span = hi - lo
    tan_h, tan_v = math.tan(math.radians(37.5)) * 1.4, math.tan(math.radians(37.5))
    dist = 0.9 * max(span[1] / (2 * tan_h), span[2] / (2 * tan_v), 1.6) + span[0] / 2
    view = np.array([1.0, -0.08, 0.5])
    return centre + dist * view / np.linalg.norm(view), centre


def build_view_html(
    scenario: Scenario,
    runs: Mapping[str, Plan | Log],
    *,
    fps: float = DEFAULT_FPS,
    layout: str = "side",
    title: str | None = None,
    checked: Mapping[str, CheckSeries] | None = None,
) -> str:
    """The 3D view of ``runs`` (label -> artifact) on ``scenario``'s robot, as one HTML page.

    Args:
        scenario: The scenario the artifacts were made for (robot, POIs, curves, trocar).
        runs: The artifacts by label, drawn in this order (first: leftmost, or the solid one
            of ``overlay``).
        fps: Frames per second of the animation, trails and panel [1/s].
        layout: One of :data:`LAYOUTS`.
        title: The page's title (default: the scenario's name).
        checked: The checker's series of the runs, by label, where they are known (a
            comparison's runs carry them); computed for the others.

    Returns:
        The HTML text (self-contained: opens without a network).

    Raises:
        SafemotionError: No runs, a bad ``fps`` or ``layout``.
        ArtifactError: An artifact's joints do not match the robot's.
    """
    if not runs:
        raise SafemotionError("view: no Plan or Log to show")
    if not (math.isfinite(fps) and 1.0 <= fps <= 200.0):
        raise SafemotionError(f"view: fps {fps!r} (expected a number in [1, 200])")
    if layout not in LAYOUTS:
        raise SafemotionError(f"view: layout {layout!r} (expected one of {', '.join(LAYOUTS)})")

    robot = scenario.robot
    frames = [_sample(scenario, k, s, fps) for k, s in _checked(scenario, runs, checked).items()]
    duration = max(float(f.t[-1]) for f in frames)
    visuals = robot_visuals(robot)
    offsets = _offsets(frames, visuals, layout)

    scene = _Scene()
    anim = _Animation(duration)
    moving = sorted({v.joint for v in visuals if v.joint != 0})
    labels: list[dict[str, Any]] = []
    panel: list[dict[str, Any]] = []
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for k, (f, offset) in enumerate(zip(frames, offsets, strict=True)):
        node = _node(f.label)
        root = ("meshcat", "runs", node)
        shift = _se3_matrix(np.eye(3), offset)
        rgb = _colour(f.label, k)
        opacity = 1.0 if (layout == "side" or k == 0) else _GHOST_OPACITY
        _draw_robot(scene, (*root, "robot"), robot, visuals, _hex(rgb), opacity)
        scene.set_transform((*root, "robot", "world"), shift)
        for j in moving:
            anim.add((*root, "robot", _joint_node(robot, j)), f.t, shift @ f.joint_poses[:, j])
        pts = np.concatenate(
            [f.joint_poses[:, :, :3, 3].reshape(-1, 3)] + list(f.poi_positions.values())
        )
        lo = np.minimum(lo, pts.min(axis=0) + offset)
        hi = np.maximum(hi, pts.max(axis=0) + offset)
        trails = _draw_trails(scene, node, f, offset)
        if scenario.trocar is not None and f.shaft_pose is not None:
            _draw_trocar(scene, anim, root, scenario.trocar, f.t, f.shaft_pose, shift)
        top = offset + np.array([0.0, 0.0, float(f.joint_poses[0, :, 2, 3].max()) + 0.35])
        labels.append({"node": node, "label": f.label, "at": top.tolist(), "colour": _hex(rgb)})
        panel.append(
            {
                "label": f.label,
                "node": node,
                "colour": _hex(rgb),
                "duration": float(f.t[-1]),
                "pois": [
                    {
                        "name": name,
                        "speed": _json_series(f.speed[name]),
                        "m_u": _json_series(f.m_u[name]),
                        "v_safe": _json_series(f.v_safe[name]),
                        "ratio": _json_series(f.ratio[name]),
                    }
                    for name in f.poi_positions
                ],
                "rcm_mm": None if f.rcm_error is None else _json_series(f.rcm_error * 1e3),
                "trails": trails,
            }
        )
    scene.set_property(("meshcat", "library"), "visible", False)
    scene.set_property(("Axes",), "visible", False)  # meshcat's axes would stand between runs
    # a light background: the dark end of the trail colours shows on it
    scene.set_property(("Background",), "top_color", [0.97, 0.97, 0.98])
    scene.set_property(("Background",), "bottom_color", [0.72, 0.75, 0.8])
    eye, centre = _camera(lo, hi)
    page_data = {
        "scenario": scenario.name,
        "robot": robot.name,
        "fps": fps,
        "duration": duration,
        "unsafe_tol": UNSAFE_TOL,
        "runs": panel,
        "labels": labels,
        "copies": scene.copies,
        "camera": {"position": eye.tolist(), "target": centre.tolist()},
        "trocar": scenario.trocar is not None,
    }
    commands = scene.packed()
    commands.append(
        base64.b64encode(umsgpack.packb(anim.lower(), force_float_precision="single")).decode()
    )
    return _page(title or f"{scenario.name}: 3D view", commands, page_data)


def _page(title: str, commands: list[str], data: dict[str, Any]) -> str:
    bundle = resources.files("meshcat").joinpath("viewer/dist/main.min.js").read_text()
    blob = json.dumps(data, allow_nan=False, separators=(",", ":")).replace("</", "<\\/")
    cmds = json.dumps(commands).replace("</", "<\\/")
    return _TEMPLATE.format(
        title=html.escape(title),
        bundle=bundle.replace("</script", "<\\/script"),
        commands=cmds,
        data=blob,
        script=_SCRIPT,
    )


_TEMPLATE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#sm-panel {{ position: absolute; left: 8px; bottom: 8px; max-width: 60vw; padding: 5px 8px;
  background: rgba(10, 10, 20, 0.72); color: #eee; font: 11px/1.3 monospace;
  border-radius: 4px; pointer-events: auto; }}
#sm-panel .run {{ cursor: pointer; margin-top: 4px; }}
#sm-panel .off {{ opacity: 0.4; }}
#sm-panel .unsafe {{ color: #ff5555; font-weight: bold; }}
#sm-panel .bar {{ display: inline-block; width: 90px; height: 9px; vertical-align: middle;
  background: linear-gradient(to right, #440154, #3b528b, #21918c, #5ec962, #fde725); }}
.sm-label {{ position: absolute; transform: translate(-50%, -100%); padding: 1px 5px;
  font: bold 13px sans-serif; color: #111; border-radius: 3px; pointer-events: none;
  white-space: nowrap; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="sm-panel"></div>
<script>
{bundle}
</script>
<script id="sm-data" type="application/json">{data}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  const commands = {commands};
  function bytes(s) {{
    const x = atob(s); const u = new Uint8Array(x.length);
    for (let i = 0; i < x.length; i++) u[i] = x.charCodeAt(i);
    return u;
  }}
  for (const c of commands) viewer.handle_command_bytearray(bytes(c));
}})();
{script}
</script>
</body>
</html>
"""

_SCRIPT = r"""
(function () {
  const data = JSON.parse(document.getElementById("sm-data").textContent);
  const THREE = MeshCat.THREE;
  const tree = viewer.scene_tree;
  // the mesh copies: one geometry per mesh file, one material per run
  const normalsDone = {};
  for (const c of data.copies) {
    const src = tree.find(["meshcat", "library", c.mesh, "<object>"]).object;
    if (!normalsDone[c.mesh]) {  // some STL files carry zero normals (the UR5's): recompute
      src.geometry.computeVertexNormals();
      normalsDone[c.mesh] = true;
    }
    const obj = new THREE.Mesh(src.geometry, src.material.clone());
    obj.material.color.setHex(c.colour);
    obj.material.opacity = c.opacity;
    obj.material.transparent = c.opacity < 1;
    viewer.set_object(c.path.slice(0, -1), obj);
  }
  // camera: meshcat's scene is z-up, three.js's y-up: (x, y, z) -> (x, z, -y)
  const three = (p) => new THREE.Vector3(p[0], p[2], -p[1]);
  viewer.camera.position.copy(three(data.camera.position));
  viewer.controls.target.copy(three(data.camera.target));
  viewer.controls.update();
  const animator = viewer.animator;
  const params = new URLSearchParams(location.search);
  function hashTime() {
    const m = location.hash.match(/t=([0-9.eE+-]+)/);
    return m ? parseFloat(m[1]) : null;
  }
  function goTo(t) {
    animator.play();
    animator.pause();
    animator.seek(t);
    animator.display_progress(t);
  }
  const t0 = params.has("t") ? parseFloat(params.get("t")) : hashTime();
  if (t0 !== null && isFinite(t0)) goTo(t0);
  window.addEventListener("hashchange", () => { const t = hashTime(); if (t !== null) goTo(t); });
  // the panel
  const panel = document.getElementById("sm-panel");
  const hidden = {};
  const fmt = (v, d) => v === null ? "–" : (v === "inf" ? "∞" : Number(v).toFixed(d));
  function index(run, t) {
    return Math.max(0, Math.min(run.pois.length ? run.pois[0].ratio.length - 1 : 0,
                                Math.round(t * data.fps)));
  }
  function render(t) {
    let h = "<b>" + data.scenario + "</b> (" + data.robot + ")  t = " + t.toFixed(3) +
            " / " + data.duration.toFixed(2) + " s";
    h += "<br><span class='bar'></span> ‖v‖/v_safe 0…1, <span class='unsafe'>red &gt; 1</span>";
    for (const run of data.runs) {
      const i = index(run, t);
      const sw = "#" + run.colour.toString(16).padStart(6, "0");
      h += "<div class='run" + (hidden[run.node] ? " off" : "") + "' data-node='" + run.node +
           "'><span style='color:" + sw + "'>■</span> <b>" + run.label + "</b>" +
           (t > run.duration ? " (ended at " + run.duration.toFixed(2) + " s)" : "");
      for (const p of run.pois) {
        const r = p.ratio[i];
        const bad = r !== null && r !== "inf" && r > 1 + data.unsafe_tol;
        h += "<br>&nbsp; " + p.name + ": ‖v‖ " + fmt(p.speed[i], 3) + " m/s, m_u " +
             fmt(p.m_u[i], 2) + " kg, v_safe " + fmt(p.v_safe[i], 3) + " m/s, <span class='" +
             (bad ? "unsafe" : "") + "'>ratio " + fmt(r, 2) + "</span>";
      }
      if (run.rcm_mm) h += "<br>&nbsp; RCM lateral error " + fmt(run.rcm_mm[i], 3) + " mm";
      h += "</div>";
    }
    panel.innerHTML = h;
  }
  panel.addEventListener("click", (e) => {
    const el = e.target.closest(".run");
    if (!el) return;
    const node = el.dataset.node;
    hidden[node] = !hidden[node];
    tree.find(["meshcat", "runs", node]).set_property("visible", !hidden[node]);
    const label = labels[node];
    if (label) label.style.display = hidden[node] ? "none" : "";
    viewer.set_dirty();
  });
  // labels over the robots
  const labels = {};
  for (const l of data.labels) {
    const el = document.createElement("div");
    el.className = "sm-label";
    el.textContent = l.label;
    el.style.background = "#" + l.colour.toString(16).padStart(6, "0");
    document.body.appendChild(el);
    labels[l.node] = el;
  }
  const trails = [];
  for (const run of data.runs) {
    for (const tr of run.trails) {
      const obj = tree.find(tr.path.concat(["<object>"])).object;
      // trails are drawn over the scene, in order: later layers win where passes overlap
      obj.renderOrder = 1 + trails.length;
      obj.material.depthTest = false;
      trails.push({run: run, obj: obj, frames: tr.frames});
    }
  }
  function count(tr, i) {  // the trail's points up to frame i
    if (tr.frames === null) return i + 1;
    let lo = 0, hi = tr.frames.length;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (tr.frames[mid] <= i) lo = mid + 1; else hi = mid;
    }
    return lo;
  }
  let last = null;
  function tick() {
    requestAnimationFrame(tick);
    const t = animator.time || 0;
    const w = viewer.renderer.domElement.clientWidth, hgt = viewer.renderer.domElement.clientHeight;
    for (const l of data.labels) {
      const v = three(l.at).project(viewer.camera);
      const el = labels[l.node];
      el.style.left = ((v.x + 1) / 2 * w) + "px";
      el.style.top = ((1 - v.y) / 2 * hgt) + "px";
    }
    if (t === last) return;
    last = t;
    for (const tr of trails) {
      if (tr.obj && tr.obj.geometry) tr.obj.geometry.setDrawRange(0, count(tr, index(tr.run, t)));
    }
    render(t);
    viewer.set_dirty();
  }
  tick();
  window.safemotionView = {ready: true, data: data, goTo: goTo};
})();
"""


# --------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------


def write_view(
    scenario: Scenario,
    runs: Mapping[str, Plan | Log],
    out: str | Path,
    *,
    fps: float = DEFAULT_FPS,
    layout: str = "side",
    checked: Mapping[str, CheckSeries] | None = None,
) -> Path:
    """Write :func:`build_view_html` to ``out`` atomically; returns the path."""
    from safemotion.io import atomic_write_text

    text = build_view_html(scenario, runs, fps=fps, layout=layout, checked=checked)
    return atomic_write_text(Path(out), text)


def write_comparison_view(comp: Comparison, out_dir: Path) -> Path | None:
    """``view.html`` of every run of a comparison in ``out_dir`` (the controllers' Logs; the
    Plans when no controller ran). A failure is recorded in the comparison (``comp.fail``,
    then ``compare`` exits 1) and writes nothing: it never loses the runs."""
    done = dict(comp.runs)
    if not done:
        done = {f"plan:{m}": r for m, r in comp.plans.items()}
    if not done:
        return None
    runs: dict[str, Plan | Log] = {label: r.artifact for label, r in done.items()}
    checked = {label: r.series for label, r in done.items()}
    try:
        return write_view(comp.scenario, runs, Path(out_dir) / "view.html", checked=checked)
    except Exception as e:  # the view must not cost the comparison its results
        comp.fail("3D view (view.html)", e)
        return None
