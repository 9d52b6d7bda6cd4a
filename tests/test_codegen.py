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
    assert sorted(p.suffix for p in cache.iterdir() if not p.name.endswith(".lock")) == [
        ".so",
        ".so",
    ]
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
