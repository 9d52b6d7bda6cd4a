"""``safemotion evaluate SCENARIO TRAJECTORY [--json] [--force] [--interpolation cubic]
[--max-samples N] [--max-file-mb M]``: the independent checker on any trajectory: a Plan or
Log ``.npz`` written by safemotion, or a CSV from any other planner (header ``t,q_1..q_n``
and optionally ``qd_1..qd_n,qdd_1..qdd_n``, the joint order of ``safemotion robots --json``;
see :mod:`safemotion.trajectory_csv`).

Prints the checker's metrics (:func:`safemotion.metrics.evaluate`: ``verdict``,
``cycle_time_s``, ``finished``, ``unsafe_samples``, ``max_speed_ratio``,
``limit_violations_total``, ``consistent``, ``resolution``, ``closure``, ...). The checker
judges the motion the positions describe (README, "evaluate"): stored derivatives,
segment tables and simulation options are only compared with it.

Exit codes: 0 the trajectory was judged (whatever the verdict: read ``verdict``); 2 it
cannot be judged: not a regular file (a FIFO, a device, a directory) or larger than
``--max-file-mb``, unreadable, the wrong joints, time not increasing, rows farther apart
than the checker's 1 ms step (``--interpolation cubic`` judges a spline through them and
says so in the verdict), more samples than ``--max-samples``, an artifact made for another
scenario or a Log simulated with other options than the scenario's (``--force`` judges it
anyway: a Log on the heavier of the two payloads, the verdict says so), or stored
derivatives that disagree with its positions (``consistent: false``; the metrics, printed
all the same, are those of the positions).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

from safemotion.artifacts import Plan, load_artifact
from safemotion.exceptions import ArtifactError, SafemotionError
from safemotion.io import MAX_FILE_BYTES, regular_file
from safemotion.scenario import Scenario


def register(subparsers: Any) -> None:
    from safemotion.metrics import ASSUMABLE_INTERPOLATIONS, MAX_SAMPLES

    s = subparsers.add_parser("evaluate", help="judge a Plan, Log or CSV trajectory")
    s.add_argument("file", help="scenario YAML")
    s.add_argument("trajectory", help="Plan or Log .npz, or a CSV t,q_1..q_n[,qd_..,qdd_..]")
    s.add_argument(
        "--force",
        action="store_true",
        help="judge an artifact of another scenario, or a Log simulated with other options",
    )
    s.add_argument(
        "--interpolation",
        choices=ASSUMABLE_INTERPOLATIONS,
        default=None,
        help="judge rows farther apart than 1 ms on this interpolation (the verdict says so)",
    )
    s.add_argument(
        "--max-samples",
        type=int,
        default=MAX_SAMPLES,
        help=f"refuse a trajectory needing more samples at 1 ms (default {MAX_SAMPLES})",
    )
    s.add_argument(
        "--max-file-mb",
        type=float,
        default=MAX_FILE_BYTES / 2**20,
        help=f"refuse a larger trajectory file [MiB] (default {MAX_FILE_BYTES / 2**20:g})",
    )
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_evaluate)


def _limits(args: argparse.Namespace) -> tuple[int, int]:
    """``(max_samples, max_bytes)`` from the arguments, validated."""
    ms = args.max_samples
    if isinstance(ms, bool) or not isinstance(ms, int) or ms < 2:
        raise SafemotionError(f"--max-samples must be an integer >= 2, got {ms!r}")
    mb = args.max_file_mb
    if not (isinstance(mb, (int, float)) and math.isfinite(mb) and mb > 0):
        raise SafemotionError(f"--max-file-mb must be a positive number [MiB], got {mb!r}")
    return ms, int(mb * 2**20)


def load_trajectory(
    scenario: Scenario,
    path: Path,
    force: bool,
    max_bytes: int = MAX_FILE_BYTES,
    max_rows: int | None = None,
) -> Any:
    """The Plan or Log at ``path`` (``.npz`` or ``.csv``), checked against ``scenario``:
    a Plan (or a Log that records its scenario) made for another scenario, and a Log whose
    recorded simulation options differ from the scenario's, are refused unless ``force``."""
    from safemotion.metrics import simulation_mismatch
    from safemotion.trajectory_csv import infer_segments, read_csv

    regular_file(path, max_bytes)
    if path.suffix.lower() == ".csv":
        plan = read_csv(path, scenario.robot, max_bytes, max_rows)
        return dataclasses.replace(plan, segments=infer_segments(scenario, plan))
    artifact = load_artifact(path, max_bytes)
    mismatch = scenario.mismatch(artifact.meta)
    recorded = any(
        k in artifact.meta for k in ("scenario_spec", "scenario_sha256", "scenario_hash")
    )
    if mismatch and not force and (recorded or isinstance(artifact, Plan)):
        raise ArtifactError(
            f"{path} was not made for {scenario.path} (--force to judge it anyway):\n  "
            + "\n  ".join(mismatch)
        )
    sim = simulation_mismatch(scenario, artifact)
    if sim and not force:
        raise ArtifactError(
            f"{path} was simulated with other options than {scenario.path}'s simulation "
            "block (--force to judge it anyway, on the heavier of the two payloads):\n  "
            + "\n  ".join(sim)
        )
    return artifact


def cmd_evaluate(args: argparse.Namespace) -> int:
    from safemotion.metrics import evaluate
    from safemotion.scenario import load_scenario
    from safemotion_app.reach import require_reachable
    from safemotion_app.report.console import format_metrics

    max_samples, max_bytes = _limits(args)
    path = Path(args.trajectory)
    if not path.exists() and path.with_name(path.name + ".npz").exists():
        path = path.with_name(path.name + ".npz")  # the artifacts' ".npz may be omitted"
    if path.exists():  # before anything slow: a FIFO or a device exits at once
        regular_file(path, max_bytes)
    scenario = require_reachable(load_scenario(Path(args.file)))
    artifact = load_trajectory(scenario, path, args.force, max_bytes, max_samples)
    checked = evaluate(
        scenario, artifact, interpolation=args.interpolation, max_samples=max_samples
    )
    if args.json:
        out = {**checked.to_json(), "trajectory": str(args.trajectory)}
        print(json.dumps(out, allow_nan=False))
    else:
        print(format_metrics(checked))
    if not checked.consistent:
        print(
            f"safemotion evaluate: {args.trajectory}: {checked.consistency.joint}: "
            "its stored derivatives disagree with its positions (consistent: false)",
            file=sys.stderr,
        )
        return 2
    return 0
