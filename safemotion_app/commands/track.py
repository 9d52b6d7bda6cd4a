"""``safemotion track FILE --plan PATH [--mass-min W] [--json] [--out PATH]``: track a Plan
with the QP whole-body controller in MuJoCo at 1 kHz, write the Log, print the checker's
metrics plus the controller's own keys.

Added keys: ``controller_step_us`` (``median``, ``p95``, ``p99``, ``max`` of the per-step
controller time), ``qp_status_counts`` (status name -> steps), ``tracking`` (task-frame
position error against the plan at the same time: ``rms_m``, ``max_m``), ``plan_cycle_time_s``,
``cycle_time_ratio_to_plan``, ``events``, ``log``, ``realtime_factor`` (simulated / wall time).
The Log goes to ``results/<scenario>/track_<plan stem>.npz`` unless ``--out`` is given.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

from safemotion.exceptions import SafemotionError


def register(subparsers: Any) -> None:
    s = subparsers.add_parser("track", help="track a Plan with the QP controller in MuJoCo")
    s.add_argument("file", help="scenario YAML")
    s.add_argument("--plan", required=True, help="Plan file (.npz) written by `safemotion plan`")
    s.add_argument(
        "--mass-min",
        type=float,
        default=0.0,
        metavar="W",
        help="weight of the reflected-mass task (0: off)",
    )
    s.add_argument("--out", help="Log file (default results/<scenario>/track_<plan>.npz)")
    s.add_argument(
        "--force",
        action="store_true",
        help="track a plan made for another scenario (the Log records the differences)",
    )
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_track)


def cmd_track(args: Any) -> int:
    """Exit 0: tracked and judged; 1: the run did not finish its segments; 2: bad input
    (a plan made for another scenario without ``--force``, joints that do not match)."""
    from qpctrl.wbc import run_tracking
    from safemotion.artifacts import Plan
    from safemotion.exceptions import ArtifactError
    from safemotion.metrics import evaluate
    from safemotion.scenario import load_scenario
    from safemotion_app.outputs import check_out_file, locked_file
    from safemotion_app.reach import require_reachable
    from safemotion_app.report.console import format_metrics, format_step_time

    if not math.isfinite(args.mass_min) or args.mass_min < 0:
        raise SafemotionError(
            f"--mass-min: {args.mass_min!r} (expected a finite weight >= 0; 0: task off)"
        )
    scenario = load_scenario(Path(args.file))
    out = check_out_file(
        Path(args.out)
        if args.out
        else (Path("results") / scenario.name / f"track_{Path(args.plan).stem}.npz")
    )
    require_reachable(scenario)
    plan = Plan.load(args.plan)
    if plan.joint_names != scenario.robot.joint_names:
        raise ArtifactError(
            f"{args.plan}: joints {plan.joint_names} do not match robot "
            f"{scenario.robot.name} {scenario.robot.joint_names}"
        )
    mismatch = scenario.mismatch(plan.meta)
    if mismatch and not args.force:
        raise ArtifactError(
            f"{args.plan} was not made for {args.file} (--force to track it anyway):\n  "
            + "\n  ".join(mismatch)
        )
    with locked_file(out):
        log, extra = run_tracking(scenario, plan, args.mass_min, progress=not args.json)
        if mismatch:
            log = dataclasses.replace(log, meta={**log.meta, "forced_plan_mismatch": mismatch})
        path = log.save(out)
    checked = evaluate(scenario, log)
    metrics = {**checked.to_json(), **extra, "log": str(path)}
    cycle = checked.cycle_time_s
    if cycle and extra["plan_cycle_time_s"]:
        metrics["cycle_time_ratio_to_plan"] = cycle / extra["plan_cycle_time_s"]
    code = 0 if checked.finished else 1
    if args.json:
        print(json.dumps(metrics, indent=2, allow_nan=False, default=float))
        return code
    print(format_metrics(checked))
    print(
        f"{format_step_time(extra)}; "
        f"QP status {extra['qp_status_counts']}; tracking rms "
        f"{extra['tracking']['rms_m'] * 1e3:.3f} mm, max {extra['tracking']['max_m'] * 1e3:.3f}"
        f" mm; log {path}"
    )
    return code
