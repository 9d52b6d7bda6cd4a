"""One way to plan: ``safemotion plan`` makes the Plan ``compare`` makes and would reuse, with
its control margin and planner options recorded; command-line overrides are validated like
the file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from planner.api import cached_plan
from safemotion.artifacts import Plan
from safemotion.scenario import load_scenario
from safemotion_app.cli import main

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "pick_place_iiwa.yaml"


def test_plan_is_the_plan_compare_reuses(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "plan_toppra.npz"
    assert main(["plan", str(SCENARIO), "--method", "toppra", "--json", "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    plan = Plan.load(out)
    sc = load_scenario(SCENARIO)
    assert plan.meta["control_margin"] == printed["control_margin"] == 0.05
    assert plan.meta["planner_options"]["control_margin"] == 0.05
    assert plan.meta["planner_fingerprint"]
    # compare's cache accepts it: same scenario file, method, options and planner code
    assert cached_plan(out, sc, "toppra") is not None
    # ... and refuses it for other planner options
    assert cached_plan(out, sc.with_planner(control_margin=0.0), "toppra") is None
    assert cached_plan(out, sc, "ocp") is None


def test_the_planner_fingerprint_is_its_code_not_its_wording() -> None:
    from planner.api import _code_of

    code = 'def f(x):\n    """Doubles."""\n    return 2 * x  # twice\n'
    reworded = 'def f(x):\n    """Twice x."""\n    # the double\n    return 2 * x\n'
    assert _code_of(code) == _code_of(reworded)
    assert _code_of(code) != _code_of(code.replace("2 * x", "3 * x"))
    assert _code_of(code) != _code_of(code.replace("return 2 * x", "return '2 * x'"))


def test_control_margin_changes_the_plan(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    times = {}
    for margin in ("0.05", "0"):
        out = tmp_path / f"p{margin}.npz"
        args = ["plan", str(SCENARIO), "--method", "toppra", "--json", "--out", str(out)]
        assert main([*args, "--control-margin", margin]) == 0
        times[margin] = json.loads(capsys.readouterr().out)["cycle_time_s"]
    assert times["0"] < times["0.05"]  # headroom for the controller costs cycle time


@pytest.mark.parametrize(
    ("flag", "value", "field"),
    [
        ("--nodes", "0", "planner.nodes_per_segment"),
        ("--nodes", "-3", "planner.nodes_per_segment"),
        ("--multistart", "0", "planner.multistart"),
        ("--control-margin", "1.5", "planner.control_margin"),
    ],
)
def test_bad_overrides_exit_2_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture, flag: str, value: str, field: str
) -> None:
    out = tmp_path / "plan.npz"
    assert main(["plan", str(SCENARIO), "--out", str(out), flag, value]) == 2
    assert field in capsys.readouterr().err
    assert not out.exists()
