"""The papers' claims, each checked by the library and returned as one record
(``safemotion reproduce``).

One function per claim; each returns a record ``{id, paper, section, statement, computed,
numbers, verdict, reason}``:

* ``numbers``: the measured values (floats rounded to 4 significant digits, so that a fresh
  run and the committed ``results/claims/claims.json`` compare equal) and ``checks``, the
  list of comparisons against the paper's statement, each with its threshold;
* ``verdict``: ``reproduced`` when every check passes, ``not reproduced`` when one fails (the
  failed checks are the ``reason``), ``not checked here`` when the check cannot run.

Claims 1, 2, 3, 6 and 7 are computed live in seconds (:data:`FAST`); claims 4 and 5 read the
committed ``results/pick_place_iiwa/metrics.json`` (made by ``make results``; its scenario hash
is compared with the scenario file's), claim 9 ``results/paper1_fig5_iiwa/metrics.json``
likewise (paper 1's Fig. 5 in the set-up where its effect can show); claim 8 runs paper 2's
three RCM controllers on a short ``rcm_ur5`` task (about 30 s). The thresholds are written
next to each check.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
RESULTS = ROOT / "results"
PAPER1 = "P1 (Mansfeld et al., reflected mass minimisation)"
PAPER2 = "P2 (From et al., RMIS kinematics)"
DOWN = np.diag([1.0, -1.0, -1.0])  # tool z axis along -z0
U_DOWN = np.array([0.0, 0.0, -1.0])
#: Paper 1, §IV: 1->2 takes ~2.6 s with the SMU alone, ~1.2 s with mass minimisation.
PAPER_FIG5_RATIO = 2.6 / 1.2

Record = dict[str, Any]


def _round(x: Any) -> Any:
    """Floats to 4 significant digits (recursively); other values unchanged."""
    if isinstance(x, bool | str) or x is None:
        return x
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        v = float(x)
        if not math.isfinite(v):
            return None  # JSON has no NaN / inf
        if v == 0.0:
            return v
        return float(f"{v:.4g}")
    if isinstance(x, dict):
        return {k: _round(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_round(v) for v in x]
    return x


def check(name: str, value: Any, op: str, threshold: Any) -> dict[str, Any]:
    """One comparison ``value op threshold`` (op: ``<``, ``<=``, ``>``, ``>=``, ``==``)."""
    ops: dict[str, Callable[[Any, Any], bool]] = {
        "<": lambda a, b: a < b,
        "<=": lambda a, b: a <= b,
        ">": lambda a, b: a > b,
        ">=": lambda a, b: a >= b,
        "==": lambda a, b: a == b,
    }
    passed = bool(ops[op](value, threshold))
    return {"check": name, "value": _round(value), "op": op, "threshold": _round(threshold),
            "passed": passed}  # fmt: skip


def record(
    cid: int,
    paper: str,
    section: str,
    statement: str,
    computed: str,
    numbers: dict[str, Any],
    checks: list[dict[str, Any]],
    note: str = "",
) -> Record:
    """The claim's record; the verdict is ``reproduced`` iff every check passed."""
    failed = [c for c in checks if not c["passed"]]
    verdict = "not reproduced" if failed else "reproduced"
    if failed:
        reason = "; ".join(
            f"{c['check']}: {c['value']} (needs {c['op']} {c['threshold']})" for c in failed
        )
    else:
        reason = f"all {len(checks)} checks pass"
    if note:
        reason = f"{reason}. {note}"
    return {
        "id": cid,
        "paper": paper,
        "section": section,
        "statement": statement,
        "computed": computed,
        "numbers": {**_round(numbers), "checks": checks},
        "verdict": verdict,
        "reason": reason,
    }


def _iiwa_pick_pose(position: tuple[float, float, float]) -> tuple[Any, np.ndarray]:
    from safemotion.ik import pose, solve_ik
    from safemotion.robots import load_robot

    robot = load_robot("iiwa14")
    seed = robot.q_home.copy()
    seed[-7:] = [np.arctan2(position[1], position[0]), 0.7, 0.0, -1.5, 0.0, 0.9, 0.0]
    return robot, solve_ik(robot, pose(np.asarray(position), DOWN), seed, posture_gain=0.05)


# ----------------------------------------------------------------------------- claim 1
def claim_fig2b() -> Record:
    """P1 Fig. 2b / §III-B: two minima and two maxima of m_u in -z0 at a low pose."""
    from safemotion.selfmotion import trace_self_motion

    robot, q0 = _iiwa_pick_pose((0.55, -0.25, 0.15))
    sm = trace_self_motion(robot, q0, U_DOWN)
    minima = sorted((e for e in sm.extrema if e.kind == "min"), key=lambda e: e.m_u_kg)
    maxima = sorted((e for e in sm.extrema if e.kind == "max"), key=lambda e: e.m_u_kg)
    shoulder_z = float(robot.frame_pose(q0, "link2")[0][2])
    elbow_z = [float(robot.frame_pose(e.q, "link4")[0][2]) for e in maxima]
    phi = np.arctan2(-0.25, 0.55)
    normal = np.array([-np.sin(phi), np.cos(phi), 0.0])
    sides = [float(normal @ robot.frame_pose(e.q, "link4")[0]) for e in minima]
    numbers = {
        "pose_tcp_m": [0.55, -0.25, 0.15],
        "minima_kg": [e.m_u_kg for e in minima],
        "maxima_kg": [e.m_u_kg for e in maxima],
        "maxima_reachable": [e.reachable for e in maxima],
        "minima_reachable": [e.reachable for e in minima],
        "min_dq3_step_rad": float(np.diff(sm.dq3).min()),
        "loop_closed": bool(sm.closed),
    }
    n_min, n_max = len(minima), len(maxima)
    checks = [
        check("number of minima", n_min, "==", 2),
        check("number of maxima", n_max, "==", 2),
        check(
            "q3 strictly increasing along the loop: min step [rad]",
            numbers["min_dq3_step_rad"],
            ">",
            0.0,
        ),  # fmt: skip
        check("loop closed", bool(sm.closed), "==", True),
    ]
    if n_min == 2 and n_max == 2:
        up, down = maxima  # the elbow-down maximum is the heavier one
        checks += [
            check(
                "light maximum is elbow up: elbow z - shoulder z [m]",
                elbow_z[0] - shoulder_z,
                ">",
                0.0,
            ),  # fmt: skip
            check(
                "heavy maximum is elbow down: shoulder z - elbow z [m]",
                shoulder_z - elbow_z[1],
                ">",
                0.0,
            ),  # fmt: skip
            check("elbow-down maximum outside the joint limits", down.reachable, "==", False),
            check("elbow-up maximum within the joint limits", up.reachable, "==", True),
            check(
                "both minima within the joint limits", all(e.reachable for e in minima), "==", True
            ),  # fmt: skip
            check(
                "minima on either side (elbow left/right): min side [m]", min(sides), "<", -0.05
            ),  # fmt: skip
            check(
                "minima on either side (elbow left/right): max side [m]", max(sides), ">", 0.05
            ),  # fmt: skip
        ]
    return record(
        1,
        PAPER1,
        "§III-B, Fig. 2b and Fig. 2 (lower)",
        "Over the self-motion of a typical low pose, m_u in z_EE = -z0 has two minima (elbow "
        "left/right) and two maxima (elbow up/down), the elbow-down maximum outside the joint "
        "limits; q3 strictly increases along the self-motion.",
        "live: trace_self_motion on iiwa14, TCP at (0.55, -0.25, 0.15) m, tool down, u = -z0",
        numbers,
        checks,
    )


# ----------------------------------------------------------------------------- claim 2
def _pick_landscape() -> tuple[Any, Any, Any, Any]:
    """pick_place_iiwa's waypoint 2 (the pick pose): robot, ReflectedMass, self-motion, pose."""
    import pinocchio as pin

    from safemotion.reflected_mass import ReflectedMass
    from safemotion.scenario import load_scenario
    from safemotion.selfmotion import trace_self_motion

    sc = load_scenario(SCENARIOS / "pick_place_iiwa.yaml")
    robot = sc.robot
    q0 = sc.waypoint_configuration("2")
    sm = trace_self_motion(robot, q0, U_DOWN, step=0.01)
    target = pin.SE3(*robot.frame_pose(q0, "tcp")[::-1])
    return robot, ReflectedMass(robot), sm, target


def claim_goal_search() -> Record:
    """P1 Fig. 3: each of the goal search's five joint-limit cases occurs where it should."""
    from qpctrl.local.massmin import GoalSearch, SearchConfig

    robot, rm, sm, target = _pick_landscape()
    q3_0 = float(sm.q[0, 2])
    wide = 10.0

    def at(dq3: float) -> np.ndarray:
        return sm.q[int(np.argmin(np.abs(sm.dq3 - np.mod(dq3, 2 * np.pi))))].copy()

    def run(q3_lo: float, q3_hi: float, start: float) -> tuple[list[int], float, float]:
        gs = GoalSearch(robot, "tcp", "tcp", rm, SearchConfig(step=0.01, dq_max=0.3))
        lo, hi = np.full(robot.n, -wide), np.full(robot.n, wide)
        lo[2], hi[2] = q3_lo, q3_hi
        gs.ev.set_bounds(lo, hi)
        gs.restart(at(start), U_DOWN, target)
        for _ in range(3000):
            if gs.state.terminated:
                break
            gs.iterate(target, max_iter=10)
        goal = gs.goal
        if goal is None:  # no goal found: a case the check reports as not taken
            return list(gs.state.cases), math.nan, math.nan
        return list(gs.state.cases), float(goal[2] - q3_0), float(gs.goal_mass)

    # (case, q3 bounds relative to the start, start dq3, what the paper's case says)
    setups = {
        1: ((-wide, wide), 0.6, "no bound in the way: descend to the minimum"),
        2: ((-wide, q3_0 + 1.0), 0.6, "minimum beyond the bound: goal on the bound"),
        3: ((-wide, q3_0 + 1.0), 1.2, "start outside, descent outward: back to the bound"),
        4: ((q3_0 + 0.8, wide), 0.6, "start outside, descent inward: follow the gradient"),
        5: ((-wide, q3_0 + 0.25), 0.08, "bound next to a maximum: reverse past it"),
    }
    numbers: dict[str, Any] = {}
    checks = []
    for case, ((lo, hi), start, _) in setups.items():
        cases, goal_dq3, goal_m = run(lo, hi, start)
        numbers[f"case{case}"] = {"cases": cases, "goal_dq3_rad": goal_dq3, "goal_m_u_kg": goal_m}
        hit = cases[:1] == [case] if case in (3, 4) else (case in cases)
        if case == 3:
            hit = hit and 5 not in cases
        checks.append(check(f"case {case} ({setups[case][2]}) taken: cases {cases}", hit, "==",
                            True))  # fmt: skip
    checks.append(check("case 1 goal near the minimum at dq3 = +1.55 rad: |error| [rad]",
                        abs(numbers["case1"]["goal_dq3_rad"] - 1.55), "<", 0.1))  # fmt: skip
    checks.append(check("case 2 goal on the bound dq3 = +1.0 rad: |error| [rad]",
                        abs(numbers["case2"]["goal_dq3_rad"] - 1.0), "<", 0.02))  # fmt: skip
    checks.append(check("case 5 goal at the minimum on the other side dq3 = -1.56: |error|",
                        abs(numbers["case5"]["goal_dq3_rad"] + 1.56), "<", 0.15))  # fmt: skip
    return record(
        2,
        PAPER1,
        "§III-B 2), Fig. 3",
        "The goal search handles five joint-limit cases: free descent (1), the minimum beyond "
        "a bound (2), a start outside the limits with descent outward (3) or inward (4), and a "
        "bound next to a maximum, where it reverses past the maximum (5).",
        "live: qpctrl.local.massmin.GoalSearch on the self-motion of pick_place_iiwa's pick "
        "pose (waypoint 2, u = -z0) with a q3 bound constructed for each case",
        numbers,
        checks,
    )


# ----------------------------------------------------------------------------- claim 3
def claim_friction() -> Record:
    """P1 §III-A/B: under joint friction the gradient scheme stalls at a maximum."""
    from qpctrl.local.scheme import hold_minimising

    robot, rm, sm, _ = _pick_landscape()
    top = max((e for e in sm.extrema if e.kind == "max" and e.reachable), key=lambda e: e.m_u_kg)
    q0 = np.mod(top.q + np.pi, 2 * np.pi) - np.pi
    m_min = min(e.m_u_kg for e in sm.extrema if e.kind == "min" and e.reachable)
    seconds = 1.5

    def hold(variant: str) -> np.ndarray:
        return hold_minimising(robot, rm, variant, q0, U_DOWN, seconds, friction=True)

    m0 = rm.mass(q0, "tcp", U_DOWN)
    q_grad, q_pot = hold("gradient"), hold("potential")
    m_grad, m_pot = rm.mass(q_grad, "tcp", U_DOWN), rm.mass(q_pot, "tcp", U_DOWN)
    numbers = {
        "start_m_u_kg (elbow-up maximum)": m0,
        "self_motion_min_kg": m_min,
        "gradient_m_u_kg": m_grad,
        "gradient_dq3_rad": float(q_grad[2] - q0[2]),
        "potential_m_u_kg": m_pot,
        "potential_dq3_rad": float(q_pot[2] - q0[2]),
        "held_s": seconds,
    }
    checks = [
        check("gradient scheme stalls: |dq3| [rad]", abs(q_grad[2] - q0[2]), "<", 0.05),
        check("gradient scheme stalls: m_u drop [kg]", m0 - m_grad, "<", 0.05),
        check("potential moves on: |dq3| [rad]", abs(q_pot[2] - q0[2]), ">", 1.0),
        check("potential reaches the minimum: m_u - m_min [kg]", m_pot - m_min, "<", 0.1),
    ]
    return record(
        3,
        PAPER1,
        "§III-A, §III-B",
        "At an extremum of m_u the gradient scheme (eq. 7-8) does not move the robot under "
        "link-side friction; the attractive potential toward the goal-search minimum (eq. 9-11) "
        "does.",
        f"live: MuJoCo with joint friction, iiwa14 held at pick_place_iiwa's pick pose starting "
        f"at the elbow-up maximum, {seconds} s per scheme",
        numbers,
        checks,
    )


# ----------------------------------------------------------------------------- claims 4, 5
def _committed_metrics(name: str) -> tuple[dict[str, Any], str]:
    """``results/<name>/metrics.json`` and a sentence on its source and freshness."""
    from safemotion.scenario import load_scenario

    path = RESULTS / name / "metrics.json"
    data = json.loads(path.read_text())
    current = load_scenario(SCENARIOS / f"{name}.yaml").hash
    fresh = "matches" if data.get("scenario_hash") == current else "DIFFERS FROM"
    source = (
        f"committed results/{name}/metrics.json (scenario hash {data['scenario_hash'][:12]}, "
        f"{fresh} scenarios/{name}.yaml; generated {data.get('generated_utc', '?')})"
    )
    return data, source


def _segments(data: dict[str, Any], controller: str) -> dict[str, dict[str, Any]]:
    return {s["name"]: s for s in data["controllers"][controller]["segments"]}


def claim_fig5_qualitative(data: dict[str, Any] | None = None) -> Record:
    """P1 Fig. 5 (qualitative) on pick_place_iiwa, from the committed metrics."""
    source = "data passed in"
    if data is None:
        data, source = _committed_metrics("pick_place_iiwa")
    seg = {c: _segments(data, c) for c in ("nominal", "smu", "smu+massmin")}
    dur = {c: {k: s["duration_s"] for k, s in v.items()} for c, v in seg.items()}
    unsafe = {c: {k: s["unsafe_samples"] for k, s in v.items()} for c, v in seg.items()}
    tol = 2e-3  # s: one control step either side
    same_speed = 0.02  # "at the nominal speed": within 2 % of nominal's duration
    checks = []
    for s in ("1->2", "3->4"):
        checks += [
            check(f"{s}: nominal unsafe samples", unsafe["nominal"][s], ">", 0),
            check(f"{s}: smu unsafe samples", unsafe["smu"][s], "==", 0),
            check(f"{s}: smu+massmin unsafe samples", unsafe["smu+massmin"][s], "==", 0),
            check(
                f"{s}: smu slower than nominal: extra time [s]",
                dur["smu"][s] - dur["nominal"][s],
                ">",
                tol,
            ),  # fmt: skip
            check(
                f"{s}: smu+massmin at nominal speed: duration / nominal - 1",
                dur["smu+massmin"][s] / dur["nominal"][s] - 1.0,
                "<=",
                same_speed,
            ),  # fmt: skip
        ]
    for s in ("2->1", "1->3"):
        checks.append(check(f"{s}: smu does not slow the robot: |smu - nominal| [s]",
                            abs(dur["smu"][s] - dur["nominal"][s]), "<", tol))  # fmt: skip
    numbers = {
        "duration_s": {c: {s: dur[c][s] for s in ("1->2", "2->1", "1->3", "3->4")} for c in dur},
        "unsafe_samples": {c: {s: unsafe[c][s] for s in ("1->2", "3->4")} for c in unsafe},
    }
    return record(
        4,
        PAPER1,
        "§IV, Fig. 5 (classification)",
        "In 1->2 and 3->4 the nominal controller is unsafe, the SMU safe but slower than "
        "nominal, SMU + mass minimisation safe at the nominal speed; in 2->1 and 1->3 the SMU "
        "does not slow the robot.",
        source,
        numbers,
        checks,
        note="Claim 5 compares the SMU's and SMU + minimisation's times with the paper's",
    )


def _mass_range_at_pick(name: str) -> dict[str, float]:
    """m_u in -z0 over the reachable self-motion at ``name``'s pick pose (waypoint 2)."""
    from safemotion.scenario import load_scenario
    from safemotion.selfmotion import trace_self_motion

    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    frame = sc.task_frame
    sm = trace_self_motion(sc.robot, sc.waypoint_configuration("2"), U_DOWN, frame=frame)
    m = sm.m_u[sm.reachable]
    return {"m_min_kg": float(m.min()), "m_max_kg": float(m.max())}


def claim_fig5_quantitative(
    data: dict[str, dict[str, Any]] | None = None,
    mass_range: dict[str, dict[str, float]] | None = None,
) -> Record:
    """P1 §IV: 1->2 in ~1.2 s with mass minimisation against ~2.6 s with the SMU alone."""
    names = ("pick_place_iiwa", "pick_place_panda")
    sources = []
    if data is None:
        data = {}
        for n in names:
            data[n], src = _committed_metrics(n)
            sources.append(src)
    if mass_range is None:
        mass_range = {n: _mass_range_at_pick(n) for n in names}
    need = 0.8 * PAPER_FIG5_RATIO  # reproduced: at least 80 % of the paper's ratio
    numbers: dict[str, Any] = {"paper_ratio": PAPER_FIG5_RATIO}
    checks = []
    for n in names:
        smu = _segments(data[n], "smu")["1->2"]["duration_s"]
        mm = _segments(data[n], "smu+massmin")["1->2"]["duration_s"]
        r = mass_range[n]
        bound = math.sqrt(r["m_max_kg"] / r["m_min_kg"])
        numbers[n] = {
            "smu_1->2_s": smu,
            "smu+massmin_1->2_s": mm,
            "ratio_smu/massmin": smu / mm,
            **r,
            "speed_gain_bound sqrt(m_max/m_min)": bound,
        }
        checks.append(check(f"{n}: T_smu / T_smu+massmin (1->2), >= 0.8 x paper's 2.17",
                            smu / mm, ">=", need))  # fmt: skip
    return record(
        5,
        PAPER1,
        "§IV, Fig. 5 (1->2 timing)",
        "1->2 takes ~1.2 s with SMU + mass minimisation against ~2.6 s with the SMU alone "
        "(ratio 2.17).",
        "; ".join(sources) if sources else "data passed in",
        numbers,
        checks,
        note="What limits it: the whole reachable self-motion at the pick pose spans "
        "m_min..m_max in -z0, and on the energy curve (v ~ 1/sqrt(m)) the safe speed can rise "
        "at most sqrt(m_max/m_min) (the bound above); the paper shifted its curve to make the "
        "effect visible (§IV), by an amount it does not give",
    )


#: The controllers of ``compare`` whose Fig. 5 segment times claim 9 reports.
FIG5_CONTROLLERS = ("nominal", "smu", "smu+massmin", "toppra+qp", "ocp+qp")


def claim_fig5_visible(data: dict[str, Any] | None = None) -> Record:
    """P1 Fig. 5 on ``paper1_fig5_iiwa``: the published curve, the nominal speed set by the
    rule in the scenario file (0.97 v_safe(m_min) at the pick pose), from committed metrics."""
    source = "data passed in"
    if data is None:
        data, source = _committed_metrics("paper1_fig5_iiwa")
    seg = {c: _segments(data, c) for c in FIG5_CONTROLLERS if c in data["controllers"]}
    dur = {c: {k: s["duration_s"] for k, s in v.items()} for c, v in seg.items()}
    checks = []
    for s in ("1->2", "3->4"):
        checks += [
            check(f"{s}: nominal unsafe samples", seg["nominal"][s]["unsafe_samples"], ">", 0),
            check(
                f"{s}: smu+massmin shorter than smu: T_smu - T_smu+massmin [s]",
                dur["smu"][s] - dur["smu+massmin"][s],
                ">",
                0.0,
            ),  # fmt: skip
        ]
    for c in ("smu", "smu+massmin"):
        total = data["controllers"][c]["unsafe_samples"]
        checks.append(check(f"{c}: unsafe samples (whole cycle)", total, "==", 0))
    numbers = {
        "duration_s": {c: {s: d[s] for s in ("1->2", "3->4")} for c, d in dur.items()},
        "cycle_time_s": {c: data["controllers"][c]["cycle_time_s"] for c in seg},
        "unsafe_samples": {c: data["controllers"][c]["unsafe_samples"] for c in seg},
        "saved_by_massmin_s": {s: dur["smu"][s] - dur["smu+massmin"][s] for s in ("1->2", "3->4")},
    }
    return record(
        9,
        PAPER1,
        "§IV, Fig. 5 (where the effect can show)",
        "With a nominal speed between the safe speeds at the nominal posture's and at the "
        "self-motion minimum's reflected mass: the nominal controller is unsafe in 1->2 and "
        "3->4, the SMU and SMU + mass minimisation are safe, and mass minimisation makes 1->2 "
        "and 3->4 shorter than the SMU alone.",
        source,
        numbers,
        checks,
        note="Set-up: scenarios/paper1_fig5_iiwa.yaml (pick_place_iiwa with nominal_speed "
        "0.97 v_safe(m_min) = 0.2785 m/s, measured with safemotion massmap; the curve as "
        "published). The gain is bounded by sqrt(m_nominal/m_min) = 1.11 in speed and is only "
        "needed near the low pose",
    )


# ----------------------------------------------------------------------------- claim 6
def claim_fig6() -> Record:
    """P1 §V, Fig. 6: the minimisation lowers m_u in y0 along the 1.5 m linear-axis motion."""
    from qpctrl.local.scheme import run_local
    from safemotion.metrics import evaluate
    from safemotion.reflected_mass import ReflectedMass
    from safemotion.scenario import load_scenario

    sc = load_scenario(SCENARIOS / "linear_axis_iiwa.yaml")
    u = sc.segment_direction(0)
    rm = ReflectedMass(sc.robot, sc.with_armature)
    out: dict[str, dict[str, float]] = {}
    for c in ("smu", "smu+massmin"):
        log = run_local(sc, c)
        m = evaluate(sc, log)
        seg = log.segments[0]
        idx = np.flatnonzero((log.t >= seg.t0) & (log.t <= seg.t1))
        sel = idx[::10]  # every 10 ms
        m_u = np.array([rm.mass(log.q[k], sc.task_frame, u) for k in sel])
        end = rm.mass(log.q[idx[-1]], sc.task_frame, u)
        out[c] = {
            "mean_m_u_kg": float(m_u.mean()),
            "end_m_u_kg": float(end),
            "start_m_u_kg": float(m_u[0]),
            "unsafe_samples": m.unsafe_samples,
            "limit_violations": m.limit_violations_total,
        }
    from safemotion.selfmotion import mass_grid_linear_axis

    q_end = sc.waypoint_configuration(sc.sequence[1])
    lo, hi = sc.robot.limits.q_min[0], sc.robot.limits.q_max[0]
    qx = np.linspace(max(lo, q_end[0] - 0.4), min(hi, q_end[0] + 0.4), 9)
    grid = mass_grid_linear_axis(sc.robot, q_end, u, qx, n_q3=48)  # Fig. 6's grid, at B
    reach = grid.m_u[grid.reachable]
    out["self-motion at B (q_x +-0.4 m, within limits)"] = {
        "m_min_kg": float(reach.min()),
        "m_max_kg": float(reach.max()),
    }
    mean_drop = 1.0 - out["smu+massmin"]["mean_m_u_kg"] / out["smu"]["mean_m_u_kg"]
    end_drop = 1.0 - out["smu+massmin"]["end_m_u_kg"] / out["smu"]["end_m_u_kg"]
    numbers = {**out, "mean_reduction": mean_drop, "end_reduction": end_drop}
    checks = [
        check("mean m_u in y0 lowered by the minimisation (fraction)", mean_drop, ">=", 0.02),
        check("m_u in y0 at the end lowered (fraction)", end_drop, ">=", 0.02),
        check("smu+massmin limit violations", out["smu+massmin"]["limit_violations"], "==", 0),
    ]
    return record(
        6,
        PAPER1,
        "§V, Fig. 6",
        "On the 8-DOF linear-axis robot the reflected mass in y0 is minimised effectively "
        "along the 1.5 m motion in y0 (minimisation against none).",
        "live: run_local smu and smu+massmin on linear_axis_iiwa (MuJoCo, friction and rotor "
        "inertia), m_u in y0 of the TCP along segment A->B (every 10 ms, and its last sample), and "
        "Fig. 6's (q_x, q3) grid at the end pose B; threshold: at least 2 % lower, mean and end",
        numbers,
        checks,
        note="The paper gives no number; 2 % is our reading of 'effectively'. The room is "
        "small: the whole reachable self-motion at the end pose B spans m_min..m_max above "
        "(Fig. 6's grid; compare the runs' end values with its m_min)",
    )


# ----------------------------------------------------------------------------- claim 7
def claim_jep_m(n_samples: int = 100, seed: int = 0) -> Record:
    """P2 eq. 39-40: J_ep^m maps (v, q̇7, q̇8) to the end-effector twist, zero entry velocity."""
    from safemotion.rcm import PaperRcm, RcmConstraint
    from safemotion.robots import load_robot

    r = load_robot("ur5_rcm")
    rng = np.random.default_rng(seed)
    worst_twist = worst_lateral = worst_on = 0.0
    ranks: list[int] = []
    n = 0
    while n < n_samples:
        q = r.random_configuration(rng)
        p, R = r.frame_pose(q, "shaft")
        pr = PaperRcm(r, p + rng.uniform(0.05, 0.35) * R[:, 2])
        Jr, Je, *_ = pr.body_jacobians(q)
        if np.linalg.cond(Jr[:, pr.arm]) > 1e4:
            continue
        n += 1
        st = pr.state(q)
        worst_on = max(worst_on, float(np.abs(st.lateral).max()))
        u = rng.normal(size=6) * np.array([0.05, 0.05, 0.05, 1.0, 1.0, 1.0])
        Vr8 = PaperRcm.map_eq40(st.a) @ u
        qd = np.zeros(r.n)
        qd[pr.arm] = np.linalg.solve(Jr[:, pr.arm], Vr8[:6])
        qd[[pr.i7, pr.i8]] = Vr8[6:]
        J39 = PaperRcm.J_ep_m(st.a, st.b, pr.l7, st.q7, st.q8)
        worst_twist = max(worst_twist, float(np.abs(Je @ qd - J39 @ u).max()))
        v_p = PaperRcm.entry_point_velocity(Jr @ qd, st.a)
        rcm = RcmConstraint(r, pr.trocar, "shaft")
        worst_lateral = max(
            worst_lateral, float(np.abs(v_p[:2]).max()), float(np.abs(rcm.jacobian(q) @ qd).max())
        )
        s = np.linalg.svd(J39, compute_uv=False)
        ranks.append(int(np.sum(s > 1e-9 * s[0])))
    numbers = {
        "samples": n,
        "max_twist_error": worst_twist,
        "max_lateral_entry_velocity_m_s": worst_lateral,
        "rank_J_ep_m": sorted(set(ranks)),
    }
    checks = [
        check("eq. 39: max |V_e (pinocchio) - J_ep^m u|", worst_twist, "<", 1e-9),
        check("eq. 40: max lateral entry-point velocity [m/s]", worst_lateral, "<", 1e-9),
    ]
    return record(
        7,
        PAPER2,
        "§3, eq. 39-40",
        "J_ep^m (eq. 39) maps the new variables to the end effector's twist, and eq. 40 "
        "gives zero lateral velocity at the entry point.",
        f"live: ur5_rcm (parallel-axis wrist), {n} random configurations with the trocar on "
        "the shaft, against pinocchio's body Jacobians and the general J_rcm",
        numbers,
        checks,
        note="Rank: J_ep^m has rank "
        + "/".join(str(k) for k in sorted(set(ranks)))
        + " of 6 on every sample (both wrist axes parallel, safemotion.rcm), so the paper's "
        "(J_ep^m)^-1 (Fig. 5) does not exist; the controllers use its pseudo-inverse",
    )


# ----------------------------------------------------------------------------- claim 8
def _short_rcm_task() -> dict[str, Any]:
    """rcm_ur5 cut to about 5 s: c0 -> c3 -> c0 -> reorient -> press -> reorient (the task of
    tests/test_rcm_control.py)."""
    import yaml

    d = yaml.safe_load((SCENARIOS / "rcm_ur5.yaml").read_text())
    wps = d["task"]["waypoints"]
    d["task"]["waypoints"] = {k: wps[k] for k in ("c0", "c3", "reorient", "press")}
    d["task"]["sequence"] = ["c0", "c3", "c0", "reorient", "press", "reorient"]
    d["task"]["nominal_speed"] = 0.04
    d["simulation"]["duration_margin"] = 0.2
    return dict(d)


def claim_rcm_control() -> Record:
    """P2 §5: position, impedance and hybrid control keep the trocar while following the task."""
    from qpctrl.rcm.control import simulate
    from safemotion.scenario import load_scenario_dict

    sc = load_scenario_dict(_short_rcm_task(), "short_rcm_ur5")
    limit_m = 1e-4  # 0.1 mm lateral error at the trocar
    numbers: dict[str, Any] = {}
    checks = []
    for kind in ("position", "impedance", "hybrid"):
        s = simulate(sc, kind).summary
        numbers[kind] = {
            "max_lateral_error_mm": 1e3 * s["max_lateral_error_m"],
            "ee_tracking_rms_mm": 1e3 * s["ee_tracking_rms_m"],
            "max_trocar_force_n": s["max_trocar_force_n"],
            "finished": bool(s["finished"]),
        }
        checks.append(check(f"{kind}: max lateral trocar error [mm]",
                            1e3 * s["max_lateral_error_m"], "<=", 1e3 * limit_m))  # fmt: skip
        checks.append(check(f"{kind}: finished the task", bool(s["finished"]), "==", True))
    return record(
        8,
        PAPER2,
        "§5 (5.1-5.3), §6",
        "Position, hybrid and impedance control through J_ep^m keep the insertion-point "
        "velocity at zero while the end effector follows its task.",
        "live: qpctrl.rcm.control.simulate on rcm_ur5 cut to 6 segments (~5 s simulated, the "
        "task of tests/test_rcm_control.py), body wall 500 N/m, press into tissue",
        numbers,
        checks,
        note="Threshold 0.1 mm: the paper gives no number ('kept at zero')",
    )


#: The claims in order: (id, function, fast). Fast ones run in seconds (CI); 4, 5 and 9 read
#: committed results; 8 simulates ~15 s of three controllers.
CLAIMS: list[tuple[int, Callable[[], Record], bool]] = [
    (1, claim_fig2b, True),
    (2, claim_goal_search, True),
    (3, claim_friction, True),
    (4, claim_fig5_qualitative, False),
    (5, claim_fig5_quantitative, False),
    (6, claim_fig6, True),
    (7, claim_jep_m, True),
    (8, claim_rcm_control, False),
    (9, claim_fig5_visible, False),
]
FAST = tuple(cid for cid, _, fast in CLAIMS if fast)
KEYS = ("id", "paper", "section", "statement", "computed", "numbers", "verdict", "reason")


def _flat(numbers: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k, v in numbers.items():
        if k == "checks":
            continue
        if isinstance(v, dict):
            out += _flat(v, f"{prefix}{k}.")
        else:
            out.append(f"{prefix}{k} = {v}")
    return out


def markdown_row(rec: Record) -> str:
    """One table row of ``claims.md`` (numbers as ``key = value``, rounded)."""

    def cell(s: str) -> str:
        return s.replace("|", "\\|").replace("\n", " ")

    nums = "; ".join(_flat(rec["numbers"]))
    return (
        "| "
        + " | ".join(
            cell(str(x))
            for x in (
                rec["id"],
                rec["paper"].split(" ")[0],
                rec["section"],
                rec["statement"],
                rec["computed"],
                nums,
                f"**{rec['verdict']}**",
                rec["reason"],
            )
        )
        + " |"
    )


def markdown(records: list[Record], generated: str) -> str:
    lines = [
        "# The papers' claims, checked",
        "",
        f"Written by `safemotion reproduce` (`make claims`) at {generated}. Paper 1 (P1): "
        "Mansfeld et al., reflected mass minimisation; paper 2 (P2): From et al., RMIS "
        "kinematics. Each verdict is the outcome of the checks in `claims.json` (value, "
        "threshold); numbers are rounded to 4 significant digits. Claims 4 and 5 read the "
        "committed `results/*/metrics.json` (`make results`); the others are computed live.",
        "",
        "| id | paper | section | statement | computed | numbers | verdict | reason |",
        "|---|---|---|---|---|---|---|---|",
    ]
    lines += [markdown_row(r) for r in records]
    lines.append("")
    return "\n".join(lines)
