"""The disturbance matrix of issue 18: the committed plans of a scenario tracked by the QP
controller under disturbances the controller does not know, each Log judged by the checker.

Disturbances (one at a time, on top of the scenario's friction and rotor inertia): payload
0.5 / 1 / 2 / 5 kg at the task frame; a 0.1 s force pulse of 20 / 50 / 100 N in −z and in +y
at t = 2 s; joint position noise 1e-4 / 1e-3 rad. Per run: unsafe samples (the payload
counted: the checker judges the simulated robot), limit violations, finished, tracking error,
and how it ended (finished, safe stop, hard stop). Writes ``results/disturbance_matrix/``
(``matrix.json``, ``matrix.md``) and prints the table.

    .venv/bin/python bench/disturbance_matrix.py [SCENARIO]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

from qpctrl.wbc import run_tracking
from safemotion.artifacts import Plan, software_versions
from safemotion.metrics import evaluate
from safemotion.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]

DISTURBANCES: list[tuple[str, dict[str, Any]]] = [
    ("none", {}),
    *[(f"payload {kg:g} kg", {"payload_kg": kg}) for kg in (0.5, 1.0, 2.0, 5.0)],
    *[
        (f"push {f:g} N {axis}", {"force_pulse": {"t": 2.0, "duration": 0.1, "force": vec}})
        for f in (20.0, 50.0, 100.0)
        for axis, vec in (("-z", [0.0, 0.0, -f]), ("+y", [0.0, f, 0.0]))
    ],
    *[(f"noise {s:g} rad", {"joint_noise_std": s}) for s in (1e-4, 1e-3)],
]


def disturbed(sc: Scenario, change: dict[str, Any]) -> Scenario:
    """``sc`` with ``change`` applied to its ``simulation`` block (validated)."""
    data = sc.spec.simulation.model_dump() | change
    sim = type(sc.spec.simulation).model_validate(data)
    return dataclasses.replace(sc, spec=sc.spec.model_copy(update={"simulation": sim}))


def ending(log: Any, finished: bool) -> str:
    kinds = [e["kind"] for e in log.events]
    parts = ["finished" if finished else "not finished"]
    if "qp_failure" in kinds:
        parts.append("safe stop")
    if "hard stop" in kinds:
        parts.append("hard stop")
    return ", ".join(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="pick_place_iiwa")
    args = parser.parse_args()
    sc = load_scenario(ROOT / "scenarios" / f"{args.scenario}.yaml")
    rows = []
    for method in ("ocp", "toppra"):
        plan = Plan.load(ROOT / "results" / args.scenario / f"plan_{method}.npz")
        for label, change in DISTURBANCES:
            run_sc = disturbed(sc, change)
            t0 = time.perf_counter()
            log, extra = run_tracking(run_sc, plan)
            m = evaluate(run_sc, log)
            rows.append(
                {
                    "method": f"{method}+qp",
                    "disturbance": label,
                    "unsafe_samples": m.unsafe_samples,
                    "unsafe_time_s": m.unsafe_time_s,
                    "max_speed_ratio": m.max_speed_ratio,
                    "limit_violations_total": m.limit_violations_total,
                    "finished": m.finished,
                    "cycle_time_s": m.cycle_time_s,
                    "tracking_max_m": extra["tracking"]["max_m"],
                    "ending": ending(log, m.finished),
                    "verdict": m.verdict,
                    "wall_s": time.perf_counter() - t0,
                }
            )
            r = rows[-1]
            print(
                f"{r['method']:<10} {label:<16} unsafe {r['unsafe_samples']:6d}  limits "
                f"{r['limit_violations_total']:5d}  {r['ending']:<24} tracking "
                f"{1e3 * r['tracking_max_m']:8.2f} mm",
                file=sys.stderr,
                flush=True,
            )
    out = ROOT / "results" / "disturbance_matrix"
    out.mkdir(parents=True, exist_ok=True)
    data = {
        "scenario": args.scenario,
        "scenario_sha256": sc.hash,
        "software": software_versions(),
        "rows": rows,
    }
    (out / "matrix.json").write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    lines = [
        f"# Disturbance matrix: `{args.scenario}`",
        "",
        "Written by `bench/disturbance_matrix.py`: the committed plans tracked by the QP",
        "controller under one disturbance each (plus the scenario's friction and rotor inertia),",
        "judged by the checker on the simulated robot (payload included).",
        "",
        "| plan | disturbance | unsafe samples | over limits | ending | max tracking error |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['disturbance']} | {r['unsafe_samples']} | "
            f"{r['limit_violations_total']} | {r['ending']} | {1e3 * r['tracking_max_m']:.2f} mm |"
        )
    (out / "matrix.md").write_text("\n".join(lines) + "\n")
    print(out / "matrix.md")


if __name__ == "__main__":
    main()
