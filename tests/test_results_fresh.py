"""The committed reference results cannot silently go stale.

For every shipped scenario, ``results/<scenario>/metrics.json`` must exist, follow its schema,
name the scenario file's current sha256 (edit a scenario and this fails until
``make results`` is run), and list all five controllers. For the demo scenario, a fresh run of
the nominal controller (a few seconds of simulation) must reproduce the committed numbers,
and every committed Plan judged again by the checker must give its committed numbers.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import jsonschema
import pytest

from safemotion.metrics import evaluate
from safemotion.scenario import load_scenario
from safemotion_app.compare import CONTROLLERS

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))


def _committed(name: str) -> dict:
    path = ROOT / "results" / name / "metrics.json"
    assert path.is_file(), f"{path} missing: run `make results`"
    return json.loads(path.read_text())


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_committed_results_match_the_scenario(path: Path) -> None:
    data = _committed(path.stem)
    schema = json.loads(
        resources.files("safemotion.data").joinpath("comparison.schema.json").read_text()
    )
    jsonschema.validate(data, schema)
    assert data["scenario_hash"] == load_scenario(path).hash, (
        f"{path.name} changed since results/{path.stem} was written: run `make results`"
    )
    for label in CONTROLLERS:  # each controller was run, or the report says why not
        assert label in data["controllers"] or any(
            note.startswith(f"{label} omitted") for note in data["notes"]
        ), label
    assert (ROOT / "results" / path.stem / "report.md").is_file()


def test_fresh_nominal_run_reproduces_committed_metrics() -> None:
    from qpctrl.local.scheme import run_local

    sc = load_scenario(ROOT / "scenarios" / "pick_place_iiwa.yaml")
    fresh = evaluate(sc, run_local(sc, "nominal"))
    committed = _committed("pick_place_iiwa")["controllers"]["nominal"]
    # A closed-loop simulation of several seconds carries another CPU's rounding (about 1e-15
    # per step) into every later state, so the committed run is matched within what such
    # drift can move, not bit for bit: the cycle time by two 1 ms samples (the sample at
    # which a waypoint counts as reached can shift by one at each end), the unsafe count by
    # 2 % (samples within rounding of the curve flip), ratios and masses by 1e-3 relative.
    # A changed controller or checker moves these by far more.
    assert fresh.cycle_time_s == pytest.approx(committed["cycle_time_s"], abs=2e-3)
    assert fresh.unsafe_samples == pytest.approx(committed["unsafe_samples"], rel=0.02, abs=5)
    assert fresh.max_speed_ratio == pytest.approx(committed["max_speed_ratio"], rel=1e-3)
    for poi, m in fresh.mean_reflected_mass_kg.items():
        assert m == pytest.approx(committed["mean_reflected_mass_kg"][poi], rel=1e-3)


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_committed_plans_pass_the_checker_again(path: Path) -> None:
    """Every committed Plan, judged again by today's checker, gives the committed numbers:
    a stricter checker that sees more forces `make results` (and the README) to say so."""
    from safemotion.artifacts import Plan

    sc = load_scenario(path)
    committed = _committed(path.stem)["controllers"]
    for method in ("ocp", "toppra"):
        plan_path = ROOT / "results" / path.stem / f"plan_{method}.npz"
        m = evaluate(sc, Plan.load(plan_path))
        c = committed[f"plan:{method}"]
        assert m.consistent and not sc.mismatch(Plan.load(plan_path).meta), plan_path
        # The committed numbers are one machine's: the same Plan judged on another CPU rounds
        # differently (the checker's M^-1, Jacobians and square roots, about 1e-15 relative);
        # 1e-9 is far above that and far below anything a changed checker would move.
        for key in ("cycle_time_s", "max_speed_ratio"):
            assert getattr(m, key) == pytest.approx(c[key], rel=1e-9), (plan_path, key)
        # Counts and verdicts exactly: every committed plan keeps its margins (largest speed
        # ratio about 0.93, 0 samples over a limit), so no sample sits within rounding of a
        # threshold, and a count that changes is a changed checker or plan.
        for key in ("unsafe_samples", "limit_violations_total", "finished", "verdict"):
            assert getattr(m, key) == c[key], (plan_path, key)
