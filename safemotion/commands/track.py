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

import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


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
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_track)


def tracking_error(robot: Any, frame: str, log: Any, plan: Any) -> np.ndarray:
    """Task-frame position error [m] of each Log sample against the plan at the same time."""
    q_plan = plan.sample(np.clip(log.t, plan.t[0], plan.t[-1]))[0]
    return np.array(
        [
            np.linalg.norm(robot.frame_pose(a, frame)[0] - robot.frame_pose(b, frame)[0])
            for a, b in zip(log.q, q_plan, strict=True)
        ]
    )


def run_tracking(
    scenario: Any, plan: Any, mass_weight: float = 0.0, progress: bool = False
) -> tuple[Any, dict[str, Any]]:
    """Simulate the QP controller on ``plan``; return the Log and the added metric keys."""
    from qpctrl.qp import STATUS_NAMES
    from qpctrl.sim import SimOptions, Simulator, run_closed_loop
    from qpctrl.wbc import QPTrackingController, WBCGains

    robot = scenario.robot
    gains = WBCGains(w_mass=mass_weight)
    ctrl = QPTrackingController(
        robot,
        plan,
        scenario.task_frame,
        scenario.pois,
        scenario.waypoints,
        gains=gains,
        with_armature=scenario.with_armature,
        trocar=scenario.trocar,
    )
    options = SimOptions.from_scenario(scenario)
    sim = Simulator(robot, scenario.task_frame, options)
    margin = float(getattr(scenario.spec.simulation, "duration_margin", 1.0))

    def report(t: float, t_max: float) -> None:
        print(f"\rsimulated {t:6.2f} / {t_max:.2f} s", end="", file=sys.stderr, flush=True)

    wall = time.perf_counter()
    log = run_closed_loop(
        robot,
        sim,
        ctrl,
        plan.q[0],
        plan.t[-1] + margin,
        scenario.pois,
        with_armature=scenario.with_armature,
        settle=0.05,
        meta={
            "scenario": scenario.name,
            "scenario_hash": scenario.hash,
            "plan": plan.meta.get("method", ""),
        },
        progress=report if progress else None,
    )
    wall = time.perf_counter() - wall
    if progress:
        print(file=sys.stderr)
    us = log.controller_step_us
    assert us is not None and log.qp_status is not None  # the QP controller logs both
    statuses, counts = np.unique(log.qp_status, return_counts=True)
    err = tracking_error(robot, scenario.task_frame, log, plan)
    extra = {
        "controller": "qp",
        "controller_step_us": {
            "median": float(np.median(us)),
            "p95": float(np.percentile(us, 95)),
            "p99": float(np.percentile(us, 99)),
            "max": float(us.max()),
        },
        "qp_status_counts": {
            STATUS_NAMES.get(int(s), str(s)): int(c) for s, c in zip(statuses, counts, strict=True)
        },
        "qp_cold_restarts": ctrl.solver.cold_restarts,
        "tracking": {"rms_m": float(np.sqrt(np.mean(err**2))), "max_m": float(err.max())},
        "plan_cycle_time_s": float(plan.segments[-1].t1 - plan.segments[0].t0)
        if plan.segments
        else float(plan.duration),
        "events": log.events,
        "realtime_factor": float(log.duration / wall) if wall > 0 else None,
        "mass_task_weight": mass_weight,
    }
    return log, extra


def cmd_track(args: Any) -> int:
    from safemotion.artifacts import Plan
    from safemotion.metrics import evaluate, format_metrics
    from safemotion.scenario import load_scenario

    scenario = load_scenario(Path(args.file))
    plan = Plan.load(args.plan)
    if plan.joint_names != scenario.robot.joint_names:
        from safemotion.exceptions import ArtifactError

        raise ArtifactError(
            f"{args.plan}: joints {plan.joint_names} do not match robot "
            f"{scenario.robot.name} {scenario.robot.joint_names}"
        )
    log, extra = run_tracking(scenario, plan, args.mass_min, progress=not args.json)
    out = (
        Path(args.out)
        if args.out
        else (Path("results") / scenario.name / f"track_{Path(args.plan).stem}.npz")
    )
    path = log.save(out)
    metrics = evaluate(scenario, log)
    metrics.update(extra)
    metrics["log"] = str(path)
    cycle = metrics.get("cycle_time_s")
    if cycle and extra["plan_cycle_time_s"]:
        metrics["cycle_time_ratio_to_plan"] = cycle / extra["plan_cycle_time_s"]
    if args.json:
        print(json.dumps(metrics, indent=2, allow_nan=False, default=float))
        return 0
    print(format_metrics(metrics))
    step = extra["controller_step_us"]
    print(
        f"controller step: median {step['median']:.0f} us, p99 {step['p99']:.0f} us; "
        f"QP status {extra['qp_status_counts']}; tracking rms "
        f"{extra['tracking']['rms_m'] * 1e3:.3f} mm, max {extra['tracking']['max_m'] * 1e3:.3f}"
        f" mm; log {path}"
    )
    return 0
