"""Benchmark helpers: warm up, time many calls, report median / p95 / p99, save JSON."""

from __future__ import annotations

import contextlib
import json
import platform
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

OUT_DIR = Path(__file__).resolve().parent / "out"
ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def baseline_checkout(rev: str) -> Iterator[tuple[Path, str]]:
    """A detached git worktree of ``rev`` in a new temporary directory, removed afterwards:
    ``(path, commit)``. A process started there with ``python -c`` imports that checkout's
    code (the interpreter puts the working directory first on ``sys.path``), so the same
    environment can run the old and the new code side by side."""

    def git(*args: str) -> str:
        out = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)
        if out.returncode:
            raise SystemExit(f"git {' '.join(args)}: {out.stderr.strip()}")
        return out.stdout.strip()

    commit = git("rev-parse", "--verify", f"{rev}^{{commit}}")
    path = Path(tempfile.mkdtemp(prefix=f"safemotion-baseline-{commit[:8]}-"))
    git("worktree", "add", "--detach", str(path), commit)
    try:
        yield path, commit
    finally:
        git("worktree", "remove", "--force", str(path))


def time_calls(fn: Callable[[], Any], repeats: int, warmup: int = 50) -> dict[str, float]:
    """Time ``fn`` ``repeats`` times after ``warmup`` calls; statistics in microseconds."""
    for _ in range(warmup):
        fn()
    samples = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter_ns()
        fn()
        samples[i] = (time.perf_counter_ns() - t0) / 1e3
    return stats(samples)


def stats(us: np.ndarray) -> dict[str, float]:
    """median, p95, p99, mean, min, max [µs] of samples ``us`` and their number."""
    return {
        "median_us": float(np.median(us)),
        "p95_us": float(np.percentile(us, 95)),
        "p99_us": float(np.percentile(us, 99)),
        "mean_us": float(us.mean()),
        "min_us": float(us.min()),
        "max_us": float(us.max()),
        "repeats": int(us.size),
    }


def machine() -> dict[str, Any]:
    import os

    return {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "cpus": os.cpu_count(),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }


def save(name: str, results: dict[str, Any]) -> Path:
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    path = OUT_DIR / f"{name}.json"
    payload = {"benchmark": name, "machine": machine(), "results": results}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(payload, indent=2))
    tmp.replace(path)
    return path


def report(name: str, stats: dict[str, float], target_us: float | None = None) -> None:
    line = (
        f"{name:<44} median {stats['median_us']:9.1f} us   p95 {stats['p95_us']:9.1f} us"
        f"   p99 {stats['p99_us']:9.1f} us"
    )
    if target_us is not None:
        verdict = "met" if stats["median_us"] <= target_us else "MISSED"
        line += f"   target <= {target_us:g} us: {verdict}"
    print(line, flush=True)
