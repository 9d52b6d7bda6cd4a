"""Run the command line in-process for tests: exit code, stdout, stderr, wall time."""

from __future__ import annotations

import time

import pytest

from safemotion_app.cli import main


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str, float]:
    """``main(argv)``'s exit code, what it printed (stdout, stderr) and its wall time [s]."""
    t0 = time.perf_counter()
    code = main(list(argv))
    elapsed = time.perf_counter() - t0
    out, err = capsys.readouterr()
    return code, out, err, elapsed
