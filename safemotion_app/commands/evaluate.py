"""``safemotion evaluate SCENARIO TRAJECTORY [--json] [--force]``: the independent checker on
any trajectory: a Plan or Log ``.npz`` written by safemotion, or a CSV from any other planner
(header ``t,q_1..q_n`` and optionally ``qd_1..qd_n,qdd_1..qdd_n``, the joint order of
``safemotion robots --json``; see :mod:`safemotion.trajectory_csv`).

Prints the checker's metrics (:func:`safemotion.metrics.evaluate`: ``verdict``,
``cycle_time_s``, ``finished``, ``unsafe_samples``, ``max_speed_ratio``,
``limit_violations_total``, ``consistent``, ...). A CSV has no segments: they are found from
the scenario's waypoints (:func:`safemotion.trajectory_csv.infer_segments`).

Exit codes: 0 the trajectory was judged (whatever the verdict: read ``verdict``); 2 it
cannot be judged: unreadable, the wrong joints, time not increasing, an artifact made for
another scenario (``--force`` judges it anyway), or derivatives that do not integrate to
its positions (``consistent: false``; the metrics, printed all the same, are then those of
derivatives reconstructed from the positions).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from safemotion.artifacts import Plan, load_artifact
from safemotion.exceptions import ArtifactError
from safemotion.scenario import Scenario


def register(subparsers: Any) -> None:
    s = subparsers.add_parser("evaluate", help="judge a Plan, Log or CSV trajectory")
    s.add_argument("file", help="scenario YAML")
    s.add_argument("trajectory", help="Plan or Log .npz, or a CSV t,q_1..q_n[,qd_..,qdd_..]")
    s.add_argument("--force", action="store_true", help="judge an artifact of another scenario")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_evaluate)


def load_trajectory(scenario: Scenario, path: Path, force: bool) -> Any:
    """The Plan or Log at ``path`` (``.npz`` or ``.csv``), checked against ``scenario``."""
    from safemotion.trajectory_csv import infer_segments, read_csv

    if path.suffix.lower() == ".csv":
        plan = read_csv(path, scenario.robot)
        return dataclasses.replace(plan, segments=infer_segments(scenario, plan))
    artifact = load_artifact(path)
    mismatch = scenario.mismatch(artifact.meta)
    recorded = any(
        k in artifact.meta for k in ("scenario_spec", "scenario_sha256", "scenario_hash")
    )
    if mismatch and not force and (recorded or isinstance(artifact, Plan)):
        raise ArtifactError(
            f"{path} was not made for {scenario.path} (--force to judge it anyway):\n  "
            + "\n  ".join(mismatch)
        )
    return artifact


def cmd_evaluate(args: argparse.Namespace) -> int:
    from safemotion.metrics import evaluate
    from safemotion.scenario import load_scenario
    from safemotion_app.reach import require_reachable
    from safemotion_app.summary import format_metrics

    scenario = require_reachable(load_scenario(Path(args.file)))
    artifact = load_trajectory(scenario, Path(args.trajectory), args.force)
    checked = evaluate(scenario, artifact)
    if args.json:
        out = {**checked.to_json(), "trajectory": str(args.trajectory)}
        print(json.dumps(out, allow_nan=False))
    else:
        print(format_metrics(checked))
    if not checked.consistent:
        print(
            f"safemotion evaluate: {args.trajectory}: {checked.consistency.joint}: "
            "its derivatives do not integrate to its positions (consistent: false)",
            file=sys.stderr,
        )
        return 2
    return 0
