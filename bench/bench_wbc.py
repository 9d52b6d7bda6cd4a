"""QP whole-body controller benchmark: one control step (model update, QP build, solve,
checks) for 7, 8 and 9 DOF, measured inside the closed loop on a tracked plan.

    .venv/bin/python bench/bench_wbc.py        (or: make bench)

Writes bench/out/wbc.json (median, p95, p99 per robot, and the real-time factor).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from common import save

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from plans import joint_plan  # noqa: E402

from qpctrl.sim import Simulator, run_closed_loop  # noqa: E402
from qpctrl.wbc import QPTrackingController, WBCGains  # noqa: E402
from safemotion.robots import load_robot  # noqa: E402
from safemotion.safety import POI, Face, curve_from_spec  # noqa: E402

CURVE = {"type": "energy_geometry", "body": "unconstrained_upper_arm_torso", "geometry": "edge"}


def run(name: str, mass_weight: float) -> dict[str, float]:
    robot = load_robot(name)
    q0 = robot.q_home.copy()
    q1 = q0 + 0.25 * np.sign(np.random.default_rng(0).normal(size=robot.n)) * 0.5
    q1 = np.clip(q1, robot.limits.q_min + 0.1, robot.limits.q_max - 0.1)
    plan = joint_plan(robot, [q0, q1, q0], ["a", "b", "a"], [1.5, 1.5])
    poi = POI("tip", robot.tcp_frame, [Face([0, 0, 1], curve_from_spec(CURVE))])
    waypoints = {"a": _pose(robot, q0), "b": _pose(robot, q1)}
    ctrl = QPTrackingController(
        robot, plan, robot.tcp_frame, [poi], waypoints, gains=WBCGains(w_mass=mass_weight)
    )
    sim = Simulator(robot, robot.tcp_frame)
    wall = time.perf_counter()
    log = run_closed_loop(robot, sim, ctrl, q0, plan.t[-1] + 0.5, [poi], settle=0.05)
    wall = time.perf_counter() - wall
    us = log.controller_step_us[10:]  # first steps: allocations
    return {
        "median_us": float(np.median(us)),
        "p95_us": float(np.percentile(us, 95)),
        "p99_us": float(np.percentile(us, 99)),
        "steps": int(len(us)),
        "realtime_factor": float(log.duration / wall),
        "n_joints": robot.n,
        "qp_solved_fraction": float(np.mean(log.qp_status == 0)),
    }


def _pose(robot, q):  # type: ignore[no-untyped-def]
    import pinocchio as pin

    p, R = robot.frame_pose(q, robot.tcp_frame)
    return pin.SE3(R, p)


def main() -> None:
    results = {}
    for name in ("iiwa14", "iiwa14_linear_axis", "panda_rcm"):
        for w in (0.0, 1.0):
            key = f"{name} ({'with' if w else 'without'} mass task)"
            r = run(name, w)
            results[key] = {**r, "target_median_us": 100.0, "target_p99_us": 300.0}
            print(
                f"{key:<44} n={r['n_joints']}  median {r['median_us']:6.1f} us  "
                f"p99 {r['p99_us']:6.1f} us  real-time x{r['realtime_factor']:.2f}",
                flush=True,
            )
    print(f"saved {save('wbc', results)}")


if __name__ == "__main__":
    main()
