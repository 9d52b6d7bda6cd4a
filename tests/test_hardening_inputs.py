"""Hardening of the inputs: inputs that crashed or hung exit with one message and a documented code.

Each case is the shipped ``pick_place_iiwa`` with one change, run as a user runs it
(``safemotion_app.cli.main``): 0 done, 1 no solution, 2 invalid input, 130 interrupted.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from cli_run import run_cli

from safemotion.exceptions import IKError, NoSolutionError, SafemotionError, ScenarioError
from safemotion.scenario import MAX_FILE_BYTES, load_scenario
from safemotion.scenario.schema import shown
from safemotion_app.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "pick_place_iiwa.yaml"


@pytest.fixture(autouse=True, scope="module")
def _commands_imported() -> None:
    """The first parser build imports every command module (about 1 s, once per process):
    not part of what the timings below measure."""
    build_parser()


_run = run_cli


def _variant(tmp_path: Path, edit: Callable[[dict[str, Any]], Any]) -> Path:
    """A copy of pick_place_iiwa.yaml with one change."""
    data = yaml.safe_load(SCENARIO.read_text(encoding="utf-8"))
    edit(data)
    path = tmp_path / "variant.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


# ----------------------------------------------------------------------------------------
# YAML bombs
# ----------------------------------------------------------------------------------------

LAUGHS = """a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]
b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]
c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]
d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]
e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]
f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]
g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]
h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]
i: &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]
name: x
"""


@pytest.mark.parametrize(
    ("text", "what"),
    [
        (LAUGHS, "nodes (aliases expanded)"),
        ("[" * 2000 + "]" * 2000 + "\n", "nested deeper than 32 levels"),
        ("name: x\nrobot: " + "{a: " * 500 + "1" + "}" * 500 + "\n", "nested deeper"),
        # aliases that nest: each level is shallow, the expansion is deep
        (
            "".join(f"l{i}: &l{i} [*l{i - 1}]\n" if i else "l0: &l0 [x]\n" for i in range(40)),
            "nested deeper than 32 levels (aliases expanded)",
        ),
        ("a: &a [1, *a]\n", "recursive"),
    ],
    ids=["billion_laughs", "deep_list", "deep_mapping", "deep_through_aliases", "recursive"],
)
def test_yaml_bomb_exits_2_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, what: str
) -> None:
    path = tmp_path / "bomb.yaml"
    path.write_text(text, encoding="utf-8")
    code, out, err, elapsed = _run(capsys, "check", str(path))
    assert code == 2 and not out
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{path}: line ") and what in lines[0], err
    assert elapsed < 1.0, elapsed


def test_file_larger_than_the_limit_is_not_parsed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "big.yaml"
    path.write_bytes(b"name: x\n" + b"# padding\n" * (MAX_FILE_BYTES // 10 + 1))
    code, _, err, elapsed = _run(capsys, "check", str(path))
    assert code == 2 and f"{path}: (file): larger than {MAX_FILE_BYTES} bytes" in err
    assert elapsed < 1.0


def test_show_is_bounded_before_it_truncates() -> None:
    # 9**9 leaves shared by reference: a full repr() would take minutes and gigabytes
    x: Any = ["lol"] * 9
    for _ in range(8):
        x = [x] * 9
    deep: Any = []
    for _ in range(5000):
        deep = [deep]
    t0 = time.perf_counter()
    texts = [shown(x), shown(deep), shown("z" * 10**6), shown({i: i for i in range(10**5)})]
    assert time.perf_counter() - t0 < 0.1
    assert all(len(t) <= 60 for t in texts), texts


def test_aliases_within_limits_still_load(tmp_path: Path) -> None:
    text = SCENARIO.read_text(encoding="utf-8")
    text = text.replace(
        "  1: {position: [0.55, -0.25, 0.45], rpy: [3.14159265358979, 0, 3.14159265358979]}",
        "  1: {position: [0.55, -0.25, 0.45], rpy: &down [3.14159265358979, 0, 3.14159265358979]}",
    ).replace("rpy: [3.14159265358979, 0, 3.14159265358979]}", "rpy: *down}")
    assert "*down" in text
    path = tmp_path / "aliases.yaml"
    path.write_text(text, encoding="utf-8")
    assert load_scenario(path).waypoints["4"].rotation.shape == (3, 3)


# ----------------------------------------------------------------------------------------
# Physically sensible ranges and feasibility at load time
# ----------------------------------------------------------------------------------------


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(d: dict[str, Any]) -> None:
        keys: list[Any] = [int(k) if k.isdigit() else k for k in path.split(".")]
        node: Any = d
        for k in keys[:-1]:
            node = node[k] if isinstance(node, list) else node.setdefault(k, {})
        node[keys[-1]] = value

    return edit


RANGE_CASES = [
    ("dwell", _set("task.dwell", 1e6), "task.dwell: got 1e+06", "[0, 60] s"),
    ("v_scale", _set("robot.limits", {"v_scale": 1e-300}), "robot.limits.v_scale", "[0.0001"),
    (
        "far_waypoint",
        _set("task.waypoints.2.position", [0.55, -0.25, 1e300]),
        "task.waypoints.2.position[2]: got 1e+300",
        "[-100, 100] m",
    ),
    ("slow_nominal", _set("task.nominal_speed", 1e-300), "task.nominal_speed", "[0.0001, 10]"),
    (
        "long_cycle",
        _set("task.nominal_speed", 1e-3),
        "task.nominal_speed: the nominal cycle lasts",
        "at most 600 s",
    ),
    (
        "negative_curve",
        _set("curves.edge_upper_arm.offset", -1.0),
        "curves.edge_upper_arm: safe speed 0 m/s",
        "for every reflected mass in [0.1, 100] kg",
    ),
    (
        "curve_zero_at_heavy_masses",
        _set("curves.edge_upper_arm.offset", -0.15),
        "curves.edge_upper_arm: safe speed 0 m/s at a reflected mass of",
        "[0.1, 100] kg",
    ),
    ("tool_length", _set("robot.params.tool_length", 1e300), "robot.params.tool_length", "10]"),
    ("payload", _set("simulation.payload_kg", 1e4), "simulation.payload_kg", "[0, 100] kg"),
    ("sim_dt", _set("simulation.dt", 1e-300), "simulation.dt", "[0.0001, 0.01] s"),
    ("nodes", _set("planner.nodes_per_segment", 10**9), "planner.nodes_per_segment", "[1, 500]"),
    ("face_axis", _set("pois.0.faces.0.axis", [0, 0, 1e300]), "pois[0].faces[0].axis[2]", "1000"),
    ("long_name", _set("name", "x" * 10**5), "name: got 100000 characters", "at most 64"),
]


@pytest.mark.parametrize(
    ("edit", "where", "expected"),
    [c[1:] for c in RANGE_CASES],
    ids=[c[0] for c in RANGE_CASES],
)
def test_value_outside_its_range_exits_2_naming_the_field(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    edit: Callable[[dict[str, Any]], None],
    where: str,
    expected: str,
) -> None:
    path = _variant(tmp_path, edit)
    code, out, err, _ = _run(capsys, "check", str(path))
    assert code == 2 and not out
    line = next((ln for ln in err.splitlines() if where in ln), None)
    assert line is not None and line.startswith(f"{path}: ") and expected in line, err


def test_values_at_the_edges_of_their_ranges_load(tmp_path: Path) -> None:
    def edit(d: dict[str, Any]) -> None:
        d["task"]["dwell"] = 2.0
        d["robot"]["limits"] = {"v_scale": 0.5}
        d["curves"]["edge_upper_arm"]["offset"] = -0.05  # lowered, positive up to 100 kg
        d["simulation"]["payload_kg"] = 5.0

    load_scenario(_variant(tmp_path, edit))


# ----------------------------------------------------------------------------------------
# Command-line overrides
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["plan", "{f}", "--nodes", "0"], "planner.nodes_per_segment: got 0"),
        (["plan", "{f}", "--nodes", "-3"], "planner.nodes_per_segment: got -3"),
        (["plan", "{f}", "--nodes", "100000"], "an integer in [1, 500]"),
        (["plan", "{f}", "--multistart", "0"], "planner.multistart: got 0"),
        (["plan", "{f}", "--control-margin", "nan"], "planner.control_margin"),
        (["compare", "{f}", "--nodes", "0", "--out", "{out}"], "planner.nodes_per_segment"),
        (["massmap", "{f}", "--direction", "nan,0,0", "--json"], "--direction"),
        (["massmap", "{f}", "--direction", "0,0,0", "--json"], "--direction"),
        (["track", "{f}", "--plan", "{out}/p.npz", "--mass-min", "nan"], "--mass-min"),
        (["track", "{f}", "--plan", "{out}/p.npz", "--mass-min", "-1"], "--mass-min"),
    ],
    ids=[
        "nodes_0",
        "nodes_neg",
        "nodes_huge",
        "multistart_0",
        "margin_nan",
        "compare_nodes_0",
        "direction_nan",
        "direction_zero",
        "mass_min_nan",
        "mass_min_negative",
    ],
)
def test_override_is_validated_like_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], expected: str
) -> None:
    out_dir = tmp_path / "out"
    args = [a.format(f=SCENARIO, out=out_dir) for a in argv]
    code, out, err, _ = _run(capsys, *args)
    assert code == 2 and expected in err, err
    assert not out.strip()  # no JSON with NaN, no partial result
    assert not out_dir.exists()  # nothing written: rejected before any work
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


# ----------------------------------------------------------------------------------------
# YAML 1.1 surprises: names are read as written
# ----------------------------------------------------------------------------------------


def test_waypoint_names_are_read_as_written(tmp_path: Path) -> None:
    text = SCENARIO.read_text(encoding="utf-8")
    for old, new in (
        ("    1: {", "    yes: {"),
        ("    2: {", "    no: {"),
        ("    3: {", "    010: {"),
    ):
        assert old in text
        text = text.replace(old, new)
    text = text.replace("sequence: [1, 2, 1, 3, 4, 3, 1]", "sequence: [yes, no, yes, 010, 4, 010]")
    path = tmp_path / "names.yaml"
    path.write_text(text, encoding="utf-8")
    sc = load_scenario(path)
    assert list(sc.waypoints) == ["yes", "no", "010", "4"]
    assert sc.sequence == ["yes", "no", "yes", "010", "4", "010"]
    assert sc.segment_names()[2] == "yes->010"


def test_unknown_names_are_reported_as_written(tmp_path: Path) -> None:
    text = SCENARIO.read_text(encoding="utf-8").replace(
        "sequence: [1, 2, 1, 3, 4, 3, 1]", "sequence: [1, 2, on, 010]"
    )
    path = tmp_path / "names.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert "task.sequence[2]: unknown waypoint 'on'" in msg
    assert "task.sequence[3]: unknown waypoint '010'" in msg


def test_boolean_keys_are_unknown_keys_by_their_text(tmp_path: Path) -> None:
    text = SCENARIO.read_text(encoding="utf-8").replace("seed: 0", "seed: 0\nyes: 1")
    path = tmp_path / "keys.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError, match=f"{path}: yes: unknown key 'yes'"):
        load_scenario(path)


# ----------------------------------------------------------------------------------------
# The IK error names the waypoint; one exit-code convention
# ----------------------------------------------------------------------------------------


@pytest.fixture
def unreachable(tmp_path: Path) -> Path:
    return _variant(tmp_path, _set("task.waypoints.2.position", [2.5, -0.25, 0.15]))


def test_ik_error_names_the_waypoint(unreachable: Path) -> None:
    sc = load_scenario(unreachable)  # valid: reachability is not a schema matter
    with pytest.raises(IKError) as info:
        sc.waypoint_configuration("2")
    # invalid input (exit 2), not a failed optimisation
    assert isinstance(info.value, SafemotionError)
    assert not isinstance(info.value, NoSolutionError)
    msg = str(info.value)
    assert "waypoint '2'" in msg and "task.waypoints.2" in msg and "'tcp'" in msg, msg


@pytest.mark.parametrize("method", ["toppra", "ocp"])
def test_unreachable_waypoint_exits_2_for_every_method(
    unreachable: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    method: str,
) -> None:
    # the waypoints' IK runs before any method's work: no OCP is built, toppra is not called
    # (counted, not timed: a wall-time limit failed on a loaded machine)
    import planner.solve
    import planner.toppra_baseline

    calls: list[str] = []

    def count(name: str) -> Any:
        def work(*args: Any, **kw: Any) -> Any:
            calls.append(name)
            raise AssertionError(f"{name} called")

        return work

    monkeypatch.setattr(planner.solve, "TaskOcp", count("TaskOcp"))
    monkeypatch.setattr(planner.toppra_baseline, "plan_toppra", count("plan_toppra"))
    plan = tmp_path / "plan.npz"
    code, out, err, _ = _run(
        capsys, "plan", str(unreachable), "--method", method, "--json", "--out", str(plan)
    )
    assert code == 2 and not plan.exists() and not out
    assert err.startswith(f"{unreachable}: task.waypoints.2: waypoint '2'"), err
    assert "Traceback" not in err
    assert calls == []


def test_massmap_at_an_unreachable_waypoint_exits_2(
    unreachable: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err, _ = _run(capsys, "massmap", str(unreachable), "--waypoint", "2", "--json")
    assert code == 2 and not out and err.startswith("error: waypoint '2'"), err


def test_ctrl_c_exits_130_with_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import safemotion.scenario

    def interrupted(*_: Any, **__: Any) -> Any:
        raise KeyboardInterrupt

    monkeypatch.setattr(safemotion.scenario, "load_scenario", interrupted)
    code, out, err, _ = _run(capsys, "check", str(SCENARIO))
    assert code == 130 and not out and err == "interrupted\n"
