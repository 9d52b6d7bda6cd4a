"""The OCP's progress lines name the problem they belong to (planner.progress): nested labels,
inherited by forked start processes, read by the iteration monitor's lines."""

from __future__ import annotations

import multiprocessing as mp

import numpy as np
import pytest

from planner.budget import IterationMonitor, SharedCaps
from planner.progress import current, problem, say, unless_named


def test_labels_nest_and_unwind() -> None:
    assert current() == "cycle" and current("no-safety cycle") == "no-safety cycle"
    with problem("bound (d) segment 3->1") as outer:
        assert outer == current() == "bound (d) segment 3->1"
        with unless_named("cycle"):  # a caller named the problem already: kept
            assert current() == "bound (d) segment 3->1"
        with problem("detour 1->2->1"):
            assert current() == "bound (d) segment 3->1 / detour 1->2->1"
        assert current() == "bound (d) segment 3->1"
    with unless_named("no-safety cycle"):
        assert current() == "no-safety cycle"
    with pytest.raises(RuntimeError), problem("discretisation N=40"):
        raise RuntimeError
    assert current() == "cycle"


def _label(_: int) -> str:
    return current()


def test_forked_start_processes_inherit_the_label() -> None:
    if "fork" not in mp.get_all_start_methods():
        pytest.skip("no fork on this platform")
    with problem("cycle / detour 1->3->1"), mp.get_context("fork").Pool(1) as pool:
        assert pool.map(_label, [0]) == ["cycle / detour 1->3->1"]


def test_the_monitor_line_names_the_problem(capsys: pytest.CaptureFixture[str]) -> None:
    mon = IterationMonitor(2, 1, np.zeros(1), np.zeros(1), SharedCaps(), -1.0, verbose=True)
    with problem("bound (c) segment 1->2"):
        mon.begin("toppra")
    args = [np.zeros(2), 1.0, np.zeros(1), np.zeros(2), np.ones(1), np.zeros(0)]
    assert mon.eval(args)[0] == 1  # past its time limit: stops, and says so
    err = capsys.readouterr().err
    assert err.startswith("  [ocp] bound (c) segment 1->2: start toppra     iter     1"), err
    assert "stopping: time limit" in err


def test_say_writes_one_line_on_stderr_unless_quiet(capsys: pytest.CaptureFixture[str]) -> None:
    say("  [bound (a)] kinematic safety bound")
    say("not this one", verbose=False)
    assert capsys.readouterr() == ("", "  [bound (a)] kinematic safety bound\n")
