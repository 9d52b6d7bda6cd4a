"""``safemotion export``: a Plan as CSV, JSON and ROS 2 YAML, each read
back and compared with the Plan at its samples; a plan the checker does not call safe is
refused without ``--force``; bad rates and outputs exit 2 and write nothing."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from cli_run import run_cli
from plans import joint_plan, recorded

from safemotion.artifacts import Plan, Segment
from safemotion.exceptions import ArtifactError
from safemotion.export import sample_plan
from safemotion.scenario import Scenario, load_scenario
from safemotion.trajectory_csv import header, read_csv, sample_times

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "pick_place_iiwa.yaml"
TOL = 1e-9


@dataclasses.dataclass
class Case:
    scenario: Scenario
    scenario_path: Path
    safe: Path  # a slow joint-space move 1 -> 2, columns in reverse joint order
    unsafe: Path  # the same move 2.5 times faster


def _recorded(plan: Plan, sc: Scenario, path: Path) -> Plan:
    return recorded(plan, sc, path, control_margin=0.05)


def _faster(plan: Plan, k: float) -> Plan:
    """``plan`` with its time axis divided by ``k`` (consistent derivatives, k times faster)."""
    return dataclasses.replace(
        plan,
        t=plan.t / k,
        qd=plan.qd * k,
        qdd=plan.qdd * k**2,
        segments=[Segment.between(s.start, s.end, s.t0 / k, s.t1 / k) for s in plan.segments],
    )


@pytest.fixture(scope="module")
def case(tmp_path_factory: pytest.TempPathFactory) -> Case:
    tmp = tmp_path_factory.mktemp("export")
    data = yaml.safe_load(SCENARIO.read_text())
    data["task"]["sequence"] = [1, 2]
    path = tmp / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    sc = load_scenario(path)
    qs = [sc.waypoint_configuration(name) for name in sc.sequence]
    plan = joint_plan(sc.robot, qs, sc.sequence, [2.5], dt=0.01)
    rev = slice(None, None, -1)  # the export must put the robot's joint order back
    plan = dataclasses.replace(
        plan,
        q=plan.q[:, rev],
        qd=plan.qd[:, rev],
        qdd=plan.qdd[:, rev],
        tau=plan.tau[:, rev],
        joint_names=plan.joint_names[::-1],
    )
    plan = _recorded(plan, sc, path)
    safe = plan.save(tmp / "plan_safe.npz")
    unsafe = _faster(plan, 2.5).save(tmp / "plan_unsafe.npz")
    return Case(sc, path, safe, unsafe)


def _expected(case: Case, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The safe Plan sampled at ``t`` under its own interpolation, robot joint order."""
    plan = Plan.load(case.safe)
    idx = [plan.joint_names.index(n) for n in case.scenario.robot.joint_names]
    q, qd, qdd = plan.sample(t)
    return q[:, idx], qd[:, idx], qdd[:, idx]


def _export(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict[str, Any], str]:
    code, out, err, _ = run_cli(capsys, "export", *argv, "--json")
    return code, (json.loads(out) if out.strip() else {}), err


def _comments(path: Path) -> list[str]:
    lines = path.read_text().splitlines()
    return [s[2:] for s in lines[: next(i for i, s in enumerate(lines) if not s.startswith("#"))]]


def test_csv_reads_back_and_gives_the_checker_verdict(
    case: Case, capsys: pytest.CaptureFixture[str]
) -> None:
    code, res, err = _export(capsys, str(case.safe), "--format", "csv")
    assert code == 0, err
    out = case.safe.with_suffix(".csv")  # default: next to the plan
    assert res["path"] == str(out) and res["rate_hz"] == 1000.0 and res["forced"] == []
    back = read_csv(out, case.scenario.robot)
    plan = Plan.load(case.safe)
    assert np.array_equal(back.t, sample_times(plan, 1e-3))
    assert back.t[0] == plan.t[0] and back.t[-1] == plan.t[-1] and len(back.t) == res["samples"]
    assert np.allclose(np.diff(back.t), 1e-3, atol=1e-12, rtol=0)
    for got, want in zip((back.q, back.qd, back.qdd), _expected(case, back.t), strict=True):
        assert np.max(np.abs(got - want)) <= TOL
    head = _comments(out)
    assert f"joint_names: {json.dumps(case.scenario.robot.joint_names)}" in head
    assert f"scenario_sha256: {json.dumps(case.scenario.hash)}" in head
    verdict = json.loads(next(s for s in head if s.startswith("verdict: "))[9:])
    assert verdict["verdict"] == "safe" and verdict["unsafe_samples"] == 0

    code, text, err, _ = run_cli(capsys, "evaluate", str(case.scenario_path), str(out), "--json")
    code_npz, npz, _, _ = run_cli(
        capsys, "evaluate", str(case.scenario_path), str(case.safe), "--json"
    )
    m, m_npz = json.loads(text), json.loads(npz)
    assert code == code_npz == 0, err
    assert m["verdict"] == m_npz["verdict"] == verdict["verdict"] == "safe"
    assert m["unsafe_samples"] == m_npz["unsafe_samples"] == 0
    assert m["limit_violations_total"] == m_npz["limit_violations_total"] == 0
    assert m["cycle_time_s"] == pytest.approx(m_npz["cycle_time_s"], abs=1e-9)


def test_json_reads_back(case: Case, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "traj.json"
    args = ("--format", "json", "--rate", "500", "--out", str(out))
    code, res, err = _export(capsys, str(case.safe), "--scenario", str(case.scenario_path), *args)
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert doc["format"] == "safemotion.trajectory" and doc["format_version"] == 1
    h = doc["header"]
    assert h["joint_names"] == case.scenario.robot.joint_names and h["robot"] == "iiwa14"
    assert h["scenario_sha256"] == case.scenario.hash and h["rate_hz"] == 500.0
    assert h["verdict"]["verdict"] == "safe" and h["forced"] == []
    assert h["limits"]["v_max"] == case.scenario.robot.limits.as_dict()["v_max"]
    assert h["limits"]["control_margin"] == 0.05
    t = np.array(doc["t"])
    assert np.array_equal(t, sample_times(Plan.load(case.safe), 1 / 500)) and len(t) == 1251
    for key, want in zip(("q", "qd", "qdd"), _expected(case, t), strict=True):
        got = np.array(doc[key])
        assert got.shape == (len(t), case.scenario.robot.n)
        assert np.max(np.abs(got - want)) <= TOL


def test_ros2_yaml_is_a_joint_trajectory_message(
    case: Case, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "traj.yaml"
    code, res, err = _export(capsys, str(case.safe), "--format", "ros2", "--out", str(out))
    assert code == 0, err
    assert res["rate_hz"] == 100.0  # the ros2 default
    head = _comments(out)
    assert any(s.startswith("verdict: ") and '"safe"' in s for s in head)
    assert any(s.startswith("scenario_sha256: ") for s in head)
    msg = yaml.safe_load(out.read_text())
    assert set(msg) == {"header", "joint_names", "points"}
    assert msg["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    assert msg["joint_names"] == case.scenario.robot.joint_names
    n = len(msg["joint_names"])
    t = sample_plan(Plan.load(case.safe), case.scenario.robot, 100.0).t
    assert len(msg["points"]) == len(t) == res["samples"]
    keys = {"positions", "velocities", "accelerations", "effort", "time_from_start"}
    from_start = []
    for p in msg["points"]:
        assert set(p) == keys and p["effort"] == []
        for k in ("positions", "velocities", "accelerations"):
            assert len(p[k]) == n and all(type(x) is float for x in p[k])
        d = p["time_from_start"]
        assert set(d) == {"sec", "nanosec"} and type(d["sec"]) is int is type(d["nanosec"])
        assert 0 <= d["nanosec"] < 1_000_000_000
        from_start.append(d["sec"] + d["nanosec"] * 1e-9)
    assert np.max(np.abs(np.array(from_start) - (t - t[0]))) <= TOL
    for k, want in zip(
        ("positions", "velocities", "accelerations"), _expected(case, t), strict=True
    ):
        got = np.array([p[k] for p in msg["points"]])
        assert np.max(np.abs(got - want)) <= TOL


def test_unsafe_plan_needs_force_and_then_says_so(
    case: Case, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "fast.csv"
    code, _, err = _export(capsys, str(case.unsafe), "--format", "csv", "--out", str(out))
    assert code == 2
    assert "not exported" in err and "unsafe" in err and "--force" in err
    assert not out.exists() and not case.unsafe.with_suffix(".csv").exists()

    code, res, err = _export(
        capsys, str(case.unsafe), "--format", "csv", "--out", str(out), "--force"
    )
    assert code == 0, err
    assert res["verdict"] != "safe" and res["forced"]
    first = out.read_text().splitlines()[0]
    assert first.startswith("# EXPORTED WITH --force: checker verdict 'unsafe'")
    assert read_csv(out, case.scenario.robot).n_samples == res["samples"]  # still readable

    out_yaml = tmp_path / "fast.yaml"
    code, _, err = _export(
        capsys, str(case.unsafe), "--format", "ros2", "--out", str(out_yaml), "--force"
    )
    assert code == 0, err
    assert out_yaml.read_text().startswith("# EXPORTED WITH --force: checker verdict")
    assert set(yaml.safe_load(out_yaml.read_text())) == {"header", "joint_names", "points"}


def test_a_plan_of_another_scenario_is_refused(
    case: Case, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    data = yaml.safe_load(case.scenario_path.read_text())
    data["task"]["waypoints"][2]["position"][2] += 0.05
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump(data))
    out = tmp_path / "x.json"
    argv = (str(case.safe), "--format", "json", "--scenario", str(other), "--out", str(out))
    code, _, err = _export(capsys, *argv)
    assert code == 2 and "another scenario" in err and "task.waypoints.2.position" in err
    assert not out.exists()


@pytest.mark.parametrize("rate", ["0", "-100", "nan", "inf", "20000"])
def test_bad_rate_exits_2_and_writes_nothing(
    case: Case, capsys: pytest.CaptureFixture[str], tmp_path: Path, rate: str
) -> None:
    out = tmp_path / "x.csv"
    code, _, err = _export(
        capsys, str(case.safe), "--format", "csv", f"--rate={rate}", "--out", str(out)
    )
    assert code == 2 and "--rate" in err
    assert not out.exists() and not list(tmp_path.iterdir())


def test_too_many_samples_exits_2(
    case: Case, capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("safemotion.export.MAX_SAMPLES", 1000)
    out = tmp_path / "x.json"
    code, _, err = _export(capsys, str(case.safe), "--format", "json", "--out", str(out))
    assert code == 2 and "--rate" in err and "more than 1000" in err
    assert not out.exists()


def test_bad_out_exits_2_before_any_work(
    case: Case, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = _export(
        capsys, str(case.safe), "--format", "csv", "--out", str(blocker / "x.csv")
    )
    assert code == 2 and "is a file" in err
    before = case.safe.read_bytes()
    code, _, err = _export(capsys, str(case.safe), "--format", "csv", "--out", str(case.safe))
    assert code == 2 and "the plan itself" in err
    assert case.safe.read_bytes() == before


def test_read_csv_skips_comment_lines(case: Case, tmp_path: Path) -> None:
    n = case.scenario.robot.n
    head = ",".join(header(n))  # with derivatives: nothing to reconstruct
    row = ",".join(["0"] * (3 * n + 1))
    path = tmp_path / "c.csv"
    path.write_text(f"# one\n  # two\n{head}\n{row}\n# between\n1{row[1:]}\n")
    plan = read_csv(path, case.scenario.robot)
    assert plan.t.tolist() == [0.0, 1.0]
    path.write_text(f"# one\n{head}\n{row}\n# between\n0{row[1:]}\n")
    with pytest.raises(ArtifactError, match="line 5: time does not increase"):
        read_csv(path, case.scenario.robot)
