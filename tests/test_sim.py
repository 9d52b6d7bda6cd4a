"""The MuJoCo loop: the simulated robot is the model robot unless a mismatch is switched on."""

from __future__ import annotations

from typing import Any

import numpy as np

from qpctrl.sim.simulator import ForcePulse, SimOptions, Simulator, StepOutput, run_closed_loop
from safemotion.artifacts import Segment
from safemotion.model import RobotModel


class GravityHold:
    """tau = g(q) + PD to q_hold: a minimal controller for the loop."""

    name = "gravity_hold"

    def __init__(self, robot: RobotModel, kp: float = 0.0, kd: float = 0.0, t_end: float = 0.3):
        self.robot, self.kp, self.kd, self.t_end = robot, kp, kd, t_end
        self.segments: list[Segment] = []
        self.events: list[dict[str, Any]] = []
        self.qp_status_names: dict[int, str] = {}

    def reset(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        self.q_hold = q.copy()

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> StepOutput:
        tau = self.robot.gravity(q) + self.kp * (self.q_hold - q) - self.kd * qd
        return StepOutput(tau=tau, done=t >= self.t_end, values={"t_ctrl": t})


def test_gravity_compensation_holds_the_robot(iiwa: RobotModel) -> None:
    sim = Simulator(iiwa, "tcp")
    q0 = iiwa.q_home + 0.1
    log = run_closed_loop(iiwa, sim, GravityHold(iiwa), q0, t_max=1.0, pois=[])
    assert log.t[-1] >= 0.3 and abs(log.dt - 1e-3) < 1e-12
    # exact model, exact gravity compensation: the robot does not move
    assert np.abs(log.q - q0).max() < 1e-6
    np.testing.assert_allclose(log.series["t_ctrl"], log.t)
    assert log.controller_step_us is not None and log.controller_step_us.shape == log.t.shape


def test_unknown_payload_makes_the_robot_sag(iiwa: RobotModel) -> None:
    sim = Simulator(iiwa, "tcp", SimOptions(payload_kg=0.5))
    q0 = iiwa.q_home + 0.1
    log = run_closed_loop(iiwa, sim, GravityHold(iiwa, kp=200.0, kd=20.0), q0, 1.0, pois=[])
    p0 = iiwa.frame_pose(q0, "tcp")[0]
    p1 = iiwa.frame_pose(log.q[-1], "tcp")[0]
    assert p1[2] < p0[2] - 1e-4


def test_force_pulse_pushes_the_tcp(iiwa: RobotModel) -> None:
    pulse = ForcePulse(t=0.05, duration=0.1, force=np.array([0.0, 20.0, 0.0]))
    sim = Simulator(iiwa, "tcp", SimOptions(force_pulse=pulse))
    q0 = iiwa.q_home + 0.1
    log = run_closed_loop(iiwa, sim, GravityHold(iiwa, kp=100.0, kd=10.0), q0, 1.0, pois=[])
    y = np.array([iiwa.frame_pose(q, "tcp")[0][1] for q in log.q])
    assert y.max() - y[0] > 1e-3  # pushed along +y


def test_force_pulse_acts_on_its_frame(iiwa: RobotModel) -> None:
    """The same pulse on link4 (the elbow) instead of the tcp moves the elbow more relative to
    the tcp."""
    q0 = iiwa.q_home + 0.1
    share = {}
    for frame in (None, "link4"):
        pulse = ForcePulse(t=0.0, duration=0.05, force=np.array([0.0, 20.0, 0.0]), frame=frame)
        sim = Simulator(iiwa, "tcp", SimOptions(force_pulse=pulse))
        log = run_closed_loop(iiwa, sim, GravityHold(iiwa, t_end=0.05), q0, 0.1, pois=[])
        d = {
            f: iiwa.frame_pose(log.q[-1], f)[0] - iiwa.frame_pose(q0, f)[0]
            for f in ("link4", "tcp")
        }
        share[frame] = np.linalg.norm(d["link4"]) / np.linalg.norm(d["tcp"])
    assert share["link4"] > 2 * share[None]


class Push(GravityHold):
    """Gravity compensation plus a constant torque on one joint: drives it into its limit."""

    def __init__(self, robot: RobotModel, joint: int, torque: float, t_end: float = 0.6):
        super().__init__(robot, t_end=t_end)
        self.joint, self.torque = joint, torque

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> StepOutput:
        out = super().step(t, q, qd)
        out.tau[self.joint] += self.torque
        return out


def test_hard_stops_hold_a_joint_at_its_limit_and_are_recorded(iiwa: RobotModel) -> None:
    """The simulated robot has its joint ranges (MuJoCo's joint limits): a joint pushed into
    its upper limit stays within a hair of it and the Log records the hard stop; without
    them it runs far past."""
    j = iiwa.joint_names.index("joint7")
    q0 = iiwa.q_home.copy()
    q0[j] = iiwa.limits.q_max[j] - 0.05
    free = run_closed_loop(
        iiwa, Simulator(iiwa, "tcp", SimOptions(hard_stops=False)), Push(iiwa, j, 2.0), q0, 1.0, []
    )
    held = run_closed_loop(iiwa, Simulator(iiwa, "tcp"), Push(iiwa, j, 2.0), q0, 1.0, [])
    q_max = iiwa.limits.q_max[j]
    assert free.q[:, j].max() > q_max + 0.5
    assert held.q[:, j].max() < q_max + 0.02  # MuJoCo's soft constraint: a small penetration
    stops = [e for e in held.events if e["kind"] == "hard stop"]
    assert stops and "joint7 at its upper position limit" in stops[0]["message"]
    assert not [e for e in free.events if e["kind"] == "hard stop"]


def test_every_catalogue_robot_has_its_joint_ranges_in_the_simulation() -> None:
    from safemotion.robots import load_robot, robot_names

    for name in robot_names():
        robot = load_robot(name)
        sim = Simulator(robot, robot.tcp_frame)
        m = sim.model
        for k, joint in enumerate(robot.joint_names):
            jid = m.joint(joint).id
            assert m.jnt_limited[jid], (name, joint)
            np.testing.assert_allclose(
                m.jnt_range[jid], [robot.limits.q_min[k], robot.limits.q_max[k]]
            )
