"""RCM benchmarks: one control step of each RCM controller, and the RCM kinematics terms.

    .venv/bin/python bench/bench_rcm.py

Each controller step is timed on ``scenarios/rcm_ur5.yaml`` (and the position controller also
on ``rcm_panda.yaml``) at configurations along the task: the controller is reset at the
start waypoint's IK solution and stepped at 1 kHz through the reference with the measured
state held at a waypoint configuration (what one call costs, not a closed loop). Prints one
line per benchmark and writes bench/out/rcm.json. Target: median <= 100 us per step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from common import report, save, time_calls

from qpctrl.rcm.control import (
    RcmGains,
    RcmPath,
    make_controller,
    waypoint_configurations,
)
from safemotion.rcm import PaperRcm, RcmConstraint
from safemotion.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
TARGET_US = 100.0


def _controller_bench(path: Path, kind: str) -> tuple[dict[str, float], str]:
    sc = load_scenario(path)
    robot = sc.robot
    rcm = RcmConstraint.from_trocar(robot, sc.trocar)
    paper = PaperRcm(robot, rcm.position, ee_frame=sc.task_frame)
    qs = list(waypoint_configurations(sc, rcm, paper).values())
    ref = RcmPath(sc)
    tissue = None
    if sc.spec.simulation.tissue is not None:
        from qpctrl.sim.bodywall import TissueSurface

        t = sc.spec.simulation.tissue
        tissue = TissueSurface(t.point, t.normal, t.stiffness, t.damping, sc.task_frame)
    gains = RcmGains.from_spec(sc.spec.controller.rcm)
    force = np.array([0.0, 0.0, 1.0])
    ctrl = make_controller(
        kind, robot, rcm, ref, gains, sc.task_frame, sc.q_home, lambda: force, tissue
    )
    ctrl.reset(0.0, qs[0], np.zeros(robot.n))
    state = {"k": 0}
    qd = np.zeros(robot.n)

    n_steps = int(ref.duration * 1000)

    def step() -> None:
        k = state["k"] = state["k"] + 1
        t = (k % n_steps + 1) * 1e-3
        ctrl.t_prev = t - 1e-3  # a bench call, not a closed loop: no time-order check
        ctrl.step(t, qs[k % len(qs)], qd)

    stats = time_calls(step, 5000, warmup=200)
    return stats, f"{sc.name}: {kind} control step ({robot.n} joints)"


def main() -> None:
    results: dict[str, object] = {}
    for path, kind in (
        (ROOT / "scenarios/rcm_ur5.yaml", "position"),
        (ROOT / "scenarios/rcm_ur5.yaml", "impedance"),
        (ROOT / "scenarios/rcm_ur5.yaml", "hybrid"),
        (ROOT / "scenarios/rcm_panda.yaml", "position"),
    ):
        stats, name = _controller_bench(path, kind)
        report(name, stats, TARGET_US)
        results[name] = {**stats, "target_median_us": TARGET_US}

    sc = load_scenario(ROOT / "scenarios/rcm_ur5.yaml")
    robot = sc.robot
    rcm = RcmConstraint.from_trocar(robot, sc.trocar)
    rng = np.random.default_rng(0)
    qs = [robot.random_configuration(rng) for _ in range(64)]
    qd = rng.normal(size=robot.n)
    it = iter(range(10**9))
    fun = rcm.casadi_function
    for name, fn in (
        ("J_rcm, e, s (numeric, 8 DOF)", lambda: rcm.terms(qs[next(it) % 64])),
        ("J_rcm dot q_dot (numeric, 8 DOF)", lambda: rcm.jdot_qdot(qs[next(it) % 64], qd)),
        ("e, s, J_rcm, Jdot q_dot (CasADi Function)", lambda: fun(qs[next(it) % 64], qd)),
    ):
        stats = time_calls(fn, 5000)
        report(name, stats)
        results[name] = {**stats, "target_median_us": None}
    print(f"saved {save('rcm', results)}")


if __name__ == "__main__":
    main()
