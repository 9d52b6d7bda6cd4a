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
simulated robot may differ (:mod:`qpctrl.sim.simulator`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dpotrf, dpotrs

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
    """Model quantities of one step (q, q̇ only), shared by the control law, the SMU and the
    null-space schemes.

    Attributes:
        J: task Jacobian (6, n); Minv: M⁻¹ (n, n); M (property): mass matrix (n, n);
        position: task-frame position (3,) [m]; rotation: (3, 3);
        velocity: task twist J q̇ (6,); dJqd: J̇ q̇ (6,) (classical); nle: C q̇ + g (n,);
        chol: upper Cholesky factor of Λ⁻¹ = J M⁻¹ Jᵀ (+ damping) (6, 6), or None where it
            failed (then ``_Lam`` holds Λ); pose_error: e (6,) of the last control law.
    """

    J: np.ndarray
    M_upper: np.ndarray  # pinocchio's crba: upper triangle of M
    Minv: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    dJqd: np.ndarray
    nle: np.ndarray
    chol: np.ndarray | None
    pose_error: np.ndarray | None = None
    _Lam: np.ndarray | None = field(default=None, repr=False)
    _M: np.ndarray | None = field(default=None, repr=False)

    @property
    def M(self) -> np.ndarray:
        """M (n, n), symmetric (filled on first use)."""
        if self._M is None:
            U = self.M_upper
            self._M = np.triu(U) + np.triu(U, 1).T
        return self._M

    def lam(self, x: np.ndarray) -> np.ndarray:
        """Λ x for x (6,) or (6, k) (a triangular solve with :attr:`chol`)."""
        if self.chol is None:
            assert self._Lam is not None
            return self._Lam @ x
        return dpotrs(self.chol, x)[0]

    @property
    def Lam(self) -> np.ndarray:
        """Λ (6, 6) [kg, kg m²] (computed on first use)."""
        if self._Lam is None:
            Lam = self.lam(np.eye(6))
            self._Lam = 0.5 * (Lam + Lam.T)
        return self._Lam

    def project(self, tau0: np.ndarray) -> np.ndarray:
        """Nᵀ τ0 = τ0 − Jᵀ Λ J M⁻¹ τ0 (n,)."""
        J = self.J
        return tau0 - J.T @ self.lam(J @ (self.Minv @ tau0))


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

    def __repr__(self) -> str:
        return f"CartesianImpedance({self.robot.name!r}, frame={self.frame!r}, {self.gains})"

    def update(self, q: np.ndarray, qd: np.ndarray) -> TaskTerms:
        """The model terms at (q, q̇) (one pinocchio pass each: M and its Cholesky factor
        (M⁻¹), C q̇ + g, J, J̇ q̇)."""
        model, data, fid = self.model, self.data, self.fid
        M_upper = pin.crba(model, data, q).copy()  # upper triangle filled
        pin.cholesky.decompose(model, data)  # of data.M, just computed
        Minv = pin.cholesky.computeMinv(model, data)  # full, symmetric (a new array)
        nle = pin.nonLinearEffects(model, data, q, qd).copy()
        J = pin.computeFrameJacobian(model, data, q, fid, LWA).copy()
        pin.forwardKinematics(model, data, q, qd, self._zero)
        pin.updateFramePlacement(model, data, fid)
        dJqd = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
        oMf = data.oMf[fid]
        A = J @ Minv @ J.T + self._eye6
        chol, info = dpotrf(A)
        terms = TaskTerms(
            J, M_upper, Minv, oMf.translation.copy(), oMf.rotation.copy(), J @ qd, dJqd, nle, chol
        )
        if info != 0:  # not positive definite in floating point: explicit inverse
            terms.chol = None
            Lam = np.linalg.pinv(A)
            terms._Lam = 0.5 * (Lam + Lam.T)
        return terms

    def law(
        self, terms: TaskTerms, pose_d: pin.SE3, twist_d: np.ndarray, accel_d: np.ndarray
    ) -> np.ndarray:
        """τ_prim (n,) for the desired pose, twist (6,) and acceleration (6,); sets
        ``terms.pose_error``."""
        e = np.empty(6)
        e[:3] = pose_d.translation - terms.position
        e[3:] = pin.log3(pose_d.rotation @ terms.rotation.T)
        terms.pose_error = e
        F = terms.lam(accel_d - terms.dJqd + self.K * e + self.D * (twist_d - terms.velocity))
        return terms.J.T @ F + terms.nle

    def terms(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        pose_d: pin.SE3,
        twist_d: np.ndarray,
        accel_d: np.ndarray,
    ) -> tuple[np.ndarray, TaskTerms]:
        """τ_prim (n,) and the reusable terms of this step (:meth:`update` + :meth:`law`)."""
        terms = self.update(q, qd)
        return self.law(terms, pose_d, twist_d, accel_d), terms

    def null_damping(self, qd: np.ndarray, M: np.ndarray) -> np.ndarray:
        """Unprojected null-space damping torque −d_null diag(M) q̇ (n,) (M: full or its
        upper triangle)."""
        return -self.gains.d_null * np.diag(M) * qd
