"""The QP controller's tasks and constraints as objects: a task defined here, registered,
gives the same QP in the numpy and the compiled build and moves the solution as it should;
the scenario's QP solver is the controller's."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from plans import joint_plan

from qpctrl.wbc import run_tracking
from qpctrl.wbc.constraints import CONSTRAINTS
from qpctrl.wbc.controller import QPTrackingController
from qpctrl.wbc.qp import SOLVED, ProxQPSolver, QPProblem, QpsolversSolver, solve_reference
from qpctrl.wbc.step import Cost, Ops, StepData
from qpctrl.wbc.tasks import TASKS, Task
from safemotion.artifacts import Plan
from safemotion.scenario import Scenario, load_scenario, load_scenario_dict

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
_QP_FIELDS = ("H", "g", "A", "b", "C", "l", "u", "lb", "ub")


class _PullJoint(Task):
    """A toy task: q̈[joint] = target [rad/s²] with weight w."""

    name = "pull_joint"

    def __init__(self, joint: int, target: float, weight: float, n: int) -> None:
        super().__init__(weight)
        self.joint, self.target = joint, target
        self._J = np.eye(n)[[joint]]  # (1, n)

    def _params(self) -> dict[str, Any]:
        return {"joint": self.joint, "target": self.target}

    def cost(self, d: StepData, ops: Ops) -> Cost:
        return self.least_squares(ops.const(self._J), ops.const([self.target]), self.weight)


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(SCENARIOS / "pick_place_iiwa.yaml")


def _plan(sc: Scenario, duration: float) -> Plan:
    q1 = sc.waypoint_configuration("1")
    q2 = sc.waypoint_configuration("2", q1)
    return joint_plan(sc.robot, [q1, q2, q1], ["1", "2", "1"], [duration, duration])


def _controller(sc: Scenario, plan: Plan) -> QPTrackingController:
    ctrl = QPTrackingController(sc.robot, plan, sc.task_frame, sc.pois, sc.waypoints)
    ctrl.reset(0.0, plan.q[0], plan.qd[0])
    return ctrl


def _both_builds(
    ctrl: QPTrackingController, q: np.ndarray, qd: np.ndarray, k: int
) -> tuple[QPProblem, QPProblem]:
    memory = ctrl.memory()
    ref = ctrl.build_reference(q, qd, k)[0].copy()
    ctrl.restore(memory)
    return ctrl.build(q, qd, k)[0].copy(), ref


def test_a_registered_task_enters_both_builds(
    scenario: Scenario, monkeypatch: pytest.MonkeyPatch
) -> None:
    sc, plan = scenario, _plan(scenario, 1.0)
    n, target, w = sc.robot.n, 5.0, 1e6
    plain = _controller(sc, plan)
    monkeypatch.setitem(TASKS, "pull_joint", lambda c: [_PullJoint(0, target, w, c.robot.n)])
    ctrl = _controller(sc, plan)
    assert ctrl._cbuild is not None  # the compiled build is the one used
    assert "_PullJoint(weight=1e+06, joint=0, target=5.0)" in repr(ctrl)
    rng = np.random.default_rng(4)
    for k in (100, 500, 900):
        q = plan.q[k] + 1e-3 * rng.normal(size=n)
        qd = plan.qd[k]
        compiled, reference = _both_builds(ctrl, q, qd, k)
        for f in _QP_FIELDS:
            new, old = getattr(compiled, f), getattr(reference, f)
            scale = max(1.0, float(np.abs(old).max(initial=0.0)))
            np.testing.assert_allclose(new, old, rtol=0, atol=1e-10 * scale, err_msg=f)
        base = plain.build(q, qd, k)[0].copy()
        # the task's terms and nothing else: H[0, 0] += w, g[0] −= w · target
        dH, dg = compiled.H - base.H, compiled.g - base.g
        expected_H = np.zeros((n, n))
        expected_H[0, 0] = w
        np.testing.assert_allclose(dH, expected_H, atol=1e-8 * w)
        np.testing.assert_allclose(dg, -w * target * np.eye(n)[0], atol=1e-8 * w * target)
        for f in ("C", "l", "u", "lb", "ub"):
            np.testing.assert_array_equal(getattr(compiled, f), getattr(base, f))
        # the solution: joint 0 accelerates at the target, the pose task takes the rest
        x_with, x_without = solve_reference(compiled), solve_reference(base)
        assert abs(x_with[0] - target) < 0.05 * abs(x_without[0] - target)


def test_every_object_has_a_repr(scenario: Scenario) -> None:
    sc, plan = scenario, _plan(scenario, 1.0)
    ctrl = _controller(sc, plan)
    names = [type(t).__name__ for t in ctrl.tasks] + [type(c).__name__ for c in ctrl.constraints]
    assert names == [
        "PoseTask",
        "JointTask",
        "PostureTask",
        "TorqueLimits",
        *(["SafeSpeed"] * len(sc.pois)),
        "JointViabilityBounds",
    ]
    assert set(TASKS) >= {"pose", "joint", "reflected_mass", "posture"}
    assert set(CONSTRAINTS) >= {"torque", "safe_speed", "joint_bounds", "trocar"}
    text = repr(ctrl)
    for name in names:
        assert name in text


@pytest.mark.parametrize("qp_solver", ["proxqp", "quadprog"])
def test_the_scenario_chooses_the_qp_solver(
    scenario: Scenario, monkeypatch: pytest.MonkeyPatch, qp_solver: str
) -> None:
    """controller.qp_solver: proxqp selects proxsuite, quadprog quadprog (through qpsolvers)
    in place of daqp (the default); on a short plan (too fast: the safe-speed rows slow it
    down) every QP is solved by the chosen solver and checked, and the closed loop is
    daqp's (the solvers agree to ~1e-8)."""
    data = yaml.safe_load((SCENARIOS / "pick_place_iiwa.yaml").read_text())
    data.setdefault("simulation", {})["duration_margin"] = 0.2
    data.setdefault("controller", {})["qp_solver"] = "daqp"
    sc_daqp = load_scenario_dict(data)
    data["controller"]["qp_solver"] = qp_solver
    sc = load_scenario_dict(data)
    cls, method = (
        (ProxQPSolver, "solve_status") if qp_solver == "proxqp" else (QpsolversSolver, "solve")
    )
    calls = []
    solve = getattr(cls, method)

    def spy(self: Any, p: QPProblem, *args: Any, **kwargs: Any) -> Any:
        calls.append(type(self).__name__)
        return solve(self, p, *args, **kwargs)

    plan = _plan(sc, 0.6)
    monkeypatch.setattr(cls, method, spy)
    log_daqp, extra_daqp = run_tracking(sc_daqp, plan)
    assert not calls
    log, extra = run_tracking(sc, plan)
    assert log.qp_status is not None and np.all(log.qp_status == SOLVED)
    assert len(calls) == len(log.t) and set(calls) == {cls.__name__}
    assert log.t.shape == log_daqp.t.shape
    np.testing.assert_allclose(log.q, log_daqp.q, rtol=0, atol=1e-6)
    assert extra["tracking"]["rms_m"] == pytest.approx(extra_daqp["tracking"]["rms_m"], abs=1e-6)
