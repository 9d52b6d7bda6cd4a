"""CasADi symbolic twin of a pinocchio model (the ``pin`` wheels have no pinocchio.casadi).

A small rigid-body module driven by the pinocchio model's data (parents, joint placements,
axes, link inertias), so it can never describe another robot than the numeric backend. The
cross-backend test compares it with pinocchio and MuJoCo at random configurations.

* kinematics: product of joint transforms; frame Jacobians built column by column from the
  joint axes (LOCAL_WORLD_ALIGNED: linear velocity of the frame origin and angular velocity,
  both in world coordinates);
* mass matrix: sum over links of  m Jc^T Jc + Jw^T (R I R^T) Jw  (Jc: Jacobian of the link's
  centre of mass), independent of the recursive algorithm below;
* inverse dynamics: recursive Newton-Euler in link frames (rnea), bias = rnea(q, v, 0).

Every ``*_expr`` method works on SX and MX alike (the planner passes its own decision
variables); the ``*_fun`` methods return cached SX ``casadi.Function`` objects.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from safemotion.exceptions import ModelError, unknown_choice

GRAVITY_WORLD = np.array([0.0, 0.0, -9.81])

Expr = Any  # ca.SX | ca.MX


def _rodrigues(axis: np.ndarray, angle: Expr) -> Expr:
    """Rotation matrix (3, 3) about a constant unit axis by a symbolic angle [rad]."""
    K = ca.DM(pin.skew(axis))
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * (K @ K)


class CasadiTwin:
    """Symbolic kinematics and dynamics of a fixed-base pinocchio model with 1-DoF joints."""

    def __init__(self, model: pin.Model):
        from safemotion.model import joint_axis

        self.model = model
        self.n = int(model.nv)
        self.joint_names = [str(model.names[i]) for i in range(1, model.njoints)]
        self._parents = [int(p) for p in model.parents]
        self._R0 = [np.asarray(model.jointPlacements[i].rotation) for i in range(model.njoints)]
        self._t0 = [np.asarray(model.jointPlacements[i].translation) for i in range(model.njoints)]
        self._axis: list[np.ndarray] = [np.zeros(3)]
        self._kind: list[str] = [""]
        for i in range(1, model.njoints):
            a, kind = joint_axis(model, i)
            self._axis.append(a)
            self._kind.append(kind)
        self._idx = [int(model.idx_vs[i]) for i in range(model.njoints)]
        self._children: list[list[int]] = [[] for _ in range(model.njoints)]
        for i in range(1, model.njoints):
            self._children[self._parents[i]].append(i)

    def __repr__(self) -> str:
        return f"CasadiTwin(n={self.n}, joints={self.joint_names})"

    # ------------------------------------------------------------------------ kinematics
    def _joint_transform(self, i: int, q: Expr) -> tuple[Expr, Expr]:
        """Rotation and translation of joint frame i in its parent's frame."""
        qi = q[self._idx[i]]
        R0, t0, a = ca.DM(self._R0[i]), ca.DM(self._t0[i]), self._axis[i]
        if self._kind[i] == "revolute":
            return R0 @ _rodrigues(a, qi), t0
        return R0, t0 + R0 @ ca.DM(a) * qi

    def _world_placements(self, q: Expr) -> tuple[list[Expr], list[Expr]]:
        """World rotations and origins of every joint frame (index 0: universe)."""
        Rs: list[Expr] = [ca.DM.eye(3)]
        ps: list[Expr] = [ca.DM.zeros(3)]
        for i in range(1, self.model.njoints):
            R, t = self._joint_transform(i, q)
            p = self._parents[i]
            Rs.append(Rs[p] @ R)
            ps.append(ps[p] + Rs[p] @ t)
        return Rs, ps

    def _frame(self, frame: str) -> tuple[int, np.ndarray, np.ndarray]:
        if not self.model.existFrame(frame):
            names = [str(f.name) for f in self.model.frames]
            raise ModelError(unknown_choice("frame", frame, names))
        f = self.model.frames[self.model.getFrameId(frame)]
        return (
            int(f.parentJoint),
            np.asarray(f.placement.rotation),
            np.asarray(f.placement.translation),
        )

    def frame_pose_expr(self, q: Expr, frame: str) -> tuple[Expr, Expr]:
        """World position (3, 1) and rotation (3, 3) of ``frame``."""
        j, Rf, tf = self._frame(frame)
        Rs, ps = self._world_placements(q)
        return ps[j] + Rs[j] @ ca.DM(tf), Rs[j] @ ca.DM(Rf)

    def _support(self, j: int) -> list[int]:
        chain = []
        while j > 0:
            chain.append(j)
            j = self._parents[j]
        return chain

    def _point_jacobian(self, Rs: list[Expr], ps: list[Expr], j: int, point: Expr, q: Expr) -> Expr:
        """LWA Jacobian (6, n) of a point attached to joint frame j, world position ``point``."""
        cols: list[Expr] = [ca.DM.zeros(6, 1) for _ in range(self.n)]
        for k in self._support(j):
            z = Rs[k] @ ca.DM(self._axis[k])
            if self._kind[k] == "revolute":
                cols[self._idx[k]] = ca.vertcat(ca.cross(z, point - ps[k]), z)
            else:
                cols[self._idx[k]] = ca.vertcat(z, ca.DM.zeros(3, 1))
        return ca.horzcat(*cols)

    def frame_jacobian_expr(self, q: Expr, frame: str) -> Expr:
        """LOCAL_WORLD_ALIGNED Jacobian (6, n) of ``frame``."""
        j, _, tf = self._frame(frame)
        Rs, ps = self._world_placements(q)
        return self._point_jacobian(Rs, ps, j, ps[j] + Rs[j] @ ca.DM(tf), q)

    # -------------------------------------------------------------------------- dynamics
    def mass_matrix_expr(self, q: Expr) -> Expr:
        """Link-side joint-space mass matrix M(q) (n, n)."""
        Rs, ps = self._world_placements(q)
        M = 0
        for i in range(1, self.model.njoints):
            inertia = self.model.inertias[i]
            if inertia.mass <= 0:
                continue
            c_world = ps[i] + Rs[i] @ ca.DM(np.asarray(inertia.lever))
            J = self._point_jacobian(Rs, ps, i, c_world, q)
            Jv, Jw = J[:3, :], J[3:, :]
            I_world = Rs[i] @ ca.DM(np.asarray(inertia.inertia)) @ Rs[i].T
            M = M + inertia.mass * (Jv.T @ Jv) + Jw.T @ I_world @ Jw
        return M

    def rnea_expr(self, q: Expr, v: Expr, a: Expr, gravity: bool = True) -> Expr:
        """tau = M(q) a + C(q, v) v + g(q) (n, 1), recursive Newton-Euler in link frames."""
        nj = self.model.njoints
        w: list[Expr] = [ca.DM.zeros(3)] * nj
        dw: list[Expr] = [ca.DM.zeros(3)] * nj
        acc: list[Expr] = [ca.DM.zeros(3)] * nj
        if gravity:
            acc[0] = ca.DM(-GRAVITY_WORLD)
        R: list[Expr] = [ca.DM.eye(3)] * nj
        t: list[Expr] = [ca.DM.zeros(3)] * nj
        F: list[Expr] = [ca.DM.zeros(3)] * nj
        N: list[Expr] = [ca.DM.zeros(3)] * nj
        for i in range(1, nj):
            p, k = self._parents[i], self._idx[i]
            R[i], t[i] = self._joint_transform(i, q)
            ax = ca.DM(self._axis[i])
            RT = R[i].T
            lin_p = acc[p] + ca.cross(dw[p], t[i]) + ca.cross(w[p], ca.cross(w[p], t[i]))
            if self._kind[i] == "revolute":
                w[i] = RT @ w[p] + ax * v[k]
                dw[i] = RT @ dw[p] + ax * a[k] + ca.cross(RT @ w[p], ax * v[k])
                acc[i] = RT @ lin_p
            else:
                w[i] = RT @ w[p]
                dw[i] = RT @ dw[p]
                acc[i] = RT @ lin_p + 2 * ca.cross(w[i], ax * v[k]) + ax * a[k]
            inertia = self.model.inertias[i]
            c = ca.DM(np.asarray(inertia.lever))
            Ic = ca.DM(np.asarray(inertia.inertia))
            a_c = acc[i] + ca.cross(dw[i], c) + ca.cross(w[i], ca.cross(w[i], c))
            F[i] = inertia.mass * a_c
            N[i] = Ic @ dw[i] + ca.cross(w[i], Ic @ w[i]) + ca.cross(c, F[i])
        f: list[Expr] = list(F)
        nm: list[Expr] = list(N)
        tau: list[Expr] = [ca.DM.zeros(1)] * self.n
        for i in range(nj - 1, 0, -1):
            for ch in self._children[i]:
                fc = R[ch] @ f[ch]
                f[i] = f[i] + fc
                nm[i] = nm[i] + R[ch] @ nm[ch] + ca.cross(t[ch], fc)
            ax = ca.DM(self._axis[i])
            tau[self._idx[i]] = ca.dot(ax, nm[i] if self._kind[i] == "revolute" else f[i])
        return ca.vertcat(*tau)

    def bias_expr(self, q: Expr, v: Expr) -> Expr:
        """C(q, v) v + g(q) (n, 1)."""
        return self.rnea_expr(q, v, ca.DM.zeros(self.n))

    def gravity_expr(self, q: Expr) -> Expr:
        """g(q) (n, 1)."""
        zero = ca.DM.zeros(self.n)
        return self.rnea_expr(q, zero, zero)

    # ------------------------------------------------------------------------- functions
    @cache  # noqa: B019 - one twin per model, kept for the model's lifetime
    def fk_fun(self, frame: str) -> ca.Function:
        """Function q -> (p (3,), R (3, 3)) of ``frame``."""
        q = ca.SX.sym("q", self.n)
        p, R = self.frame_pose_expr(q, frame)
        return ca.Function(f"fk_{frame}", [q], [p, R], ["q"], ["p", "R"])

    @cache  # noqa: B019
    def jacobian_fun(self, frame: str) -> ca.Function:
        """Function q -> J (6, n), LOCAL_WORLD_ALIGNED, of ``frame``."""
        q = ca.SX.sym("q", self.n)
        return ca.Function(f"jac_{frame}", [q], [self.frame_jacobian_expr(q, frame)], ["q"], ["J"])

    @cache  # noqa: B019
    def mass_matrix_fun(self) -> ca.Function:
        """Function q -> M (n, n)."""
        q = ca.SX.sym("q", self.n)
        return ca.Function("M", [q], [self.mass_matrix_expr(q)], ["q"], ["M"])

    @cache  # noqa: B019
    def bias_fun(self) -> ca.Function:
        """Function (q, v) -> C(q, v) v + g(q) (n,)."""
        q, v = ca.SX.sym("q", self.n), ca.SX.sym("v", self.n)
        return ca.Function("bias", [q, v], [self.bias_expr(q, v)], ["q", "v"], ["h"])

    @cache  # noqa: B019
    def rnea_fun(self) -> ca.Function:
        """Function (q, v, a) -> tau (n,)."""
        q, v, a = (ca.SX.sym(s, self.n) for s in "qva")
        return ca.Function("rnea", [q, v, a], [self.rnea_expr(q, v, a)], ["q", "v", "a"], ["tau"])
