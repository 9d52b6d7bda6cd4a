"""Waypoint reachability, checked by every command before any work; the nominal path
between the waypoints, shown and judged by ``safemotion check``.

A waypoint the robot cannot reach is invalid input (exit 2), like a value out of its range:
the file states a task this robot cannot be given. The loader runs no inverse kinematics (it
is a schema check), so the commands run it here, once, right after loading:

* without a trocar: every waypoint of the sequence by :meth:`Scenario.waypoint_configuration`
  (the cached IK the planners and controllers start from; about 0.1 s per scenario);
* with a trocar: the planners' own trocar path (:func:`planner.guesses.trocar_cycle` at
  ``planner.nodes_per_segment`` nodes per segment, the OCP's nominal guess; about 1 s): IK
  through the trocar along every segment, so a waypoint or segment the shaft cannot reach
  through the trocar is named with its segment.

Problems are raised as one :class:`~safemotion.exceptions.ScenarioError` (one line per
waypoint, ``<file>: task.waypoints.<name>: ... (expected ...)``).

A reachable task can still be a bad one: every waypoint's inverse kinematics starts from
``robot.q_home`` (the IK seed), and two waypoints whose solutions lie on different branches
(a shoulder, elbow or wrist flipped between them) are joined by no short joint path. The
planners then start from a nominal path that jumps, and toppra's plan over it is slow and over
its limits. :func:`nominal_path` computes what the planners start from (the IK solution of
every waypoint, and the joint path along every segment: :func:`planner.guesses.line_path`, or
the trocar cycle) and :func:`path_warnings` names each segment where that path

* cannot follow the segment's line within the joint limits (a node's pose off the line: IK
  along the line was clipped at a joint limit), or
* jumps: a step of more than :data:`JUMP_RAD` in one joint between two of its
  :data:`PATH_SAMPLES` nodes that is also :data:`JUMP_RATIO` times the segment's median step
  (a branch switch: the solutions at its ends lie on different branches),

naming ``robot.q_home`` as the seed to change. These are warnings (``check`` still exits 0):
the planners may still find a plan, but not the one the user meant.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from safemotion import scenario as _scenario
from safemotion.exceptions import IKError, RcmError, ScenarioError
from safemotion.scenario import Scenario


def unreachable_waypoints(sc: Scenario) -> list[str]:
    """One problem line per unreachable waypoint (empty: every waypoint is reachable)."""
    source = str(sc.path or "<dict>")
    if sc.trocar is not None:
        from planner.guesses import rcm_of, trocar_cycle

        rcm = rcm_of(sc)
        assert rcm is not None
        try:
            trocar_cycle(sc, sc.spec.planner.nodes_per_segment, rcm)
        except RcmError as exc:
            return [
                f"{source}: task.waypoints: not reachable through the trocar: {exc} "
                "(expected every waypoint and segment reachable with the shaft through the "
                "trocar, within the joint limits and the insertion range)"
            ]
        return []
    problems = []
    for name in dict.fromkeys(sc.sequence):
        try:
            sc.waypoint_configuration(name)
        except IKError as exc:  # the message names the waypoint, its position, the frame
            problems.append(
                f"{source}: task.waypoints.{name}: {exc} (expected a pose the task frame "
                f"{sc.task_frame!r} reaches within the joint limits)"
            )
    return problems


def require_reachable(sc: Scenario) -> Scenario:
    """``sc`` if every waypoint is reachable, else :class:`ScenarioError` (exit 2)."""
    problems = unreachable_waypoints(sc)
    if problems:
        raise ScenarioError(problems)
    return sc


def load_reachable(path: str | Path) -> Scenario:
    """:func:`~safemotion.scenario.load_scenario` then :func:`require_reachable`: what every
    command runs first (looked up on the module, so a test can patch the loader)."""
    return require_reachable(_scenario.load_scenario(Path(path)))


# ----------------------------------------------------------------------------- nominal path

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
    :func:`path_warnings`. Call it on a scenario :func:`require_reachable` accepted."""
    if sc.trocar is not None:
        from planner.guesses import rcm_of, trocar_cycle

        rcm = rcm_of(sc)
        assert rcm is not None
        N = sc.spec.planner.nodes_per_segment
        q, wq = trocar_cycle(sc, N, rcm)
        segments = [q[i * N : (i + 1) * N + 1] for i in range(len(sc.segments))]
    else:
        from planner.guesses import line_path

        wq = {w: sc.waypoint_configuration(w) for w in dict.fromkeys(sc.sequence)}
        segments = []
        if sc.spec.task.path == "line":
            done: dict[tuple[str, str], np.ndarray] = {}
            for i, (a, b) in enumerate(sc.segments):
                if (b, a) in done:  # the same line backwards
                    segments.append(done[(b, a)][::-1].copy())
                    continue
                done[(a, b)] = line_path(sc, i, wq[a], wq[b], samples)
                segments.append(done[(a, b)])
    return NominalPath(wq, segments, path_warnings(sc, wq, segments))


def path_warnings(sc: Scenario, wq: dict[str, np.ndarray], segments: list[np.ndarray]) -> list[str]:
    """One line per segment whose nominal path leaves its line or jumps (module docstring)."""
    from safemotion.path import task_lines

    robot = sc.robot
    names = robot.joint_names
    lo, hi = robot.limits.q_min, robot.limits.q_max
    lines = task_lines(sc)
    seg_names = sc.segment_names()
    seed = "robot.q_home (the IK seed of every waypoint)"
    out: list[str] = []
    for i, path in enumerate(segments):
        a, b = sc.segments[i]
        where = f"segment {seg_names[i]}"
        M = len(path) - 1
        # off the line: a node IK could not put on it within the joint limits
        for k in range(1, M):
            target = lines[i].pose(k / M * lines[i].length)
            p, R = robot.frame_pose(path[k], sc.task_frame)
            dp = float(np.linalg.norm(p - target.translation))
            dr = float(np.linalg.norm(pin.log3(target.rotation @ R.T)))
            if dp > OFF_LINE_M or (sc.spec.task.orientation == "hold" and dr > OFF_LINE_RAD):
                at = np.flatnonzero((path[k] <= lo + 1e-6) | (path[k] >= hi - 1e-6))
                why = (
                    "at the limit of " + ", ".join(names[j] for j in at)
                    if at.size
                    else "IK along the line does not converge (a singularity?)"
                )
                out.append(
                    f"{where}: the nominal path leaves the joint limits: at "
                    f"{k / M * lines[i].length:.3f} m of {lines[i].length:.3f} m it is "
                    f"{dp * 1e3:.1f} mm off the line ({why}); move the waypoints or change "
                    f"{seed}"
                )
                break
        # jumps: a branch switch between the two waypoints' solutions
        steps = np.abs(np.diff(path, axis=0))  # (M, n)
        biggest = steps.max(axis=1)
        median = float(np.median(biggest)) if biggest.size else 0.0
        k = int(np.argmax(biggest)) if biggest.size else 0
        if biggest.size and biggest[k] > max(JUMP_RAD, JUMP_RATIO * median):
            j = int(np.argmax(steps[k]))
            flips = [
                names[m]
                for m in range(robot.n)
                if wq[a][m] * wq[b][m] < 0 and min(abs(wq[a][m]), abs(wq[b][m])) > 0.1
            ]
            flip = f"; sign flips from {a} to {b}: {', '.join(flips)}" if flips else ""
            out.append(
                f"{where}: the nominal path jumps {steps[k][j]:.2f} rad in {names[j]} between "
                f"two of its {M + 1} nodes ({k / M:.0%} to {(k + 1) / M:.0%} of the way; median "
                f"step {median:.3f} rad): the IK solutions of {a} and {b} lie on different "
                f"branches{flip}; change {seed} to a posture on one branch (e.g. the solution "
                f"of {a} shown above) or move the waypoints"
            )
    return out
