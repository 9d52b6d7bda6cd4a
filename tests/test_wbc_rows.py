"""Finite-difference checks of the QP constraints' rows (one definition serves the numpy and
the compiled build, which ``tests/test_wbc.py`` checks against each other): along
q(t) = q + q̇ t + ½ a t², the rows predict the first and second time derivatives of what
they constrain."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from plans import joint_plan

from qpctrl.wbc.constraints import SafeSpeed, TrocarEquality
from qpctrl.wbc.controller import QPTrackingController
from qpctrl.wbc.step import NUMPY
from safemotion.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
H_FD = 1e-5  # s


def _controller(name: str) -> tuple[QPTrackingController, np.ndarray]:
    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    a, b = sc.sequence[0], sc.sequence[1]
    q1 = sc.waypoint_configuration(a)
    q2 = sc.waypoint_configuration(b, q1)
    plan = joint_plan(sc.robot, [q1, q2], [a, b], [0.8])
    ctrl = QPTrackingController(
        sc.robot, plan, sc.task_frame, sc.pois, sc.waypoints, trocar=sc.trocar, compiled=False
    )
    ctrl.reset(0.0, plan.q[0], plan.qd[0])
    return ctrl, plan.q[0]


def _path(q: np.ndarray, qd: np.ndarray, acc: np.ndarray, t: float) -> np.ndarray:
    return q + qd * t + 0.5 * acc * t * t


def _random_states(
    q0: np.ndarray, spread: float, count: int, seed: int
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    n = q0.size
    return [
        (q0 + spread * rng.normal(size=n), rng.normal(size=n), rng.normal(size=n))
        for _ in range(count)
    ]


def test_trocar_rows_are_the_lateral_error_dynamics() -> None:
    """With zero gains the trocar rows read A a = b ⇔ ë = 0: ė = −A q̇ and ë = −A a + b
    (−J̇_rcm q̇ = b) by finite differences of ``RcmConstraint.error``."""
    ctrl, q0 = _controller("rcm_ur5")
    rcm = ctrl.rcm
    assert rcm is not None
    con = TrocarEquality(rcm, kp=0.0, kd=0.0, max_correction=1.0)
    for q, qd, acc in _random_states(q0, 0.05, 5, seed=7):
        rows = con.rows(ctrl.step_data(q, qd, 0), NUMPY)
        e = [rcm.error(_path(q, qd, acc, t)) for t in (-H_FD, 0.0, H_FD)]
        e_dot = (e[2] - e[0]) / (2 * H_FD)
        e_ddot = (e[2] - 2 * e[1] + e[0]) / H_FD**2
        np.testing.assert_allclose(-rows.C @ qd, e_dot, atol=1e-8)
        np.testing.assert_allclose(-rows.C @ acc + rows.lo, e_ddot, atol=2e-4)


def test_safe_speed_row_is_the_speed_after_one_step() -> None:
    """C a + (target − up) − ‖v‖ = dt · uᵀ d/dt (Jv q̇) by finite differences of the POI's
    velocity: the row bounds the speed along u one step ahead."""
    ctrl, q0 = _controller("pick_place_iiwa")
    robot, dt = ctrl.robot, ctrl.dt
    checked = 0
    for q, qd, acc in _random_states(q0, 0.1, 20, seed=8):
        d = ctrl.step_data(q, qd, 0)
        for i, poi in enumerate(d.pois):
            rows = SafeSpeed(i, margin=1.0, recovery_deceleration=0.0, dt=dt).rows(d, NUMPY)
            if not (poi.active and poi.v_safe < np.inf):
                continue
            v = [
                robot.frame_jacobian(_path(q, qd, acc, t), poi.poi.frame)[:3] @ (qd + acc * t)
                for t in (-H_FD, H_FD)
            ]
            v_dot = (v[1] - v[0]) / (2 * H_FD)
            target = max(poi.v_safe, poi.speed)
            predicted = (rows.C @ acc)[0] + target - float(rows.up[0]) - poi.speed
            assert abs(predicted - dt * float(poi.u @ v_dot)) < 1e-9
            checked += 1
    assert checked >= 5


def test_poi_beliefs_are_the_kernels() -> None:
    """The step's POI beliefs (one definition for both builds) give the kernel's reflected
    mass and ``POI.safe_speed_along`` (the checker's exposure rule, stricter by grazing_cos)."""
    from safemotion.reflected_mass import ReflectedMass

    ctrl, q0 = _controller("pick_place_iiwa")
    rm = ReflectedMass(ctrl.robot)
    checked = 0
    for q, qd, _ in _random_states(q0, 0.2, 10, seed=9):
        for poi in ctrl.step_data(q, qd, 0).pois:
            assert poi.active
            assert poi.m_u == pytest.approx(rm.mass_unchecked(q, poi.fid, poi.u), rel=1e-10)
            v_safe = poi.poi.safe_speed_along(poi.m_u, poi.frame.R, poi.u, ctrl.gains.grazing_cos)
            assert poi.v_safe == v_safe
            checked += poi.v_safe < np.inf
    assert checked >= 5
