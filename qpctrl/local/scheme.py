"""The local scheme of paper 1 as torque controllers for :func:`qpctrl.sim.run_closed_loop`.

Three controllers on the same Cartesian impedance controller and reference:

* ``nominal``: τ = τ_prim + Nᵀ(−D_ns q̇) (impedance + gravity compensation + null-space
  damping), reference at full rate;
* ``smu``: the same, with the Safe Motion Unit scaling the reference's rate
  (:mod:`qpctrl.local.smu`);
* ``smu+massmin``: SMU and null-space reflected-mass minimisation
  (:mod:`qpctrl.local.massmin`, variant ``potential`` (eq. 9-11, default) or ``gradient``
  (eq. 7-8)); the null-space damping is then the scheme's own damping term.

The SMU and the minimisation are independent switches (:class:`LocalController` takes
``smu`` and ``massmin`` separately); the three names are the paper's three experiments.

Decisions: the mass of the first POI of the scenario is minimised (the paper's single POI);
commanded torques are clipped to the robot's torque limits (a saturated step is counted in
the ``tau_saturated`` series); the direction u of the minimisation is the POI's measured
direction of motion above :data:`U_SPEED`, else the direction of the current (or next) line.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from qpctrl.local.impedance import CartesianImpedance, ImpedanceGains
from qpctrl.local.massmin import MassMinimizer, SearchConfig
from qpctrl.local.reference import CartesianReference
from qpctrl.sim.simulator import SimOptions, Simulator, StepOutput, run_closed_loop
from safemotion.artifacts import Log, Segment, standard_meta
from safemotion.exceptions import SafemotionError, unknown_choice
from safemotion.model import LWA, RobotModel
from safemotion.reflected_mass import ReflectedMass
from safemotion.scenario import Scenario

CONTROLLERS = ("nominal", "smu", "smu+massmin")
VARIANTS = ("potential", "gradient")
#: Above this POI speed [m/s] u is the measured direction of motion.
U_SPEED = 0.05


@dataclass
class LocalOptions:
    """Settings of the local scheme (defaults used for the shipped scenarios).

    Attributes:
        smu: SMU on; massmin: null-space minimisation on; variant: ``potential``/``gradient``.
        smu_margin: fraction of the safe speed the SMU commands at most [-].
        gains: impedance gains.
        search: goal-search settings.
        k_potential, d_potential: K and D of eq. 10 [N m/rad], [N m s/rad].
        k_gradient, d_gradient: k of eq. 7 and its joint damping.
        dt: control period [s].
    """

    smu: bool = False
    massmin: bool = False
    variant: str = "potential"
    smu_margin: float = 0.97
    gains: ImpedanceGains = field(default_factory=ImpedanceGains)
    search: SearchConfig = field(default_factory=SearchConfig)
    k_potential: float | np.ndarray = 60.0
    d_potential: float | np.ndarray = 8.0
    k_gradient: float = 20.0
    d_gradient: float | np.ndarray = 2.0
    dt: float = 1e-3

    @classmethod
    def for_controller(
        cls, controller: str, variant: str = "potential", **overrides: Any
    ) -> LocalOptions:
        if controller not in CONTROLLERS:
            raise SafemotionError(unknown_choice("controller", controller, list(CONTROLLERS)))
        if variant not in VARIANTS:
            raise SafemotionError(unknown_choice("variant", variant, list(VARIANTS)))
        return cls(
            smu=controller != "nominal",
            massmin=controller == "smu+massmin",
            variant=variant,
            **overrides,
        )


class LocalController:
    """Impedance controller + optional SMU + optional null-space mass minimisation.

    Implements the :class:`qpctrl.sim.simulator.Controller` protocol.

    Args:
        scenario: the scenario (robot, POIs, task, nominal speed and acceleration).
        options: settings.
    """

    qp_status_names: dict[int, str] = {}

    def __init__(self, scenario: Scenario, options: LocalOptions | None = None):
        from qpctrl.local.smu import SafeMotionUnit

        self.scenario = scenario
        self.o = o = options or LocalOptions()
        robot = self.robot = scenario.robot
        self.rm = ReflectedMass(robot, with_armature=bool(scenario.with_armature))
        self.ref = CartesianReference(scenario, o.dt)
        self.imp = CartesianImpedance(robot, scenario.task_frame, o.gains)
        self.smu = SafeMotionUnit(
            robot,
            scenario.pois,
            scenario.task_frame,
            self.rm,
            margin=o.smu_margin,
            accel=float(scenario.nominal_acceleration),
            dt=o.dt,
            enabled=o.smu,
        )
        self.poi = scenario.pois[0]
        self.poi_fid = robot.frame_id(self.poi.frame)
        self.same_frame = self.poi_fid == robot.frame_id(scenario.task_frame)
        self.mm: MassMinimizer | None = None
        if o.massmin:
            self.mm = MassMinimizer(
                robot,
                scenario.task_frame,
                self.poi.frame,
                self.rm,
                o.variant,
                o.k_potential,
                o.d_potential,
                o.k_gradient,
                o.d_gradient,
                o.search,
            )
        self.tau_max = robot.limits.tau_max
        self.tau_max_min = float(self.tau_max.min())
        self.name = self._name()
        self.segments: list[Segment] = self.ref.segments
        self.events: list[dict[str, Any]] = []
        self._data = robot.model.createData()
        self._last_segment = -1

    def _name(self) -> str:
        if not self.o.smu and not self.o.massmin:
            return "local_nominal"
        parts = (["smu"] if self.o.smu else []) + (["massmin"] if self.o.massmin else [])
        name = "local_" + "+".join(parts)
        return name + (f"_{self.o.variant}" if self.o.massmin else "")

    def __repr__(self) -> str:
        return f"LocalController({self.name!r}, {self.scenario.name!r})"

    def reset(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        self.ref.reset(t)
        self.segments = self.ref.segments  # filled by the reference as segments end
        self.smu.reset()
        self._last_segment = -1
        self.events = []

    def _pose(self, q: np.ndarray) -> pin.SE3:
        fid = self.robot.frame_id(self.scenario.task_frame)
        pin.framesForwardKinematics(self.robot.model, self._data, q)
        return pin.SE3(self._data.oMf[fid])

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> StepOutput:
        """One control period: model update at (q, q̇) (pinocchio once, shared by the SMU,
        the impedance law and the null-space projector), SMU, reference, τ_prim, null-space
        torque (goal search), torque clipping."""
        ref = self.ref
        terms = self.imp.update(q, qd)
        new_segment = ref.index != self._last_segment and not ref.done
        if new_segment:
            self._last_segment = ref.index
            if self.mm is not None:
                self.mm.restart(q, ref.direction, pin.SE3(terms.rotation, terms.position))
        sd_law = ref.law_speed()
        twist_law = ref.xi[min(ref.index, len(ref.lines) - 1)] * sd_law
        smu = self.smu.scale(q, twist_law, sd_law, new_segment, terms.J, terms.rotation)
        rs = ref.step(t, smu.sigma)
        tau = self.imp.law(terms, rs.pose, rs.twist, rs.accel)
        values: dict[str, float] = {
            "sigma": smu.sigma,
            "s": rs.s,
            "sdot": rs.sdot,
            "segment": rs.segment,
        }
        if self.mm is not None:
            if self.same_frame:
                v = terms.velocity[:3]
            else:
                pin.computeJointJacobians(self.robot.model, self._data, q)
                v = pin.getFrameJacobian(self.robot.model, self._data, self.poi_fid, LWA)[:3] @ qd
            sp = math.sqrt(float(v @ v))
            u = v / sp if sp > U_SPEED else rs.direction
            target = pin.SE3(terms.rotation, terms.position)
            tau_ns = self.mm.torque(q, qd, u, target, terms.project)
            values["m_u_goal"] = float(self.mm.m_u)
            if self.mm.search is not None:
                values["search_iterations"] = float(self.mm.search.state.iterations)
        else:
            tau_ns = terms.project(self.imp.null_damping(qd, terms.M_upper))
        tau = tau + tau_ns
        abs_tau = np.abs(tau)
        saturated = bool(abs_tau.max() > self.tau_max_min) and bool((abs_tau > self.tau_max).any())
        if saturated:
            tau = np.clip(tau, -self.tau_max, self.tau_max)
        values["tau_saturated"] = float(saturated)
        return StepOutput(tau=tau, done=ref.done, poi=smu.poi, values=values)


def hold_minimising(
    robot: RobotModel,
    rm: ReflectedMass,
    variant: str,
    q0: np.ndarray,
    u: np.ndarray,
    seconds: float,
    friction: bool = True,
) -> np.ndarray:
    """Hold the tcp pose of ``q0`` with the Cartesian impedance while the null-space
    reflected-mass minimisation (``variant``: gradient or potential) lowers m_u in the world
    direction ``u`` (3,), for ``seconds`` [s] in MuJoCo (joint friction on or off); the
    final configuration (n,) (paper 1 §III: the gradient stalls under friction)."""
    sim = Simulator(robot, "tcp", SimOptions(friction=friction))
    sim.reset(q0)
    imp = CartesianImpedance(robot, "tcp")
    mm = MassMinimizer(robot, "tcp", "tcp", rm, variant)
    pose = pin.SE3(*robot.frame_pose(q0, "tcp")[::-1])
    q, qd = sim.measure()
    mm.restart(q, u, pose)
    for _ in range(int(seconds / sim.options.dt)):
        q, qd = sim.measure()
        tau, terms = imp.terms(q, qd, pose, np.zeros(6), np.zeros(6))
        target = pin.SE3(terms.rotation, terms.position)
        sim.step(tau + mm.torque(q, qd, u, target, terms.project))
    return np.asarray(sim.true_state()[0])


def nominal_duration(scenario: Scenario) -> float:
    """Duration of the reference at full rate [s] (segments plus dwell)."""
    ref = CartesianReference(scenario)
    return sum(law.duration for law in ref.laws) + ref.dwell * (len(ref.laws) - 1)


def run_local(
    scenario: Scenario,
    controller: str = "nominal",
    variant: str = "potential",
    progress: Callable[[float, float], None] | None = None,
    sim_overrides: dict[str, Any] | None = None,
    t_max: float | None = None,
    q0: np.ndarray | None = None,
    **option_overrides: Any,
) -> Log:
    """Run one local controller on a scenario in MuJoCo and return its Log.

    Args:
        scenario: the scenario.
        controller: ``nominal``, ``smu`` or ``smu+massmin``.
        variant: ``potential`` or ``gradient`` (with ``smu+massmin``).
        progress: called with (t, t_max) every 0.5 s of simulated time.
        sim_overrides: :class:`~qpctrl.sim.simulator.SimOptions` fields to override.
        t_max: simulated time limit [s] (default: 4 × the nominal duration + 2 s).
        q0: start configuration (default: IK of the first waypoint).
        option_overrides: :class:`LocalOptions` fields.
    """
    sim_opts = SimOptions.from_scenario(scenario, **(sim_overrides or {}))
    # the controller runs once per simulation step (the scenario check ties rate_hz to dt)
    option_overrides.setdefault("dt", sim_opts.dt)
    opts = LocalOptions.for_controller(controller, variant, **option_overrides)
    ctrl = LocalController(scenario, opts)
    sim = Simulator(scenario.bare_robot, scenario.task_frame, sim_opts)
    q_start = scenario.waypoint_configuration(scenario.sequence[0]) if q0 is None else q0
    t_lim = t_max if t_max is not None else 4.0 * nominal_duration(scenario) + 2.0
    meta = standard_meta(
        scenario=scenario.name,
        scenario_path=scenario.path,
        scenario_sha256=scenario.hash or None,
        controller=ctrl.name,
    )
    meta["local_options"] = {
        "controller": controller,
        "variant": variant if opts.massmin else None,
        "smu_margin": opts.smu_margin,
        "search": {
            "step": opts.search.step,
            "max_iter": opts.search.max_iter,
            "margin": np.asarray(opts.search.margin).tolist(),
            "dq_max": opts.search.dq_max,
            "period": opts.search.period,
        },
        "k_potential": np.asarray(opts.k_potential).tolist(),
        "d_potential": np.asarray(opts.d_potential).tolist(),
        "k_gradient": opts.k_gradient,
    }
    return run_closed_loop(
        scenario.robot,
        sim,
        ctrl,
        q_start,
        t_lim,
        scenario.pois,
        with_armature=bool(scenario.with_armature),
        settle=0.2,
        meta=meta,
        progress=progress,
    )


def path_deviation(
    scenario: Scenario, log: Log, positions: np.ndarray | None = None
) -> dict[str, Any]:
    """Largest distance [m] of the task frame from the line of its segment, per segment.

    Args:
        positions: task-frame positions (T, 3) (e.g. the checker's ``task_position``); computed
            from ``log.q`` when omitted.
    """
    from safemotion.path import Line

    robot = scenario.robot
    if positions is None:
        data = robot.model.createData()
        fid = robot.frame_id(scenario.task_frame)
        positions = np.empty((len(log.t), 3))
        for k, qk in enumerate(log.q):
            pin.framesForwardKinematics(robot.model, data, qk)
            positions[k] = data.oMf[fid].translation
    out: dict[str, Any] = {}
    worst = 0.0
    for seg in log.segments:
        line = Line(scenario.waypoints[seg.start], scenario.waypoints[seg.end])
        sel = (log.t >= seg.t0) & (log.t < seg.t1)
        d = max((line.distance_to(p) for p in positions[sel]), default=0.0)
        out[seg.name] = max(d, out.get(seg.name, 0.0))
        worst = max(worst, d)
    return {"max_m": worst, "per_segment_m": out}
