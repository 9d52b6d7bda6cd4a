"""``safemotion export PLAN --format csv|json|ros2 [--rate HZ] [--out PATH] [--scenario FILE]
[--force] [--json]``: a Plan's joint trajectory for programs outside safemotion
(:mod:`safemotion.export`).

Samples q, q̇, q̈ under the plan's own interpolation at ``--rate`` (default 1000 Hz for csv and
json, 100 Hz for ros2; at most 10 kHz and one million samples) at ``t0 + k / rate``, the
segment boundaries and the final time, in the robot's joint order. ``csv`` is the layout
``safemotion evaluate`` reads, ``json`` one object with a header and arrays, ``ros2`` a
``trajectory_msgs/msg/JointTrajectory`` YAML document; each carries the joint names, robot,
scenario sha256, limits and the checker's verdict (comment lines in csv and ros2).

The scenario is the plan's own (``meta.scenario_file``, relative to the working directory)
unless ``--scenario`` names it; the plan is judged on it by the independent checker
(:func:`safemotion.metrics.evaluate`). A plan whose verdict is not ``safe`` (unsafe samples,
limit violations, not finished, inconsistent), or made for another scenario, is refused
(exit 2, nothing written) unless ``--force``: the file then starts with
``EXPORTED WITH --force: ...``. The output (default next to the plan: ``<plan stem>.csv``,
``.json`` or ``.yaml``) and ``--rate`` are checked before any work; the file is written
atomically under the output's lock (:mod:`safemotion_app.outputs`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from safemotion.exceptions import ArtifactError, SafemotionError


def register(subparsers: Any) -> None:
    from safemotion.export import DEFAULT_RATE_HZ, FORMATS, MAX_RATE_HZ

    s = subparsers.add_parser("export", help="write a Plan as CSV, JSON or ROS 2 YAML")
    s.add_argument("plan", help="Plan file (.npz) written by `safemotion plan`")
    s.add_argument("--format", required=True, choices=list(FORMATS), dest="fmt")
    s.add_argument(
        "--rate",
        type=float,
        default=None,
        metavar="HZ",
        help="sample rate (default "
        + ", ".join(f"{f} {r:g}" for f, r in DEFAULT_RATE_HZ.items())
        + f" Hz; at most {MAX_RATE_HZ:g})",
    )
    s.add_argument("--out", help="output file (default: next to the plan, <plan stem>.<ext>)")
    s.add_argument("--scenario", help="scenario YAML (default: the one the plan records)")
    s.add_argument(
        "--force",
        action="store_true",
        help="export a plan the checker does not call safe, or made for another scenario "
        "(the file says so)",
    )
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_export)


def _plan_path(text: str) -> Path:
    """The plan file: ``text``, or ``text + ".npz"`` if only that exists (as Plan.load)."""
    p = Path(text)
    alt = p.with_name(p.name + ".npz")
    return alt if p.suffix != ".npz" and not p.exists() and alt.exists() else p


def _scenario_path(args: argparse.Namespace, meta: dict[str, Any]) -> Path:
    if args.scenario:
        return Path(args.scenario)
    recorded = meta.get("scenario_file")
    if not recorded:
        raise ArtifactError(f"{args.plan}: records no scenario file: give --scenario FILE")
    path = Path(str(recorded))
    if not path.is_file():
        raise ArtifactError(
            f"{args.plan}: the scenario it records, {recorded}, is not found from "
            f"{Path.cwd()}: give --scenario FILE"
        )
    return path


def cmd_export(args: argparse.Namespace) -> int:
    """Exit 0: written; 2: invalid input (a bad rate or output path, an unreadable plan, a
    plan the checker does not call safe or made for another scenario, without --force)."""
    from safemotion.artifacts import Plan
    from safemotion.export import (
        DEFAULT_RATE_HZ,
        FORMATS,
        ExportError,
        check_rate,
        check_samples,
        export_header,
        export_plan,
        refusal,
    )
    from safemotion.metrics import evaluate
    from safemotion.scenario import load_scenario
    from safemotion_app.outputs import check_out_file, locked_file
    from safemotion_app.reach import require_reachable

    rate = check_rate(DEFAULT_RATE_HZ[args.fmt] if args.rate is None else args.rate)
    plan_path = _plan_path(args.plan)
    ext = FORMATS[args.fmt]
    if args.out:
        out = check_out_file(args.out, suffix="")
    else:
        out = check_out_file(plan_path.with_name(plan_path.stem + ext), suffix=ext)
    if out.resolve() == plan_path.resolve():
        raise SafemotionError(f"--out: {out} is the plan itself (expected another file)")
    plan = Plan.load(plan_path)
    scenario = require_reachable(load_scenario(_scenario_path(args, plan.meta)))
    check_samples(plan, scenario.robot, rate)
    reasons = []
    mismatch = scenario.mismatch(plan.meta)
    if mismatch:
        reasons.append(f"made for another scenario than {scenario.path}: " + "; ".join(mismatch))
    if reasons and not args.force:  # refused before the checker's work
        raise ExportError(
            f"{plan_path}: not exported: {reasons[0]} (--force to export it anyway; the file "
            "then says so)"
        )
    checked = evaluate(scenario, plan)
    why = refusal(checked)
    if why:
        reasons.append(why)
    if reasons and not args.force:
        raise ExportError(
            f"{plan_path}: not exported: "
            + "; ".join(reasons)
            + " (--force to export it anyway; the file then says so)"
        )
    header = export_header(
        scenario, plan, checked, rate, plan_path=plan_path, forced=reasons if args.force else ()
    )
    with locked_file(out.absolute()):  # absolute: the lock of "." would be "..lock"
        written, n = export_plan(plan, scenario.robot, args.fmt, out, rate, header)
    result = {
        "path": str(written),
        "format": args.fmt,
        "rate_hz": rate,
        "samples": n,
        "verdict": checked.verdict,
        "forced": header["forced"],
    }
    if args.json:
        print(json.dumps(result, allow_nan=False))
        return 0
    for line in result["forced"]:
        print(line)
    print(f"wrote {written} ({args.fmt}, {n} samples at {rate:g} Hz, verdict {checked.verdict})")
    return 0
