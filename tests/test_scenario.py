"""Tests of safemotion.scenario: the shipped scenario, malformed scenarios, the loader's API."""

from __future__ import annotations

import copy
import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from safemotion.exceptions import ScenarioError
from safemotion.safety import ReducedMassCurve
from safemotion.scenario import (
    Scenario,
    ScenarioSpec,
    Trocar,
    load_scenario,
    load_scenario_dict,
    scenario_problems,
)

ROOT = Path(__file__).resolve().parents[1]
# A frozen copy of an early pick_place_iiwa.yaml: the loader's tests pin its exact content,
# while the shipped scenarios may evolve (each of them is loaded by test_every_shipped_...).
SHIPPED = ROOT / "tests" / "data" / "scenario_reference.yaml"
R_DOWN = np.diag([1.0, -1.0, -1.0])  # rotation about x by pi: tool z axis points down


@pytest.fixture(scope="module")
def shipped() -> Scenario:
    return load_scenario(SHIPPED)


def base() -> dict[str, Any]:
    """A valid scenario as a mapping (the shipped file, YAML integer keys as parsed)."""
    return yaml.safe_load(SHIPPED.read_text(encoding="utf-8"))


def problems_of(tmp_path: Path, data: Any = None, text: str | None = None) -> tuple[str, list[str]]:
    """Write a scenario file, load it, return (file name, problem lines); it must fail."""
    path = tmp_path / "bad_scenario.yaml"
    path.write_text(text if text is not None else yaml.safe_dump(data), encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    problems = info.value.problems
    assert problems and str(info.value) == "\n".join(problems)
    for line in problems:
        assert line.startswith(f"{path}: "), line
        assert "(expected " in line and line.endswith(")"), line
        assert "\n" not in line
    return path.name, problems


def find(problems: list[str], *parts: str) -> str:
    """The problem line that contains every part (fails with all lines shown otherwise)."""
    for line in problems:
        if all(p in line for p in parts):
            return line
    raise AssertionError(f"no problem line contains {parts}:\n" + "\n".join(problems))


# ----------------------------------------------------------------------------------------
# The shipped scenario
# ----------------------------------------------------------------------------------------


def test_shipped_scenario_loads(shipped: Scenario) -> None:
    s = shipped
    assert s.name == "pick_place_iiwa"
    assert s.path == SHIPPED
    assert s.robot.name == "iiwa14" and s.robot.n == 7
    assert s.task_frame == "tcp"
    assert s.sequence == ["1", "2", "1", "3", "4", "3", "1"]
    assert s.segments == [("1", "2"), ("2", "1"), ("1", "3"), ("3", "4"), ("4", "3"), ("3", "1")]
    assert s.segment_names() == ["1->2", "2->1", "1->3", "3->4", "4->3", "3->1"]
    assert s.nominal_speed == 0.5 and s.nominal_acceleration == 2.0
    assert s.with_armature is False and s.seed == 0 and s.trocar is None
    assert s.spec.task.path == "line" and s.spec.task.orientation == "hold"
    expected = {
        "1": [0.55, -0.25, 0.45],
        "2": [0.55, -0.25, 0.15],
        "3": [0.55, 0.25, 0.45],
        "4": [0.55, 0.25, 0.15],
    }
    assert set(s.waypoints) == set(expected)
    for name, p in expected.items():
        np.testing.assert_allclose(s.waypoints[name].translation, p)
        np.testing.assert_allclose(s.waypoints[name].rotation, R_DOWN, atol=1e-12)
    assert [p.name for p in s.pois] == ["gripper_tip"]
    (poi,) = s.pois
    assert poi.frame == "tcp" and len(poi.faces) == 1
    np.testing.assert_allclose(poi.faces[0].axis, [0, 0, 1])
    curve = s.curves["edge_hand"]
    assert isinstance(curve, ReducedMassCurve)
    assert poi.faces[0].curve is curve
    assert curve.E_max == pytest.approx(0.375) and curve.m_H == pytest.approx(2.0)
    np.testing.assert_allclose(s.q_home, s.robot.q_home)
    assert "pick_place_iiwa" in repr(s) and "1-2-1-3-4-3-1" in repr(s)


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_is_valid(path: Path) -> None:
    assert scenario_problems(path) == []
    s = load_scenario(path)
    assert s.name == path.stem


def test_shipped_segment_directions(shipped: Scenario) -> None:
    down, up, left, right = [0, 0, -1.0], [0, 0, 1.0], [0, 1.0, 0], [0, -1.0, 0]
    for i, d in enumerate([down, up, left, down, up, right]):
        np.testing.assert_allclose(shipped.segment_direction(i), d, atol=1e-15)
    assert shipped.segment_length(0) == pytest.approx(0.3)
    assert shipped.segment_length(2) == pytest.approx(0.5)
    # the sharp face (+z of the tcp, pointing down) is exposed on the downward moves only
    poi = shipped.pois[0]
    for i in range(len(shipped.segments)):
        R = shipped.waypoints[shipped.segments[i][0]].rotation
        exposed = bool(poi.exposed(R, shipped.segment_direction(i))[0])
        assert exposed == (shipped.segment_direction(i)[2] < -0.5)


def test_shipped_hash_is_stable(shipped: Scenario) -> None:
    digest = hashlib.sha256(SHIPPED.read_bytes()).hexdigest()
    assert shipped.hash == digest and len(digest) == 64
    assert load_scenario(SHIPPED).hash == digest
    assert load_scenario(str(SHIPPED)).hash == digest
    assert scenario_problems(SHIPPED) == []


def test_shipped_waypoint_configuration_is_deterministic(shipped: Scenario) -> None:
    q1 = shipped.waypoint_configuration("2")
    q2 = shipped.waypoint_configuration("2")
    np.testing.assert_array_equal(q1, q2)
    q1[0] += 1.0  # the cache hands out copies
    np.testing.assert_array_equal(shipped.waypoint_configuration("2"), q2)
    p, R = shipped.robot.frame_pose(q2, "tcp")
    np.testing.assert_allclose(p, shipped.waypoints["2"].translation, atol=1e-8)
    np.testing.assert_allclose(R, R_DOWN, atol=1e-8)
    q_seeded = shipped.waypoint_configuration("1", q_seed=q2)
    p, _ = shipped.robot.frame_pose(q_seeded, "tcp")
    np.testing.assert_allclose(p, shipped.waypoints["1"].translation, atol=1e-8)
    with pytest.raises(ScenarioError, match="unknown waypoint '9'"):
        shipped.waypoint_configuration("9")


def test_dict_source_and_spec() -> None:
    s = load_scenario_dict(base())
    assert s.path is None and s.hash == ""
    assert isinstance(s.spec, ScenarioSpec)
    assert s.spec.planner.nodes_per_segment == 20 and s.spec.controller.qp_solver == "daqp"
    assert s.spec.simulation.force_pulse is None
    assert "properties" in ScenarioSpec.model_json_schema()
    with pytest.raises(ScenarioError) as info:
        load_scenario_dict({"name": "x"}, source="memory")
    assert all(line.startswith("memory: ") for line in info.value.problems)


# ----------------------------------------------------------------------------------------
# Options that change the result
# ----------------------------------------------------------------------------------------


def test_orientation_forms_agree() -> None:
    data = base()
    wps = data["task"]["waypoints"]
    wps[2] = {"position": [0.55, -0.25, 0.15], "quat_wxyz": [0.0, 2.0, 0.0, 0.0]}
    wps[3] = {"position": [0.55, 0.25, 0.45], "rotation": [[1, 0, 0], [0, -1, 0], [0, 0, -1]]}
    s = load_scenario_dict(data)
    for name in ("1", "2", "3"):
        np.testing.assert_allclose(s.waypoints[name].rotation, R_DOWN, atol=1e-12)


def test_robot_options_are_applied() -> None:
    data = base()
    q_home = [0.1, 0.7, 0.0, -1.5, 0.0, 0.5, 0.0]
    data["robot"].update(
        params={"tool_mass": 2.0},
        q_home=q_home,
        with_armature=True,
        limits={"v_scale": 0.5, "a_max": [5.0] * 7, "tau_scale": 1.0},
    )
    reference = load_scenario_dict(base()).robot.limits
    s = load_scenario_dict(data)
    assert s.robot.params["tool_mass"] == 2.0 and s.with_armature is True
    np.testing.assert_allclose(s.robot.q_home, q_home)
    np.testing.assert_allclose(s.q_home, q_home)
    np.testing.assert_allclose(s.robot.limits.v_max, 0.5 * reference.v_max)
    np.testing.assert_allclose(s.robot.limits.a_max, 5.0)
    np.testing.assert_allclose(s.robot.limits.tau_max, reference.tau_max)


def test_trocar_and_exponent_numbers(tmp_path: Path) -> None:
    text = SHIPPED.read_text(encoding="utf-8").replace(
        "nominal_acceleration: 2.0", "nominal_acceleration: 2e0"
    )
    text += (
        "trocar:\n  position: [0.5, 0.0, 0.3]\n  shaft_frame: tcp\n  shaft_axis: [0, 0, -2]\n"
        "  insertion_depth: {min: 0.02, max: 0.25}\n"
    )
    path = tmp_path / "with_trocar.yaml"
    path.write_text(text, encoding="utf-8")
    s = load_scenario(path)
    assert s.nominal_acceleration == 2.0
    assert isinstance(s.trocar, Trocar)
    np.testing.assert_allclose(s.trocar.shaft_axis, [0, 0, -1])
    np.testing.assert_allclose(s.trocar.position, [0.5, 0.0, 0.3])
    assert s.trocar.lateral_stiffness == 500.0
    assert (s.trocar.depth_min, s.trocar.depth_max) == (0.02, 0.25)
    assert "tcp" in repr(s.trocar)


# ----------------------------------------------------------------------------------------
# Malformed scenarios
# ----------------------------------------------------------------------------------------

Mutation = Callable[[dict[str, Any]], None]


def _set(*keys: Any, value: Any) -> Mutation:
    def mutate(d: dict[str, Any]) -> None:
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value

    return mutate


def _pop(*keys: Any) -> Mutation:
    def mutate(d: dict[str, Any]) -> None:
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]

    return mutate


def _both_orientations(d: dict[str, Any]) -> None:
    d["task"]["waypoints"][1]["quat_wxyz"] = [0.0, 1.0, 0.0, 0.0]


def _zero_quaternion(d: dict[str, Any]) -> None:
    wp = d["task"]["waypoints"][1]
    del wp["rpy"]
    wp["quat_wxyz"] = [0, 0, 0, 0]


def _trocar(**changes: Any) -> Mutation:
    def mutate(d: dict[str, Any]) -> None:
        d["trocar"] = {
            "position": [0.5, 0.0, 0.3],
            "shaft_frame": "tcp",
            "insertion_depth": {"min": 0.02, "max": 0.25},
            **changes,
        }

    return mutate


TABLE_UP = {"type": "table", "masses_kg": [1, 5, 20], "speeds_m_s": [1.0, 1.2, 0.8]}

# (id, mutation of the valid base, parts that one problem line must contain)
MALFORMED: list[tuple[str, Mutation, tuple[str, ...]]] = [
    ("missing_field", _pop("robot", "name"), ("robot.name:", "required field")),
    (
        "wrong_type",
        _set("task", "nominal_speed", value="fast"),
        ("task.nominal_speed:", "'fast'", "expected a number"),
    ),
    (
        "unknown_robot",
        _set("robot", "name", value="iiwa"),
        ("robot.name:", "unknown robot", "iiwa14", "panda", "ur5_rcm"),
    ),
    (
        "unknown_frame",
        _set("pois", 0, "frame", value="tpc"),
        ("pois[0].frame:", "'tpc'", "tcp", "iiwa14"),
    ),
    (
        "unknown_param",
        _set("robot", "params", "tool_weight", value=1.0),
        ("robot.params.tool_weight:", "tool_mass"),
    ),
    (
        "negative_speed",
        _set("task", "nominal_speed", value=-0.5),
        ("task.nominal_speed:", "-0.5", "in [0.0001, 10] m/s"),
    ),
    (
        "zero_acceleration",
        _set("task", "nominal_acceleration", value=0),
        ("task.nominal_acceleration:", "in [0.001, 100] m/s^2"),
    ),
    (
        "nan_position",
        _set("task", "waypoints", 1, "position", value=[0.5, float("nan"), 0.4]),
        ("task.waypoints.1.position[1]:", "finite"),
    ),
    (
        "short_position",
        _set("task", "waypoints", 2, "position", value=[0.5, 0.4]),
        ("task.waypoints.2.position:", "3 numbers"),
    ),
    (
        "non_monotone_table",
        _set("curves", "rising", value=TABLE_UP),
        ("curves.rising:", "non-increasing"),
    ),
    (
        "unknown_curve_type",
        _set("curves", "odd", value={"type": "iso_forse"}),
        ("curves.odd:", "unknown curve type", "iso_force"),
    ),
    (
        "face_unknown_curve",
        _set("pois", 0, "faces", 0, "curve", value="edge_fingers"),
        ("pois[0].faces[0].curve:", "'edge_fingers'", "edge_hand"),
    ),
    (
        "zero_face_axis",
        _set("pois", 0, "faces", 0, "axis", value=[0, 0, 0]),
        ("pois[0].faces[0].axis:", "zero length", "non-zero 3-vector"),
    ),
    ("zero_shaft_axis", _trocar(shaft_axis=[0.0, 0.0, 0.0]), ("trocar.shaft_axis:", "zero length")),
    ("top_level_typo", _set("nmae", value="x"), ("nmae:", "unknown key", "did you mean 'name'")),
    (
        "nested_typo",
        _set("task", "nominal_sped", value=1.0),
        ("task.nominal_sped:", "unknown key", "nominal_speed"),
    ),
    (
        "sequence_unknown_waypoint",
        _set("task", "sequence", value=[1, 2, 5]),
        ("task.sequence[2]:", "unknown waypoint '5'", "1, 2, 3, 4"),
    ),
    (
        "sequence_repeat",
        _set("task", "sequence", value=[1, 2, 2, 1]),
        ("task.sequence[2]:", "repeats the previous"),
    ),
    ("sequence_too_short", _set("task", "sequence", value=[1]), ("task.sequence:", "at least 2")),
    (
        "zero_length_segment",
        _set("task", "waypoints", 2, "position", value=[0.55, -0.25, 0.45]),
        ("task.sequence[1]:", "same position"),
    ),
    ("zero_quaternion", _zero_quaternion, ("task.waypoints.1.quat_wxyz:", "zero norm")),
    (
        "two_orientations",
        _both_orientations,
        ("task.waypoints.1:", "rpy, quat_wxyz", "exactly one of"),
    ),
    (
        "no_orientation",
        _pop("task", "waypoints", 3, "rpy"),
        ("task.waypoints.3:", "no orientation"),
    ),
    (
        "joint_list_length",
        _set("robot", "limits", value={"v_max": [1.0, 1.0, 1.0]}),
        ("robot.limits.v_max:", "got 3", "7", "iiwa14"),
    ),
    ("q_home_length", _set("robot", "q_home", value=[0.0] * 6), ("robot.q_home:", "7", "iiwa14")),
    (
        "q_home_outside_limits",
        _set("robot", "q_home", value=[0, 0, 0, 3.0, 0, 0, 0]),
        ("robot.q_home[3]:", "outside the limits"),
    ),
    (
        "list_and_scale",
        _set("robot", "limits", value={"a_max": [5.0] * 7, "a_scale": 0.5}),
        ("robot.limits.a_scale:", "not both"),
    ),
    (
        "scale_above_one",
        _set("robot", "limits", value={"v_scale": 1.5}),
        ("robot.limits.v_scale:", "in [0.0001, 1]"),
    ),
    (
        "trocar_depth_order",
        _trocar(insertion_depth={"min": 0.25, "max": 0.25}),
        ("trocar.insertion_depth:", "min < max"),
    ),
    ("trocar_unknown_frame", _trocar(shaft_frame="shaft"), ("trocar.shaft_frame:", "'shaft'")),
    ("empty_pois", _set("pois", value=[]), ("pois:", "at least 1")),
    ("empty_faces", _set("pois", 0, "faces", value=[]), ("pois[0].faces:", "at least 1")),
    (
        "duplicate_poi",
        lambda d: d["pois"].append(copy.deepcopy(d["pois"][0])),
        ("pois[1].name:", "duplicate"),
    ),
    ("bad_name", _set("name", value="Pick Place"), ("name:", "[a-z0-9_]+")),
    ("bad_literal", _set("task", "path", value="spline"), ("task.path:", "'line'", "'free'")),
    ("float_for_int", _set("planner", "max_iter", value=2.5), ("planner.max_iter:", "an integer")),
    (
        "zero_int",
        _set("planner", "multistart", value=0),
        ("planner.multistart:", "an integer in [1, 8]"),
    ),
    ("bool_for_number", _set("seed", value=True), ("seed:", "True", "an integer")),
    (
        "string_for_bool",
        _set("simulation", "friction", value="no"),
        ("simulation.friction:", "true or false"),
    ),
    ("block_not_mapping", _set("robot", value="iiwa14"), ("robot:", "a mapping")),
    (
        "dwell_without_rest",
        lambda d: d["task"].update(dwell=0.5, rest_at_waypoints=False),
        ("task.dwell:", "rest_at_waypoints"),
    ),
    (
        "pulse_frame",
        _set(
            "simulation",
            "force_pulse",
            value={"t": 1.0, "duration": 0.1, "force": [0, 0, 1], "frame": "x"},
        ),
        ("simulation.force_pulse.frame:", "unknown frame 'x'"),
    ),
    (
        "negative_pulse_duration",
        _set("simulation", "force_pulse", value={"t": 1.0, "duration": -0.1, "force": [0, 0, 1]}),
        ("simulation.force_pulse.duration:", "in (0, 60] s"),
    ),
    (
        "rate_not_simulation_rate",
        _set("controller", "rate_hz", value=500),
        ("controller.rate_hz:", "500 Hz", "simulation.dt", "1000 Hz"),
    ),
    (
        "control_margin_of_one",
        _set("planner", "control_margin", value=1.0),
        ("planner.control_margin:", "< 1"),
    ),
]


@pytest.mark.parametrize(
    ("mutate", "parts"), [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED]
)
def test_malformed_scenario(tmp_path: Path, mutate: Mutation, parts: tuple[str, ...]) -> None:
    data = base()
    mutate(data)
    name, problems = problems_of(tmp_path, data)
    line = find(problems, *parts)
    assert name in line


def test_rotation_matrix_must_be_a_rotation(tmp_path: Path) -> None:
    data = base()
    wp = data["task"]["waypoints"][4]
    del wp["rpy"]
    wp["rotation"] = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]
    _, problems = problems_of(tmp_path, data)
    find(problems, "task.waypoints.4.rotation:", "not a rotation matrix", "orthonormal")


def test_yaml_syntax_error_has_line_number(tmp_path: Path) -> None:
    text = "name: x\nrobot:\n  name: iiwa14\ntask: {nominal_speed: 0.5\ncurves: {}\n"
    name, problems = problems_of(tmp_path, text=text)
    assert len(problems) == 1
    line = find(problems, name, "YAML syntax error", "line ")
    assert "line 5" in line and "started at line 4" in line


def test_yaml_duplicate_key(tmp_path: Path) -> None:
    text = SHIPPED.read_text(encoding="utf-8").replace("seed: 0", "seed: 0\nseed: 1", 1)
    line_no = next(i for i, ln in enumerate(text.splitlines(), 1) if ln.startswith("seed: 1"))
    name, problems = problems_of(tmp_path, text=text)
    line = find(problems, name, f"line {line_no}:", "duplicate key 'seed'")
    assert "once" in line


@pytest.mark.parametrize(
    ("text", "parts"),
    [
        ("- 1\n- 2\n", ("(top level):", "got a list", "a mapping")),
        ("", ("(top level):", "empty")),
        ("# only a comment\n", ("(top level):", "empty")),
    ],
)
def test_document_not_a_mapping(tmp_path: Path, text: str, parts: tuple[str, ...]) -> None:
    name, problems = problems_of(tmp_path, text=text)
    assert name in find(problems, *parts)


def test_missing_and_unreadable_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(missing)
    (line,) = info.value.problems
    assert line.startswith(f"{missing}: (file): no such file")
    assert scenario_problems(missing) == [line]
    (tmp_path / "binary.yaml").write_bytes(b"name: \xff\xfe\n")
    (line,) = scenario_problems(tmp_path / "binary.yaml")
    assert "binary.yaml: (file): not UTF-8" in line
    assert "(file)" in scenario_problems(tmp_path)[0]  # a directory


def test_all_schema_problems_reported_at_once(tmp_path: Path) -> None:
    data = base()
    del data["robot"]["name"]
    data["task"]["nominal_speed"] = -1.0
    data["task"]["waypoints"][1]["position"] = [0.0, 0.0]
    data["pois"][0]["faces"][0]["axis"] = [0, 0, 0]
    data["speling"] = 1
    _, problems = problems_of(tmp_path, data)
    assert len(problems) == 5
    for path in (
        "robot.name:",
        "task.nominal_speed:",
        "task.waypoints.1.position:",
        "pois[0].faces[0].axis:",
        "speling:",
    ):
        find(problems, path)


def test_all_semantic_problems_reported_at_once(tmp_path: Path) -> None:
    data = base()
    data["robot"]["limits"] = {"tau_max": [1.0] * 6}
    data["pois"][0]["frame"] = "gripper"
    data["pois"][0]["faces"][0]["curve"] = "blunt"
    data["curves"]["rising"] = TABLE_UP
    data["task"]["sequence"] = [1, 2, 2, 7]
    data["task"]["frame"] = "hand"
    _, problems = problems_of(tmp_path, data)
    for parts in (
        ("robot.limits.tau_max:", "7"),
        ("pois[0].frame:", "'gripper'"),
        ("pois[0].faces[0].curve:", "'blunt'"),
        ("curves.rising:",),
        ("task.sequence[2]:", "repeats"),
        ("task.sequence[3]:", "'7'"),
        ("task.frame:", "'hand'"),
    ):
        find(problems, *parts)
    assert len(problems) == 7


def test_curves_and_sequence_checked_when_robot_unknown(tmp_path: Path) -> None:
    data = base()
    data["robot"]["name"] = "kuka"
    data["curves"]["rising"] = TABLE_UP
    data["task"]["sequence"] = [1, 9]
    _, problems = problems_of(tmp_path, data)
    find(problems, "robot.name:", "unknown robot 'kuka'")
    find(problems, "curves.rising:")
    find(problems, "task.sequence[1]:", "'9'")


def test_input_mapping_is_not_modified() -> None:
    data = base()
    before = copy.deepcopy(data)
    load_scenario_dict(data)
    assert data == before


# ----------------------------------------------------------------------------------------
# The loader writes nothing
# ----------------------------------------------------------------------------------------


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")
    }


def test_loader_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    good = tmp_path / "good.yaml"
    good.write_bytes(SHIPPED.read_bytes())
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n", encoding="utf-8")
    before = _snapshot(tmp_path)
    os.chmod(good, 0o444)
    os.chmod(bad, 0o444)
    try:
        s = load_scenario(good)
        assert s.hash == hashlib.sha256(SHIPPED.read_bytes()).hexdigest()
        assert scenario_problems(good) == []
        assert len(scenario_problems(bad)) == 1
    finally:
        os.chmod(good, 0o644)
        os.chmod(bad, 0o644)
    assert _snapshot(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml", "good.yaml", "work"]
    assert list(work.iterdir()) == []


def test_a_declared_payload_is_in_the_model_and_adds_its_mass_to_the_reflected_mass() -> None:
    """task.payload_kg: the scenario's robot carries it at the task frame (planner, controller
    and the checker of Plans), the bare robot (a simulation's start) does not. A point mass m
    at the frame makes its translational operational-space inertia Λ + m I (Woodbury), so
    the reflected mass 1 / (uᵀ Λ⁻¹ u) grows by m along Λ's eigenvectors and by more in any
    other direction (the harmonic mean is superadditive): ISO/TS 15066's m_R + m_L is the
    least it can be."""
    from safemotion.reflected_mass import ReflectedMass

    data = yaml.safe_load((ROOT / "scenarios" / "pick_place_iiwa.yaml").read_text())
    bare = load_scenario_dict(data)
    data["task"]["payload_kg"] = 2.0
    sc = load_scenario_dict(data)
    assert bare.unloaded_robot is None and sc.bare_robot.name == bare.robot.name
    assert sc.robot.name.endswith("+payload")
    q = bare.waypoint_configuration(bare.sequence[0])
    rm0, rm2 = ReflectedMass(bare.robot), ReflectedMass(sc.robot)
    frame = bare.task_frame
    J = bare.robot.frame_jacobian(q, frame)[:3]
    lam = np.linalg.inv(J @ np.linalg.solve(bare.robot.mass_matrix(q), J.T))
    for e in np.linalg.eigh(lam)[1].T:  # within 0.5 %: the sphere has 3e-4 kg m² of inertia
        assert rm2.mass(q, frame, e) - rm0.mass(q, frame, e) == pytest.approx(2.0, rel=5e-3)
    u = np.array([0.3, -0.2, -0.9]) / np.linalg.norm([0.3, -0.2, -0.9])
    assert rm2.mass(q, frame, u) - rm0.mass(q, frame, u) > 2.0
    assert "payload_kg" not in bare.plan_relevant_spec()["task"]  # old Plans stay valid
    assert sc.plan_relevant_spec()["task"]["payload_kg"] == 2.0
