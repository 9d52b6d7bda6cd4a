"""The ``safemotion`` command line.

    safemotion robots [--json]
    safemotion check FILE [--json]
    safemotion curves [--scenario FILE] [--curve NAME ...] [--out PNG] [--json]
    safemotion massmap FILE [--waypoint NAME] [--direction X,Y,Z] [--poi NAME]
                            [--json] [--out PNG] [--grid]

and, one module each in :mod:`safemotion_app.commands`: ``plan``, ``track``, ``evaluate``,
``local``, ``rcm``, ``compare`` (the documentation's command-line reference is generated
from these parsers).

Exit codes, one convention for every command:

* 0: done;
* 1: the problem has no solution (:class:`~safemotion.exceptions.NoSolutionError`: an
  infeasible plan, a solver that did not converge, a run that does not finish), with the
  diagnosis;
* 2: invalid input (scenario file, a waypoint out of reach, names, arguments, artifacts, an
  unusable or busy output path: one line per problem, no traceback, nothing written);
* 130: interrupted (Ctrl-C): one line, no traceback.

``--json`` prints exactly one JSON object on stdout.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from safemotion.exceptions import NoSolutionError, SafemotionError, ScenarioError

#: Exit codes of every command (module docstring).
EXIT_OK, EXIT_NO_SOLUTION, EXIT_INVALID, EXIT_INTERRUPTED = 0, 1, 2, 130


def _print_json(obj: Any) -> None:
    print(json.dumps(obj, indent=2, default=_json_default))


def _json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x)}")


# --------------------------------------------------------------------------------- robots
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
        _print_json(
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


# ---------------------------------------------------------------------------------- check
def cmd_check(args: argparse.Namespace) -> int:
    """Validate a scenario: the schema, then every waypoint's inverse kinematics from
    ``robot.q_home`` (the IK seed); exit 2 naming each problem. Then the nominal path the
    planners start from: each waypoint's IK solution is shown, and a warning (exit 0) names
    each segment whose joint path leaves the joint limits or jumps between IK branches (a
    flipped shoulder, elbow or wrist), with ``robot.q_home`` as the seed to change.
    ``--json``: ``{"ok", "file", "problems"}`` and, when ok, the scenario's summary,
    ``waypoint_q`` (joint values by waypoint [rad or m]) and ``warnings``."""
    from safemotion.nominal import nominal_path
    from safemotion_app.reach import load_reachable

    try:
        sc = load_reachable(args.file)
    except ScenarioError as e:
        if args.json:
            _print_json({"ok": False, "file": str(args.file), "problems": e.problems})
        raise
    segments = sc.segment_names()
    nominal = nominal_path(sc)
    if args.json:
        _print_json(
            {
                "ok": True,
                "file": str(args.file),
                "problems": [],
                "scenario": sc.name,
                "robot": sc.robot.name,
                "n_joints": sc.robot.n,
                "joints": sc.robot.joint_names,
                "pois": [p.name for p in sc.pois],
                "waypoints": list(sc.waypoints),
                "segments": segments,
                "trocar": sc.trocar is not None,
                "waypoint_q": {k: np.round(q, 6).tolist() for k, q in nominal.waypoint_q.items()},
                "warnings": nominal.warnings,
            }
        )
        return EXIT_OK
    print(
        f"OK {args.file}: scenario {sc.name!r}, robot {sc.robot.name} ({sc.robot.n} joints), "
        f"{len(sc.pois)} POI(s), {len(segments)} segment(s): "
        f"{', '.join(segments)}"
        + (", trocar" if sc.trocar is not None else "")
        + "; every waypoint reachable"
    )
    width = max(len(k) for k in nominal.waypoint_q)
    how = "through the trocar, seeded" if sc.trocar is not None else "IK solutions"
    print(f"{how} from robot.q_home [rad or m], joints {', '.join(sc.robot.joint_names)}:")
    for name, q in nominal.waypoint_q.items():
        print(f"  {name:<{width}}  [" + ", ".join(f"{x:7.3f}" for x in q) + "]")
    for w in nominal.warnings:
        print(f"warning: {w}", file=sys.stderr)
    if nominal.warnings:
        print(f"nominal path: {len(nominal.warnings)} warning(s), on stderr")
    else:
        print("nominal path: within the joint limits, no branch switch between waypoints")
    return EXIT_OK


# --------------------------------------------------------------------------------- curves
DEFAULT_CURVES = ("sphere_surrogate", "iso_force:hand_fingers", "iso_force:chest")


def _curve_by_name(name: str) -> Any:
    """A builtin curve by its short name (``iso_force:chest``) or by the name its table shows
    (``iso_force[chest, transient]``, ``sphere_12_5mm_surrogate``,
    ``energy[<body>/<geometry>]``)."""
    import re

    from safemotion.exceptions import CurveError
    from safemotion.safety import builtin_curve, curve_from_spec
    from safemotion.safety.curves import builtin_curve_names

    short = builtin_curve_names()
    if name in short:
        return builtin_curve(name)
    for n in short:
        curve = builtin_curve(n)
        if curve.name == name:
            return curve
    m = re.fullmatch(r"energy\[([^/\]]+)/([^/\]]+)\]", name)
    if m:
        try:
            return curve_from_spec(
                {"type": "energy_geometry", "body": m.group(1), "geometry": m.group(2)}
            )
        except (CurveError, ValueError) as exc:
            raise SafemotionError(f"--curve {name!r}: {exc}") from None
    raise SafemotionError(
        f"--curve: unknown curve {name!r}; valid: {', '.join(short)}, the names the table "
        "shows (e.g. sphere_12_5mm_surrogate, iso_force[chest, transient]) or "
        "energy[<body>/<geometry>] (e.g. energy[unconstrained_hand_forearm/edge])"
    )


def cmd_curves(args: argparse.Namespace) -> int:
    from safemotion.safety import curve_from_spec
    from safemotion_app.report.kernel_figures import plot_curves

    curves = []
    if args.scenario:
        from safemotion.scenario import load_scenario

        curves += list(load_scenario(Path(args.scenario)).curves.values())
    for name in args.curve or ([] if args.scenario else DEFAULT_CURVES):
        curves.append(_curve_by_name(name))
    if not args.scenario and not args.curve:
        curves.append(
            curve_from_spec(
                {
                    "type": "energy_geometry",
                    "body": "unconstrained_hand_forearm",
                    "geometry": "edge",
                }
            )
        )
    masses = [0.5, 1.0, 2.0, 3.5, 5.0, 8.0, 12.0, 20.0]
    table = {c.name: {f"{m:g}": float(c(m)) for m in masses} for c in curves}
    out = None
    if args.out:
        out = str(plot_curves(curves, Path(args.out)))
    if args.json:
        _print_json(
            {
                "curves": [
                    {"name": c.name, "description": c.describe(), "v_safe_m_s": table[c.name]}
                    for c in curves
                ],
                "figure": out,
            }
        )
        return 0
    width = max(len(c.name) for c in curves)
    print(f"{'v_safe [m/s] at m_u [kg]':<{width}}  " + "  ".join(f"{m:>6g}" for m in masses))
    for c in curves:
        print(f"{c.name:<{width}}  " + "  ".join(f"{table[c.name][f'{m:g}']:6.3f}" for m in masses))
    if out:
        print(f"figure: {out}")
    return 0


# -------------------------------------------------------------------------------- massmap
def _parse_direction(text: str) -> np.ndarray:
    try:
        u = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise SafemotionError(
            f"--direction: {text!r} is not X,Y,Z (expected three numbers)"
        ) from None
    if u.shape != (3,) or not np.all(np.isfinite(u)) or np.linalg.norm(u) < 1e-12:
        raise SafemotionError(
            f"--direction: {text!r} (expected a non-zero 3-vector X,Y,Z of finite numbers)"
        )
    return u / np.linalg.norm(u)


def _finite_or_none(x: float) -> float | None:
    """JSON has no inf or NaN: ``None`` stands for them (no exposed face, no reachable sample)."""
    return float(x) if math.isfinite(x) else None


def cmd_massmap(args: argparse.Namespace) -> int:
    from safemotion.exceptions import unknown_choice
    from safemotion.reflected_mass import reflected_mass
    from safemotion.scenario import load_scenario
    from safemotion.selfmotion import mass_grid_linear_axis, trace_self_motion
    from safemotion_app.report.kernel_figures import plot_mass_grid, plot_self_motion

    sc = load_scenario(Path(args.file))
    robot = sc.robot
    waypoint = args.waypoint or sc.sequence[0]
    if waypoint not in sc.waypoints:
        raise SafemotionError(
            "--waypoint: " + unknown_choice("waypoint", waypoint, list(sc.waypoints))
        )
    if args.direction:
        u = _parse_direction(args.direction)
        u_source = "given"
    else:
        i = next((k for k, (a, _) in enumerate(sc.segments) if a == waypoint), None)
        if i is None:
            raise SafemotionError(f"waypoint {waypoint!r} starts no segment: give --direction")
        u = sc.segment_direction(i)
        u_source = f"segment {sc.segment_names()[i]}"
    poi = sc.pois[0]
    if args.poi:
        by_name = {p.name: p for p in sc.pois}
        if args.poi not in by_name:
            raise SafemotionError("--poi: " + unknown_choice("POI", args.poi, list(by_name)))
        poi = by_name[args.poi]
    q0 = sc.waypoint_configuration(waypoint)
    leading = robot.n - 7
    if leading < 0 or (leading > 0 and robot.joint_kind(0) != "prismatic"):
        raise SafemotionError(
            f"massmap needs one redundant DOF (7 arm joints, optionally on a "
            f"linear axis held still); robot {robot.name} has {robot.n}"
        )
    fixed = tuple(range(leading))
    sm = trace_self_motion(
        robot,
        q0,
        u,
        frame=sc.task_frame,
        poi_frame=poi.frame,
        fixed=fixed,
        coordinate=leading + 2,
        with_armature=sc.with_armature,
    )
    # the POI's safe speed in direction u at the nominal posture (the waypoint's IK solution)
    # and at the self-motion's reachable minimum of m_u: the speed range that null-space
    # motion can open at this waypoint (paper 1's idea; paper1_fig5_iiwa's nominal-speed rule
    # uses it)
    _, R_poi = robot.frame_pose(q0, poi.frame)
    m_nominal = reflected_mass(robot, q0, poi.frame, u, with_armature=sc.with_armature)
    m_reach = sm.m_u[sm.reachable]
    m_min = float(m_reach.min()) if m_reach.size else math.nan
    v_nominal = poi.safe_speed(m_nominal, R_poi, u)
    v_min = poi.safe_speed(m_min, R_poi, u) if m_reach.size else math.nan
    result: dict[str, Any] = {
        "scenario": sc.name,
        "robot": robot.name,
        "waypoint": waypoint,
        "poi": poi.name,
        "direction": u.tolist(),
        "direction_source": u_source,
        "q0": q0.tolist(),
        "samples": len(sm.q),
        "closed": sm.closed,
        "max_pose_error_m": float(sm.pose_error.max()),
        "q3_strictly_monotone": bool(np.all(np.diff(sm.dq3) > 0)),
        "m_u_range_kg": [float(sm.m_u.min()), float(sm.m_u.max())],
        "reachable_fraction": float(sm.reachable.mean()),
        "extrema": [e.as_dict() for e in sm.extrema],
        "nominal": {"m_u_kg": m_nominal, "v_safe_m_s": _finite_or_none(v_nominal)},
        "reachable_min": {"m_u_kg": _finite_or_none(m_min), "v_safe_m_s": _finite_or_none(v_min)},
        "figure": None,
    }
    if args.out:
        title = (
            f"{robot.name}: reflected mass of {poi.name} at waypoint {waypoint}, "
            f"u = [{u[0]:.2f}, {u[1]:.2f}, {u[2]:.2f}]"
        )
        result["figure"] = str(plot_self_motion(sm, Path(args.out), title))
    if args.grid:
        if leading != 1:
            raise SafemotionError("--grid needs a robot on a linear axis (iiwa14_linear_axis)")
        qx = q0[0] + np.linspace(-0.3, 0.3, 13)
        grid = mass_grid_linear_axis(robot, q0, u, qx, n_q3=72)
        out = Path(args.grid)
        result["grid_figure"] = str(
            plot_mass_grid(grid, out, f"{robot.name}: m_u of {poi.name} over (q_x, q3)")
        )
        result["grid_m_u_range_kg"] = [float(np.nanmin(grid.m_u)), float(np.nanmax(grid.m_u))]
    if args.json:
        _print_json(result)
        return 0
    print(
        f"{robot.name} at waypoint {waypoint}, POI {poi.name}, u = {np.round(u, 3).tolist()} "
        f"({u_source}): {len(sm.q)} samples, closed={sm.closed}, "
        f"max pose error {sm.pose_error.max():.1e} m"
    )
    for e in sm.extrema:
        print(
            f"  {e.kind}: m_u = {e.m_u_kg:6.3f} kg at Δq3 = {e.dq3:5.2f} rad "
            f"({'reachable' if e.reachable else 'outside joint limits'})"
        )
    for label, m, v in (("nominal posture", m_nominal, v_nominal), ("reachable min", m_min, v_min)):
        print(f"  {label}: m_u = {m:6.3f} kg, v_safe = {v:.4f} m/s (POI {poi.name}, along u)")
    for key in ("figure", "grid_figure"):
        if result.get(key):
            print(f"figure: {result[key]}")
    return 0


# ----------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="safemotion", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser(
        "robots",
        help="list the robot catalogue and the example-robot-data arms",
        description=cmd_robots.__doc__,
    )
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_robots)
    s = sub.add_parser(
        "check",
        help="validate a scenario file (schema, waypoint IK, the nominal path)",
        description=cmd_check.__doc__,
    )
    s.add_argument("file")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_check)
    s = sub.add_parser("curves", help="tabulate and plot safety curves (paper 1, Fig. 1)")
    s.add_argument("--scenario", help="plot the curves of this scenario")
    s.add_argument(
        "--curve",
        action="append",
        help="curve (repeatable): a builtin short name (iso_force:hand_fingers) or a name "
        "the table shows (iso_force[chest, transient], energy[unconstrained_hand_forearm/edge])",
    )
    s.add_argument("--out", help="PNG file")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_curves)
    s = sub.add_parser("massmap", help="reflected mass over one self-motion (paper 1, Fig. 2b)")
    s.add_argument("file")
    s.add_argument("--waypoint", help="waypoint name (default: the first of the sequence)")
    s.add_argument("--direction", help="X,Y,Z world direction (default: the leaving segment)")
    s.add_argument("--poi", help="POI name (default: the first)")
    s.add_argument("--out", help="PNG file of the self-motion plot")
    s.add_argument("--grid", metavar="PNG", help="linear axis only: (q_x, q3) grid plot")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_massmap)
    _register_plugins(sub)
    return p


def _register_plugins(sub: Any) -> None:
    import importlib
    import pkgutil

    import safemotion_app.commands as commands

    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        importlib.import_module(f"safemotion_app.commands.{info.name}").register(sub)


def main(argv: list[str] | None = None) -> int:
    from safemotion.codegen import set_progress
    from safemotion_app.outputs import quiet_mujoco_log

    quiet_mujoco_log()  # no MUJOCO_LOG.TXT in the user's working directory
    try:
        args = build_parser().parse_args(argv)
        set_progress(not getattr(args, "json", False))  # --json: stderr quiet, compiling too
        return int(args.func(args))
    except ScenarioError as e:
        for line in e.problems:
            print(line, file=sys.stderr)
        return EXIT_INVALID
    except NoSolutionError as e:
        print(f"no solution: {e}", file=sys.stderr)
        return EXIT_NO_SOLUTION
    except SafemotionError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        # on a terminal, end the progress line (written with \r) first
        print(("\n" if sys.stderr.isatty() else "") + "interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
