"""Planner on the trocar scenarios: trocar-consistent initial guesses and toppra path.

Small sizes only (a few nodes per segment); the full OCP runs live in bench/ and results/.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.guesses import guesses
from planner.ocp import exposure_table
from planner.toppra_baseline import plan_toppra
from safemotion.metrics import evaluate
from safemotion.nominal import rcm_of
from safemotion.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.fixture(scope="module")
def ur5():
    return load_scenario(SCENARIOS / "rcm_ur5.yaml")


@pytest.mark.parametrize("name", ["rcm_ur5", "rcm_panda"])
def test_guess_is_trocar_consistent(name):
    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    rcm = rcm_of(sc)
    N = 5
    gs = guesses(sc, exposure_table(sc), N, 2)
    assert [g.name for g in gs][0] == "toppra"  # the nominal path at toppra's timing
    for g in gs:
        assert g.q.shape == (len(sc.segments) * N + 1, sc.robot.n)
        lateral = np.array([np.linalg.norm(rcm.error(q)) for q in g.q])
        assert lateral.max() < 1e-6, (g.name, lateral.max())
        depth = np.array([rcm.depth(q) for q in g.q])
        assert np.all(depth >= sc.trocar.depth_min) and np.all(depth <= sc.trocar.depth_max)
        # the task pose at the waypoint nodes, and a continuous path (no branch jumps)
        for i, (_, b) in enumerate(sc.segments):
            p, R = sc.robot.frame_pose(g.q[(i + 1) * N], sc.task_frame)
            assert np.linalg.norm(p - sc.waypoints[b].translation) < 1e-7
            assert np.linalg.norm(R - sc.waypoints[b].rotation) < 1e-6
        assert np.abs(np.diff(g.q, axis=0)).max() < 0.3
        assert np.all(g.q >= sc.robot.limits.q_min) and np.all(g.q <= sc.robot.limits.q_max)


def test_toppra_path_respects_trocar(ur5):
    rcm = rcm_of(ur5)
    plan, stats = plan_toppra(ur5)
    assert stats.status == "ok"
    # toppra's grid is refined where the 1 ms samples exceed a_max (37 samples, 25 % over,
    # before): every limit holds on the checker's grid
    m = evaluate(ur5, plan)
    assert m.limit_violations_total == 0, m.limit_violations
    dt = np.diff(plan.t)
    # the plan's knots are the 1 ms grid, but for the dwell at rest between the segments
    gap = np.flatnonzero(dt > 1e-3 + 1e-9)
    assert len(gap) == len(plan.segments) - 1
    np.testing.assert_allclose(dt[gap], ur5.spec.task.dwell)
    assert np.all(plan.qd[gap] == 0.0)
    np.testing.assert_allclose(plan.q[gap], plan.q[gap + 1], atol=1e-9)
    lateral = np.array([np.linalg.norm(rcm.error(q)) for q in plan.q])
    assert lateral.max() < 1e-5, lateral.max()
    # it still reaches the waypoints
    for seg in plan.segments:
        k = int(np.argmin(np.abs(plan.t - seg.t1)))
        p, _ = ur5.robot.frame_pose(plan.q[k], ur5.task_frame)
        assert np.linalg.norm(p - ur5.waypoints[seg.end].translation) < 1e-4
