"""QP whole-body controller benchmark: the time of one control step for 7, 8 and 9 DOF, with
and without the reflected-mass task, and on the trocar scenarios (RCM equality), measured
inside the closed loop on a tracked plan.

    .venv/bin/python bench/bench_wbc.py [--runs R]        (or: make bench)

A control step is ``controller.step(t, q, q̇)``: model update (one pinocchio pass), QP build,
proxsuite solve, the independent residual and torque checks, the observer and the segment
bookkeeping; its wall time is what ``run_closed_loop`` logs (``Log.controller_step_us``), with
the garbage collector paused during the loop as the simulator does (``gc_paused_in_loop`` is
read inside the loop). Every step of every run counts, the first one (solver set-up) too.

The machine is shared: a step during which the process was descheduled shows as a wall time
far above its CPU time. Each step's CPU time (``time.thread_time_ns``, taken by a thin wrapper
around the step, ~0.3 µs) is recorded too: ``preempted_steps`` counts the steps whose wall
time exceeds their CPU time by more than 50 µs, and ``cpu_*`` gives the CPU-time statistics.

Writes bench/out/wbc.json: per robot and task set, ``median_us``, ``p95_us``, ``p99_us``,
``max_us`` (wall, all runs pooled), the median of each run, and the CPU-time statistics.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from common import save, stats

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from plans import joint_plan  # noqa: E402

from qpctrl.sim.simulator import Simulator, StepOutput, run_closed_loop  # noqa: E402
from qpctrl.wbc.controller import QPTrackingController, WBCGains  # noqa: E402
from safemotion.model import RobotModel  # noqa: E402
from safemotion.robots import load_robot  # noqa: E402
from safemotion.safety import POI, Face, curve_from_spec  # noqa: E402

CURVE = {"type": "energy_geometry", "body": "unconstrained_upper_arm_torso", "geometry": "edge"}
ROBOTS = ("iiwa14", "iiwa14_linear_axis", "panda_rcm")
TROCAR_SCENARIOS = ("rcm_ur5", "rcm_panda")  # their toppra plans, the RCM rows in the QP
TARGET_MEDIAN_US, TARGET_P99_US = 100.0, 300.0
PREEMPTED_US = 50.0  # wall − CPU time of a step above this: the process was descheduled


class _TimedController(QPTrackingController):
    """The controller, recording whether the GC runs in the loop and each step's CPU time."""

    def reset(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        super().reset(t, q, qd)
        self.gc_enabled_in_loop = gc.isenabled()
        self.cpu_us: list[float] = []

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> StepOutput:
        c0 = time.thread_time_ns()
        out = super().step(t, q, qd)
        self.cpu_us.append((time.thread_time_ns() - c0) / 1e3)
        return out


def run(name: str, mass_weight: float) -> dict[str, Any]:
    """One closed-loop run: per-step wall and CPU times [µs] and the run's bookkeeping."""
    robot = load_robot(name)
    q0 = robot.q_home.copy()
    q1 = q0 + 0.25 * np.sign(np.random.default_rng(0).normal(size=robot.n)) * 0.5
    q1 = np.clip(q1, robot.limits.q_min + 0.1, robot.limits.q_max - 0.1)
    plan = joint_plan(robot, [q0, q1, q0], ["a", "b", "a"], [1.5, 1.5])
    poi = POI("tip", robot.tcp_frame, [Face([0, 0, 1], curve_from_spec(CURVE))])
    waypoints = {"a": _pose(robot, q0), "b": _pose(robot, q1)}
    gains = WBCGains(w_mass=mass_weight)
    ctrl = _TimedController(robot, plan, robot.tcp_frame, [poi], waypoints, gains=gains)
    sim = Simulator(robot, robot.tcp_frame)
    wall = time.perf_counter()
    log = run_closed_loop(robot, sim, ctrl, q0, plan.t[-1] + 0.5, [poi], settle=0.05)
    return _record(log, ctrl, time.perf_counter() - wall)


def run_trocar(scenario_file: Path) -> dict[str, Any]:
    """One closed-loop run of a trocar scenario (hard RCM equality) on its toppra plan."""
    from planner.toppra_baseline import plan_toppra
    from safemotion.scenario import load_scenario

    sc = load_scenario(scenario_file)
    plan, _ = plan_toppra(sc)
    ctrl = _TimedController(sc.robot, plan, sc.task_frame, sc.pois, sc.waypoints, trocar=sc.trocar)
    sim = Simulator(sc.robot, sc.task_frame)
    wall = time.perf_counter()
    log = run_closed_loop(sc.robot, sim, ctrl, plan.q[0], plan.t[-1] + 0.5, sc.pois)
    return _record(log, ctrl, time.perf_counter() - wall)


def _record(log: Any, ctrl: _TimedController, wall: float) -> dict[str, Any]:
    """One run's per-step wall and CPU times [µs] and bookkeeping (``wall``: loop time [s])."""
    assert log.controller_step_us is not None and log.qp_status is not None
    return {
        "wall_us": np.asarray(log.controller_step_us),
        "cpu_us": np.asarray(ctrl.cpu_us),
        "realtime_factor": float(log.duration / wall),
        "qp_solved_fraction": float(np.mean(log.qp_status == 0)),
        "qp_cold_restarts": ctrl.solver.cold_restarts,
        "gc_paused_in_loop": not ctrl.gc_enabled_in_loop,
        "n_joints": ctrl.robot.n,
        "mass_gradient_period": ctrl.gains.mass_gradient_period,
    }


def _report(key: str, r: dict[str, Any]) -> None:
    print(
        f"{key:<44} n={r['n_joints']}  median {r['median_us']:6.1f} us  "
        f"p99 {r['p99_us']:6.1f} us  max {r['max_us']:7.1f} us  "
        f"(cpu: median {r['cpu_median_us']:6.1f}, p99 {r['cpu_p99_us']:6.1f}; "
        f"{r['preempted_steps']} preempted)",
        flush=True,
    )


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    wall = np.concatenate([r["wall_us"] for r in runs])
    cpu = np.concatenate([r["cpu_us"] for r in runs])
    return {
        **stats(wall),
        "run_medians_us": [float(np.median(r["wall_us"])) for r in runs],
        "first_step_us": [float(r["wall_us"][0]) for r in runs],
        "cpu_median_us": float(np.median(cpu)),
        "cpu_p99_us": float(np.percentile(cpu, 99)),
        "preempted_steps": int(np.sum(wall - cpu > PREEMPTED_US)),
        "steps": int(wall.size),
        "runs": len(runs),
        "gc_paused_in_loop": all(r["gc_paused_in_loop"] for r in runs),
        "realtime_factor": float(np.median([r["realtime_factor"] for r in runs])),
        "qp_solved_fraction": float(np.mean([r["qp_solved_fraction"] for r in runs])),
        "qp_cold_restarts": int(sum(r["qp_cold_restarts"] for r in runs)),
        "n_joints": runs[0]["n_joints"],
        "mass_gradient_period": runs[0]["mass_gradient_period"],
        "target_median_us": TARGET_MEDIAN_US,
        "target_p99_us": TARGET_P99_US,
    }


def _pose(robot: RobotModel, q: np.ndarray) -> pin.SE3:
    p, R = robot.frame_pose(q, robot.tcp_frame)
    return pin.SE3(R, p)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="closed-loop runs per case")
    args = parser.parse_args()
    load_start = list(os.getloadavg())
    results: dict[str, Any] = {}
    for name in ROBOTS:
        for w in (0.0, 1.0):
            key = f"{name} ({'with' if w else 'without'} mass task)"
            r = summarise([run(name, w) for _ in range(args.runs)])
            results[key] = r
            _report(key, r)
    for name in TROCAR_SCENARIOS:
        key = f"{name} (trocar equality)"
        root = Path(__file__).resolve().parents[1] / "scenarios"
        r = summarise([run_trocar(root / f"{name}.yaml") for _ in range(args.runs)])
        results[key] = r
        _report(key, r)
    results["conditions"] = {
        "runs_per_case": args.runs,
        "load_average_start": load_start,  # 1, 5, 15 min; this machine has os.cpu_count() cores
        "load_average_end": list(os.getloadavg()),
        "preempted_threshold_us": PREEMPTED_US,
    }
    print(f"saved {save('wbc', results)}")


if __name__ == "__main__":
    main()
