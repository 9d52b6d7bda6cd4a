"""What an unknown payload does to safety, as the checker now sees it.

Tracks the committed OCP plan of a scenario with the QP controller while the simulated robot
carries a payload the controller does not know, and judges each Log twice: on the robot that
was simulated (the checker's rule) and, for comparison, on the bare robot (what the checker
did before it judged Logs on the simulated robot). Writes ``bench/out/payload_check.json``.

    .venv/bin/python bench/payload_check.py [SCENARIO] [--payloads 1 2 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from qpctrl.wbc import run_tracking
from safemotion.artifacts import Plan
from safemotion.metrics import evaluate
from safemotion.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="pick_place_iiwa")
    parser.add_argument("--payloads", type=float, nargs="+", default=[1.0, 2.0, 5.0])
    args = parser.parse_args()
    sc = load_scenario(ROOT / "scenarios" / f"{args.scenario}.yaml")
    plan = Plan.load(ROOT / "results" / args.scenario / "plan_ocp.npz")
    rows = []
    for kg in args.payloads:
        sim = sc.spec.simulation.model_copy(update={"payload_kg": kg})
        loaded = dataclasses.replace(sc, spec=sc.spec.model_copy(update={"simulation": sim}))
        log, _ = run_tracking(loaded, plan)
        judged = evaluate(loaded, log)
        bare_log = dataclasses.replace(log, meta={**log.meta, "sim_options": None})
        bare = evaluate(sc, bare_log)  # the scenario says 0 kg: the old, blind judgement
        rows.append(
            {
                "payload_kg": kg,
                "unsafe_samples": judged["unsafe_samples"],
                "unsafe_samples_bare_robot": bare.unsafe_samples,
                "max_speed_ratio": judged["max_speed_ratio"],
                "max_speed_ratio_bare_robot": bare.max_speed_ratio,
                "verdict": judged["verdict"],
                "cycle_time_s": judged["cycle_time_s"],
            }
        )
        print(json.dumps(rows[-1]))
    out = ROOT / "bench" / "out" / "payload_check.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"scenario": args.scenario, "runs": rows}, indent=2))


if __name__ == "__main__":
    main()
