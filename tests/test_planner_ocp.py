"""Planner: OCP on a short task passes the checker, is deterministic, and fails loudly.

Small problems only (one or two short segments, few nodes): full sizes live in bench/.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from planner.ocp import OcpOptions, TaskOcp, exposure_table
from planner.solve import plan_ocp
from planner.toppra_baseline import nominal_paths, plan_toppra
from safemotion.exceptions import PlannerError
from safemotion.metrics import evaluate
from safemotion.scenario import load_scenario_dict

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "pick_place_iiwa.yaml"


def _small(**changes: object) -> dict:
    data = yaml.safe_load(SCENARIO.read_text())
    data = copy.deepcopy(data)
    data["task"]["waypoints"][2]["position"] = [0.55, -0.25, 0.33]  # 0.12 m below 1
    data["task"]["sequence"] = [1, 2]
    data["planner"] = {"nodes_per_segment": 6, "multistart": 1, "max_iter": 300}
    for key, value in changes.items():
        block, _, field = key.partition("__")
        data[block][field] = value
    return data


@pytest.fixture(scope="module")
def small():
    return load_scenario_dict(_small(), "small")


@pytest.fixture(scope="module")
def solved(small):
    return plan_ocp(small)


def test_exposure_table(small):
    assert exposure_table(small) == [[["exposed"]]]


def test_ocp_plan_passes_checker(small, solved):
    plan, stats = solved
    m = evaluate(small, plan)
    assert stats.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert m.unsafe_samples == 0
    assert m.max_speed_ratio <= 1.0
    assert m.limit_violations_total == 0
    assert m.max_waypoint_position_error_m <= 1e-4
    assert m.max_waypoint_rotation_error_rad <= 1e-3
    assert max(plan.knot_defect()) < 1e-6


def test_ocp_deterministic(small, solved):
    plan2, _ = plan_ocp(small)
    plan1, _ = solved
    np.testing.assert_array_equal(plan1.t, plan2.t)
    np.testing.assert_array_equal(plan1.q, plan2.q)
    np.testing.assert_array_equal(plan1.qdd, plan2.qdd)


def test_ocp_beats_toppra(small):
    """With the null space free the OCP is faster than toppra on the nominal path (measured:
    0.461 s vs 0.487 s at N = 16). Not at N = 6: the coarse grid's between-node checks then
    cost more (0.510 s) than the null space gains."""
    plan, _ = plan_ocp(small, nodes_per_segment=16)
    _, tst = plan_toppra(small)
    assert plan.duration < tst.T_s


def test_locked_null_space_reproduces_toppra(small):
    """The OCP restricted to toppra's joint path finds toppra's time within 2 % (measured
    0.4915 s vs 0.4869 s). The locked formulation is fragile on this short segment: with 20 IK
    samples and N = 16 IPOPT stopped in Error_In_Step_Computation, with N = 24 at a worse
    point (0.84 s), N = 40 agreed to 1e-4 in 48 s (bench/crosscheck_locked.py)."""
    paths = tuple(nominal_paths(small, 10))
    _, tst = plan_toppra(small, samples=10)
    # CasADi's own derivatives (compiled=False): on this locked NLP they solve faster than
    # the compiled ones (both from a warm C cache)
    opt = OcpOptions.from_scenario(
        small,
        nodes_per_segment=24,
        lock_path=paths,
        tube_radius=0.0,
        orientation_tolerance=0.0,
        compiled=False,
    )
    ocp = TaskOcp(small, opt)
    q0 = paths[0][np.round(np.linspace(0, 10, 25)).astype(int)]
    res = ocp.solve(ocp.pack(q0, np.array([tst.T_s])))
    assert res.success, res.status
    assert abs(res.total_time - tst.T_s) <= 0.02 * tst.T_s, (res.total_time, tst.T_s)


def test_separated_bounds_lie_below_the_optimum():
    """Bounds (c) and (d) on a two-segment cycle (down, up): (c) at least (a) per segment, (d)
    at least (c), and both below the safe optimum of the whole cycle (they relax only the
    coupling of the segments). On the way down the curve binds: the safe segment alone is
    slower than its no-safety optimum and than (a), which takes no time to accelerate."""
    from planner.lower_bound import kinematic_bound, separated_bound

    sc = load_scenario_dict(_small(task__sequence=[1, 2, 1]), "small2")
    assert [sub.segments for sub in map(sc.segment_scenario, range(2))] == [
        [("1", "2")],
        [("2", "1")],
    ]
    a = kinematic_bound(sc)
    c = separated_bound(sc, a["segments_s"])
    assert c is not None and not c["failed_segments"]
    assert all(ci >= ai for ci, ai in zip(c["segments_s"], a["segments_s"], strict=True))
    assert c["optima_s"][1] > 0.0  # moving up: no curve, the joint limits bind
    d = separated_bound(sc, c["segments_s"], safety=True)
    assert d is not None and not d["failed_segments"]
    assert all(di >= ci for di, ci in zip(d["segments_s"], c["segments_s"], strict=True))
    assert d["optima_s"][0] > 1.02 * c["segments_s"][0], (d, c)
    # a segment solved alone from its own start ends in a local optimum, which may be slower
    # than the same segment in the cycle's: started from the cycle too (as the certificate
    # does), no relaxed segment is slower than the cycle's own, and (d) lies below the cycle
    plan, st = plan_ocp(sc)
    d2 = separated_bound(sc, c["segments_s"], safety=True, cycle=plan)
    assert d2 is not None
    for s_i, seg in zip(d2["optima_s"], plan.segments, strict=True):
        assert s_i <= seg.duration + 1e-9, (d2, seg.duration)
    assert c["total_s"] <= d2["total_s"] <= st.T_s + 1e-6, (c, d2, st.T_s)


def test_a_detour_is_solved_first_and_starts_the_cycle():
    """Sequence 1, 2, 1, 2: the detour 1 -> 2 -> 1 is a block (segments 0, 1), solved alone;
    the cycle gets the ``blocks`` start made of its nodes and the line 1 -> 2 from the block's
    end (a feasible start), and keeps the best of its starts: toppra's and the blocks start
    (the minimum-mass branches are left out where a block was solved, BLOCK_STARTS), when every
    start runs to its end. As the planner runs them, a converged start ends the beaten ones, and
    in one process the blocks are left out once the toppra start has converged."""
    from planner.guesses import guess_from_blocks
    from planner.solve import BLOCK_STARTS, detour_blocks

    sc = load_scenario_dict(_small(task__sequence=[1, 2, 1, 2], planner__multistart=2), "detour")
    assert detour_blocks(sc) == [(0, 2)]
    assert detour_blocks(load_scenario_dict(_small(task__sequence=[1, 2, 1]), "x")) == []
    sub = sc.segments_scenario(0, 2)
    assert sub.sequence == ["1", "2", "1"] and sub.segments == [("1", "2"), ("2", "1")]
    assert not sub.is_cycle  # a part of the sequence, not a cycle of its own
    with pytest.raises(IndexError):
        sc.segments_scenario(2, 4)
    block, _ = plan_toppra(sub)
    N = 6
    g = guess_from_blocks(sc, {0: block}, N, "blocks")
    assert g.q.shape == (3 * N + 1, sc.robot.n)
    for j, seg in enumerate(block.segments):
        samples = block.sample(seg.t0 + np.arange(N + 1) * seg.duration / N)[0]
        np.testing.assert_allclose(g.q[j * N : (j + 1) * N + 1], samples, atol=1e-12)
    np.testing.assert_allclose(g.q[3 * N], sc.waypoint_configuration("2"), atol=1e-9)
    _, st = plan_ocp(sc, stop_beaten_starts=False)
    assert [r["segments"] for r in st.blocks] == [["1->2", "2->1"]]
    assert st.blocks[0]["status"] == "Solve_Succeeded"
    starts = {r.guess: r for r in st.starts}
    assert sc.spec.planner.multistart > BLOCK_STARTS
    assert list(starts) == ["toppra", "blocks"], starts
    assert starts["blocks"].feasible, starts
    assert st.T_s == min(r.T_s for r in st.starts if r.feasible)
    _, race = plan_ocp(sc, parallel=False)
    assert [r.guess for r in race.starts] == ["toppra"] and race.starts[0].feasible
    assert race.blocks[0]["status"] == "not needed: a start converged first"
    assert race.T_s == starts["toppra"].T_s


def test_without_a_solved_block_or_a_branch_start_the_starts_made_stand(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """No detour block solved and the minimum-mass branches not made (their IK fails): the
    cycle keeps the start it has, and a start that does not converge is the planner's own
    error, naming the starts."""
    import planner.solve as ps

    sc = load_scenario_dict(_small(task__sequence=[1, 2, 1, 2], planner__multistart=2), "detour")
    real, counts = ps.guesses, []

    def guesses(*args, **kw):
        counts.append(args[3])
        if len(counts) > 1:
            raise RuntimeError("IK did not converge")
        return real(*args, **kw)

    monkeypatch.setattr(ps, "guesses", guesses)
    monkeypatch.setattr(ps, "_solve_block", lambda i, j: (None, {"status": "failed"}))
    with pytest.raises(PlannerError, match="infeasible from all 1 starts"):
        ps.plan_ocp(sc, parallel=False, max_iter=3)
    assert counts == [ps.BLOCK_STARTS, 2]


def test_detour_blocks_solved_in_parallel_give_the_same_plans():
    """Two detours (1 -> 2 -> 1 -> 3 -> 1): the blocks solved in forked processes give the
    sequential run's plans and records, in the order of the blocks."""
    from planner.solve import _solve_blocks, detour_blocks

    sc = load_scenario_dict(_small(task__sequence=[1, 2, 1, 3, 1]), "two detours")
    assert detour_blocks(sc) == [(0, 2), (2, 4)]
    seq, seq_rec = _solve_blocks(sc, {}, parallel=False)
    par, par_rec = _solve_blocks(sc, {}, parallel=True)
    assert sorted(seq) == sorted(par) == [0, 2]
    assert [r["segments"] for r in par_rec] == [["1->2", "2->1"], ["1->3", "3->1"]]
    for i in seq:
        np.testing.assert_array_equal(seq[i].q, par[i].q)
        np.testing.assert_array_equal(seq[i].t, par[i].t)
    assert [r["T_s"] for r in seq_rec] == [r["T_s"] for r in par_rec]


@pytest.mark.parametrize(
    ("changes", "group"),
    [
        (
            {
                "task__waypoints": {
                    1: {"position": [0.55, -0.25, 0.45], "rpy": [3.14159265358979, 0, 0]},
                    2: {"position": [2.5, -0.25, 0.33], "rpy": [3.14159265358979, 0, 0]},
                }
            },
            "waypoint pose",
        ),
        ({"robot__limits": {"tau_scale": 0.01}}, "torque limits"),
    ],
    ids=["unreachable_waypoint", "torque_cannot_hold_gravity"],
)
def test_infeasible_names_group(changes, group, tmp_path):
    sc = load_scenario_dict(_small(**changes), "bad")
    with pytest.raises(PlannerError) as err:
        plan_ocp(sc, max_iter=150)
    assert group in str(err.value)


@pytest.mark.parametrize(
    ("v_scale", "message"),
    [(0.001, "segment durations"), (0.004, "toppra needs more than their cap")],
    ids=["cannot_within_cap", "toppra_cannot_within_cap"],
)
def test_too_slow_for_the_duration_cap_names_segment_durations(monkeypatch, v_scale, message):
    """Joint speed limits at 0.1 %: the task frame cannot cover the segment within its cap
    (a necessary condition, planner.solve.diagnose). At 0.4 % it could, but toppra needs 46.6
    s on the nominal path and IPOPT finds no plan either: the error says so (as a hint; it
    named the waypoint pose before). The 60 s floor of the cap is lowered to 0 (the cap is
    then 10 L / the slowest speed the task allows, 10.1 s here): at the floor the first case
    needs limits of 0.03 %, and toppra, the first start, then took 44 s to retime a segment
    of about ten minutes."""
    import planner.ocp

    monkeypatch.setattr(planner.ocp, "MIN_DURATION_CAP", 0.0)
    sc = load_scenario_dict(_small(robot__limits={"v_scale": v_scale}), "slow")
    with pytest.raises(PlannerError) as err:
        plan_ocp(sc, max_iter=150)
    assert message in str(err.value)


def test_the_stage_ordered_nlp_is_the_same_problem_and_fatrop_solves_it(small):
    """planner.stage_nlp: the same rows, bounds and cost in stage order (TaskOcp's optimum is
    feasible there at the same cost); FATROP on it meets every constraint group near it."""
    from planner.guesses import guesses

    ocp = TaskOcp(small, OcpOptions.from_scenario(small, interval_ratio=1))  # uniform grid
    fat = TaskOcp(small, OcpOptions.from_scenario(small, solver="fatrop", interval_ratio=1))
    stage = fat.stage_nlp
    g = guesses(small, ocp.exposure, ocp.N, 1)[0]
    x0 = ocp.pack(g.q, g.durations)
    np.testing.assert_array_equal(stage.unpack(stage.pack(x0)), x0)
    old_rows, new_rows = stage.rows_of_point_rows
    g_old = np.asarray(ocp.g_fun(x0)).ravel()
    g_new = np.asarray(stage.g_fun(stage.pack(x0))).ravel()
    np.testing.assert_allclose(g_new[new_rows], g_old[old_rows], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(stage.lbg[new_rows], ocp.lbg[old_rows])
    assert sum(stage.nxs) + sum(stage.nus) == stage.nx and len(stage.ngs) == ocp.K

    ref = ocp.solve(x0)
    assert ref.success
    w = stage.pack(ocp.pack(ref.q, ref.durations, qd=ref.qd, qdd=ref.qdd[:-1]))
    gw = np.asarray(stage.g_fun(w)).ravel()
    assert np.max(np.maximum(stage.lbg - gw, gw - stage.ubg)) < 1e-8
    assert np.all((stage.lbx <= w) & (w <= stage.ubx))
    assert abs(float(stage.f_fun(w)) - ref.objective) < 1e-9

    res = fat.solve(x0)
    assert not res.worst_groups(1e-6), res.worst_groups(1e-6)
    assert abs(res.total_time - ref.total_time) < 5e-3 * ref.total_time
    with pytest.raises(PlannerError, match="valid: ipopt, fatrop"):
        TaskOcp(small, OcpOptions.from_scenario(small, solver="snopt"))
    with pytest.raises(PlannerError, match="fatrop runs on the uniform grid"):
        TaskOcp(small, OcpOptions.from_scenario(small, solver="fatrop"))


def test_discretisation_error_refines_the_plan_on_a_finer_grid(small):
    """planner.api.discretisation_error: the OCP at 2 N from the plan, both judged by the
    checker; on this short segment at N = 6 the finer grid is several per cent faster."""
    from planner.api import discretisation_error, make_plan

    plan, _ = make_plan(small, "ocp", quiet=True)
    d = discretisation_error(small, plan)
    assert (d["nodes_per_segment"], d["refined_nodes_per_segment"]) == (6, 12)
    assert d["refined_unsafe_samples"] == 0
    assert 0.01 < d["relative_error"] < 0.2
    assert abs(d["T_s"] / d["T_refined_s"] - 1 - d["relative_error"]) < 1e-12


def test_a_free_mesh_plan_on_its_own_knots_is_an_exact_finer_start(small, solved):
    """planner.guesses.plan_on_grid(on_knots=True): a plan on unequal intervals, each split in
    two, meets the finer OCP's dynamics and interval-length rows exactly (the start of the
    discretisation measurement)."""
    from planner.guesses import plan_on_grid

    plan, _ = solved
    N = 2 * int(small.spec.planner.nodes_per_segment)
    fine = TaskOcp(small, OcpOptions.from_scenario(small, nodes_per_segment=N))
    q, qd, acc, durations, h = plan_on_grid(plan, N, on_knots=True)
    assert h.shape == (N,) and np.ptp(h) > 1e-3  # the plan's mesh is not uniform
    g = np.asarray(fine.g_fun(fine.pack(q, durations, qd=qd, qdd=acc, h=h))).ravel()
    checked = set()
    for name, lo, hi in fine.blocks:
        if name.startswith("dynamics") or name == "interval lengths":
            checked.add(name)
            assert np.all(g[lo:hi] >= fine.lbg[lo:hi] - 1e-9), name
            assert np.all(g[lo:hi] <= fine.ubg[lo:hi] + 1e-9), name
    assert "interval lengths" in checked and len(checked) == 3
    with pytest.raises(PlannerError, match="do not divide"):  # not exact: refused
        plan_on_grid(plan, N + 1, on_knots=True)
    with pytest.raises(PlannerError, match="give all three"):
        fine.pack(q, durations, h=h)


@pytest.fixture(scope="module")
def detour():
    """The pick 1 -> 2 -> 1 as a cycle (the default) and as a one-shot motion."""
    cycle = load_scenario_dict(_small(task__sequence=[1, 2, 1]), "detour")
    once = load_scenario_dict(_small(task__sequence=[1, 2, 1], task__periodic=False), "once")
    return cycle, once


def test_a_cycle_returns_to_its_first_configuration(detour):
    cycle, once = detour
    assert cycle.is_cycle and not once.is_cycle
    ocp = TaskOcp(cycle, OcpOptions.from_scenario(cycle))
    assert "periodic" in [g.name for g in ocp.constraint_groups]
    # the closing waypoint's pose rows are implied by the periodic rows: left out
    labels = [label for label, a, b in ocp.blocks if label == "waypoint pose"]
    (a, b) = [(a, b) for label, a, b in ocp.blocks if label == "waypoint pose"][0]
    assert labels and b - a == 6 * 2  # nodes 0 and N (not 2N)
    plan, _ = plan_ocp(cycle)
    np.testing.assert_allclose(plan.q[-1], plan.q[0], atol=1e-8)
    np.testing.assert_allclose(plan.qd[-1], plan.qd[0], atol=1e-8)
    m = evaluate(cycle, plan)
    assert m.finished and m.unsafe_samples == 0 and m.limit_violations_total == 0
    # the lower bound's cycle part (b), the no-safety optimum, is a cycle too
    relaxed, _ = plan_ocp(cycle, safety=False, start_from=plan)
    np.testing.assert_allclose(relaxed.q[-1], relaxed.q[0], atol=1e-8)
    assert relaxed.t[-1] <= plan.t[-1] + 1e-9
    free = TaskOcp(once, OcpOptions.from_scenario(once))
    assert "periodic" not in [g.name for g in free.constraint_groups]


def test_fatrop_refuses_a_cycle_and_names_the_way_out(detour):
    cycle, _ = detour
    with pytest.raises(PlannerError, match="periodic.*task.periodic: false"):
        TaskOcp(cycle, OcpOptions.from_scenario(cycle, solver="fatrop", interval_ratio=1))


def test_safe_plan_ends_on_the_central_path_and_the_relaxations_at_their_optimum(
    small, solved, monkeypatch
):
    """The safe plan is solved for SAFE_PLAN_BARRIER (IPOPT's mu_target), a little above the
    optimum; the no-safety optimum for the optimum itself (a bound must not end above it)."""
    import planner.solve as ps
    from planner.ocp import SAFE_PLAN_BARRIER, ipopt_options

    assert ipopt_options(OcpOptions.from_scenario(small, barrier_target=2e-6))["mu_target"] == 2e-6
    seen: list[tuple[bool, float]] = []

    class Recording(TaskOcp):
        def __init__(self, scenario, options):
            seen.append((options.safety, options.barrier_target))
            super().__init__(scenario, options)

    monkeypatch.setattr(ps, "TaskOcp", Recording)
    _, at_optimum = ps.plan_ocp(small, barrier_target=0.0)
    ps.plan_ocp(small, safety=False)
    ps.plan_ocp(small)
    assert seen == [(True, 0.0), (False, 0.0), (True, SAFE_PLAN_BARRIER)]
    T, T_opt = solved[1].T_s, at_optimum.T_s
    assert T_opt - 1e-9 <= T <= 1.003 * T_opt, (T, T_opt)
