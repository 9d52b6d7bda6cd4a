"""The command line as a user runs it: exit codes, one JSON object, one line per problem."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from safemotion_app.cli import main

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "pick_place_iiwa.yaml"


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_robots_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "robots", "--json")
    assert code == 0
    robots = {r["name"]: r for r in json.loads(out)["robots"]}
    assert robots["iiwa14_linear_axis"]["n_joints"] == 8
    assert robots["panda_rcm"]["n_joints"] == 9


def test_check_valid(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "check", str(SCENARIO))
    assert code == 0 and "OK" in out and "1->2" in out


def _base() -> dict:
    return yaml.safe_load(SCENARIO.read_text())


def _set(d: dict, path: str, value: object) -> dict:
    keys = path.split(".")
    node = d
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node[k]
    last = keys[-1]
    if value is _DELETE:
        del node[last]
    elif isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return d


_DELETE = object()

MALFORMED = [
    ("robot.name", _DELETE, "robot.name"),
    ("task.nominal_speed", "fast", "task.nominal_speed"),
    ("robot.name", "kuka", "robot.name"),
    ("pois.0.frame", "gripper", "pois[0].frame"),
    ("robot.params", {"no_such": 1.0}, "robot.params"),
    ("task.nominal_speed", -0.5, "task.nominal_speed"),
    (
        "curves.bad",
        {"type": "table", "masses_kg": [1, 2, 3], "speeds_m_s": [1.0, 2.0, 0.5]},
        "curves.bad",
    ),
    ("curves.bad", {"type": "no_such_curve"}, "curves.bad"),
    ("pois.0.faces.0.axis", [0.0, 0.0, 0.0], "pois[0].faces[0].axis"),
    ("pois.0.faces.0.curve", "unknown_curve", "pois[0].faces[0].curve"),
    ("task.sequence", ["1", "9"], "task.sequence"),
    ("task.sequence", ["1", "1", "2"], "task.sequence"),
    ("seed", -1, "seed"),
    ("robot.q_home", [0.0, 0.0], "robot.q_home"),
    ("pois", [], "pois"),
    ("taks", {}, "taks"),
]


@pytest.mark.parametrize(
    ("field", "value", "path"),
    MALFORMED,
    ids=[m[0] + ":" + str(i) for i, m in enumerate(MALFORMED)],
)
def test_check_malformed_exits_2_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], field: str, value: object, path: str
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(_set(_base(), field, value)))
    code, out, err = _run(capsys, "check", str(bad))
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert any(str(bad) in line and path in line for line in lines), err
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]  # nothing written


def test_check_yaml_syntax_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "broken.yaml"
    bad.write_text("name: x\nrobot: {name: iiwa14\n")
    code, _, err = _run(capsys, "check", str(bad))
    assert code == 2 and "line" in err and "broken.yaml" in err


def test_massmap_json_reports_fig_2b_pattern(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(
        capsys, "massmap", str(SCENARIO), "--waypoint", "2", "--direction", "0,0,-1", "--json"
    )
    assert code == 0
    result = json.loads(out)
    extrema = result["extrema"]
    assert sorted(e["kind"] for e in extrema) == ["max", "max", "min", "min"]
    heavy = max(extrema, key=lambda e: e["m_u_kg"])
    assert heavy["kind"] == "max" and not heavy["reachable"]  # elbow down
    assert all(e["reachable"] for e in extrema if e is not heavy)
    assert result["closed"] and result["max_pose_error_m"] < 1e-6


@pytest.mark.parametrize("direction", ["0,0,0", "nan,0,0", "inf,0,1", "1,2"])
def test_massmap_bad_direction(capsys: pytest.CaptureFixture[str], direction: str) -> None:
    code, out, err = _run(capsys, "massmap", str(SCENARIO), "--direction", direction, "--json")
    assert code == 2 and "--direction" in err and not out.strip()


def test_curves_json_and_figure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "curves.png"
    code, out, _ = _run(capsys, "curves", "--scenario", str(SCENARIO), "--out", str(png), "--json")
    assert code == 0 and png.stat().st_size > 1000
    curves = json.loads(out)["curves"]
    assert curves and all(c["v_safe_m_s"]["1"] >= c["v_safe_m_s"]["20"] for c in curves)
