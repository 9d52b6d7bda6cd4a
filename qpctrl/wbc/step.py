"""What a QP task or constraint reads: the step's data, the same for both builds.

The controller's QP is built twice from one set of task and constraint objects
(``qpctrl.wbc.tasks``, ``qpctrl.wbc.constraints``): by :meth:`QPTrackingController.build_reference`
in numpy (the reference, and the path used with armature) and by ``qpctrl.wbc.compiled`` as
CasADi expressions turned into C. Each object writes its rows once, against :class:`StepData`
and an :class:`Ops` backend (:data:`NUMPY` or :data:`CASADI`, the pattern of
``safemotion.safety.curves``); each build fills :class:`StepData` its own way (pinocchio
calls in numpy; expressions of ``data.J``, ``data.dJ`` and the frame placements in CasADi).

Shapes: n joints. Vectors are 1-D arrays (n,) in numpy and column expressions (n, 1) in
CasADi; both index and slice alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from safemotion.safety import POI

BIG = 1e20  # "no bound" for the QP (not inf)


def _np_skew(p: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def _ca_skew(p: Any) -> Any:
    return ca.vertcat(
        ca.horzcat(0, -p[2], p[1]), ca.horzcat(p[2], 0, -p[0]), ca.horzcat(-p[1], p[0], 0)
    )


def _ca_cross(a: Any, b: Any) -> Any:
    return ca.vertcat(
        a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]
    )


def _ca_log3(R: Any) -> Any:
    """so(3) logarithm: θ a with s = vee(R − Rᵀ)/2 = sin θ a, θ = atan2(|s|, (tr R − 1)/2)
    (accurate at small angles, where the tracking errors are; as pinocchio's log3 away from
    θ = π)."""
    s = 0.5 * ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
    ns = ca.sqrt(ca.dot(s, s))
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    theta = ca.atan2(ns, c)
    ratio = ca.if_else(ns > 1e-12, theta / ns, 1.0 + ns * ns / 6.0)
    return ratio * s


@dataclass(frozen=True)
class Ops:
    """The operations a task or constraint may use beyond ``+ − * / @ .T`` and slicing,
    for one backend (``kind``: "numpy" or "casadi")."""

    kind: str

    def __repr__(self) -> str:
        return f"Ops({self.kind!r})"

    @property
    def casadi(self) -> bool:
        return self.kind == "casadi"

    def const(self, x: Any) -> Any:
        """A numpy constant as an operand of this backend (a DM in CasADi)."""
        return ca.DM(x) if self.casadi else np.asarray(x, dtype=float)

    def sqrt(self, x: Any) -> Any:
        return ca.sqrt(x) if self.casadi else np.sqrt(x)

    def fmin(self, a: Any, b: Any) -> Any:
        return ca.fmin(a, b) if self.casadi else np.minimum(a, b)

    def fmax(self, a: Any, b: Any) -> Any:
        return ca.fmax(a, b) if self.casadi else np.maximum(a, b)

    def fabs(self, x: Any) -> Any:
        return ca.fabs(x) if self.casadi else np.abs(x)

    def if_else(self, c: Any, a: Any, b: Any) -> Any:
        """``a`` where ``c`` holds, else ``b`` (both are evaluated)."""
        if self.casadi:
            return ca.if_else(c, a, b)
        return a if c else b

    def logic_and(self, a: Any, b: Any) -> Any:
        return ca.logic_and(a, b) if self.casadi else bool(a and b)

    def logic_or(self, a: Any, b: Any) -> Any:
        return ca.logic_or(a, b) if self.casadi else bool(a or b)

    def dot(self, a: Any, b: Any) -> Any:
        return ca.dot(a, b) if self.casadi else float(a @ b)

    def zeros(self, rows: int, cols: int) -> Any:
        return ca.SX.zeros(rows, cols) if self.casadi else np.zeros((rows, cols))

    def eye(self, n: int) -> Any:
        return ca.SX.eye(n) if self.casadi else np.eye(n)

    def vertcat(self, *xs: Any) -> Any:
        return ca.vertcat(*xs) if self.casadi else np.concatenate([np.atleast_1d(x) for x in xs])

    def row(self, x: Any) -> Any:
        """A vector (n,) as one constraint row (1, n)."""
        return x.T if self.casadi else np.reshape(x, (1, -1))

    def reshape(self, x: Any, rows: int, cols: int) -> Any:
        """Column-major reshape (CasADi's and the controller's buffer layout)."""
        return ca.reshape(x, rows, cols) if self.casadi else np.reshape(x, (rows, cols), "F")

    def skew(self, p: Any) -> Any:
        return _ca_skew(p) if self.casadi else _np_skew(p)

    def cross(self, a: Any, b: Any) -> Any:
        return _ca_cross(a, b) if self.casadi else np.cross(a, b)

    def log3(self, R: Any) -> Any:
        """so(3) logarithm (3,) of a rotation (3, 3) [rad]."""
        return _ca_log3(R) if self.casadi else pin.log3(R)


NUMPY = Ops("numpy")
CASADI = Ops("casadi")


@dataclass
class FrameData:
    """A frame's kinematics at this step (LOCAL_WORLD_ALIGNED, at the frame origin).

    Attributes:
        fid: pinocchio frame index.
        J: frame Jacobian [(6, n)]: [v; ω] = J q̇ [m/s; rad/s].
        acc: classical drift acceleration J̇ q̇ [(6,)] [m/s²; rad/s²].
        p: origin [(3,)] [m] (world).
        R: rotation [(3, 3)] (frame to world).
    """

    fid: int
    J: Any
    acc: Any
    p: Any
    R: Any


@dataclass
class PoiData:
    """What the controller believes of a POI at this step (for the safe-speed rows and the
    reflected-mass task).

    Attributes:
        poi: the POI.
        frame: its frame's kinematics.
        v: linear velocity [(3,)] [m/s]; speed = ‖v‖ [m/s].
        u: unit direction of motion [(3,)]: v/‖v‖, or at rest the planned direction of the
            task frame; meaningless when not ``active``.
        active: a direction exists (moving, or the plan moves).
        f: Jvᵀ u [(n,)] [m/s per rad/s].
        y: M⁻¹ f [(n,)] (None when the reflected mass includes armature).
        m_u: reflected mass in direction u [kg] (1/(fᵀ M⁻¹ f)).
        v_safe: safe speed [m/s] (inf: no exposed face).
    """

    poi: POI
    frame: FrameData
    v: Any = None
    speed: Any = None
    u: Any = None
    active: Any = None
    f: Any = None
    y: Any = None
    m_u: Any = None
    v_safe: Any = None

    @property
    def fid(self) -> int:
        return self.frame.fid


@dataclass
class StepData:
    """The public inputs of every task and constraint at one control step.

    Attributes:
        q, qd: joint positions [(n,)] [rad or m] and velocities [(n,)].
        M: joint-space mass matrix [(n, n)] [kg m²].
        h: bias forces minus the observer's disturbance estimate [(n,)] [N m]
            (τ = M q̈ + h).
        ref: this step's row of the controller's reference table [(width,)]; a task reads
            its own columns ``ref[task.ref_slice]``.
        state: the controller's memory before the step [(n + Σ state sizes,)]; a task reads
            its own part ``state[task.state_slice]``.
        integrate: integrators may integrate (False while the reference is frozen).
        frames: kinematics of every frame a task, constraint or POI asked for, by frame index.
        pois: the POI beliefs, in the controller's POI order.
        v_ref: the task frame's planned linear velocity [(3,)] [m/s].
    """

    q: Any
    qd: Any
    M: Any
    h: Any
    ref: Any
    state: Any
    integrate: Any
    frames: dict[int, FrameData] = field(default_factory=dict)
    pois: list[PoiData] = field(default_factory=list)
    v_ref: Any = None


@dataclass
class Cost:
    """A task's contribution ½ xᵀ H x + gᵀ x [(n, n), (n,)] (None: nothing), and its new
    memory (None when it has none)."""

    H: Any = None
    g: Any = None
    state: Any = None


@dataclass
class Rows:
    """A constraint's rows: ``lo ≤ C x ≤ up`` (inequality, C (m, n)), ``C x = lo`` (equality,
    ``up`` unused) or ``lo ≤ x ≤ up`` (bounds, ``C`` None; (n,) each)."""

    C: Any
    lo: Any
    up: Any = None


@dataclass
class PlanSamples:
    """The plan sampled on the control grid, for the tasks' reference tables.

    Attributes:
        t: grid times [(K,)] [s]; q, qd, qdd: joint samples [(K, n)] (qdd[-1] = 0).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    model: pin.Model
    _frames: dict[int, tuple[np.ndarray, ...]] = field(default_factory=dict, repr=False)

    def frame(self, fid: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Reference of frame ``fid`` at the grid times (world, LOCAL_WORLD_ALIGNED): position
        [(K, 3)] [m], rotation [(K, 3, 3)], twist [(K, 6)] and classical acceleration
        [(K, 6)] (zero at the last sample)."""
        if fid not in self._frames:
            model = self.model
            data = model.createData()
            K = len(self.t)
            p, R = np.empty((K, 3)), np.empty((K, 3, 3))
            v, a = np.empty((K, 6)), np.empty((K, 6))
            for k in range(K):
                pin.forwardKinematics(model, data, self.q[k], self.qd[k], self.qdd[k])
                pin.updateFramePlacements(model, data)
                oMf = data.oMf[fid]
                p[k], R[k] = oMf.translation, oMf.rotation
                v[k] = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
                a[k] = pin.getFrameClassicalAcceleration(
                    model, data, fid, pin.LOCAL_WORLD_ALIGNED
                ).vector
            a[-1] = 0.0
            self._frames[fid] = (p, R, v, a)
        p, R, v, a = self._frames[fid]
        return p, R, v, a


# ------------------------------------------------------------------ shared definitions
def observe(d_hat: Any, prev: Any, qd: Any, alpha: float, limit: Any, ops: Ops) -> Any:
    """The disturbance-torque observer's update (first order): the rigid-body model predicts
    M q̈ + h = τ; the difference with the applied τ at the measured q̈ (velocity difference
    over one step) is low-pass filtered (``alpha`` = dt / (T + dt)) and clipped to ±limit.

    Args:
        d_hat: estimate [(n,)] [N m]; prev: the last step's record [q̇ (n), M/dt (n·n,
            column-major), h − τ (n)]; qd: this step's q̇ [(n,)]; limit: [(n,)] [N m].
    """
    n = qd.shape[0]
    M_prev = ops.reshape(prev[n : n + n * n], n, n)
    residual = M_prev @ (qd - prev[:n]) + prev[n + n * n :] - d_hat
    lim = ops.const(limit)
    return ops.fmax(ops.fmin(d_hat + alpha * residual, lim), -lim)


def monitor_terms(J: Any, d_hat: Any, gravity: np.ndarray, at_cap: np.ndarray, ops: Ops) -> Any:
    """What the controller's load monitors read of this step's disturbance estimate: [m̂,
    capped] (2,).

    m̂ [kg] is the excess load at the task frame: a point mass m there adds the torque
    −m Jᵥᵀ g that the model lacks, which the observer reads as d̂ ≈ m Jᵥᵀ g; m̂ is its
    least-squares value along r = Jᵥᵀ g (0 where ‖r‖² ≤ 1e-6, the task frame's motion
    orthogonal to gravity). ``capped`` is 1 when |d̂| ≥ ``at_cap`` on some joint, else 0.

    Args:
        J: the task frame's Jacobian [(6, n)]; d_hat: the estimate [(n,)] [N m];
        gravity: [(3,)] [m/s²]; at_cap: [(n,)] [N m] (the observer's cap, less rounding).
    """
    r = J[:3, :].T @ ops.const(gravity)
    rr = ops.dot(r, r)
    m_hat = ops.if_else(rr > 1e-6, ops.dot(r, d_hat) / ops.fmax(rr, 1e-6), 0.0)
    at = ops.fabs(d_hat) >= ops.const(at_cap)
    capped: Any = False
    for j in range(d_hat.shape[0]):
        capped = ops.logic_or(capped, at[j])
    return ops.vertcat(m_hat, ops.if_else(capped, 1.0, 0.0))


def poi_direction(poi: PoiData, qd: Any, v_ref: Any, ops: Ops) -> None:
    """Fill v, speed, u, active and f of ``poi`` from its frame: the direction of motion,
    or at rest the planned direction of the task frame (no direction when both are ~0)."""
    Jp = poi.frame.J[:3, :]
    v = Jp @ qd
    speed = ops.sqrt(ops.dot(v, v))
    nr = ops.sqrt(ops.dot(v_ref, v_ref))
    moving = speed > 1e-6
    poi.v, poi.speed = v, speed
    poi.active = ops.logic_or(moving, nr > 1e-9)
    poi.u = ops.if_else(moving, v / speed, v_ref / nr)
    poi.f = Jp.T @ poi.u


def poi_safe_speed(poi: PoiData, grazing_cos: float, ops: Ops) -> None:
    """Fill ``v_safe`` of ``poi`` from m_u and u: the minimum of the curves of the exposed
    faces (a face is exposed when a · (Rᵀ u) > face.exposure_cos − grazing_cos;
    omnidirectional faces always are), ``POI.safe_speed_along``'s rule; inf with no exposed
    face."""
    u_local = poi.frame.R.T @ poi.u
    v_safe: Any = ca.SX(ca.inf) if ops.casadi else np.inf
    for face in poi.poi.faces:
        vj = face.curve(poi.m_u)
        if face.omnidirectional:
            v_safe = ops.fmin(v_safe, vj)
        else:
            cos = ops.dot(ops.const(face.axis), u_local)
            exposed = cos > face.exposure_cos - grazing_cos
            v_safe = ops.if_else(exposed, ops.fmin(v_safe, vj), v_safe)
    poi.v_safe = v_safe


@dataclass(frozen=True)
class Layout:
    """The dimensions and constants both builds share (set by the controller).

    Attributes:
        n: joints; n_eq, n_in: equality and inequality rows of the QP.
        frames: frame indices whose kinematics the step computes, in input order.
        ref_width: columns of the reference table; v_ref: its columns of the task frame's
            planned linear velocity.
        state_width: size of the controller's memory [d̂ (n), task memories].
        dt: control period [s]; observer_alpha, observer_limit [(n,)] [N m]: the observer's.
        tau_tol: torque limits with their tolerance [(n,)] [N m] (the solution check).
        grazing_cos: the exposure margin of the POI faces.
    """

    n: int
    n_eq: int
    n_in: int
    frames: tuple[int, ...]
    ref_width: int
    v_ref: slice
    state_width: int
    dt: float
    observer_alpha: float
    observer_limit: np.ndarray
    tau_tol: np.ndarray
    grazing_cos: float
