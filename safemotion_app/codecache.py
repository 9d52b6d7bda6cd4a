"""The C code of a scenario's OCPs compiled ahead of their solves, in the background.

On a robot the code cache has not seen, the OCP's point functions (:mod:`planner.compiled`)
must be compiled before the first solve, and the no-safety ones before the lower bound. The
cycle, its detours, every segment problem of the bound and the cycle at 2N share these
sources (their points differ only in parameters), so two builds cover them all: the whole
cycle with and without safety. :func:`compile_ahead` runs them in a forked process while the
caller does other work (``compare``: the local scheme's simulations and the tracking runs, on
one core each); a solve that needs a library still being compiled waits for it (its lock in
the code cache, :mod:`safemotion.codegen`) instead of compiling it again. With a warm cache
the process only builds the two problems (seconds) and finds every library there.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Sequence
from multiprocessing.process import BaseProcess
from typing import Any

from safemotion.scenario import Scenario

__all__ = ["compile_ahead", "finish"]


def _exit(signum: int, frame: Any) -> None:
    sys.exit(1)


def _build(scenario: Scenario, safety: Sequence[bool]) -> None:
    from planner.api import with_control_margin
    from planner.ocp import OcpOptions, TaskOcp
    from safemotion import codegen

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the parent ends this process
    signal.signal(signal.SIGTERM, _exit)  # ... and its compilers with it (codegen's finally)
    codegen.set_workers(1)  # one compiler: the caller's work keeps a core
    margin = float(scenario.spec.planner.control_margin)
    planned = with_control_margin(scenario, margin) if margin else scenario  # as make_plan
    for s in safety:
        try:
            TaskOcp(planned, OcpOptions.from_scenario(planned, safety=s))
        except Exception:  # noqa: BLE001 - the caller's own build reports it
            return


def compile_ahead(scenario: Scenario, safety: Sequence[bool] = (True, False)) -> BaseProcess | None:
    """Start compiling the point functions of ``scenario``'s OCPs (with safety, then without,
    as listed in ``safety``) in a forked daemon process; None where there is no fork or only
    one core (then the solves compile what they need themselves). The caller joins or
    terminates the process when it no longer needs it (:func:`finish`)."""
    if "fork" not in mp.get_all_start_methods() or (os.cpu_count() or 1) < 2:
        return None
    proc = mp.get_context("fork").Process(
        target=_build, args=(scenario, tuple(safety)), name="compile_ahead", daemon=True
    )
    proc.start()
    return proc


def finish(proc: BaseProcess | None) -> None:
    """End a :func:`compile_ahead` process (SIGTERM: its running compilers are killed and
    their partial libraries removed) and wait for it."""
    if proc is None:
        return
    if proc.is_alive():
        proc.terminate()
    proc.join()
