"""Robots described in the scenario file: any URDF, or an arm that example-robot-data ships.

``build_urdf_robot(path, options)`` reads a URDF, checks it (below), locks the joints asked
for, adds the TCP frame, an optional tool and an optional tool shaft with its 2-DoF wrist, and
returns a :class:`~safemotion.model.RobotModel`. It is made of the catalogue's building blocks
(:mod:`safemotion.robots.build`: ``model_from_urdf_root``, ``lock_joints``, ``add_gripper``,
``add_shaft_and_wrist``), so the three backends (pinocchio, the CasADi twin, MuJoCo) see a
model like any catalogue robot's: there is no URDF special case after this module.
``build_example_robot_data(name, options)`` does the same for a URDF of the installed
``example-robot-data`` wheel, by the names of that package's Python loader (``robex``), which
the wheel does not ship (:data:`EXAMPLE_ROBOT_DATA`).

What a URDF must be (:class:`~safemotion.exceptions.UrdfError` otherwise, naming the element):

* XML whose root element is ``<robot>``, link and joint names unique;
* joints of type ``revolute``, ``prismatic``, ``fixed`` or ``continuous``. A continuous joint
  is read as a revolute joint over the ``lower``/``upper`` range of its ``<limit>`` element
  (URDF ignores that range for continuous joints; the planner, the controllers' joint-limit
  rows and the checker need one): a continuous joint without it is refused. ``floating`` and
  ``planar`` joints are refused (a fixed-base arm only);
* one tree: every link the child of at most one joint (a closed chain is refused), exactly one
  root link, every link reachable from it;
* no ``<mimic>`` joint unless it is locked (``lock_joints``);
* every revolute and prismatic joint with a ``<limit>`` of ``lower < upper``; ``velocity`` and
  ``effort`` > 0, unless the scenario gives ``limits.v_max`` / ``limits.tau_max``;
* every moving body (a link moved by a joint, with the links fixed to it; before a tool or
  shaft is added) with mass > 0 and a rotational inertia whose principal moments are all > 0
  (MuJoCo refuses a moving body without both);
* every ``<mesh filename>`` of a visual or collision element an existing file: ``package://P/f``
  is looked up as ``D/P/f`` (and ``D/f`` when ``D`` is the package folder ``P`` itself) for
  each of the package directories ``D``, ``file://f`` and plain names relative to the URDF's
  folder. Meshes are not used by the backends (only inertias are); the 3D view draws them.

A URDF has no acceleration limits: ``a_max`` must be given (one per joint of the built robot,
the wrist joints included), and so must ``v_max`` / ``tau_max`` where the URDF has none.
The joints' armature (rotor inertia) is zero: a URDF does not give it.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote

import numpy as np
import pinocchio as pin

from safemotion.exceptions import ModelError, UrdfError
from safemotion.model import JointLimits, RobotModel, joint_axis
from safemotion.robots.build import (
    add_frame,
    add_gripper,
    add_shaft_and_wrist,
    example_robot_data_dir,
    model_from_urdf_root,
)
from safemotion.robots.build import (
    lock_joints as reduce_locked,
)

__all__ = [
    "EXAMPLE_ROBOT_DATA",
    "MAX_URDF_BYTES",
    "ExampleRobotDataArm",
    "TcpMount",
    "Tool",
    "UrdfOptions",
    "build_example_robot_data",
    "build_urdf_robot",
    "example_robot_data_names",
    "resolve_mesh",
]

SUPPORTED_JOINTS = ("revolute", "continuous", "prismatic", "fixed")
MOVABLE_JOINTS = ("revolute", "continuous", "prismatic")
#: Largest URDF file read [bytes] (example-robot-data's largest arm URDF is about 30 KB).
MAX_URDF_BYTES = 8 << 20
#: Smallest principal moment of inertia [kg m²] of a moving body (MuJoCo's mjMINVAL is 1e-15;
#: a smaller value is a missing inertia, not a physical one).
MIN_INERTIA = 1e-12


@dataclass(frozen=True)
class TcpMount:
    """Where the TCP is, or where a tool or shaft is mounted (scenario ``robot.tcp``).

    Either ``frame``, an existing frame of the URDF (a link or a joint), or ``link`` and a
    new frame ``name`` at ``offset`` [m] and ``rpy`` [rad] (``R = Rz(y) Ry(p) Rx(r)``) in
    that link's frame.
    """

    frame: str | None = None
    link: str | None = None
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str | None = None


@dataclass(frozen=True)
class Tool:
    """A tool on the TCP mount (scenario ``robot.tool``): a solid cylinder along the mount's z
    axis of ``mass`` [kg], ``length`` [m] and ``radius`` [m], centre of mass ``com`` [m] in
    the mount frame (default: the cylinder's middle); the new frame ``frame`` at its tip is the
    TCP (:func:`safemotion.robots.build.add_gripper`)."""

    mass: float
    length: float
    com: tuple[float, float, float] | None = None
    radius: float = 0.04
    frame: str = "tcp"


@dataclass(frozen=True)
class UrdfOptions:
    """How to build a robot from a URDF (the scenario's ``robot`` block, typed).

    Attributes:
        package_dirs: Folders that ``package://`` mesh URIs are looked up in.
        tcp: The TCP (or tool mount) frame; required for a URDF, a default for each arm of
            example-robot-data.
        tool: An optional tool on the TCP mount.
        shaft: None: no shaft; a mapping (``{}``: the defaults): the tool shaft and 2-DoF wrist
            of the trocar robots (:data:`safemotion.robots.SHAFT_AND_WRIST` overrides), mounted
            at the tool's tip if there is a tool, else at the TCP mount; the TCP is ``ee``.
        lock_joints: Joints locked (name -> position, None: 0 or the nearest end of its range).
        v_max, a_max, tau_max: Per-joint limits [rad/s, rad/s², N m or m/s, m/s², N] of the
            built robot, in its joint order (None: from the URDF; ``a_max`` is required).
        name: Name of the robot (default ``urdf:<robot name in the file>``).
    """

    package_dirs: tuple[Path, ...] = ()
    tcp: TcpMount | None = None
    tool: Tool | None = None
    shaft: Mapping[str, float] | None = None
    lock_joints: Mapping[str, float | None] = field(default_factory=dict)
    v_max: Sequence[float] | None = None
    a_max: Sequence[float] | None = None
    tau_max: Sequence[float] | None = None
    name: str | None = None


# ------------------------------------------------------------------------------ reading


def _read(path: Path) -> tuple[ET.Element, str]:
    """The ``<robot>`` element of a URDF file and the sha256 of its bytes."""
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_URDF_BYTES + 1)
    except FileNotFoundError:
        raise UrdfError(f"{path}: no such URDF file") from None
    except OSError as exc:
        raise UrdfError(f"{path}: cannot read the URDF ({exc.strerror or exc})") from None
    if len(raw) > MAX_URDF_BYTES:
        raise UrdfError(f"{path}: larger than {MAX_URDF_BYTES >> 20} MiB, not read")
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise UrdfError(f"{path}: the URDF does not parse as XML ({exc})") from None
    if root.tag != "robot":
        raise UrdfError(f"{path}: root element <{root.tag}> (expected <robot>)")
    return root, hashlib.sha256(raw).hexdigest()


def _joint_desc(j: ET.Element) -> str:
    return f"joint {j.get('name')!r}"


@dataclass
class _Tree:
    """The kinematic structure read from the XML (checked)."""

    joints: dict[str, ET.Element]
    child_of: dict[str, str]  # link -> joint whose child it is
    root: str


def _structure(root: ET.Element, path: Path, locked: Mapping[str, float | None]) -> _Tree:
    links: dict[str, ET.Element] = {}
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise UrdfError(f"{path}: a <link> element has no name")
        if name in links:
            raise UrdfError(f"{path}: link {name!r} is defined twice")
        links[name] = link
    if not links:
        raise UrdfError(f"{path}: no <link> element (expected a robot with links and joints)")
    joints: dict[str, ET.Element] = {}
    child_of: dict[str, str] = {}
    children: dict[str, list[str]] = {n: [] for n in links}
    for j in root.findall("joint"):
        name = j.get("name")
        if not name:
            raise UrdfError(f"{path}: a <joint> element has no name")
        if name in joints:
            raise UrdfError(f"{path}: joint {name!r} is defined twice")
        kind = j.get("type", "")
        if kind not in SUPPORTED_JOINTS:
            why = (
                " (a fixed-base arm only: a floating or planar joint has more than one degree "
                "of freedom)"
                if kind in ("floating", "planar")
                else ""
            )
            raise UrdfError(
                f"{path}: joint {name!r} has type {kind!r}, not supported{why} "
                f"(expected one of {', '.join(SUPPORTED_JOINTS)})"
            )
        parent, child = j.find("parent"), j.find("child")
        p = parent.get("link") if parent is not None else None
        c = child.get("link") if child is not None else None
        for role, link_name in (("parent", p), ("child", c)):
            if not link_name:
                raise UrdfError(f"{path}: joint {name!r} has no <{role} link=...>")
            if link_name not in links:
                raise UrdfError(
                    f"{path}: joint {name!r}: {role} link {link_name!r} is not defined "
                    "(expected the name of a <link>)"
                )
        assert p is not None and c is not None
        if c in child_of:
            raise UrdfError(
                f"{path}: link {c!r} is the child of two joints, {child_of[c]!r} and {name!r}: "
                "a closed kinematic chain, not supported (expected a tree: every link the "
                "child of at most one joint)"
            )
        if p == c:
            raise UrdfError(f"{path}: joint {name!r} connects link {p!r} to itself")
        child_of[c] = name
        children[p].append(c)
        joints[name] = j
    roots = [n for n in links if n not in child_of]
    if len(roots) != 1:
        shown = ", ".join(repr(r) for r in roots[:5]) + (", ..." if len(roots) > 5 else "")
        what = f"{len(roots)} root links ({shown})" if roots else "no root link"
        raise UrdfError(
            f"{path}: {what}: not one kinematic tree (expected exactly one link that is "
            "no joint's child)"
        )
    seen, stack = set(), [roots[0]]
    while stack:
        n = stack.pop()
        seen.add(n)
        stack += [c for c in children[n] if c not in seen]
    lost = [n for n in links if n not in seen]
    if lost:
        raise UrdfError(
            f"{path}: links {', '.join(repr(n) for n in lost[:5])} are not connected to the "
            f"root link {roots[0]!r}: the joints between them form a closed chain (expected "
            "a tree)"
        )
    for name, j in joints.items():
        if j.find("mimic") is not None and name not in locked:
            target = j.find("mimic")
            of = target.get("joint") if target is not None else None
            raise UrdfError(
                f"{path}: joint {name!r} mimics joint {of!r}: mimic joints are not supported "
                "(lock it with robot.lock_joints, or remove its <mimic> element)",
                field="lock_joints",
            )
        if j.get("type") in MOVABLE_JOINTS:
            axis = j.find("axis")
            xyz = _numbers(axis.get("xyz") if axis is not None else None, (1.0, 0.0, 0.0))
            if xyz is None or len(xyz) != 3 or not np.all(np.isfinite(xyz)):
                raise UrdfError(f"{path}: joint {name!r}: <axis xyz> is not 3 numbers")
            if float(np.linalg.norm(xyz)) < 1e-9:
                raise UrdfError(f"{path}: joint {name!r}: <axis xyz> is the zero vector")
    return _Tree(joints=joints, child_of=child_of, root=roots[0])


def _numbers(text: str | None, default: Sequence[float]) -> np.ndarray | None:
    if text is None:
        return np.asarray(default, dtype=float)
    try:
        return np.array([float(x) for x in text.split()])
    except ValueError:
        return None


def _limit_value(j: ET.Element, key: str) -> float | None:
    lim = j.find("limit")
    if lim is None or lim.get(key) is None:
        return None
    try:
        return float(lim.get(key, ""))
    except ValueError:
        return float("nan")


def _prepared(root: ET.Element, tree: _Tree, path: Path) -> ET.Element:
    """A copy for pinocchio: continuous joints as revolute over their ``<limit>`` range,
    missing ``velocity``/``effort`` attributes as 0 (checked against the overrides later)."""
    out = copy.deepcopy(root)
    links = {link.get("name", "") for link in out.findall("link")}
    taken = links | set(tree.joints)
    for j in out.findall("joint"):
        name = j.get("name", "")
        kind = j.get("type")
        if name in links and kind == "fixed":
            # a fixed joint named like a link (z1: "gripperStator") would give two frames of
            # one name, which pinocchio's getFrameId refuses: the joint's frame is renamed
            new = f"{name}_joint"
            while new in taken:
                new += "_"
            j.set("name", new)
            taken.add(new)
            continue
        if kind not in MOVABLE_JOINTS:
            continue
        if name in links:
            raise UrdfError(
                f"{path}: joint {name!r} has the name of a link: a frame name must be unique "
                "(expected a joint name that no link has)"
            )
        lower, upper = _limit_value(j, "lower"), _limit_value(j, "upper")
        if j.find("limit") is None:
            extra = (
                "; a continuous joint needs its range there, since the planner and the "
                "checker need position limits"
                if kind == "continuous"
                else ""
            )
            raise UrdfError(
                f"{path}: joint {name!r} ({kind}) has no <limit> element (expected <limit "
                f'lower="..." upper="..." velocity="..." effort="..."/>{extra})'
            )
        if lower is None or upper is None or not (np.isfinite(lower) and np.isfinite(upper)):
            raise UrdfError(
                f"{path}: joint {name!r} ({kind}): <limit> has no finite lower and upper "
                "position limits"
                + (
                    " (a continuous joint is read as revolute over that range: the planner and "
                    "the checker need position limits)"
                    if kind == "continuous"
                    else ""
                )
            )
        if not lower < upper:
            raise UrdfError(
                f"{path}: joint {name!r} ({kind}): <limit lower={lower:g} upper={upper:g}> "
                "(expected lower < upper)"
            )
        lim = j.find("limit")
        assert lim is not None
        for key in ("velocity", "effort"):
            value = _limit_value(j, key)
            if value is None or not np.isfinite(value) or value < 0:
                lim.set(key, "0")  # no limit in the file: the scenario must give one
        if kind == "continuous":
            j.set("type", "revolute")
    return out


# ------------------------------------------------------------------------------- meshes


def resolve_mesh(filename: str, urdf_dir: Path, package_dirs: Sequence[Path]) -> Path | None:
    """The file a URDF ``<mesh filename>`` names, or None when there is none.

    ``package://P/f``: ``D/P/f`` (or ``D/f`` when ``D`` is named ``P``) for each package
    directory ``D``, in order; ``file://f`` and plain names: ``f``, relative to ``urdf_dir``
    unless absolute.
    """
    if filename.startswith("package://"):
        rest = unquote(filename.removeprefix("package://"))
        package, _, rel = rest.partition("/")
        for d in package_dirs:
            for candidate in (d / package / rel, d / rel if d.name == package else None):
                if candidate is not None and candidate.is_file():
                    return candidate
        return None
    name = unquote(filename.removeprefix("file://"))
    p = Path(name)
    p = p if p.is_absolute() else urdf_dir / p
    return p if p.is_file() else None


def _check_meshes(root: ET.Element, path: Path, package_dirs: Sequence[Path]) -> None:
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                mesh = el.find("geometry/mesh")
                if mesh is None:
                    continue
                filename = mesh.get("filename", "")
                if resolve_mesh(filename, path.parent, package_dirs) is not None:
                    continue
                if filename.startswith("package://"):
                    where = (
                        "looked up in the package directories "
                        + ", ".join(str(d) for d in package_dirs)
                        if package_dirs
                        else "no robot.package_dirs given"
                    )
                    raise UrdfError(
                        f"{path}: link {link.get('name')!r}: {tag} mesh {filename!r} not found "
                        f"({where}; expected the folder that contains the package)",
                        field="package_dirs",
                    )
                raise UrdfError(
                    f"{path}: link {link.get('name')!r}: {tag} mesh {filename!r} not found "
                    f"(relative to {path.parent})"
                )


# -------------------------------------------------------------------------------- build


def _frame_names(model: pin.Model) -> list[str]:
    return [str(f.name) for f in model.frames if f.name != "universe"]


def _unknown(kind: str, name: str, choices: list[str]) -> str:
    close = difflib.get_close_matches(name, choices, n=3, cutoff=0.5)
    shown = list(dict.fromkeys([*close, *choices]))[:8]
    more = ", ..." if len(choices) > len(shown) else ""
    return f"unknown {kind} {name!r} (expected one of {', '.join(shown)}{more})"


def _lock(
    model: pin.Model, tree: _Tree, path: Path, locked: Mapping[str, float | None]
) -> pin.Model:
    if not locked:
        return model
    movable = [n for n, j in tree.joints.items() if j.get("type") in MOVABLE_JOINTS]
    names, values = [], []
    for name, value in locked.items():
        if name not in movable:
            what = (
                f"joint {name!r} is fixed: nothing to lock"
                if name in tree.joints
                else _unknown("joint", name, movable)
            )
            raise UrdfError(f"{path}: lock_joints: {what}", field="lock_joints")
        jid = model.getJointId(name)
        lo = float(model.lowerPositionLimit[model.idx_qs[jid]])
        hi = float(model.upperPositionLimit[model.idx_qs[jid]])
        v = float(np.clip(0.0, lo, hi)) if value is None else float(value)
        if not lo <= v <= hi:
            raise UrdfError(
                f"{path}: lock_joints: joint {name!r} locked at {v:g}, outside its range "
                f"[{lo:g}, {hi:g}]",
                field=f"lock_joints.{name}",
            )
        names.append(name)
        values.append(v)
    if len(names) == len(movable):
        raise UrdfError(
            f"{path}: lock_joints locks every joint: nothing left to move", field="lock_joints"
        )
    return reduce_locked(model, names, values)


def _mount(model: pin.Model, tcp: TcpMount, path: Path, default_name: str) -> str:
    """The name of the TCP (mount) frame, added if ``tcp`` asks for a new one."""
    frames = _frame_names(model)
    if tcp.frame is not None:
        if tcp.frame not in frames:
            raise UrdfError(
                f"{path}: tcp.frame: {_unknown('frame', tcp.frame, frames)}", field="tcp.frame"
            )
        return tcp.frame
    assert tcp.link is not None
    links = [str(f.name) for f in model.frames if f.type == pin.FrameType.BODY]
    if tcp.link not in links:
        raise UrdfError(f"{path}: tcp.link: {_unknown('link', tcp.link, links)}", field="tcp.link")
    name = tcp.name or default_name
    if name in frames:
        raise UrdfError(
            f"{path}: tcp.name: the robot already has a frame {name!r} (expected a new name, "
            "or tcp.frame to use that one)",
            field="tcp.name",
        )
    f = model.frames[model.getFrameId(tcp.link, pin.FrameType.BODY)]
    offset = pin.SE3(pin.rpy.rpyToMatrix(*map(float, tcp.rpy)), np.asarray(tcp.offset, float))
    add_frame(model, name, int(f.parentJoint), f.placement * offset)
    return name


def _placement(model: pin.Model, frame: str) -> tuple[int, pin.SE3]:
    f = model.frames[model.getFrameId(frame)]
    return int(f.parentJoint), f.placement


def _shaft_params(shaft: Mapping[str, float], path: Path) -> dict[str, float]:
    from safemotion.robots import SHAFT_AND_WRIST

    unknown = sorted(set(shaft) - set(SHAFT_AND_WRIST))
    if unknown:
        raise UrdfError(
            f"{path}: shaft: unknown parameter(s) {', '.join(unknown)} (expected some of "
            f"{', '.join(sorted(SHAFT_AND_WRIST))})",
            field=f"shaft.{unknown[0]}",
        )
    p = {**SHAFT_AND_WRIST, **{k: float(v) for k, v in shaft.items()}}
    for k, v in p.items():
        if not np.isfinite(v) or v < 0 or (v == 0 and not k.endswith("_mass")):
            raise UrdfError(
                f"{path}: shaft.{k} = {v:g} (expected a number > 0)", field=f"shaft.{k}"
            )
    return p


def _check_bodies(model: pin.Model, tree: _Tree, path: Path) -> None:
    """Every moving body has mass and a rotational inertia (named by its URDF link)."""
    for jid in range(1, model.njoints):
        jname = str(model.names[jid])
        j = tree.joints.get(jname)
        if j is None:
            continue  # pragma: no cover - every joint is the URDF's at this point
        child = j.find("child")
        link = child.get("link") if child is not None else "?"
        inertia = model.inertias[jid]
        m = float(inertia.mass)
        eig = np.linalg.eigvalsh(0.5 * (inertia.inertia + inertia.inertia.T)) if m > 0 else None
        if m <= 0 or not np.isfinite(m):
            raise UrdfError(
                f"{path}: link {link!r} (moved by joint {jname!r}) has no mass: no <inertial> "
                "with <mass value> > 0 on it or on the links fixed to it (expected <inertial> "
                "with a mass and an <inertia> on every moving link)"
            )
        assert eig is not None
        if eig.min() < MIN_INERTIA:
            raise UrdfError(
                f"{path}: link {link!r} (moved by joint {jname!r}) has no rotational inertia "
                f"(principal moments {np.array2string(eig, precision=3)} kg m² with the links "
                "fixed to it; expected <inertia> with ixx, iyy, izz > 0)"
            )


def _limit_array(
    given: Sequence[float] | None,
    from_urdf: np.ndarray,
    key: str,
    what: str,
    joint_names: list[str],
    path: Path,
    required: bool = False,
) -> np.ndarray:
    n = len(joint_names)
    if given is not None:
        arr = np.asarray(given, dtype=float)
        if arr.shape != (n,):
            raise UrdfError(
                f"{path}: limits.{key}: {arr.size} value(s) (expected {n}, one per joint: "
                f"{', '.join(joint_names)})",
                field=f"limits.{key}",
            )
        if not np.all(np.isfinite(arr) & (arr > 0)):
            raise UrdfError(f"{path}: limits.{key}: every value must be > 0", field=f"limits.{key}")
        return arr
    if required:
        raise UrdfError(
            f"{path}: a URDF has no {what} limits: give robot.limits.{key}, {n} numbers, one "
            f"per joint ({', '.join(joint_names)})",
            field=f"limits.{key}",
        )
    missing = [joint_names[i] for i in np.flatnonzero(~(from_urdf > 0))]
    if missing:
        raise UrdfError(
            f"{path}: joint {missing[0]!r} has no {what} limit in its <limit> element "
            f"({len(missing)} joint(s) in all: {', '.join(missing)}; expected a value > 0 in "
            f"the URDF, or robot.limits.{key} with {n} numbers)",
            field=f"limits.{key}",
        )
    return from_urdf


def _home(model: pin.Model, limits: JointLimits, values: Mapping[str, float]) -> np.ndarray:
    """q_home: ``values`` by joint name (revolute values shifted by whole turns into the
    range), else 0, or the middle of a range that excludes 0; clipped into the limits."""
    lo, hi = limits.q_min, limits.q_max
    q = np.where((lo <= 0) & (hi >= 0), 0.0, (lo + hi) / 2)
    for i in range(model.nv):
        name = str(model.names[i + 1])
        if name not in values:
            continue
        v = float(values[name])
        if joint_axis(model, i + 1)[1] == "revolute":
            while v < lo[i] and v + 2 * np.pi <= hi[i]:
                v += 2 * np.pi
            while v > hi[i] and v - 2 * np.pi >= lo[i]:
                v -= 2 * np.pi
        q[i] = v
    return np.clip(q, lo, hi)


def build_urdf_robot(
    path: str | Path,
    options: UrdfOptions,
    home: Mapping[str, float] | None = None,
    description: str | None = None,
) -> RobotModel:
    """A robot from a URDF file (see the module docstring for what is checked).

    Args:
        path: The URDF file.
        options: TCP, tool, shaft, locked joints, limits (:class:`UrdfOptions`).
        home: Home positions by joint name (others: 0, or the middle of a range without 0).
        description: One line for the robot (default: from the file and the added parts).

    Returns:
        The robot; ``source_sha256`` is the sha256 of the URDF's bytes.

    Raises:
        UrdfError: The file or the options cannot make a robot; the message names the URDF
            element (or the option) and ``field`` the scenario field.

    Longer than most functions on purpose: the steps from file to robot in the order they
    check it, each a helper; what is left is their hand-over.
    """
    path = Path(path)
    root, digest = _read(path)
    if options.tcp is None:
        raise UrdfError(
            f"{path}: no TCP given (expected robot.tcp: {{frame: NAME}} or {{link: NAME, "
            "offset: [x, y, z], rpy: [r, p, y]}})",
            field="tcp",
        )
    tree = _structure(root, path, options.lock_joints)
    _check_meshes(root, path, options.package_dirs)
    prepared = _prepared(root, tree, path)
    try:
        model = model_from_urdf_root(prepared)
    except (RuntimeError, ValueError) as exc:  # pinocchio's URDF parser (urdfdom)
        raise UrdfError(f"{path}: pinocchio cannot build a model from it: {exc}") from None
    if model.nq != model.nv:  # pragma: no cover - the joint types are checked above
        raise UrdfError(f"{path}: a joint with more than one degree of freedom")
    model = _lock(model, tree, path, options.lock_joints)
    n_urdf = int(model.nv)
    if n_urdf == 0:
        raise UrdfError(f"{path}: no movable joint (expected revolute or prismatic joints)")
    _check_bodies(model, tree, path)  # the URDF's own (a tool's mass would hide a gap)
    added = options.tool is not None or options.shaft is not None
    mount = _mount(model, options.tcp, path, "flange" if added else "tcp")
    extra: list[str] = [mount]
    tcp = mount
    params: dict[str, float] = {}
    taken = set(_frame_names(model))
    if options.tool is not None:
        t = options.tool
        if t.frame in taken:
            raise UrdfError(
                f"{path}: tool.frame: the robot already has a frame {t.frame!r} (expected a new "
                "name for the tool's tip)",
                field="tool.frame",
            )
        joint, placement = _placement(model, mount)
        com = None if t.com is None else np.asarray(t.com, dtype=float)
        add_gripper(model, joint, placement, t.mass, t.length, t.radius, t.frame, com)
        params.update(tool_mass=t.mass, tool_length=t.length, tool_radius=t.radius)
        tcp = t.frame
        extra.append(tcp)
        taken.add(tcp)
    if options.shaft is not None:
        p = _shaft_params(options.shaft, path)
        clash = sorted(taken & {"shaft", "wrist", "ee"}) + sorted(
            {"wrist_q7", "wrist_q8"} & {str(model.names[i]) for i in range(model.njoints)}
        )
        if clash:
            raise UrdfError(
                f"{path}: shaft: the URDF already has {', '.join(repr(c) for c in clash)}, the "
                "names of the shaft's frames and wrist joints",
                field="shaft",
            )
        joint, placement = _placement(model, tcp)
        add_shaft_and_wrist(model, joint, placement, p)
        params.update(p)
        tcp = "ee"
        extra += ["shaft", "wrist", "ee"]
    names = [str(model.names[i]) for i in range(1, model.njoints)]
    q_min = np.array(model.lowerPositionLimit, dtype=float)
    q_max = np.array(model.upperPositionLimit, dtype=float)
    v_urdf = np.array(model.velocityLimit, dtype=float)
    tau_urdf = np.array(model.effortLimit, dtype=float)
    if options.shaft is not None:
        w = params["wrist_range"]
        q_min[n_urdf:], q_max[n_urdf:] = -w, w
        v_urdf[n_urdf:] = params["wrist_velocity"]
        tau_urdf[n_urdf:] = params["wrist_torque"]
    limits = JointLimits(
        q_min=q_min,
        q_max=q_max,
        v_max=_limit_array(options.v_max, v_urdf, "v_max", "velocity", names, path),
        a_max=_limit_array(
            options.a_max, np.zeros(len(names)), "a_max", "acceleration", names, path, True
        ),
        tau_max=_limit_array(options.tau_max, tau_urdf, "tau_max", "effort", names, path),
    )
    robot_name = options.name or f"urdf:{root.get('name') or path.stem}"
    parts = (" + tool" if options.tool else "") + (
        " + tool shaft and 2-DoF wrist" if options.shaft is not None else ""
    )
    locked = f", {len(options.lock_joints)} joint(s) locked" if options.lock_joints else ""
    try:
        return RobotModel(
            name=robot_name,
            model=model,
            limits=limits,
            q_home=_home(model, limits, home or {}),
            tcp_frame=tcp,
            armature=np.zeros(len(names)),
            params=params,
            description=description or f"{path.name} (URDF){parts}{locked}",
            extra_frames=tuple(dict.fromkeys(extra)),
            urdf_path=path.resolve(),
            package_dirs=tuple(options.package_dirs),
            source_sha256=digest,
        )
    except UrdfError:
        raise
    except ModelError as exc:
        raise UrdfError(f"{path}: {exc}") from None


# --------------------------------------------------------------------- example-robot-data


@dataclass(frozen=True)
class ExampleRobotDataArm:
    """A fixed-base arm of example-robot-data: its URDF (relative to the wheel's ``robots/``
    folder), default TCP frame, home posture (an SRDF ``group_state``, or joint values) and
    the joints one usually locks (grippers: not locked unless the scenario says so), and
    which arm it is (``model``, as ``safemotion robots`` lists it)."""

    urdf: str
    tcp: str
    model: str = ""
    srdf: str | None = None
    posture: str | None = None
    home: Mapping[str, float] = field(default_factory=dict)
    fingers: tuple[str, ...] = ()


_UR_HOME = dict(
    zip(
        (
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
        ),
        (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0),
        strict=True,
    )
)


def _ur(urdf: str, model: str) -> ExampleRobotDataArm:
    return ExampleRobotDataArm(
        f"ur_description/urdf/{urdf}", "tool0", model=f"Universal Robots {model}", home=_UR_HOME
    )


#: The fixed-base arms of example-robot-data, by the names of its Python loader
#: (``example_robot_data.load(NAME)``, ``robex``), whose ``ROBOTS`` table this mirrors; the
#: wheel installed here ships the data only, not that loader. (Its ``ur3`` entry loads the
#: UR5, a slip upstream; here ``ur3`` is the UR3.)
EXAMPLE_ROBOT_DATA: dict[str, ExampleRobotDataArm] = {
    "ur3": _ur("ur3_robot.urdf", "UR3"),
    "ur3_limited": _ur("ur3_joint_limited_robot.urdf", "UR3, joints limited to ±π"),
    "ur3_gripper": _ur("ur3_gripper.urdf", "UR3 with a gripper"),
    "ur5": _ur("ur5_robot.urdf", "UR5"),
    "ur5_limited": _ur("ur5_joint_limited_robot.urdf", "UR5, joints limited to ±π"),
    "ur5_gripper": _ur("ur5_gripper.urdf", "UR5 with a gripper"),
    "ur10": _ur("ur10_robot.urdf", "UR10"),
    "ur10_limited": _ur("ur10_joint_limited_robot.urdf", "UR10, joints limited to ±π"),
    "kinova": ExampleRobotDataArm(
        "kinova_description/robots/kinova.urdf",
        "j2s6s200_end_effector",
        model="Kinova Jaco 2 j2s6s200 (6 joints, spherical wrist, 2 fingers)",
        srdf="kinova_description/srdf/kinova.srdf",
        posture="arm_up",
    ),
    "panda": ExampleRobotDataArm(
        "panda_description/urdf/panda.urdf",
        "panda_hand_tcp",
        model="Franka Emika Panda",
        srdf="panda_description/srdf/panda.srdf",
        posture="default",
        fingers=("panda_finger_joint1", "panda_finger_joint2"),
    ),
    "z1": ExampleRobotDataArm(
        "z1_description/urdf/z1.urdf",
        "gripperStator",
        model="Unitree Z1",
        srdf="z1_description/srdf/z1.srdf",
        posture="arm_up",
        fingers=("jointGripper",),
    ),
    "xarm7": ExampleRobotDataArm(
        "xarm_description/urdf/xarm7.urdf",
        "link_eef",
        model="UFACTORY xArm7",
        srdf="xarm_description/srdf/xarm7.srdf",
        posture="home",
    ),
}


def example_robot_data_names() -> list[str]:
    """Names accepted by ``robot.example_robot_data``."""
    return sorted(EXAMPLE_ROBOT_DATA)


def _srdf_posture(path: Path, posture: str) -> dict[str, float]:
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return {}
    for state in root.findall("group_state"):
        if state.get("name") == posture:
            out = {}
            for j in state.findall("joint"):
                try:
                    out[j.get("name", "")] = float(j.get("value", ""))
                except ValueError:
                    continue
            return out
    return {}


def build_example_robot_data(name: str, options: UrdfOptions) -> RobotModel:
    """An arm of example-robot-data (:data:`EXAMPLE_ROBOT_DATA`) built like any URDF
    (:func:`build_urdf_robot`), meshes looked up in the wheel; ``options.tcp`` None: the
    arm's default TCP frame.

    Raises:
        UrdfError: Unknown name (``field`` ``example_robot_data``, the valid names listed),
            or what :func:`build_urdf_robot` raises.
    """
    arm = EXAMPLE_ROBOT_DATA.get(name)
    if arm is None:
        raise UrdfError(
            f"example_robot_data: unknown arm {name!r} (expected one of "
            f"{', '.join(example_robot_data_names())})",
            field="example_robot_data",
        )
    robots = example_robot_data_dir()
    share = robots.parent.parent  # the folder that holds the package "example-robot-data"
    home = dict(arm.home)
    if arm.srdf and arm.posture:
        home.update(_srdf_posture(robots / arm.srdf, arm.posture))
    opts = UrdfOptions(
        package_dirs=(share, *options.package_dirs),
        tcp=options.tcp or TcpMount(frame=arm.tcp),
        tool=options.tool,
        shaft=options.shaft,
        lock_joints=options.lock_joints,
        v_max=options.v_max,
        a_max=options.a_max,
        tau_max=options.tau_max,
        name=options.name or f"example_robot_data:{name}",
    )
    parts = (" + tool" if options.tool else "") + (
        " + tool shaft and 2-DoF wrist" if options.shaft is not None else ""
    )
    return build_urdf_robot(
        robots / arm.urdf,
        opts,
        home=home,
        description=f"example-robot-data {name} ({arm.urdf}){parts}",
    )
