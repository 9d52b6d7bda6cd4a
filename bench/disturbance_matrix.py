"""The disturbance matrix: the committed plans of a scenario tracked by the QP
controller under disturbances the controller does not know, each Log judged by the checker.

Disturbances (one at a time, on top of the scenario's friction and rotor inertia): payload
0.5 / 1 / 2 / 5 kg at the task frame; a 0.1 s force pulse of 20 / 50 / 100 N in −z and in +y
at t = 2 s; joint position noise 1e-4 / 1e-3 rad. Per run: unsafe samples (the payload
counted: the checker judges the simulated robot), limit violations, finished, tracking error,
and how it ended (finished, safe stop, hard stop).

A second block declares the heaviest load (``task.payload_kg`` = ``--declared``, default
2 kg; ISO/TS 15066's m_L): planner and controller model it, the simulated robot carries
0 / 0.5 / 1 / 2 / 5 kg (plans made here for that scenario, ocp and toppra). Writes
``results/disturbance_matrix/`` (``matrix.json``, ``matrix.md``) and prints the table.

    .venv/bin/python bench/disturbance_matrix.py [SCENARIO] [--declared KG]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from planner.api import make_plan
from qpctrl.wbc import run_tracking
from safemotion.artifacts import Plan, software_versions
from safemotion.metrics import evaluate
from safemotion.scenario import Scenario, load_scenario, load_scenario_dict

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
PLANS = ("ocp", "toppra")
PAYLOADS = [("none", {}), *[d for d in DISTURBANCES if d[0].startswith("payload")]]


def disturbed(sc: Scenario, change: dict[str, Any]) -> Scenario:
    """``sc`` with ``change`` applied to its ``simulation`` block (validated)."""
    data = sc.spec.simulation.model_dump() | change
    sim = type(sc.spec.simulation).model_validate(data)
    return dataclasses.replace(sc, spec=sc.spec.model_copy(update={"simulation": sim}))


def ending(log: Any, finished: bool) -> str:
    kinds = [e["kind"] for e in log.events]
    parts = ["finished" if finished else "not finished"]
    if "overload" in kinds:
        parts.append("safe stop (overload)")
    elif "qp_failure" in kinds:
        parts.append("safe stop")
    if "hard stop" in kinds:
        parts.append("hard stop")
    return ", ".join(parts)


def declared(sc: Scenario, kg: float) -> Scenario:
    """``sc`` (read from its file) with ``task.payload_kg = kg``."""
    assert sc.path is not None
    data = yaml.safe_load(sc.path.read_text())
    data["task"]["payload_kg"] = kg
    return load_scenario_dict(data, base_dir=sc.path.parent)


def matrix(sc: Scenario, plans: dict[str, Plan], disturbances: list[Any]) -> list[dict[str, Any]]:
    """Track every plan under every disturbance; one row each (printed as it comes)."""
    rows = []
    for method, plan in plans.items():
        for label, change in disturbances:
            run_sc = disturbed(sc, change)
            t0 = time.perf_counter()
            log, extra = run_tracking(run_sc, plan)
            m = evaluate(run_sc, log)
            rows.append(
                {
                    "method": f"{method}+qp",
                    "declared_payload_kg": float(sc.spec.task.payload_kg),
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
                f"{r['method']:<10} {r['declared_payload_kg']:g} kg {label:<16} unsafe "
                f"{r['unsafe_samples']:6d}  limits {r['limit_violations_total']:5d}  "
                f"{r['ending']:<30} tracking {1e3 * r['tracking_max_m']:8.2f} mm",
                file=sys.stderr,
                flush=True,
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="pick_place_iiwa")
    parser.add_argument("--declared", type=float, default=2.0, help="task.payload_kg [kg]")
    args = parser.parse_args()
    sc = load_scenario(ROOT / "scenarios" / f"{args.scenario}.yaml")
    shipped = {m: Plan.load(ROOT / "results" / args.scenario / f"plan_{m}.npz") for m in PLANS}
    rows = matrix(sc, shipped, DISTURBANCES)
    rated = declared(sc, args.declared)
    rows += matrix(rated, {m: make_plan(rated, m, quiet=True)[0] for m in PLANS}, PAYLOADS)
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
        "judged by the checker on the simulated robot (payload included). *Declared*: the",
        "scenario's `task.payload_kg`, the heaviest load the planner and the controller model",
        "(the second block's plans are made for it); the disturbance's payload is what the",
        "simulated robot carries, unknown to both.",
        "",
        "| plan | declared | disturbance | unsafe samples | over limits | ending | "
        "max tracking error |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['declared_payload_kg']:g} kg | {r['disturbance']} | "
            f"{r['unsafe_samples']} | "
            f"{r['limit_violations_total']} | {r['ending']} | {1e3 * r['tracking_max_m']:.2f} mm |"
        )
    (out / "matrix.md").write_text("\n".join(lines) + "\n")
    print(out / "matrix.md")


if __name__ == "__main__":
    main()
