"""Waypoint reachability, checked by every command before any work.

A waypoint the robot cannot reach is invalid input (exit 2), like a value out of its range:
the file states a task this robot cannot be given. The loader runs no inverse kinematics (it
is a schema check), so the commands run it here, once, right after loading:

* without a trocar: every waypoint of the sequence by :meth:`Scenario.waypoint_configuration`
  (the cached IK the planners and controllers start from; about 0.1 s per scenario);
* with a trocar: the planners' own trocar path (:func:`safemotion.nominal.trocar_cycle` at
  ``planner.nodes_per_segment`` nodes per segment, the OCP's nominal guess; about 1 s): IK
  through the trocar along every segment, so a waypoint or segment the shaft cannot reach
  through the trocar is named with its segment.

Problems are raised as one :class:`~safemotion.exceptions.ScenarioError` (one line per
waypoint, ``<file>: task.waypoints.<name>: ... (expected ...)``).

The nominal path between the waypoints, which ``safemotion check`` shows and judges, is the
kernel's: :mod:`safemotion.nominal`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from safemotion import scenario as _scenario
from safemotion.exceptions import IKError, RcmError, ScenarioError
from safemotion.nominal import nominal_path, rcm_of, trocar_cycle
from safemotion.scenario import Scenario


def unreachable_waypoints(sc: Scenario) -> list[str]:
    """One problem line per unreachable waypoint (empty: every waypoint is reachable)."""
    source = str(sc.path or "<dict>")
    if sc.trocar is not None:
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


def warn_nominal_path(sc: Scenario, file: str | Path) -> list[str]:
    """``check``'s warnings on the nominal path (a branch switch, a path out of the joint
    limits), each on stderr, before ``plan`` or ``compare`` solve anything: a plan over such
    a path is slow and over its limits, and would say so only at the end. Returns them."""
    warnings = nominal_path(sc).warnings
    for w in warnings:
        print(f"warning: {w} (safemotion check {file} shows the IK solutions)", file=sys.stderr)
    return warnings
