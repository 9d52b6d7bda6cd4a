"""Planner ``between_nodes: refine``: a plan that fails the dense check is solved again with
more nodes, warm-started, until it passes (bounded), and the rounds are in its stats."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from planner.ocp import OcpOptions, TaskOcp
from planner.solve import finer_start, plan_ocp
from safemotion.metrics import evaluate
from safemotion.scenario import load_scenario_dict
from tests.test_planner_ocp import _small


def test_refine_adds_nodes_until_the_dense_check_passes():
    # few nodes, no checks between them and a thin margin: the dense check fails at N = 3
    # (with the knife-edge exposure rule, cone_deg 90: the 3-node plan's tcp swings off the
    # vertical near the waypoints, where the 85° cone no longer counts the edge as exposed)
    data = _small(planner__between_nodes="refine")
    data["pois"][0]["faces"][0]["cone_deg"] = 90.0
    sc = load_scenario_dict(data, "small_refine")
    plan, st = plan_ocp(sc, nodes_per_segment=3, midpoints=False, safety_margin=0.005)
    rounds = st.refine
    assert st.between_nodes == "refine"
    assert rounds[0]["nodes_per_segment"] == 3 and rounds[0]["dense_failures"] == ["safety"]
    assert rounds[-1]["dense_failures"] == [] and len(rounds) <= 3
    assert st.nodes_per_segment == rounds[-1]["nodes_per_segment"] > 3
    assert plan.meta["solver_stats"]["refine"] == rounds
    m = evaluate(sc, plan)
    assert m.unsafe_samples == 0 and m.limit_violations_total == 0


def test_finer_start_is_the_same_trajectory():
    """The warm start of a refinement satisfies the finer OCP's dynamics exactly."""
    sc = load_scenario_dict(_small(), "small")
    fine = TaskOcp(sc, OcpOptions.from_scenario(sc, nodes_per_segment=4, safety=False))
    rng = np.random.default_rng(0)
    n, T = sc.robot.n, 0.8
    t = np.linspace(0.0, T, 3)
    acc = 0.5 * sc.robot.limits.a_max * rng.uniform(-1, 1, size=(2, n))
    q = [sc.waypoint_configuration("1")]
    qd = [np.zeros(n)]
    for a in acc:  # the coarse grid's exact double integrator (h = 0.4 s)
        q.append(q[-1] + 0.4 * qd[-1] + 0.08 * a)
        qd.append(qd[-1] + 0.4 * a)
    coarse = SimpleNamespace(
        t=t, q=np.array(q), qd=np.array(qd), qdd=np.vstack([acc, acc[-1:]]), durations=np.array([T])
    )
    qf, qdf, qddf, Tf = finer_start(coarse, 2)  # type: ignore[arg-type]
    np.testing.assert_array_equal(qf[::2], coarse.q)
    np.testing.assert_allclose(qdf[::2], coarse.qd, atol=1e-12)
    g = np.asarray(fine.g_fun(fine.pack(qf, Tf, qd=qdf, qdd=qddf))).ravel()
    for name, lo, hi in fine.blocks:
        if name.startswith("dynamics"):
            np.testing.assert_allclose(g[lo:hi], 0.0, atol=1e-12)
