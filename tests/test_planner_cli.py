"""``safemotion plan``: an unreachable waypoint is invalid input (exit 2), names the waypoint,
writes nothing."""

from __future__ import annotations

from pathlib import Path

import yaml

from safemotion_app.cli import main

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "pick_place_iiwa.yaml"


def test_plan_unreachable_writes_no_plan(tmp_path, capsys):
    data = yaml.safe_load(SCENARIO.read_text())
    data["task"]["waypoints"][2]["position"] = [2.5, -0.25, 0.33]  # out of reach
    data["task"]["sequence"] = [1, 2]
    data["planner"] = {"nodes_per_segment": 4, "multistart": 1}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "plan.npz"
    code = main(["plan", str(path), "--json", "--out", str(out), "--no-baseline"])
    assert code == 2
    assert not out.exists()
    captured = capsys.readouterr()
    assert not captured.out
    assert f"{path}: task.waypoints.2: waypoint '2'" in captured.err
