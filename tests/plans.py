"""Hand-made plans for controller tests (the planner is tested on its own)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from safemotion.artifacts import Plan, Segment
from safemotion.model import RobotModel
from safemotion.scenario import Scenario


def joint_plan(
    robot: RobotModel,
    configs: list[np.ndarray],
    names: list[str],
    durations: list[float],
    dt: float = 1e-3,
) -> Plan:
    """Rest-to-rest joint-space motion through ``configs`` with a cosine velocity profile
    per segment, integrated exactly under piecewise-constant acceleration."""
    t_all, q_all, qd_all, qdd_all = [0.0], [configs[0]], [np.zeros(robot.n)], []
    segments = []
    t = 0.0
    for k, T in enumerate(durations):
        steps = int(round(T / dt))
        # qd = dq / T (1 - cos(2 pi t / T)); qdd = dq / T 2 pi / T sin(2 pi t / T), sampled
        # at mid-steps and scaled so that the piecewise-constant integration lands on the
        # next configuration exactly (the plan is C1 at its knots)
        prof = (2 * np.pi / T) * np.sin(2 * np.pi * (np.arange(steps) + 0.5) * dt / T) / T
        vel = np.concatenate([[0.0], np.cumsum(prof) * dt])
        reach = float(np.sum(vel[:-1] * dt + 0.5 * prof * dt**2))
        dq = (configs[k + 1] - configs[k]) / reach
        for i in range(steps):
            qdd = dq * prof[i]
            qdd_all.append(qdd)
            q_prev, qd_prev = q_all[-1], qd_all[-1]
            q_all.append(q_prev + qd_prev * dt + 0.5 * qdd * dt**2)
            qd_all.append(qd_prev + qdd * dt)
            t_all.append(t + (i + 1) * dt)
        q_all[-1] = configs[k + 1].copy()  # rounding only
        qd_all[-1] = np.zeros(robot.n)
        segments.append(Segment.between(names[k], names[k + 1], t, t + steps * dt))
        t += steps * dt
    qdd_all.append(np.zeros(robot.n))
    q, qd, qdd = np.array(q_all), np.array(qd_all), np.array(qdd_all)
    tau = np.array([robot.inverse_dynamics(a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    return Plan(
        t=np.array(t_all),
        q=q,
        qd=qd,
        qdd=qdd,
        tau=tau,
        joint_names=robot.joint_names,
        segments=segments,
    )


def recorded(plan: Plan, sc: Scenario, path: Path, **meta: object) -> Plan:
    """``plan`` with the scenario metadata ``safemotion plan`` records (plus ``meta``)."""
    base = {
        "scenario": sc.name,
        "scenario_file": str(path),
        "scenario_sha256": sc.hash,
        "scenario_spec": sc.plan_relevant_spec(),
        "method": "test",
    }
    return dataclasses.replace(plan, meta={**base, **meta})
