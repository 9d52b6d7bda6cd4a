"""Planner ``between_nodes: refine``: a plan that fails the dense check is solved again with
more nodes, warm-started, until it passes (bounded), and the rounds are in its stats."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from planner.ocp import OcpOptions, TaskOcp
from planner.solve import finer_start, plan_ocp
from safemotion.exceptions import PlannerError
from safemotion.metrics import evaluate
from safemotion.scenario import load_scenario_dict
from tests.test_planner_ocp import _small


def test_refine_adds_nodes_until_the_dense_check_passes():
    # few nodes, no checks between them and a thin margin: the dense check fails at N = 3
    # (with the knife-edge exposure rule, cone_deg 90: the 3-node plan's tcp swings off the
    # vertical near the waypoints, where the 85° cone no longer counts the edge as exposed)
    # (the uniform grid: free interval lengths without checks between the nodes put the
    # nodes off the curve's worst points and need more rounds than the two allowed here,
    # 1.02 x the safe speed at N = 12)
    data = _small(planner__between_nodes="refine", planner__interval_ratio=1.0)
    data["pois"][0]["faces"][0]["cone_deg"] = 90.0
    sc = load_scenario_dict(data, "small_refine")
    # IPOPT's adaptive barrier rule: from the monotone default, the N = 3 problem ends in
    # another local optimum whose dense check happens to pass, and refine has nothing to do
    adaptive = (("mu_strategy", "adaptive"),)
    plan, st = plan_ocp(
        sc, nodes_per_segment=3, midpoints=False, safety_margin=0.005, ipopt_options=adaptive
    )
    rounds = st.refine
    assert st.between_nodes == "refine"
    assert rounds[0]["nodes_per_segment"] == 3 and rounds[0]["dense_failures"] == ["safety"]
    assert rounds[-1]["dense_failures"] == [] and len(rounds) <= 3
    assert st.nodes_per_segment == rounds[-1]["nodes_per_segment"] > 3
    assert plan.meta["solver_stats"]["refine"] == rounds
    m = evaluate(sc, plan)
    assert m.unsafe_samples == 0 and m.limit_violations_total == 0


def test_finer_start_is_the_same_trajectory():
    """The warm start of a refinement satisfies the finer OCP's dynamics exactly, on a free
    mesh from unequal coarse intervals (0.3 and 0.5 s), its interval lengths too."""
    sc = load_scenario_dict(_small(), "small")
    fine = TaskOcp(sc, OcpOptions.from_scenario(sc, nodes_per_segment=4, safety=False))
    assert fine.free_mesh
    rng = np.random.default_rng(0)
    n, T = sc.robot.n, 0.8
    t = np.array([0.0, 0.3, T])
    acc = 0.5 * sc.robot.limits.a_max * rng.uniform(-1, 1, size=(2, n))
    q = [sc.waypoint_configuration("1")]
    qd = [np.zeros(n)]
    for h, a in zip(np.diff(t), acc, strict=True):  # the coarse grid's exact double integrator
        q.append(q[-1] + h * qd[-1] + 0.5 * h**2 * a)
        qd.append(qd[-1] + h * a)
    coarse = SimpleNamespace(
        t=t, q=np.array(q), qd=np.array(qd), qdd=np.vstack([acc, acc[-1:]]), durations=np.array([T])
    )
    qf, qdf, qddf, Tf, hf = finer_start(coarse, 2)  # type: ignore[arg-type]
    np.testing.assert_array_equal(qf[::2], coarse.q)
    np.testing.assert_allclose(qdf[::2], coarse.qd, atol=1e-12)
    np.testing.assert_allclose(hf, [0.15, 0.15, 0.25, 0.25])
    x0 = fine.pack(qf, Tf, qd=qdf, qdd=qddf, h=hf)
    g = np.asarray(fine.g_fun(x0)).ravel()
    names = set()
    for name, lo, hi in fine.blocks:
        if name.startswith("dynamics") or name == "interval lengths":
            names.add(name.split()[0])
            assert np.all(g[lo:hi] >= fine.lbg[lo:hi] - 1e-12), name
            assert np.all(g[lo:hi] <= fine.ubg[lo:hi] + 1e-12), name
    assert names == {"dynamics", "interval"}
    with pytest.raises(PlannerError, match="uniform-grid"):
        uniform = TaskOcp(
            sc, OcpOptions.from_scenario(sc, nodes_per_segment=4, safety=False, interval_ratio=1.0)
        )
        uniform.pack(qf, Tf, qd=qdf, qdd=qddf, h=hf)
