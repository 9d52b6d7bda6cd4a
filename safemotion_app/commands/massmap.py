"""``safemotion massmap FILE [--waypoint NAME] [--direction X,Y,Z] [--poi NAME] [--json]
[--out PNG] [--grid PNG]``: the reflected mass over one self-motion (paper 1, Fig. 2b)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from safemotion.exceptions import SafemotionError
from safemotion_app.commands import print_json


def register(subparsers: Any) -> None:
    s = subparsers.add_parser(
        "massmap", help="reflected mass over one self-motion (paper 1, Fig. 2b)"
    )
    s.add_argument("file")
    s.add_argument("--waypoint", help="waypoint name (default: the first of the sequence)")
    s.add_argument("--direction", help="X,Y,Z world direction (default: the leaving segment)")
    s.add_argument("--poi", help="POI name (default: the first)")
    s.add_argument("--out", help="PNG file of the self-motion plot")
    s.add_argument("--grid", metavar="PNG", help="linear axis only: (q_x, q3) grid plot")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_massmap)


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
        print_json(result)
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
