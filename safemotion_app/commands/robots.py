"""``safemotion robots [--json]``: the robot catalogue and the arms of example-robot-data."""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from safemotion_app.commands import print_json


def register(subparsers: Any) -> None:
    s = subparsers.add_parser(
        "robots",
        help="list the robot catalogue and the example-robot-data arms",
        description=cmd_robots.__doc__,
    )
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_robots)


def _robot_row(robot: Any, name: str, source: str, params: dict[str, float]) -> dict[str, Any]:
    """One robot of ``safemotion robots``: what a scenario needs to name and orient it."""
    from safemotion.robots.inspect import gripper_down, tool_axis

    axis = tool_axis(robot)
    _, rpy = gripper_down(robot)
    _, R_home = robot.frame_pose(robot.q_home, robot.tcp_frame)
    limits = robot.limits.as_dict()
    description = robot.description
    if source == "example_robot_data":
        from safemotion.robots.urdf import EXAMPLE_ROBOT_DATA

        limits["a_max"] = None  # a URDF has none: robot.limits.a_max in the scenario
        arm = EXAMPLE_ROBOT_DATA[name]
        description = f"{arm.model} ({arm.urdf})"
    return {
        "name": name,
        "source": source,
        "n_joints": robot.n,
        "description": description,
        "tcp_frame": robot.tcp_frame,
        "tool_axis": axis.name,
        "tcp_axes_at_home": {
            k: np.round(R_home[:, i], 4).tolist() for i, k in enumerate(("x", "y", "z"))
        },
        "gripper_down_rpy": [_angle(x) for x in rpy],
        "joints": robot.joint_names,
        "q_home": np.round(robot.q_home, 6).tolist(),
        "frames": list(robot.extra_frames),
        "params": params,
        "limits": limits,
    }


def _angle(x: float) -> float:
    """An angle [rad] rounded for display, -pi shown as pi."""
    x = round(float(x), 4)
    return abs(x) if abs(abs(x) - round(math.pi, 4)) < 1e-9 or x == 0 else x


def cmd_robots(args: argparse.Namespace) -> int:
    """The catalogue and the arms of example-robot-data: joint count, TCP frame, the TCP axis
    that points out of the hand and the ``rpy`` that points it down (the home posture's
    orientation turned the least), joint limits; ``--json``: one object, ``robots`` (the
    catalogue), ``example_robot_data`` (the names), ``example_robot_data_arms`` (their rows:
    ``limits.a_max`` is null, a URDF has none)."""
    from safemotion.robots import DEFAULT_PARAMS, load_robot, robot_names
    from safemotion.robots.inspect import example_robot_data_arm
    from safemotion.robots.urdf import example_robot_data_names

    rows = [
        _robot_row(load_robot(name), name, "catalogue", DEFAULT_PARAMS[name])
        for name in robot_names()
    ]
    arms = example_robot_data_names()
    arm_rows = [
        _robot_row(example_robot_data_arm(name), name, "example_robot_data", {}) for name in arms
    ]
    if args.json:
        print_json(
            {"robots": rows, "example_robot_data": arms, "example_robot_data_arms": arm_rows}
        )
        return 0
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    console = Console(width=200)
    cols = ("name", "joints", "tcp frame", "tool axis", "gripper down", "description", "limits")
    caption = (
        "tool axis: the TCP frame's axis out of the hand; gripper down: waypoint rpy [rad] "
        "that points it down (the home orientation turned the least); limits: lowest and "
        "highest joint position [rad or m], range over the joints of |q̇| max, |q̈| max "
        "[rad or m per s, s²] and |τ| max [N m or N]; per joint: safemotion robots --json"
    )
    for title, table_rows, key in (
        ("safemotion robot catalogue: robot: {name: NAME}", rows, "name"),
        ("example-robot-data arms: robot: {example_robot_data: NAME}", arm_rows, "erd"),
    ):
        table = Table(title=escape(title), caption=escape(caption))
        for col in cols:
            table.add_column(col)
        for r in table_rows:
            desc = r["description"]
            if key == "name" and r["params"]:
                desc += " (" + ", ".join(f"{k}={v:g}" for k, v in r["params"].items()) + ")"
            table.add_row(
                escape(r["name"]),
                str(r["n_joints"]),
                r["tcp_frame"],
                r["tool_axis"],
                "rpy ["
                + ", ".join(f"{round(x, 3) + 0.0:.4g}" for x in r["gripper_down_rpy"])
                + "]",
                desc,
                _limits_text(r["limits"]),
            )
        console.print(table)
    print(
        "Any URDF: robot: {urdf: PATH, tcp: ..., limits: {a_max: [...]}} in the scenario; an "
        "example-robot-data arm needs robot.limits.a_max too (its URDF has no acceleration "
        "limits). A first scenario: safemotion init NAME --robot ROBOT"
    )
    return 0


def _limits_text(limits: dict[str, Any]) -> str:
    """``q -2.97 to 2.97, v 1.48-1.75, a 10, τ 40-320``: the lowest and highest joint
    position, each other limit's range over the joints (``a`` given in the scenario where the
    robot has none)."""

    def span(key: str) -> str:
        if limits[key] is None:
            return "in the scenario"
        x = np.abs(np.asarray(limits[key], dtype=float))
        lo, hi = float(x.min()), float(x.max())
        return f"{lo:.3g}" if np.isclose(lo, hi) else f"{lo:.3g}-{hi:.3g}"

    q_lo, q_hi = float(np.min(limits["q_min"])), float(np.max(limits["q_max"]))
    return f"q {q_lo:.3g} to {q_hi:.3g}, v {span('v_max')}, a {span('a_max')}, τ {span('tau_max')}"
