"""Goal search (paper 1, eq. 13-15): one test per joint-limit case of Fig. 3, on constructed
situations; and the friction experiment of sec. III-A/B."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from qpctrl.local.impedance import CartesianImpedance
from qpctrl.local.massmin import GoalSearch, SearchConfig
from qpctrl.local.scheme import hold_minimising
from safemotion.reflected_mass import ReflectedMass
from safemotion.scenario import load_scenario
from safemotion.selfmotion import trace_self_motion

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "pick_place_iiwa.yaml"
U = np.array([0.0, 0.0, -1.0])
WIDE = 10.0


@pytest.fixture(scope="module")
def landscape():
    """The self-motion at waypoint 2 (tcp z = 0.15 m) and m_u in -z0 along it.

    Elbow up (the start, dq3 ~ 0) is a local maximum (~6.8 kg); minima (~5.5 kg) at
    dq3 ~ +1.55 and ~ -1.56 rad.
    """
    sc = load_scenario(SCENARIO)
    robot = sc.robot
    q0 = sc.waypoint_configuration("2")
    sm = trace_self_motion(robot, q0, U, step=0.01)
    rm = ReflectedMass(robot)
    target = pin.SE3(*robot.frame_pose(q0, "tcp")[::-1])
    return robot, rm, sm, target


def _at(sm, dq3: float) -> np.ndarray:
    """Configuration of the traced loop nearest to dq3 (wrapped onto [0, 2π))."""
    x = np.mod(dq3, 2 * np.pi)
    return sm.q[int(np.argmin(np.abs(sm.dq3 - x)))].copy()


def _search(robot, rm, q3_lo: float, q3_hi: float) -> GoalSearch:
    gs = GoalSearch(robot, "tcp", "tcp", rm, SearchConfig(step=0.01, dq_max=0.3))
    lo = np.full(robot.n, -WIDE)
    hi = np.full(robot.n, WIDE)
    lo[2], hi[2] = q3_lo, q3_hi
    gs.ev.set_bounds(lo, hi)
    return gs


def _run(gs: GoalSearch, q: np.ndarray, target: pin.SE3) -> np.ndarray:
    gs.restart(q, U, target)
    for _ in range(3000):
        if gs.state.terminated:
            break
        gs.iterate(target, max_iter=10)
    assert gs.state.terminated
    return gs.goal


def _min_mass(sm, lo: float, hi: float) -> float:
    sel = (sm.dq3 > lo) & (sm.dq3 < hi)
    return float(sm.m_u[sel].min())


def _pose_ok(robot, q: np.ndarray, target: pin.SE3) -> None:
    p = robot.frame_pose(q, "tcp")[0]
    assert np.linalg.norm(p - target.translation) < 1e-6


def test_landscape_is_the_papers(landscape) -> None:
    robot, rm, sm, target = landscape
    m_start = sm.m_u[0]
    assert m_start > 6.5 and _min_mass(sm, 1.0, 2.0) < 5.6 and _min_mass(sm, 4.2, 5.2) < 5.6


def test_case1_unconstrained_descent_reaches_the_minimum(landscape) -> None:
    robot, rm, sm, target = landscape
    q3_0 = sm.q[0, 2]
    gs = _search(robot, rm, -WIDE, WIDE)
    goal = _run(gs, _at(sm, 0.6), target)
    assert gs.state.cases == [1]
    assert abs(goal[2] - q3_0 - 1.55) < 0.1
    assert gs.goal_mass < _min_mass(sm, 1.0, 2.0) + 0.01
    _pose_ok(robot, goal, target)


def test_case2_minimum_beyond_the_bound_goal_on_the_bound(landscape) -> None:
    robot, rm, sm, target = landscape
    q3_0 = sm.q[0, 2]
    gs = _search(robot, rm, -WIDE, q3_0 + 1.0)
    q = _at(sm, 0.6)
    m_start = rm.mass(q, "tcp", U)
    goal = _run(gs, q, target)
    assert gs.state.cases == [2]
    assert q3_0 + 1.0 - 0.02 < goal[2] <= q3_0 + 1.0
    assert gs.goal_mass < m_start


def test_case3_start_outside_descent_outward_reverses_to_the_bound(landscape) -> None:
    robot, rm, sm, target = landscape
    q3_0 = sm.q[0, 2]
    gs = _search(robot, rm, -WIDE, q3_0 + 1.0)
    q = _at(sm, 1.2)  # violates q3 <= q3_0 + 1; the minimum (+1.55) lies further out
    m_start = rm.mass(q, "tcp", U)
    goal = _run(gs, q, target)
    assert gs.state.cases[0] == 3 and 5 not in gs.state.cases
    assert q3_0 + 1.0 - 0.02 < goal[2] <= q3_0 + 1.0
    assert gs.goal_mass > m_start  # back inside costs mass: the bound wins


def test_case4_start_outside_descent_inward_follows_the_gradient(landscape) -> None:
    robot, rm, sm, target = landscape
    q3_0 = sm.q[0, 2]
    gs = _search(robot, rm, q3_0 + 0.8, WIDE)
    goal = _run(gs, _at(sm, 0.6), target)  # violates q3 >= q3_0 + 0.8; descent is +q3
    assert gs.state.cases[0] == 4
    assert abs(goal[2] - q3_0 - 1.55) < 0.1
    assert gs.goal_mass < _min_mass(sm, 1.0, 2.0) + 0.01


def test_case5_bound_next_to_a_maximum_reverses_past_it(landscape) -> None:
    robot, rm, sm, target = landscape
    q3_0 = sm.q[0, 2]
    gs = _search(robot, rm, -WIDE, q3_0 + 0.25)
    q = _at(sm, 0.08)  # just past the elbow-up maximum, descending toward the bound
    goal = _run(gs, q, target)
    assert 5 in gs.state.cases
    assert abs(goal[2] - q3_0 + 1.56) < 0.15  # the minimum on the other side
    assert gs.goal_mass < _min_mass(sm, 4.2, 5.2) + 0.01
    _pose_ok(robot, goal, target)


def test_search_respects_the_iteration_cap(landscape) -> None:
    robot, rm, sm, target = landscape
    gs = GoalSearch(robot, "tcp", "tcp", rm, SearchConfig(max_iter=3))
    gs.restart(_at(sm, 0.6), U, target)
    before = gs.state.iterations
    gs.iterate(target)
    assert gs.state.iterations - before <= 3


def _hold_with(
    robot, rm, variant: str, q0: np.ndarray, seconds: float, friction: bool = True
) -> np.ndarray:
    """Hold the tcp pose of q0 (friction in the simulation or not); minimise m_u in -z0."""
    return hold_minimising(robot, rm, variant, q0, U, seconds, friction)


def test_friction_stalls_the_gradient_scheme_but_not_the_potential(landscape) -> None:
    robot, rm, sm, target = landscape
    top = max((e for e in sm.extrema if e.kind == "max" and e.reachable), key=lambda e: e.m_u_kg)
    q0 = np.mod(top.q + np.pi, 2 * np.pi) - np.pi  # revolute joints into their range
    m0 = rm.mass(q0, "tcp", U)
    m_min = min(e.m_u_kg for e in sm.extrema if e.kind == "min" and e.reachable)
    q_grad = _hold_with(robot, rm, "gradient", q0, 1.5)
    q_pot = _hold_with(robot, rm, "potential", q0, 1.5)
    m_grad, m_pot = rm.mass(q_grad, "tcp", U), rm.mass(q_pot, "tcp", U)
    assert abs(q_grad[2] - q0[2]) < 0.05 and m_grad > m0 - 0.05  # stuck at the maximum
    assert abs(q_pot[2] - q0[2]) > 1.0 and m_pot < m_min + 0.1  # reached the next minimum


def test_near_the_maximum_friction_is_what_stalls_the_gradient_scheme(landscape) -> None:
    """Started slightly off the maximum, the gradient scheme descends without friction and
    hardly moves with it (the paper's observation on the LWR, sec. III-A)."""
    robot, rm, sm, target = landscape
    top = max((e for e in sm.extrema if e.kind == "max" and e.reachable), key=lambda e: e.m_u_kg)
    q0 = np.mod(sm.q[(top.index + 15) % len(sm.q)] + np.pi, 2 * np.pi) - np.pi
    m0 = rm.mass(q0, "tcp", U)
    m_free = rm.mass(_hold_with(robot, rm, "gradient", q0, 1.5, friction=False), "tcp", U)
    m_fric = rm.mass(_hold_with(robot, rm, "gradient", q0, 1.5, friction=True), "tcp", U)
    assert m0 - m_free > 0.2  # descends toward the minimum without friction
    assert m0 - m_fric < 0.05  # stalls with friction


def test_fast_null_space_pair_and_pseudo_inverse_match_the_svd() -> None:
    """The SVD-free w, w⊥ (eq. 16) and J⁺ of the goal searches equal the SVD reference."""
    from qpctrl.local.massmin import _kernel_and_correction, _pair_and_correction
    from safemotion.robots import load_robot
    from safemotion.selfmotion import null_space_pair

    rng = np.random.default_rng(3)
    robot = load_robot("iiwa14_linear_axis")
    for _ in range(5):
        J = robot.frame_jacobian(robot.random_configuration(rng, 0.3), robot.tcp_frame)
        e = rng.normal(size=6)
        w, wp, corr = _pair_and_correction(J, e, 0, 3, np.array([1, 2, 4, 5, 6, 7]))
        w_ref, wp_ref = null_space_pair(J, 0)
        assert np.allclose(w, w_ref) or np.allclose(w, -w_ref)  # the search ignores w's sign
        assert np.allclose(wp, wp_ref)
        assert np.allclose(corr, np.linalg.pinv(J) @ e)
    arm = load_robot("iiwa14")
    J = arm.frame_jacobian(arm.q_home + 0.2, arm.tcp_frame)
    w, corr, Jpinv = _kernel_and_correction(J, e, 2, np.array([0, 1, 3, 4, 5, 6]))
    assert np.allclose(J @ w, 0.0, atol=1e-12) and w[2] > 0
    assert np.allclose(Jpinv, np.linalg.pinv(J)) and np.allclose(corr, Jpinv @ e)


def test_task_terms_lambda_and_projector_match_the_explicit_formulas(landscape) -> None:
    robot, _, sm, _ = landscape
    imp = CartesianImpedance(robot, "tcp")
    q, qd = sm.q[40], np.linspace(-0.3, 0.3, robot.n)
    terms = imp.update(q, qd)
    M = robot.mass_matrix(q)
    J = robot.frame_jacobian(q, "tcp")
    Lam = np.linalg.inv(J @ np.linalg.solve(M, J.T))
    assert np.allclose(terms.M, M) and np.allclose(terms.Minv @ M, np.eye(robot.n))
    assert np.allclose(terms.Lam, Lam, rtol=1e-6)
    tau0 = np.linspace(1.0, -1.0, robot.n)
    N_T = np.eye(robot.n) - J.T @ Lam @ J @ np.linalg.inv(M)
    assert np.allclose(terms.project(tau0), N_T @ tau0, atol=1e-8)
