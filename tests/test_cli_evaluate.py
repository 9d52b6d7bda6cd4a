"""``safemotion evaluate`` on Plans and CSV trajectories, and ``track`` refusing a plan made
for another scenario."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import yaml

from planner.api import make_plan
from safemotion.artifacts import Log, Plan
from safemotion.scenario import load_scenario
from safemotion.trajectory_csv import write_csv
from safemotion_app.cli import main

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "pick_place_iiwa.yaml"
PLAN = ROOT / "results" / "pick_place_iiwa" / "plan_ocp.npz"


def _evaluate(capsys: pytest.CaptureFixture, path: Path, *extra: str) -> tuple[int, dict]:
    code = main(["evaluate", str(SCENARIO), str(path), "--json", *extra])
    out = capsys.readouterr().out
    return code, (json.loads(out) if out.strip() else {})


def test_npz_and_1khz_csv_give_the_same_verdict(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    robot = load_scenario(SCENARIO).robot
    csv_path = write_csv(Plan.load(PLAN), tmp_path / "ocp.csv", robot, dt=1e-3)
    code_npz, npz = _evaluate(capsys, PLAN)
    code_csv, from_csv = _evaluate(capsys, csv_path)
    assert code_npz == code_csv == 0
    assert npz["verdict"] == from_csv["verdict"] == "safe"
    assert npz["unsafe_samples"] == from_csv["unsafe_samples"] == 0
    assert from_csv["cycle_time_s"] == pytest.approx(npz["cycle_time_s"], abs=1e-9)
    assert from_csv["consistent"] and from_csv["finished"]
    assert from_csv["max_speed_ratio"] == pytest.approx(npz["max_speed_ratio"], rel=1e-3)

    # the same file with its time axis compressed by 0.5 and the derivatives unchanged
    rows = list(csv.reader(csv_path.open()))
    fast = tmp_path / "fast.csv"
    with fast.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(rows[0])
        w.writerows([[repr(0.5 * float(r[0])), *r[1:]] for r in rows[1:]])
    code, m = _evaluate(capsys, fast)
    assert code == 2 and m["consistent"] is False and m["verdict"] == "inconsistent"
    assert m["unsafe_samples"] > 0  # judged on the speed its positions imply

    # positions only: the derivatives are reconstructed, the verdict is the plan's
    with (tmp_path / "q.csv").open("w", newline="") as f:
        w = csv.writer(f)
        n = robot.n
        w.writerows([r[: n + 1] for r in rows])
    code, m = _evaluate(capsys, tmp_path / "q.csv")
    assert code == 0 and m["consistent"] and m["unsafe_samples"] == 0
    assert m["cycle_time_s"] == pytest.approx(npz["cycle_time_s"], abs=1e-9)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("t,q_1,q_2\n0,0,0\n1,0,0\n", "7 joints"),
        (
            "t," + ",".join(f"q_{j}" for j in range(1, 8)) + "\n0" + ",0" * 7 + "\n0" + ",0" * 7,
            "increase",
        ),
        ("t," + ",".join(f"q_{j}" for j in range(1, 8)) + "\n0" + ",x" * 7 + "\n", "not a number"),
    ],
    ids=["joint_count", "time_not_increasing", "not_a_number"],
)
def test_bad_csv_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture, text: str, message: str
) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    assert main(["evaluate", str(SCENARIO), str(path)]) == 2
    assert message in capsys.readouterr().err


def _short(tmp_path: Path, name: str, edit=None) -> Path:
    data = yaml.safe_load(SCENARIO.read_text())
    data["task"]["sequence"] = [1, 2]
    if edit is not None:
        edit(data)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _move_waypoint(d: dict) -> None:
    d["task"]["waypoints"][2]["position"][0] += 0.05  # off the path 1 -> 2 (vertical)


def _scale_curve(d: dict) -> None:
    curve = next(iter(d["curves"].values()))
    curve["scale"] = 0.8


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d["task"].update(sequence=[2, 1]), "task.sequence"),
        (_move_waypoint, "task.waypoints.2.position"),
        (_scale_curve, "curves."),
    ],
    ids=["sequence_reordered", "waypoint_moved", "curve_scaled"],
)
def test_track_refuses_a_plan_of_another_scenario(
    tmp_path: Path, capsys: pytest.CaptureFixture, edit, field: str
) -> None:
    original = _short(tmp_path, "original")
    plan, _ = make_plan(load_scenario(original), "toppra", quiet=True)
    plan_path = plan.save(tmp_path / "plan.npz")
    edited = _short(tmp_path, "edited", edit)
    out = tmp_path / "log.npz"
    assert main(["track", str(edited), "--plan", str(plan_path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert field in err and "--force" in err
    assert not out.exists()


def test_track_force_records_the_mismatch(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    original = _short(tmp_path, "original")
    plan, _ = make_plan(load_scenario(original), "toppra", quiet=True)
    plan_path = plan.save(tmp_path / "plan.npz")
    edited = _short(tmp_path, "edited", _move_waypoint)
    out = tmp_path / "log.npz"
    args = ["track", str(edited), "--plan", str(plan_path), "--out", str(out), "--json"]
    code = main([*args, "--force"])
    m = json.loads(capsys.readouterr().out)
    log = Log.load(out)
    assert any("task.waypoints.2.position" in x for x in log.meta["forced_plan_mismatch"])
    # the plan goes to the old waypoint 2: the edited one, 5 cm away, is never reached
    assert m["finished"] is False and m["cycle_time_s"] is None and code == 1
