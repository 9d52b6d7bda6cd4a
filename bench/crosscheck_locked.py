"""Cross-check of the OCP against toppra: the OCP with its null space locked to the nominal
joint path must reproduce toppra's time on that path within 2 % (issue 5, acceptance 3).

    .venv/bin/python bench/crosscheck_locked.py [SCENARIO] [--nodes N]

Both solve the same problem up to discretisation: the nominal joint path (IK along the lines,
null space held nominally), joint velocity, acceleration and torque limits and the safety
curves. The OCP is the scenario's own (free durations, rest at the waypoints) with one joint
tied to the nominal path by the task frame's progress (``OcpOptions.lock_path``), which with
the six task equalities (tube radius and orientation tolerance 0) leaves no null space.
Differences that remain: toppra's grid (``samples``) and its spline between the samples, the
OCP's N nodes and its regularisation. Saved as JSON (``bench/out/crosscheck_locked.json``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import save  # noqa: E402

from planner.ocp import OcpOptions, TaskOcp  # noqa: E402
from planner.toppra_baseline import nominal_paths, plan_toppra  # noqa: E402
from safemotion.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios/pick_place_iiwa.yaml"))
    ap.add_argument("--nodes", type=int, default=20)
    ap.add_argument("--samples", type=int, default=100)
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    paths = tuple(nominal_paths(sc, args.samples))
    _, tst = plan_toppra(sc, samples=args.samples)
    N = args.nodes
    opt = OcpOptions.from_scenario(
        sc, nodes_per_segment=N, lock_path=paths, tube_radius=0.0, orientation_tolerance=0.0
    )
    ocp = TaskOcp(sc, opt)
    pick = np.round(np.linspace(0, args.samples, N + 1)).astype(int)
    q0 = np.vstack([paths[0][pick[:1]]] + [p[pick[1:]] for p in paths])
    res = ocp.solve(ocp.pack(q0, np.asarray(tst["durations_s"], float)))
    ratio = res.total_time / tst["T_s"]
    out = {
        "scenario": sc.name,
        "nodes_per_segment": N,
        "toppra_samples": args.samples,
        "T_toppra_s": tst["T_s"],
        "T_ocp_locked_s": res.total_time,
        "ratio": ratio,
        "within_2_percent": bool(abs(ratio - 1.0) <= 0.02),
        "status": res.status,
        "iterations": res.iterations,
        "solve_time_s": res.solve_time_s,
        "durations_toppra_s": list(tst["durations_s"]),
        "durations_ocp_s": res.durations.tolist(),
        "worst_violations": res.worst_groups()[:4],
    }
    print(
        f"{sc.name}: toppra {tst['T_s']:.3f} s, OCP locked {res.total_time:.3f} s "
        f"(ratio {ratio:.4f}, {res.status}, {res.iterations} it, {res.solve_time_s:.0f} s)"
    )
    print(f"saved {save('crosscheck_locked', out)}")


if __name__ == "__main__":
    main()
