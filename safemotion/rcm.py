"""Trocar geometry and the remote-centre-of-motion (RCM) kinematics of From et al.

Two layers, one module:

1. **General constraint** (:class:`RcmConstraint`), for any catalogue robot with a straight
   shaft: the trocar point ``p_t`` (world), the shaft line ``o + s d`` (``o`` the origin and
   ``d = R d_local`` the unit axis of ``shaft_frame``), and

   * the *lateral error* ``e(q) = Bᵀ Rᵀ (p_t - o)`` [(2,)] [m]: the 2-vector from the shaft
     line to ``p_t`` in the shaft's cross-section (``B`` (3, 2): an orthonormal basis of the
     plane orthogonal to ``d_local``, fixed in the shaft frame; for ``d_local = +z`` it is the
     frame's x and y axes);
   * the *line coordinate* ``s(q) = d_localᵀ Rᵀ (p_t - o)`` [m] of the trocar on the shaft
     (the insertion depth when the shaft frame sits at the distal end and ``d`` points back);
   * ``J_rcm(q)`` [(2, n)]: the cross-section components of the velocity of the shaft point
     that coincides with the trocar, ``J_rcm q̇ = Bᵀ Rᵀ (v_o + ω × (p_t - o))``. Exactly
     (at any q, on the constraint or not) ``ė = -J_rcm q̇``; the finite-difference test
     checks this identity;
   * ``J̇_rcm q̇`` [(2,)]: the drift term, ``d/dt (J_rcm q̇) = J_rcm q̈ + J̇_rcm q̇``.

   One definition (:func:`lateral_terms`) serves numpy (pinocchio kinematics, for the QP
   controller) and CasADi (the twin's symbolic kinematics, for the planner's equality
   constraint ``e(q) = 0``). Numerically ``J̇_rcm q̇`` comes from pinocchio's drift
   accelerations (closed form below); symbolically from ``jtimes`` of ``J_rcm q̇``.

2. **The paper's closed form** (:class:`PaperRcm`) for the 6-DoF arm + shaft + 2-DoF wrist of
   ``ur5_rcm`` / ``panda_rcm``: frame F_r = ``shaft`` (last robot link, z along the shaft),
   F_w = ``wrist`` (shaft tip, same orientation as F_r), F_e = ``ee``; wrist joints ``q7``,
   ``q8`` both about x, link ``l7`` between them, ``l8 = 0`` (eq. 13). Twists are body twists
   ``V = [v; ω]`` (pinocchio ``LOCAL``). Distances from forward kinematics (§3.6): ``a`` from
   F_r to the entry point along the shaft axis, ``b = L - a`` from the entry point to the
   wrist (``L`` the shaft length).

   Equations implemented (numbers of the paper): 7 (entry-point velocity), 13-17 (wrist
   geometry, ``Ad_{g_ew}``, wrist Jacobian), 19 (constrained end-effector twist), 20 (its
   spherical-wrist approximation ``l7 → 0``), 25-27 (unconstrained map ``J_er``), 32-37
   (constraint and the variables v1, v2), 38/39 (``J_ep^m``) and 40 (the map back to the
   robot twist and wrist rates).

   **Rebuilt equations.** The text conversion garbled eq. 19, 27 and 38 (and the printed
   eq. 40: its ω_y row lost the entry ``-1/a``). They are rebuilt here from eq. 12
   ``V_e = Ad_{g_ew} V_w + V_we`` with eq. 13-17: writing ``c = cos q78``, ``s = sin q78``,

   * eq. 27 (robot twist V_r and wrist rates -> V_e)::

       v_ex = v_x + ((a+b) + l7 c7) ω_y + l7 s7 ω_z
       v_ey = c v_y + s v_z - ((a+b) c + l7 c8) ω_x - l7 c8 q̇7
       v_ez = -s v_y + c v_z + ((a+b) s + l7 s8) ω_x + l7 s8 q̇7
       ω_ex = ω_x + q̇7 + q̇8,  ω_ey = c ω_y + s ω_z,  ω_ez = -s ω_y + c ω_z

   * eq. 19: the same with the entry-point constraint (eq. 10: v_x = -a ω_y, v_y = a ω_x),
     i.e. (a + b) replaced by b and v_x, v_y dropped;
   * eq. 38/39: eq. 27 with v_x = v1, ω_y = -v1/a, v_y = v2, ω_x = v2/a. The result agrees
     with the printed eq. 39 entry by entry.

   **Finding: J_ep^m is singular for every configuration.** With both wrist axes parallel
   to the shaft's x axis, the rows (v_ex, ω_ey, ω_ez) of eq. 39 depend on the two inputs
   (v1, ω_z) only, so ``rank J_ep^m = 5``: the end effector's x axis stays the shaft's x axis
   and must stay orthogonal to the vector from the trocar to the end effector,
   ``x_eᵀ (p_e - p_t) = 0`` (:meth:`PaperRcm.pose_feasibility`). Reachable end-effector poses
   form a 5-D set and one input combination (of v2, v_z, q̇7, q̇8: three parallel pivot axes
   plus insertion) is a self-motion. The paper's ``(J_ep^m)^{-1}`` does not exist; the
   controllers use a weighted pseudo-inverse (:meth:`PaperRcm.solve`) that gives the
   least-squares twist and the minimum-norm inputs, plus a null-space term for the wrist.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from safemotion.exceptions import ModelError, RcmError
from safemotion.model import LWA, RobotModel
from safemotion.num import NumOrSym

__all__ = [
    "PaperRcm",
    "RcmConstraint",
    "cross3",
    "cross_section_basis",
    "lateral_terms",
    "rcm_ik",
]

LOCAL = pin.ReferenceFrame.LOCAL


# ------------------------------------------------------------------------------------------
# General constraint
# ------------------------------------------------------------------------------------------


def cross_section_basis(axis_local: np.ndarray) -> np.ndarray:
    """Orthonormal basis (3, 2) of the plane orthogonal to a unit shaft axis (shaft frame).

    For ``+z`` it is (x, y) of the frame; otherwise ``b1`` is the frame axis least aligned
    with the shaft, made orthogonal, and ``b2 = d × b1`` (right-handed (b1, b2, d)).
    """
    d = np.asarray(axis_local, dtype=float).reshape(3)
    d = d / np.linalg.norm(d)
    if np.allclose(d, [0.0, 0.0, 1.0]):
        return np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    k = int(np.argmin(np.abs(d)))
    e = np.zeros(3)
    e[k] = 1.0
    b1 = e - (e @ d) * d
    b1 /= np.linalg.norm(b1)
    b2 = np.cross(d, b1)
    return np.column_stack([b1, b2])


def _skew_np(x: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for 3-vectors (np.cross costs ~10 µs on 3-vectors; this ~1 µs)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _skew_ca(x: Any) -> Any:
    z = ca.SX(0) if isinstance(x, ca.SX) else 0
    return ca.vertcat(
        ca.horzcat(z, -x[2], x[1]), ca.horzcat(x[2], z, -x[0]), ca.horzcat(-x[1], x[0], z)
    )


def lateral_terms(
    o: NumOrSym,
    R: NumOrSym,
    Jv: NumOrSym,
    Jw: NumOrSym,
    p_t: NumOrSym,
    B: NumOrSym,
    d: NumOrSym,
    skew: Callable[[NumOrSym], NumOrSym],
) -> tuple[NumOrSym, NumOrSym, NumOrSym]:
    """The one definition: (e (2,), s, J_rcm (2, n)) from the shaft frame's kinematics.

    Works on numpy arrays and CasADi expressions alike (``skew`` picks the backend).

    Args:
        o, R: shaft frame origin (3,) [m] and rotation (3, 3) (world).
        Jv, Jw: LOCAL_WORLD_ALIGNED Jacobian rows (3, n) of the shaft frame.
        p_t: trocar point (3,) [m] (world).
        B: cross-section basis (3, 2) in the shaft frame; d: shaft axis (3,) in the frame.
    """
    r = p_t - o
    r_local = R.T @ r
    e = B.T @ r_local
    s = d.T @ r_local
    J = B.T @ (R.T @ (Jv - skew(r) @ Jw))
    return e, s, J


class RcmConstraint:
    """The trocar constraint of a robot with a shaft (module docstring, layer 1).

    Args:
        robot: the robot.
        position: trocar point (3,) [m], world.
        shaft_frame: frame whose origin and ``shaft_axis`` define the shaft line.
        shaft_axis: unit direction of the shaft line in ``shaft_frame`` (3,).
        depth_min, depth_max: allowed range of the line coordinate ``s`` [m] (or None).
    """

    def __init__(
        self,
        robot: RobotModel,
        position: np.ndarray,
        shaft_frame: str,
        shaft_axis: np.ndarray | None = None,
        depth_min: float | None = None,
        depth_max: float | None = None,
    ) -> None:
        self.robot = robot
        self.position = np.asarray(position, dtype=float).reshape(3).copy()
        self.shaft_frame = shaft_frame
        self.fid = robot.frame_id(shaft_frame)
        axis = np.array([0.0, 0.0, 1.0]) if shaft_axis is None else np.asarray(shaft_axis, float)
        self.axis = axis / np.linalg.norm(axis)
        self.B = cross_section_basis(self.axis)
        self.depth_min, self.depth_max = depth_min, depth_max
        self._data = robot.model.createData()

    @classmethod
    def from_trocar(cls, robot: RobotModel, trocar: Any) -> RcmConstraint:
        """From a scenario's :class:`~safemotion.scenario.Trocar`."""
        return cls(
            robot,
            trocar.position,
            trocar.shaft_frame,
            trocar.shaft_axis,
            trocar.depth_min,
            trocar.depth_max,
        )

    def __repr__(self) -> str:
        p = np.array2string(self.position, precision=4)
        return (
            f"RcmConstraint({self.robot.name!r}, trocar={p}, shaft_frame={self.shaft_frame!r},"
            f" axis={np.array2string(self.axis, precision=3)})"
        )

    # ------------------------------------------------------------------------- numeric
    def _kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        model, data = self.robot.model, self._data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        oMf = data.oMf[self.fid]
        J = pin.getFrameJacobian(model, data, self.fid, LWA)
        return oMf.translation, oMf.rotation, J

    def error(self, q: np.ndarray) -> np.ndarray:
        """Lateral error e(q) (2,) [m]: from the shaft line to the trocar, cross-section."""
        return self.terms(q)[0]

    def depth(self, q: np.ndarray) -> float:
        """Line coordinate s(q) [m] of the trocar on the shaft line."""
        return self.terms(q)[1]

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_rcm(q) (2, n): lateral velocity of the coincident shaft point; ė = -J_rcm q̇."""
        return self.terms(q)[2]

    def terms(self, q: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """(e (2,) [m], s [m], J_rcm (2, n)) in one kinematics pass."""
        o, R, J = self._kinematics(self.robot.check_q(q))
        e, s, Jr = lateral_terms(o, R, J[:3], J[3:], self.position, self.B, self.axis, _skew_np)
        return np.asarray(e), float(s), np.asarray(Jr)

    def terms_from_data(self, data: pin.Data) -> tuple[np.ndarray, float, np.ndarray]:
        """As :meth:`terms`, from a ``data`` on which the caller already ran
        ``computeJointJacobians`` and ``updateFramePlacements`` (control loops)."""
        oMf = data.oMf[self.fid]
        J = pin.getFrameJacobian(self.robot.model, data, self.fid, LWA)
        e, s, Jr = lateral_terms(
            oMf.translation, oMf.rotation, J[:3], J[3:], self.position, self.B, self.axis, _skew_np
        )
        return np.asarray(e), float(s), np.asarray(Jr)

    def jdot_qdot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """J̇_rcm q̇ (2,) [m/s²] (drift: d/dt(J_rcm q̇) at q̈ = 0).

        Closed form: with w = v_o + ω × r, r = p_t - o, a_o and α the drift accelerations of
        the frame (pinocchio, q̈ = 0): J̇q̇ = Bᵀ Rᵀ (a_o + α × r - ω × v_o - ω × w).
        """
        model, data = self.robot.model, self._data
        q = self.robot.check_q(q)
        qd = np.asarray(qd, dtype=float)
        pin.forwardKinematics(model, data, q, qd, np.zeros(self.robot.n))
        pin.updateFramePlacements(model, data)
        return self.jdot_qdot_from_data(data)

    def jdot_qdot_from_data(self, data: pin.Data) -> np.ndarray:
        """As :meth:`jdot_qdot`, from a ``data`` on which the caller already ran the kinematics
        at (q, q̇, q̈ = 0) and ``updateFramePlacements`` (e.g. ``computeAllTerms``: control
        loops)."""
        model = self.robot.model
        oMf = data.oMf[self.fid]
        o, R = oMf.translation, oMf.rotation
        vel = pin.getFrameVelocity(model, data, self.fid, LWA)
        acc = pin.getFrameClassicalAcceleration(model, data, self.fid, LWA)
        v_o, w_ = vel.linear, vel.angular
        a_o, alpha = acc.linear, acc.angular
        r = self.position - o
        w = v_o + cross3(w_, r)
        return self.B.T @ (R.T @ (a_o + cross3(alpha, r) - cross3(w_, v_o + w)))

    def within_depth(self, s: float) -> bool:
        """``s`` inside [depth_min, depth_max] (bounds that are None are ignored)."""
        lo = -np.inf if self.depth_min is None else self.depth_min
        hi = np.inf if self.depth_max is None else self.depth_max
        return bool(lo <= s <= hi)

    # -------------------------------------------------------------------------- CasADi
    def error_expr(self, q: Any) -> tuple[Any, Any, Any]:
        """(e (2, 1), s, J_rcm (2, n)) as CasADi expressions of q (SX or MX)."""
        twin = self.robot.casadi
        o, R = twin.frame_pose_expr(q, self.shaft_frame)
        J = twin.frame_jacobian_expr(q, self.shaft_frame)
        return lateral_terms(
            o,
            R,
            J[:3, :],
            J[3:, :],
            ca.DM(self.position),
            ca.DM(self.B),
            ca.DM(self.axis),
            _skew_ca,
        )

    def jdot_qdot_expr(self, q: Any, qd: Any) -> Any:
        """J̇_rcm q̇ (2, 1) as a CasADi expression (``jtimes`` of J_rcm q̇ along q̇)."""
        _, _, J = self.error_expr(q)
        return ca.jtimes(J @ qd, q, qd)

    @cached_property
    def casadi_function(self) -> ca.Function:
        """Function (q, qd) -> (e (2,), s, J (2, n), Jdqd (2,)), SX."""
        q = ca.SX.sym("q", self.robot.n)
        qd = ca.SX.sym("qd", self.robot.n)
        e, s, J = self.error_expr(q)
        jd = ca.jtimes(J @ qd, q, qd)
        return ca.Function("rcm", [q, qd], [e, s, J, jd], ["q", "qd"], ["e", "s", "J", "Jdqd"])


# ------------------------------------------------------------------------------------------
# The paper's closed form
# ------------------------------------------------------------------------------------------


@dataclass(slots=True)
class RcmState:
    """The paper's geometric quantities at one configuration.

    Attributes:
        a: F_r origin to the entry point along the shaft axis [m].
        b: entry point to the wrist, ``L - a`` [m].
        q7, q8: wrist angles [rad].
        lateral: lateral offset of the trocar from the shaft axis in F_r (x, y) [m].
    """

    a: float
    b: float
    q7: float
    q8: float
    lateral: np.ndarray


class PaperRcm:
    """Closed-form RCM kinematics of From et al. for a robot built like ``ur5_rcm``.

    Args:
        robot: a robot with frames ``shaft``, ``wrist``, ``ee`` and wrist joints
            ``wrist_q7``, ``wrist_q8`` about x (the catalogue's ``ur5_rcm``, ``panda_rcm``).
        trocar: trocar point (3,) [m], world.

    Raises:
        ModelError: the robot does not have that structure.
    """

    def __init__(
        self,
        robot: RobotModel,
        trocar: np.ndarray,
        shaft_frame: str = "shaft",
        wrist_frame: str = "wrist",
        ee_frame: str = "ee",
        wrist_joints: tuple[str, str] = ("wrist_q7", "wrist_q8"),
    ) -> None:
        self.robot = robot
        self.trocar = np.asarray(trocar, dtype=float).reshape(3).copy()
        model = robot.model
        for f in (shaft_frame, wrist_frame, ee_frame):
            if not model.existFrame(f):
                raise ModelError(
                    f"robot {robot.name}: the paper's RCM kinematics needs frames shaft, wrist, "
                    f"ee; {f!r} is missing (robots built like this: ur5_rcm, panda_rcm)"
                )
        for j in wrist_joints:
            if j not in robot.joint_names:
                raise ModelError(f"robot {robot.name}: no wrist joint {j!r}")
        self.f_r, self.f_w, self.f_e = (
            robot.frame_id(f) for f in (shaft_frame, wrist_frame, ee_frame)
        )
        self.i7, self.i8 = (robot.joint_names.index(j) for j in wrist_joints)
        j7, j8 = (model.getJointId(j) for j in wrist_joints)
        for j in (j7, j8):
            if model.joints[j].shortname() != "JointModelRX":
                raise ModelError(f"robot {robot.name}: wrist joint {model.names[j]} is not about x")
        X8 = model.jointPlacements[j8]
        t8 = np.asarray(X8.translation)
        if abs(t8[0]) > 1e-12 or abs(t8[1]) > 1e-12 or not np.allclose(X8.rotation, np.eye(3)):
            raise ModelError("wrist: q8 must sit on the z axis of the q7 link (eq. 13)")
        #: wrist link length l7 [m]
        self.l7 = float(t8[2])
        fr, fw = model.frames[self.f_r], model.frames[self.f_w]
        if fr.parentJoint != fw.parentJoint:
            raise ModelError("shaft and wrist frames must be on the same link")
        rel = fr.placement.inverse() * fw.placement
        if not np.allclose(rel.rotation, np.eye(3)) or not np.allclose(rel.translation[:2], 0):
            raise ModelError("the wrist frame must sit on the shaft's z axis, same orientation")
        #: shaft length L = a + b [m]
        self.L = float(rel.translation[2])
        #: arm joints (the ones that move F_r), robot order
        self.arm = [i for i in range(robot.n) if i not in (self.i7, self.i8)]
        self._data = model.createData()

    def __repr__(self) -> str:
        return (
            f"PaperRcm({self.robot.name!r}, trocar={np.array2string(self.trocar, precision=4)}, "
            f"L={self.L:g} m, l7={self.l7:g} m)"
        )

    # ------------------------------------------------------------------- kinematics
    def state(self, q: np.ndarray) -> RcmState:
        """a, b (§3.6, from forward kinematics), wrist angles and the lateral offset."""
        model, data = self.robot.model, self._data
        pin.framesForwardKinematics(model, data, self.robot.check_q(q))
        return self._state_from(q, data.oMf[self.f_r])

    def _state_from(self, q: np.ndarray, oMr: pin.SE3) -> RcmState:
        r_local = oMr.rotation.T @ (self.trocar - oMr.translation)
        a = float(r_local[2])
        return RcmState(a, self.L - a, float(q[self.i7]), float(q[self.i8]), r_local[:2].copy())

    def body_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, pin.SE3, pin.SE3]:
        """LOCAL (body) Jacobians (6, n) of F_r and F_e, and their poses (one pass)."""
        model, data = self.robot.model, self._data
        pin.computeJointJacobians(model, data, self.robot.check_q(q))
        pin.updateFramePlacements(model, data)
        Jr = pin.getFrameJacobian(model, data, self.f_r, LOCAL)
        Je = pin.getFrameJacobian(model, data, self.f_e, LOCAL)
        return Jr, Je, data.oMf[self.f_r], data.oMf[self.f_e]

    # ------------------------------------------------------------------ equations
    @staticmethod
    def entry_point_velocity(V_r: np.ndarray, a: float) -> np.ndarray:
        """Eq. 7: linear velocity (3,) of the entry point in F_r from the robot twist."""
        v, w = V_r[:3], V_r[3:]
        return np.array([v[0] + a * w[1], v[1] - a * w[0], v[2]])

    @staticmethod
    def v1_v2(V_r: np.ndarray, a: float) -> tuple[float, float]:
        """Eq. 36-37 read backwards: v1 = v_x^r, v2 = v_y^r (valid on the constraint)."""
        return float(V_r[0]), float(V_r[1])

    @staticmethod
    def map_eq40(a: float) -> np.ndarray:
        """Eq. 40 (8, 6): (v1, v2, v_z, ω_z, q̇7, q̇8) -> (V_r (6,), q̇7, q̇8).

        Rebuilt (the printed matrix lost ω_y = -v1/a): v_x = v1, v_y = v2, ω_x = v2/a,
        ω_y = -v1/a (eq. 36-37).
        """
        if abs(a) < 1e-9:
            raise RcmError("eq. 40: a = 0 (the trocar is at the robot frame F_r): singular")
        M = np.zeros((8, 6))
        M[0, 0] = 1.0
        M[1, 1] = 1.0
        M[2, 2] = 1.0
        M[3, 1] = 1.0 / a
        M[4, 0] = -1.0 / a
        M[5, 3] = 1.0
        M[6, 4] = 1.0
        M[7, 5] = 1.0
        return M

    @staticmethod
    def ad_ew(l7: float, q7: float, q8: float) -> np.ndarray:
        """Eq. 16: Ad_{g_ew} (6, 6) for twists [v; ω]."""
        c, s = np.cos(q7 + q8), np.sin(q7 + q8)
        c7, s7, c8, s8 = np.cos(q7), np.sin(q7), np.cos(q8), np.sin(q8)
        R = np.array([[1.0, 0, 0], [0, c, s], [0, -s, c]])
        A = np.zeros((6, 6))
        A[:3, :3] = R
        A[3:, 3:] = R
        A[:3, 3:] = [[0, l7 * c7, l7 * s7], [-l7 * c8, 0, 0], [l7 * s8, 0, 0]]
        return A

    @staticmethod
    def wrist_jacobian(l7: float, q8: float) -> np.ndarray:
        """Eq. 17: body Jacobian (6, 2) of F_e w.r.t. (q7, q8)."""
        return np.array(
            [[0, 0], [-l7 * np.cos(q8), 0], [l7 * np.sin(q8), 0], [1, 1], [0, 0], [0, 0.0]]
        )

    @staticmethod
    def J_er(a: float, b: float, l7: float, q7: float, q8: float) -> np.ndarray:
        """Eq. 27 (rebuilt) (6, 8): (V_r, q̇7, q̇8) -> V_e, no constraint."""
        c, s = np.cos(q7 + q8), np.sin(q7 + q8)
        c7, s7, c8, s8 = np.cos(q7), np.sin(q7), np.cos(q8), np.sin(q8)
        L = a + b
        return np.array(
            [
                [1, 0, 0, 0, L + l7 * c7, l7 * s7, 0, 0],
                [0, c, s, -(L * c + l7 * c8), 0, 0, -l7 * c8, 0],
                [0, -s, c, L * s + l7 * s8, 0, 0, l7 * s8, 0],
                [0, 0, 0, 1, 0, 0, 1, 1],
                [0, 0, 0, 0, c, s, 0, 0],
                [0, 0, 0, 0, -s, c, 0, 0],
            ],
            dtype=float,
        )

    @staticmethod
    def J_constrained(b: float, l7: float, q7: float, q8: float) -> np.ndarray:
        """Eq. 19 (rebuilt) (6, 6): (v_z, ω_x, ω_y, ω_z, q̇7, q̇8) -> V_e on the constraint."""
        c, s = np.cos(q7 + q8), np.sin(q7 + q8)
        c7, s7, c8, s8 = np.cos(q7), np.sin(q7), np.cos(q8), np.sin(q8)
        return np.array(
            [
                [0, 0, b + l7 * c7, l7 * s7, 0, 0],
                [s, -(b * c + l7 * c8), 0, 0, -l7 * c8, 0],
                [c, b * s + l7 * s8, 0, 0, l7 * s8, 0],
                [0, 1, 0, 0, 1, 1],
                [0, 0, c, s, 0, 0],
                [0, 0, -s, c, 0, 0],
            ],
            dtype=float,
        )

    @staticmethod
    def J_spherical(b: float, q78: float) -> np.ndarray:
        """Eq. 20 (6, 6): eq. 19 with l7 = 0 (spherical wrist), same inputs."""
        return PaperRcm.J_constrained(b, 0.0, q78, 0.0)

    @staticmethod
    def J_ep_m(a: float, b: float, l7: float, q7: float, q8: float) -> np.ndarray:
        """Eq. 39 (6, 6): (v1, v2, v_z, ω_z, q̇7, q̇8) -> V_e; equals eq. 27 @ eq. 40."""
        if abs(a) < 1e-9:
            raise RcmError("eq. 39: a = 0 (the trocar is at the robot frame F_r): singular")
        c, s = np.cos(q7 + q8), np.sin(q7 + q8)
        c7, s7, c8, s8 = np.cos(q7), np.sin(q7), np.cos(q8), np.sin(q8)
        return np.array(
            [
                [-(b + l7 * c7) / a, 0, 0, l7 * s7, 0, 0],
                [0, -(b * c + l7 * c8) / a, s, 0, -l7 * c8, 0],
                [0, (b * s + l7 * s8) / a, c, 0, l7 * s8, 0],
                [0, 1 / a, 0, 0, 1, 1],
                [-c / a, 0, 0, s, 0, 0],
                [s / a, 0, 0, c, 0, 0],
            ],
            dtype=float,
        )

    # --------------------------------------------------------------------- inverse
    def solve(
        self,
        st: RcmState,
        V_e: np.ndarray,
        length_scale: float = 0.05,
        u_null: Sequence[float] | np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Weighted pseudo-inverse of eq. 39 (J_ep^m has rank 5, module docstring).

        Rows are weighted ``diag(1, 1, 1, ℓ, ℓ, ℓ)`` and inputs scaled so that angular rates
        count as ``ℓ`` times metres per second (``ℓ = length_scale`` [m]): the least-squares
        end-effector twist error is in m/s, and the inputs are of minimum scaled norm.

        The matrix splits exactly into two blocks: rows (v_ex, ω_ey, ω_ez) x inputs
        (v1, ω_z) (3 x 2, rank 2: the least-squares block) and rows (v_ey, v_ez, ω_ex) x
        inputs (v2, v_z, q̇7, q̇8) (3 x 4, rank 3 for b > 0: the minimum-norm block with the
        one self-motion). Its pseudo-inverse is the pseudo-inverse of each block, computed
        here by two small normal-equation solves (the control loop); ``solve_svd`` is the
        generic SVD reference.

        Args:
            st: the state (a, b, q7, q8).
            V_e: desired end-effector body twist (6,).
            u_null: preferred inputs (6 floats or (6,)) projected onto the null space
                (the self-motion).

        Returns:
            u (6,) = (v1, v2, v_z, ω_z, q̇7, q̇8) and the achieved twist J_ep^m u (6,).
        """
        u, _, res = self.solve_floats(st.a, st.b, st.q7, st.q8, V_e.tolist(), length_scale, u_null)
        achieved = np.array(
            [
                V_e[0] - res[0],
                V_e[1],
                V_e[2],
                V_e[3],
                V_e[4] - res[1] / length_scale,
                V_e[5] - res[2] / length_scale,
            ]
        )
        return np.array(u), achieved

    def solve_floats(
        self,
        a: float,
        b: float,
        q7: float,
        q8: float,
        V: list[float],
        ell: float,
        u_null: Sequence[float] | np.ndarray | None = None,
    ) -> tuple[list[float], float, tuple[float, float, float]]:
        """:meth:`solve` on plain floats (the control loop): (u (6 floats), weighted norm of
        the twist residual [m/s], block-A residual (v_ex, ℓ ω_ey, ℓ ω_ez))."""
        l7 = self.l7
        if abs(a) < 1e-9 or b + l7 * math.cos(q7) <= 1e-9:
            raise RcmError(f"J_ep^m: a = {a:.4g} m, b = {b:.4g} m: the wrist is not inside")
        c, s = math.cos(q7 + q8), math.sin(q7 + q8)
        c7, s7 = math.cos(q7), math.sin(q7)
        c8, s8 = math.cos(q8), math.sin(q8)
        # block A: rows (v_ex, ℓ ω_ey, ℓ ω_ez), scaled inputs (v1, ℓ ω_z)
        a1 = (-(b + l7 * c7) / a, -ell * c / a, ell * s / a)
        a2 = (l7 * s7 / ell, s, c)
        ya = (V[0], ell * V[4], ell * V[5])
        g11 = a1[0] * a1[0] + a1[1] * a1[1] + a1[2] * a1[2]
        g12 = a1[0] * a2[0] + a1[1] * a2[1] + a1[2] * a2[2]
        g22 = a2[0] * a2[0] + a2[1] * a2[1] + a2[2] * a2[2]
        r1 = a1[0] * ya[0] + a1[1] * ya[1] + a1[2] * ya[2]
        r2 = a2[0] * ya[0] + a2[1] * ya[1] + a2[2] * ya[2]
        det = g11 * g22 - g12 * g12
        x1 = (g22 * r1 - g12 * r2) / det
        x4 = (g11 * r2 - g12 * r1) / det
        # block B: rows (v_ey, v_ez, ℓ ω_ex), scaled inputs (v2, v_z, ℓ q̇7, ℓ q̇8)
        b0 = (-(b * c + l7 * c8) / a, s, -l7 * c8 / ell, 0.0)
        b1 = ((b * s + l7 * s8) / a, c, l7 * s8 / ell, 0.0)
        b2 = (ell / a, 0.0, 1.0, 1.0)
        yb0, yb1, yb2 = V[1], V[2], ell * V[3]
        if u_null is not None:
            z = (float(u_null[1]), float(u_null[2]), ell * u_null[4], ell * u_null[5])
            yb0 -= b0[0] * z[0] + b0[1] * z[1] + b0[2] * z[2]
            yb1 -= b1[0] * z[0] + b1[1] * z[1] + b1[2] * z[2]
            yb2 -= b2[0] * z[0] + b2[2] * z[2] + b2[3] * z[3]
        else:
            z = (0.0, 0.0, 0.0, 0.0)
        m00 = b0[0] * b0[0] + b0[1] * b0[1] + b0[2] * b0[2]
        m11 = b1[0] * b1[0] + b1[1] * b1[1] + b1[2] * b1[2]
        m22 = b2[0] * b2[0] + b2[2] * b2[2] + b2[3] * b2[3]
        m01 = b0[0] * b1[0] + b0[1] * b1[1] + b0[2] * b1[2]
        m02 = b0[0] * b2[0] + b0[2] * b2[2]
        m12 = b1[0] * b2[0] + b1[2] * b2[2]
        # symmetric 3 x 3 inverse by cofactors
        c00 = m11 * m22 - m12 * m12
        c01 = m12 * m02 - m01 * m22
        c02 = m01 * m12 - m11 * m02
        c11 = m00 * m22 - m02 * m02
        c12 = m02 * m01 - m00 * m12
        c22 = m00 * m11 - m01 * m01
        detm = m00 * c00 + m01 * c01 + m02 * c02
        l0 = (c00 * yb0 + c01 * yb1 + c02 * yb2) / detm
        l1 = (c01 * yb0 + c11 * yb1 + c12 * yb2) / detm
        l2 = (c02 * yb0 + c12 * yb1 + c22 * yb2) / detm
        xb0 = z[0] + b0[0] * l0 + b1[0] * l1 + b2[0] * l2
        xb1 = z[1] + b0[1] * l0 + b1[1] * l1
        xb2 = z[2] + b0[2] * l0 + b1[2] * l1 + b2[2] * l2
        xb3 = z[3] + b2[3] * l2
        u = [x1, xb0, xb1, x4 / ell, xb2 / ell, xb3 / ell]
        # block B has full row rank: only block A leaves a residual (the unreachable twist)
        res = (
            ya[0] - a1[0] * x1 - a2[0] * x4,
            ya[1] - a1[1] * x1 - a2[1] * x4,
            ya[2] - a1[2] * x1 - a2[2] * x4,
        )
        return u, math.sqrt(res[0] ** 2 + res[1] ** 2 + res[2] ** 2), res

    def solve_svd(
        self,
        st: RcmState,
        V_e: np.ndarray,
        length_scale: float = 0.05,
        u_null: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`solve` by a generic SVD pseudo-inverse (reference for tests)."""
        J = self.J_ep_m(st.a, st.b, self.l7, st.q7, st.q8)
        ell = length_scale
        w = np.array([1.0, 1.0, 1.0, ell, ell, ell])
        su = np.array([1.0, 1.0, 1.0, 1 / ell, 1 / ell, 1 / ell])
        A = (w[:, None] * J) * su[None, :]
        Ap = np.linalg.pinv(A, rcond=1e-9)
        u = su * (Ap @ (w * V_e))
        if u_null is not None:
            u = u + su * ((np.eye(6) - Ap @ A) @ (u_null / su))
        return u, J @ u

    def pose_feasibility(self, p_e: np.ndarray, R_e: np.ndarray) -> float:
        """x_eᵀ (p_e - p_t) [m]: 0 for every pose the parallel-axis wrist can reach."""
        return float(R_e[:, 0] @ (np.asarray(p_e, float) - self.trocar))


# ------------------------------------------------------------------------------------------
# Inverse kinematics through the trocar
# ------------------------------------------------------------------------------------------


def rcm_ik(
    robot: RobotModel,
    rcm: RcmConstraint,
    target: pin.SE3,
    frame: str,
    q_init: np.ndarray,
    q_posture: np.ndarray | None = None,
    posture_gain: float = 0.05,
    tol: float = 1e-9,
    max_iter: int = 400,
    wrist_balance: tuple[int, int] | None = None,
) -> np.ndarray:
    """Configuration (n,) that puts ``frame`` at ``target`` with the shaft through the trocar.

    Levenberg-Marquardt on the stacked residual [lateral error (2); position (3); rotation
    (3)] with a null-space pull toward ``q_posture`` (and, with ``wrist_balance = (i7, i8)``,
    toward q7 = q8, the self-motion of the parallel-axis wrist). Joints are clipped to their
    limits. Deterministic.

    Raises:
        RcmError: no configuration within the joint limits reaches the pose through the
            trocar (the message gives the remaining lateral and pose errors and the insertion
            depth), or the insertion depth is outside the trocar's range.
    """
    q = robot.check_q(q_init).copy()
    q_post = q.copy() if q_posture is None else robot.check_q(q_posture)
    lo, hi = robot.limits.q_min, robot.limits.q_max
    n = robot.n
    err = np.inf
    e_l = e_p = e_o = np.zeros(3)
    for it in range(max_iter):
        e_l, s, Jr = rcm.terms(q)
        p, R = robot.frame_pose(q, frame)
        e_p = target.translation - p
        e_o = R @ pin.log3(R.T @ target.rotation)
        res = np.r_[e_l, e_p, e_o]
        err = float(np.linalg.norm(res))
        if err < tol:
            break
        # ė = -J_rcm q̇: the step J_rcm dq = e drives the lateral error to zero
        J = np.vstack([Jr, robot.frame_jacobian(q, frame)])
        lam = 1e-8 + 1e-2 * err**2
        dq = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(J.shape[0]), res)
        if it < max_iter // 2:
            N = np.eye(n) - np.linalg.pinv(J, rcond=1e-6) @ J
            pull = q_post - q
            if wrist_balance is not None:
                i7, i8 = wrist_balance
                d = 0.5 * (q[i7] - q[i8])
                pull[i7], pull[i8] = -d, d
            dq += posture_gain * N @ pull
        q = np.clip(q + dq, lo, hi)
    s = rcm.depth(q)
    if err > 1e-6:
        at_limit = [
            robot.joint_names[i] for i in range(n) if q[i] <= lo[i] + 1e-9 or q[i] >= hi[i] - 1e-9
        ]
        limits = f"; joints at their limits: {', '.join(at_limit)}" if at_limit else ""
        raise RcmError(
            f"no configuration of {robot.name} within its joint limits puts {frame!r} at "
            f"{np.round(target.translation, 4).tolist()} with the shaft through the trocar at "
            f"{np.round(rcm.position, 4).tolist()}: remaining lateral error "
            f"{np.linalg.norm(e_l) * 1e3:.3g} mm, position error {np.linalg.norm(e_p) * 1e3:.3g}"
            f" mm, rotation error {np.linalg.norm(e_o):.3g} rad (trocar out of reach, pose not "
            f"reachable through it, or a joint at its limit){limits}"
        )
    if not rcm.within_depth(s):
        raise RcmError(
            f"pose {np.round(target.translation, 4).tolist()} puts the trocar at line "
            f"coordinate s = {s:.4f} m, outside the insertion range "
            f"[{rcm.depth_min}, {rcm.depth_max}] m"
        )
    return q
