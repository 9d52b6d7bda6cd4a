"""Cross-backend agreement: pinocchio, the CasADi twin and MuJoCo describe the same robot.

For every catalogue robot at 50 random configurations within the joint limits: frame positions
and rotations, frame Jacobians (LOCAL_WORLD_ALIGNED), mass matrix and bias forces.
Joint order is matched by name on the MuJoCo side.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from safemotion.exceptions import ModelError
from safemotion.mj import dof_indices, full_mass_matrix
from safemotion.model import RobotModel
from safemotion.robots import DEFAULT_PARAMS, load_robot

N_CONFIGS = 50
TOL = 1e-9
TOL_BIAS = 1e-8


def _frames(robot: RobotModel) -> list[str]:
    return sorted(set(robot.extra_frames) | {robot.tcp_frame, robot.frame_names[-1]})


def test_three_backends_agree(any_robot: RobotModel) -> None:
    robot = any_robot
    m = robot.mujoco_model()
    d = mujoco.MjData(m)
    qadr, dadr = dof_indices(m, robot.joint_names)
    twin = robot.casadi
    M_fun, h_fun = twin.mass_matrix_fun(), twin.bias_fun()
    rng = np.random.default_rng(1234)
    for _ in range(N_CONFIGS):
        q = robot.random_configuration(rng)
        v = rng.uniform(-1, 1, robot.n) * robot.limits.v_max
        d.qpos[qadr], d.qvel[dadr] = q, v
        mujoco.mj_forward(m, d)
        M = robot.mass_matrix(q)
        np.testing.assert_allclose(full_mass_matrix(m, d)[np.ix_(dadr, dadr)], M, atol=TOL)
        np.testing.assert_allclose(np.array(M_fun(q)), M, atol=TOL)
        h = robot.bias_forces(q, v)
        np.testing.assert_allclose(d.qfrc_bias[dadr], h, atol=TOL_BIAS)
        np.testing.assert_allclose(np.array(h_fun(q, v)).ravel(), h, atol=TOL_BIAS)
        for frame in _frames(robot):
            p, R = robot.frame_pose(q, frame)
            J = robot.frame_jacobian(q, frame)
            sid = m.site(frame).id
            np.testing.assert_allclose(d.site_xpos[sid], p, atol=TOL)
            np.testing.assert_allclose(d.site_xmat[sid].reshape(3, 3), R, atol=TOL)
            jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jp, jr, sid)
            np.testing.assert_allclose(np.vstack([jp, jr])[:, dadr], J, atol=TOL)
            pc, Rc = twin.fk_fun(frame)(q)
            np.testing.assert_allclose(np.array(pc).ravel(), p, atol=TOL)
            np.testing.assert_allclose(np.array(Rc), R, atol=TOL)
            np.testing.assert_allclose(np.array(twin.jacobian_fun(frame)(q)), J, atol=TOL)


def test_rnea_matches_mass_matrix_and_bias(any_robot: RobotModel) -> None:
    """The twin's RNEA and its independent mass-matrix formula agree: tau = M a + h."""
    robot = any_robot
    twin = robot.casadi
    rng = np.random.default_rng(7)
    q, v, a = robot.random_configuration(rng), rng.normal(size=robot.n), rng.normal(size=robot.n)
    tau = np.array(twin.rnea_fun()(q, v, a)).ravel()
    expected = np.array(twin.mass_matrix_fun()(q)) @ a + np.array(twin.bias_fun()(q, v)).ravel()
    np.testing.assert_allclose(tau, expected, atol=1e-9)
    np.testing.assert_allclose(tau, robot.inverse_dynamics(q, v, a), atol=1e-9)


def test_prismatic_axis_moves_along_world_y() -> None:
    robot = load_robot("iiwa14_linear_axis")
    q = robot.q_home.copy()
    p0, _ = robot.frame_pose(q, "tcp")
    q[0] += 0.3
    p1, _ = robot.frame_pose(q, "tcp")
    np.testing.assert_allclose(p1 - p0, [0.0, 0.3, 0.0], atol=1e-12)
    assert robot.joint_kind(0) == "prismatic"


def test_armature_is_opt_in(iiwa: RobotModel) -> None:
    q = iiwa.q_home
    np.testing.assert_allclose(
        iiwa.mass_matrix(q, with_armature=True) - iiwa.mass_matrix(q),
        np.diag(iiwa.armature),
        atol=1e-12,
    )
    m = iiwa.mujoco_model(armature=True)
    d = mujoco.MjData(m)
    qadr, dadr = dof_indices(m, iiwa.joint_names)
    d.qpos[qadr] = q
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(
        full_mass_matrix(m, d)[np.ix_(dadr, dadr)],
        iiwa.mass_matrix(q, with_armature=True),
        atol=TOL,
    )


@pytest.mark.parametrize("name", sorted(DEFAULT_PARAMS))
def test_unknown_parameter_is_refused(name: str) -> None:
    with pytest.raises(ModelError, match="unknown parameter"):
        load_robot(name, no_such_parameter=1.0)


def test_unknown_robot_lists_choices() -> None:
    with pytest.raises(ModelError, match="valid choices: .*iiwa14"):
        load_robot("kuka")


def test_unknown_frame_lists_choices(iiwa: RobotModel) -> None:
    with pytest.raises(ModelError, match="valid choices"):
        iiwa.frame_pose(iiwa.q_home, "gripper")


def test_added_parts_follow_parameters() -> None:
    short = load_robot("ur5_rcm", shaft_length=0.2)
    long = load_robot("ur5_rcm", shaft_length=0.5)
    q = short.q_home
    d_short = np.linalg.norm(short.frame_pose(q, "wrist")[0] - short.frame_pose(q, "shaft")[0])
    d_long = np.linalg.norm(long.frame_pose(q, "wrist")[0] - long.frame_pose(q, "shaft")[0])
    assert d_short == pytest.approx(0.2) and d_long == pytest.approx(0.5)


def test_catalogue_shapes() -> None:
    expected = {"iiwa14": 7, "panda": 7, "iiwa14_linear_axis": 8, "ur5_rcm": 8, "panda_rcm": 9}
    for name, n in expected.items():
        robot = load_robot(name)
        assert robot.n == n
        assert robot.limits.tau_max.shape == (n,)
        assert np.all(robot.q_home >= robot.limits.q_min)
        assert np.all(robot.q_home <= robot.limits.q_max)
