"""Run the QP whole-body controller on a Plan in MuJoCo (:func:`run_tracking`): at the
scenario's time step (``simulation.dt``) with the scenario's QP solver
(``controller.qp_solver``)."""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

from qpctrl.sim.simulator import SimOptions, Simulator, run_closed_loop, stderr_progress
from qpctrl.wbc.controller import QPTrackingController, WBCGains
from qpctrl.wbc.qp import STATUS_NAMES
from safemotion.artifacts import Log, Plan
from safemotion.model import RobotModel
from safemotion.scenario import Scenario


def tracking_error(robot: RobotModel, frame: str, log: Log, plan: Plan) -> np.ndarray:
    """Task-frame position error [m] of each Log sample against the plan at the reference
    time the controller tracked (its ``t_ref`` series: the time less the waits at waypoints
    not yet reached; the Log's own time where it records none)."""
    t_ref = log.series.get("t_ref") if log.series else None
    t = log.t if t_ref is None else np.where(np.isfinite(t_ref), t_ref, log.t)
    q_plan = plan.sample(np.clip(t, plan.t[0], plan.t[-1]))[0]
    return np.array(
        [
            np.linalg.norm(robot.frame_pose(a, frame)[0] - robot.frame_pose(b, frame)[0])
            for a, b in zip(log.q, q_plan, strict=True)
        ]
    )


def run_tracking(
    scenario: Scenario, plan: Plan, mass_weight: float = 0.0, progress: bool = False
) -> tuple[Log, dict[str, Any]]:
    """Simulate the QP controller on ``plan``; return the Log and the added metric keys.

    The controller runs at the simulator's step ``scenario.spec.simulation.dt`` [s] (the
    scenario validator requires ``controller.rate_hz`` = 1/dt) with the QP solver
    ``scenario.spec.controller.qp_solver``."""
    robot = scenario.robot
    # the controller is configured for the robot it drives: its rotor inertia when the robot
    # has one (simulation.armature); its joint friction stays unknown to it
    gains = WBCGains(w_mass=mass_weight, model_armature=bool(scenario.spec.simulation.armature))
    ctrl = QPTrackingController(
        robot,
        plan,
        scenario.task_frame,
        scenario.pois,
        scenario.waypoints,
        dt=scenario.spec.simulation.dt,
        gains=gains,
        with_armature=scenario.with_armature,
        trocar=scenario.trocar,
        qp_solver=scenario.spec.controller.qp_solver,
        arrive_tol=scenario.spec.task.arrival_tolerance,
    )
    options = SimOptions.from_scenario(scenario)
    sim = Simulator(scenario.bare_robot, scenario.task_frame, options)
    margin = float(scenario.spec.simulation.duration_margin)

    wall = time.perf_counter()
    log = run_closed_loop(
        robot,
        sim,
        ctrl,
        plan.q[0],
        plan.t[-1] + margin,
        scenario.pois,
        with_armature=scenario.with_armature,
        settle=0.05,
        meta={
            "scenario": scenario.name,
            "scenario_sha256": scenario.hash,
            "scenario_spec": scenario.plan_relevant_spec(),
            "plan": plan.meta.get("method", ""),
        },
        progress=stderr_progress("  tracking") if progress else None,
    )
    wall = time.perf_counter() - wall
    if progress:
        print(file=sys.stderr)
    us = log.controller_step_us
    assert us is not None and log.qp_status is not None  # the QP controller logs both
    statuses, counts = np.unique(log.qp_status, return_counts=True)
    err = tracking_error(robot, scenario.task_frame, log, plan)
    period_us = float(scenario.spec.simulation.dt) * 1e6
    extra = {
        "controller": "qp",
        "controller_step_us": {
            "median": float(np.median(us)),
            "p95": float(np.percentile(us, 95)),
            "p99": float(np.percentile(us, 99)),
            "max": float(us.max()),
        },
        # steps whose measured computation time exceeds the control period
        "deadline_misses": {
            "count": int(np.count_nonzero(us > period_us)),
            "steps": int(us.size),
            "period_us": period_us,
        },
        "qp_status_counts": {
            STATUS_NAMES.get(int(s), str(s)): int(c) for s, c in zip(statuses, counts, strict=True)
        },
        "qp_cold_restarts": ctrl.solver.cold_restarts,
        "tracking": {"rms_m": float(np.sqrt(np.mean(err**2))), "max_m": float(err.max())},
        "plan_cycle_time_s": float(plan.segments[-1].t1 - plan.segments[0].t0)
        if plan.segments
        else float(plan.duration),
        "events": log.events,
        "realtime_factor": float(log.duration / wall) if wall > 0 else None,
        "mass_task_weight": mass_weight,
    }
    return log, extra


def run(scenario: Scenario, plan: Plan, mass_weight: float = 0.0, progress: bool = False) -> Log:
    """Track ``plan`` with the QP controller; the Log only (see :func:`run_tracking`)."""
    return run_tracking(scenario, plan, mass_weight, progress)[0]
