"""RCM controllers in MuJoCo on a shortened rcm_ur5 task (a few seconds each), the body wall,
the tissue, and the errors a user must see."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

from qpctrl.rcm.control import RcmPath, simulate
from qpctrl.sim.bodywall import BodyWall, TissueSurface
from safemotion.exceptions import RcmError
from safemotion.metrics import evaluate
from safemotion.scenario import load_scenario_dict
from safemotion_app.cli import main

ROOT = Path(__file__).resolve().parents[1]
UR5 = ROOT / "scenarios" / "rcm_ur5.yaml"


def short_task(**task: object) -> dict:
    """rcm_ur5 cut to: circle start -> a quarter-circle chord -> reorient -> press into the
    tissue -> back (about 5.5 s of simulated time)."""
    d = yaml.safe_load(UR5.read_text())
    wps = d["task"]["waypoints"]
    d["task"]["waypoints"] = {k: wps[k] for k in ("c0", "c3", "reorient", "press")}
    d["task"]["sequence"] = ["c0", "c3", "reorient", "press", "reorient"]
    d["task"]["nominal_speed"] = 0.04
    d["simulation"]["duration_margin"] = 0.2
    d["task"].update(task)
    return d


@pytest.fixture(scope="module")
def runs() -> dict:
    sc = load_scenario_dict(short_task(), "short_rcm_ur5")
    return {kind: (sc, simulate(sc, kind)) for kind in ("position", "impedance", "hybrid")}


@pytest.mark.parametrize("kind", ["position", "impedance", "hybrid"])
def test_lateral_error_within_a_tenth_of_a_millimetre(runs: dict, kind: str) -> None:
    """Acceptance 3: max lateral RCM error <= 0.1 mm, trocar force and tracking reported."""
    sc, run = runs[kind]
    s = run.summary
    assert s["finished"] and not s["events"]
    assert s["max_lateral_error_m"] <= 1e-4
    assert s["max_trocar_force_n"] >= 0 and s["ee_tracking_rms_m"] >= 0
    assert s["contact_samples"] > 100  # the press reaches the tissue
    m = evaluate(sc, run.log)
    # the checker recomputes the lateral error on its own
    assert m.rcm_max_lateral_error_m == pytest.approx(s["max_lateral_error_m"], rel=1e-6)
    assert m.limit_violations_total == 0


def test_position_control_tracks_the_path(runs: dict) -> None:
    _, run = runs["position"]
    assert run.summary["ee_tracking_rms_m"] < 2e-4
    assert run.summary["max_twist_residual"] < 1e-5  # the path is reachable by the wrist


def test_impedance_shows_the_commanded_stiffness(runs: dict) -> None:
    """Acceptance 3: measured force vs displacement within 10 % of K_c."""
    _, run = runs["impedance"]
    imp = run.summary["impedance"]
    assert imp["samples"] >= 50
    assert imp["relative_error"] <= 0.10, imp


def test_hybrid_regulates_the_contact_force(runs: dict) -> None:
    _, run = runs["hybrid"]
    h = run.summary["hybrid"]
    assert h["force_mode_samples"] > 100
    assert abs(h["mean_force_n"] - h["force_set_point_n"]) <= 0.1 * h["force_set_point_n"], h


def test_log_carries_rcm_error_and_force_series(runs: dict, tmp_path: Path) -> None:
    from safemotion.artifacts import Log
    from safemotion_app.report.rcm_figures import plot_rcm_error, plot_rcm_path

    _, run = runs["impedance"]
    log = run.log
    assert log.rcm_error is not None and log.rcm_error.shape == (len(log.t), 2)
    for key in ("trocar_force_n", "tissue_force_n", "ee_x", "ref_x", "cmd_x"):
        assert key in log.series
    path = log.save(tmp_path / "rcm_impedance.npz")
    assert Log.load(path) == log
    for f in (
        plot_rcm_error(log, tmp_path / "e.png", "t"),
        plot_rcm_path(log, tmp_path / "p.png", "t"),
    ):
        assert f.stat().st_size > 1000


def test_wrist_past_its_limits_is_a_clear_error() -> None:
    """Acceptance 4: a reorientation the wrist cannot make (3 rad with q7, q8 in +-1.2 rad)."""
    d = short_task()
    d["robot"]["params"] = {"wrist_range": 1.2}
    c, s = np.cos(3.0), np.sin(3.0)
    R0 = np.array(d["task"]["waypoints"]["c0"]["rotation"])
    d["task"]["waypoints"]["reorient"]["rotation"] = (
        R0 @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    ).tolist()
    sc = load_scenario_dict(d, "wrist_limit")
    with pytest.raises(RcmError, match="'reorient'.*wrist_q"):
        simulate(sc, "position")


def test_pose_the_parallel_wrist_cannot_reach_is_a_clear_error() -> None:
    d = short_task()
    d["task"]["waypoints"]["c3"]["position"][1] += 0.01  # leaves the plane through the trocar
    with pytest.raises(RcmError, match="x_e"):
        simulate(load_scenario_dict(d, "infeasible"), "position")


def test_trocar_out_of_reach_is_a_clear_error() -> None:
    d = short_task()
    d["trocar"]["position"] = [1.8, 0.11, 0.25]
    for wp in d["task"]["waypoints"].values():
        wp["position"][0] += 1.31
    with pytest.raises(RcmError, match="out of reach"):
        simulate(load_scenario_dict(d, "far"), "position")


def test_path_through_corners_and_with_rests() -> None:
    sc = load_scenario_dict(short_task(), "short")
    path = RcmPath(sc)
    seg = path.segments[0]
    start, end = path.at(seg.t0), path.at(seg.t1)
    np.testing.assert_allclose(start.p, sc.waypoints["c0"].translation, atol=1e-12)
    np.testing.assert_allclose(end.p, sc.waypoints["c3"].translation, atol=1e-9)
    free = load_scenario_dict(short_task(rest_at_waypoints=False, dwell=0.0), "free")
    fp = RcmPath(free)
    assert fp.duration < path.duration
    np.testing.assert_allclose(
        fp.at(fp.segments[1].t1).p, free.waypoints["reorient"].translation, atol=1e-6
    )


def test_body_wall_and_tissue_forces() -> None:
    from safemotion.robots import load_robot

    r = load_robot("ur5_rcm")
    m = r.mujoco_model()
    d = mujoco.MjData(m)
    d.qpos[:] = r.q_home
    mujoco.mj_forward(m, d)

    class FakeSim:
        model, data = m, d

    sid = m.site("shaft").id
    o, R = d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3)
    offset = 0.002 * R[:, 0]
    wall = BodyWall(o + 0.2 * R[:, 2] + offset, "shaft", np.array([0, 0, 1.0]), 500.0, 5.0)
    ((_, point, f),) = wall(FakeSim())
    np.testing.assert_allclose(f, 500.0 * offset, atol=1e-9)  # pulls the shaft to the trocar
    np.testing.assert_allclose(point, o + 0.2 * R[:, 2], atol=1e-9)
    p_ee = d.site_xpos[m.site("ee").id].copy()
    tissue = TissueSurface(p_ee + [0, 0, 0.004], [0, 0, 1], 500.0, 5.0, "ee")
    ((_, _, f),) = tissue(FakeSim())
    np.testing.assert_allclose(f, [0, 0, 2.0], atol=1e-9)
    assert tissue.force(p_ee + [0, 0, 0.01], np.zeros(3)).tolist() == [0, 0, 0]


def test_cli_rcm_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = short_task()
    d["task"]["waypoints"] = {k: d["task"]["waypoints"][k] for k in ("c0", "c3")}
    d["task"]["sequence"] = ["c0", "c3"]
    f = tmp_path / "tiny.yaml"
    f.write_text(yaml.safe_dump(d))
    code = main(["rcm", str(f), "--controller", "position", "--json", "--out", str(tmp_path)])
    out = json.loads(capsys.readouterr().out)
    assert code == 0, out["violations"]
    assert out["rcm"]["max_lateral_error_m"] <= 1e-4
    assert Path(out["log"]).exists() and len(out["figures"]) == 2
    assert out["metrics"]["rcm_max_lateral_error_m"] is not None
    bad = tmp_path / "bad.yaml"
    d.pop("trocar")
    bad.write_text(yaml.safe_dump(d))
    assert main(["rcm", str(bad), "--json"]) == 2


def test_fast_time_law_equals_the_kernel_time_law() -> None:
    from qpctrl.rcm.control import _FastLaw
    from safemotion.path import TimeLaw

    for L, v, a in ((0.0078, 0.02, 0.2), (0.3, 0.5, 2.0), (0.001, 0.5, 0.1)):
        law = TimeLaw(L, v, a)
        fast = _FastLaw(law)
        for t in np.linspace(-0.1, law.duration + 0.1, 101):
            s, sd, _ = law.at(float(t))
            assert fast.at(float(t)) == pytest.approx((s, sd), abs=1e-15)


def test_panda_keeps_the_trocar_with_its_redundant_arm() -> None:
    """The 9-joint panda_rcm: pseudo-inverse of the arm Jacobian plus null-space posture."""
    d = yaml.safe_load((ROOT / "scenarios" / "rcm_panda.yaml").read_text())
    wps = d["task"]["waypoints"]
    d["task"]["waypoints"] = {k: wps[k] for k in ("c0", "c3", "reorient")}
    d["task"]["sequence"] = ["c0", "c3", "reorient"]
    d["task"]["nominal_speed"] = 0.04
    d["simulation"]["duration_margin"] = 0.1
    sc = load_scenario_dict(d, "short_rcm_panda")
    run = simulate(sc, "position")
    s = run.summary
    assert s["finished"] and not s["events"]
    assert s["max_lateral_error_m"] <= 1e-4
    assert s["ee_tracking_rms_m"] < 2e-4
    assert "elbow" in run.log.poi
