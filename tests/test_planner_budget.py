"""The OCP's per-start budget (planner.budget): a time limit, a divergence test, the
patience that ends the other starts once one has converged and the end of a beaten start; one
progress line per start."""

from __future__ import annotations

import numpy as np
import pytest
from test_planner_ocp import _small

import planner.budget as budget
from planner.budget import IterationMonitor, SharedCaps
from planner.solve import plan_ocp
from safemotion.exceptions import PlannerError
from safemotion.scenario import load_scenario_dict


def _two_starts():
    data = _small()
    data["planner"]["multistart"] = 2
    return load_scenario_dict(data, "small")


def _monitor(caps: SharedCaps, limit: float = 60.0, beaten: bool = False) -> IterationMonitor:
    return IterationMonitor(2, 1, np.zeros(1), np.zeros(1), caps, limit, False, beaten)


def _iterate(mon: IterationMonitor, lam_g: float = 1.0, f: float = 1.0) -> int:
    return mon.eval([np.zeros(2), f, np.zeros(1), np.zeros(2), np.array([lam_g]), np.zeros(0)])[0]


def test_monitor_stops_a_diverging_start_and_names_why() -> None:
    mon = _monitor(SharedCaps())
    assert _iterate(mon) == 0 and mon.stop_reason is None
    assert _iterate(mon, lam_g=1e19) == 0  # large multipliers occur in converging solves
    assert _iterate(mon, lam_g=float("inf")) == 1
    assert mon.stop_reason is not None and "diverged" in mon.stop_reason
    mon.begin("next")
    assert _iterate(mon, f=float("nan")) == 1 and "non-finite" in str(mon.stop_reason)


def test_monitor_stops_at_the_shared_iteration_cap() -> None:
    caps = SharedCaps()
    mon = _monitor(caps)
    assert all(_iterate(mon) == 0 for _ in range(150))
    # another start converged after 30 iterations: patience 4 -> 120, floor 100 -> 120
    caps.set_after_converged(30, 1.0, 4.0, t0=1e18, objective=-np.inf)
    mon.begin("other")
    results = [_iterate(mon) for _ in range(130)]
    assert results.index(1) == 119  # the 120th iteration stops
    assert "patience" in str(mon.stop_reason)


def test_monitor_ends_a_beaten_start_only_when_asked() -> None:
    caps = SharedCaps()
    caps.set_after_converged(1000, 1.0, 4.0, t0=1e18, objective=2.0)
    for beaten, stops in ((False, False), (True, True)):
        mon = _monitor(caps, beaten=beaten)
        assert _iterate(mon, f=1.9) == 0  # below the converged objective: it may still win
        assert _iterate(mon, f=2.0) == int(stops)
        if stops:
            assert "beaten: cost 2.0000 not below a converged start's 2.0000" in str(
                mon.stop_reason
            )


def test_a_beaten_start_ends_and_the_plan_keeps_the_converged_one() -> None:
    plan, st = plan_ocp(_two_starts(), parallel=False)
    first, second = st.starts
    assert first.feasible and not second.feasible
    assert second.status.startswith("stopped: beaten")
    assert st.T_s == pytest.approx(first.T_s)


def test_patience_ends_the_other_start_and_the_plan_keeps_the_converged_one(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(budget, "MIN_PATIENCE_ITERATIONS", 1)
    monkeypatch.setattr(budget, "MIN_PATIENCE_S", 0.0)
    plan, st = plan_ocp(
        _two_starts(), parallel=False, start_patience=0.2, verbose=True, stop_beaten_starts=False
    )
    first, second = st.starts
    assert first.feasible and not second.feasible
    assert second.status.startswith("stopped: patience")
    assert second.iterations <= max(1, int(0.2 * first.iterations)) + 1
    assert st.T_s == pytest.approx(first.T_s)
    err = capsys.readouterr().err
    assert f"start {second.guess}" in err and "stopped: patience" in err  # one line per start


def test_time_limit_ends_every_start_with_a_diagnosis() -> None:
    with pytest.raises(PlannerError, match="infeasible from all 2 starts") as err:
        plan_ocp(_two_starts(), parallel=False, start_time_limit_s=1e-3)
    for start in ("toppra", "min_mass"):
        assert f"{start}: stopped: time limit" in str(err.value)


def test_budget_is_scenario_settable_and_validated() -> None:
    from planner.ocp import OcpOptions
    from safemotion.exceptions import ScenarioError

    data = _small()
    data["planner"].update(start_time_limit_s=30.0, start_patience=2.5)
    opt = OcpOptions.from_scenario(load_scenario_dict(data, "small"))
    assert (opt.start_time_limit_s, opt.start_patience) == (30.0, 2.5)
    data["planner"]["start_patience"] = 0.5
    with pytest.raises(ScenarioError, match="planner.start_patience"):
        load_scenario_dict(data, "small")


def test_duration_caps_come_from_the_scenario_and_a_binding_cap_is_diagnosed() -> None:
    import planner.ocp as ocp_module
    import planner.solve as solve_module
    from planner.ocp import duration_caps

    sc = _two_starts()
    assert np.all(duration_caps(sc) >= ocp_module.MIN_DURATION_CAP)
    slow = _small()
    slow["task"]["nominal_speed"] = 1e-3  # 0.12 m at 1 mm/s: 120 s, times 10
    np.testing.assert_allclose(duration_caps(load_scenario_dict(slow, "slow")), [1200.0], rtol=1e-6)
    # a solution at its cap is named, not returned as an optimum
    from types import SimpleNamespace

    two = load_scenario_dict(slow, "slow")
    ocp = SimpleNamespace(duration_caps=duration_caps(two))
    at_cap = SimpleNamespace(durations=np.array([1200.0]))
    below = SimpleNamespace(durations=np.array([1100.0]))
    assert solve_module._capped(two, at_cap, ocp) == two.segment_names()
    assert solve_module._capped(two, below, ocp) == []
    assert solve_module._capped(two, below, ocp, tol=0.1) == two.segment_names()
