"""Initial guesses of the OCP: inverse kinematics at the waypoints and along the lines.

Null-space branches (the first paper's self-motion, Fig. 2b):

* ``nominal``: every waypoint by IK nearest the home posture (``Scenario.waypoint_configuration``);
* ``min_mass``: at every waypoint that starts or ends a segment whose faces are exposed, the
  global minimum of the reflected mass (in that segment's direction of motion, at the POI)
  over the self-motion within the joint limits; other waypoints nominal;
* ``min_mass_k``: the k-th lowest reachable local minimum (another branch: elbow left/right).

Between the waypoints the guess follows the line: IK at each node, seeded by the previous node
and pulled toward the interpolation of the two end configurations, so that it stays on the
chosen branch. Times come from the nominal time law (``path.TimeLaw``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin

from safemotion.exceptions import SafemotionError
from safemotion.ik import solve_ik
from safemotion.path import TimeLaw, task_lines
from safemotion.selfmotion import trace_self_motion

__all__ = ["Guess", "branch_configurations", "guesses", "line_path"]


@dataclasses.dataclass(frozen=True)
class Guess:
    """An initial guess: node configurations (K, n), segment durations (S,), a label."""

    name: str
    q: np.ndarray
    durations: np.ndarray
    waypoint_q: dict[str, np.ndarray]


def _critical_direction(scenario: Any, name: str, exposure: list[list[list[str]]]) -> Any:
    """Direction of motion of the first exposed segment that touches waypoint ``name``."""
    for i, (a, b) in enumerate(scenario.segments):
        if name in (a, b) and any(k != "hidden" for faces in exposure[i] for k in faces):
            return scenario.segment_direction(i)
    return None


def branch_configurations(
    scenario: Any, exposure: list[list[list[str]]], rank: int = 0
) -> dict[str, np.ndarray]:
    """Waypoint configurations at the ``rank``-th lowest reachable mass minimum (module doc)."""
    robot = scenario.robot
    poi_frame = scenario.pois[0].frame if scenario.pois else scenario.task_frame
    out: dict[str, np.ndarray] = {}
    for name in dict.fromkeys(scenario.sequence):
        q_nom = scenario.waypoint_configuration(name)
        u = _critical_direction(scenario, name, exposure)
        if u is None or robot.n - 6 != 1:
            out[name] = q_nom
            continue
        try:
            sm = trace_self_motion(
                robot,
                q_nom,
                u,
                frame=scenario.task_frame,
                poi_frame=poi_frame,
                step=0.02,
                with_armature=bool(scenario.with_armature),
            )
        except SafemotionError:
            out[name] = q_nom
            continue
        mins = sorted(
            (e for e in sm.extrema if e.kind == "min" and e.reachable), key=lambda e: e.m_u_kg
        )
        if not mins:
            reach = np.flatnonzero(sm.reachable)
            if reach.size == 0:
                out[name] = q_nom
                continue
            k = int(reach[np.argmin(sm.m_u[reach])])
            out[name] = sm.q[k].copy()
            continue
        out[name] = mins[min(rank, len(mins) - 1)].q.copy()
    return out


def line_path(scenario: Any, i: int, qa: np.ndarray, qb: np.ndarray, M: int) -> np.ndarray:
    """IK along line i at M + 1 equally spaced progress values, from qa to qb (M+1, n)."""
    robot = scenario.robot
    line = task_lines(scenario)[i]
    out = [qa.copy()]
    q = qa.copy()
    for m in range(1, M + 1):
        lam = m / M
        if m == M:
            out.append(qb.copy())
            break
        target = line.pose(lam * line.length)
        posture = (1 - lam) * qa + lam * qb
        q = _ik(
            robot, pin.SE3(target.rotation, target.translation), q, scenario.task_frame, posture
        )
        out.append(q.copy())
    return np.array(out)


def _ik(robot: Any, target: pin.SE3, q: np.ndarray, frame: str, posture: np.ndarray) -> Any:
    """IK for a guess: posture-pulled first; without the pull, then unclipped, as fallbacks."""
    for gain, limits in ((0.05, True), (1e-3, True), (0.0, False)):
        try:
            q_new = solve_ik(
                robot,
                target,
                q,
                frame=frame,
                q_posture=posture,
                posture_gain=gain,
                max_iter=400,
                tol=1e-8,
                respect_limits=limits,
            )
            return np.clip(q_new, robot.limits.q_min, robot.limits.q_max)
        except SafemotionError:
            continue
    return q  # a guess only: the OCP starts from the previous node here


def nominal_durations(scenario: Any) -> np.ndarray:
    return np.array(
        [
            TimeLaw(
                scenario.segment_length(i), scenario.nominal_speed, scenario.nominal_acceleration
            ).duration
            for i in range(len(scenario.segments))
        ]
    )


def guess_from_waypoints(scenario: Any, name: str, wq: dict[str, np.ndarray], N: int) -> Guess:
    """Nodes along the lines between the given waypoint configurations."""
    rows = []
    for i, (a, b) in enumerate(scenario.segments):
        seg = line_path(scenario, i, wq[a], wq[b], N)
        rows.append(seg if i == 0 else seg[1:])
    return Guess(name, np.vstack(rows), nominal_durations(scenario), wq)


def guesses(scenario: Any, exposure: list[list[list[str]]], N: int, count: int) -> list[Guess]:
    """Up to ``count`` distinct guesses: nominal, min_mass, min_mass_1, ... (module doc)."""
    nominal = {w: scenario.waypoint_configuration(w) for w in dict.fromkeys(scenario.sequence)}
    out = [guess_from_waypoints(scenario, "nominal", nominal, N)]
    rank = 0
    seen = [np.concatenate(list(nominal.values()))]
    while len(out) < count and rank < 4:
        wq = branch_configurations(scenario, exposure, rank)
        key = np.concatenate(list(wq.values()))
        rank += 1
        if any(np.linalg.norm(key - s) < 1e-3 for s in seen):
            continue
        seen.append(key)
        label = "min_mass" if rank == 1 else f"min_mass_{rank - 1}"
        out.append(guess_from_waypoints(scenario, label, wq, N))
    return out
