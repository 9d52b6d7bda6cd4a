"""Benchmark: one control step of the local scheme (paper 1) -- SMU + attractive-potential
mass minimisation with the goal search (iteration cap per cycle), impedance controller
included -- for the 7-DOF iiwa14 and the 8-DOF iiwa14 on a linear axis.

The step is timed in the middle of the critical downward segment (7 DOF) / of the sideways
motion (8 DOF), with the goal search running (not yet terminated) and re-started every 200
calls so that the searching iterations, not only the cheap tracking ones, are timed.
Target (issue 3): median <= 150 us, p99 <= 500 us.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import report, save, time_calls  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def step_timer(scenario_file: str, advance: float) -> tuple[object, int]:
    from qpctrl.local import LocalController, LocalOptions
    from safemotion.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / scenario_file)
    ctrl = LocalController(sc, LocalOptions.for_controller("smu+massmin", "potential"))
    q = sc.waypoint_configuration(sc.sequence[0])
    qd = np.zeros(sc.robot.n)
    ctrl.reset(0.0, q, qd)
    # advance the reference into the segment (the controller's state, robot held at q)
    t = 0.0
    for _ in range(int(advance / 1e-3)):
        ctrl.step(t, q, qd)
        t += 1e-3
    calls = [0]

    def one() -> None:
        calls[0] += 1
        if calls[0] % 200 == 0 and ctrl.mm is not None:
            ctrl.mm.restart(q, ctrl.ref.direction, ctrl._pose(q))
        ctrl.step(t, q, qd)

    return one, sc.robot.n


def main() -> None:
    results = {}
    for name, file, adv in (
        ("local_step_7dof_iiwa14", "pick_place_iiwa.yaml", 0.3),
        ("local_step_8dof_linear_axis", "linear_axis_iiwa.yaml", 0.5),
    ):
        fn, n = step_timer(file, adv)
        stats = time_calls(fn, repeats=3000, warmup=200)
        stats["target_median_us"] = 150.0
        stats["target_p99_us"] = 500.0
        stats["n_joints"] = n
        report(f"{name} (SMU + potential + goal search)", stats, target_us=150.0)
        results[name] = stats
    print(f"saved {save('local', results)}")


if __name__ == "__main__":
    main()
