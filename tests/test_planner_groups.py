"""Planner constraint groups: a group defined here, registered for one OCP, changes its optimum.

The toy group boxes one joint's position (tighter than its limit) at every node and check
point, through named point outputs (so it runs through the compiled derivatives too).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from planner.groups import DEFAULT_GROUPS, ConstraintGroup, GroupContext, Nlp, Point, Rows
from planner.ocp import OcpOptions, TaskOcp
from planner.solve import plan_ocp
from safemotion.exceptions import PlannerError
from safemotion.scenario import load_scenario_dict
from tests.test_planner_compiled import _derivatives
from tests.test_planner_ocp import _small

JOINT, LO, HI = 2, 0.9, 1.15  # a box of q3 [rad] (the derivative check)


class JointBox(ConstraintGroup):
    """``lo <= q_j <= hi`` at every node and check point."""

    name = "joint_box"

    def __init__(self, joint: int, lo: float, hi: float):
        self.joint, self.lo, self.hi = joint, lo, hi

    def node_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        return {"box": pt.q[self.joint]}

    def mid_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        return {"box": pt.q[self.joint]}

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        label = f"joint box (q{self.joint + 1})"
        out = [Rows.at_nodes(label, "box", self.lo, self.hi)]
        if nlp.has_checks:
            out.append(Rows.at_checks(label, "box", self.lo, self.hi))
        return out


@pytest.fixture(scope="module")
def small():
    return load_scenario_dict(_small(), "small")


def test_toy_group_changes_the_optimum(small):
    free, _ = plan_ocp(small)
    lo, hi = free.q[:, JOINT].min() - 0.1, free.q[:, JOINT].max() - 0.05  # binds by 0.05 rad
    box = JointBox(JOINT, lo, hi)
    plan, st = plan_ocp(small, extra_groups=(box,))
    assert st.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    # one segment, no dwell: the plan's knots are the OCP's nodes
    assert plan.q.shape[0] == small.spec.planner.nodes_per_segment + 1
    assert np.all(plan.q[:, JOINT] <= hi + 1e-7) and np.all(plan.q[:, JOINT] >= lo - 1e-7)
    # it binds: the free optimum leaves the box, so the boxed one is another point (its time
    # need not differ: a null-space posture can cost no time)
    assert free.q[:, JOINT].max() > hi + 0.04
    assert np.max(np.abs(plan.q[:, JOINT] - free.q[:, JOINT])) > 0.04


def test_toy_group_is_looked_up_by_name(small):
    opt = OcpOptions.from_scenario(small, nodes_per_segment=2, extra_groups=(JointBox(0, -1, 1),))
    ocp = TaskOcp(small, opt)
    assert [g.name for g in ocp.constraint_groups][-1] == "joint_box"
    assert isinstance(ocp.group("joint_box"), JointBox)
    labels = [b[0] for b in ocp.blocks]
    assert labels[-2:] == ["joint box (q1)", "joint box (q1)"]  # nodes, check points
    K, checks = ocp.K, ocp.S * ocp.N * len(ocp.fractions())
    a, b = [(s, e) for name, s, e in ocp.blocks if name == "joint box (q1)"][0]
    assert b - a == K and ocp.blocks[-1][2] - ocp.blocks[-1][1] == checks
    with pytest.raises(PlannerError, match="no active constraint group"):
        ocp.group("nope")


def test_duplicate_group_name_is_refused(small):
    dup = DEFAULT_GROUPS[1]()
    with pytest.raises(PlannerError, match="unique"):
        TaskOcp(small, OcpOptions.from_scenario(small, nodes_per_segment=2, extra_groups=(dup,)))


def test_toy_group_compiled_derivatives_equal_casadis(small):
    d = _derivatives(small, extra_groups=(JointBox(JOINT, LO, HI),))
    (Hc, gc, Jc, _, _), (Ha, ga, Ja, _, _) = d[True], d[False]
    np.testing.assert_allclose(gc, ga, rtol=0, atol=1e-12 * max(1.0, np.abs(ga).max()))
    np.testing.assert_allclose(Jc, Ja, rtol=0, atol=1e-9 * max(1.0, np.abs(Ja).max()))
    np.testing.assert_allclose(Hc, Ha, rtol=0, atol=1e-9 * max(1.0, np.abs(Ha).max()))
