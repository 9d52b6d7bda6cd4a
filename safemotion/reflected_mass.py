"""Reflected mass of a point of interest (first paper, eq. 4-6) and its gradient (eq. 8).

    Λ⁻¹ = J M⁻¹ Jᵀ,   Λv⁻¹ = Jv M⁻¹ Jvᵀ  (the translational block of Λ⁻¹, not the inverse of
    a block of Λ),    m_u = (uᵀ Λv⁻¹ u)⁻¹.

Jv is the translational part of the LOCAL_WORLD_ALIGNED Jacobian of the POI frame and u a unit
direction in world coordinates. Link-side inertia by default; ``with_armature=True`` adds the
robot's rotor inertia to M (a deliberate option, paper 1 footnote 1).

Gradient without finite differences: with f = Jvᵀ u and y = M⁻¹ f,

    uᵀ Λv⁻¹ u = fᵀ y,    ∂(fᵀ y)/∂q_k = 2 uᵀ (∂Jv/∂q_k) y − yᵀ (∂M/∂q_k) y,
    ∇m_u = −m_u² ∇(fᵀ y).

uᵀ (∂Jv/∂q) y is the derivative of the POI velocity Jv(q) y for the fixed joint velocity y
(pinocchio's frame velocity derivatives); (∂M/∂q) y is the derivative of the joint torque
M(q) y at rest without gravity (pinocchio's RNEA derivatives).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from safemotion.exceptions import SingularityError
from safemotion.model import LWA, RobotModel

_U_TOL = 1e-9
WORLD = pin.ReferenceFrame.WORLD


def _unit(u: np.ndarray) -> np.ndarray:
    u = np.asarray(u, dtype=float).reshape(3)
    norm = math.sqrt(u @ u)
    if norm < _U_TOL:
        raise SingularityError(f"direction u = {u.tolist()} has (near) zero length")
    return u / norm


class ReflectedMass:
    """Reflected-mass evaluator bound to one robot (keeps its own pinocchio data).

    Args:
        robot: the robot.
        with_armature: include ``robot.armature`` in M (default: link side only).
    """

    def __init__(self, robot: RobotModel, with_armature: bool = False):
        self.robot = robot
        self.with_armature = with_armature
        self.model = robot.model.copy()
        self.model.gravity = pin.Motion.Zero()
        self.model.armature = robot.armature.copy() if with_armature else np.zeros(robot.n)
        self.data = self.model.createData()
        self._zero = np.zeros(robot.n)
        self._frame_ids: dict[str, int] = {}

    def __repr__(self) -> str:
        return f"ReflectedMass({self.robot.name!r}, with_armature={self.with_armature})"

    def _jv(self, q: np.ndarray, frame: str) -> np.ndarray:
        fid = self._fid(frame)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, fid, LWA)[:3]

    def lambda_v_inv(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Λv⁻¹(q) (3, 3) [1/kg] of ``frame``: symmetric, positive definite off singularities."""
        q = self.robot.check_q(q)
        Jv = self._jv(q, frame)
        Minv = pin.computeMinverse(self.model, self.data, q)
        Minv = np.triu(Minv) + np.triu(Minv, 1).T
        A = Jv @ Minv @ Jv.T
        return 0.5 * (A + A.T)

    def lambda_v(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Λv (3, 3) [kg] = (Λv⁻¹)⁻¹; SingularityError where Jv loses rank."""
        A = self.lambda_v_inv(q, frame)
        if np.linalg.cond(A) > 1e12:
            raise SingularityError(f"Λv⁻¹ of frame {frame!r} is singular at this q")
        return np.linalg.inv(A)

    def mass_unchecked(self, q: np.ndarray, fid: int, u: np.ndarray) -> float:
        """:meth:`mass` for a float (n,) q, a frame index and a unit u (3,) (control loops)."""
        J = pin.computeFrameJacobian(self.model, self.data, q, fid, LWA)
        f = np.dot(u, J[:3])
        return 1.0 / float(np.dot(f, pin.aba(self.model, self.data, q, self._zero, f)))

    def mass(self, q: np.ndarray, frame: str, u: np.ndarray) -> float:
        """m_u(q) [kg] of ``frame`` in unit direction u (3,) (world; normalised here)."""
        q = self.robot.check_q(q)
        u = _unit(u)
        f = self._jv(q, frame).T @ u
        y = pin.aba(self.model, self.data, q, self._zero, f)
        return 1.0 / float(f @ y)

    def mass_and_gradient(
        self, q: np.ndarray, frame: str, u: np.ndarray
    ) -> tuple[float, np.ndarray]:
        """m_u(q) [kg] and ∇_q m_u (n,) [kg/rad or kg/m], analytic (module docstring)."""
        return self.mass_and_gradient_unchecked(self.robot.check_q(q), self._fid(frame), _unit(u))

    def mass_and_gradient_unchecked(
        self, q: np.ndarray, fid: int, u: np.ndarray
    ) -> tuple[float, np.ndarray]:
        """:meth:`mass_and_gradient` for a float (n,) q, a frame index and a unit u (3,).

        For control loops: no validation, few numpy temporaries (each costs ~1 µs).
        """
        model, data, zero, dot = self.model, self.data, self._zero, np.dot
        J = pin.computeFrameJacobian(model, data, q, fid, LWA)
        Jv = J[:3]
        f = dot(u, Jv)
        # ABA derivatives at rest without gravity: data.ddq = y = M⁻¹ f and
        # ∂y/∂q = −M⁻¹ (∂M/∂q) y, so fᵀ ∂y/∂q = −yᵀ (∂M/∂q) y.
        dy_dq = pin.computeABADerivatives(model, data, q, zero, f)[0]
        y = data.ddq
        m = 1.0 / dot(f, y)
        # uᵀ ∂(Jv y)/∂q: pinocchio's LOCAL_WORLD_ALIGNED velocity derivative holds the frame
        # origin p fixed; the motion of p adds ω × ∂p/∂q = ω × Jv, i.e. (u × ω)ᵀ Jv.
        pin.computeForwardKinematicsDerivatives(model, data, q, y, zero)
        dv_dq = pin.getFrameVelocityDerivatives(model, data, fid, LWA)[0]
        o0, o1, o2 = dot(J[3:], y).tolist()  # ω of the frame for q̇ = y
        u0, u1, u2 = u.tolist()
        uxo = np.array((u1 * o2 - u2 * o1, u2 * o0 - u0 * o2, u0 * o1 - u1 * o0))
        dA = dot(u, dv_dq[:3]) + dot(uxo, Jv)
        return m, (-m * m) * (dA + dA + dot(f, dy_dq))

    def _fid(self, frame: str) -> int:
        fid = self._frame_ids.get(frame)
        if fid is None:
            fid = self._frame_ids[frame] = self.robot.frame_id(frame)
        return fid


def reflected_mass(
    robot: RobotModel, q: np.ndarray, frame: str, u: np.ndarray, with_armature: bool = False
) -> float:
    """Convenience: m_u(q) [kg] (builds an evaluator; keep a :class:`ReflectedMass` in loops)."""
    return ReflectedMass(robot, with_armature).mass(q, frame, u)


def lambda_v_inv_expr(robot: RobotModel, q: Any, frame: str, with_armature: bool = False) -> Any:
    """CasADi Λv⁻¹(q) (3, 3) via a linear solve (for checks; the planner lifts M y = Jvᵀ v)."""
    twin = robot.casadi
    Jv = twin.frame_jacobian_expr(q, frame)[:3, :]
    M = twin.mass_matrix_expr(q)
    if with_armature:
        M = M + ca.diag(ca.DM(robot.armature))
    return Jv @ ca.solve(M, Jv.T)


def reflected_mass_expr(
    robot: RobotModel, q: Any, frame: str, u: np.ndarray, with_armature: bool = False
) -> Any:
    """CasADi m_u(q) for a constant unit direction u (3,)."""
    ud = ca.DM(_unit(u))
    return 1.0 / (ud.T @ lambda_v_inv_expr(robot, q, frame, with_armature) @ ud)
