"""MuJoCo simulation of a catalogue robot under torque control, and the closed loop that
records a :class:`~safemotion.artifacts.Log`.

The simulated robot is generated from the same description as the controller's model
(:mod:`safemotion.mjcf`); every difference between them is an explicit, opt-in mismatch:

* ``friction``: joint Coulomb friction (MuJoCo ``frictionloss``) of 1 % of the joint's torque
  limit and viscous friction of 0.5 % of the torque limit per rad/s; the controller's model
  has none. (Paper 1: link-side friction makes the gradient scheme stall near extrema.)
* ``armature``: the robot's rotor inertia in the simulation only.
* ``hard_stops`` (on by default): the joints stop at their position limits (MuJoCo's
  joint-limit constraint, as a real arm's hard stops); a run that reaches one records a
  ``hard stop`` event (joint, side, time) each time a joint arrives at it.
* ``payload_kg``: a point mass at the task frame that the controller does not know.
* ``force_pulse``: an external force [N, world] on a frame (default: the task frame) for a
  time window.
* ``joint_noise_std``: Gaussian noise on measured joint positions [rad or m] (velocities are
  read noise-free: the simulated encoder is differentiated and filtered by the drive).

Joint order is by name (``RobotModel.joint_names``) on both sides.
"""

from __future__ import annotations

import contextlib
import gc
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import mujoco
import numpy as np

from safemotion.artifacts import Log, Segment, standard_meta
from safemotion.mj import dof_indices
from safemotion.model import RobotModel, payload_inertia
from safemotion.reflected_mass import ReflectedMass
from safemotion.safety import POI
from safemotion.scenario import Scenario

COULOMB_FRACTION = 0.01  # of tau_max [N m]
VISCOUS_FRACTION = 0.005  # of tau_max, per rad/s [N m s/rad]


@dataclass(frozen=True)
class ForcePulse:
    """External force ``force`` [N, world] during [t, t + duration) [s] at the origin of
    ``frame`` (None: the simulator's task frame)."""

    t: float
    duration: float
    force: np.ndarray
    frame: str | None = None


@dataclass
class SimOptions:
    """Simulation settings (see the module docstring for what each mismatch means)."""

    dt: float = 1e-3
    friction: bool = False
    armature: bool = False
    hard_stops: bool = True
    payload_kg: float = 0.0
    force_pulse: ForcePulse | None = None
    joint_noise_std: float = 0.0
    seed: int = 0
    extra_worldbody: str = ""

    @classmethod
    def from_scenario(cls, scenario: Scenario, **overrides: Any) -> SimOptions:
        """Options from ``scenario.spec.simulation`` (fields it lacks keep their defaults)."""
        spec = scenario.spec.simulation
        values: dict[str, Any] = {
            "seed": int(scenario.seed),
            "dt": spec.dt,
            "friction": spec.friction,
            "armature": spec.armature,
            "hard_stops": spec.hard_stops,
            "payload_kg": spec.payload_kg,
            "joint_noise_std": spec.joint_noise_std,
        }
        pulse = spec.force_pulse
        if pulse is not None:
            values["force_pulse"] = ForcePulse(
                float(pulse.t), float(pulse.duration), np.asarray(pulse.force, float), pulse.frame
            )
        values.update(overrides)
        return cls(**values)


class Simulator:
    """A torque-controlled MuJoCo robot stepped at ``options.dt``.

    Args:
        robot: the robot (its model is the controller's model).
        task_frame: frame that carries the payload and receives the force pulse.
        options: simulation settings.
    """

    def __init__(self, robot: RobotModel, task_frame: str, options: SimOptions | None = None):
        self.robot = robot
        self.task_frame = task_frame
        self.options = options or SimOptions()
        o = self.options
        tau_max = robot.limits.tau_max
        xml = robot.mjcf(
            timestep=o.dt,
            armature=o.armature,
            damping=VISCOUS_FRACTION * tau_max if o.friction else None,
            frictionloss=COULOMB_FRACTION * tau_max if o.friction else None,
            extra_worldbody=o.extra_worldbody,
            joint_limits=o.hard_stops,
        )
        if o.payload_kg > 0:
            xml = _add_payload(xml, robot, task_frame, o.payload_kg)
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.qadr, self.dadr = dof_indices(self.model, robot.joint_names)
        self.actuators = np.array([self.model.actuator(j).id for j in robot.joint_names])
        self.site = self.model.site(task_frame).id
        self.body = int(self.model.site_bodyid[self.site])
        # where the force pulse acts (a robot frame is a MuJoCo site of the same name)
        pulse = o.force_pulse
        self.pulse_site = (
            self.site if pulse is None or pulse.frame is None else (self.model.site(pulse.frame).id)
        )
        self.pulse_body = int(self.model.site_bodyid[self.pulse_site])
        self.rng = np.random.default_rng(o.seed)
        self.force_fields: list[ForceField] = []

    def __repr__(self) -> str:
        return f"Simulator({self.robot.name!r}, dt={self.options.dt}, options={self.options})"

    @property
    def t(self) -> float:
        return float(self.data.time)

    def reset(self, q0: np.ndarray, qd0: np.ndarray | None = None) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.qadr] = q0
        self.data.qvel[self.dadr] = 0.0 if qd0 is None else qd0
        mujoco.mj_forward(self.model, self.data)

    def true_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.qpos[self.qadr].copy(), self.data.qvel[self.dadr].copy()

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured (q, qd) (n,) each, with the configured position noise."""
        q, qd = self.true_state()
        if self.options.joint_noise_std > 0:
            q = q + self.rng.normal(0.0, self.options.joint_noise_std, q.shape)
        return q, qd

    def external_force(self, t: float) -> np.ndarray:
        p = self.options.force_pulse
        if p is not None and p.t <= t < p.t + p.duration:
            return p.force
        return np.zeros(3)

    def step(self, tau: np.ndarray) -> None:
        """Apply joint torques (n,) for one step (clipped by the actuators' torque limits)."""
        d = self.data
        d.ctrl[self.actuators] = tau
        d.qfrc_applied[:] = 0.0
        force = self.external_force(self.t)
        if np.any(force):
            mujoco.mj_applyFT(
                self.model,
                d,
                force,
                np.zeros(3),
                d.site_xpos[self.pulse_site].copy(),
                self.pulse_body,
                d.qfrc_applied,
            )
        for field_ in self.force_fields:
            for body, point, f in field_(self):
                mujoco.mj_applyFT(
                    self.model,
                    d,
                    np.asarray(f, float),
                    np.zeros(3),
                    np.asarray(point, float),
                    body,
                    d.qfrc_applied,
                )
        mujoco.mj_step(self.model, d)


ForceField = Callable[["Simulator"], list[tuple[int, np.ndarray, np.ndarray]]]
"""An environment force model (body wall, tissue, ...): called every step before
``mj_step``, returns (MuJoCo body id, world point [m], world force [N]) triples."""


def _add_payload(xml: str, robot: RobotModel, frame: str, mass: float) -> str:
    """Insert a point-like payload body (a 2 cm sphere's inertia) at ``frame``."""
    f = robot.model.frames[robot.frame_id(frame)]
    parent = str(robot.model.names[f.parentJoint])
    p = np.asarray(f.placement.translation)
    inertia = payload_inertia(mass)
    body = (
        f'<body name="payload" pos="{p[0]:.17g} {p[1]:.17g} {p[2]:.17g}">'
        f'<inertial pos="0 0 0" mass="{mass:.17g}" diaginertia="{inertia} {inertia} '
        f'{inertia}"/></body>'
    )
    marker = f'<body name="{parent}" '
    start = xml.index(marker)
    end = xml.index(">", start) + 1
    return xml[:end] + body + xml[end:]


@dataclass(slots=True)  # made at every control step: no instance dictionary
class StepOutput:
    """What a controller returns every step.

    Attributes:
        tau: joint torques (n,) [N m or N] to apply.
        done: the task is finished (the loop stops after ``settle`` more steps).
        qp_status: solver status code of this step (0 = solved) or None.
        poi: per POI name, what the controller believed: ``v`` (3,), ``m_u``, ``v_safe``.
        values: further scalars to log (e.g. the path parameter).
    """

    tau: np.ndarray
    done: bool = False
    qp_status: int | None = None
    poi: dict[str, dict[str, Any]] = field(default_factory=dict)
    values: dict[str, float] = field(default_factory=dict)


class Controller(Protocol):
    """A torque controller driven by :func:`run_closed_loop`."""

    name: str
    segments: list[Segment]
    events: list[dict[str, Any]]
    qp_status_names: dict[int, str]

    def reset(self, t: float, q: np.ndarray, qd: np.ndarray) -> None: ...

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> StepOutput: ...


def run_closed_loop(
    robot: RobotModel,
    sim: Simulator,
    controller: Controller,
    q0: np.ndarray,
    t_max: float,
    pois: list[POI],
    with_armature: bool = False,
    settle: float = 0.0,
    meta: dict[str, Any] | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> Log:
    """Simulate ``controller`` on ``sim`` from rest at q0 until it is done (+ ``settle`` s) or
    ``t_max`` [s]; return the Log (1 sample per control step, taken before the step).

    POI velocity, reflected mass and safe speed are logged as the controller reports them, or
    computed from the measured state where it reports none (the checker recomputes them
    independently in any case).
    """
    with _gc_paused():
        return _loop(robot, sim, controller, q0, t_max, pois, with_armature, settle, meta, progress)


def stderr_progress(label: str) -> Callable[[float, float], None]:
    """A ``progress`` callback of :func:`run_closed_loop`: one stderr line, rewritten in
    place, ``<label>: simulated <t> / <t_max> s``."""

    def report(t: float, t_max: float) -> None:
        text = f"\r{label}: simulated {t:6.2f} / {t_max:.2f} s"
        print(text, end="", file=sys.stderr, flush=True)

    return report


@contextlib.contextmanager
def _gc_paused() -> Iterator[None]:
    """The garbage collector's passes over the growing log lists cost milliseconds every few
    dozen steps: a real-time loop runs with it off (restored on exit)."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _loop(
    robot: RobotModel,
    sim: Simulator,
    controller: Controller,
    q0: np.ndarray,
    t_max: float,
    pois: list[POI],
    with_armature: bool,
    settle: float,
    meta: dict[str, Any] | None,
    progress: Callable[[float, float], None] | None,
) -> Log:
    sim.reset(q0)
    q, qd = sim.measure()
    controller.reset(0.0, q, qd)
    rm = ReflectedMass(robot, with_armature)
    n_max = int(np.ceil(t_max / sim.options.dt)) + 1
    T, Q, QD, TAU, STEP_US, STATUS = [], [], [], [], [], []
    poi_log: dict[str, dict[str, list[Any]]] = {
        p.name: {"v": [], "m_u": [], "v_safe": []} for p in pois
    }
    values: dict[str, list[float]] = {}
    done_at: float | None = None
    at_stop = np.zeros(robot.n, dtype=np.int8)  # -1 lower, +1 upper, 0 free
    for k in range(n_max):
        t = sim.t
        q, qd = sim.measure()
        t0 = time.perf_counter_ns()
        out = controller.step(t, q, qd)
        STEP_US.append((time.perf_counter_ns() - t0) / 1e3)
        qt, qdt = sim.true_state()
        if sim.options.hard_stops:
            _record_hard_stops(robot, qt, t, at_stop, controller.events)
        T.append(t)
        Q.append(qt)
        QD.append(qdt)
        TAU.append(np.asarray(out.tau, float).copy())
        STATUS.append(-1 if out.qp_status is None else int(out.qp_status))
        for p in pois:
            info = out.poi.get(p.name)
            if info is None:
                info = _poi_state(robot, rm, p, qt, qdt)
            for key in ("v", "m_u", "v_safe"):
                poi_log[p.name][key].append(info[key])
        for key, val in out.values.items():
            values.setdefault(key, [np.nan] * k).append(float(val))
        for key in values:
            if len(values[key]) < k + 1:
                values[key].append(np.nan)
        if out.done and done_at is None:
            done_at = t
        if done_at is not None and t >= done_at + settle:
            break
        sim.step(out.tau)
        if progress is not None and k % 500 == 0:
            progress(t, t_max)
    else:
        controller.events.append(
            {"time": sim.t, "kind": "timeout", "message": f"task not finished within {t_max:.2f} s"}
        )
    poi_arrays = {
        name: {key: np.asarray(vals, float) for key, vals in d.items()}
        for name, d in poi_log.items()
    }
    statuses = np.asarray(STATUS, dtype=np.int64)
    return Log(
        t=np.asarray(T),
        q=np.asarray(Q),
        qd=np.asarray(QD),
        tau=np.asarray(TAU),
        joint_names=robot.joint_names,
        segments=list(controller.segments),
        meta={
            **standard_meta(controller=controller.name),
            **(meta or {}),
            "sim_options": _options_meta(sim.options, sim.task_frame),
            "finished": done_at is not None,
        },
        poi=poi_arrays,
        controller_step_us=np.asarray(STEP_US),
        qp_status=statuses if np.any(statuses >= 0) else None,
        qp_status_names=dict(controller.qp_status_names),
        events=list(controller.events),
        series={key: np.asarray(vals, float) for key, vals in values.items()},
    )


def _record_hard_stops(
    robot: RobotModel, q: np.ndarray, t: float, at_stop: np.ndarray, events: list[dict[str, Any]]
) -> None:
    """Append a ``hard stop`` event for every joint that arrives at a position limit now
    (``at_stop``: each joint's side last step, updated in place)."""
    lim = robot.limits
    side = np.where(q >= lim.q_max, 1, np.where(q <= lim.q_min, -1, 0)).astype(np.int8)
    for j in np.flatnonzero((side != 0) & (side != at_stop)):
        which = "upper" if side[j] > 0 else "lower"
        events.append(
            {
                "time": float(t),
                "kind": "hard stop",
                "message": f"{robot.joint_names[j]} at its {which} position limit",
            }
        )
    at_stop[:] = side


def _poi_state(
    robot: RobotModel, rm: ReflectedMass, poi: POI, q: np.ndarray, qd: np.ndarray
) -> dict[str, Any]:
    J = robot.frame_jacobian(q, poi.frame)
    v = J[:3] @ qd
    speed = float(np.linalg.norm(v))
    if speed < 1e-6:
        return {"v": v, "m_u": np.nan, "v_safe": np.inf}
    m_u = rm.mass(q, poi.frame, v / speed)
    _, R = robot.frame_pose(q, poi.frame)
    return {"v": v, "m_u": m_u, "v_safe": poi.safe_speed(m_u, R, v)}


def _options_meta(o: SimOptions, task_frame: str) -> dict[str, Any]:
    pulse = None
    if o.force_pulse is not None:
        pulse = {
            "t": o.force_pulse.t,
            "duration": o.force_pulse.duration,
            "force": np.asarray(o.force_pulse.force).tolist(),
        }
    return {
        "dt": o.dt,
        "friction": o.friction,
        "armature": o.armature,
        "hard_stops": o.hard_stops,
        "payload_kg": o.payload_kg,
        "payload_frame": task_frame,
        "force_pulse": pulse,
        "joint_noise_std": o.joint_noise_std,
        "seed": o.seed,
    }
