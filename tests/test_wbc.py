"""QP whole-body controller on hand-made plans (the planner's plans are tracked in the
comparison): tracking, safety under an unsafe plan, fallback, disturbances, backends."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from plans import joint_plan

from qpctrl.sim.simulator import ForcePulse, SimOptions, Simulator, run_closed_loop
from qpctrl.wbc.controller import QPTrackingController
from qpctrl.wbc.qp import (
    FALLBACK,
    MAX_ITER,
    PRIMAL_INFEASIBLE,
    SOLVED,
    SOLVED_BY_BACKUP,
    DaqpSolver,
    ProxQPSolver,
    QPProblem,
    solve_reference,
)
from safemotion.artifacts import Log, Plan, Segment
from safemotion.metrics import evaluate
from safemotion.scenario import Scenario, load_scenario

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "pick_place_iiwa.yaml"


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(SCENARIO)


def _plan(sc: Scenario, duration: float) -> Plan:
    q1 = sc.waypoint_configuration("1")
    q2 = sc.waypoint_configuration("2", q1)
    return joint_plan(sc.robot, [q1, q2, q1], ["1", "2", "1"], [duration, duration])


def _run(
    sc: Scenario, plan: Plan, options: SimOptions | None = None, record: bool = False
) -> tuple[Log, QPTrackingController]:
    ctrl = QPTrackingController(sc.robot, plan, sc.task_frame, sc.pois, sc.waypoints)
    ctrl.record_qps = record
    sim = Simulator(sc.robot, sc.task_frame, options or SimOptions())
    log = run_closed_loop(sc.robot, sim, ctrl, plan.q[0], plan.t[-1] + 2.0, sc.pois, settle=0.05)
    return log, ctrl


def _assert_solvers_agree(ctrl: QPTrackingController, p: QPProblem) -> None:
    """The controller's daqp, a fresh proxsuite and quadprog give one solution of p (1e-6)."""
    assert isinstance(ctrl.solver, DaqpSolver)
    sol = ctrl.solver.solve(p)
    assert sol.ok, sol
    x_prox = ProxQPSolver(p.g.size, p.b.size, p.l.size).solve(p)
    assert x_prox.ok
    np.testing.assert_allclose(sol.x, x_prox.x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(solve_reference(p, "quadprog"), sol.x, rtol=0, atol=1e-6)


def _ee_error(sc: Scenario, log: Log, ctrl: QPTrackingController) -> np.ndarray:
    err = []
    for t, q in zip(log.t, log.q, strict=True):
        p_ref, _ = ctrl.reference_pose(t)
        err.append(np.linalg.norm(sc.robot.frame_pose(q, sc.task_frame)[0] - p_ref))
    return np.array(err)


def test_tracks_a_safe_plan_within_a_millimetre(scenario: Scenario) -> None:
    plan = _plan(scenario, 3.0)
    assert evaluate(scenario, plan).unsafe_samples == 0
    log, ctrl = _run(scenario, plan, record=True)
    m = evaluate(scenario, log)
    assert m.unsafe_samples == 0
    # the plan covers two of the scenario's segments (the checker's cycle time needs all)
    assert m.completed_segments == len(plan.segments)
    cycle = m.segments[-1].t1_s - m.segments[0].t0_s
    assert abs(cycle - plan.duration) <= 0.03 * plan.duration
    err = _ee_error(scenario, log, ctrl)
    assert np.sqrt(np.mean(err**2)) <= 1e-3
    assert np.all(log.qp_status == SOLVED)
    # daqp (the controller's, on its own buffers), proxsuite and quadprog agree on recorded QPs
    for p in ctrl.recorded[:: len(ctrl.recorded) // 25]:
        _assert_solvers_agree(ctrl, p)


def test_keeps_the_poi_safe_when_the_plan_is_not(scenario: Scenario) -> None:
    plan = _plan(scenario, 1.2)
    assert evaluate(scenario, plan).unsafe_samples > 0
    log, _ = _run(scenario, plan)
    m = evaluate(scenario, log)
    assert m.unsafe_samples == 0, m.max_speed_ratio
    assert m.classification["slowed"]["samples"] > 0


def test_disturbance_pulse_and_unknown_payload(scenario: Scenario) -> None:
    """20 N for 0.2 s sideways on the gripper (along x0, where the TCP reflects only ≈0.75 kg)
    and an unknown 0.5 kg payload: the disturbance observer lets the QP reject both."""
    plan = _plan(scenario, 3.0)
    pulse = ForcePulse(t=1.0, duration=0.2, force=np.array([20.0, 0.0, 0.0]))
    log, ctrl = _run(scenario, plan, SimOptions(payload_kg=0.5, force_pulse=pulse))
    m = evaluate(scenario, log)
    assert m.unsafe_samples == 0
    err = _ee_error(scenario, log, ctrl)
    after = log.t >= pulse.t + pulse.duration + 0.5
    assert err[after].max() <= 1e-3, err[after].max()
    assert err.max() > 1e-4  # the pulse did push


class _Injected(QPTrackingController):
    """Adds an infeasible bound (q̈_1 ≥ 1 and q̈_1 ≤ −1) after t = 0.5 s."""

    def build(self, q, qd, k):  # type: ignore[no-untyped-def]
        p, info = super().build(q, qd, k)
        if k * self.dt >= 0.5:
            p.lb[0], p.ub[0] = 1.0, -1.0
        return p, info


def test_infeasible_constraints_lead_to_a_checked_safe_stop(scenario: Scenario) -> None:
    plan = _plan(scenario, 3.0)
    sc = scenario
    ctrl = _Injected(sc.robot, plan, sc.task_frame, sc.pois, sc.waypoints)
    sim = Simulator(sc.robot, sc.task_frame)
    log = run_closed_loop(sc.robot, sim, ctrl, plan.q[0], 3.0, sc.pois)
    kinds = [e["kind"] for e in log.events]
    assert "qp_failure" in kinds
    k_fail = int(np.argmax(log.qp_status == FALLBACK))
    assert log.t[k_fail] == pytest.approx(0.5, abs=2e-3)
    assert np.all(log.qp_status[k_fail:] == FALLBACK)
    assert np.all(np.abs(log.tau) <= sc.robot.limits.tau_max * (1 + 1e-6))
    assert np.abs(log.qd[-1]).max() < 1e-3  # stopped
    assert evaluate(sc, log).unsafe_samples == 0


def test_trocar_equality_pulls_the_shaft_onto_the_trocar() -> None:
    """rcm_ur5: a plan holding a trocar-consistent pose, started 2 mm off the trocar: the QP's
    hard RCM equality brings the lateral error below 0.1 mm without a QP failure."""
    from safemotion.rcm import RcmConstraint, rcm_ik

    sc = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "rcm_ur5.yaml")
    robot = sc.robot
    rcm = RcmConstraint.from_trocar(robot, sc.trocar)
    first = sc.sequence[0]
    q = rcm_ik(robot, rcm, sc.waypoints[first], sc.task_frame, sc.waypoint_configuration(first))
    plan = joint_plan(robot, [q, q], [first, first], [0.6])
    ctrl = QPTrackingController(robot, plan, sc.task_frame, sc.pois, sc.waypoints, trocar=sc.trocar)
    q0 = q.copy()
    q0[0] += 0.004  # shoulder pan: moves the shaft sideways at the trocar
    assert np.linalg.norm(rcm.error(q0)) > 1e-3
    log = run_closed_loop(robot, Simulator(robot, sc.task_frame), ctrl, q0, 0.6, sc.pois)
    assert np.all((log.qp_status == SOLVED) | (log.qp_status == SOLVED_BY_BACKUP))
    errors = np.array([np.linalg.norm(rcm.error(x)) for x in log.q])
    assert errors[-1] < 1e-4 and errors[-100:].max() < 1e-4


def test_controller_safe_speed_is_the_checkers() -> None:
    """POI.safe_speed_along (the controller's per-step path) equals the checker's vectorised
    POI.safe_speed_series at grazing_cos 0, and is stricter (never larger) at 0.05."""
    import pinocchio as pin

    from safemotion.safety import POI, Face, curve_from_spec
    from safemotion.scenario import load_scenario as load

    root = Path(__file__).resolve().parents[1] / "scenarios"
    pois = [p for f in ("pick_place_iiwa", "rcm_panda") for p in load(root / f"{f}.yaml").pois]
    curve = curve_from_spec({"type": "energy", "E_max_J": 0.375, "m_H_kg": 2.0})
    pois.append(POI("multi", "tcp", [Face([1, 0, 0], curve), Face(None, curve), pois[0].faces[0]]))
    rng = np.random.default_rng(3)
    for poi in pois:
        R = np.array([pin.exp3(rng.normal(size=3)) for _ in range(300)])
        u = rng.normal(size=(300, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        m = rng.uniform(0.3, 20.0, size=300)
        series = poi.safe_speed_series(m, R, 0.4 * u)
        for k in range(300):
            assert poi.safe_speed_along(m[k], R[k], u[k]) == pytest.approx(series[k], rel=1e-12)
            assert poi.safe_speed_along(m[k], R[k], u[k], 0.05) <= series[k]


@pytest.mark.parametrize("name", ["iiwa14", "iiwa14_linear_axis", "panda_rcm"])
def test_fast_mass_gradient_matches_the_kernel(name: str) -> None:
    """The controller's ∇m_u (compiled on the CasADi twin from this step's y and m_u) equals
    the kernel's analytic gradient (pinocchio derivatives)."""
    import pinocchio as pin

    from qpctrl.wbc.tasks import ReflectedMassTask
    from safemotion.model import LWA
    from safemotion.reflected_mass import ReflectedMass
    from safemotion.robots import load_robot

    robot = load_robot(name)
    q0 = robot.q_home
    plan = joint_plan(robot, [q0, q0], ["a", "a"], [0.1])
    ctrl = QPTrackingController(robot, plan, robot.tcp_frame, [], {"a": pin.SE3.Identity()})
    ctrl.reset(0.0, q0, np.zeros(robot.n))
    rm, fid = ReflectedMass(robot), robot.frame_id(robot.tcp_frame)
    task = ReflectedMassTask(1.0, 50.0, 10, ReflectedMass(robot), fast=True)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = np.clip(q0 + 0.3 * rng.normal(size=robot.n), robot.limits.q_min, robot.limits.q_max)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        pin.computeAllTerms(ctrl.model, ctrl.data, q, rng.normal(size=robot.n))
        pin.updateFramePlacements(ctrl.model, ctrl.data)
        J = pin.getFrameJacobian(ctrl.model, ctrl.data, fid, LWA)
        f = u @ J[:3]
        pin.cholesky.decompose(ctrl.model, ctrl.data)
        y = pin.cholesky.solve(ctrl.model, ctrl.data, f)
        m = 1.0 / float(f @ y)
        task.reset()
        grad = task.gradient(q, fid, u, y, m)
        m_ref, grad_ref = rm.mass_and_gradient_unchecked(q, fid, u)
        assert m == pytest.approx(m_ref, rel=1e-10)
        np.testing.assert_allclose(grad, grad_ref, rtol=1e-8, atol=1e-10 * np.abs(grad_ref).max())


def test_mass_task_tracks_safely(scenario: Scenario) -> None:
    """With the reflected-mass task on (gradient held for ``mass_gradient_period`` steps)
    the plan is still tracked within a millimetre, safely, every QP solved by proxsuite."""
    from qpctrl.wbc.controller import WBCGains

    plan = _plan(scenario, 3.0)
    sc = scenario
    ctrl = QPTrackingController(
        sc.robot, plan, sc.task_frame, sc.pois, sc.waypoints, gains=WBCGains(w_mass=1.0)
    )
    sim = Simulator(sc.robot, sc.task_frame)
    log = run_closed_loop(sc.robot, sim, ctrl, plan.q[0], plan.t[-1] + 2.0, sc.pois, settle=0.05)
    assert evaluate(sc, log).unsafe_samples == 0
    assert np.sqrt(np.mean(_ee_error(sc, log, ctrl) ** 2)) <= 1e-3
    assert np.all(log.qp_status == SOLVED)


_QP_FIELDS = ("H", "g", "A", "b", "C", "l", "u", "lb", "ub")


class _Twin(QPTrackingController):
    """Builds every QP twice from the same memory: :meth:`build_reference` (numpy) and the
    compiled build; records both (every ``every``-th step) and the compiled one is used."""

    every = 50

    def build(self, q, qd, k):  # type: ignore[no-untyped-def]
        memory = self.memory()
        ref, ref_info = self.build_reference(q, qd, k)
        ref, ref_state = ref.copy(), np.concatenate([self._state, self._monitor])
        self.restore(memory)
        p, info = super().build(q, qd, k)
        self.builds = getattr(self, "builds", 0) + 1
        if self.builds % self.every == 1:
            state = np.concatenate([self._state, self._monitor])
            self.pairs.append((p.copy(), ref, info, ref_info, state, ref_state))
        return p, info


@pytest.mark.parametrize(
    ("name", "w_mass"),
    [
        ("pick_place_iiwa", 0.0),
        ("pick_place_iiwa", 1.0),
        ("linear_axis_iiwa", 1.0),
        ("rcm_panda", 0.0),
    ],
)
def test_compiled_build_equals_the_reference(name: str, w_mass: float) -> None:
    """On the states of a closed loop (trocar equality on rcm_panda, mass task on/off), the
    compiled QP equals the numpy reference's to 1e-10 (relative to each array's largest entry;
    for g relative to w_ee·kp_ee: g holds the pose error times ~1e6, so this is the pose error
    to ~1e-16 m), and so do the POI beliefs, the controller's memory and what the load
    monitors read (the excess load m̂ [kg] and the at-cap flag); proxsuite agrees with daqp
    and quadprog to 1e-6 on the compiled QPs."""
    from qpctrl.wbc.controller import WBCGains

    sc = load_scenario(SCENARIO.parent / f"{name}.yaml")
    a, b = sc.sequence[0], sc.sequence[1]
    q1 = sc.waypoint_configuration(a)
    q2 = sc.waypoint_configuration(b, q1)
    plan = joint_plan(sc.robot, [q1, q2], [a, b], [0.8])
    ctrl = _Twin(
        sc.robot,
        plan,
        sc.task_frame,
        sc.pois,
        sc.waypoints,
        gains=WBCGains(w_mass=w_mass),
        trocar=sc.trocar,
    )
    assert ctrl._cbuild is not None
    ctrl.pairs = []
    sim = Simulator(sc.robot, sc.task_frame)
    log = run_closed_loop(sc.robot, sim, ctrl, plan.q[0], plan.t[-1] + 0.2, sc.pois)
    assert np.all(log.qp_status == SOLVED)
    assert len(ctrl.pairs) >= 15
    g_scale = ctrl.gains.w_ee * ctrl.gains.kp_ee
    for p, ref, info, ref_info, state, ref_state in ctrl.pairs:
        for f in _QP_FIELDS:
            new, old = getattr(p, f), getattr(ref, f)
            scale = g_scale if f == "g" else max(1.0, float(np.abs(old).max(initial=0.0)))
            np.testing.assert_allclose(new, old, rtol=0, atol=1e-10 * scale, err_msg=f)
        np.testing.assert_allclose(state, ref_state, rtol=0, atol=1e-12)
        assert info.keys() == ref_info.keys()
        for poi, d in info.items():
            for key in ("v", "m_u", "v_safe"):
                np.testing.assert_allclose(d[key], ref_info[poi][key], rtol=1e-10, atol=1e-14)
    for p, *_ in ctrl.pairs[::3]:
        _assert_solvers_agree(ctrl, p)


@pytest.mark.parametrize("name", ["pick_place_iiwa", "rcm_panda"])
def test_compiled_jacobians_and_load_monitor_terms_are_pinocchios(name: str) -> None:
    """The compiled build's frame Jacobians (the POIs', read by the tasks' host parts) equal
    pinocchio's (LOCAL_WORLD_ALIGNED) to 1e-12, and the load monitors' terms are the task
    frame's: a disturbance estimate d̂ = m Jᵥᵀ g (pinocchio's Jacobian of the task frame)
    reads as the point mass m, and a d̂ at the observer's cap on one joint sets the flag."""
    import pinocchio as pin

    sc = load_scenario(SCENARIO.parent / f"{name}.yaml")
    a, b = sc.sequence[0], sc.sequence[1]
    q1 = sc.waypoint_configuration(a)
    q2 = sc.waypoint_configuration(b, q1)
    plan = joint_plan(sc.robot, [q1, q2], [a, b], [0.8])
    ctrl = QPTrackingController(
        sc.robot, plan, sc.task_frame, sc.pois, sc.waypoints, trocar=sc.trocar
    )
    assert ctrl._cbuild is not None
    n, rng = sc.robot.n, np.random.default_rng(3)
    g = ctrl.model.gravity.linear
    seen = set()
    for k, mass in zip(range(0, 800, 100), (0.0, 0.5, 2.0, -1.0, 3.0, 1.5, 1.0, 2.5), strict=True):
        ctrl.reset(0.0, plan.q[k], plan.qd[k])  # the observer off: d̂ is the state's
        q, qd = plan.q[k] + 1e-2 * rng.normal(size=n), plan.qd[k] + 0.1 * rng.normal(size=n)
        pin.computeAllTerms(ctrl.model, ctrl.data, q, qd)
        pin.updateFramePlacements(ctrl.model, ctrl.data)
        J_task = pin.getFrameJacobian(ctrl.model, ctrl.data, ctrl.fid, pin.LOCAL_WORLD_ALIGNED)
        d_hat = mass * (J_task[:3].T @ g)
        capped = k % 200 == 100
        if capped:
            d_hat[k % n] = ctrl.layout.observer_limit[k % n]
        ctrl._state[:n] = d_hat
        ctrl.build(q, qd, k)
        for poi in ctrl._host_pois:
            J = pin.getFrameJacobian(ctrl.model, ctrl.data, poi.fid, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(poi.frame.J, J, rtol=0, atol=1e-12)
        m_hat, flag = ctrl._monitor
        if not capped:
            assert m_hat == pytest.approx(mass, rel=1e-10, abs=1e-12)
        at_cap = bool(np.any(np.abs(d_hat) >= ctrl.layout.observer_limit * (1 - 1e-9)))
        assert flag == float(at_cap)
        seen.add(at_cap)
    assert seen == {True, False}


def test_compiled_check_equals_the_residuals_and_torque_check(scenario: Scenario) -> None:
    """The compiled check of a solution gives QPProblem.residuals (inf for a non-finite x)
    and the torque check of ``_tau`` (τ = M q̈ + h within the limits)."""
    from qpctrl.wbc.qp import QPSolution

    sc = scenario
    plan = _plan(sc, 3.0)
    ctrl = QPTrackingController(sc.robot, plan, sc.task_frame, sc.pois, sc.waypoints)
    assert ctrl._cbuild is not None
    ctrl.reset(0.0, plan.q[0], plan.qd[0])
    rng = np.random.default_rng(2)
    x = np.zeros(sc.robot.n)
    ctrl._ccheck.bind_in("x", x)
    ctrl._check_gen = None  # rebind to the solver at the next solve
    seen = set()
    for k in range(0, 2000, 100):
        q, qd = plan.q[k] + 1e-3 * rng.normal(size=sc.robot.n), plan.qd[k]
        p, _ = ctrl.build(q, qd, k)
        for scale in (0.0, 1.0, 30.0, 3000.0, np.nan):
            x[:] = ctrl.solver.solve(p).x + scale * rng.normal(size=x.size)
            ctrl._ccheck()
            r, ok = ctrl._check_out
            expected = p.residuals(x)
            assert r == pytest.approx(expected, rel=1e-12, abs=1e-13) or r == expected == np.inf
            tau = ctrl._tau(QPSolution(x, SOLVED, 0, r))
            assert bool(ok) == (tau is not None)
            seen.add((bool(ok), r <= 1e-6))
            if tau is not None:
                np.testing.assert_allclose(ctrl._tau_buf, tau, rtol=1e-12, atol=1e-9)
    assert seen == {(True, True), (True, False), (False, False)}


def _bang_plan(robot, q1: np.ndarray, q2: np.ndarray, accel: float, name: str) -> Plan:  # type: ignore[no-untyped-def]
    """Rest to rest from q1 to q2 at the constant acceleration ±accel (the largest joint),
    then 0.3 s at rest: like a time-optimal plan, it brakes hard until it stops at q2."""
    dt = 1e-3
    dq = q2 - q1
    steps = int(np.ceil(np.sqrt(np.abs(dq).max() / accel) / dt))
    a = dq / (steps * dt) ** 2
    rest = np.zeros((301, robot.n))
    qdd = np.vstack([np.tile(a, (steps, 1)), np.tile(-a, (steps, 1)), rest])
    q, qd = [q1], [np.zeros(robot.n)]
    for x in qdd[:-1]:
        q.append(q[-1] + qd[-1] * dt + 0.5 * x * dt**2)
        qd.append(qd[-1] + x * dt)
    q_, qd_ = np.array(q), np.array(qd)
    q_[2 * steps :], qd_[2 * steps :] = q2, 0.0
    t = dt * np.arange(len(q_))
    tau = np.array([robot.inverse_dynamics(*z) for z in zip(q_, qd_, qdd, strict=True)])
    seg = Segment.between(name, name, 0.0, float(t[-1]))
    return Plan(t=t, q=q_, qd=qd_, qdd=qdd, tau=tau, joint_names=robot.joint_names, segments=[seg])


def test_holds_a_position_limit_the_plan_brakes_into_under_friction_and_armature() -> None:
    """A plan that brakes at 2 m/s² until it stops exactly at the linear axis' lower limit,
    tracked on a robot with friction and rotor inertia the model does not know: the robot
    runs ~0.1 mm ahead of the plan, and the horizon bound alone let it overshoot the limit
    (49 samples, 42 µm); the braking curve of ``JointViabilityBounds`` holds it."""
    sc = load_scenario(SCENARIO.parent / "linear_axis_iiwa.yaml")
    lim = sc.robot.limits
    q1 = sc.waypoint_configuration("A")
    q2 = q1.copy()
    q2[0] = lim.q_min[0]
    plan = _bang_plan(sc.robot, q1, q2, 2.0, "A")
    log, _ = _run(sc, plan, SimOptions(friction=True, armature=True))
    m = evaluate(sc, log)
    assert m.limit_violations_total == 0, m.limit_violations
    assert m.unsafe_samples == 0


def test_tracks_the_committed_iiwa_ocp_plan_within_the_limits_of_the_simulated_robot() -> None:
    """The committed OCP plan of pick_place_iiwa under the scenario's mismatch (friction,
    rotor inertia 30× joint7's link inertia): with a 2 ms observer filter the realised q̈
    lagged the command, the pose loop oscillated on joint7 and the log went 87 samples over
    its velocity limit (4.6 mm tracking error). The 0.5 ms observer holds every limit."""
    from qpctrl.wbc.run import run_tracking

    sc = load_scenario(SCENARIO)
    plan = Plan.load(SCENARIO.parents[1] / "results" / "pick_place_iiwa" / "plan_ocp.npz")
    log, extra = run_tracking(sc, plan)
    m = evaluate(sc, log)
    assert m.limit_violations_total == 0, m.limit_violations
    assert m.unsafe_samples == 0 and m.finished
    assert extra["tracking"]["max_m"] < 1e-3
    us = log.controller_step_us
    assert us is not None
    assert extra["deadline_misses"] == {
        "count": int(np.count_nonzero(us > 1e6 * sc.spec.simulation.dt)),
        "steps": len(us),
        "period_us": 1e6 * sc.spec.simulation.dt,
    }


def test_the_safe_stop_holds_an_arm_with_a_heavy_unknown_payload() -> None:
    """20 kg the model does not know at the iiwa's flange (gravity needs 47.5 % of the torque
    limits): the QP fails or the disturbance estimate stays at its cap (the overload monitor)
    and the safe stop takes over. It used to fold the arm onto joint 4's stop (its disturbance
    estimate was capped at 30 % of τ_max); it now brakes, holds the configuration where it
    began within the joint limits and comes to rest."""
    import dataclasses

    from qpctrl.wbc.run import run_tracking

    sc = load_scenario(SCENARIO)
    sim = sc.spec.simulation.model_copy(update={"payload_kg": 20.0})
    sc = dataclasses.replace(sc, spec=sc.spec.model_copy(update={"simulation": sim}))
    plan = Plan.load(SCENARIO.parents[1] / "results" / "pick_place_iiwa" / "plan_ocp.npz")
    log, _ = run_tracking(sc, plan)
    kinds = [e["kind"] for e in log.events]
    stops = [e for e in log.events if e["kind"] in ("qp_failure", "overload")]
    assert stops and "hard stop" not in kinds, log.events
    t_stop = stops[0]["time"]
    k = int(np.searchsorted(log.t, t_stop))
    lim = sc.robot.limits
    assert np.all(log.q >= lim.q_min) and np.all(log.q <= lim.q_max)
    assert np.abs(log.q[-1] - log.q[k]).max() < 0.05  # held where the stop began
    assert np.abs(log.qd[-1]).max() < 1e-3  # at rest


def test_safe_speed_rows_hold_under_a_curve_scaled_by_a_tenth() -> None:
    """With the edge curve scaled by 0.1 (v_safe ≈ 0.03 m/s) the safe toppra plan of the
    downward move is unsafe for the scaled curve; the controller's safe-speed rows must hold
    whatever the plan does (on the whole cycle too, with ×0.1 and ×0.01: 0 unsafe samples)."""
    import yaml

    from planner.toppra_baseline import plan_toppra
    from qpctrl.wbc.run import run_tracking
    from safemotion.scenario import load_scenario_dict

    data = yaml.safe_load(SCENARIO.read_text())
    data["curves"]["edge_upper_arm"]["scale"] = 0.1
    data["task"]["sequence"] = [1, 2]
    sc = load_scenario_dict(data, "scaled_curve")
    plan, _ = plan_toppra(sc)
    assert evaluate(sc, plan).unsafe_samples == 0
    log, _ = run_tracking(sc, plan)
    m = evaluate(sc, log)
    assert m.finished and m.unsafe_samples == 0 and m.limit_violations_total == 0
    assert 0.9 < m.max_speed_ratio <= 1.0  # the curve binds, and holds


def _declared_payload_scenario(declared: float, carried: float) -> Scenario:
    """pick_place_iiwa's downward move 1 -> 2 (the curve binds) with ``task.payload_kg =
    declared`` and a simulated robot carrying ``carried`` kg."""
    import yaml

    from safemotion.scenario import load_scenario_dict

    data = yaml.safe_load(SCENARIO.read_text())
    data["task"]["sequence"] = [1, 2]
    data["task"]["payload_kg"] = declared
    data["simulation"]["payload_kg"] = carried
    return load_scenario_dict(data, "declared_payload", base_dir=SCENARIO.parent)


def test_a_declared_payload_keeps_a_heavier_robot_safe_and_an_excess_stops_it() -> None:
    """The payload target. With task.payload_kg = 2 the planner and the controller model
    the heaviest load: a robot carrying 2 kg it does not otherwise know moves safely and
    finishes (undeclared, 2 kg gave 2168 unsafe samples over the cycle). Carrying 5 kg the
    excess-load monitor reads more than the declared load and stops the arm, declared in the
    Log, inside the position limits."""
    from planner.toppra_baseline import plan_toppra
    from qpctrl.wbc.run import run_tracking

    sc = _declared_payload_scenario(2.0, 2.0)
    plan, _ = plan_toppra(sc)
    log, _ = run_tracking(sc, plan)
    m = evaluate(sc, log)
    assert m.finished and m.unsafe_samples == 0 and m.limit_violations_total == 0
    assert m.judged_robot.endswith("+payload") and m.max_speed_ratio > 0.8  # the curve binds
    heavy = _declared_payload_scenario(2.0, 5.0)
    log, _ = run_tracking(heavy, plan)
    stops = [e for e in log.events if e["kind"] == "overload"]
    assert stops and "kg above the model's" in stops[0]["message"], log.events
    lim = heavy.robot.limits
    assert np.all(log.q >= lim.q_min) and np.all(log.q <= lim.q_max)
    assert np.abs(log.qd[-1]).max() < 1e-3  # at rest
    assert not evaluate(heavy, log).finished


def test_reference_row_is_the_nearest_grid_time(scenario: Scenario) -> None:
    """The reference row of plan time t is round(t / dt) (ties to even) and the last row past
    the plan's end: at grid times, half-steps (exact ties) and random times."""
    plan = _plan(scenario, 0.6)
    ctrl = QPTrackingController(
        scenario.robot, plan, scenario.task_frame, scenario.pois, scenario.waypoints, dt=0.5e-3
    )
    last = ctrl._ref_len - 1
    rng = np.random.default_rng(11)
    grid = np.arange(0, last + 40) * ctrl.dt
    ties = (np.arange(0, 40) + 0.5) * 2.0**-11  # exact halves of a binary step
    times = [*grid, *(grid + 0.5 * ctrl.dt), *rng.uniform(0.0, 1.0, 2000)]
    for t in times:
        assert ctrl._ref_index(float(t)) == min(round(float(t) / ctrl.dt), last)
    ctrl.dt = 2.0**-11  # a binary step: t / dt is exactly k + 1/2 at the ties
    for t in ties:
        assert float(t) / ctrl.dt % 1.0 == 0.5
        assert ctrl._ref_index(float(t)) == min(round(float(t) / ctrl.dt), last)


def test_call_copy_transposes_column_major_into_row_major() -> None:
    """A compiled function's ``_call_copy`` entry runs it, then copies each column-major
    source into its row-major destination (a matrix transposed in memory, a vector as is)."""
    import casadi as ca

    from qpctrl.wbc.compiled import CFunction, compile_functions

    x = ca.SX.sym("x", 3, 2)
    f = ca.Function("test_call_copy", [x], [2 * x, x[:, 0]], ["x"], ["y", "c"])
    fn = CFunction(compile_functions([f]), f)
    x_in = np.asfortranarray(np.arange(6.0).reshape(3, 2))
    y, c = np.zeros((3, 2), order="F"), np.zeros(3)
    fn.bind_in("x", x_in)
    fn.bind_out("y", y)
    fn.bind_out("c", c)
    y_rows, c_copy = np.zeros((3, 2)), np.zeros(3)  # row-major destinations
    fn.set_copies([(y, y_rows), (c, c_copy)])
    entry, arg = fn.copy_entry
    assert entry(arg) == 0
    np.testing.assert_array_equal(y_rows, 2 * x_in)
    np.testing.assert_array_equal(c_copy, x_in[:, 0])
    with pytest.raises(Exception, match="row-major destination"):
        fn.set_copies([(y, np.zeros((3, 2), order="F"))])


@pytest.mark.parametrize("qp_solver", ["daqp", "proxqp"])
def test_build_writes_the_solver_model(scenario: Scenario, qp_solver: str) -> None:
    """After a tracked run the compiled build has written the last step's rows and bounds
    into the solver's own buffers (its solve read them there): they equal the controller's
    QP, and the solution the compiled check read is the solver's."""
    sc = scenario
    plan = _plan(sc, 1.0)
    ctrl = QPTrackingController(
        sc.robot, plan, sc.task_frame, sc.pois, sc.waypoints, qp_solver=qp_solver
    )
    sim = Simulator(sc.robot, sc.task_frame, SimOptions())
    run_closed_loop(sc.robot, sim, ctrl, plan.q[0], plan.t[-1] + 0.5, sc.pois, settle=0.05)
    assert ctrl._rows_gen == ctrl._check_gen == ctrl.solver.generation
    views = ctrl.solver.model_views()
    assert {name for name, _ in views} >= {"C", "l", "u", "lb", "ub"}
    for name, view in views:
        np.testing.assert_array_equal(view, getattr(ctrl._qp, name))
    x = ctrl.solver.solution_buffer()
    assert ctrl._ccheck.address("x") == x.ctypes.data


def test_daqp_reports_an_infeasible_qp_and_no_solution() -> None:
    """A QP whose row contradicts its bounds (x₀ ≥ 1 by a row, x₀ ≤ 0 by a bound): daqp's
    status is primal infeasible and its solution NaN, so no check can pass it."""
    n = 3
    p = QPProblem(
        H=np.eye(n),
        g=np.zeros(n),
        A=np.zeros((0, n)),
        b=np.zeros(0),
        C=np.array([[1.0, 0.0, 0.0]]),
        l=np.array([1.0]),
        u=np.array([1e20]),
        lb=np.full(n, -1.0),
        ub=np.array([0.0, 1.0, 1.0]),
    )
    sol = DaqpSolver(n, 0, 1).solve(p)
    assert sol.status == PRIMAL_INFEASIBLE and not sol.ok
    assert np.all(np.isnan(sol.x))


def test_a_failed_daqp_step_is_solved_by_proxsuite(
    scenario: Scenario, monkeypatch: pytest.MonkeyPatch
) -> None:
    """When daqp fails on a step, the same QP is solved from scratch by proxsuite (the
    backup), checked, and logged as solved by the backup; the run goes on with daqp."""
    plan = _plan(scenario, 1.5)
    solve_status = DaqpSolver.solve_status
    calls = [0]

    def failing_once(self: DaqpSolver, p: QPProblem, rows_written: bool = False) -> int:
        calls[0] += 1
        status = solve_status(self, p, rows_written)
        if calls[0] == 200:
            self.x[...] = np.nan
            return MAX_ITER
        return status

    monkeypatch.setattr(DaqpSolver, "solve_status", failing_once)
    log, ctrl = _run(scenario, plan)
    assert ctrl.backup_solves == 1
    assert log.qp_status is not None and log.qp_status[199] == SOLVED_BY_BACKUP
    assert np.count_nonzero(log.qp_status != SOLVED) == 1
    assert not ctrl.stopped


def test_the_compiled_daqp_solves_every_step_as_daqp_does(scenario: Scenario) -> None:
    """The controller's daqp in C (CasADi's daqp on the buffers the build writes) gives, at
    every step of a closed loop whose safe-speed rows and bounds become active and inactive
    again (a plan too fast for the curve), the solution of daqp's Python ``solve`` of the same
    QP to 1e-9."""
    steps: list[tuple[QPProblem, np.ndarray]] = []

    class Recording(QPTrackingController):
        def _solve_checked(self, problem: QPProblem) -> Any:
            out = super()._solve_checked(problem)
            steps.append((problem.copy(), self.solver.solution_buffer().copy()))
            return out

    plan = _plan(scenario, 0.6)
    ctrl = Recording(scenario.robot, plan, scenario.task_frame, scenario.pois, scenario.waypoints)
    assert isinstance(ctrl.solver, DaqpSolver) and ctrl.solver._compiled is not None
    sim = Simulator(scenario.robot, scenario.task_frame, SimOptions())
    run_closed_loop(scenario.robot, sim, ctrl, plan.q[0], plan.t[-1] + 0.5, scenario.pois)
    active_sets, constrained = set(), 0
    for p, x in steps:
        ref = DaqpSolver(p.g.size, p.b.size, p.l.size).solve(p)  # a copy: the Python solve
        assert ref.ok
        np.testing.assert_allclose(x, ref.x, rtol=0, atol=1e-9)
        Cx = p.C @ x
        on_rows = (Cx >= p.u - 1e-9) | (Cx <= p.l + 1e-9)
        on_bounds = (x >= p.ub - 1e-9) | (x <= p.lb + 1e-9)
        active_sets.add((*on_rows.tolist(), *on_bounds.tolist()))
        constrained += bool(on_rows.any() or on_bounds.any())
    assert len(steps) > 1000 and len(active_sets) >= 2 and constrained >= 100


def test_without_casadis_daqp_the_controller_solves_through_daqps_python(
    scenario: Scenario, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where CasADi's wheel has no daqp headers and library, the compiled build is made
    without the C solver and daqp's Python ``solve`` solves every step."""
    import qpctrl.wbc.compiled

    monkeypatch.setattr(qpctrl.wbc.compiled, "daqp_c_flags", lambda: None)
    plan = _plan(scenario, 1.5)
    log, ctrl = _run(scenario, plan)
    assert ctrl._cbuild is not None and isinstance(ctrl.solver, DaqpSolver)
    assert ctrl.solver._compiled is None
    assert log.qp_status is not None and np.all(log.qp_status == SOLVED)
