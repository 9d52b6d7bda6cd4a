"""``safemotion.codegen``: libraries compiled in parallel into the code cache, each compilation
announced on stderr, a cached library reused silently, a library another process is
compiling waited for (not compiled twice), a failed compilation reported with nothing left
behind. Tiny functions: each compiles in well under a second."""

from __future__ import annotations

import fcntl
import os
import shutil
import threading
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from safemotion.codegen import cache_dir, compile_functions, compile_libraries, set_progress
from safemotion.exceptions import SafemotionError


def _functions(tag: str) -> list[ca.Function]:
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p")
    f = ca.Function(f"cg_{tag}_f", [x, p], [ca.sin(x[0]) * x[1] + p * x[2] ** 2])
    g = ca.Function(f"cg_{tag}_g", [x], [ca.vertcat(ca.exp(x[0] - x[1]), x[2] * x[0])])
    return [f, g]


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    d = tmp_path / "code"
    monkeypatch.setenv("SAFEMOTION_CODE_CACHE", str(d))
    set_progress(True)  # a command run in-process with --json before may have turned it off
    return d


def test_compiled_in_parallel_into_the_cache_and_reused(
    cache: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fs = _functions("par")
    compiled = compile_functions(fs)
    err = capsys.readouterr().err
    assert cache_dir() == str(cache)
    for f in fs:
        assert f"[cc] compiling {f.name()} (" in err and f"[cc] {f.name()}: compiled in" in err
    assert "2 libraries in" in err
    assert sorted(p.suffix for p in cache.iterdir()) == [".so", ".so"]  # no lock files left
    x, p = np.array([0.3, -1.2, 0.7]), 2.5
    for f, c in zip(fs, compiled, strict=True):
        args = [x, p][: f.n_in()]
        np.testing.assert_allclose(np.asarray(c(*args)), np.asarray(f(*args)), rtol=1e-14)
    # the second time: the cached libraries, nothing compiled, nothing said
    again = compile_libraries([[f] for f in fs])
    assert capsys.readouterr().err == ""
    assert all(Path(lib).parent == cache for lib in again)


def test_a_library_being_compiled_elsewhere_is_waited_for(
    cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    fs = _functions("wait")[:1]
    # where the library goes: compiled once in another cache
    monkeypatch.setenv("SAFEMOTION_CODE_CACHE", str(tmp_path / "elsewhere"))
    (built,) = compile_libraries([fs])
    monkeypatch.setenv("SAFEMOTION_CODE_CACHE", str(cache))
    cache.mkdir()
    target = cache / Path(built).name
    capsys.readouterr()
    # "another process" compiling it: its lock held (flock: per open file, so held here too)
    fd = os.open(str(target) + ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX)
    out: list[str] = []
    worker = threading.Thread(target=lambda: out.extend(compile_libraries([fs])))
    worker.start()
    time.sleep(0.5)
    assert worker.is_alive()  # waiting, not compiling its own copy
    shutil.copy(built, target)  # the other process finishes: library in place, lock released
    os.close(fd)
    worker.join(10)
    assert not worker.is_alive() and out == [str(target)]
    err = capsys.readouterr().err
    assert "waiting for cg_wait_f: another process is compiling it" in err
    assert "compiling cg_wait_f (" not in err


def test_a_failed_compilation_raises_and_leaves_nothing(
    cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cc = tmp_path / "broken-cc"
    cc.write_text("#!/bin/sh\necho 'broken-cc: no such luck' >&2\nexit 3\n")
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    with pytest.raises(SafemotionError, match="compiling cg_fail_f failed: broken-cc: no such"):
        compile_functions(_functions("fail")[:1])
    assert [p.name for p in cache.iterdir() if not p.name.endswith(".lock")] == []


def test_progress_can_be_turned_off(cache: Path, capsys: pytest.CaptureFixture[str]) -> None:
    set_progress(False)
    try:
        compile_functions(_functions("quiet")[:1])
    finally:
        set_progress(True)
    assert capsys.readouterr().err == "" and any(p.suffix == ".so" for p in cache.iterdir())


# ----------------------------------------------------------------------------------------
# safemotion_app.codecache: the OCP's code compiled ahead, in a forked process
# ----------------------------------------------------------------------------------------


def test_compile_ahead_builds_the_planned_problems_in_another_process(
    cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import json
    import multiprocessing as mp

    import planner.ocp
    import safemotion_app.codecache
    from planner.api import with_control_margin
    from safemotion.scenario import load_scenario

    if "fork" not in mp.get_all_start_methods() or (os.cpu_count() or 1) < 2:
        pytest.skip("compile_ahead forks, and only with two cores or more")
    record = tmp_path / "built.jsonl"

    class Recorder:  # TaskOcp as the child sees it: records, then compiles a real library
        def __init__(self, scenario: object, opt: object) -> None:
            import safemotion.codegen as cg

            compile_functions(_functions("ahead")[:1])
            with record.open("a") as fh:
                line = {
                    "pid": os.getpid(),
                    "safety": opt.safety,  # type: ignore[attr-defined]
                    "v_max": list(scenario.robot.limits.v_max),  # type: ignore[attr-defined]
                    "workers": cg._WORKERS[0],
                }
                fh.write(json.dumps(line) + "\n")

    monkeypatch.setattr(planner.ocp, "TaskOcp", Recorder)
    sc = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "pick_place_iiwa.yaml")
    proc = safemotion_app.codecache.compile_ahead(sc, (True, False))
    assert proc is not None
    proc.join(60)
    assert proc.exitcode == 0
    rows = [json.loads(line) for line in record.read_text().splitlines()]
    assert [r["safety"] for r in rows] == [True, False]
    assert all(r["pid"] != os.getpid() and r["workers"] == 1 for r in rows)
    planned = with_control_margin(sc, float(sc.spec.planner.control_margin))
    np.testing.assert_allclose(rows[0]["v_max"], planned.robot.limits.v_max, rtol=1e-15)
    assert any(p.suffix == ".so" for p in cache.iterdir())  # in the shared code cache


def test_finish_ends_compile_ahead_and_its_compiler(
    cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import multiprocessing as mp

    import planner.ocp
    import safemotion_app.codecache
    from safemotion.scenario import load_scenario

    if "fork" not in mp.get_all_start_methods() or (os.cpu_count() or 1) < 2:
        pytest.skip("compile_ahead forks, and only with two cores or more")
    pidfile = tmp_path / "cc.pid"
    slow = tmp_path / "slow-cc"
    slow.write_text(f"#!/bin/sh\necho $$ > {pidfile}\nexec sleep 60\n")
    slow.chmod(0o755)
    monkeypatch.setenv("CC", str(slow))

    class Slow:
        def __init__(self, scenario: object, opt: object) -> None:
            compile_functions(_functions("slow")[:1])

    monkeypatch.setattr(planner.ocp, "TaskOcp", Slow)
    sc = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "pick_place_iiwa.yaml")
    proc = safemotion_app.codecache.compile_ahead(sc, (True,))
    assert proc is not None
    deadline = time.time() + 30
    while not pidfile.exists() and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(0.2)
    cc_pid = int(pidfile.read_text())
    t0 = time.perf_counter()
    safemotion_app.codecache.finish(proc)
    assert not proc.is_alive() and time.perf_counter() - t0 < 5
    with pytest.raises(ProcessLookupError):  # the compiler ended with it
        for _ in range(50):
            os.kill(cc_pid, 0)
            time.sleep(0.05)
    assert [p.name for p in cache.iterdir() if not p.name.endswith(".lock")] == []


def test_a_long_compilation_says_it_is_still_running(
    cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import safemotion.codegen as cg

    slow = tmp_path / "slow-cc"  # sleeps, then compiles with the real compiler
    real = shutil.which("cc") or shutil.which("gcc")
    slow.write_text(f'#!/bin/sh\nsleep 1\nexec {real} "$@"\n')
    slow.chmod(0o755)
    monkeypatch.setenv("CC", str(slow))
    monkeypatch.setattr(cg, "PROGRESS_EVERY_S", 0.3)
    (f,) = compile_functions(_functions("long")[:1])
    err = capsys.readouterr().err
    assert "[cc] still compiling cg_long_f (" in err, err
    assert float(f(np.array([0.1, 0.2, 0.3]), 1.0)) == pytest.approx(
        np.sin(0.1) * 0.2 + 0.09, rel=1e-14
    )
