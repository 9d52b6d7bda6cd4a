"""The loaded scenario: :class:`Scenario` (validated, typed, with its robot) and its
:class:`Trocar`."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from pydantic import ValidationError

from safemotion.exceptions import IKError, ScenarioError
from safemotion.ik import solve_ik
from safemotion.model import RobotModel
from safemotion.safety import POI, SafetyCurve
from safemotion.scenario.errors import problem_line, schema_problems
from safemotion.scenario.schema import DESCRIBED_ROBOT_FIELDS, PlannerSpec, ScenarioSpec, shown


@dataclass(frozen=True, repr=False)
class Trocar:
    """The trocar of a scenario (remote centre of motion).

    Attributes:
        position: Trocar point in the world [(3,)] [m].
        shaft_frame: Robot frame of the shaft line ``origin + s * shaft_axis``.
        shaft_axis: Unit direction of the shaft line in the shaft frame [(3,)].
        lateral_stiffness: Body-wall stiffness against lateral shaft motion [N/m].
        depth_min: Lowest line coordinate ``s`` of the trocar point [m].
        depth_max: Highest line coordinate ``s`` of the trocar point [m].
    """

    position: np.ndarray
    shaft_frame: str
    shaft_axis: np.ndarray
    lateral_stiffness: float
    depth_min: float
    depth_max: float

    def __repr__(self) -> str:
        p = np.array2string(self.position, precision=4)
        a = np.array2string(self.shaft_axis, precision=4)
        return (
            f"Trocar(position={p}, shaft_frame={self.shaft_frame!r}, shaft_axis={a}, "
            f"depth=[{self.depth_min:g}, {self.depth_max:g}] m, k={self.lateral_stiffness:g})"
        )


PLAN_RELEVANT: tuple[str, ...] = ("robot", "curves", "pois", "task", "trocar")
"""The top-level blocks a Plan depends on (the planner, controller and simulation blocks
change how a plan is made or run, not what it must do)."""


def _diff(a: Any, b: Any, path: str, out: list[str], limit: int = 20) -> None:
    """Append ``path: plan A, scenario B`` for every leaf where ``a`` and ``b`` differ."""
    if len(out) >= limit:
        return
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=str):
            _diff(a.get(key), b.get(key), f"{path}.{key}" if path else str(key), out, limit)
    elif (
        isinstance(a, list)
        and isinstance(b, list)
        and len(a) == len(b)
        and any(isinstance(x, dict | list) for x in a)
    ):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _diff(x, y, f"{path}[{i}]", out, limit)
    elif a != b:
        out.append(f"{path}: plan {shown(a)}, scenario {shown(b)}")


IK_POSTURE_GAIN = 0.05
"""Null-space pull toward q_home in waypoint IK: strong enough to stay on q_home's branch of the
self-motion (an SRS arm has several disjoint ones per pose), weak enough to converge."""


@dataclass(repr=False)
class Scenario:
    """A validated scenario, ready for the planner and the controllers.

    Attributes:
        name: Scenario name.
        path: The file it was read from (None when built from a dict).
        hash: sha256 hex digest of the file's bytes ("" when built from a dict); for a
            robot built from a URDF, of the file's digest and the URDF's
            (:func:`scenario_hash`).
        spec: The validated schema model (planner, controller, simulation settings, ...).
        robot: The robot, built with ``robot.params``; limit overrides and ``q_home``
            applied; carrying ``task.payload_kg`` at the task frame (the model of the
            planner, the controllers and the checker of Plans).
        curves: Safety curves by name.
        pois: Points of interest with their faces.
        task_frame: Frame that visits the waypoints.
        waypoints: World poses of the task frame by waypoint name.
        sequence: Waypoint names in visiting order.
        segments: Consecutive pairs of ``sequence``.
        nominal_speed: Cruise speed along the path [m/s].
        nominal_acceleration: Acceleration to and from the cruise speed [m/s^2].
        with_armature: Reflected mass with rotor inertia (False: link side).
        seed: Seed of all randomness.
        trocar: The trocar, or None.
        q_home: IK seed and posture [(n,)] (``robot.q_home``).
        unloaded_robot: ``robot`` without ``task.payload_kg`` (None: the same robot): the
            robot a simulation starts from (it adds ``simulation.payload_kg``).
    """

    name: str
    path: Path | None
    hash: str
    spec: ScenarioSpec
    robot: RobotModel
    curves: dict[str, SafetyCurve]
    pois: list[POI]
    task_frame: str
    waypoints: dict[str, pin.SE3]
    sequence: list[str]
    segments: list[tuple[str, str]]
    nominal_speed: float
    nominal_acceleration: float
    with_armature: bool
    seed: int
    trocar: Trocar | None = None
    q_home: np.ndarray = field(default_factory=lambda: np.zeros(0))
    unloaded_robot: RobotModel | None = None
    _ik_cache: dict[str, np.ndarray] = field(default_factory=dict, init=False)

    def __repr__(self) -> str:
        return (
            f"Scenario({self.name!r}, robot={self.robot.name!r}, "
            f"sequence={'-'.join(self.sequence)}, pois={[p.name for p in self.pois]}, "
            f"v_nominal={self.nominal_speed:g} m/s, source={str(self.path or '<dict>')!r})"
        )

    @property
    def bare_robot(self) -> RobotModel:
        """The robot without ``task.payload_kg``: what a simulation starts from (it adds
        the load the simulated robot actually carries, ``simulation.payload_kg``)."""
        return self.unloaded_robot if self.unloaded_robot is not None else self.robot

    @property
    def is_cycle(self) -> bool:
        """True when plans must return to their first configuration and velocity: the
        sequence closes (its last waypoint is its first) and ``task.periodic`` is true."""
        return (
            self.spec.task.periodic
            and len(self.sequence) > 2
            and (self.sequence[0] == self.sequence[-1])
        )

    def segment_scenario(self, i: int) -> Scenario:
        """The one-segment scenario of segment ``i`` (:meth:`segments_scenario`)."""
        return self.segments_scenario(i, i + 1)

    def segments_scenario(self, start: int, stop: int) -> Scenario:
        """The scenario of segments ``start`` to ``stop - 1`` (sequence ``[a, ..., b]`` of their
        waypoints; everything else, waypoints, robot, POIs, limits, planner settings, the same;
        ``hash`` "": not a file). A proper part of the sequence is never periodic, even when it
        closes (a detour ``a -> b -> a``): a cycle's restriction to it need not return to its
        first posture, so the part stays a relaxation of the cycle.

        Raises:
            IndexError: not ``0 <= start < stop <= len(segments)``.
        """
        if not 0 <= start < stop <= len(self.segments):
            raise IndexError(f"segments {start}..{stop - 1} of {len(self.segments)}")
        seq = [a for a, _ in self.segments[start:stop]] + [self.segments[stop - 1][1]]
        whole = (start, stop) == (0, len(self.segments))
        task = self.spec.task.model_copy(
            update={"sequence": seq, "periodic": self.spec.task.periodic and whole}
        )
        spec = self.spec.model_copy(update={"task": task})
        return replace(
            self,
            name=f"{self.name}[{'->'.join(seq)}]",
            hash="",
            spec=spec,
            sequence=seq,
            segments=list(self.segments[start:stop]),
        )

    def with_planner(self, **overrides: Any) -> Scenario:
        """A copy whose ``spec.planner`` has ``overrides`` (None values are ignored), validated
        like the file: a bad value raises :class:`ScenarioError` naming ``planner.<field>``.
        ``hash`` stays the file's; Plans record the planner options they were made with."""
        given = {k: v for k, v in overrides.items() if v is not None}
        if not given:
            return self
        try:
            planner = PlannerSpec.model_validate({**self.spec.planner.model_dump(), **given})
        except ValidationError as exc:
            source = f"{self.path or '<dict>'} (command-line override)"
            raise ScenarioError(schema_problems(exc, source, prefix="planner")) from None
        return replace(self, spec=self.spec.model_copy(update={"planner": planner}))

    def plan_relevant_spec(self) -> dict[str, Any]:
        """The parts of the file a Plan depends on (robot, curves, POIs, task, trocar), as
        JSON: stored in every Plan, compared by :meth:`differences_from`. The robot fields a
        catalogue robot leaves unset are left out (its record is what it was before robots
        could be described in the file); a robot built from a URDF adds ``urdf_sha256``, the
        sha256 of the URDF's bytes."""
        out = self.spec.model_dump(mode="json", include=set(PLAN_RELEVANT))
        robot = out["robot"]
        for key in (*DESCRIBED_ROBOT_FIELDS, "name"):
            if robot.get(key) is None:
                robot.pop(key, None)
        if self.robot.source_sha256:
            robot["urdf_sha256"] = self.robot.source_sha256
        if not out["task"].get("payload_kg"):  # likewise, before task.payload_kg existed
            out["task"].pop("payload_kg", None)
        out["task"].pop("arrival_rotation_tolerance", None)  # the checker's, not the plan's
        return out

    def differences_from(self, stored: dict[str, Any]) -> list[str]:
        """Where :meth:`plan_relevant_spec` differs from ``stored`` (a Plan's record), one
        line per dotted field path (``task.waypoints.2.position: plan [..], scenario [..]``);
        empty when they agree."""
        out: list[str] = []
        _diff(stored, self.plan_relevant_spec(), "", out)
        return out

    def mismatch(self, meta: dict[str, Any]) -> list[str]:
        """Why an artifact with metadata ``meta`` was not made for this scenario (empty: it
        was): the recorded ``scenario_spec`` compared field by field, else the recorded
        scenario file sha256, else the artifact records no scenario."""
        stored = meta.get("scenario_spec")
        if isinstance(stored, dict):
            return self.differences_from(stored)
        digest = meta.get("scenario_sha256") or meta.get("scenario_hash")
        if digest:
            if digest == self.hash:
                return []
            return [
                f"made for a scenario file with sha256 {str(digest)[:12]}..., this one is "
                f"{self.hash[:12]}... (the artifact records no fields to compare)"
            ]
        return ["the artifact records no scenario (no scenario_spec, no scenario_sha256)"]

    def segment_names(self) -> list[str]:
        """Names of the segments, ``["1->2", "2->1", ...]``."""
        return [f"{a}->{b}" for a, b in self.segments]

    def segment_direction(self, i: int) -> np.ndarray:
        """Unit vector [(3,)] (world) from the start to the end waypoint of segment ``i``.

        Raises:
            IndexError: ``i`` is not a segment index.
        """
        a, b = self.segments[i]
        d = self.waypoints[b].translation - self.waypoints[a].translation
        return d / np.linalg.norm(d)

    def segment_length(self, i: int) -> float:
        """Straight-line distance [m] between the waypoints of segment ``i``."""
        a, b = self.segments[i]
        return float(np.linalg.norm(self.waypoints[b].translation - self.waypoints[a].translation))

    def waypoint_configuration(self, name: str, q_seed: np.ndarray | None = None) -> np.ndarray:
        """Joint configuration [(n,)] that puts the task frame at a waypoint.

        Inverse kinematics (:func:`safemotion.ik.solve_ik`) from ``q_seed`` (default
        ``q_home``) with a posture pull toward ``q_home``; deterministic (the result for the
        default seed is cached).

        Raises:
            ScenarioError: Unknown waypoint name (lists the valid ones).
            IKError: IK did not converge: the message names the waypoint, its position and
                the frame (invalid input: the command line exits 2).
        """
        if name not in self.waypoints:
            raise ScenarioError(
                [
                    problem_line(
                        str(self.path or "<dict>"),
                        "task.waypoints",
                        f"unknown waypoint {name!r}",
                        f"one of {', '.join(self.waypoints)}",
                    )
                ]
            )
        if q_seed is None and name in self._ik_cache:
            return self._ik_cache[name].copy()
        seed = self.q_home if q_seed is None else np.asarray(q_seed, dtype=float)
        target = self.waypoints[name]
        try:
            q = solve_ik(
                self.robot,
                target,
                seed,
                frame=self.task_frame,
                q_posture=self.q_home,
                posture_gain=IK_POSTURE_GAIN,
            )
        except IKError as exc:
            p = np.round(target.translation, 4).tolist()
            raise IKError(
                f"waypoint {name!r} (task.waypoints.{name}, position {p} m) is out of reach of "
                f"robot {self.robot.name}: {exc} from "
                f"{'robot.q_home' if q_seed is None else 'the given seed'}"
            ) from None
        if q_seed is None:
            self._ik_cache[name] = q.copy()
        return q

    def rng(self) -> np.random.Generator:
        """A fresh random generator seeded from ``seed`` (same file, same numbers)."""
        return np.random.default_rng(self.seed)
