"""Tests of safemotion.metrics: the independent checker, on hand-made plans with known answers."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from safemotion.artifacts import Log, Plan, Segment
from safemotion.exceptions import ArtifactError, SafemotionError
from safemotion.metrics import (
    CLASSES,
    UNSAFE_TOL,
    CheckSeries,
    consistency,
    evaluate,
    metrics_from_series,
    series,
)
from safemotion.model import RobotModel
from safemotion.robots import load_robot
from safemotion.safety import POI, Face, SafetyCurve, energy_limit
from safemotion_app.report.console import format_metrics

ROBOT = load_robot("iiwa14")
E_MAX, M_H = 0.02, 2.0  # sharp face: E_max [J], m_H [kg]
SHARP = energy_limit(E_MAX, M_H, name="sharp")
TOOL = POI("tool", "tcp", [Face([0.0, 0.0, 1.0], SHARP, name="edge")])
Q0 = np.array([0.2, 0.6, 0.1, -1.4, 0.2, 0.9, 0.3])
NAMES = list(ROBOT.joint_names)

REQUIRED_KEYS = {
    "cycle_time_s",
    "segments",
    "unsafe_samples",
    "unsafe_time_s",
    "max_speed_ratio",
    "max_speed_ratio_time_s",
    "samples",
    "dt_s",
    "classification",
    "pois",
    "mean_reflected_mass_kg",
    "limit_violations",
    "limit_violations_total",
    "waypoint_errors",
    "max_waypoint_position_error_m",
    "max_waypoint_rotation_error_rad",
    "rcm_max_lateral_error_m",
    "rcm_max_force_n",
    "tracking",
    "artifact",
    "notes",
}


@dataclasses.dataclass
class Trocar:
    position: np.ndarray
    shaft_frame: str
    shaft_axis: np.ndarray
    lateral_stiffness: float


@dataclasses.dataclass
class StandIn:
    """The scenario interface the checker needs, without the scenario loader."""

    robot: RobotModel
    pois: list[POI]
    waypoints: dict[str, pin.SE3]
    sequence: list[str]
    name: str = "stand-in"
    task_frame: str = "tcp"
    nominal_speed: float = 0.25
    with_armature: bool = False
    trocar: Any = None
    spec: Any = dataclasses.field(
        default_factory=lambda: SimpleNamespace(
            task=SimpleNamespace(arrival_tolerance=1e-3),
            simulation=SimpleNamespace(payload_kg=0.0),
        )
    )

    @property
    def bare_robot(self) -> RobotModel:
        return self.robot

    @property
    def segments(self) -> list[tuple[str, str]]:
        return list(zip(self.sequence[:-1], self.sequence[1:], strict=True))

    def segment_names(self) -> list[str]:
        return [f"{a}->{b}" for a, b in self.segments]


def pose(q: np.ndarray, frame: str = "tcp") -> pin.SE3:
    p, R = ROBOT.frame_pose(q, frame)
    return pin.SE3(R, p)


def scenario_for(plan: Plan, robot: RobotModel = ROBOT, **kw: Any) -> StandIn:
    """A stand-in whose waypoints are the plan's poses at its segment boundaries."""
    seq = [plan.segments[0].start] + [s.end for s in plan.segments]
    times = [plan.segments[0].t0] + [s.t1 for s in plan.segments]
    q = plan.sample(np.array(times))[0]
    wps = {name: pose(qk) for name, qk in zip(seq, q, strict=True)}
    return StandIn(robot=robot, pois=[TOOL], waypoints=wps, sequence=seq, **kw)


def z_direction(q: np.ndarray, sign: float = 1.0) -> np.ndarray:
    """Joint direction (n,) that moves the TCP by 1 m along ±z of the tcp frame (first order)."""
    Jv = ROBOT.frame_jacobian(q, "tcp")[:3]
    _, R = ROBOT.frame_pose(q, "tcp")
    return np.linalg.pinv(Jv) @ (sign * R[:, 2])


def bang_bang(q0: np.ndarray, d: np.ndarray, T: float, tau: float = 0.0) -> Plan:
    """Rest-to-rest motion q0 -> q0 + d in T [s]: constant ±acceleration, three knots."""
    a = 4.0 * d / T**2
    t = np.array([0.0, T / 2, T])
    q = np.stack([q0, q0 + d / 2, q0 + d])
    qd = np.stack([0 * d, a * T / 2, 0 * d])
    qdd = np.stack([a, -a, 0 * a])
    return Plan(
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        tau=np.full_like(q, tau),
        joint_names=NAMES,
        segments=[Segment.between("A", "B", 0.0, T)],
    )


def rest_plan(q0: np.ndarray, tau: float = 0.0) -> Plan:
    t = np.array([0.0, 1.0, 2.5])
    q = np.tile(q0, (3, 1))
    z = np.zeros_like(q)
    return Plan(
        t=t,
        q=q,
        qd=z,
        qdd=z,
        tau=np.full_like(q, tau),
        joint_names=NAMES,
        segments=[Segment.between("A", "B", 0.0, 1.0), Segment.between("B", "C", 1.0, 2.5)],
    )


def expected_ratio(q: np.ndarray, qd: np.ndarray) -> tuple[float, float]:
    """Independent (numpy only) reflected mass [kg] and speed ratio of the TCP's sharp face."""
    J = ROBOT.frame_jacobian(q, "tcp")[:3]
    M = ROBOT.mass_matrix(q)
    _, R = ROBOT.frame_pose(q, "tcp")
    v = J @ qd
    u = v / np.linalg.norm(v)
    m = 1.0 / float(u @ J @ np.linalg.solve(M, J.T @ u))
    if u @ R[:, 2] <= 0.0:
        return m, 0.0
    v_safe = math.sqrt(2.0 * E_MAX * (1.0 / M_H + 1.0 / m))
    return m, float(np.linalg.norm(v)) / v_safe


def plan_state(plan: Plan, t: float) -> tuple[np.ndarray, np.ndarray]:
    """q, qd of a bang-bang plan at t, written out by hand (not via Plan.sample)."""
    k = 0 if t < plan.t[1] else 1
    h = t - plan.t[k]
    q = plan.q[k] + plan.qd[k] * h + 0.5 * plan.qdd[k] * h**2
    return q, plan.qd[k] + plan.qdd[k] * h


FAST = bang_bang(Q0, 0.2 * z_direction(Q0), 0.8)  # 0.2 m in 0.8 s: 0.5 m/s peak
SLOW = bang_bang(Q0, 0.02 * z_direction(Q0), 2.0)  # 0.02 m in 2 s: 0.02 m/s peak


# --------------------------------------------------------------------------------------


def test_rest_plan() -> None:
    plan = rest_plan(Q0)
    sc = scenario_for(plan)
    target = pose(Q0)
    sc.waypoints["C"] = pin.SE3(target.rotation, target.translation + [0.0, 0.01, 0.0])
    m = evaluate(sc, plan)
    assert m.artifact == "plan"
    # C is missed by 1 cm, more than task.arrival_tolerance: one segment of two completed
    assert m.finished is False and m.completed_segments == 1
    assert m.cycle_time_s is None and m.verdict == "not finished"
    assert m.duration_s == pytest.approx(2.5)
    assert m.samples == 2501 and m.dt_s == 1e-3
    assert m.unsafe_samples == 0 and m.unsafe_time_s == 0.0
    assert m.max_speed_ratio == 0.0
    assert m.classification["idle"]["samples"] == 2501
    assert m.classification["idle"]["time_s"] == pytest.approx(2.5)
    for c in ("nominal", "slowed", "unsafe"):
        assert m.classification[c] == {"samples": 0, "time_s": 0.0}
    assert m.limit_violations_total == 0
    assert all(b.samples == 0 for b in m.limit_violations.blocks().values() if b)
    assert m.pois["tool"].mean_reflected_mass_kg is None  # never moving
    assert m.pois["tool"].max_speed_m_s == 0.0
    # segments are the checker's own arrivals, not the plan's table: A and B are the same
    # pose, the robot rests there all along, so A is left (and B reached) at the end
    assert [s.name for s in m.segments] == ["A->B"]
    assert [s.samples for s in m.segments] == [1]  # [t0, t1], the last one closed
    assert m.segments[0].duration_s == pytest.approx(0.0, abs=1e-12)
    assert m.recorded_segments is not None and m.recorded_segments["used"] is False
    errs = {(e["waypoint"], e["time_s"]): e for e in m.waypoint_errors}
    assert set(errs) == {("A", 0.0), ("B", 2.5), ("C", 2.5)}
    assert errs[("A", 0.0)]["position_error_m"] < 1e-12
    assert errs[("C", 2.5)]["position_error_m"] == pytest.approx(0.01)
    assert m.max_waypoint_position_error_m == pytest.approx(0.01)
    assert m.max_waypoint_rotation_error_rad < 1e-9
    assert m.rcm_max_lateral_error_m is None and m.rcm_max_force_n is None
    assert m.to_json()["tracking"] is None


def test_fast_motion_ratio_matches_independent_computation() -> None:
    sc = scenario_for(FAST)
    s = series(sc, FAST)
    tool = s.poi("tool")
    for t in (0.05, 0.2, 0.4, 0.55, 0.7):
        k = int(np.argmin(np.abs(s.t - t)))  # the grid is refined where the ratio is near 1
        assert s.t[k] == pytest.approx(t)
        q, qd = plan_state(FAST, t)
        np.testing.assert_allclose(s.q[k], q, atol=1e-12)
        m_exp, r_exp = expected_ratio(q, qd)
        assert r_exp > 0.0  # exposed: moving along +z of the tcp frame
        assert tool.m_u[k] == pytest.approx(m_exp, rel=1e-9)
        assert tool.ratio[k] == pytest.approx(r_exp, rel=1e-9)
    m = metrics_from_series(sc, FAST, s)
    assert m.unsafe_samples > 0
    assert m.unsafe_samples == m.classification["unsafe"]["samples"]
    assert m.max_speed_ratio > 1.0
    assert m.max_speed_ratio_time_s == pytest.approx(0.4, abs=0.05)  # peak speed
    k = int(np.argmin(np.abs(s.t - m.max_speed_ratio_time_s)))
    assert m.max_speed_ratio == pytest.approx(expected_ratio(*plan_state(FAST, s.t[k]))[1])
    assert m.segments[0].unsafe_samples == m.unsafe_samples
    p = m.pois["tool"]
    assert 0.45 < p.max_speed_m_s < 0.55
    assert p.min_reflected_mass_kg <= p.mean_reflected_mass_kg <= p.max_reflected_mass_kg
    assert m.mean_reflected_mass_kg["tool"] == p.mean_reflected_mass_kg
    assert m.limit_violations_total == 0


def test_slow_motion_is_safe_and_slowed() -> None:
    m = evaluate(scenario_for(SLOW), SLOW)
    assert m.unsafe_samples == 0
    assert 0.0 < m.max_speed_ratio < 1.0
    # The sharp face allows < 0.25 m/s at this mass: moving samples are "slowed".
    cls = m.classification
    assert cls["slowed"]["samples"] > 0 and cls["nominal"]["samples"] == 0
    assert cls["idle"]["samples"] + cls["slowed"]["samples"] == m.samples
    assert sum(c["time_s"] for c in cls.values()) == pytest.approx(2.0)


def test_reversed_motion_exposes_no_face() -> None:
    back = bang_bang(Q0, 0.2 * z_direction(Q0, sign=-1.0), 0.8)
    s = series(scenario_for(back), back)
    tool = s.poi("tool")
    assert tool.moving.sum() > 700
    assert not tool.exposed.any()
    assert np.all(tool.v_safe[tool.moving] == math.inf)
    assert np.all(tool.ratio == 0.0)
    m = metrics_from_series(scenario_for(back), back, s)
    assert m.unsafe_samples == 0 and m.max_speed_ratio == 0.0
    assert m.classification["slowed"]["samples"] == 0
    assert m.classification["nominal"]["samples"] > 0
    # the face axis is sound: the independent computation agrees there is no exposure
    assert expected_ratio(*plan_state(back, 0.4))[1] == 0.0


def test_position_violation_between_knots_is_found() -> None:
    h, w = 0.5, 0.4  # interval [s], knot speed [rad/s]; joint2 returns to its start
    j = NAMES.index("joint2")
    q_max = ROBOT.limits.q_max[j]
    q0 = Q0.copy()
    q0[j] = q_max - 0.01
    qd0 = np.zeros(7)
    qd0[j] = w
    qdd = np.zeros(7)
    qdd[j] = -2.0 * w / h
    plan = Plan(
        t=[0.0, h],
        q=[q0, q0],
        qd=[qd0, -qd0],
        qdd=[qdd, qdd],
        tau=np.zeros((2, 7)),
        joint_names=NAMES,
        segments=[Segment.between("A", "B", 0.0, h)],
    )
    assert plan.knot_defect()[0] < 1e-15
    assert np.all(plan.q <= ROBOT.limits.q_max)  # a knot-only check sees nothing
    m = evaluate(scenario_for(plan), plan)
    pos = m.limit_violations.position
    assert pos.samples > 0
    assert pos.joints == ("joint2",) and pos.max_excess_joint == "joint2"
    assert pos.max_excess == pytest.approx(w * h / 4 - 0.01, rel=1e-9)
    assert pos.max_excess_time_s == pytest.approx(h / 2)
    assert m.limit_violations_total >= pos.samples


def test_velocity_violation_names_the_joint() -> None:
    j = NAMES.index("joint7")
    d = np.zeros(7)
    d[j] = 0.9  # 0.6 s bang-bang: 10 rad/s^2, peak 3 rad/s > 2.356 rad/s
    plan = bang_bang(Q0, d, 0.6)
    m = evaluate(scenario_for(plan), plan)
    vel = m.limit_violations.velocity
    assert vel.joints == ("joint7",)
    assert vel.max_excess == pytest.approx(3.0 - ROBOT.limits.v_max[j], rel=1e-9)
    assert vel.max_excess_time_s == pytest.approx(0.3)
    assert m.limit_violations.acceleration.samples == 0
    assert m.limit_violations.position.samples == 0


def test_segment_utilisation_names_the_active_limit() -> None:
    """Which limits are active where: joint 7's bang-bang peak 3 rad/s and 10 rad/s² over
    its limits (exact values of the closed-form motion)."""
    j = NAMES.index("joint7")
    d = np.zeros(7)
    d[j] = 0.9
    plan = bang_bang(Q0, d, 0.6)
    m = evaluate(scenario_for(plan), plan)
    (seg,) = m.segments
    u = seg.utilisation
    assert u["velocity"]["joint"] == "joint7"
    assert u["velocity"]["max"] == pytest.approx(3.0 / ROBOT.limits.v_max[j], rel=1e-6)
    assert u["acceleration"]["joint"] == "joint7"
    assert u["acceleration"]["max"] == pytest.approx(10.0 / ROBOT.limits.a_max[j], rel=1e-6)
    assert u["safety"] == seg.max_speed_ratio


def test_torque_is_recomputed_not_taken_from_the_plan() -> None:
    g = ROBOT.gravity(Q0)
    # The plan claims an absurd torque: ignored, the recomputed one is within limits.
    absurd = rest_plan(Q0, tau=1e4)
    s = series(scenario_for(absurd), absurd)
    np.testing.assert_allclose(s.tau[1234], g, atol=1e-9)
    m = metrics_from_series(scenario_for(absurd), absurd, s)
    assert m.limit_violations.torque.samples == 0
    assert m.claimed_vs_checked["plan_tau_max_abs_diff_at_knots"] > 1e3
    # The plan claims zero torque but gravity needs more than joint2's (lowered) limit.
    j = NAMES.index("joint2")
    tau_max = ROBOT.limits.tau_max.copy()
    tau_max[j] = abs(g[j]) - 5.0
    weak = dataclasses.replace(ROBOT, limits=ROBOT.limits.replace(tau_max=tau_max))
    zero = rest_plan(Q0, tau=0.0)
    m = evaluate(scenario_for(zero, robot=weak), zero)
    tq = m.limit_violations.torque
    assert tq.samples == m.samples and tq.joints == ("joint2",)
    assert tq.max_excess == pytest.approx(5.0, rel=1e-6)


def test_torque_with_armature() -> None:
    j = NAMES.index("joint1")
    d = np.zeros(7)
    d[j] = 0.5
    plan = bang_bang(Q0, d, 1.0)
    s0 = series(scenario_for(plan), plan)
    s1 = series(scenario_for(plan, with_armature=True), plan)
    k = 100
    assert s0.qdd is not None
    np.testing.assert_allclose(s1.tau[k] - s0.tau[k], ROBOT.armature * s0.qdd[k], atol=1e-9)


def test_log_gives_the_same_verdict() -> None:
    sc = scenario_for(FAST)
    m_plan = evaluate(sc, FAST)
    # the same trajectory as a 1 kHz log (the plan's own check also refines its grid)
    t = np.linspace(0.0, FAST.t[-1], int(round(FAST.t[-1] / 1e-3)) + 1)
    q, qd, qdd = FAST.sample(t)
    s = SimpleNamespace(t=t, q=q, qd=qd, tau=np.zeros_like(q))
    T = t.shape[0]
    # The controller believed every sample safe: its beliefs must not change the verdict.
    beliefs = {"tool": {"v": np.zeros((T, 3)), "m_u": np.full(T, 1.0), "v_safe": np.full(T, 9.0)}}
    log = Log(
        t=s.t, q=s.q, qd=s.qd, tau=s.tau, joint_names=NAMES, segments=FAST.segments, poi=beliefs
    )
    m_log = evaluate(sc, log)
    assert m_log.artifact == "log" and m_log.consistent
    for key in ("cycle_time_s", "limit_violations_total", "finished"):
        assert getattr(m_log, key) == getattr(m_plan, key)
    assert m_log.max_speed_ratio == pytest.approx(m_plan.max_speed_ratio, rel=1e-6)
    assert m_log.unsafe_time_s == pytest.approx(m_plan.unsafe_time_s, abs=2e-3)
    assert m_log.limit_violations.acceleration is None
    assert [e["waypoint"] for e in m_log.waypoint_errors] == ["A", "B"]
    assert m_log.max_waypoint_position_error_m < 1e-12
    dis = m_log.claimed_vs_checked["tool"]
    assert dis["unsafe_samples_controller_believed_safe"] == m_log.unsafe_samples > 0
    assert dis["max_v_diff_m_s"] > 0.4


def test_log_at_another_rate_is_refused_or_judged_on_a_named_interpolation() -> None:
    sc = scenario_for(SLOW)
    s = series(sc, SLOW, dt=2e-3)
    log = Log(t=s.t, q=s.q, qd=s.qd, tau=s.tau, joint_names=NAMES, segments=SLOW.segments)
    with pytest.raises(ArtifactError, match=r"2 ms apart.*--interpolation cubic"):
        evaluate(sc, log)
    m = evaluate(sc, log, interpolation="cubic")
    assert m.samples >= 2001  # the 1 ms grid (plus the rows)
    assert m.resolution is not None and m.resolution.assumed
    assert m.resolution.max_row_spacing_s == pytest.approx(2e-3, rel=1e-6)
    assert m.verdict == "safe (rows 2 ms apart, cubic assumed)"
    assert m.unsafe_samples == 0


def test_log_with_nan_counts_as_unsafe() -> None:
    sc = scenario_for(SLOW)
    s = series(sc, SLOW)
    q = s.q.copy()
    q[500:510] = np.nan
    log = Log(t=s.t, q=q, qd=s.qd, tau=s.tau, joint_names=NAMES, segments=SLOW.segments)
    m = evaluate(sc, log)
    # the 10 rows, and their 2 neighbours, whose velocity from the positions needs them
    assert m.unsafe_samples == 12
    assert any("non-finite" in n for n in m.notes)
    json.dumps(m.to_json(), allow_nan=False)


def test_joint_columns_matched_by_name() -> None:
    perm = np.array([3, 0, 6, 1, 5, 2, 4])
    shuffled = Plan(
        t=FAST.t,
        q=FAST.q[:, perm],
        qd=FAST.qd[:, perm],
        qdd=FAST.qdd[:, perm],
        tau=FAST.tau[:, perm],
        joint_names=[NAMES[i] for i in perm],
        segments=FAST.segments,
    )
    sc = scenario_for(FAST)
    a, b = evaluate(sc, FAST), evaluate(sc, shuffled)
    assert a.unsafe_samples == b.unsafe_samples
    assert a.max_speed_ratio == pytest.approx(b.max_speed_ratio, rel=1e-12)
    wrong = dataclasses.replace(FAST, joint_names=[f"j{i}" for i in range(7)])
    with pytest.raises(ArtifactError, match="joint names"):
        evaluate(sc, wrong)
    with pytest.raises(SafemotionError, match="dt"):
        evaluate(sc, FAST, dt=0.0)


def test_rcm_lateral_error() -> None:
    plan = rest_plan(Q0)
    p, R = ROBOT.frame_pose(Q0, "tcp")
    offset = 0.003
    trocar = Trocar(
        position=p + 0.1 * R[:, 2] + offset * R[:, 0],
        shaft_frame="tcp",
        shaft_axis=np.array([0.0, 0.0, 1.0]),
        lateral_stiffness=1000.0,
    )
    m = evaluate(scenario_for(plan, trocar=trocar), plan)
    assert m.rcm_max_lateral_error_m == pytest.approx(offset, rel=1e-9)
    assert m.rcm_max_force_n == pytest.approx(1000.0 * offset, rel=1e-9)
    on_line = dataclasses.replace(trocar, position=p - 0.2 * R[:, 2])
    m = evaluate(scenario_for(plan, trocar=on_line), plan)
    assert m.rcm_max_lateral_error_m == pytest.approx(0.0, abs=1e-12)


def test_output_is_json_and_has_the_contract_keys() -> None:
    sc = scenario_for(FAST)
    checked = evaluate(sc, FAST)
    m = checked.to_json()
    assert set(m) >= REQUIRED_KEYS
    assert set(m["classification"]) == set(CLASSES)
    assert set(m["limit_violations"]) == {"position", "velocity", "acceleration", "torque"}
    seg = m["segments"][0]
    assert {"name", "start", "end", "duration_s", "unsafe_samples", "max_speed_ratio"} <= set(seg)
    assert set(seg["mean_reflected_mass_kg"]) == {"tool"}
    assert {
        "max_speed_m_s",
        "max_speed_ratio",
        "unsafe_samples",
        "mean_reflected_mass_kg",
        "max_reflected_mass_kg",
        "min_reflected_mass_kg",
    } <= set(m["pois"]["tool"])
    assert m["limit_violations_total"] == checked.limit_violations_total
    assert m["consistent"] is checked.consistent is True
    text = json.dumps(m, allow_nan=False)
    assert json.loads(text) == m
    table = format_metrics(checked)
    assert "UNSAFE" in table and "tool" in table and "A->B" in table
    assert UNSAFE_TOL == 1e-6


def test_runtime_15000_samples() -> None:
    d = np.array([0.3, 0.2, -0.1, 0.3, 0.2, 0.1, 0.5])
    plan = bang_bang(Q0, d, 14.999)
    sc = scenario_for(plan)
    series(sc, bang_bang(Q0, d, 0.1))  # warm up
    t0 = time.perf_counter()
    s = series(sc, plan)
    elapsed = time.perf_counter() - t0
    assert isinstance(s, CheckSeries) and s.n_samples >= 15000
    assert elapsed < 5.0


# --------------------------------------------------------------------------------------
# The checker cannot be fooled: each artifact below is built to mislead it
# --------------------------------------------------------------------------------------

SHIPPED = Path(__file__).resolve().parents[1] / "scenarios" / "pick_place_iiwa.yaml"
SHIPPED_PLAN = SHIPPED.parents[1] / "results" / "pick_place_iiwa" / "plan_ocp.npz"


def test_compressed_time_axis_is_inconsistent() -> None:
    """Time halved, q̇ and q̈ left as they were: the positions imply twice the stored speed."""
    dense = FAST.resample(1e-3)
    fast = dataclasses.replace(dense, t=dense.t * 0.5, segments=[])
    c = consistency(fast, ROBOT)
    assert not c.consistent and c.velocity_excess > 0.1
    m = evaluate(scenario_for(FAST), fast)
    assert m.consistent is False and m.verdict == "inconsistent"
    assert any("INCONSISTENT" in n for n in m.notes)
    # judged on the reconstructed derivatives: faster than the honest plan
    honest = evaluate(scenario_for(FAST), FAST)
    assert m.max_speed_ratio > 1.5 * honest.max_speed_ratio
    assert consistency(FAST, ROBOT).consistent


def test_a_sub_millisecond_excursion_is_found() -> None:
    """Joint 1 leaves its upper limit for 0.8 ms between two 1 ms samples: the checker looks
    at every knot and at the closed-form extremum of the position in between."""
    q_top = ROBOT.limits.q_max[0] - 1e-5
    q0 = Q0.copy()
    q0[0] = q_top
    a = np.zeros(7)
    a[0] = 1000.0  # rad/s²: +a 0.2 ms, -a 0.4 ms, +a 0.2 ms -> back at rest, peak 4e-5 rad
    t = np.array([0.0, 0.5001, 0.5003, 0.5007, 0.5009, 1.0])
    acc = np.stack([0 * a, a, -a, a, 0 * a, 0 * a])
    q, qd = [q0], [0 * a]
    for k in range(len(t) - 1):
        h = t[k + 1] - t[k]
        q.append(q[-1] + qd[-1] * h + 0.5 * acc[k] * h**2)
        qd.append(qd[-1] + acc[k] * h)
    plan = Plan(
        t=t,
        q=np.array(q),
        qd=np.array(qd),
        qdd=acc,
        tau=np.zeros((6, 7)),
        joint_names=NAMES,
        segments=[Segment.between("A", "B", 0.0, 1.0)],
    )
    assert np.allclose(plan.q[-1], q0, atol=1e-12)
    m = evaluate(scenario_for(plan), plan)
    pos = m.limit_violations.position
    assert pos.samples > 0 and pos.max_excess_joint == "joint1"
    assert 0.5001 < pos.max_excess_time_s < 0.5009
    assert pos.max_excess == pytest.approx(4e-5 - 1e-5, rel=1e-6)


def test_a_log_is_judged_with_the_payload_it_was_simulated_with() -> None:
    """The same motion as a Log simulated with 2 kg at the tcp: the payload raises the
    reflected mass and lowers the safe speed; judged without it, the log looked safer."""
    sc = scenario_for(SLOW)
    t = np.linspace(0.0, SLOW.t[-1], int(round(SLOW.t[-1] / 1e-3)) + 1)
    q, qd, _ = SLOW.sample(t)

    def log(payload: float) -> Log:
        meta = {"sim_options": {"payload_kg": payload, "payload_frame": "tcp"}}
        return Log(t=t, q=q, qd=qd, tau=0 * q, joint_names=NAMES, segments=SLOW.segments, meta=meta)

    bare, loaded = evaluate(sc, log(0.0)), evaluate(sc, log(2.0))
    assert loaded.judged_robot == "iiwa14+payload" and bare.judged_robot == "iiwa14"
    m0, m2 = (x.pois["tool"].max_reflected_mass_kg for x in (bare, loaded))
    assert m2 > m0 + 1.0
    assert loaded.max_speed_ratio > bare.max_speed_ratio
    # a Log that records no simulation options is judged with the scenario's payload
    sc.spec.simulation.payload_kg = 2.0
    no_record = Log(t=t, q=q, qd=qd, tau=0 * q, joint_names=NAMES, segments=SLOW.segments)
    assert evaluate(sc, no_record).max_speed_ratio == pytest.approx(loaded.max_speed_ratio)


def test_payload_model_matches_the_simulated_robot() -> None:
    """The checker's payload model and MuJoCo's simulated robot have the same mass matrix."""
    import mujoco

    from qpctrl.sim import SimOptions, Simulator

    sim = Simulator(ROBOT, "tcp", SimOptions(payload_kg=2.0))
    loaded = ROBOT.with_payload("tcp", 2.0)
    for q in (Q0, ROBOT.q_home + 0.3):
        sim.reset(q)
        M = np.zeros((sim.model.nv, sim.model.nv))
        mujoco.mj_fullM(sim.model, sim.data, M)
        np.testing.assert_allclose(M[np.ix_(sim.dadr, sim.dadr)], loaded.mass_matrix(q), atol=1e-10)
    assert np.abs(loaded.mass_matrix(Q0) - ROBOT.mass_matrix(Q0)).max() > 0.1


class _BrokenCurve(SafetyCurve):
    """A curve that returns NaN (as a negative mass under a square root would)."""

    def __init__(self) -> None:
        super().__init__("broken")

    def _v(self, m: Any, ops: Any) -> Any:
        return ops.sqrt(m - 1e6)

    def describe(self) -> str:
        return "NaN for every mass below 1e6 kg"


def test_nan_safe_speed_is_a_violation() -> None:
    poi = POI("tool", "tcp", [Face([0.0, 0.0, 1.0], _BrokenCurve(), name="edge")])
    sc = dataclasses.replace(scenario_for(SLOW), pois=[poi])
    with np.errstate(invalid="ignore"):
        m = evaluate(sc, SLOW)
    moving = m.pois["tool"].exposed_samples + m.pois["tool"].unsafe_samples
    assert moving > 0 and m.unsafe_samples > 0 and m.verdict == "unsafe"
    json.dumps(m.to_json(), allow_nan=False)


def test_non_physical_robot_parameters_are_rejected() -> None:
    with pytest.raises(SafemotionError, match="tool_mass"):
        load_robot("iiwa14", tool_mass=-0.5)
    with pytest.raises(SafemotionError, match="tool_length"):
        load_robot("iiwa14", tool_length=0.0)


def test_an_unfinished_log_has_no_cycle_time() -> None:
    """A run that stops 2 cm short of its last waypoint: its segment bookkeeping claims
    arrival, the checker's own waypoint error says otherwise."""
    sc = scenario_for(SLOW)
    t = np.linspace(0.0, 1.5, 1501)  # the plan lasts 2 s: the robot is still on its way
    q, qd, _ = SLOW.sample(t)
    claimed = [Segment.between("A", "B", 0.0, 1.5)]
    m = evaluate(sc, Log(t=t, q=q, qd=qd, tau=0 * q, joint_names=NAMES, segments=claimed))
    assert m.finished is False and m.completed_segments == 0
    assert m.expected_segments == 1 and m.cycle_time_s is None
    assert m.verdict == "not finished"
