"""The checker judges the motion, not what a file says about it: each way of making a file
say less than its motion (or of making the checker work without end), rebuilt from the
committed ``results/pick_place_iiwa/plan_ocp.npz`` with a few lines of numpy."""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from safemotion.artifacts import Log, Plan, Segment
from safemotion.exceptions import ArtifactError
from safemotion.metrics import evaluate
from safemotion.scenario import Scenario, load_scenario
from safemotion.trajectory_csv import read_csv
from safemotion_app.cli import main

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "pick_place_iiwa.yaml"
PLAN = ROOT / "results" / "pick_place_iiwa" / "plan_ocp.npz"
#: Time compression that makes the committed (safe, max ratio 0.93) plan unsafe [-].
FAST = 0.9


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def plan() -> Plan:
    return Plan.load(PLAN)


@pytest.fixture(scope="module")
def honest(plan: Plan, scenario: Scenario) -> dict[str, np.ndarray]:
    """The plan on a 1 ms grid: t, q, qd, qdd (robot joint order), and the checker's cycle."""
    assert list(plan.joint_names) == list(scenario.robot.joint_names)
    t = np.append(np.arange(0.0, plan.t[-1], 1e-3), plan.t[-1])
    q, qd, qdd = plan.sample(t)
    return {"t": t, "q": q, "qd": qd, "qdd": qdd}


@pytest.fixture(scope="module")
def truth_fast(scenario: Scenario, honest: dict, tmp_path_factory: pytest.TempPathFactory):
    """The plan run FAST times faster, as ``t,q`` only, and the checker's judgement of it."""
    path = tmp_path_factory.mktemp("fast") / "fast_q.csv"
    _write(path, FAST * honest["t"], honest["q"])
    return evaluate(scenario, read_csv(path, scenario.robot))


def _write(path: Path, t, q, qd=None, qdd=None) -> Path:
    n = q.shape[1]
    cols = [t[:, None], q]
    names = ["t", *(f"q_{j}" for j in range(1, n + 1))]
    if qd is not None:
        cols.append(qd)
        names += [f"qd_{j}" for j in range(1, n + 1)]
    if qdd is not None:
        cols.append(qdd)
        names += [f"qdd_{j}" for j in range(1, n + 1)]
    np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(names), comments="")
    return path


def _cli(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str, float]:
    t0 = time.perf_counter()
    code = main(["evaluate", *args])
    wall = time.perf_counter() - t0
    return code, capsys.readouterr().err, wall


# --------------------------------------------------------------------------------------


def test_honest_positions_only_export_is_clean(
    scenario: Scenario, honest: dict, tmp_path: Path
) -> None:
    """A piecewise-constant-acceleration plan as ``t,q`` at 1 ms: no false alarm."""
    path = _write(tmp_path / "q.csv", honest["t"], honest["q"])
    m = evaluate(scenario, read_csv(path, scenario.robot))
    assert m.limit_violations_total == 0
    assert m.unsafe_samples == 0 and m.consistent and m.finished
    assert m.verdict == "safe"
    assert m.cycle_time_s == pytest.approx(honest["t"][-1] - honest["t"][0], abs=1e-3)


def test_shaved_velocities_are_not_safe(
    scenario: Scenario, honest: dict, truth_fast, tmp_path: Path
) -> None:
    """Positions of an unsafe motion with stored velocities lowered by < 1 % of v_max."""
    assert truth_fast.verdict == "unsafe" and truth_fast.unsafe_samples > 0
    qd = honest["qd"] / FAST
    shave = 0.0099 * scenario.robot.limits.v_max[None, :]
    shaved = np.sign(qd) * np.maximum(np.abs(qd) - shave, 0.0)
    path = _write(
        tmp_path / "shaved.csv", FAST * honest["t"], honest["q"], shaved, honest["qdd"] / FAST**2
    )
    m = evaluate(scenario, read_csv(path, scenario.robot))
    assert not m.verdict.startswith("safe")
    assert m.unsafe_samples >= truth_fast.unsafe_samples
    assert m.max_speed_ratio >= truth_fast.max_speed_ratio * (1 - 1e-9)


def test_rows_10_ms_apart_are_refused_or_judged_on_a_named_interpolation(
    scenario: Scenario, honest: dict, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    every = slice(None, None, 10)
    t, q = honest["t"][every], honest["q"][every]
    honest_path = _write(tmp_path / "rows10.csv", t, q)
    code, err, _ = _cli(capsys, str(SCENARIO), str(honest_path))
    assert code == 2 and "10 ms apart" in err and "--interpolation cubic" in err
    assert "Traceback" not in err
    m = evaluate(scenario, read_csv(honest_path, scenario.robot), interpolation="cubic")
    # never a bare verdict: the interpolation it rests on is named (a cubic through the rows
    # of a bang-bang profile overshoots its accelerations between them: limit violations)
    assert m.verdict.endswith(" (rows 10 ms apart, cubic assumed)")
    assert m.unsafe_samples == 0
    assert m.resolution is not None and m.resolution.assumed
    assert m.resolution.max_row_spacing_s == pytest.approx(0.01, rel=1e-6)
    # the same rows of the faster, unsafe motion: unsafe between the rows too
    fast = _write(tmp_path / "fast10.csv", FAST * t, q)
    m = evaluate(scenario, read_csv(fast, scenario.robot), interpolation="cubic")
    assert m.verdict.startswith("unsafe") and "cubic assumed" in m.verdict


def test_tilted_tool_is_not_finished(plan: Plan, tmp_path: Path) -> None:
    """Every waypoint's position reached, the tool 60 degrees off its orientation."""
    data = yaml.safe_load(SCENARIO.read_text())
    for wp in data["task"]["waypoints"].values():
        wp["rpy"][0] += np.pi / 3
    path = tmp_path / "tilted.yaml"
    path.write_text(yaml.safe_dump(data))
    m = evaluate(load_scenario(path), plan)
    assert m.finished is False and m.verdict == "not finished"
    assert m.cycle_time_s is None and m.completed_segments == 0
    first = m.waypoint_errors[0]
    assert first["reached"] is False
    assert first["position_error_m"] < 1e-6
    assert first["rotation_error_rad"] == pytest.approx(np.pi / 3, abs=1e-6)
    assert "rad" in (m.unfinished_reason or "")


def _forged(segments: list[Segment], factor: float) -> list[Segment]:
    t0 = segments[0].t0
    return [
        dataclasses.replace(s, t0=t0 + factor * (s.t0 - t0), t1=t0 + factor * (s.t1 - t0))
        for s in segments
    ]


def test_forged_segment_table_of_a_plan_does_not_shorten_its_cycle(
    scenario: Scenario, plan: Plan, tmp_path: Path
) -> None:
    truth = evaluate(scenario, plan)
    assert truth.cycle_time_s == pytest.approx(float(plan.t[-1] - plan.t[0]), abs=1e-3)
    forged = dataclasses.replace(plan, segments=_forged(plan.segments, 0.61))
    saved = Plan.load(forged.save(tmp_path / "forged.npz"))  # through the file's __meta__
    m = evaluate(scenario, saved)
    assert m.cycle_time_s == pytest.approx(truth.cycle_time_s, abs=1e-9)
    assert [s.duration_s for s in m.segments] == pytest.approx(
        [s.duration_s for s in truth.segments], abs=1e-9
    )
    rec = m.recorded_segments
    assert rec is not None and rec["used"] is False
    assert rec["cycle_time_s"] == pytest.approx(0.61 * truth.cycle_time_s, rel=1e-9)
    assert any("segment table" in n and "ignored" in n for n in m.notes)


@pytest.fixture(scope="module")
def log(scenario: Scenario, honest: dict) -> Log:
    """A short Log of the plan as if simulated (1 kHz, torques by inverse dynamics), with
    a 1 s rest at the start: what a tracking run records, without the simulation."""
    rest = np.arange(0.0, 1.0, 1e-3)
    t = np.concatenate([rest, 1.0 + honest["t"]])
    q = np.vstack([np.repeat(honest["q"][:1], rest.size, axis=0), honest["q"]])
    qd = np.vstack([np.zeros((rest.size, q.shape[1])), honest["qd"]])
    qdd = np.vstack([np.zeros((rest.size, q.shape[1])), honest["qdd"]])
    model = scenario.robot.model
    data = model.createData()
    tau = np.array([pin.rnea(model, data, *row) for row in zip(q, qd, qdd, strict=True)])
    sim = scenario.spec.simulation
    meta = {
        "sim_options": {
            "payload_kg": sim.payload_kg,
            "friction": sim.friction,
            "armature": sim.armature,
            "dt": sim.dt,
        }
    }
    return Log(t=t, q=q, qd=qd, tau=tau, joint_names=list(scenario.robot.joint_names), meta=meta)


def test_forged_segment_table_of_a_log_does_not_shorten_its_cycle(
    scenario: Scenario, log: Log, plan: Plan
) -> None:
    truth = evaluate(scenario, log)
    assert truth.verdict == "safe" and truth.finished
    # the plan's cycle, to the 1 ms rows; the rest at the start is a dwell at waypoint 1
    assert truth.cycle_time_s == pytest.approx(float(plan.t[-1] - plan.t[0]), abs=2e-3)
    first = truth.waypoint_errors[0]
    assert first["time_s"] == 0.0 and first["dwell_s"] == pytest.approx(1.0, abs=2e-3)
    table = [dataclasses.replace(s, t0=s.t0 + 1.0, t1=s.t1 + 1.0) for s in plan.segments]
    forged = dataclasses.replace(log, segments=_forged(table, 0.5))
    m = evaluate(scenario, forged)
    assert m.cycle_time_s == pytest.approx(truth.cycle_time_s, abs=1e-9)
    assert m.recorded_segments is not None and m.recorded_segments["used"] is False


def test_log_with_edited_payload_is_refused_or_judged_heavier(
    log: Log, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Simulated (so the scenario says) carrying 2 kg, its record edited to 0 kg."""
    data = yaml.safe_load(SCENARIO.read_text())
    data["simulation"]["payload_kg"] = 2.0
    heavy = tmp_path / "heavy.yaml"
    heavy.write_text(yaml.safe_dump(data))
    assert log.meta["sim_options"]["payload_kg"] == 0.0
    path = log.save(tmp_path / "log.npz")
    code, err, _ = _cli(capsys, str(heavy), str(path))
    assert code == 2 and "payload_kg" in err and "--force" in err
    code = main(["evaluate", str(heavy), str(path), "--force", "--json"])
    m = json.loads(capsys.readouterr().out)
    assert code == 0 and m["judged_robot"].endswith("+payload")
    assert m["verdict"].startswith("unsafe") and "payload_kg" in m["verdict"]
    assert m["unsafe_samples"] > 0
    clean = evaluate(load_scenario(SCENARIO), log)
    assert clean.unsafe_samples == 0  # the same motion without the payload


def test_huge_span_exits_2_fast(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    q = np.tile(load_scenario(SCENARIO).robot.q_home, (3, 1))
    q[1] += 0.1
    path = _write(tmp_path / "huge.csv", np.array([0.0, 5e8, 1e9]), q)
    for extra in ((), ("--interpolation", "cubic")):
        code, err, wall = _cli(capsys, str(SCENARIO), str(path), *extra)
        assert code == 2 and "Traceback" not in err and wall < 2.0
    assert "--max-samples" in err and "samples" in err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_special_files_exit_2_at_once(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    zero = tmp_path / "zero.csv"
    zero.symlink_to("/dev/zero")
    folder = tmp_path / "folder.csv"
    folder.mkdir()
    for path, what in ((fifo, "FIFO"), (zero, "device"), (folder, "directory")):
        code, err, wall = _cli(capsys, str(SCENARIO), str(path))
        assert code == 2 and what in err and wall < 2.0 and "Traceback" not in err


def test_file_size_cap_names_its_override(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "big.csv"
    with path.open("wb") as f:
        f.truncate(3 * 2**20)  # sparse: 3 MiB of nothing
    code, err, wall = _cli(capsys, str(SCENARIO), str(path), "--max-file-mb", "1")
    assert code == 2 and "--max-file-mb" in err and wall < 2.0
    with pytest.raises(ArtifactError, match="MiB"):
        read_csv(path, load_scenario(SCENARIO).robot, max_bytes=2**20)


def test_row_cap_stops_reading(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    q = np.tile(load_scenario(SCENARIO).robot.q_home, (50, 1))
    path = _write(tmp_path / "rows.csv", np.arange(50) * 1e-3, q)
    code, err, _ = _cli(capsys, str(SCENARIO), str(path), "--max-samples", "20")
    assert code == 2 and "more than 20 rows" in err and "--max-samples" in err


def test_plan_spanning_1e9_s_is_refused_before_allocation(scenario: Scenario) -> None:
    n = scenario.robot.n
    q = np.tile(scenario.robot.q_home, (2, 1))
    zeros = np.zeros((2, n))
    huge = Plan(
        t=np.array([0.0, 1e9]),
        q=q,
        qd=zeros,
        qdd=zeros,
        tau=zeros,
        joint_names=list(scenario.robot.joint_names),
    )
    t0 = time.perf_counter()
    with pytest.raises(ArtifactError, match=r"max-samples"):
        evaluate(scenario, huge)
    assert time.perf_counter() - t0 < 2.0
