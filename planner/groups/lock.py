"""Locked null space (cross-check with toppra, ``OcpOptions.lock_path``): one joint follows the
nominal joint path by the task frame's progress, which with the six task equalities fixes the
self-motion."""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.groups.base import ConstraintGroup, GroupContext, Nlp, Rows


class LockedNullSpace(ConstraintGroup):
    """``q_j(t_k) = path_j(λ_k)`` at the inner nodes, ``λ`` the progress along the line [0, 1]
    and ``path_j`` a B-spline of the nominal samples (joint ``lock_joint``)."""

    name = "lock"

    def active(self, ctx: GroupContext) -> bool:
        return ctx.opt.lock_path is not None

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        assert ctx.opt.lock_path is not None
        j = ctx.opt.lock_joint
        qs = ca.SX.sym("q", ctx.n)
        p_sx, _ = ctx.robot.casadi.frame_pose_expr(qs, ctx.sc.task_frame)
        f_pos = ca.Function("pos", [qs], [p_sx])
        out = []
        for i, (line, qpath) in enumerate(zip(ctx.lines, ctx.opt.lock_path, strict=True)):
            grid = np.linspace(0.0, 1.0, qpath.shape[0])
            interp = ca.interpolant(f"lock{i}", "bspline", [grid.tolist()], qpath[:, j].tolist())
            d = line.direction
            p0 = line.start.translation
            for k in nlp.segment_nodes[i][1:-1]:
                lam = ca.dot(ca.DM(d), f_pos(nlp.Q[:, k]) - p0) / line.length
                lam = ca.fmin(ca.fmax(lam, 0), 1)
                out.append(Rows.of("locked null space", nlp.Q[j, k] - interp(lam), 0, 0))
        return out
