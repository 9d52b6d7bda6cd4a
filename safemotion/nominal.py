"""The nominal path: the joint path the planners start from, and what is wrong with it.

Every waypoint's inverse kinematics starts from ``robot.q_home`` (the IK seed) and is pulled
toward it (:meth:`Scenario.waypoint_configuration`). Between two waypoints the nominal path
follows the segment's line: IK at each node, seeded by the previous node and pulled toward the
interpolation of the two end configurations, so that it stays on their branch
(:func:`line_path`). toppra retimes this path and the OCP's first start is it.

With a trocar every node of the whole cycle is solved through the trocar by
:func:`safemotion.rcm.rcm_ik` (task pose *and* zero lateral error), in sequence order, each
node warm-started from the previous one, so the path is one continuous trocar-consistent
cycle (:func:`trocar_cycle`). The null space left by the trocar and the task is chosen by a
posture: ``q_home`` with the wrist balanced (``q7 = q8``, where the robot has the paper's
wrist joints), or one configuration per waypoint interpolated along the lines.

A reachable task can still be a bad one: two waypoints whose solutions lie on different
branches (a shoulder, elbow or wrist flipped between them) are joined by no short joint path,
the nominal path jumps, and toppra's plan over it is slow and over its limits.
:func:`nominal_path` computes the path (:data:`PATH_SAMPLES` nodes per segment; with a
trocar ``planner.nodes_per_segment``) and :func:`path_warnings` names each segment where it

* cannot follow the segment's line within the joint limits (a node's pose more than
  :data:`OFF_LINE_M` off the line or :data:`OFF_LINE_RAD` off the held orientation: IK along
  the line was clipped at a joint limit), or
* jumps: a step of more than :data:`JUMP_RAD` in one joint between two nodes that is also
  :data:`JUMP_RATIO` times the segment's median step: a branch switch, or, where every
  joint that jumps lands within its usual step once whole turns are taken off, a full turn
  of a joint to the same pose,

naming ``robot.q_home`` as the seed to change; a segment back along a line already named is
not named again. These are warnings: the planners may still find a plan, but not the one the
user meant (toppra retimes the jump as it is: slow, and over the joint limits).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from safemotion.exceptions import SafemotionError
from safemotion.ik import solve_ik
from safemotion.path import TimeLaw, task_lines
from safemotion.rcm import RcmConstraint, rcm_ik
from safemotion.scenario import Scenario

__all__ = [
    "NominalPath",
    "line_path",
    "nominal_path",
    "null_projector",
    "path_warnings",
    "rcm_of",
    "trocar_cycle",
]

# ------------------------------------------------------------------------------ lines


def line_path(scenario: Scenario, i: int, qa: np.ndarray, qb: np.ndarray, M: int) -> np.ndarray:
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


# ----------------------------------------------------------------------------- trocar

NULL_STEP = 0.05
"""Largest null-space step [rad] toward the posture per node of a trocar path."""

PULL_LENGTH = 0.01
"""Task-path length [m] over which a trocar path relaxes toward its posture: a node ``ds``
further takes the fraction ``min(1, ds / PULL_LENGTH)`` of the null-space step, so the joint
path's derivative dq/ds stays bounded however dense the nodes (toppra's 0.5 mm knots: a fixed
step per node made q''(s) large and the retimed path broke the acceleration limits)."""


def rcm_of(scenario: Scenario) -> RcmConstraint | None:
    """The scenario's trocar constraint, or None."""
    tr = scenario.trocar
    return None if tr is None else RcmConstraint.from_trocar(scenario.robot, tr)


def _wrist_joints(robot: Any) -> tuple[int, int] | None:
    """Indices of the paper's parallel-axis wrist joints (q7, q8), if the robot has them."""
    names = list(robot.joint_names)
    if "wrist_q7" in names and "wrist_q8" in names:
        return names.index("wrist_q7"), names.index("wrist_q8")
    return None


def null_projector(robot: Any, rcm: RcmConstraint, q: np.ndarray, frame: str) -> np.ndarray:
    """Projector (n, n) onto the self-motion of the stacked [J_rcm; J_task] at q."""
    J = np.vstack([rcm.jacobian(q), robot.frame_jacobian(q, frame)])
    return np.eye(robot.n) - np.linalg.pinv(J, rcond=1e-6) @ J


def _pull(q: np.ndarray, posture: np.ndarray, balance: tuple[int, int] | None) -> np.ndarray:
    """Posture pull (n,); with ``balance`` the wrist pair is pulled toward q7 = q8 instead."""
    pull = posture - q
    if balance is not None:
        i7, i8 = balance
        d = 0.5 * (q[i7] - q[i8])
        pull[i7], pull[i8] = -d, d
    return pull


def _rcm_node(
    scenario: Scenario,
    rcm: RcmConstraint,
    target: pin.SE3,
    q_prev: np.ndarray,
    posture: np.ndarray,
    balance: tuple[int, int] | None,
    gain: float = 1.0,
) -> np.ndarray:
    """One node: a bounded null-space step (``gain`` of the pull) toward ``posture``, then IK
    through the trocar.

    Raises:
        RcmError: the pose is not reachable through the trocar (from either seed).
    """
    robot, frame = scenario.robot, scenario.task_frame
    lo, hi = robot.limits.q_min, robot.limits.q_max
    step = gain * null_projector(robot, rcm, q_prev, frame) @ _pull(q_prev, posture, balance)
    nrm = float(np.linalg.norm(step))
    if nrm > NULL_STEP:
        step *= NULL_STEP / nrm
    seeds = [np.clip(q_prev + step, lo, hi), q_prev]
    err: SafemotionError | None = None
    for seed in seeds:
        try:
            return rcm_ik(
                robot, rcm, target, frame, seed, posture, posture_gain=0.05, wrist_balance=balance
            )
        except SafemotionError as exc:
            err = exc
    assert err is not None
    raise err


def trocar_cycle(
    scenario: Scenario,
    N: int | list[int],
    rcm: RcmConstraint,
    postures: dict[str, np.ndarray] | None = None,
    timed: bool = False,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The whole cycle through the trocar: (K, n) node configurations and waypoint ones.

    Nodes: N per segment (an int, or one count per segment) at equal arc length, or
    (``timed``) at the progress of the nominal time law (``path.TimeLaw``) at N equal time
    steps. Orientation slerped by the progress (as the OCP's reference). Every node is solved by
    :func:`safemotion.rcm.rcm_ik`, warm-started from the previous node. ``postures``: a
    configuration per waypoint name, interpolated along each line as the null-space posture
    (no wrist balance); None: ``q_home`` with the wrist balanced (the nominal branch).

    Returns:
        ``(q, waypoint_q)``: q (S N + 1, n) with e(q_k) = 0 and the task pose at every node;
        waypoint_q the configuration at each waypoint's first visit.

    Raises:
        RcmError: a node not reachable through the trocar within the joint limits and the
            insertion range (the message names it).
    """
    robot = scenario.robot
    lines = task_lines(scenario)
    balance = _wrist_joints(robot) if postures is None else None
    home = np.asarray(scenario.q_home, float)

    def posture(i: int, lam: float) -> np.ndarray:
        if postures is None:
            return home
        a, b = scenario.segments[i]
        return (1 - lam) * postures[a] + lam * postures[b]

    first = scenario.segments[0][0]
    seed = home if postures is None else postures[first]
    q = rcm_ik(
        robot,
        rcm,
        scenario.waypoints[first],
        scenario.task_frame,
        seed,
        posture(0, 0.0),
        wrist_balance=balance,
    )
    for _ in range(100):  # settle the first node on its posture (full null-space steps)
        q_new = _rcm_node(scenario, rcm, scenario.waypoints[first], q, posture(0, 0.0), balance)
        done = float(np.max(np.abs(q_new - q))) < 1e-7
        q = q_new
        if done:
            break
    rows = [q.copy()]
    wq = {first: q.copy()}
    counts = [N] * len(lines) if isinstance(N, int) else list(N)
    for i, line in enumerate(lines):
        law = TimeLaw(line.length, scenario.nominal_speed, scenario.nominal_acceleration)
        Ni = counts[i]
        lam_prev = 0.0
        for m in range(1, Ni + 1):
            lam = m / Ni
            if timed and line.length > 0:
                lam = law.at(lam * law.duration)[0] / line.length
            end = m == Ni
            X = scenario.waypoints[scenario.segments[i][1]] if end else line.pose(lam * line.length)
            try:
                gain = min(1.0, (lam - lam_prev) * line.length / PULL_LENGTH)
                q = _rcm_node(scenario, rcm, X, q, posture(i, lam), balance, gain)
                lam_prev = lam
            except SafemotionError as exc:
                name = scenario.segment_names()[i]
                raise type(exc)(f"trocar path, segment {name} at {lam:.2f}: {exc}") from None
            rows.append(q.copy())
        wq.setdefault(scenario.segments[i][1], q.copy())
    return np.array(rows), wq


# ------------------------------------------------------------------------- the judgement

#: Nodes per segment of the nominal path that ``check`` judges (toppra's default sampling).
PATH_SAMPLES = 20
#: A step of one joint [rad or m] between two nodes of the nominal path larger than this, and
#: :data:`JUMP_RATIO` times the segment's median step, is a jump (module docstring).
JUMP_RAD = 0.3
JUMP_RATIO = 5.0
#: A node of the nominal path farther than this from the segment's line [m] / its held
#: orientation [rad] did not follow it (IK clipped at a joint limit).
OFF_LINE_M = 1e-3
OFF_LINE_RAD = 1e-2
#: What every warning names as the thing to change.
SEED = "robot.q_home (the IK seed of every waypoint)"


@dataclass(frozen=True)
class NominalPath:
    """What the planners start from, and what is wrong with it.

    Attributes:
        waypoint_q: The IK solution of each waypoint [(n,)], by name (sequence order).
        segments: Per segment, the joint path [(M + 1, n)] from its start to its end waypoint
            (empty list for ``task.path: free``: no path is prescribed between waypoints).
        warnings: One line per problem (module docstring), empty when none.
    """

    waypoint_q: dict[str, np.ndarray]
    segments: list[np.ndarray] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def nominal_path(sc: Scenario, samples: int = PATH_SAMPLES) -> NominalPath:
    """The waypoints' IK solutions and the nominal joint path of every segment, judged by
    :func:`path_warnings` (module docstring).

    Raises:
        IKError: A waypoint out of reach; RcmError: a trocar path out of reach (a scenario
            the commands' reachability check accepted raises neither).
    """
    if sc.trocar is not None:
        rcm = rcm_of(sc)
        assert rcm is not None
        N = sc.spec.planner.nodes_per_segment
        q, wq = trocar_cycle(sc, N, rcm)
        segments = [q[i * N : (i + 1) * N + 1] for i in range(len(sc.segments))]
        return NominalPath(wq, segments, path_warnings(sc, wq, segments))
    wq = {w: sc.waypoint_configuration(w) for w in dict.fromkeys(sc.sequence)}
    segments = []
    done: dict[tuple[str, str], np.ndarray] = {}
    for i, (a, b) in enumerate(sc.segments):
        if (b, a) in done:  # the same line backwards
            segments.append(done[(b, a)][::-1].copy())
            continue
        done[(a, b)] = line_path(sc, i, wq[a], wq[b], samples)
        segments.append(done[(a, b)])
    return NominalPath(wq, segments, path_warnings(sc, wq, segments))


def path_warnings(sc: Scenario, wq: dict[str, np.ndarray], segments: list[np.ndarray]) -> list[str]:
    """One line per segment whose nominal path leaves its line or jumps (module docstring);
    a segment that runs back along a line already named is not named again."""
    lines = task_lines(sc)
    seg_names = sc.segment_names()
    out: list[str] = []
    named: set[tuple[str, str]] = set()
    for i, path in enumerate(segments):
        a, b = sc.segments[i]
        if (b, a) in named:
            continue
        found = [w for w in (_off_line(sc, lines[i], path), _jump(sc, a, b, path)) if w]
        if found:
            named.add((a, b))
            back = " (and back)" if (b, a) in sc.segments else ""
            out += [f"segment {seg_names[i]}{back}: {w}" for w in found]
    return out


def _off_line(sc: Scenario, line: Any, path: np.ndarray) -> str | None:
    """Where the path [(M + 1, n)] first leaves its line (IK clipped at a joint limit)."""
    robot = sc.robot
    lo, hi = robot.limits.q_min, robot.limits.q_max
    M = len(path) - 1
    for k in range(1, M):
        target = line.pose(k / M * line.length)
        p, R = robot.frame_pose(path[k], sc.task_frame)
        dp = float(np.linalg.norm(p - target.translation))
        dr = float(np.linalg.norm(pin.log3(target.rotation @ R.T)))
        if dp > OFF_LINE_M or (sc.spec.task.orientation == "hold" and dr > OFF_LINE_RAD):
            at = np.flatnonzero((path[k] <= lo + 1e-6) | (path[k] >= hi - 1e-6))
            why = (
                "at the limit of " + ", ".join(robot.joint_names[j] for j in at)
                if at.size
                else "IK along the line does not converge: a singularity?"
            )
            return (
                f"the nominal path leaves the joint limits: at {k / M * line.length:.3f} m of "
                f"{line.length:.3f} m the task frame is {dp * 1e3:.1f} mm and {dr:.3f} rad off "
                f"the line ({why}); move the waypoints or change {SEED}"
            )
    return None


def _jump(sc: Scenario, a: str, b: str, path: np.ndarray) -> str | None:
    """The largest step between two nodes of the path [(M + 1, n)] if it is a jump: a branch
    switch, or a full turn of a joint (the same pose, 2 pi further on). A joint jumps where
    its step exceeds both :data:`JUMP_RAD` and :data:`JUMP_RATIO` times its median step."""
    names = sc.robot.joint_names
    M = len(path) - 1
    d = np.diff(path, axis=0)  # (M, n)
    steps = np.abs(d)
    biggest = steps.max(axis=1)
    if not biggest.size:
        return None
    median = float(np.median(biggest))
    k = int(np.argmax(biggest))
    if biggest[k] <= max(JUMP_RAD, JUMP_RATIO * median):
        return None
    bar = np.maximum(JUMP_RAD, JUMP_RATIO * np.median(steps, axis=0))  # (n,)
    moved = [int(j) for j in np.argsort(-steps[k]) if steps[k][j] > bar[j]]
    moved = moved or [int(np.argmax(steps[k]))]
    what = ", ".join(f"{names[j]} {steps[k][j]:.2f}" for j in moved)
    head = (
        f"the nominal path jumps between two of its {M + 1} nodes ({k / M:.0%} to "
        f"{(k + 1) / M:.0%} of the way, median step {median:.3f}): {what} [rad or m]"
    )
    turns = np.round(d[k] / (2 * np.pi))
    rest = np.abs(d[k] - 2 * np.pi * turns)  # the step without its whole turns
    if all(turns[j] != 0 and rest[j] <= bar[j] for j in moved):
        return (
            f"{head}: a full turn, the same pose: the IK solution of {b} is 2 pi from where "
            f"the path from {a} arrives, and the planners would turn the joint all the way "
            f"round; change {SEED} so that it lands nearer, or move the waypoints"
        )
    return (
        f"{head}: the IK solutions of {a} and {b} lie on different branches (a shoulder, "
        f"elbow or wrist flipped between them); change {SEED} to a posture on one branch "
        f"(e.g. the solution of {a} shown above) or move the waypoints"
    )
