"""``safemotion check FILE [--json]``: validate a scenario file (schema, waypoint IK, the
nominal path)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from safemotion.exceptions import ScenarioError
from safemotion_app.commands import print_json


def register(subparsers: Any) -> None:
    s = subparsers.add_parser(
        "check",
        help="validate a scenario file (schema, waypoint IK, the nominal path)",
        description=cmd_check.__doc__,
    )
    s.add_argument("file")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_check)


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
            print_json({"ok": False, "file": str(args.file), "problems": e.problems})
        raise
    segments = sc.segment_names()
    nominal = nominal_path(sc)
    if args.json:
        print_json(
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
        return 0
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
    return 0
