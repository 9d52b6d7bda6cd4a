"""Cartesian impedance control with gravity compensation and a dynamically consistent null space.

Primary task (paper 1, τ_prim of eq. 7/11) for the 6-D pose of the task frame:

    F      = Λ (ẍ_d − J̇ q̇ + Ω² e + 2 ζ Ω ė)      [N; N m]
    τ_prim = Jᵀ F + C(q, q̇) q̇ + g(q)

with e = [p_d − p; log(R_d Rᵀ)] (world), ė = ξ_d − J q̇, Λ = (J M⁻¹ Jᵀ)⁻¹ and J the
LOCAL_WORLD_ALIGNED 6×n Jacobian. This is the Cartesian impedance controller whose desired
inertia is the robot's own Λ (no force measurement needed), with stiffness K = Λ Ω² and
damping D = 2 ζ Λ Ω shaped by Λ (Ω = diag of the natural frequencies [rad/s]): with the exact
model the error dynamics are decoupled, ë + 2ζΩė + Ω²e = 0, and feed-forward of the reference
acceleration tracks the point-to-point motion closely.

Why Λ-shaped rather than constant K, D: the iiwa's rotational inertia about the tool axis is a
few 10⁻³ kg m²; a constant rotational damping that suits the other axes makes the explicit
1 ms loop unstable there (d·dt/Λ > 2).

Default bandwidth Ω = 120 rad/s (Ω·dt = 0.12 at 1 kHz): with the simulated robot's joint
friction and rotor inertia unknown to the model, 60 rad/s left 2-3 mm of path error on the
pick-and-place task, 120 rad/s keeps it near 1 mm.

Null space: a joint torque τ0 is added through the dynamically consistent projector

    Nᵀ = I − Jᵀ (J^{M+})ᵀ = I − Jᵀ Λ J M⁻¹,

so that, with the exact model, it produces no task-space acceleration. The nominal
controller's τ0 is null-space damping −d_null diag(M) q̇.

Everything is computed with the controller's model (link side, no friction, no armature): the
simulated robot may differ (:mod:`qpctrl.sim`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from safemotion.model import LWA, RobotModel


@dataclass
class ImpedanceGains:
    """Gains of the impedance controller.

    Attributes:
        omega_pos: translational natural frequency [rad/s]; omega_rot: rotational [rad/s].
        zeta: damping ratio [-].
        d_null: null-space joint damping rate [1/s]: τ0 = −d_null · diag(M(q)) q̇.
        singular_damping: added to J M⁻¹ Jᵀ before inversion [1/kg].
    """

    omega_pos: float = 120.0
    omega_rot: float = 120.0
    zeta: float = 1.0
    d_null: float = 10.0
    singular_damping: float = 1e-8


@dataclass
class TaskTerms:
    """Quantities of one step that the null-space schemes reuse.

    Attributes:
        J: task Jacobian (6, n); M: mass matrix (n, n); Minv: M⁻¹ (n, n);
        Lam: Λ (6, 6); position: task-frame position (3,); rotation: (3, 3);
        velocity: task twist J q̇ (6,); pose_error: e (6,).
    """

    J: np.ndarray
    M: np.ndarray
    Minv: np.ndarray
    Lam: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    pose_error: np.ndarray
    _LJMinv: np.ndarray | None = field(default=None, repr=False)

    def project(self, tau0: np.ndarray) -> np.ndarray:
        """Nᵀ τ0 = τ0 − Jᵀ Λ J M⁻¹ τ0 (n,)."""
        if self._LJMinv is None:
            self._LJMinv = self.Lam @ (self.J @ self.Minv)
        return tau0 - self.J.T @ (self._LJMinv @ tau0)


class CartesianImpedance:
    """τ_prim for a task frame of a robot (module docstring).

    Args:
        robot: the controller's model.
        frame: the task frame.
        gains: impedance gains.
    """

    def __init__(self, robot: RobotModel, frame: str, gains: ImpedanceGains | None = None):
        self.robot = robot
        self.frame = frame
        self.gains = gains or ImpedanceGains()
        self.model = robot.model
        self.data = self.model.createData()
        self.fid = robot.frame_id(frame)
        g = self.gains
        omega = np.r_[np.full(3, g.omega_pos), np.full(3, g.omega_rot)]
        self.K = omega**2
        self.D = 2.0 * g.zeta * omega
        self._zero = np.zeros(robot.n)
        self._eye6 = np.eye(6) * g.singular_damping
        self._lower = np.tril_indices(robot.n, -1)

    def __repr__(self) -> str:
        return f"CartesianImpedance({self.robot.name!r}, frame={self.frame!r}, {self.gains})"

    def terms(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        pose_d: pin.SE3,
        twist_d: np.ndarray,
        accel_d: np.ndarray,
    ) -> tuple[np.ndarray, TaskTerms]:
        """τ_prim (n,) and the reusable terms of this step."""
        model, data, fid = self.model, self.data, self.fid
        il = self._lower
        M = pin.crba(model, data, q).copy()  # upper triangle filled
        M[il] = M.T[il]
        nle = pin.nonLinearEffects(model, data, q, qd).copy()
        Minv = pin.computeMinverse(model, data, q).copy()
        Minv[il] = Minv.T[il]
        J = pin.computeFrameJacobian(model, data, q, fid, LWA).copy()
        pin.forwardKinematics(model, data, q, qd, self._zero)
        pin.updateFramePlacement(model, data, fid)
        dJqd = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
        oMf = data.oMf[fid]
        p, R = oMf.translation.copy(), oMf.rotation.copy()
        e = np.concatenate((pose_d.translation - p, pin.log3(pose_d.rotation @ R.T)))
        xd = J @ qd
        A = J @ Minv @ J.T + self._eye6
        Lam = np.linalg.inv(A)
        Lam = 0.5 * (Lam + Lam.T)
        F = Lam @ (accel_d - dJqd + self.K * e + self.D * (twist_d - xd))
        tau = J.T @ F + nle
        return tau, TaskTerms(J, M, Minv, Lam, p, R, xd, e)

    def null_damping(self, qd: np.ndarray, M: np.ndarray) -> np.ndarray:
        """Unprojected null-space damping torque −d_null diag(M) q̇ (n,)."""
        return -self.gains.d_null * np.diag(M) * qd
