"""The semantic pass: the checks that need the robot, and the references between blocks
(frames, per-joint lists, curves, faces, waypoints, the trocar, the cycle)."""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pinocchio as pin

from safemotion.exceptions import CurveError, ModelError, UrdfError
from safemotion.model import RobotModel
from safemotion.path import TimeLaw
from safemotion.robots import DEFAULT_PARAMS, load_robot, robot_names
from safemotion.robots.urdf import (
    TcpMount,
    Tool,
    UrdfOptions,
    build_example_robot_data,
    build_urdf_robot,
)
from safemotion.safety import POI, Face, SafetyCurve, curve_from_spec
from safemotion.scenario.errors import problem_line
from safemotion.scenario.result import Trocar
from safemotion.scenario.schema import (
    CURVE_MASS_RANGE,
    DESCRIBED_ROBOT_FIELDS,
    MAX_CYCLE_S,
    MIN_SEGMENT_LENGTH,
    MIN_SPEED,
    PARAM_RANGES,
    ScenarioSpec,
)


def _frame_hint(robot: RobotModel, name: str) -> str:
    frames = robot.frame_names
    picks = difflib.get_close_matches(name, frames, n=3, cutoff=0.5)
    picks += [robot.tcp_frame, *robot.extra_frames, *frames]
    shown = list(dict.fromkeys(f for f in picks if f in frames))[:6]
    if len(shown) < len(frames):
        shown.append("...")
    return f"a frame of robot {robot.name}, e.g. {', '.join(shown)} ({len(frames)} frames in all)"


class Semantics:
    """Pass 2: checks that need the robot or cross-references between blocks."""

    def __init__(self, spec: ScenarioSpec, source: str, base_dir: Path) -> None:
        self.spec = spec
        self.source = source
        self.base_dir = base_dir
        self.problems: list[str] = []
        self.robot: RobotModel | None = None
        self.curves: dict[str, SafetyCurve] = {}
        self.pois: list[POI] = []
        self.waypoints: dict[str, pin.SE3] = {}
        self.trocar: Trocar | None = None

    def add(self, path: str, what: str, expected: str) -> None:
        self.problems.append(problem_line(self.source, path, what, expected))

    def run(self) -> None:
        self.build_robot()
        self.check_curves()
        self.check_pois()
        self.check_task()
        self.check_trocar()
        self.check_simulation()

    # ------------------------------------------------------------------------ robot
    def build_robot(self) -> None:
        rs = self.spec.robot
        robot = self.catalogue_robot() if rs.name is not None else self.described_robot()
        if robot is None:
            return
        # Kept even if the overrides below are wrong, so that frames can still be checked;
        # any problem makes the whole load fail, so a half-applied robot never escapes.
        self.robot = robot
        n = robot.n
        robot_label = rs.name or robot.name
        if rs.q_home is not None:
            q = np.asarray(rs.q_home, dtype=float)
            if q.shape != (n,):
                self.add(
                    "robot.q_home",
                    f"got {len(q)} values",
                    f"{n} joint positions (robot {robot_label} has n = {n} joints)",
                )
            else:
                lo, hi = robot.limits.q_min, robot.limits.q_max
                outside = np.flatnonzero((q < lo) | (q > hi))
                for i in outside:
                    self.add(
                        f"robot.q_home[{i}]",
                        f"{q[i]:g} is outside the limits of joint {robot.joint_names[i]}",
                        f"a value in [{lo[i]:g}, {hi[i]:g}]",
                    )
                if outside.size == 0:
                    robot.q_home = q.copy()
        overrides = self.limit_overrides(robot)
        if overrides:
            try:
                robot.limits = robot.limits.replace(**overrides)
            except ModelError as exc:  # pragma: no cover - values are checked above
                self.add("robot.limits", str(exc), "valid joint limits")

    def described_robot(self) -> RobotModel | None:
        """The robot of ``robot.urdf`` or ``robot.example_robot_data``, or None (problems
        added: the URDF's, at the field they concern)."""
        rs = self.spec.robot
        if rs.params:
            self.add(
                "robot.params",
                "build parameters given for a URDF robot",
                "robot.tool and robot.shaft (robot.params is for catalogue robots)",
            )
            return None
        if rs.shaft and not self.numbers_in_range("robot.shaft", rs.shaft):
            return None
        tcp = None
        if rs.tcp is not None:
            tcp = TcpMount(
                frame=rs.tcp.frame,
                link=rs.tcp.link,
                offset=tuple(rs.tcp.offset or (0.0, 0.0, 0.0)),  # type: ignore[arg-type]
                rpy=tuple(rs.tcp.rpy or (0.0, 0.0, 0.0)),  # type: ignore[arg-type]
                name=rs.tcp.name,
            )
        tool = None
        if rs.tool is not None:
            t = rs.tool
            com = None if t.com is None else tuple(t.com)
            tool = Tool(t.mass, t.length, com, t.radius, t.frame)  # type: ignore[arg-type]
        lim = rs.limits
        options = UrdfOptions(
            package_dirs=tuple(self.base_dir / d for d in rs.package_dirs or ()),
            tcp=tcp,
            tool=tool,
            shaft=rs.shaft,
            lock_joints=dict(rs.lock_joints or {}),
            v_max=lim.v_max,
            a_max=lim.a_max,
            tau_max=lim.tau_max,
        )
        try:
            if rs.urdf is not None:
                return build_urdf_robot(self.base_dir / rs.urdf, options)
            assert rs.example_robot_data is not None
            return build_example_robot_data(rs.example_robot_data, options)
        except UrdfError as exc:
            self.problems.append(f"{self.source}: robot.{exc.field}: {exc}")
        except (ModelError, ValueError, ArithmeticError) as exc:
            where = "robot.urdf" if rs.urdf is not None else "robot.example_robot_data"
            self.problems.append(f"{self.source}: {where}: {exc}")
        return None

    def catalogue_robot(self) -> RobotModel | None:
        """The catalogue robot ``robot.name`` with ``robot.params``, or None (problems added)."""
        rs = self.spec.robot
        assert rs.name is not None
        given = [k for k in DESCRIBED_ROBOT_FIELDS if getattr(rs, k) is not None]
        for k in given:
            self.add(
                f"robot.{k}",
                f"given for the catalogue robot {rs.name}",
                "robot.urdf or robot.example_robot_data in place of robot.name (a catalogue "
                "robot takes robot.params)",
            )
        if given:
            return None
        names = robot_names()
        if rs.name not in names:
            self.add("robot.name", f"unknown robot {rs.name!r}", f"one of {', '.join(names)}")
            return None
        valid = DEFAULT_PARAMS.get(rs.name)
        if valid is not None:
            bad = [k for k in rs.params if k not in valid]
            for k in bad:
                expected = (
                    f"one of {', '.join(sorted(valid))}"
                    if valid
                    else f"no params: robot {rs.name} takes none"
                )
                self.add(
                    f"robot.params.{k}", f"unknown parameter {k!r} of robot {rs.name}", expected
                )
            if bad:
                return None
        if not self.numbers_in_range("robot.params", rs.params):
            return None
        try:
            return load_robot(rs.name, **rs.params)
        except (ModelError, ValueError, ArithmeticError) as exc:
            self.add("robot.params", str(exc), f"parameters that build robot {rs.name}")
            return None

    def numbers_in_range(self, path: str, values: Mapping[str, float]) -> bool:
        """Every value of ``robot.params`` (or ``robot.shaft``) within the range of its name
        ending (PARAM_RANGES)."""
        ok = True
        for key, value in values.items():
            bounds = next((b for end, b in PARAM_RANGES.items() if key.endswith(end)), None)
            if bounds is not None and not bounds[0] <= value <= bounds[1]:
                self.add(
                    f"{path}.{key}",
                    f"got {value:g}",
                    f"a value in [{bounds[0]:g}, {bounds[1]:g}] (SI units)",
                )
                ok = False
        return ok

    def limit_overrides(self, robot: RobotModel) -> dict[str, np.ndarray] | None:
        lim = self.spec.robot.limits
        out: dict[str, np.ndarray] = {}
        ok = True
        for key in ("v_max", "a_max", "tau_max"):
            values = getattr(lim, key)
            scale_key = key.split("_")[0] + "_scale"
            scale = getattr(lim, scale_key)
            if values is not None and scale is not None:
                self.add(
                    f"robot.limits.{scale_key}",
                    f"both {key} and {scale_key} given",
                    f"either a list {key} or a factor {scale_key}, not both",
                )
                ok = False
            elif values is not None:
                if len(values) != robot.n:
                    self.add(
                        f"robot.limits.{key}",
                        f"got {len(values)} values",
                        f"{robot.n} positive numbers (robot {robot.name} has n = {robot.n} joints)",
                    )
                    ok = False
                else:
                    out[key] = np.asarray(values, dtype=float)
            elif scale is not None:
                out[key] = scale * np.asarray(getattr(robot.limits, key), dtype=float)
        return out if ok else None

    def has_frame(self, path: str, frame: str) -> bool:
        if self.robot is None:
            return False
        if frame in self.robot.frame_names:
            return True
        self.add(path, f"unknown frame {frame!r}", _frame_hint(self.robot, frame))
        return False

    # ----------------------------------------------------------------------- curves
    def check_curves(self) -> None:
        for name, cspec in self.spec.curves.items():
            try:
                curve = curve_from_spec(cspec)
            except CurveError as exc:
                self.add(
                    f"curves.{name}", str(exc), "a valid spec of safemotion.safety.curve_from_spec"
                )
                continue
            if self.curve_feasible(name, curve):
                self.curves[name] = curve

    def curve_feasible(self, name: str, curve: SafetyCurve) -> bool:
        """The curve gives at least MIN_SPEED over CURVE_MASS_RANGE (a safe speed <= 0 at a
        reflected mass the robot may have leaves no safe motion: no planner or controller
        can move there)."""
        lo, hi = CURVE_MASS_RANGE
        masses = np.geomspace(lo, hi, 61)
        with np.errstate(all="ignore"):
            speeds = np.array([float(curve(float(m))) for m in masses])
        bad = ~np.isfinite(speeds) | (speeds < MIN_SPEED)
        if not bad.any():
            return True
        k = int(np.flatnonzero(bad)[0])
        self.add(
            f"curves.{name}",
            f"safe speed {speeds[k]:.3g} m/s at a reflected mass of {masses[k]:.3g} kg",
            f"a curve of at least {MIN_SPEED:g} m/s for every reflected mass in "
            f"[{lo:g}, {hi:g}] kg (check scale and offset)",
        )
        return False

    # ------------------------------------------------------------------------- pois
    def check_pois(self) -> None:
        seen: set[str] = set()
        for i, ps in enumerate(self.spec.pois):
            if ps.name in seen:
                self.add(f"pois[{i}].name", f"duplicate POI name {ps.name!r}", "unique names")
            seen.add(ps.name)
            self.has_frame(f"pois[{i}].frame", ps.frame)
            faces: list[Face] = []
            for j, fs in enumerate(ps.faces):
                path = f"pois[{i}].faces[{j}].curve"
                if fs.curve in self.curves:
                    faces.append(
                        Face(fs.axis, self.curves[fs.curve], name=fs.name, cone_deg=fs.cone_deg)
                    )
                elif fs.curve not in self.spec.curves:
                    valid = ", ".join(self.spec.curves)
                    self.add(path, f"unknown curve {fs.curve!r}", f"a name from curves: {valid}")
            if len(faces) == len(ps.faces):
                self.pois.append(POI(ps.name, ps.frame, faces))

    # ------------------------------------------------------------------------- task
    def check_task(self) -> None:
        ts = self.spec.task
        if ts.frame is not None:
            self.has_frame("task.frame", ts.frame)
        self.waypoints = {name: wp.se3() for name, wp in ts.waypoints.items()}
        valid = ", ".join(self.waypoints)
        seq = ts.sequence
        for i, name in enumerate(seq):
            if name not in self.waypoints:
                self.add(
                    f"task.sequence[{i}]",
                    f"unknown waypoint {name!r}",
                    f"a name from task.waypoints: {valid}",
                )
            elif i > 0 and seq[i - 1] == name:
                self.add(
                    f"task.sequence[{i}]",
                    f"waypoint {name!r} repeats the previous one",
                    "a different waypoint than the previous entry",
                )
            elif i > 0 and seq[i - 1] in self.waypoints:
                a, b = self.waypoints[seq[i - 1]], self.waypoints[name]
                dist = float(np.linalg.norm(b.translation - a.translation))
                if dist < MIN_SEGMENT_LENGTH:
                    self.add(
                        f"task.sequence[{i}]",
                        f"waypoints {seq[i - 1]!r} and {name!r} are at the same position",
                        f"consecutive waypoints at least {MIN_SEGMENT_LENGTH:g} m apart",
                    )
        if ts.dwell > 0 and not ts.rest_at_waypoints:
            self.add(
                "task.dwell",
                f"a pause of {ts.dwell:g} s while rest_at_waypoints is false",
                "dwell 0, or rest_at_waypoints: true",
            )
        if all(name in self.waypoints for name in seq):
            self.check_cycle()

    def check_cycle(self) -> None:
        """The nominal cycle (nominal time law over every segment, plus the dwells) is at
        most MAX_CYCLE_S."""
        ts = self.spec.task
        seq = ts.sequence
        moving = sum(
            TimeLaw(
                float(
                    np.linalg.norm(self.waypoints[b].translation - self.waypoints[a].translation)
                ),
                float(ts.nominal_speed),
                float(ts.nominal_acceleration),
            ).duration
            for a, b in zip(seq[:-1], seq[1:], strict=True)
        )
        cycle = moving + float(ts.dwell) * (len(seq) - 2)
        if cycle > MAX_CYCLE_S:
            self.add(
                "task.nominal_speed",
                f"the nominal cycle lasts {cycle:.4g} s ({moving:.4g} s moving at "
                f"nominal_speed {ts.nominal_speed:g} m/s, nominal_acceleration "
                f"{ts.nominal_acceleration:g} m/s^2, plus dwells)",
                f"a nominal cycle of at most {MAX_CYCLE_S:g} s",
            )

    # ----------------------------------------------------------------------- trocar
    def check_trocar(self) -> None:
        tr = self.spec.trocar
        if tr is None:
            return
        self.has_frame("trocar.shaft_frame", tr.shaft_frame)
        axis = np.asarray(tr.shaft_axis, dtype=float)
        self.trocar = Trocar(
            position=np.asarray(tr.position, dtype=float),
            shaft_frame=tr.shaft_frame,
            shaft_axis=axis / np.linalg.norm(axis),
            lateral_stiffness=float(tr.lateral_stiffness),
            depth_min=float(tr.insertion_depth.min),
            depth_max=float(tr.insertion_depth.max),
        )

    # ------------------------------------------------------------------- simulation
    def check_simulation(self) -> None:
        sim, rate = self.spec.simulation, self.spec.controller.rate_hz
        # the controllers run once per simulation step (zero-order hold in between would
        # be a second clock to document and test): the two numbers must agree
        if abs(rate * sim.dt - 1.0) > 1e-9:
            self.add(
                "controller.rate_hz",
                f"{rate:g} Hz with simulation.dt = {sim.dt:g} s (the controllers run once per "
                "simulation step)",
                f"rate_hz = 1 / simulation.dt = {1.0 / sim.dt:g} Hz",
            )
        pulse = sim.force_pulse
        if pulse is not None and pulse.frame is not None:
            self.has_frame("simulation.force_pulse.frame", pulse.frame)
