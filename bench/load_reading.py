"""What the QP controller's excess-load monitor reads (``WBCGains.load_margin``): the committed
OCP plan of a scenario tracked while the simulated robot carries each payload; per run the
1st / 50th / 99th percentile, minimum and maximum of the controller's ``load_estimate`` [kg]
over the steps, and the unsafe samples and ending. The no-load spread is what the margin must
cover (joint friction the model does not know). Saved as ``bench/out/load_reading.json``.

    .venv/bin/python bench/load_reading.py [SCENARIO] [--payloads 0 2 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import save  # noqa: E402

from qpctrl.wbc import controller as wbc  # noqa: E402
from qpctrl.wbc import run_tracking  # noqa: E402
from safemotion.artifacts import Plan  # noqa: E402
from safemotion.metrics import evaluate  # noqa: E402
from safemotion.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="pick_place_iiwa")
    ap.add_argument("--payloads", type=float, nargs="+", default=[0.0, 2.0, 5.0])
    args = ap.parse_args()
    readings: list[float] = []
    monitor = wbc.QPTrackingController._monitor_load

    def recorded(self: Any, t: float) -> None:  # the monitor, with its reading kept
        monitor(self, t)
        readings.append(self.load_estimate)

    wbc.QPTrackingController._monitor_load = recorded  # type: ignore[method-assign]
    sc = load_scenario(ROOT / "scenarios" / f"{args.scenario}.yaml")
    plan = Plan.load(ROOT / "results" / args.scenario / "plan_ocp.npz")
    runs = []
    for kg in args.payloads:
        readings.clear()
        sim = sc.spec.simulation.model_copy(update={"payload_kg": kg})
        run_sc = dataclasses.replace(sc, spec=sc.spec.model_copy(update={"simulation": sim}))
        log, _ = run_tracking(run_sc, plan)
        m = evaluate(run_sc, log)
        r = np.array(readings)
        runs.append(
            {
                "payload_kg": kg,
                "reading_kg": {
                    "min": float(r.min()),
                    "p1": float(np.percentile(r, 1)),
                    "median": float(np.median(r)),
                    "p99": float(np.percentile(r, 99)),
                    "max": float(r.max()),
                },
                "unsafe_samples": m.unsafe_samples,
                "finished": m.finished,
                "events": sorted({e["kind"] for e in log.events}),
            }
        )
        print(f"{kg:g} kg: reading {runs[-1]['reading_kg']}, {runs[-1]['events']}", flush=True)
    print(f"saved {save('load_reading', {'scenario': args.scenario, 'runs': runs})}")


if __name__ == "__main__":
    main()
