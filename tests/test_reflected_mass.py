"""Reflected mass (paper 1, eq. 4-8): gradient, definiteness, independent recomputation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from safemotion.exceptions import SingularityError
from safemotion.model import RobotModel
from safemotion.reflected_mass import (
    ReflectedMass,
    lambda_v_inv_expr,
    reflected_mass,
    reflected_mass_expr,
)

N_CONFIGS = 20


def _m_independent(
    robot: RobotModel, q: np.ndarray, frame: str, u: np.ndarray, with_armature: bool = False
) -> float:
    """m_u through M⁻¹ and J with plain numpy (no pinocchio ABA)."""
    J = robot.frame_jacobian(q, frame)[:3]
    M = robot.mass_matrix(q, with_armature=with_armature)
    u = u / np.linalg.norm(u)
    return float(1.0 / (u @ J @ np.linalg.inv(M) @ J.T @ u))


def test_gradient_matches_central_differences(any_robot: RobotModel) -> None:
    robot = any_robot
    rm = ReflectedMass(robot)
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(N_CONFIGS):
        q = robot.random_configuration(rng, margin=0.05)
        u = rng.normal(size=3)
        for frame in {robot.tcp_frame, robot.extra_frames[0]}:
            m, grad = rm.mass_and_gradient(q, frame, u)
            fd = np.array(
                [
                    (rm.mass(q + h * e, frame, u) - rm.mass(q - h * e, frame, u)) / (2 * h)
                    for e in np.eye(robot.n)
                ]
            )
            scale = max(np.abs(fd).max(), 1e-3 * m)
            assert np.abs(grad - fd).max() / scale < 1e-5
            assert m == pytest.approx(rm.mass(q, frame, u), rel=1e-12)


def test_gradient_with_armature_matches_differences(iiwa: RobotModel) -> None:
    rm = ReflectedMass(iiwa, with_armature=True)
    q = iiwa.q_home + 0.3
    u = np.array([0.2, -0.5, -1.0])
    m, grad = rm.mass_and_gradient(q, "tcp", u)
    h = 1e-6
    fd = np.array(
        [
            (rm.mass(q + h * e, "tcp", u) - rm.mass(q - h * e, "tcp", u)) / (2 * h)
            for e in np.eye(iiwa.n)
        ]
    )
    assert np.abs(grad - fd).max() / np.abs(fd).max() < 1e-5
    assert m == pytest.approx(_m_independent(iiwa, q, "tcp", u, True), rel=1e-10)
    assert m > ReflectedMass(iiwa).mass(q, "tcp", u)  # rotor inertia only adds mass


def test_mass_matches_independent_computation(any_robot: RobotModel) -> None:
    robot = any_robot
    rm = ReflectedMass(robot)
    rng = np.random.default_rng(4)
    for _ in range(N_CONFIGS):
        q = robot.random_configuration(rng)
        u = rng.normal(size=3)
        assert rm.mass(q, robot.tcp_frame, u) == pytest.approx(
            _m_independent(robot, q, robot.tcp_frame, u), rel=1e-9
        )


def test_lambda_v_inv_is_spd_and_consistent(any_robot: RobotModel) -> None:
    robot = any_robot
    rm = ReflectedMass(robot)
    rng = np.random.default_rng(5)
    for _ in range(N_CONFIGS):
        q = robot.random_configuration(rng)
        A = rm.lambda_v_inv(q, robot.tcp_frame)
        np.testing.assert_allclose(A, A.T, atol=1e-14)
        J = robot.frame_jacobian(q, robot.tcp_frame)
        if np.linalg.svd(J[:3], compute_uv=False)[-1] < 1e-3:
            continue  # near a translational singularity
        assert np.linalg.eigvalsh(A).min() > 0
        Lv = rm.lambda_v(q, robot.tcp_frame)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        # m_u = 1 / (uᵀ Λv⁻¹ u) and it is not uᵀ Λv u (the inverse of a block of Λ)
        assert rm.mass(q, robot.tcp_frame, u) == pytest.approx(1 / (u @ A @ u), rel=1e-10)
        assert rm.mass(q, robot.tcp_frame, u) <= u @ Lv @ u + 1e-9


def test_casadi_forms_agree(any_robot: RobotModel) -> None:
    robot = any_robot
    q_sym = ca.SX.sym("q", robot.n)
    u = np.array([0.3, -0.2, -0.9])
    m_fun = ca.Function("m", [q_sym], [reflected_mass_expr(robot, q_sym, robot.tcp_frame, u)])
    A_fun = ca.Function("A", [q_sym], [lambda_v_inv_expr(robot, q_sym, robot.tcp_frame)])
    rm = ReflectedMass(robot)
    rng = np.random.default_rng(6)
    for _ in range(5):
        q = robot.random_configuration(rng)
        assert float(m_fun(q)) == pytest.approx(rm.mass(q, robot.tcp_frame, u), rel=1e-9)
        np.testing.assert_allclose(
            np.array(A_fun(q)), rm.lambda_v_inv(q, robot.tcp_frame), rtol=1e-9, atol=1e-12
        )


def test_zero_direction_is_refused(iiwa: RobotModel) -> None:
    with pytest.raises(SingularityError, match="zero length"):
        reflected_mass(iiwa, iiwa.q_home, "tcp", np.zeros(3))
