"""Forked OCP starts die with their parent: a parent killed with SIGKILL (no clean-up runs)
leaves no start solving on under PID 1."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

PARENT = """
import sys, time
from planner.solve import _pool
pool = _pool(2)
jobs = [pool.apply_async(time.sleep, (120,)) for _ in range(2)]
open(sys.argv[1], "w").write(" ".join(str(p.pid) for p in pool._pool))
time.sleep(120)
"""


def _alive(pid: int) -> bool:
    """Running (a zombie that nobody reaped is not running)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
def test_forked_starts_end_with_their_parent(tmp_path: Path) -> None:
    pids_file = tmp_path / "pids"
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(pids_file)])
    try:
        deadline = time.monotonic() + 60
        while not (pids_file.is_file() and pids_file.read_text().strip()):
            assert time.monotonic() < deadline, "the pool did not start"
            assert parent.poll() is None, "the parent ended early"
            time.sleep(0.05)
        workers = [int(p) for p in pids_file.read_text().split()]
        assert len(workers) == 2 and all(_alive(p) for p in workers)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 10
        while any(_alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not [p for p in workers if _alive(p)], "a forked start outlived its parent"
    finally:
        if parent.poll() is None:
            parent.kill()
