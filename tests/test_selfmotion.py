"""Self-motion tools (paper 1, eq. 12-16, Fig. 2b and Fig. 6)."""

from __future__ import annotations

import numpy as np
import pytest

from safemotion.ik import pose, solve_ik
from safemotion.model import RobotModel
from safemotion.robots import load_robot
from safemotion.selfmotion import mass_grid_linear_axis, null_space_pair, trace_self_motion

DOWN = np.diag([1.0, -1.0, -1.0])  # tool z axis along −z0


def _pick_pose(robot: RobotModel, position: tuple[float, float, float]) -> np.ndarray:
    seed = robot.q_home.copy()
    seed[-7:] = [np.arctan2(position[1], position[0]), 0.7, 0.0, -1.5, 0.0, 0.9, 0.0]
    return solve_ik(robot, pose(position, DOWN), seed, posture_gain=0.05)


def test_low_pick_pose_has_the_pattern_of_fig_2b(iiwa: RobotModel) -> None:
    """TCP at (0.55, −0.25, 0.15), tool down, u = −z0: two minima (elbow left/right) and two
    maxima (elbow up reachable, elbow down outside the joint limits)."""
    q0 = _pick_pose(iiwa, (0.55, -0.25, 0.15))
    sm = trace_self_motion(iiwa, q0, np.array([0.0, 0.0, -1.0]))
    assert sm.closed
    assert sm.pose_error.max() <= 1e-6
    assert np.all(np.diff(sm.dq3) > 0)  # q3 strictly monotone
    assert sm.dq3[-1] > 2 * np.pi - 0.02
    kinds = sorted(e.kind for e in sm.extrema)
    assert kinds == ["max", "max", "min", "min"]
    maxima = sorted((e for e in sm.extrema if e.kind == "max"), key=lambda e: e.m_u_kg)
    elbow_z = [iiwa.frame_pose(e.q, "link4")[0][2] for e in maxima]
    shoulder_z = iiwa.frame_pose(q0, "link2")[0][2]
    up, down = maxima  # the elbow-down maximum is the heavier one
    assert elbow_z[0] > shoulder_z > elbow_z[1]
    assert up.reachable and not down.reachable
    assert all(e.reachable for e in sm.extrema if e.kind == "min")
    # the minima lie on either side of the vertical plane through the base axis and the TCP
    # (elbow left and elbow right)
    phi = np.arctan2(-0.25, 0.55)
    normal = np.array([-np.sin(phi), np.cos(phi), 0.0])
    sides = [normal @ iiwa.frame_pose(e.q, "link4")[0] for e in sm.extrema if e.kind == "min"]
    assert min(sides) < -0.05 and max(sides) > 0.05


def test_higher_pose_has_one_minimum_and_one_maximum(iiwa: RobotModel) -> None:
    q0 = _pick_pose(iiwa, (0.55, -0.25, 0.45))
    sm = trace_self_motion(iiwa, q0, np.array([0.0, 0.0, -1.0]))
    assert sorted(e.kind for e in sm.extrema) == ["max", "min"]
    (mx,) = [e for e in sm.extrema if e.kind == "max"]
    assert not mx.reachable  # elbow down


def test_reflected_mass_varies_only_by_null_space_motion(iiwa: RobotModel) -> None:
    q0 = _pick_pose(iiwa, (0.55, -0.25, 0.15))
    sm = trace_self_motion(iiwa, q0, np.array([0.0, 0.0, -1.0]), step=0.05)
    p0, R0 = iiwa.frame_pose(q0, "tcp")
    for q in sm.q[:: len(sm.q) // 10]:
        p, R = iiwa.frame_pose(q, "tcp")
        assert np.linalg.norm(p - p0) < 1e-9 and np.abs(R - R0).max() < 1e-9
    assert sm.m_u.max() / sm.m_u.min() > 1.2


def test_null_space_pair_of_eq_16() -> None:
    robot = load_robot("iiwa14_linear_axis")
    q = robot.q_home + np.r_[0.1, 0.2, 0.1, -0.2, 0.3, 0.1, 0.2, 0.0]
    J = robot.frame_jacobian(q, "tcp")
    w, w_perp = null_space_pair(J, axis=0)
    np.testing.assert_allclose(J @ w, 0, atol=1e-12)
    np.testing.assert_allclose(J @ w_perp, 0, atol=1e-12)
    assert abs(w[0]) < 1e-12 and abs(w @ w_perp) < 1e-12
    assert w_perp[0] > 0.1  # w⊥ moves the axis


def test_linear_axis_grid_holds_the_pose() -> None:
    robot = load_robot("iiwa14_linear_axis")
    q0 = robot.q_home.copy()
    q0[1:] = _pick_pose(load_robot("iiwa14"), (0.55, 0.0, 0.35))
    p0, _ = robot.frame_pose(q0, "tcp")
    grid = mass_grid_linear_axis(
        robot,
        q0,
        np.array([0.0, 1.0, 0.0]),
        qx_values=np.array([-0.1, 0.0, 0.1]),
        n_q3=24,
        step=0.05,
    )
    assert grid.m_u.shape == (3, 24) and np.isfinite(grid.m_u).all()
    for a in range(3):
        np.testing.assert_allclose(grid.q[a, :, 0], grid.qx[a], atol=1e-9)
        for b in range(0, 24, 6):
            assert np.linalg.norm(robot.frame_pose(grid.q[a, b], "tcp")[0] - p0) < 1e-6
    # moving the base along y changes the arm posture and so the mass in y
    assert np.ptp(grid.m_u) > 0.1


def test_trace_refuses_wrong_redundancy() -> None:
    robot = load_robot("iiwa14_linear_axis")
    with pytest.raises(Exception, match="7 free joints"):
        trace_self_motion(robot, robot.q_home, np.array([0, 0, 1.0]))


def test_wrap_into_limits_keeps_the_pose() -> None:
    """A continuous self-motion trace leaves [-π, π]: the wrapped configuration is within the
    limits and has the same forward kinematics (the Panda's min-mass start had q3 = 4.53)."""
    from safemotion.selfmotion import within_limits, wrap_into_limits

    panda = load_robot("panda")
    q = np.array([0.74, 1.76, 4.53, -1.79, -4.56, 1.35, -0.23])
    assert np.any(q > panda.limits.q_max)  # outside the raw range, inside modulo 2π
    assert within_limits(panda, q).item()
    w = wrap_into_limits(panda, q)
    assert np.all(w >= panda.limits.q_min) and np.all(w <= panda.limits.q_max)
    np.testing.assert_allclose(w[[2, 4]], q[[2, 4]] + np.array([-2, 2]) * np.pi)
    p0, R0 = panda.frame_pose(q, panda.tcp_frame)
    p1, R1 = panda.frame_pose(w, panda.tcp_frame)
    np.testing.assert_allclose(p0, p1, atol=1e-12)
    np.testing.assert_allclose(R0, R1, atol=1e-12)


def test_trace_follows_a_loop_on_which_q3_turns_back() -> None:
    """The xArm7 gripper down at (0.41, -0.12, 0.31) m: q3 rises, turns back and falls on its
    self-motion, so the kernel's sign follows the loop (not q3's sign) and the trace closes
    at its start instead of reversing at the turn."""
    from safemotion.robots.inspect import example_robot_data_arm

    xarm = example_robot_data_arm("xarm7")
    q0 = np.array([-0.1358, -0.05, -0.15456, 0.834615, -0.009955, 0.884044, -0.283852])
    sm = trace_self_motion(xarm, q0, np.array([0.0, 0.0, -1.0]), frame="link_eef", step=0.02)
    assert sm.closed and len(sm.q) < 2000
    assert sm.pose_error.max() <= 1e-6
    assert not np.all(np.diff(sm.dq3) > 0) and np.ptp(sm.dq3) > 1.0  # q3 not monotone
    p0, R0 = xarm.frame_pose(q0, "link_eef")
    for q in sm.q[:: len(sm.q) // 10]:
        p, R = xarm.frame_pose(q, "link_eef")
        assert np.linalg.norm(p - p0) < 1e-6 and np.linalg.norm(R - R0) < 1e-6
    assert sum(e.kind == "min" for e in sm.extrema) >= 2
