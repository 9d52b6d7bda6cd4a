"""Planner robustness against its start: the whole-cycle OCP of a scenario
solved from its first start (toppra) and from copies of it with every joint position perturbed
by ``--eps`` rad (seeded), as ``make_plan`` plans (the control margin applied). Records per
start IPOPT's status, iterations, solve time and the cycle time, and the spread of the cycle
times (target: within 0.2 %, every start Solve_Succeeded). Saved as
``bench/out/bench_planner_starts.json``.

    .venv/bin/python bench/bench_planner_starts.py [SCENARIO] [--starts 5] [--eps 1e-6]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import save  # noqa: E402

from planner.api import with_control_margin  # noqa: E402
from planner.guesses import guesses  # noqa: E402
from planner.ocp import OcpOptions, TaskOcp  # noqa: E402
from safemotion.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="rcm_ur5")
    ap.add_argument("--starts", type=int, default=5)
    ap.add_argument("--eps", type=float, default=1e-6)
    args = ap.parse_args()
    sc = load_scenario(ROOT / "scenarios" / f"{args.scenario}.yaml")
    sc = with_control_margin(sc, float(sc.spec.planner.control_margin))
    ocp = TaskOcp(sc, OcpOptions.from_scenario(sc))
    g = guesses(sc, ocp.exposure, ocp.N, 1)[0]
    rng = np.random.default_rng(sc.seed)
    runs = []
    for i in range(args.starts):
        q = g.q + (rng.uniform(-args.eps, args.eps, g.q.shape) if i else 0.0)
        res = ocp.solve(ocp.pack(q, g.durations), f"{g.name}+{i}")
        runs.append(
            {
                "perturbed": bool(i),
                "status": res.status,
                "iterations": res.iterations,
                "solve_time_s": res.solve_time_s,
                "T_s": res.total_time,
            }
        )
        print(f"start {i}: {res.status}, {res.iterations} it, T = {res.total_time:.5f} s")
    T = np.array([r["T_s"] for r in runs])
    out = {
        "scenario": args.scenario,
        "eps_rad": args.eps,
        "starts": runs,
        "T_spread": float(T.max() / T.min() - 1.0),
        "all_succeeded": all(r["status"] == "Solve_Succeeded" for r in runs),
        "target_spread": 0.002,
    }
    print(f"spread of T: {100 * out['T_spread']:.3f} % (target 0.2 %)")
    print(f"saved {save('bench_planner_starts', out)}")


if __name__ == "__main__":
    main()
