"""Reference, SMU and the assembled local controllers on short constructed tasks (fast)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from qpctrl.local.reference import CartesianReference
from qpctrl.local.scheme import LocalController, LocalOptions, path_deviation, run_local
from safemotion.metrics import evaluate
from safemotion.path import TimeLaw
from safemotion.scenario import load_scenario, load_scenario_dict

ROOT = Path(__file__).resolve().parents[1]
DOWN = [3.14159265358979, 0, 3.14159265358979]


def short_scenario(dz: float = 0.08, dy: float = 0.06) -> object:
    """pick_place_iiwa's robot, POI and curve on a short 1->2->1->3 task at the low poses."""
    with open(ROOT / "scenarios" / "pick_place_iiwa.yaml") as f:
        import yaml

        data = yaml.safe_load(f)
    data["name"] = "short_local"
    z1 = 0.15 + dz
    data["task"]["waypoints"] = {
        "1": {"position": [0.55, -0.25, z1], "rpy": DOWN},
        "2": {"position": [0.55, -0.25, 0.15], "rpy": DOWN},
        "3": {"position": [0.55, -0.25 + dy, z1], "rpy": DOWN},
    }
    data["task"]["sequence"] = ["1", "2", "1", "3"]
    return load_scenario_dict(data, "short_local")


@pytest.fixture(scope="module")
def short():
    return short_scenario()


def test_reference_at_full_rate_is_the_time_law(short) -> None:
    ref = CartesianReference(short)
    law = TimeLaw(short.segment_length(0), short.nominal_speed, short.nominal_acceleration)
    t, states = 0.0, []
    while ref.index == 0:
        states.append(ref.step(t, 1.0))
        t += 1e-3
    assert abs(ref.segments[0].t1 - law.duration) < 1.5e-3
    assert ref.segments[0].name == "1->2"
    s = np.array([st.s for st in states])
    assert np.allclose(s, [law.at((k + 1) * 1e-3)[0] for k in range(len(s))], atol=1e-12)
    p = np.array([st.pose.translation for st in states])
    assert np.allclose(p[:, :2], [0.55, -0.25])  # on the line


def test_slowed_reference_stays_on_the_line_and_takes_longer(short) -> None:
    ref = CartesianReference(short)
    t = 0.0
    while ref.index == 0:
        st = ref.step(t, 0.5)
        assert np.allclose(st.pose.translation[:2], [0.55, -0.25])
        assert st.sdot <= 0.5 * short.nominal_speed + 1e-12
        t += 1e-3
    full = TimeLaw(short.segment_length(0), short.nominal_speed, short.nominal_acceleration)
    assert abs(ref.segments[0].duration - 2 * full.duration) < 2e-3
    assert len(ref.segments) == 1 and not ref.done


def test_smu_binds_down_and_not_up_or_sideways(short) -> None:
    ctrl = LocalController(short, LocalOptions.for_controller("smu"))
    q = short.waypoint_configuration("1")
    v = 0.5
    down = np.r_[0, 0, -v, 0, 0, 0]
    out = ctrl.smu.scale(q, down, v)
    info = out.poi["gripper_tip"]
    assert out.binding and out.sigma * v <= ctrl.smu.margin * info["v_safe"] + 1e-12
    ctrl.smu.reset()
    up = ctrl.smu.scale(q, -down, v)
    assert not up.binding and np.isinf(up.poi["gripper_tip"]["v_safe"])
    ctrl.smu.reset()
    side = ctrl.smu.scale(q, np.r_[0, v, 0, 0, 0, 0], v)
    assert not side.binding


def test_three_controllers_on_a_short_task(short, tmp_path: Path) -> None:
    logs = {c: run_local(short, c) for c in ("nominal", "smu", "smu+massmin")}
    m = {c: evaluate(short, log) for c, log in logs.items()}
    seg = {c: {s.name: s for s in mm.segments} for c, mm in m.items()}
    assert seg["nominal"]["1->2"].unsafe_samples > 0
    assert seg["nominal"]["2->1"].unsafe_samples == 0
    assert m["smu"].unsafe_samples == 0 and m["smu+massmin"].unsafe_samples == 0
    assert seg["smu"]["1->2"].duration_s > seg["nominal"]["1->2"].duration_s
    assert abs(seg["smu"]["2->1"].duration_s - seg["nominal"]["2->1"].duration_s) < 2e-3
    assert abs(seg["smu"]["1->3"].duration_s - seg["nominal"]["1->3"].duration_s) < 2e-3
    mass = {c: seg[c]["1->2"].mean_reflected_mass_kg["gripper_tip"] for c in seg}
    assert mass["smu+massmin"] < mass["nominal"]
    for c, log in logs.items():
        assert path_deviation(short, log)["max_m"] < 2e-3, c
        assert m[c].limit_violations_total == 0, c
    assert [s.name for s in logs["smu"].segments] == ["1->2", "2->1", "1->3"]
    path = logs["smu"].save(tmp_path / "x")
    assert path.exists()


def test_command_writes_the_log_and_prints_json(tmp_path: Path, capsys) -> None:
    from safemotion_app.cli import main

    yaml_path = tmp_path / "tiny.yaml"
    import yaml

    with open(ROOT / "scenarios" / "pick_place_iiwa.yaml") as f:
        data = yaml.safe_load(f)
    data["name"] = "tiny"
    data["task"]["waypoints"] = {
        "1": {"position": [0.55, -0.25, 0.2], "rpy": DOWN},
        "2": {"position": [0.55, -0.25, 0.15], "rpy": DOWN},
    }
    data["task"]["sequence"] = ["1", "2"]
    yaml_path.write_text(yaml.safe_dump(data))
    rc = main(
        ["local", str(yaml_path), "--controller", "smu", "--json", "--out", str(tmp_path / "out")]
    )
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["unsafe_samples"] == 0 and out["finished"]
    assert (tmp_path / "out" / "local_smu.npz").exists()


def test_shipped_scenarios_load() -> None:
    for name in ("pick_place_iiwa", "pick_place_panda", "linear_axis_iiwa"):
        sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
        assert sc.pois and sc.segments
