"""Null-space reflected-mass minimisation (paper 1, sec. III and V).

Two torque schemes, both added to τ_prim through the dynamically consistent projector
``Nᵀ = I − Jᵀ (J^{M+})ᵀ`` (:meth:`qpctrl.local.impedance.TaskTerms.project`):

* **gradient** (eq. 7-8): ``τ0 = −k ∇m_u(q)``; the analytic gradient of
  :meth:`~safemotion.reflected_mass.ReflectedMass.mass_and_gradient_unchecked`. Near an
  extremum the gradient vanishes, and link-side friction holds the robot there (the paper's
  observation; :mod:`qpctrl.sim.simulator` ``friction`` shows it).
* **attractive potential** (eq. 9-11): ``τ0 = K (q* − q) − D q̇`` (``D`` is the optional
  damping term of sec. III-B), where ``q*`` is the goal configuration found by the goal
  search below.

Goal search, one redundant DOF (eq. 13-15, Fig. 3) -- :class:`GoalSearch`
-------------------------------------------------------------------------
Iterates ``q_{i+1} = q_i + d Δ w(q_i)/|w(q_i)| + C_x J⁺(q_i) e_x(q_i)`` along the self-motion
of the *current* task pose (kernel vector w oriented so that the coordinate joint q3
increases, drift correction towards the current pose), with ``d = ±1`` the descent direction.
The descent direction at a (re)start comes from the analytic directional derivative
``∇m_u · w`` (eq. 14's difference quotient in the limit); afterwards the iterates' masses are
compared (eq. 14): a mass that rises means a minimum was passed. Conservative bounds
``q_min + margin <= q <= q_max − margin`` (``q_consv < q_max``). The five cases of Fig. 3:

1. inside the bounds: descend until the mass rises again (the local minimum);
2. a bound is reached first: the last admissible iterate (on the boundary) is the goal;
3. the start violates the bounds and descending would violate them further: reverse and
   follow the self-motion until the bounds hold again; that boundary point is the goal,
   unless a local maximum lies within ``dq_max`` beyond it (then case 5 applies);
4. the start violates the bounds but descending reduces the violation: descend (the goal is
   outside the bounds only until the iterates are back inside, then cases 1/2 apply);
5. the bound is reached within ``dq_max`` (in q3) of the local maximum the descent started
   from: reverse, pass the maximum and descend to the next minimum (or bound) on the other
   side. If that side is bounded too, the better (lower-mass) of the two boundary points wins.

The search is incremental: at most ``max_iter`` iterations per control cycle; between cycles
it keeps its state, and the current goal is drift-corrected to the task pose of the new cycle
(the end effector moves while the search runs). After termination the goal *tracks* the
minimum as the pose moves: each probe (see "Update rate") tries one step (alternating the
direction after a failed probe) and moves if the mass drops without a bound being violated
further; a goal that the moving pose carried outside the bounds steps back inside first. The
search is restarted (from the current q) when the direction u changes to a new segment.

Two redundant DOF (sec. V) -- :class:`GoalSearch2D`
--------------------------------------------------
The null-space pair w, w⊥ of eq. 16 (:func:`safemotion.selfmotion.null_space_pair`: w rests
the linear axis, w⊥ moves it, Gram-Schmidt orthogonal) spans the self-motion manifold,
parametrised by (q_x, q3) as in Fig. 6. Iterative gradient descent on it:
``q_{i+1} = q_i − Δ (g_w w + g_⊥ w⊥)/|g| + C_x J⁺ e_x`` with ``g_w = ∇m_u·w``,
``g_⊥ = ∇m_u·w⊥`` (the gradient of the mass landscape in the (w, w⊥) coordinates); a rising
mass halves the step (down to ``step_min``: the local minimum is found); a step that violates
the conservative bounds further keeps only the admissible one of its two components (or
stops at the bound).

Update rate
-----------
While the 1-D search is searching (after a restart, until one of the five cases terminates
it) it runs every control cycle with the paper's iteration cap, as before. Once it tracks its
minimum, and throughout the 2-D descent, the goal is updated every ``SearchConfig.period``-th
cycle only (default 3, i.e. 333 Hz in the 1 kHz loop); in between, :meth:`torque` holds q*
and its mass, and a 1-D tracking update makes the probes of the held cycles (up to
``period``, stopping when both directions fail), so the tracker's speed is unchanged.
Reason: one update (1-D tracking: a drift correction and probes; 2-D: mass, gradient and
null-space pair at the iterate plus a probe) costs about as much as the rest of the control
step, and the robot cannot use a faster goal: the null-space motion toward q* is saturated at
``v_fraction · v_max`` (0.5 · 1.0-2.6 rad/s) and its spring's bandwidth is √k_potential ≈
8 rad/s, far below 333 Hz; the held goal lags the moving task pose by ≤ 3 ms (≤ 0.9 mm at
0.29 m/s), an offset that the null-space projector keeps out of the task. On the shipped
scenarios the checker's results stay the same (no unsafe sample, equal segment durations,
mean m_u within 0.2 %); from period 4 on the upward, non-binding panda segments settle in
another local minimum (mean m_u +9 % there), hence 3.

Decisions: u is the POI's current direction of motion (measured velocity above
``u_speed`` [m/s]; at rest the direction of the current or next line, i.e. the minimisation is
on before a motion starts, as in the paper). The gain matrix K and the damping D are diagonal.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv, dpotrf, dpotrs

from safemotion.exceptions import SingularityError
from safemotion.model import LWA, RobotModel
from safemotion.reflected_mass import ReflectedMass

# search modes
DESCEND, RETURN, PROBE_MAX, PASS_MAX, TRACK = "descend", "return", "probe_max", "pass_max", "track"


@dataclass
class SearchConfig:
    """Goal-search settings.

    Attributes:
        step: Δ, joint-space arc length per iteration [rad].
        max_iter: iterations (steps of eq. 15) per control cycle (the paper's cap); the drift
            correction of the current iterate to the new cycle's pose is not counted.
        margin: conservative bound margin per joint [rad | m] (scalar or (n,)); a scalar is
            doubled (in metres) for prismatic joints (the linear axis).
        dq_max: case-5 distance between the bound and the local maximum, in q3 [rad].
        gain: drift-correction gain C_x [-].
        step_min: 2-DOF search: smallest step before the minimum counts as found [rad].
        max_total: iterations after which a search terminates anyway (safety net).
        flat: relative mass change below which two iterates count as equal [-]: the
            iterates carry a second-order pose drift (corrected one step later) whose effect
            on m_u is of this order, so smaller differences say nothing about the slope.
        period: control cycles per goal update once the 1-D search tracks its minimum and
            in the 2-D descent [-] (1: every cycle); in between, q* is held (module
            docstring, "Update rate").
    """

    step: float = 0.01
    max_iter: int = 2
    margin: float | np.ndarray = 0.15
    dq_max: float = 0.3
    gain: float = 1.0
    step_min: float = 0.002
    max_total: int = 5000
    flat: float = 1e-5
    period: int = 3


@dataclass
class _Eval:
    """An iterate: q (n,), m_u [kg], bound violation, kernel w (n,), drift correction (n,),
    q3 [rad] and the pseudo-inverse J⁺ = Jᵀ (J Jᵀ)⁻¹ (n, 6) of its task Jacobian."""

    q: np.ndarray
    m: float
    viol: float
    w: np.ndarray
    corr: np.ndarray
    q3: float
    Jpinv: np.ndarray | None = None


def _unit3(u: np.ndarray) -> np.ndarray:
    """u (3,) normalised (no checks: the callers pass non-zero directions)."""
    u = np.asarray(u, float)
    return u / math.sqrt(float(u @ u))


@dataclass
class SearchState:
    """What a search did (for tests and logs)."""

    mode: str = DESCEND
    d: float = 1.0
    cases: list[int] = field(default_factory=list)
    terminated: bool = False
    iterations: int = 0
    q3_top: float = 0.0
    reversed_case5: bool = False
    accepted: int = 0
    flipped: bool = False
    bound_goal: _Eval | None = None


class _Evaluator:
    """Mass, bound violation, kernel and drift correction at one configuration."""

    def __init__(
        self,
        robot: RobotModel,
        task_frame: str,
        poi_frame: str,
        rm: ReflectedMass,
        cfg: SearchConfig,
    ):
        self.robot, self.rm, self.cfg = robot, rm, cfg
        self.model = robot.model
        self.data = self.model.createData()
        self.fid = robot.frame_id(task_frame)
        self.poi_fid = robot.frame_id(poi_frame)
        margin = np.broadcast_to(np.asarray(cfg.margin, float), (robot.n,)).copy()
        if np.ndim(cfg.margin) == 0:  # prismatic joints: twice the margin, in metres
            for k in range(robot.n):
                if robot.joint_kind(k) == "prismatic":
                    margin[k] = 2.0 * float(cfg.margin)
        self.zero = np.zeros(robot.n)
        self._target: pin.SE3 | None = None  # cached translation / rotation of the target
        self._tp = np.zeros(3)
        self._tR = np.eye(3)
        self.set_bounds(robot.limits.q_min + margin, robot.limits.q_max - margin)

    def set_bounds(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """Override the conservative bounds (tests construct Fig. 3 situations with this)."""
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self._mid, self._half = 0.5 * (self.lo + self.hi), 0.5 * (self.hi - self.lo)

    def violation(self, q: np.ndarray) -> float:
        """Σ_k distance of q_k outside [lo_k, hi_k] (0 inside) [rad | m]."""
        x = np.abs(q - self._mid)
        x -= self._half
        if x.max() <= 0.0:
            return 0.0
        return float(x[x > 0].sum())

    def pose_error(self, target: pin.SE3) -> np.ndarray:
        """e_x (6,) of the frame placement last computed (data.oMf) w.r.t. ``target`` (its
        translation and rotation are cached per object: do not modify a target in place)."""
        if target is not self._target:  # the reference kept in _target prevents id reuse
            self._target, self._tp, self._tR = target, target.translation, target.rotation
        oMf = self.data.oMf[self.fid]
        e = np.empty(6)
        e[:3] = self._tp - oMf.translation
        e[3:] = pin.log3(self._tR @ oMf.rotation.T)
        return e

    def mass_at(self, q: np.ndarray, u: np.ndarray) -> float:
        Jv = pin.computeFrameJacobian(self.model, self.data, q, self.poi_fid, LWA)[:3]
        return self.mass(q, Jv, u)

    def jac_pose(self, q: np.ndarray, target: pin.SE3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Task Jacobian J (6, n) (a new array), pose error e (6,) and the POI's Jv (3, n)."""
        model, data = self.model, self.data
        J = pin.computeFrameJacobian(model, data, q, self.fid, LWA)  # also sets oMf[fid]
        e = self.pose_error(target)
        if self.poi_fid == self.fid:
            return J, e, J[:3]
        return J, e, pin.computeFrameJacobian(model, data, q, self.poi_fid, LWA)[:3]

    def mass(self, q: np.ndarray, Jv: np.ndarray, u: np.ndarray) -> float:
        f = u @ Jv
        y = pin.aba(self.rm.model, self.rm.data, q, self.zero, f)
        return 1.0 / float(f @ y)


class GoalSearch:
    """Goal search along a 1-D self-motion (eq. 13-15, the five cases of Fig. 3).

    Args:
        robot: the controller's model (one redundant DOF for a 6-D task).
        task_frame: frame whose pose is held.
        poi_frame: frame of the reflected mass.
        rm: reflected-mass evaluator.
        cfg: settings.
        coordinate: joint index of q3 (default: the third joint).
    """

    def __init__(
        self,
        robot: RobotModel,
        task_frame: str,
        poi_frame: str,
        rm: ReflectedMass,
        cfg: SearchConfig | None = None,
        coordinate: int = 2,
    ):
        self.cfg = cfg or SearchConfig()
        self.ev = _Evaluator(robot, task_frame, poi_frame, rm, self.cfg)
        self.robot, self.rm, self.coordinate = robot, rm, coordinate
        self.state = SearchState()
        self.cur: _Eval | None = None
        self.goal: np.ndarray | None = None
        self.goal_mass = math.nan
        self.u = np.array([0.0, 0.0, -1.0])
        self._others = np.array([k for k in range(robot.n) if k != coordinate])

    def __repr__(self) -> str:
        return (
            f"GoalSearch({self.robot.name!r}, step={self.cfg.step}, "
            f"max_iter={self.cfg.max_iter}, mode={self.state.mode}, "
            f"cases={self.state.cases})"
        )

    # -------------------------------------------------------------------- evaluation
    def _evaluate(self, q: np.ndarray, target: pin.SE3) -> _Eval:
        return self._finish(q, *self._probe(q), target)

    def _probe(self, q: np.ndarray) -> tuple[np.ndarray, float, float]:
        """Task Jacobian (6, n), m_u [kg] and bound violation at q (the cheap part of an
        evaluation; :meth:`_finish` completes it while ev.data still holds q's kinematics)."""
        ev = self.ev
        J = pin.computeFrameJacobian(ev.model, ev.data, q, ev.fid, LWA)  # sets oMf[fid]
        if ev.poi_fid == ev.fid:
            Jv = J[:3]
        else:
            Jv = pin.computeFrameJacobian(ev.model, ev.data, q, ev.poi_fid, LWA)[:3]
        return J, ev.mass(q, Jv, self.u), ev.violation(q)

    def _finish(
        self, q: np.ndarray, J: np.ndarray, m: float, viol: float, target: pin.SE3
    ) -> _Eval:
        """Kernel vector, drift correction and J⁺ at the q just probed."""
        e = self.ev.pose_error(target)
        w_prev = self.cur.w if self.cur is not None else None
        w, corr, Jpinv = _kernel_and_correction(J, e, self.coordinate, self._others, w_prev)
        return _Eval(q, m, viol, w, self.cfg.gain * corr, float(q[self.coordinate]), Jpinv)

    def _retarget(self, ev: _Eval, target: pin.SE3) -> _Eval:
        """Move an iterate onto the self-motion of a new task pose (one drift-correction step
        with its stored J⁺) and re-evaluate its mass there; w is kept (it changes little over
        one control period) and recomputed by the next step."""
        q = ev.q + ev.corr
        pin.framesForwardKinematics(self.ev.model, self.ev.data, q)
        e = self.ev.pose_error(target)
        assert ev.Jpinv is not None
        q = q + self.cfg.gain * (ev.Jpinv @ e)
        m = self.ev.mass_at(q, self.u)
        zero = self.ev.zero  # never written to
        return _Eval(q, m, self.ev.violation(q), ev.w, zero, float(q[self.coordinate]), ev.Jpinv)

    def _step_from(self, ev: _Eval, d: float, target: pin.SE3) -> _Eval:
        return self._evaluate(ev.q + d * self.cfg.step * ev.w + ev.corr, target)

    def _descent_direction(self, q: np.ndarray, w: np.ndarray) -> float:
        _, g = self.rm.mass_and_gradient_unchecked(q, self.ev.poi_fid, self.u)
        dm = float(g @ w)
        return -1.0 if dm > 0 else 1.0

    # ------------------------------------------------------------------------ public
    def restart(self, q: np.ndarray, u: np.ndarray, target: pin.SE3) -> None:
        """Start a new search from the current configuration q (n,) for direction u (3,)."""
        self.u = _unit3(u)
        st = self.state = SearchState()
        ev = self._evaluate(np.asarray(q, float).copy(), target)
        st.iterations += 1
        d0 = self._descent_direction(ev.q, ev.w)
        st.q3_top = ev.q3
        if ev.viol > 0:
            trial = ev.q + d0 * self.cfg.step * ev.w
            if self.ev.violation(trial) > ev.viol:
                st.mode, st.d = RETURN, -d0
                st.cases.append(3)
            else:
                st.mode, st.d = DESCEND, d0
                st.cases.append(4)
        else:
            st.mode, st.d = DESCEND, d0
        self.cur = ev
        self._set_goal(ev)

    def _set_goal(self, ev: _Eval) -> None:
        self.goal = ev.q + ev.corr  # the iterate with its drift correction applied
        self.goal_mass = ev.m

    def _terminate(self, goal: _Eval, case: int | None) -> None:
        st = self.state
        if case is not None:
            st.cases.append(case)
        st.terminated = True
        st.mode = TRACK
        self.cur = goal
        self._set_goal(goal)

    def iterate(
        self,
        target: pin.SE3,
        u: np.ndarray | None = None,
        max_iter: int | None = None,
        track_probes: int = 1,
    ) -> np.ndarray:
        """Run up to ``max_iter`` iterations toward the goal for the task pose ``target``;
        once terminated, up to ``track_probes`` tracking probes instead.

        Returns:
            the current goal q* (n,).
        """
        if self.cur is None:
            raise RuntimeError("GoalSearch.iterate before restart")
        if u is not None:
            self.u = _unit3(u)
        budget = self.cfg.max_iter if max_iter is None else max_iter
        st = self.state
        # drift-correct the current iterate to this cycle's pose (cheap: no new kernel)
        self.cur = self._retarget(self.cur, target)
        if st.mode == TRACK:
            self._track(target, track_probes if budget > 0 else 0)
            return self.goal  # type: ignore[return-value]
        while budget > 0 and not st.terminated:
            budget -= 1
            st.iterations += 1
            self._one(target)
            if st.iterations > self.cfg.max_total and not st.terminated:
                self._terminate(self.cur, None)
        return self.goal  # type: ignore[return-value]

    def _track(self, target: pin.SE3, probes: int) -> None:
        """After termination: up to ``probes`` probe steps in the last direction; move if the
        mass drops without violating the bounds further, else probe the other way next (the
        goal follows the minimum as the task pose moves); stops early when both directions
        fail."""
        assert self.cur is not None
        self._set_goal(self.cur)
        failed = 0
        for _ in range(probes):
            cur = self.cur
            self.state.iterations += 1
            if cur.viol > 0:
                # the moving task pose carried the goal outside the conservative bounds: step
                # back inside along the self-motion, whatever the mass does (as in case 3)
                gv = (cur.q > self.ev.hi).astype(float) - (cur.q < self.ev.lo).astype(float)
                d_in = -1.0 if float(gv @ cur.w) > 0 else 1.0
                self.cur = self._step_from(cur, d_in, target)
                self._set_goal(self.cur)
                continue
            d = self.state.d
            # the probe is mostly rejected: complete its evaluation only on acceptance
            q = cur.q + d * self.cfg.step * cur.w + cur.corr
            J, m, viol = self._probe(q)
            if m < cur.m and viol <= cur.viol + 1e-12:
                self.cur = self._finish(q, J, m, viol, target)
                self._set_goal(self.cur)
                failed = 0
            else:
                self.state.d = -d
                failed += 1
                if failed == 2:
                    return

    def _one(self, target: pin.SE3) -> None:
        st, cur = self.state, self.cur
        assert cur is not None
        nxt = self._step_from(cur, st.d, target)
        worse_bounds = nxt.viol > cur.viol + 1e-12
        if st.mode == DESCEND:
            if worse_bounds:
                near_max = abs(nxt.q3 - st.q3_top) < self.cfg.dq_max
                if near_max and not st.reversed_case5:
                    st.cases.append(5)
                    st.bound_goal = cur
                    st.mode, st.d, st.reversed_case5 = PASS_MAX, -st.d, True
                    return
                if st.bound_goal is not None and st.bound_goal.m < cur.m:
                    self._terminate(st.bound_goal, 2)
                else:
                    self._terminate(cur, 2)
                return
            rise = nxt.m > cur.m * (1.0 + self.cfg.flat)
            if rise and st.accepted == 0 and not st.flipped:
                # the first step climbs: the start sits at (or just past) a maximum and the
                # gradient sign was not informative; descend the other way
                st.d, st.flipped = -st.d, True
                return
            if rise and cur.viol == 0:
                self._terminate(cur, 1 if not st.cases or st.cases[-1] != 2 else None)
                return
            # (a rise outside the bounds, case 4: keep going inward)
            self.cur = nxt
            st.accepted += 1
            self._set_goal(nxt)
            return
        if st.mode == RETURN:
            self.cur = nxt
            if nxt.viol == 0:
                st.bound_goal = nxt
                st.mode = PROBE_MAX
                st.q3_top = nxt.q3
                self._set_goal(nxt)
            return
        if st.mode == PROBE_MAX:
            if worse_bounds or abs(nxt.q3 - st.bound_goal.q3) > self.cfg.dq_max:  # type: ignore[union-attr]
                self._terminate(st.bound_goal, None)  # type: ignore[arg-type]
                return
            if nxt.m < cur.m:  # passed a local maximum close to the bound: case 5
                st.cases.append(5)
                st.mode, st.reversed_case5, st.flipped = DESCEND, True, True
                st.q3_top = cur.q3
            self.cur = nxt
            return
        if st.mode == PASS_MAX:
            if worse_bounds:
                best = (
                    st.bound_goal if st.bound_goal is not None and st.bound_goal.m <= cur.m else cur
                )
                self._terminate(best, 2)
                return
            if nxt.m < cur.m:
                st.mode, st.flipped = DESCEND, True
                st.q3_top = cur.q3
            self.cur = nxt
            return


@dataclass
class _Point2D:
    """A 2-D search iterate's evaluation: m_u [kg], drift correction (n,), bound violation;
    with ``full``: ∇m_u (n,) and the null-space pair w, w⊥ (n,) (None otherwise)."""

    m: float
    corr: np.ndarray
    viol: float
    g: np.ndarray | None = None
    w: np.ndarray | None = None
    wp: np.ndarray | None = None


class GoalSearch2D:
    """Iterative gradient descent on the 2-D self-motion manifold of an 8-DOF robot (sec. V).

    Args: as :class:`GoalSearch`; ``axis`` is the index of the linear axis.

    Each cycle evaluates the current iterate (mass, gradient, w, w⊥, drift correction) and
    tries up to ``max_iter − 1`` steps; the gradient and the pair of an accepted iterate are
    computed only where a further step of the same cycle uses them (the next cycle
    re-evaluates the iterate at its new task pose anyway), which saves one gradient and one
    null-space pair per cycle with the default ``max_iter = 2`` and changes no result.
    """

    def __init__(
        self,
        robot: RobotModel,
        task_frame: str,
        poi_frame: str,
        rm: ReflectedMass,
        cfg: SearchConfig | None = None,
        axis: int = 0,
    ):
        self.cfg = cfg or SearchConfig(step=0.01)
        self.ev = _Evaluator(robot, task_frame, poi_frame, rm, self.cfg)
        self.robot, self.rm, self.axis = robot, rm, axis
        arm = [k for k in range(robot.n) if k != axis]
        self._coordinate = arm[2]  # the arm's q3: parametrises the arm's self-motion
        self._others = np.array([k for k in arm if k != self._coordinate])
        self.q: np.ndarray | None = None
        self.goal: np.ndarray | None = None
        self.goal_mass = math.nan
        self.h = self.cfg.step
        self.u = np.array([0.0, 1.0, 0.0])
        self.state = SearchState()

    def __repr__(self) -> str:
        return f"GoalSearch2D({self.robot.name!r}, step={self.cfg.step}, h={self.h:.3g})"

    def restart(self, q: np.ndarray, u: np.ndarray, target: pin.SE3) -> None:
        self.u = _unit3(u)
        self.q = np.asarray(q, float).copy()
        self.h = self.cfg.step
        self.state = SearchState()
        self.goal, self.goal_mass = self.q.copy(), math.nan

    def _eval(
        self, q: np.ndarray, target: pin.SE3, full: bool, viol: float | None = None
    ) -> _Point2D:
        """Evaluate q (n,) at the task pose ``target``; ``full``: with gradient and pair."""
        J, e, Jv = self.ev.jac_pose(q, target)
        viol = self.ev.violation(q) if viol is None else viol
        if not full:
            corr = self.cfg.gain * _correction(J, e)
            return _Point2D(self.ev.mass(q, Jv, self.u), corr, viol)
        w, w_perp, corr = _pair_and_correction(J, e, self.axis, self._coordinate, self._others)
        m, g = self.rm.mass_and_gradient_unchecked(q, self.ev.poi_fid, self.u)
        return _Point2D(m, self.cfg.gain * corr, viol, g, w, w_perp)

    def iterate(
        self, target: pin.SE3, u: np.ndarray | None = None, max_iter: int | None = None
    ) -> np.ndarray:
        if self.q is None:
            raise RuntimeError("GoalSearch2D.iterate before restart")
        if u is not None:
            self.u = _unit3(u)
        budget = self.cfg.max_iter if max_iter is None else max_iter
        q = self.q
        # invariant: p is a full evaluation whenever another iteration follows
        p = self._eval(q, target, full=budget > 1)
        self.goal, self.goal_mass = q.copy(), p.m
        for k in range(budget - 1):
            more = k < budget - 2  # another iteration follows this one
            self.state.iterations += 1
            g, w, wp = p.g, p.w, p.wp
            assert g is not None and w is not None and wp is not None
            if p.viol > 0:
                # the task pose moved the goal outside the conservative bounds: step back
                # inside along the null-space direction that reduces the violation (case 3
                # of Fig. 3 in two dimensions), whatever the mass does
                gv = (q > self.ev.hi).astype(float) - (q < self.ev.lo).astype(float)
                a, b = float(gv @ w), float(gv @ wp)
                nv = math.hypot(a, b)
                if nv > 1e-12:
                    if 3 not in self.state.cases:
                        self.state.cases.append(3)
                    q = q - self.cfg.step * (a * w + b * wp) / nv + p.corr
                    p = self._eval(q, target, more)
                    continue
            gw, gp = float(g @ w), float(g @ wp)
            norm = math.hypot(gw, gp)
            if norm < 1e-12:
                break
            cand = (
                -(gw * w + gp * wp) / norm,
                -math.copysign(1.0, gw) * w,
                -math.copysign(1.0, gp) * wp,
            )
            for dirn in cand:
                q_try = q + self.h * dirn + p.corr
                v_try = self.ev.violation(q_try)
                if v_try > p.viol + 1e-12:
                    continue
                p_try = self._eval(q_try, target, more, v_try)
                if p_try.m < p.m:
                    q, p = q_try, p_try
                    self.h = min(self.h * 1.5, self.cfg.step)
                else:
                    self.h = max(self.h * 0.5, self.cfg.step_min)
                break
            else:
                if 2 not in self.state.cases:
                    self.state.cases.append(2)
        self.q = q + p.corr
        self.goal, self.goal_mass = q + p.corr, p.m
        return self.goal


def _kernel_and_correction(
    J: np.ndarray,
    e: np.ndarray,
    coordinate: int,
    others: np.ndarray,
    w_prev: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit kernel vector w of a 6×7 J with w[coordinate] > 0, J⁺ e and J⁺ = Jᵀ (J Jᵀ)⁻¹ (7, 6).

    Fast paths instead of an SVD (numpy's LAPACK wrappers cost ~6-15 µs per call, scipy's raw
    LAPACK ~1 µs, pinocchio's kinematics ~1 µs): J⁺ from a Cholesky factor of J Jᵀ; with the
    previous iterate's kernel vector, w = (I − J⁺J) w_prev; without it, w = [−J_o⁻¹ J_c; 1]
    normalised (J_c the coordinate's column, J_o the others: q3 parametrises the self-motion,
    so J_o is regular wherever the paper's parametrisation holds). Falls back to the SVD where
    these are ill-conditioned.
    """
    Jpinv = _pinv(J)
    if w_prev is not None and Jpinv is not None:
        w = w_prev - Jpinv @ (J @ w_prev)
        nw = math.sqrt(float(w @ w))
        if nw > 0.5 and w[coordinate] > 0:
            return w / nw, Jpinv @ e, Jpinv
    if Jpinv is not None:
        x = _solve6(J[:, others], J[:, coordinate])
        if x is not None:
            w = np.empty(J.shape[1])
            w[others] = -x
            w[coordinate] = 1.0
            w /= math.sqrt(float(w @ w))
            return w, Jpinv @ e, Jpinv
    U, s, Vt = np.linalg.svd(J)
    if s[-1] < 1e-9 * s[0]:
        raise SingularityError("goal search: task Jacobian is singular")
    w = Vt[-1]
    if w[coordinate] < 0:
        w = -w
    Jpinv = Vt[:6].T @ (U.T / s[:, None])
    return w, Jpinv @ e, Jpinv


def _pinv(J: np.ndarray) -> np.ndarray | None:
    """J⁺ = Jᵀ (J Jᵀ)⁻¹ (n, 6) of a 6×n J via a Cholesky factor; None if J Jᵀ is not PD."""
    c, info = dpotrf(J @ J.T)
    if info != 0:
        return None
    return dpotrs(c, J)[0].T


def _solve6(A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """A⁻¹ b (6,) for a 6×6 A; None where A is singular or the solution is huge."""
    x, info = dgesv(A, b)[2:]
    if info != 0 or not math.isfinite(float(x @ x)) or float(x @ x) >= 1e8:
        return None
    return x


def _correction(J: np.ndarray, e: np.ndarray) -> np.ndarray:
    """J⁺ e (n,) for a 6×n J (Cholesky of J Jᵀ; SVD where that fails)."""
    c, info = dpotrf(J @ J.T)
    if info == 0:
        return J.T @ dpotrs(c, e)[0]
    U, s, Vt = np.linalg.svd(J)
    if s[-1] < 1e-9 * s[0]:
        raise SingularityError("goal search: task Jacobian is singular")
    return Vt[:6].T @ ((U.T @ e) / s)


def _pair_and_correction(
    J: np.ndarray, e: np.ndarray, axis: int, coordinate: int, others: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """w, w⊥ of eq. 16 (as :func:`safemotion.selfmotion.null_space_pair`, w up to its sign,
    which the 2-D search does not use) and J⁺ e for the 6×8 J.

    ker(J) is spanned by w (the arm's kernel vector, axis at rest: w = [0; −J_o⁻¹ J_c; 1]
    normalised, J_o the columns other than the axis and q3) and w⊥, the part of
    (I − J⁺J) e_axis orthogonal to w (the unit vector of ker(J) ⊥ w, w⊥[axis] > 0): the same
    pair as from the SVD (eq. 16), from one Cholesky and one 6×6 LU (~4× cheaper). Falls back
    to the SVD where these are ill-conditioned.
    """
    Jpinv = _pinv(J)
    x = _solve6(J[:, others], J[:, coordinate]) if Jpinv is not None else None
    if Jpinv is not None and x is not None:
        w = np.zeros(J.shape[1])
        w[others] = -x
        w[coordinate] = 1.0
        w /= math.sqrt(float(w @ w))
        w_perp = -(Jpinv @ J[:, axis])
        w_perp[axis] += 1.0
        w_perp -= float(w_perp @ w) * w
        nwp = math.sqrt(float(w_perp @ w_perp))
        if nwp > 1e-6:
            w_perp /= nwp
            if w_perp[axis] < 0:
                w_perp = -w_perp
            return w, w_perp, Jpinv @ e
    U, s, Vt = np.linalg.svd(J)
    if s[-1] < 1e-9 * s[0]:
        raise SingularityError("goal search: task Jacobian is singular")
    v21, v22 = Vt[-2], Vt[-1]
    if abs(v22[axis]) < 1e-12:
        w, other = v22, v21
    else:
        w, other = v21 - v21[axis] / v22[axis] * v22, v22
    w = w / math.sqrt(float(w @ w))
    w_perp = other - (other @ w) * w
    w_perp = w_perp / math.sqrt(float(w_perp @ w_perp))
    if w_perp[axis] < 0:
        w_perp = -w_perp
    return w, w_perp, Vt[:6].T @ ((U.T @ e) / s)


class MassMinimizer:
    """Null-space torque τ0 (unprojected) of the gradient or the attractive-potential scheme.

    Args:
        robot: the controller's model.
        task_frame: the task frame; poi_frame: the POI whose mass is minimised.
        rm: reflected-mass evaluator.
        variant: ``"potential"`` (eq. 9-11) or ``"gradient"`` (eq. 7-8).
        k_potential: K = k_potential · diag(M(q_0)) [1/s²] (scalar or (n,)).
        d_potential: damping D = d_potential · diag(M(q_0)) [1/s] (0: none).
        k_gradient: k of eq. 7 [N m per kg/rad].
        d_gradient: joint damping of the gradient scheme, · diag(M(q_0)) [1/s].
        search: goal-search settings.
        v_fraction: the attractive torque K (q* − q) (gradient scheme: −k ∇m_u) is saturated
            (see :meth:`torque`) where a joint's exceeds D · v_fraction · v_max,
            so that the null-space motion settles at no more than that fraction of the joint
            velocity limits when the goal is far (a goal 1.5 rad away would otherwise drive the
            elbow far beyond v_max); None: no saturation.

    K and D are constant diagonal matrices (eq. 10); they are scaled once, at the first
    restart, by the diagonal of the mass matrix there, so that one gain gives the same
    bandwidth on the heavy shoulder and the light wrist joints (a constant torque gain that
    suits the shoulder makes the 1 ms loop unstable on joint 7).
    """

    def __init__(
        self,
        robot: RobotModel,
        task_frame: str,
        poi_frame: str,
        rm: ReflectedMass,
        variant: str = "potential",
        k_potential: float | np.ndarray = 64.0,
        d_potential: float | np.ndarray = 16.0,
        k_gradient: float = 20.0,
        d_gradient: float | np.ndarray = 10.0,
        search: SearchConfig | None = None,
        v_fraction: float | None = 0.5,
    ):
        if variant not in ("potential", "gradient"):
            from safemotion.exceptions import unknown_choice

            raise ValueError(
                unknown_choice("mass-minimisation variant", variant, ["potential", "gradient"])
            )
        self.robot, self.rm, self.variant = robot, rm, variant
        self.poi_fid = robot.frame_id(poi_frame)
        self.k_rate = np.broadcast_to(np.asarray(k_potential, float), (robot.n,)).copy()
        self.d_rate = np.broadcast_to(np.asarray(d_potential, float), (robot.n,)).copy()
        self.k_gradient = float(k_gradient)
        self.dg_rate = np.broadcast_to(np.asarray(d_gradient, float), (robot.n,)).copy()
        self.K: np.ndarray | None = None
        self.v_lim = None if v_fraction is None else v_fraction * robot.limits.v_max
        self.D = self.D_grad = np.zeros(robot.n)
        self._cap: np.ndarray | None = None  # D · v_lim, the clip of the spring [N m | N]
        redundancy = robot.n - 6
        self.search: GoalSearch | GoalSearch2D | None = None
        if variant == "potential":
            if redundancy == 1:
                self.search = GoalSearch(robot, task_frame, poi_frame, rm, search)
            elif redundancy == 2:
                self.search = GoalSearch2D(robot, task_frame, poi_frame, rm, search)
            else:
                raise ValueError(f"goal search needs 1 or 2 redundant DOF, robot has {redundancy}")
        self.m_u = math.nan
        self.period = max(1, int((search or SearchConfig()).period))
        self._since_update = self.period  # cycles since the last goal-search update
        self._goal: np.ndarray | None = None

    def __repr__(self) -> str:
        return f"MassMinimizer({self.robot.name!r}, variant={self.variant!r}, {self.search!r})"

    def restart(self, q: np.ndarray, u: np.ndarray, target: pin.SE3) -> None:
        if self.K is None:
            self._scale(q)
        if self.search is not None:
            self.search.restart(q, u, target)
        self._since_update = self.period  # update at the next cycle

    def _scale(self, q: np.ndarray) -> None:
        m = np.diag(self.robot.mass_matrix(q))
        self.K = self.k_rate * m
        self.D = self.d_rate * m
        self.D_grad = self.dg_rate * m
        self._cap = None if self.v_lim is None else self.D * self.v_lim

    def torque(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        u: np.ndarray,
        target: pin.SE3,
        project: Callable[[np.ndarray], np.ndarray],
    ) -> np.ndarray:
        """Projected null-space torque Nᵀ τ0 (n,) for direction u (3,, unit) at the task pose
        ``target``; ``project`` is Nᵀ (:meth:`qpctrl.local.impedance.TaskTerms.project`).

        Saturation (``v_fraction``), so that the null-space motion stays below that fraction
        of the joint velocity limits: the spring K (q* − q) is clipped per joint at
        D · v_fraction · v_max (each joint's spring saturates; q* lies on the self-motion, so
        the spring is mostly a null-space torque anyway); the gradient torque is projected
        first and then scaled down uniformly where a joint's exceeds that bound -- scaling keeps
        it in the range of Nᵀ, whereas a per-joint clip of −k ∇m_u (whose task-space part is
        large) would change its null-space part and push the robot off an extremum by itself.
        """
        if self.K is None:
            self._scale(q)
        assert self.K is not None
        if self.variant == "gradient":
            m, g = self.rm.mass_and_gradient_unchecked(q, self.poi_fid, u)
            self.m_u = m
            push = _saturate(project(-self.k_gradient * g), self.D_grad, self.v_lim)
            return push - project(self.D_grad * qd)
        assert self.search is not None
        goal = self._goal
        search = self.search
        searching = isinstance(search, GoalSearch) and not search.state.terminated
        if goal is None or searching or self._since_update >= self.period:
            if isinstance(search, GoalSearch):  # tracking: the probes of the held cycles too
                goal = self._goal = search.iterate(target, u, track_probes=self.period)
            else:
                goal = self._goal = search.iterate(target, u)
            self.m_u = search.goal_mass
            self._since_update = 0
        self._since_update += 1
        pull = self.K * (goal - q)
        cap = self._cap
        if cap is not None:
            pull = np.minimum(np.maximum(pull, -cap), cap)
        return project(pull - self.D * qd)


def _saturate(tau: np.ndarray, D: np.ndarray, v_lim: np.ndarray | None) -> np.ndarray:
    """Scale τ uniformly so that |τ_k| <= D_k v_lim_k for every joint (direction kept: a
    per-joint clip would change the torque's null-space component)."""
    if v_lim is None:
        return tau
    cap = D * v_lim
    ratio = float(np.max(np.abs(tau) / np.maximum(cap, 1e-12)))
    return tau / ratio if ratio > 1.0 else tau
