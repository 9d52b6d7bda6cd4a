"""Benchmark: one control step of the local scheme (paper 1) as it runs in the closed loop --
model update, SMU, reference, impedance law, null-space torque with the goal search
(attractive-potential variant, iteration cap per cycle), torque clipping -- for the 7-DOF
iiwa14 (``pick_place_iiwa``) and the 8-DOF iiwa14 on a linear axis (``linear_axis_iiwa``).

What is timed: ``LocalController.step`` inside :func:`qpctrl.local.scheme.run_local` (MuJoCo closed
loop, the loop's own per-step timer ``Log.controller_step_us``, garbage collector paused as in
the loop) over every control step of the whole scenario: goal-search restarts at each new
segment, the searching cycles after them and the tracking cycles in between all count as
often as they occur. The simulation step is not timed.

The closed loop is deterministic (checked: every run gives the same torques), so step k does
the same computation in every run; ``median_us``/``p99_us`` are the statistics of each step's
minimum over ``REPEATS`` runs, which removes the preemptions by other processes on a shared
machine but keeps every deterministic cost (restarts, searching cycles). ``raw_*`` pool all
runs' samples unfiltered. Target: median <= 150 us, p99 <= 500 us (a 1 kHz loop with room
for the simulation).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import report, save, stats  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 3


def closed_loop_steps(scenario_file: str, repeats: int = REPEATS) -> tuple[np.ndarray, int]:
    """Per-step controller times [µs] of ``repeats`` closed-loop runs (repeats, T − 1), and n."""
    from qpctrl.local.scheme import run_local
    from safemotion.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / scenario_file)
    runs, tau0 = [], None
    for _ in range(repeats):
        log = run_local(sc, "smu+massmin", "potential")
        assert log.controller_step_us is not None
        if tau0 is None:
            tau0 = log.tau
        elif not np.array_equal(log.tau, tau0):
            raise RuntimeError("closed loop not deterministic: per-step minimum not valid")
        runs.append(np.asarray(log.controller_step_us[1:]))  # the first step warms up
    return np.array(runs), sc.robot.n


def main() -> None:
    results = {}
    for name, file in (
        ("local_step_7dof_iiwa14", "pick_place_iiwa.yaml"),
        ("local_step_8dof_linear_axis", "linear_axis_iiwa.yaml"),
    ):
        runs, n = closed_loop_steps(file)
        best = stats(runs.min(axis=0))
        raw = stats(runs.ravel())
        st: dict[str, object] = dict(best)
        st.update({f"raw_{k}": v for k, v in raw.items() if k != "repeats"})
        st.update(
            scenario=file,
            runs=REPEATS,
            target_median_us=150.0,
            target_p99_us=500.0,
            n_joints=n,
            met=best["median_us"] <= 150.0 and best["p99_us"] <= 500.0,
        )
        report(f"{name} (closed loop, per-step min)", best, target_us=150.0)
        report(f"{name} (closed loop, raw)", raw)
        results[name] = st
    print(f"saved {save('local', results)}")


if __name__ == "__main__":
    main()
