"""Self-motion tools: trace the self-motion of a fixed end-effector pose and the reflected mass
along it (first paper, eq. 12-15, Fig. 2b), and the 2-DOF grid of the linear-axis robot (§V,
eq. 16, Fig. 6 upper).

Tracing (eq. 13/15): from q0, step along the unit kernel vector w(q) of the 6×n end-effector
Jacobian (sign chosen so that the coordinate joint, q3 by default, increases: the paper's
assumption), then apply the drift correction C_x J⁺ e_x until the pose error is below
``pose_tol``. One full loop ends when the coordinate joint has advanced by 2π.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from safemotion.exceptions import SafemotionError, SingularityError
from safemotion.model import RobotModel
from safemotion.reflected_mass import ReflectedMass


@dataclass(frozen=True)
class Extremum:
    """A local extremum of m_u along a self-motion."""

    kind: str  # "min" | "max"
    index: int
    m_u_kg: float
    dq3: float  # coordinate joint relative to its start [rad]
    q: np.ndarray
    reachable: bool

    def as_dict(self) -> dict[str, object]:
        return {
            "kind": self.kind,
            "m_u_kg": self.m_u_kg,
            "dq3_rad": self.dq3,
            "reachable": self.reachable,
            "q": self.q.tolist(),
        }


@dataclass
class SelfMotion:
    """A traced self-motion loop.

    Attributes:
        q: configurations (K, n).
        dq3: coordinate joint minus its start value (K,) [rad], strictly increasing.
        m_u: reflected mass along the loop (K,) [kg].
        pose_error: position error of the end-effector frame (K,) [m].
        reachable: within the joint limits (K,).
        closed: the loop returned to q0 (modulo 2π on revolute joints).
        extrema: local minima and maxima of m_u.
    """

    q: np.ndarray
    dq3: np.ndarray
    m_u: np.ndarray
    pose_error: np.ndarray
    reachable: np.ndarray
    closed: bool
    extrema: list[Extremum] = field(default_factory=list)

    def __repr__(self) -> str:
        kinds = ", ".join(f"{e.kind} {e.m_u_kg:.3f} kg" for e in self.extrema)
        return f"SelfMotion({len(self.q)} samples, closed={self.closed}, extrema=[{kinds}])"


def within_limits(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Boolean per configuration (K,) or scalar: every joint within its limits, where a revolute
    joint angle may be shifted by multiples of 2π."""
    q = np.atleast_2d(q)
    ok = np.ones(len(q), dtype=bool)
    for k in range(robot.n):
        lo, hi = robot.limits.q_min[k], robot.limits.q_max[k]
        x = q[:, k]
        if robot.joint_kind(k) == "revolute":
            x = lo + np.mod(x - lo, 2 * np.pi)
        ok &= (x >= lo - 1e-12) & (x <= hi + 1e-12)
    return ok


def wrap_into_limits(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Copy of q (n,) with each revolute angle shifted by the multiple of 2π that puts it within
    its limits, where one exists (the self-motion trace is continuous and leaves [-π, π])."""
    out = np.array(q, dtype=float)
    for k in range(robot.n):
        lo = robot.limits.q_min[k]
        if robot.joint_kind(k) == "revolute" and not lo <= out[k] <= robot.limits.q_max[k]:
            x = lo + np.mod(out[k] - lo, 2 * np.pi)
            out[k] = x if x <= robot.limits.q_max[k] else out[k]
    return out


def pose_error(robot: RobotModel, q: np.ndarray, frame: str, target: pin.SE3) -> np.ndarray:
    """6-vector [position error; rotation error] in world axes (target minus current)."""
    p, R = robot.frame_pose(q, frame)
    return np.r_[target.translation - p, pin.log3(target.rotation @ R.T)]


def correct_pose(
    robot: RobotModel,
    q: np.ndarray,
    frame: str,
    target: pin.SE3,
    free: np.ndarray | None = None,
    gain: float = 1.0,
    tol: float = 1e-12,
    max_iter: int = 20,
) -> tuple[np.ndarray, float]:
    """Drift correction q ← q + C_x J⁺ e_x (eq. 13), iterated until ‖e_x‖ < tol.

    Args:
        free: boolean mask of joints allowed to move (all by default).
    Returns:
        corrected q (n,) and the final position error [m].
    """
    free = np.ones(robot.n, bool) if free is None else free
    for _ in range(max_iter):
        e = pose_error(robot, q, frame, target)
        if np.linalg.norm(e) < tol:
            break
        J = robot.frame_jacobian(q, frame)[:, free]
        q = q.copy()
        q[free] += gain * np.linalg.lstsq(J, e, rcond=None)[0]
    e = pose_error(robot, q, frame, target)
    return q, float(np.linalg.norm(e[:3]))


def kernel_vector(J: np.ndarray, coordinate: int) -> np.ndarray:
    """Unit vector spanning ker(J) for a 6×(6+1) Jacobian, with w[coordinate] >= 0 (eq. 12)."""
    _, s, Vt = np.linalg.svd(J)
    if s[-1] < 1e-9 * s[0]:
        raise SingularityError("end-effector Jacobian is singular: the kernel is not 1-D")
    w = Vt[-1]
    return w if w[coordinate] >= 0 else -w


def null_space_pair(J: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The two null-space vectors of eq. 16 for a 6×8 Jacobian with two redundant DOF.

    w = v21 − (v21[axis] / v22[axis]) v22 has zero entry at ``axis`` (the linear axis rests);
    w⊥ is Gram-Schmidt orthogonal to w within ker(J) (it moves the axis the most).
    Both are unit vectors.
    """
    _, s, Vt = np.linalg.svd(J)
    if J.shape[1] - J.shape[0] != 2 or s[-1] < 1e-9 * s[0]:
        raise SingularityError("null_space_pair needs a non-singular 6×8 Jacobian")
    v21, v22 = Vt[-2], Vt[-1]
    if abs(v22[axis]) < 1e-12:
        w = v22
        other = v21
    else:
        w = v21 - v21[axis] / v22[axis] * v22
        other = v22
    w = w / np.linalg.norm(w)
    w_perp = other - (other @ w) * w
    w_perp = w_perp / np.linalg.norm(w_perp)
    if w_perp[axis] < 0:
        w_perp = -w_perp
    return w, w_perp


def trace_self_motion(
    robot: RobotModel,
    q0: np.ndarray,
    u: np.ndarray,
    frame: str | None = None,
    poi_frame: str | None = None,
    coordinate: int | None = None,
    step: float = 0.01,
    fixed: tuple[int, ...] = (),
    pose_tol: float = 1e-10,
    max_steps: int = 20000,
    with_armature: bool = False,
) -> SelfMotion:
    """Trace one full self-motion loop of ``frame``'s pose through q0 (eq. 13).

    Args:
        robot: a robot with exactly one redundant DOF among the joints not in ``fixed``.
        q0: start configuration (n,).
        u: direction of the reflected mass (3,), world.
        frame: end-effector frame whose pose is held (TCP by default).
        poi_frame: frame of the reflected mass (``frame`` by default).
        coordinate: joint index that parametrises the loop (the paper's q3: index 2 of the arm,
            shifted by the number of joints before the arm).
        step: joint-space arc length per step [rad].
        fixed: joints held still (the linear axis in the 2-DOF grid).
    """
    frame = frame or robot.tcp_frame
    poi_frame = poi_frame or frame
    q = robot.check_q(q0).copy()
    free = np.ones(robot.n, bool)
    free[list(fixed)] = False
    if free.sum() != 7 or coordinate is None and robot.n - len(fixed) != 7:
        raise SafemotionError(f"trace_self_motion needs 7 free joints, got {int(free.sum())}")
    if coordinate is None:
        coordinate = int(np.flatnonzero(free)[2])
    target = pin.SE3(*robot.frame_pose(q, frame)[::-1])
    rm = ReflectedMass(robot, with_armature)
    qs, errs = [q.copy()], [0.0]
    start = q[coordinate]
    revolute = np.array([robot.joint_kind(k) == "revolute" for k in range(robot.n)])
    w_prev: np.ndarray | None = None
    turned = False  # q[coordinate] has turned back at least once: the loop is not monotone in it
    for _ in range(max_steps):
        J = robot.frame_jacobian(q, frame)[:, free]
        w = np.zeros(robot.n)
        w[free] = kernel_vector(J, int(np.flatnonzero(free).tolist().index(coordinate)))
        if w_prev is not None and w @ w_prev < 0:
            # the kernel's sign follows the loop, not q[coordinate]: where q[coordinate]
            # turns back (the xArm7 at its pick poses) the rule w[coordinate] >= 0 alone would
            # reverse the trace there and never close the loop
            w, turned = -w, True
        w_prev = w
        q_next = q + step * w
        q_next, err = correct_pose(robot, q_next, frame, target, free, tol=pose_tol)
        if q_next[coordinate] - start >= 2 * np.pi:
            # land exactly on the start of the loop: interpolate the last partial step
            break
        if turned and len(qs) > 4 and _wrapped_norm(q_next - q0, revolute) < 1.5 * step:
            break  # a loop that does not wind q[coordinate] once: back at q0 itself
        q = q_next
        qs.append(q.copy())
        errs.append(err)
    else:
        raise SafemotionError(f"self-motion did not close within {max_steps} steps")
    Q = np.array(qs)
    dq3 = Q[:, coordinate] - start
    closure = Q[-1] + step * w - q0  # one more step returns to the start
    closure[revolute] = np.angle(np.exp(1j * closure[revolute]))
    closed = bool(np.linalg.norm(closure) < 10 * step)
    m_u = np.array([rm.mass(qk, poi_frame, u) for qk in Q])
    reach = within_limits(robot, Q)
    sm = SelfMotion(
        q=Q, dq3=dq3, m_u=m_u, pose_error=np.array(errs), reachable=reach, closed=closed
    )
    sm.extrema = find_extrema(sm)
    return sm


def _wrapped_norm(dq: np.ndarray, revolute: np.ndarray) -> float:
    """‖dq‖ with the revolute joints' differences wrapped into (-π, π] [rad]."""
    d = dq.copy()
    d[revolute] = np.angle(np.exp(1j * d[revolute]))
    return float(np.linalg.norm(d))


def find_extrema(sm: SelfMotion) -> list[Extremum]:
    """Local minima and maxima of m_u over a closed loop (periodic neighbours)."""
    m = sm.m_u
    K = len(m)
    out = []
    for i in range(K):
        a, b = m[(i - 1) % K], m[(i + 1) % K]
        kind = "min" if m[i] < a and m[i] <= b else "max" if m[i] > a and m[i] >= b else ""
        if kind:
            out.append(
                Extremum(
                    kind, i, float(m[i]), float(sm.dq3[i]), sm.q[i].copy(), bool(sm.reachable[i])
                )
            )
    return out


@dataclass
class MassGrid:
    """Reflected mass over (q_x, q3) for the 8-DOF linear-axis robot (Fig. 6 upper).

    Attributes:
        qx: linear-axis positions (A,) [m].
        dq3: coordinate joint relative to the start (B,) [rad], uniform over one loop.
        m_u: (A, B) [kg]; reachable: (A, B) bool; q: (A, B, n).
    """

    qx: np.ndarray
    dq3: np.ndarray
    m_u: np.ndarray
    reachable: np.ndarray
    q: np.ndarray


def mass_grid_linear_axis(
    robot: RobotModel,
    q0: np.ndarray,
    u: np.ndarray,
    qx_values: np.ndarray,
    n_q3: int = 72,
    axis: int = 0,
    step: float = 0.02,
    frame: str | None = None,
) -> MassGrid:
    """Grid of m_u over (q_x, q3) holding the end-effector pose of q0 (§V).

    The axis is moved by following w⊥ of eq. 16 (drift-corrected), and at each q_x the arm's
    self-motion (w of eq. 16, axis at rest) is traced over a full loop and resampled on a
    uniform q3 grid.
    """
    frame = frame or robot.tcp_frame
    q0 = robot.check_q(q0)
    target = pin.SE3(*robot.frame_pose(q0, frame)[::-1])
    free_arm = np.ones(robot.n, bool)
    free_arm[axis] = False
    coordinate = int(np.flatnonzero(free_arm)[2])
    grid_q3 = np.linspace(0.0, 2 * np.pi, n_q3, endpoint=False)
    A = len(qx_values)
    m_grid = np.full((A, n_q3), np.nan)
    reach = np.zeros((A, n_q3), bool)
    qgrid = np.full((A, n_q3, robot.n), np.nan)
    seeds = _axis_seeds(robot, q0, frame, target, np.asarray(qx_values, float), axis, step)
    start3 = q0[coordinate]
    for a, seed in enumerate(seeds):
        if seed is None:
            continue
        sm = trace_self_motion(
            robot, seed, u, frame, coordinate=coordinate, step=step, fixed=(axis,)
        )
        # coordinate relative to q0's q3, wrapped onto [0, 2π)
        rel = np.mod(sm.q[:, coordinate] - start3, 2 * np.pi)
        order = np.argsort(rel)
        rel_s, m_s = rel[order], sm.m_u[order]
        m_grid[a] = np.interp(grid_q3, rel_s, m_s, period=2 * np.pi)
        idx = np.searchsorted(rel_s, grid_q3).clip(0, len(rel_s) - 1)
        reach[a] = sm.reachable[order][idx]
        qgrid[a] = sm.q[order][idx]
    return MassGrid(
        qx=np.asarray(qx_values, float), dq3=grid_q3, m_u=m_grid, reachable=reach, q=qgrid
    )


def _axis_seeds(
    robot: RobotModel,
    q0: np.ndarray,
    frame: str,
    target: pin.SE3,
    qx_values: np.ndarray,
    axis: int,
    step: float,
) -> list[np.ndarray | None]:
    """Configurations at each requested axis position, reached along w⊥ (eq. 16)."""
    seeds: list[np.ndarray | None] = [None] * len(qx_values)
    free_arm = np.ones(robot.n, bool)
    free_arm[axis] = False
    for sign in (+1.0, -1.0):
        q = q0.copy()
        todo = [i for i in np.argsort(sign * qx_values) if sign * (qx_values[i] - q0[axis]) >= 0]
        for i in todo:
            goal = qx_values[i]
            for _ in range(100000):
                gap = goal - q[axis]
                if abs(gap) < 1e-12:
                    break
                J = robot.frame_jacobian(q, frame)
                try:
                    _, w_perp = null_space_pair(J, axis)
                except SingularityError:
                    break
                h = min(step, abs(gap) / max(abs(w_perp[axis]), 1e-9))
                q = q + math.copysign(h, gap) * w_perp
                q, _ = correct_pose(robot, q, frame, target, free_arm)
            if abs(goal - q[axis]) < 1e-9:
                seeds[i] = q.copy()
    return seeds


def pick_pose(scenario: Any) -> tuple[str, int]:
    """The pose paper 1's Fig. 2b traces the self-motion at, for a
    :class:`~safemotion.scenario.Scenario`: the low waypoint of the task's first downward
    segment (its end waypoint, the pick pose, where the arm arrives moving down) and that
    segment's index; without a downward segment, the first waypoint and segment 0.
    "Downward": the segment's direction has a negative z component larger than half its
    length."""
    for i in range(len(scenario.segments)):
        if float(scenario.segment_direction(i)[2]) < -0.5:
            return scenario.sequence[i + 1], i
    return scenario.sequence[0], 0
