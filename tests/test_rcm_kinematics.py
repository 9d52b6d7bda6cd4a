"""Trocar kinematics: the paper's closed form against pinocchio, the general J_rcm against
finite differences, CasADi against numpy, and the errors a user must see."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot

from safemotion.exceptions import RcmError
from safemotion.rcm import PaperRcm, RcmConstraint, RcmState, cross_section_basis, rcm_ik
from safemotion.robots import load_robot

LOCAL = pin.ReferenceFrame.LOCAL


def _on_constraint_samples(r, n: int, seed: int = 0):
    """(q, trocar, PaperRcm) with the trocar on the shaft, a in [0.05, 0.35] m, and a
    well-conditioned arm Jacobian (cond < 1e4)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q = r.random_configuration(rng)
        p, R = r.frame_pose(q, "shaft")
        a = rng.uniform(0.05, 0.35)
        pr = PaperRcm(r, p + a * R[:, 2])
        Jr, *_ = pr.body_jacobians(q)
        if np.linalg.cond(Jr[:, pr.arm]) > 1e4:
            continue
        out.append((q, pr))
    return out, rng


def test_closed_form_eq39_eq40_match_geometric_jacobians() -> None:
    """Acceptance 1: >= 100 random trocar-constrained configurations of ur5_rcm."""
    r = robot("ur5_rcm")
    samples, rng = _on_constraint_samples(r, 120)
    worst_twist = worst_lateral = worst_eq27 = worst_eq19 = 0.0
    for q, pr in samples:
        st = pr.state(q)
        assert abs(st.a + st.b - pr.L) < 1e-12 and np.abs(st.lateral).max() < 1e-12
        Jr, Je, *_ = pr.body_jacobians(q)
        u = rng.normal(size=6) * np.array([0.05, 0.05, 0.05, 1.0, 1.0, 1.0])
        Vr8 = PaperRcm.map_eq40(st.a) @ u
        qd = np.zeros(r.n)
        qd[pr.arm] = np.linalg.solve(Jr[:, pr.arm], Vr8[:6])
        qd[[pr.i7, pr.i8]] = Vr8[6:]
        V_e = Je @ qd  # numeric body twist of the end effector
        J39 = PaperRcm.J_ep_m(st.a, st.b, pr.l7, st.q7, st.q8)
        worst_twist = max(worst_twist, np.abs(V_e - J39 @ u).max())
        worst_eq27 = max(
            worst_eq27, np.abs(V_e - PaperRcm.J_er(st.a, st.b, pr.l7, st.q7, st.q8) @ Vr8).max()
        )
        # eq. 19 with the constrained robot twist (v_z, ω_x, ω_y, ω_z) and wrist rates
        x19 = np.r_[Vr8[2:6], Vr8[6:]]
        worst_eq19 = max(
            worst_eq19, np.abs(V_e - PaperRcm.J_constrained(st.b, pr.l7, st.q7, st.q8) @ x19).max()
        )
        # zero lateral entry-point velocity: eq. 7 and the general J_rcm
        v_p = PaperRcm.entry_point_velocity(Jr @ qd, st.a)
        rcm = RcmConstraint(r, pr.trocar, "shaft")
        worst_lateral = max(
            worst_lateral, np.abs(v_p[:2]).max(), np.abs(rcm.jacobian(q) @ qd).max()
        )
    assert len(samples) >= 100
    assert worst_twist < 1e-9, worst_twist
    assert worst_eq27 < 1e-9 and worst_eq19 < 1e-9
    assert worst_lateral < 1e-9, worst_lateral


def test_jep_m_has_rank_five_and_the_reachable_poses_satisfy_the_invariant() -> None:
    """The finding documented in safemotion.rcm: parallel wrist axes make eq. 39 rank 5, and
    every pose through the trocar has x_e . (p_e - p_t) = 0."""
    r = robot("ur5_rcm")
    samples, _ = _on_constraint_samples(r, 30, seed=3)
    for q, pr in samples:
        st = pr.state(q)
        s = np.linalg.svd(PaperRcm.J_ep_m(st.a, st.b, pr.l7, st.q7, st.q8), compute_uv=False)
        assert s[4] > 1e-6 * s[0] and s[5] < 1e-12 * s[0]
        p, R = r.frame_pose(q, "ee")
        assert abs(pr.pose_feasibility(p, R)) < 1e-12


def test_block_pseudo_inverse_equals_svd_pseudo_inverse() -> None:
    pr = PaperRcm(robot("ur5_rcm"), np.zeros(3))
    rng = np.random.default_rng(1)
    for _ in range(50):
        st = RcmState(
            rng.uniform(0.05, 0.35),
            rng.uniform(0.05, 0.35),
            *rng.uniform(-1.5, 1.5, 2),
            np.zeros(2),
        )
        V, un = rng.normal(size=6), rng.normal(size=6)
        u, ach = pr.solve(st, V, 0.05, un)
        u2, ach2 = pr.solve_svd(st, V, 0.05, un)
        np.testing.assert_allclose(u, u2, atol=1e-10)
        np.testing.assert_allclose(ach, ach2, atol=1e-10)
        J = PaperRcm.J_ep_m(st.a, st.b, pr.l7, st.q7, st.q8)
        np.testing.assert_allclose(J @ u, ach, atol=1e-10)


def test_spherical_wrist_approximation_eq20_improves_as_l7_shrinks() -> None:
    """Acceptance 1: the error of eq. 20 shrinks (linearly) as l7 -> 0."""
    errors = []
    for l7 in (0.02, 0.009, 0.003, 0.001):
        r = load_robot("ur5_rcm", l7=l7)
        samples, rng = _on_constraint_samples(r, 20, seed=5)
        worst = 0.0
        for q, pr in samples:
            st = pr.state(q)
            Jr, Je, *_ = pr.body_jacobians(q)
            u = rng.normal(size=6) * np.array([0.05, 0.05, 0.05, 1.0, 1.0, 1.0])
            Vr8 = PaperRcm.map_eq40(st.a) @ u
            qd = np.zeros(r.n)
            qd[pr.arm] = np.linalg.solve(Jr[:, pr.arm], Vr8[:6])
            qd[[pr.i7, pr.i8]] = Vr8[6:]
            approx = PaperRcm.J_spherical(st.b, st.q7 + st.q8) @ np.r_[Vr8[2:6], Vr8[6:]]
            worst = max(worst, np.abs(Je @ qd - approx).max() / np.abs(Je @ qd).max())
        errors.append(worst)
    assert all(e1 > e2 for e1, e2 in zip(errors, errors[1:], strict=False)), errors
    assert errors[-1] < 0.2 * errors[1]  # 1 mm vs 9 mm: roughly linear in l7
    assert errors[-1] < 0.01


@pytest.mark.parametrize("name", ["ur5_rcm", "panda_rcm"])
@pytest.mark.parametrize("frame,axis", [("shaft", [0, 0, 1]), ("wrist", [0, 0, -1])])
def test_jrcm_matches_finite_differences_and_casadi(name: str, frame: str, axis: list) -> None:
    """Acceptance 2: ė = -J_rcm q̇ (any q, on the constraint or not); J̇q̇; CasADi twin."""
    r = robot(name)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = r.random_configuration(rng, margin=0.1)
        p, R = r.frame_pose(q, frame)
        trocar = p + R @ (0.2 * np.asarray(axis, float)) + rng.normal(scale=0.01, size=3)
        c = RcmConstraint(r, trocar, frame, np.asarray(axis, float))
        e, s, J = c.terms(q)
        h = 1e-6
        I = np.eye(r.n)
        J_fd = np.column_stack(
            [(c.error(q + h * I[i]) - c.error(q - h * I[i])) / (2 * h) for i in range(r.n)]
        )
        np.testing.assert_allclose(-J, J_fd, atol=1e-8)
        qd = rng.normal(size=r.n)
        jd_fd = (c.jacobian(q + h * qd) @ qd - c.jacobian(q - h * qd) @ qd) / (2 * h)
        np.testing.assert_allclose(c.jdot_qdot(q, qd), jd_fd, atol=1e-7)
        e_c, s_c, J_c, jd_c = (np.array(x) for x in c.casadi_function(q, qd))
        np.testing.assert_allclose(e_c.ravel(), e, atol=1e-12)
        assert abs(s_c.item() - s) < 1e-12
        np.testing.assert_allclose(J_c, J, atol=1e-12)
        np.testing.assert_allclose(jd_c.ravel(), c.jdot_qdot(q, qd), atol=1e-10)


def test_cross_section_basis_is_orthonormal() -> None:
    for d in ([0, 0, 1], [0, 0, -1], [1, 2, 3], [1, 0, 0]):
        d = np.asarray(d, float) / np.linalg.norm(d)
        B = cross_section_basis(d)
        np.testing.assert_allclose(B.T @ B, np.eye(2), atol=1e-12)
        np.testing.assert_allclose(B.T @ d, 0.0, atol=1e-12)


def test_trocar_out_of_reach_is_a_clear_error() -> None:
    """Acceptance 4: no silent wrong answer for an unreachable trocar."""
    r = robot("ur5_rcm")
    rcm = RcmConstraint(r, np.array([1.6, 0.0, 0.3]), "wrist", np.array([0, 0, -1.0]), 0.02, 0.25)
    target = pin.SE3(np.diag([1.0, -1.0, -1.0]), np.array([1.6, 0.0, 0.2]))
    with pytest.raises(RcmError, match="out of reach"):
        rcm_ik(r, rcm, target, "ee", r.q_home)


def test_eq40_and_eq39_refuse_a_zero() -> None:
    with pytest.raises(RcmError):
        PaperRcm.map_eq40(0.0)
    with pytest.raises(RcmError):
        PaperRcm.J_ep_m(0.0, 0.4, 0.009, 0.0, 0.0)
