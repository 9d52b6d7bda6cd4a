"""Joint torque limits ``|RNEA(q, q̇, q̈)| <= (1 − torque_margin) τ_max`` at every node."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from planner.groups.base import ConstraintGroup, Nlp, Point, Rows

if TYPE_CHECKING:
    from planner.ocp import TaskOcp


class TorqueLimits(ConstraintGroup):
    """Torques of the CasADi twin at both ends of every interval (q̈ jumps at the nodes), in
    units of ``τ_max``: ``tau_in`` with the previous interval's acceleration (not at the first
    node), ``tau_out`` with the next one's (not at the last)."""

    name = "torque"

    def node_outputs(self, ocp: TaskOcp, pt: Point) -> dict[str, Any]:
        twin, lim, robot = ocp.robot.casadi, ocp.robot.limits, ocp.robot
        amax, taumax = ca.DM(lim.a_max), ca.DM(lim.tau_max)

        def tau(acc: Any) -> Any:
            t = twin.rnea_expr(pt.q, pt.v, acc * amax)
            if ocp.sc.with_armature:
                t = t + ca.DM(robot.armature) * acc * amax
            return t / taumax

        return {"tau_in": tau(pt.a_in), "tau_out": tau(pt.a_out)}

    def rows(self, ocp: TaskOcp, nlp: Nlp) -> list[Rows]:
        n, K = ocp.n, ocp.K
        lim_t = 1.0 - ocp.opt.torque_margin
        lo_in, hi_in = np.full((n, K), -lim_t), np.full((n, K), lim_t)
        lo_out, hi_out = lo_in.copy(), hi_in.copy()
        lo_in[:, 0], hi_in[:, 0] = -np.inf, np.inf
        lo_out[:, -1], hi_out[:, -1] = -np.inf, np.inf
        return [
            Rows.at_nodes("torque limits", "tau_in", lo_in, hi_in),
            Rows.at_nodes("torque limits", "tau_out", lo_out, hi_out),
        ]
