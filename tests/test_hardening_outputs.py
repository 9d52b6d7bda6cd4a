"""Hardening of the command line's outputs: where and how every command writes.

Every test is small and fast (< 5 s): no OCP is solved; slow parts are monkeypatched.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
import yaml
from cli_run import run_cli

from safemotion_app.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "pick_place_iiwa.yaml"
TROCAR = ROOT / "scenarios" / "rcm_ur5.yaml"


@pytest.fixture(scope="module", autouse=True)
def _commands_imported() -> None:
    build_parser()  # imports every command module once (timings below exclude it)


_run = run_cli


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


# ----------------------------------------------------------------------------------------
# B1. The output path is checked before any work
# ----------------------------------------------------------------------------------------


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    import planner.api
    import qpctrl.local.scheme
    import qpctrl.rcm.control
    import qpctrl.wbc
    import safemotion_app.compare

    for mod, name in (
        (planner.api, "make_plan"),
        (planner.api, "lower_bound"),
        (qpctrl.local.scheme, "run_local"),
        (qpctrl.wbc, "run_tracking"),
        (qpctrl.rcm.control, "simulate"),
        (safemotion_app.compare, "run_comparison"),
    ):
        monkeypatch.setattr(mod, name, _never)


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["plan", "{f}", "--method", "toppra", "--out", "{file}/p.npz"], "is a file"),
        (["plan", "{f}", "--method", "ocp", "--out", "{dir}"], "is a folder"),
        (["plan", "{f}", "--method", "oracle", "--out", "{dir}"], "is a folder"),
        (["compare", "{f}", "--out", "{file}/cmp"], "is a file"),
        (["compare", "{f}", "--out", "{file}"], "is a file"),
        (["local", "{f}", "--out", "{file}/x"], "is a file"),
        (["track", "{f}", "--plan", "{file}", "--out", "{dir}"], "is a folder"),
        (["rcm", "{trocar}", "--out", "{file}/x"], "is a file"),
    ],
    ids=lambda a: "-".join(a[:3:2]) if isinstance(a, list) else a,
)
def test_unusable_out_exits_2_before_any_work(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    no_work: None,
    argv: list[str],
    expected: str,
) -> None:
    regular = tmp_path / "regular.txt"
    regular.write_text("not a folder\n")
    folder = tmp_path / "existing"
    folder.mkdir()
    args = [a.format(f=SCENARIO, trocar=TROCAR, file=regular, dir=folder) for a in argv]
    code, out, err, _ = _run(capsys, *args)
    assert code == 2 and not out, err
    assert err.startswith("error: --out: ") and expected in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["existing", "regular.txt"]
    assert not list(folder.iterdir())


# ----------------------------------------------------------------------------------------
# B2. compare writes a complete folder or none; one writer per output
# ----------------------------------------------------------------------------------------


class _FakeComparison:
    def __init__(self, failures: list[str] | None = None) -> None:
        self.failures = list(failures or [])
        self.notes = list(self.failures)


@pytest.fixture
def fake_compare(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """``compare``'s steps replaced by file writers (no simulation); ``state`` steers them."""
    import safemotion_app.compare
    import safemotion_app.report.artifacts
    import safemotion_app.report.compare_figures
    import safemotion_app.report.comparison
    import safemotion_app.report.console

    state: dict[str, Any] = {"interrupt_after_save": False, "failures": []}

    def run_comparison(scenario: Any, **kw: Any) -> Any:
        state["plan_dir"] = kw["plan_dir"]
        return _FakeComparison(state["failures"])

    def save_artifacts(comp: Any, out_dir: Path) -> None:
        state["stage"] = out_dir
        (out_dir / "nominal.npz").write_text("new\n")
        if state["interrupt_after_save"]:
            raise KeyboardInterrupt

    def write_report(comp: Any, out_dir: Path, figs: list[Path], data: Any) -> dict[str, Path]:
        (out_dir / "metrics.json").write_text(json.dumps({"run": "new", "notes": comp.notes}))
        (out_dir / "report.md").write_text("# new\n")
        return {"json": out_dir / "metrics.json", "md": out_dir / "report.md"}

    monkeypatch.setattr(safemotion_app.compare, "run_comparison", run_comparison)
    report = safemotion_app.report
    monkeypatch.setattr(report.artifacts, "save_artifacts", save_artifacts)
    monkeypatch.setattr(report.compare_figures, "comparison_figures", lambda comp, out: [])
    monkeypatch.setattr(report.comparison, "report_json", lambda comp: {"notes": comp.notes})
    monkeypatch.setattr(report.comparison, "write_report", write_report)
    monkeypatch.setattr(report.console, "console_table", lambda comp: "table")
    return state


def _old_results(tmp_path: Path) -> Path:
    out = tmp_path / "results" / "x"
    out.mkdir(parents=True)
    (out / "metrics.json").write_text('{"run": "old"}')
    (out / "nominal.npz").write_text("old\n")
    (out / "local_smu.npz").write_text("another command's Log\n")
    return out


def test_compare_interrupted_leaves_the_old_folder_and_no_partial_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fake_compare: dict[str, Any]
) -> None:
    out = _old_results(tmp_path)
    fake_compare["interrupt_after_save"] = True
    code, stdout, err, _ = _run(capsys, "compare", str(SCENARIO), "--out", str(out))
    assert code == 130 and err == "interrupted\n" and not stdout
    assert fake_compare["stage"] != out and fake_compare["stage"].parent == out.parent
    assert (out / "metrics.json").read_text() == '{"run": "old"}'
    assert (out / "nominal.npz").read_text() == "old\n"
    assert sorted(p.name for p in out.parent.iterdir()) == ["x"]  # no lock file left


def test_compare_replaces_the_folder_when_complete(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fake_compare: dict[str, Any]
) -> None:
    out = _old_results(tmp_path)
    code, stdout, err, _ = _run(capsys, "compare", str(SCENARIO), "--out", str(out))
    assert code == 0, err
    assert fake_compare["plan_dir"] == out  # plans are reused from the real folder
    assert json.loads((out / "metrics.json").read_text())["run"] == "new"
    assert (out / "nominal.npz").read_text() == "new\n"
    assert (out / "local_smu.npz").read_text() == "another command's Log\n"  # carried over
    assert f"report: {out / 'report.md'}" in stdout
    assert sorted(p.name for p in out.parent.iterdir()) == ["x"]  # no lock file left
    # a fresh folder (nothing to replace)
    fresh = tmp_path / "fresh"
    assert _run(capsys, "compare", str(SCENARIO), "--out", str(fresh))[0] == 0
    assert sorted(p.name for p in fresh.iterdir()) == ["metrics.json", "nominal.npz", "report.md"]


def test_a_second_writer_of_the_same_out_fails_at_once(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    fake_compare: dict[str, Any],
) -> None:
    import planner.api

    monkeypatch.setattr(planner.api, "make_plan", _never)
    from safemotion_app.outputs import locked_dir, locked_file

    out = _old_results(tmp_path)
    with locked_dir(out):  # a compare running on results/x
        code, _, err, elapsed = _run(capsys, "compare", str(SCENARIO), "--out", str(out))
        assert code == 2 and "being written by another safemotion command" in err, err
        assert str(out) in err and elapsed < 3
        # a plan into the same folder waits for nothing either
        code, _, err, _ = _run(
            capsys, "plan", str(SCENARIO), "--method", "toppra", "--out", str(out / "p.npz")
        )
        assert code == 2 and "being written by another" in err
    assert json.loads((out / "metrics.json").read_text())["run"] == "old"
    with locked_file(out / "plan_toppra.npz"):  # a plan writing into results/x
        code, _, err, _ = _run(capsys, "compare", str(SCENARIO), "--out", str(out))
        assert code == 2 and "being written by another" in err
        with locked_file(out / "plan_ocp.npz"):  # two plans into one folder: fine
            pass
    # released on exit: the next compare runs
    assert _run(capsys, "compare", str(SCENARIO), "--out", str(out))[0] == 0


# ----------------------------------------------------------------------------------------
# B3. Ctrl-C: exit 130, one line, no orphan worker
# ----------------------------------------------------------------------------------------


def test_ctrl_c_in_plan_exits_130_with_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import planner.api

    def interrupted(*_: Any, **__: Any) -> Any:
        raise KeyboardInterrupt

    monkeypatch.setattr(planner.api, "make_plan", interrupted)
    out = tmp_path / "p.npz"
    code, stdout, err, _ = _run(
        capsys, "plan", str(SCENARIO), "--method", "toppra", "--out", str(out)
    )
    assert code == 130 and err == "interrupted\n" and not stdout and not out.exists()


class _SlowOcp:
    """Just enough of a TaskOcp for planner.solve._solve_all: every start sleeps."""

    class caps:  # noqa: N801
        @staticmethod
        def reset() -> None: ...

    class opt:  # noqa: N801
        start_patience = 1.0
        stop_beaten_starts = True

    def pack(self, q: Any, durations: Any) -> None:
        return None

    def solve(self, x0: Any, name: str) -> Any:
        time.sleep(60)


def test_ctrl_c_terminates_the_forked_start_pool() -> None:
    import multiprocessing as mp
    import os
    import signal
    import threading

    import planner.solve

    if "fork" not in mp.get_all_start_methods() or (os.cpu_count() or 1) < 2:
        pytest.skip("the starts run in a forked pool only with fork and >= 2 cores")
    # Python's Ctrl-C handler, also when the suite was started with SIGINT ignored (a
    # background job of a non-interactive shell inherits SIG_IGN: then no KeyboardInterrupt)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT])
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(KeyboardInterrupt):
            starts = [SimpleNamespace(name=n, q=None, durations=None, qd=None) for n in "ab"]
            planner.solve._solve_all(_SlowOcp(), starts, parallel=True)  # type: ignore[arg-type]
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert time.perf_counter() - t0 < 4
    deadline = time.time() + 2
    while mp.active_children() and time.time() < deadline:
        time.sleep(0.05)
    assert not mp.active_children()


# ----------------------------------------------------------------------------------------
# B4. A failed compare step keeps the controllers that finished
# ----------------------------------------------------------------------------------------


def test_run_comparison_keeps_the_runs_that_finished(monkeypatch: pytest.MonkeyPatch) -> None:
    import qpctrl.local.scheme
    import safemotion_app.compare as compare
    from safemotion.scenario import load_scenario

    def run_local(scenario: Any, c: str, variant: str, progress: Any = None) -> Any:
        if c == "smu":
            raise RuntimeError("the simulation broke down")
        return f"log of {c}"

    monkeypatch.setattr(qpctrl.local.scheme, "run_local", run_local)
    judged = classmethod(lambda cls, sc, label, log, extra=None: f"run of {log}")
    monkeypatch.setattr(compare.Run, "judge", judged)
    monkeypatch.setattr(compare, "_controller_timing", lambda log: {})
    comp = compare.run_comparison(
        load_scenario(SCENARIO), quiet=True, controllers=("nominal", "smu", "smu+massmin")
    )
    assert list(comp.runs) == ["nominal", "smu+massmin"]
    assert comp.failures == ["smu FAILED: RuntimeError: the simulation broke down"]
    assert comp.failures[0] in comp.notes  # the report's notes say it


def test_compare_with_a_failed_step_writes_the_rest_and_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fake_compare: dict[str, Any]
) -> None:
    fake_compare["failures"] = ["smu FAILED: RuntimeError: boom"]
    out = tmp_path / "cmp"
    code, _, err, _ = _run(capsys, "compare", str(SCENARIO), "--out", str(out))
    assert code == 1 and "safemotion compare: smu FAILED: RuntimeError: boom" in err
    assert json.loads((out / "metrics.json").read_text())["notes"] == fake_compare["failures"]
    assert (out / "nominal.npz").exists()


# ----------------------------------------------------------------------------------------
# B5. No MUJOCO_LOG.TXT in the working directory
# ----------------------------------------------------------------------------------------


def test_mujoco_warnings_write_no_log_file_in_the_working_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import mujoco
    import numpy as np

    monkeypatch.chdir(tmp_path)
    assert main(["robots", "--json"]) == 0  # every command configures MuJoCo's log first
    capsys.readouterr()
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint type='hinge'/><geom size='.1'/></body>"
        "</worldbody></mujoco>"
    )
    data = mujoco.MjData(model)
    data.qvel[:] = np.nan  # MuJoCo warns: "Nan, Inf or huge value in QVEL"
    mujoco.mj_step(model, data)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------------------
# C. Command line
# ----------------------------------------------------------------------------------------


def _fake_bound() -> Any:
    from planner.lower_bound import LowerBound

    return LowerBound(
        a_kinematic_s=1.2345,
        a_segments_s=[0.5, 0.7346],
        a_v_safe_max_m_s=[[0.8], [0.9]],
        b_nosafety_s=2.5,
        c_separated_s=2.75,
        c_segments_s=[1.25, 1.5],
        b_segments_s=[1.25, 1.5],
        c_failed_segments=[],
        d_separated_safe_s=2.75,
        d_segments_s=[1.25, 1.5],
        s_segments_s=[1.2, 1.5],
        d_failed_segments=[],
        lower_bound_s=2.75,
        time_s=12.345678901,
    )


def test_plan_oracle_out_writes_the_bound_and_prints_its_parts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import planner.api

    cycle = (SimpleNamespace(duration=2.9), SimpleNamespace(solve_time_s=1.0))
    monkeypatch.setattr(planner.api, "make_plan", lambda sc, method, quiet=False: cycle)
    monkeypatch.setattr(
        planner.api, "lower_bound", lambda sc, verbose=False, cycle=None: _fake_bound()
    )
    out = tmp_path / "bound.json"
    code, stdout, err, _ = _run(
        capsys, "plan", str(SCENARIO), "--method", "oracle", "--out", str(out)
    )
    assert code == 0, err
    written = json.loads(out.read_text())
    assert written["lower_bound_s"] == 2.75 and written["a_segments_s"] == [0.5, 0.7346]
    assert "lower bound 2.750 s = max of" in stdout
    assert "(a) kinematic safety bound 1.234 s (per segment: 0.500, 0.735 s)" in stdout
    assert "(b) no-safety optimum      2.500 s" in stdout
    assert "(c) segments separated     2.750 s" in stdout
    assert "OCP plan 2.900 s = 1.055 x the bound" in stdout
    assert "solve_time_s: 13.3\n" in stdout  # the OCP's and the bound's, rounded
    assert f"bound_path: {out}" in stdout
    code, stdout, _, _ = _run(capsys, "plan", str(SCENARIO), "--method", "oracle", "--json")
    assert code == 0 and json.loads(stdout)["c_separated_s"] == 2.75


@pytest.mark.parametrize(
    "name",
    [
        "sphere_surrogate",
        "sphere_12_5mm_surrogate",
        "iso_force:chest",
        "iso_force[chest, transient]",
        "energy[unconstrained_hand_forearm/edge]",
    ],
)
def test_curves_accepts_the_names_its_table_shows(
    capsys: pytest.CaptureFixture[str], name: str
) -> None:
    code, out, err, _ = _run(capsys, "curves", "--curve", name, "--json")
    assert code == 0, err
    (curve,) = json.loads(out)["curves"]
    # the table's name picks the same curve again
    code, out2, _, _ = _run(capsys, "curves", "--curve", curve["name"], "--json")
    assert code == 0 and json.loads(out2)["curves"][0]["v_safe_m_s"] == curve["v_safe_m_s"]


def test_curves_unknown_name_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err, _ = _run(capsys, "curves", "--curve", "energy[nobody/edge]")
    assert code == 2 and not out and "nobody" in err
    code, _, err, _ = _run(capsys, "curves", "--curve", "bogus")
    assert code == 2 and "energy[<body>/<geometry>]" in err


def test_robots_table_shows_limits(capsys: pytest.CaptureFixture[str]) -> None:
    from safemotion_app.commands.robots import _limits_text

    code, out, _, _ = _run(capsys, "robots")
    assert code == 0 and "limits" in out and "τ " in out
    limits = {
        "q_min": [-2.5, -1.0],
        "q_max": [2.5, 3.75],
        "v_max": [1.0, 2.0],
        "a_max": [10.0, 10.0],
        "tau_max": [5.0, 50.0],
    }
    assert _limits_text(limits) == "q -2.5 to 3.75, v 1-2, a 10, τ 5-50"
    limits["a_max"] = None  # a URDF arm: its scenario gives them
    assert _limits_text(limits) == "q -2.5 to 3.75, v 1-2, a in the scenario, τ 5-50"


def test_make_demo_writes_into_an_ignored_folder() -> None:
    import re
    import subprocess

    makefile = (ROOT / "Makefile").read_text()
    out = re.search(r"^DEMO_OUT := (\S+)$", makefile, re.M)
    assert out is not None and out.group(1).startswith("results/demo/")
    demo = makefile[makefile.index("\ndemo:") :].split("\n\n")[0]
    assert "compare $(DEMO_SCENARIO) --out $(DEMO_OUT)" in demo
    ignored = subprocess.run(
        ["git", "check-ignore", "-q", f"{out.group(1)}/metrics.json"], cwd=ROOT, check=False
    )
    assert ignored.returncode == 0  # a fresh clone stays clean after make demo


class _IpoptLikeOcp:
    """Its solve swallows Ctrl-C the way CasADi's IPOPT interface does (a failed solve)."""

    def solve(self, x0: Any, name: str = "start") -> str:
        import os
        import signal

        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)
        except KeyboardInterrupt:
            return "NonIpopt_Exception_Thrown"
        return "converged"


def test_ctrl_c_during_an_in_process_solve_is_not_a_failed_start() -> None:
    import signal

    import planner.solve

    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        planner.solve._solve_here(_IpoptLikeOcp(), None)  # type: ignore[arg-type]
    assert signal.getsignal(signal.SIGINT) is before


def test_locks_leave_no_lock_file_and_still_exclude(tmp_path: Path) -> None:
    """A lock's file lives only while a command holds it: the last holder removes it, and a
    holder that is not the last (a shared folder lock) leaves it to the others."""
    from safemotion_app.outputs import OutputBusyError, locked_dir, locked_file

    out = tmp_path / "results" / "x"
    folder_lock = out.parent / ".x.lock"
    with locked_file(out / "plan_ocp.npz"):
        file_lock = out / ".plan_ocp.npz.lock"
        assert folder_lock.exists() and file_lock.exists()
        with locked_file(out / "plan_toppra.npz"):
            pass  # released first, while plan_ocp still holds the folder shared
        assert folder_lock.exists()
        with pytest.raises(OutputBusyError), locked_dir(out):
            pass
        with pytest.raises(OutputBusyError), locked_file(out / "plan_ocp.npz"):
            pass
        assert folder_lock.exists() and file_lock.exists()  # a refused writer removes nothing
    assert not folder_lock.exists() and sorted(p.name for p in out.iterdir()) == []
    with locked_dir(out):
        assert folder_lock.read_text().strip() == str(os.getpid())
    assert sorted(p.name for p in out.parent.iterdir()) == ["x"]
