"""Joint position limits at the interval midpoints (at the nodes they are bounds on ``x``)."""

from __future__ import annotations

import numpy as np

from planner.groups.base import ConstraintGroup, GroupContext, Nlp, Rows


class MidpointPositionLimits(ConstraintGroup):
    """``q_min <= q(t_k + h/2) <= q_max`` on every interval (``OcpOptions.midpoints``).

    Velocity is linear on an interval, so its limits at the nodes hold everywhere; the
    position is quadratic and can peak between the nodes."""

    name = "limits"

    def active(self, ctx: GroupContext) -> bool:
        return ctx.opt.midpoints

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        lim, SN = ctx.robot.limits, nlp.Hn.shape[1]
        q0, v0, Hn = nlp.Q[:, :-1], nlp.V[:, :-1], nlp.Hn
        Qh = q0 + 0.5 * Hn * v0 + 0.125 * Hn**2 * nlp.Aphys
        lo, hi = np.tile(lim.q_min, SN), np.tile(lim.q_max, SN)
        return [Rows.of("joint position limits", Qh, lo, hi)]
