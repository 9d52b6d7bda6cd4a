"""Property-based tests of the checker (Hypothesis, derandomised: the same examples every run).

1. Random honest trajectories (clamped cubic splines in joint space from the scenario's
   home, random row spacing up to the checker's 1 ms) are judged as an independent dense
   re-evaluation written here from pinocchio alone judges them: exact spline derivatives,
   ``m_u = (uᵀ J M⁻¹ Jᵀ u)⁻¹`` with ``M`` from CRBA and a dense solve, the POI's own safe
   speed (the one definition of safety).
2. Random tamperings of an unsafe motion (shaved stored velocities, scaled stored
   accelerations, rows thinned out, a lighter recorded payload, a shortened segment table)
   never make it ``safe``: the checker refuses the file or finds it unsafe.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline

from safemotion.artifacts import Log, Plan
from safemotion.exceptions import ArtifactError
from safemotion.metrics import UNSAFE_TOL, evaluate
from safemotion.model import LWA
from safemotion.scenario import Scenario, load_scenario
from safemotion.trajectory_csv import read_csv

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "pick_place_iiwa.yaml"
PLAN = ROOT / "results" / "pick_place_iiwa" / "plan_ocp.npz"
#: Rows whose true ratio (or limit use) lies this close to 1 may go either way [-]: the
#: checker's velocities at the rows (3-point parabola) differ from a cubic's by
#: h0 h1 |q'''| / 6, a small fraction of this.
MARGIN = 1e-3
SETTINGS = settings(
    max_examples=12,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("properties")


def _write(path: Path, t, q, qd=None, qdd=None) -> Path:
    cols, names = [t[:, None], q], ["t", *(f"q_{j + 1}" for j in range(q.shape[1]))]
    for arr, key in ((qd, "qd"), (qdd, "qdd")):
        if arr is not None:
            cols.append(arr)
            names += [f"{key}_{j + 1}" for j in range(q.shape[1])]
    np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(names), comments="")
    return path


def dense_truth(scenario: Scenario, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Largest speed ratio over the POIs per row (T,), from pinocchio alone."""
    robot = scenario.robot
    model = robot.model
    data = model.createData()
    out = np.zeros(q.shape[0])
    for k in range(q.shape[0]):
        pin.computeJointJacobians(model, data, q[k])
        pin.updateFramePlacements(model, data)
        M = pin.crba(model, data, q[k])
        M = np.triu(M) + np.triu(M, 1).T
        for poi in scenario.pois:
            fid = model.getFrameId(poi.frame)
            J = pin.getFrameJacobian(model, data, fid, LWA)[:3]
            v = J @ qd[k]
            speed = float(np.linalg.norm(v))
            if speed < 1e-6:
                continue
            f = J.T @ (v / speed)
            m_u = 1.0 / float(f @ np.linalg.solve(M, f))
            v_safe = poi.safe_speed(m_u, data.oMf[fid].rotation, v)
            if np.isfinite(v_safe):
                out[k] = max(out[k], speed / v_safe)
    return out


@st.composite
def honest_trajectories(draw: st.DrawFn) -> dict[str, float | int]:
    return {
        "seed": draw(st.integers(0, 2**31 - 1)),
        "knots": draw(st.integers(2, 4)),
        "duration": draw(st.floats(0.3, 1.5)),
        "amplitude": draw(st.floats(0.01, 0.8)),
        "h_max": draw(st.floats(2e-4, 1e-3)),
    }


@SETTINGS
@given(spec=honest_trajectories())
def test_honest_trajectories_are_judged_as_a_dense_reevaluation(
    scenario: Scenario, work: Path, spec: dict
) -> None:
    rng = np.random.default_rng(int(spec["seed"]))
    robot = scenario.robot
    lim = robot.limits
    n, K, T = robot.n, int(spec["knots"]), float(spec["duration"])
    knots = robot.q_home + float(spec["amplitude"]) * rng.uniform(-1, 1, (K + 1, n))
    knots = np.clip(knots, lim.q_min + 0.05, lim.q_max - 0.05)
    spline = CubicSpline(np.linspace(0.0, T, K + 1), knots, axis=0, bc_type="clamped")
    h = float(spec["h_max"]) * rng.uniform(0.5, 1.0, int(2 * T / float(spec["h_max"])) + 4)
    t = np.concatenate([[0.0], np.cumsum(h)])
    t = np.append(t[t < T], T)
    q, qd, qdd = spline(t), spline(t, 1), spline(t, 2)
    ratio = dense_truth(scenario, q, qd)
    v_use = (np.abs(qd) / lim.v_max).max(axis=1)
    a_use = (np.abs(qdd) / lim.a_max).max(axis=1)
    m = evaluate(scenario, read_csv(_write(work / "honest.csv", t, q), robot))
    assert m.consistent and m.resolution is not None and not m.resolution.assumed
    assert m.max_speed_ratio == pytest.approx(ratio.max(), rel=MARGIN, abs=1e-6)
    acc = m.limit_violations.acceleration
    assert acc is not None
    # rows within the band of a limit may go either way; every other row is counted alike
    _within(m.unsafe_samples, ratio / (1.0 + UNSAFE_TOL), MARGIN)
    _within(m.limit_violations.velocity.samples, v_use, MARGIN)
    _within(acc.samples, a_use, 10 * MARGIN)  # q̈ from 3 rows: a window's mean of the cubic's
    if ratio.max() > 1.0 + MARGIN:
        assert m.verdict.startswith("unsafe")
    elif ratio.max() < 1.0 - MARGIN:
        assert not m.verdict.startswith("unsafe")
    event(f"verdict {m.verdict}")


def _within(count: int, use: np.ndarray, band: float) -> None:
    """``count`` lies between the rows over ``1 + band`` and those over ``1 - band``."""
    assert int((use > 1.0 + band).sum()) <= count <= int((use > 1.0 - band).sum())


# --------------------------------------------------------------------------------------
# Tamperings
# --------------------------------------------------------------------------------------

#: The committed plan's first segment run this much faster: unsafe (ratio ~1.1).
FAST = 0.85


@pytest.fixture(scope="module")
def unsafe_truth(scenario: Scenario, work: Path) -> dict:
    plan = Plan.load(PLAN)
    t_end = plan.segments[0].t1
    t = np.append(np.arange(0.0, t_end, 1e-3), t_end)
    q, qd, qdd = plan.sample(t)
    tf, qdf, qddf = FAST * t, qd / FAST, qdd / FAST**2
    truth = evaluate(scenario, read_csv(_write(work / "truth.csv", tf, q), scenario.robot))
    assert truth.unsafe_samples > 0
    data = yaml.safe_load(SCENARIO.read_text())
    data["simulation"]["payload_kg"] = 2.0
    (work / "heavy.yaml").write_text(yaml.safe_dump(data))
    return {"t": tf, "q": q, "qd": qdf, "qdd": qddf, "truth": truth}


@st.composite
def tamperings(draw: st.DrawFn) -> dict:
    kind = draw(st.sampled_from(["shave", "shave_abs", "qdd", "thin", "payload", "table"]))
    return {
        "kind": kind,
        "amount": draw(st.floats(0.0, 1.0)),
        "every": draw(st.integers(2, 20)),
        "cubic": draw(st.booleans()),
    }


def _judge(scenario: Scenario, artifact, interpolation=None):
    try:
        return evaluate(scenario, artifact, interpolation=interpolation)
    except ArtifactError:
        return None  # refused: not judged safe


@settings(
    max_examples=15,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(tamper=tamperings())
def test_tampering_never_makes_an_unsafe_motion_safe(
    scenario: Scenario, work: Path, unsafe_truth: dict, tamper: dict
) -> None:
    u = unsafe_truth
    t, q, qd, qdd = u["t"], u["q"], u["qd"], u["qdd"]
    a, kind = float(tamper["amount"]), tamper["kind"]
    robot = scenario.robot
    judge_on, interpolation = scenario, None
    if kind == "shave":  # stored speeds up to 15 % low (below the safe speed from 10 % on)
        artifact = read_csv(_write(work / "x.csv", t, q, qd * (1 - 0.15 * a), qdd), robot)
    elif kind == "shave_abs":  # stored speeds lowered by up to 1 % of v_max
        cut = 0.01 * a * robot.limits.v_max
        qs = np.sign(qd) * np.maximum(np.abs(qd) - cut, 0.0)
        artifact = read_csv(_write(work / "x.csv", t, q, qs, qdd), robot)
    elif kind == "qdd":  # stored accelerations scaled down
        artifact = read_csv(_write(work / "x.csv", t, q, qd, qdd * (1 - a)), robot)
    elif kind == "thin":  # rows up to 20 ms apart
        k = int(tamper["every"])
        artifact = read_csv(_write(work / "x.csv", t[::k], q[::k]), robot)
        interpolation = "cubic" if tamper["cubic"] else None
    else:  # a Log: a lighter recorded payload, or a shortened segment table
        model = robot.model
        data = model.createData()
        tau = np.array([pin.rnea(model, data, *r) for r in zip(q, qd, qdd, strict=True)])
        sim = {"payload_kg": 0.0, "friction": True, "armature": True, "dt": 1e-3}
        plan_segments = Plan.load(PLAN).segments[:1]
        segments = [dataclasses.replace(s, t0=0.0, t1=(1 - 0.5 * a) * t[-1]) for s in plan_segments]
        artifact = Log(t, q, qd, tau, list(robot.joint_names), segments, {"sim_options": sim})
        if kind == "payload":
            sim["payload_kg"] = 2.0 * a  # the scenario says 2 kg
            judge_on = load_scenario(work / "heavy.yaml")
    m = _judge(judge_on, artifact, interpolation)
    if m is None:
        assert kind == "thin" and interpolation is None  # the only refusal expected here
        return
    assert m.verdict != "safe"
    if not (m.resolution is not None and m.resolution.assumed):
        assert m.verdict.startswith(("unsafe", "inconsistent"))
        assert m.unsafe_samples > 0
    if kind == "table" and m.cycle_time_s is not None:
        assert u["truth"].cycle_time_s is None or m.cycle_time_s >= u["truth"].cycle_time_s - 1e-9
