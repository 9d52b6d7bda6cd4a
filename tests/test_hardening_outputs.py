"""Hardening of the command line's outputs (issues 18 "Outputs" and 19 "Command line").

Every test is small and fast (< 5 s): no OCP is solved; slow parts are monkeypatched.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from safemotion_app.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "pick_place_iiwa.yaml"
TROCAR = ROOT / "scenarios" / "rcm_ur5.yaml"


@pytest.fixture(scope="module", autouse=True)
def _commands_imported() -> None:
    build_parser()  # imports every command module once (timings below exclude it)


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str, float]:
    t0 = time.perf_counter()
    code = main(list(argv))
    elapsed = time.perf_counter() - t0
    out, err = capsys.readouterr()
    return code, out, err, elapsed


def _variant(
    tmp_path: Path, edit: Callable[[dict[str, Any]], Any], source: Path = SCENARIO
) -> Path:
    data = yaml.safe_load(source.read_text(encoding="utf-8"))
    edit(data)
    path = tmp_path / f"variant_{source.stem}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _never(*_: Any, **__: Any) -> Any:
    raise AssertionError("no work may start on an invalid scenario")


# ----------------------------------------------------------------------------------------
# A. An unreachable waypoint is invalid input: exit 2 from every command, before any work
# ----------------------------------------------------------------------------------------


@pytest.fixture
def unreachable(tmp_path: Path) -> Path:
    return _variant(
        tmp_path, lambda d: d["task"]["waypoints"][2].update(position=[2.5, -0.25, 0.15])
    )


def test_check_names_the_unreachable_waypoint(
    unreachable: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err, elapsed = _run(capsys, "check", str(unreachable))
    assert code == 2 and not out
    assert err.startswith(f"{unreachable}: task.waypoints.2: waypoint '2'"), err
    assert "out of reach" in err and "Traceback" not in err
    assert elapsed < 3


def test_check_json(unreachable: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _, _ = _run(capsys, "check", str(SCENARIO), "--json")
    data = json.loads(out)
    assert code == 0 and data["ok"] and data["problems"] == [] and data["robot"] == "iiwa14"
    code, out, err, _ = _run(capsys, "check", str(unreachable), "--json")
    data = json.loads(out)
    assert code == 2 and data["ok"] is False and len(data["problems"]) == 1
    assert "task.waypoints.2" in data["problems"][0] and "task.waypoints.2" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", "{f}", "--method", "toppra", "--out", "{tmp}/p.npz"],
        ["plan", "{f}", "--method", "ocp", "--json", "--out", "{tmp}/p.npz"],
        ["plan", "{f}", "--method", "oracle"],
        ["local", "{f}", "--controller", "smu", "--out", "{tmp}"],
        ["track", "{f}", "--plan", "{tmp}/missing.npz"],
        ["compare", "{f}", "--out", "{tmp}/cmp"],
        ["evaluate", "{f}", "{tmp}/missing.npz"],
    ],
    ids=lambda a: "-".join(a[:3:2]),
)
def test_every_command_refuses_an_unreachable_waypoint(
    unreachable: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    argv: list[str],
) -> None:
    import planner.api
    import qpctrl.local.scheme
    import qpctrl.wbc

    for mod, name in (
        (planner.api, "make_plan"),
        (planner.api, "lower_bound"),
        (qpctrl.local.scheme, "run_local"),
        (qpctrl.wbc, "run_tracking"),
    ):
        monkeypatch.setattr(mod, name, _never)
    args = [a.format(f=unreachable, tmp=tmp_path) for a in argv]
    code, out, err, _ = _run(capsys, *args)
    assert code == 2, err
    assert f"{unreachable}: task.waypoints.2: waypoint '2'" in err and "Traceback" not in err
    assert not out
    assert sorted(p.name for p in tmp_path.iterdir()) == [unreachable.name]


def test_trocar_waypoint_out_of_reach_through_the_trocar(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import planner.api

    monkeypatch.setattr(planner.api, "make_plan", _never)
    bad = _variant(
        tmp_path, lambda d: d["task"]["waypoints"]["c3"].update(position=[0.49, 0.11, 0.6]), TROCAR
    )
    code, out, err, elapsed = _run(capsys, "plan", str(bad), "--method", "toppra")
    assert code == 2 and not out
    assert err.startswith(f"{bad}: task.waypoints: not reachable through the trocar"), err
    assert "segment c2->c3" in err
    assert elapsed < 4
