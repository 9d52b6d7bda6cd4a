"""Joint torque limits ``|RNEA(q, q̇, q̈)| <= (1 − torque_margin) τ_max`` at every node."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from planner.groups.base import ConstraintGroup, GroupContext, Nlp, Point, Rows


class TorqueLimits(ConstraintGroup):
    """Torques of the CasADi twin at both ends of every interval (q̈ jumps at the nodes), in
    units of ``τ_max``: ``tau_in`` with the previous interval's acceleration (not at the first
    node), ``tau_out`` with the next one's (not at the last)."""

    name = "torque"

    def node_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        twin, lim, robot = ctx.robot.casadi, ctx.robot.limits, ctx.robot
        amax, taumax = ca.DM(lim.a_max), ca.DM(lim.tau_max)

        def tau(acc: Any) -> Any:
            t = twin.rnea_expr(pt.q, pt.v, acc * amax)
            if ctx.sc.with_armature:
                t = t + ca.DM(robot.armature) * acc * amax
            return t / taumax

        return {"tau_in": tau(pt.a_in), "tau_out": tau(pt.a_out)}

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        n, K = ctx.n, len(nlp.nodes)
        lim_t = 1.0 - ctx.opt.torque_margin
        lo_in, hi_in = np.full((n, K), -lim_t), np.full((n, K), lim_t)
        lo_out, hi_out = lo_in.copy(), hi_in.copy()
        first, last = nlp.nodes.index(nlp.first_node), nlp.nodes.index(nlp.last_node)
        lo_in[:, first], hi_in[:, first] = -np.inf, np.inf
        lo_out[:, last], hi_out[:, last] = -np.inf, np.inf
        return [
            Rows.at_nodes("torque limits", "tau_in", lo_in, hi_in, points=nlp.nodes),
            Rows.at_nodes("torque limits", "tau_out", lo_out, hi_out, points=nlp.nodes),
        ]
