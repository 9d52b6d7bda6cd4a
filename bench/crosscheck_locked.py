"""Cross-check of the OCP against toppra: the OCP with its null space locked to the nominal
joint path must reproduce toppra's time on that path within 2 %.

    .venv/bin/python bench/crosscheck_locked.py [SCENARIO] [--nodes N] [--samples M]

Both solve the same problem up to discretisation: the nominal joint path (IK along the lines,
null space held nominally), joint velocity, acceleration and torque limits and the safety
curves. The OCP is the scenario's own (free durations, rest at the waypoints) with one joint
tied to the nominal path by the task frame's progress (``OcpOptions.lock_path``), which with
the six task equalities (tube radius and orientation tolerance 0) leaves no null space.

Whole cycle by segments: with the null space locked, every waypoint configuration is fixed
(progress 0 or 1 fixes the locked joint, the task pose the other six) and the robot rests
there, so the whole-cycle problem separates exactly into one independent problem per segment;
its optimum is the sum of theirs. Each segment is therefore solved alone (a one-segment
scenario with the same waypoints, ``Scenario.segment_scenario``). The whole-cycle NLP with
the lock did not converge in 3000 iterations (likely: the lock is degenerate where the
progress is clamped at the rest nodes); the separated problems are small.

Differences that remain: toppra's grid (``samples``) and its spline between the samples, the
OCP's N nodes and its regularisation. Saved as JSON
(``bench/out/crosscheck_locked_<scenario>.json``).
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


def locked_segment(sc, nodes: int, samples: int) -> dict:  # type: ignore[no-untyped-def]
    """toppra and the locked OCP on a one-segment scenario: times and solver status."""
    paths = tuple(nominal_paths(sc, samples))
    _, tst = plan_toppra(sc, samples=samples)
    opt = OcpOptions.from_scenario(
        sc, nodes_per_segment=nodes, lock_path=paths, tube_radius=0.0, orientation_tolerance=0.0
    )
    ocp = TaskOcp(sc, opt)
    pick = np.round(np.linspace(0, samples, nodes + 1)).astype(int)
    res = ocp.solve(ocp.pack(paths[0][pick], np.asarray(tst.durations_s, float)))
    return {
        "T_toppra_s": float(tst.durations_s[0]),
        "T_ocp_locked_s": res.total_time,
        "status": res.status,
        "success": res.success,
        "iterations": res.iterations,
        "solve_time_s": res.solve_time_s,
        "worst_violations": res.worst_groups()[:4],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios/pick_place_iiwa.yaml"))
    ap.add_argument("--nodes", type=int, default=40)
    ap.add_argument("--samples", type=int, default=20, help="IK samples per segment (toppra's)")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    segments = []
    for i, (a, b) in enumerate(sc.segments):
        r = locked_segment(sc.segment_scenario(i), args.nodes, args.samples)
        segments.append({"segment": f"{a}->{b}", **r})
        print(
            f"  {a}->{b}: toppra {r['T_toppra_s']:.4f} s, OCP locked {r['T_ocp_locked_s']:.4f} s "
            f"({r['status']}, {r['iterations']} it, {r['solve_time_s']:.1f} s)",
            flush=True,
        )
    T_t = sum(s["T_toppra_s"] for s in segments)
    T_o = sum(s["T_ocp_locked_s"] for s in segments)
    ratio = T_o / T_t
    out = {
        "scenario": sc.name,
        "nodes_per_segment": args.nodes,
        "toppra_samples": args.samples,
        "T_toppra_moving_s": T_t,
        "T_ocp_locked_moving_s": T_o,
        "ratio": ratio,
        "all_converged": all(s["success"] for s in segments),
        "within_2_percent": bool(abs(ratio - 1.0) <= 0.02),
        "segments": segments,
    }
    print(f"{sc.name}: toppra {T_t:.3f} s, OCP locked {T_o:.3f} s (ratio {ratio:.4f})")
    print(f"saved {save(f'crosscheck_locked_{sc.name}', out)}")


if __name__ == "__main__":
    main()
