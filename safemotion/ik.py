"""Inverse kinematics of a frame pose (damped least squares with a posture bias).

Used to place scenario waypoints and to seed planners. Deterministic: the same start gives the
same answer.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from safemotion.exceptions import IKError
from safemotion.model import RobotModel


def pose(position: np.ndarray, rotation: np.ndarray) -> pin.SE3:
    """SE3 from a position (3,) [m] and a rotation matrix (3, 3)."""
    return pin.SE3(np.asarray(rotation, float), np.asarray(position, float))


def solve_ik(
    robot: RobotModel,
    target: pin.SE3,
    q_init: np.ndarray,
    frame: str | None = None,
    q_posture: np.ndarray | None = None,
    posture_gain: float = 1e-3,
    tol: float = 1e-10,
    max_iter: int = 1000,
    damping: float = 1e-6,
    respect_limits: bool = True,
) -> np.ndarray:
    """Configuration (n,) that puts ``frame`` at ``target``.

    Levenberg-Marquardt on the 6-D pose error (position, world rotation vector) with a small
    null-space pull toward ``q_posture`` (q_init by default); joints are clipped to their
    limits when ``respect_limits``. Raises :class:`~safemotion.exceptions.IKError` (a
    ``SafemotionError``) when it does not converge.
    """
    frame = frame or robot.tcp_frame
    q = robot.check_q(q_init).copy()
    q_post = q.copy() if q_posture is None else robot.check_q(q_posture)
    lo, hi = robot.limits.q_min, robot.limits.q_max
    err = np.inf
    for it in range(max_iter):
        p, R = robot.frame_pose(q, frame)
        e = np.r_[target.translation - p, pin.log3(target.rotation @ R.T)]
        err = float(np.linalg.norm(e))
        if err < tol:
            return q
        J = robot.frame_jacobian(q, frame)
        JJt = J @ J.T + (damping + 1e-3 * err**2) * np.eye(6)
        dq = J.T @ np.linalg.solve(JJt, e)
        N = np.eye(robot.n) - np.linalg.pinv(J) @ J
        gain = posture_gain if it < max_iter // 2 else 0.0
        dq += gain * N @ (q_post - q)
        q = q + dq
        if respect_limits:
            q = np.clip(q, lo, hi)
    raise IKError(f"IK for frame {frame!r} did not converge (pose error {err:.2e})")
