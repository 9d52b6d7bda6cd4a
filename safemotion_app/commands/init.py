"""``safemotion init NAME [--robot ROBOT] [--task pick-place|trocar] [--force] [--json]``.

Writes ``NAME.yaml``, a first scenario for ``ROBOT`` that passes ``safemotion check`` (no
warning), every line a user must adapt marked ``# CHANGE:``. Where the waypoints go is worked
out from the robot itself, not from a table of robots, so any catalogue robot and any arm of
example-robot-data gets one:

* the tool axis (the TCP frame's axis out of the hand) and the orientation that points it
  down, nearest the home posture's (:mod:`safemotion.robots.inspect`);
* a place for the task: the TCP's position at the home posture, else points at a few
  fractions of the arm's length in front of its base; at each, inverse kinematics from the
  robot's home posture with the gripper down gives the scenario's ``q_home`` (the IK seed
  of every waypoint), and the task around it is kept only if every waypoint is reachable
  and the nominal path between them stays within the joint limits on one IK branch
  (:func:`safemotion.nominal.nominal_path`); a smaller task is tried before the next
  place;
* ``pick-place``: four waypoints (above pick, pick, above place, place) visited as a cycle,
  the gripper pointing down, the fingertip edge along the tool axis as the point of interest;
* ``trocar``: a tool shaft through a trocar below the hand (the catalogue's ``ur5_rcm`` and
  ``panda_rcm``, or an example-robot-data arm with ``shaft: true``): entry, deeper along the
  shaft, a step sideways pivoting about the trocar, and back.

The written file is loaded and checked before it replaces anything: ``NAME.yaml`` is never
overwritten without ``--force``, and nothing is written when no place works (exit 2, naming
the robot's home TCP position). NAME may carry a folder (``scenarios/my_cell``); its last part
is the scenario's name, ``[a-z0-9_]+``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from safemotion.exceptions import IKError, SafemotionError, ScenarioError
from safemotion.model import RobotModel

TASKS = ("pick-place", "trocar")
#: Acceleration limit [rad/s^2 or m/s^2] written for the joints of a URDF arm (a URDF has
#: none): a placeholder the user replaces by the arm's own (marked CHANGE).
URDF_A_MAX = 10.0
#: Lowest waypoint height [m] above the world's z = 0 (the robot's base plane).
MIN_HEIGHT = 0.05
#: Insertion depth [m] of the shaft at the trocar task's entry waypoint, and how much deeper
#: [m] and sideways [m] the task goes.
TROCAR_DEPTH, TROCAR_INSERT, TROCAR_SIDE = 0.10, 0.04, 0.02
_NAME = re.compile(r"[a-z0-9_]{1,64}")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "init",
        help="write a first scenario NAME.yaml for a robot (passes `safemotion check`)",
        description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "name",
        metavar="NAME",
        help="scenario name ([a-z0-9_]+), written to NAME.yaml (NAME may carry a folder)",
    )
    p.add_argument(
        "--robot",
        default="panda",
        help="a catalogue robot or an example-robot-data arm (`safemotion robots` lists "
        "both; example_robot_data:NAME picks the arm where a catalogue robot has the same "
        "name); default panda",
    )
    p.add_argument(
        "--task",
        choices=TASKS,
        default="pick-place",
        help="pick-place (default): four waypoints, gripper down; trocar: a tool shaft "
        "through a trocar (a robot with a shaft: ur5_rcm, panda_rcm, or an "
        "example-robot-data arm)",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing NAME.yaml")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


# ------------------------------------------------------------------------------- robots


@dataclass
class _Robot:
    """The robot as the scenario names it, and the model its task is worked out on."""

    model: RobotModel
    block: list[str]  # the robot block's lines before q_home
    tail: list[str]  # after q_home
    source: str  # "catalogue" or "example_robot_data"
    name: str


def _resolve(name: str, task: str) -> _Robot:
    from safemotion.robots import CATALOGUE, load_robot, robot_names
    from safemotion.robots.inspect import example_robot_data_arm
    from safemotion.robots.urdf import EXAMPLE_ROBOT_DATA, example_robot_data_names

    trocar = task == "trocar"
    erd = name.removeprefix("example_robot_data:")
    if name in CATALOGUE:
        robot = load_robot(name)
        if trocar and not {"shaft", "wrist"} <= set(robot.frame_names):
            shafted = [r for r in robot_names() if r.endswith("_rcm")]
            same = (
                f"; --robot example_robot_data:{name} mounts one on example-robot-data's {name}"
                if name in EXAMPLE_ROBOT_DATA
                else ""
            )
            raise SafemotionError(
                f"--robot {name}: this catalogue robot holds no tool shaft, so it cannot work "
                f"through a trocar (expected one of {', '.join(shafted)}, or an arm of "
                f"example-robot-data, which init mounts the shaft on: "
                f"{', '.join(example_robot_data_names())}{same})"
            )
        block = [
            f"  name: {name}                 # CHANGE: your robot (safemotion robots lists them)"
        ]
        tail = ["  with_armature: false             # link-side reflected mass (paper 1, fn. 1)"]
        return _Robot(robot, block, tail, "catalogue", name)
    if erd in EXAMPLE_ROBOT_DATA:
        from safemotion.robots import SHAFT_AND_WRIST

        wrist_a = SHAFT_AND_WRIST["wrist_acceleration"]
        robot = example_robot_data_arm(erd, URDF_A_MAX, shaft=trocar, wrist_a_max=wrist_a)
        arm = EXAMPLE_ROBOT_DATA[erd]
        block = [
            f"  example_robot_data: {erd}      # CHANGE: your arm (safemotion robots lists them)"
        ]
        if arm.fingers:
            block.append(f"  lock_joints: [{', '.join(arm.fingers)}]   # fingers held closed")
        if trocar:
            block.append(
                "  shaft: true                    # the trocar robots' tool shaft and "
                "2-DoF wrist, on the TCP"
            )
        n_arm = robot.n - (2 if trocar else 0)
        a_max = [URDF_A_MAX] * n_arm + ([wrist_a] * 2 if trocar else [])
        tail = [
            "  limits:",
            "    # CHANGE: a URDF has no acceleration limits: your arm's [rad/s^2], one per joint:",
            f"    # {', '.join(robot.joint_names)}",
            f"    a_max: [{', '.join(f'{a:g}' for a in a_max)}]",
        ]
        return _Robot(robot, block, tail, "example_robot_data", f"example_robot_data:{erd}")
    raise SafemotionError(
        f"--robot: unknown robot {name!r} (expected a catalogue robot: "
        f"{', '.join(robot_names())}; or an arm of example-robot-data: "
        f"{', '.join(example_robot_data_names())}; `safemotion robots` lists both)"
    )


# ------------------------------------------------------------------------------ placing


def _chain(robot: RobotModel, frame: str) -> tuple[np.ndarray, float]:
    """The first moving joint's origin [(3,)] and the arm's length [m] from it to ``frame``
    along the chain at the home posture (the sum of the distances between joint origins)."""
    model, data = robot.model, robot.data
    pin.forwardKinematics(model, data, robot.q_home)
    p, _ = robot.frame_pose(robot.q_home, frame)
    chain = []
    j = model.frames[robot.frame_id(frame)].parentJoint
    while j > 0:
        chain.append(j)
        j = model.parents[j]
    origins = [data.oMi[j].translation.copy() for j in reversed(chain)] + [p]
    length = float(sum(np.linalg.norm(b - a) for a, b in zip(origins, origins[1:], strict=False)))
    return origins[0], length


def _centres(robot: RobotModel, frame: str, below: float) -> Iterator[np.ndarray]:
    """Where to try the task: the home position of ``frame`` (unless it is folded over the
    base), then points in front of the base; only those with room for ``below`` [m] of the
    task under them (the pick's drop, or the shaft and its insertion)."""
    p_home, _ = robot.frame_pose(robot.q_home, frame)
    base, length = _chain(robot, frame)
    radial = p_home[:2] - base[:2]
    if np.linalg.norm(radial) >= 0.25 * length and p_home[2] - below >= MIN_HEIGHT:
        yield p_home
    radial = radial / np.linalg.norm(radial) if np.linalg.norm(radial) > 1e-3 else np.r_[1.0, 0]
    for rho in (0.5, 0.4, 0.6, 0.3):
        for height in (0.25, 0.1, 0.4, 0.55):
            c = np.r_[base[:2] + rho * length * radial, base[2] + height * length]
            if c[2] - below >= MIN_HEIGHT:
                yield c


def _spacing(length: float) -> float:
    """Half the distance [m] between the pick and the place for an arm of ``length`` [m]."""
    return float(np.clip(0.15 * length, 0.05, 0.2))


def _drop(length: float) -> float:
    """How far [m] below the waypoints above them the pick and the place are."""
    return float(np.clip(0.2 * length, 0.05, 0.3))


@dataclass
class _Placement:
    q_home: np.ndarray
    waypoints: dict[str, tuple[np.ndarray, str]]  # name -> position, comment
    rotation: np.ndarray
    trocar: np.ndarray | None = None
    shaft_axis: np.ndarray | None = None


def _ik(robot: RobotModel, frame: str, R: np.ndarray, p: np.ndarray) -> np.ndarray | None:
    from safemotion.ik import solve_ik
    from safemotion.scenario import IK_POSTURE_GAIN

    try:
        q = solve_ik(
            robot,
            pin.SE3(R, p),
            robot.q_home,
            frame=frame,
            q_posture=robot.q_home,
            posture_gain=IK_POSTURE_GAIN,
        )
    except IKError:
        return None
    return np.asarray(np.clip(q, robot.limits.q_min, robot.limits.q_max))


def _placements(robot: RobotModel, task: str) -> Iterator[_Placement]:
    """Candidate tasks, best first (module docstring); each still to be checked. A trocar
    task places the shaft (the ``wrist`` frame at its distal end) pointing down, the wrist
    joints at their home values, so the shaft and the end effector are aligned."""
    from safemotion.robots.inspect import gripper_down

    # a trocar task places the shaft's proximal end (frame "shaft", on the arm's last link)
    frame = robot.tcp_frame if task == "pick-place" else "shaft"
    R, _ = gripper_down(robot, frame)
    base, length = _chain(robot, frame)
    if task == "pick-place":
        below = _drop(length)
    else:
        p_w, _ = robot.frame_pose(robot.q_home, "wrist")
        p_s, _ = robot.frame_pose(robot.q_home, "shaft")
        below = float(np.linalg.norm(p_s - p_w)) + TROCAR_INSERT + TROCAR_SIDE
    for c in _centres(robot, frame, below):
        q_c = _ik(robot, frame, R, c)
        if q_c is None:
            continue
        if task == "pick-place":
            radial = c[:2] - base[:2]
            radial = radial / np.linalg.norm(radial) if np.linalg.norm(radial) > 1e-3 else [1, 0]
            lateral = np.r_[-radial[1], radial[0], 0.0]
            for f in (1.0, 0.6, 0.35):
                d = f * _spacing(length)
                h = min(f * _drop(length), c[2] - MIN_HEIGHT)
                if h < 0.03:
                    break
                down = np.r_[0.0, 0.0, h]
                wps = {
                    "above_pick": (c - d * lateral, "above the pick"),
                    "pick": (c - d * lateral - down, f"pick, {h:.2f} m below above_pick"),
                    "above_place": (c + d * lateral, "above the place"),
                    "place": (c + d * lateral - down, f"place, {h:.2f} m below above_place"),
                }
                yield _Placement(q_c, wps, R)
        else:
            p_w, R_w = robot.frame_pose(q_c, "wrist")
            p_s, _ = robot.frame_pose(q_c, "shaft")
            p_e, R_e = robot.frame_pose(q_c, robot.tcp_frame)
            back = (p_s - p_w) / np.linalg.norm(p_s - p_w)  # world, up the shaft
            axis_local = R_w.T @ back
            trocar = p_w + TROCAR_DEPTH * back
            lateral = R_w[:, 1]  # perpendicular to the wrist axes (x) and the shaft
            for f in (1.0, 0.5):
                deep = p_e - f * TROCAR_INSERT * back
                wps = {
                    "entry": (p_e, f"shaft {TROCAR_DEPTH:g} m deep in the trocar"),
                    "deep": (deep, f"{f * TROCAR_INSERT:g} m further in, along the shaft"),
                    "side": (
                        deep + f * TROCAR_SIDE * lateral,
                        f"{f * TROCAR_SIDE:g} m sideways, pivoting about the trocar",
                    ),
                }
                if min(p[2] for p, _ in wps.values()) < MIN_HEIGHT:
                    break
                yield _Placement(q_c, wps, R_e, trocar, axis_local)


# ------------------------------------------------------------------------------- writing


def _v(x: Any, digits: int = 4) -> str:
    vals = [round(float(v), digits) + 0.0 for v in np.atleast_1d(x)]
    return "[" + ", ".join(f"{v:.{digits}f}".rstrip("0").rstrip(".") or "0" for v in vals) + "]"


def _text(name: str, r: _Robot, task: str, pl: _Placement) -> str:
    from safemotion.robots.inspect import tool_axis

    robot = r.model
    axis = tool_axis(robot)
    rpy = np.asarray(pin.rpy.matrixToRpy(pl.rotation), dtype=float)
    rpy[np.abs(rpy + np.pi) < 1e-9] = np.pi  # the same angle, as users write it
    q_home = np.clip(np.round(pl.q_home, 6), robot.limits.q_min, robot.limits.q_max)
    trocar = task == "trocar"
    what = (
        "a tool shaft through a trocar: in along the shaft, a step sideways, back out"
        if trocar
        else "pick and place: four waypoints, the gripper pointing down, visited as a cycle"
    )
    out = [
        f"# {name}: {what}, on {r.name}.",
        "# Written by `safemotion init`; every line marked CHANGE is a guess to replace with",
        "# your cell's values. Then: safemotion check " + f"{name}.yaml (the waypoints' IK",
        "# solutions and the nominal path), safemotion plan, safemotion compare.",
        "# Every field, with its unit, default and range: the documentation's scenario",
        "# reference (Scenario fields).",
        f"name: {name}",
        "description: >-",
        "  CHANGE: what this task is, what the robot carries, who works next to it.",
        "seed: 0",
        "",
        "robot:",
        *r.block,
        "  # CHANGE: the IK seed and posture. Every waypoint's inverse kinematics starts here",
        "  # and is pulled toward it, so it picks the IK branch (elbow up or down, wrist",
        "  # flipped or not) of the whole task; init solved it at the centre of the task,",
        "  # gripper down, from the robot's home posture. `safemotion check` shows each",
        "  # waypoint's solution and warns when two of them lie on different branches.",
        f"  q_home: {_v(q_home, 6)}",
        *r.tail,
        "",
        "# Safety curves: the safe speed [m/s] of a contact as a function of the reflected mass",
        "# [kg] (safemotion curves lists and plots the builtin ones).",
        "curves:",
        "  # CHANGE: who may be hit, and how: energy-limited contact of a sharp edge with an",
        "  # unconstrained upper arm or torso (Kirschner et al. 2024).",
        "  edge_upper_arm: {type: energy_geometry, body: unconstrained_upper_arm_torso, "
        "geometry: edge}",
        "",
        "# Points of interest: the points that may hit a person, each face with its curve.",
        "pois:",
        "  - name: tool_tip                 # CHANGE: add the points of your tool and arm",
        f"    frame: {robot.tcp_frame}",
        "    faces:",
        f"      # the tip's edge along the tool axis ({axis.name} of {robot.tcp_frame}): exposed",
        "      # when the tip moves within 85 degrees of it (cone_deg)",
        f"      - {{axis: {_v(axis.local, 0)}, curve: edge_upper_arm, name: tip_edge}}",
        "",
        "task:",
        f"  frame: {robot.tcp_frame}",
        "  waypoints:",
        f"    # CHANGE: your task's poses (world, [m] and rpy [rad]). rpy {_v(rpy, 6)}",
        "    # points the tool axis down, the orientation nearest the home posture's.",
    ]
    width = max(len(k) for k in pl.waypoints)
    for k, (p, comment) in pl.waypoints.items():
        pad = " " * (width - len(k))
        out.append(f"    {k}:{pad} {{position: {_v(p)}, rpy: {_v(rpy, 6)}}}   # {comment}")
    names = list(pl.waypoints)
    if trocar:
        seq = ["entry", "deep", "side", "deep", "entry"]
        speed, accel = 0.02, 0.2
    else:
        seq = ["above_pick", "pick", "above_pick", "above_place", "place", "above_place"]
        seq.append("above_pick")
        speed, accel = 0.5, 2.0
    assert set(seq) <= set(names)
    out += [
        f"  sequence: [{', '.join(seq)}]   # CHANGE: the order; back to the first: a cycle",
        "  # The cruise speed of the task frame along the lines and its acceleration: they",
        "  # time the nominal path the planners start from and drive the local scheme",
        "  # (safemotion local); the planners (plan, compare) find their own timing, within",
        "  # the joint limits and the safety curves.",
        f"  nominal_speed: {speed:g}               # CHANGE: m/s",
        f"  nominal_acceleration: {accel:g}        # CHANGE: m/s^2",
    ]
    if trocar:
        assert pl.trocar is not None and pl.shaft_axis is not None
        out += [
            "",
            "trocar:",
            f"  position: {_v(pl.trocar)}     # CHANGE: the entry point in the body wall [m]",
            "  shaft_frame: wrist               # the shaft's distal end",
            f"  shaft_axis: {_v(pl.shaft_axis, 0)}           # back up the shaft: s = depth",
            "  insertion_depth: {min: 0.02, max: 0.25}   # CHANGE: allowed depth range [m]",
            "",
            "# A trocar OCP is large: few nodes, one start (safemotion plan --nodes N overrides).",
            "planner: {nodes_per_segment: 8, multistart: 1}",
        ]
    return "\n".join(_aligned(out)) + "\n"


#: Column of the end-of-line comments of the written scenario (longer lines: two spaces).
COMMENT_COLUMN = 40


def _aligned(lines: list[str]) -> list[str]:
    """The lines with their end-of-line comments (``code  # comment``) in one column."""
    out = []
    for line in lines:
        code, sep, comment = line.partition("  #")
        if not sep or not code.strip():
            out.append(line)
            continue
        code = code.rstrip()
        out.append(f"{code.ljust(COMMENT_COLUMN - 2)}  #{comment.rstrip()}".replace("#  ", "# "))
    return out


def _verdict(text: str) -> list[str]:
    """The problems and warnings ``safemotion check`` would print for ``text`` (empty: it
    passes clean): the schema, then the nominal path, which solves every waypoint's IK (and,
    with a trocar, the whole cycle through it) on the way."""
    from safemotion.nominal import nominal_path
    from safemotion.scenario import load_scenario

    with tempfile.TemporaryDirectory(prefix="safemotion-init-") as tmp:
        path = Path(tmp) / "candidate.yaml"
        path.write_text(text)
        try:
            problems = nominal_path(load_scenario(path)).warnings
        except ScenarioError as exc:
            problems = list(exc.problems)
        except SafemotionError as exc:  # IKError, RcmError: a waypoint out of reach
            problems = [str(exc)]
        return [p.replace(f"{path}: ", "") for p in problems]


def run(args: argparse.Namespace) -> int:
    from safemotion.io import atomic_write_text
    from safemotion_app.outputs import check_out_file

    stem = Path(args.name).name.removesuffix(".yaml")
    if not _NAME.fullmatch(stem):
        raise SafemotionError(
            f"NAME: {stem!r} is not a scenario name (expected [a-z0-9_]+, at most 64 "
            "characters: it names the results folder)"
        )
    target = Path(args.name).with_name(f"{stem}.yaml")
    target = check_out_file(target, "NAME", suffix=".yaml")
    if target.exists() and not args.force:
        raise SafemotionError(f"{target} exists (expected a new file; --force overwrites it)")
    r = _resolve(args.robot, args.task)
    tried: list[str] = []
    for pl in _placements(r.model, args.task):
        text = _text(stem, r, args.task, pl)
        problems = _verdict(text)
        if not problems:
            break
        tried.append(problems[0])
    else:
        p_home, _ = r.model.frame_pose(r.model.q_home, r.model.tcp_frame)
        why = (
            f"{len(tried)} tried, the last: {tried[-1]}"
            if tried
            else "inverse kinematics points the tool down at none of the places tried"
        )
        raise SafemotionError(
            f"init: found no {args.task} task for {r.name} around its home TCP position "
            f"{_v(p_home, 3)} m that passes `safemotion check` ({why}); start from a "
            "shipped scenario and place the waypoints by hand"
        )
    target.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(target, text)
    summary = {
        "file": str(target),
        "scenario": stem,
        "robot": r.name,
        "task": args.task,
        "q_home": np.round(pl.q_home, 6).tolist(),
        "waypoints": {k: np.round(p, 4).tolist() for k, (p, _) in pl.waypoints.items()},
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(
        f"wrote {target}: {args.task} on {r.name}, waypoints "
        f"{', '.join(pl.waypoints)}; next: safemotion check {target}",
    )
    print("edit the lines marked CHANGE for your cell", file=sys.stderr)
    return 0
