"""Null-space reflected-mass minimisation (paper 1, sec. III and V).

Two torque schemes, both added to τ_prim through the dynamically consistent projector
``Nᵀ = I − Jᵀ (J^{M+})ᵀ`` (:meth:`qpctrl.impedance.TaskTerms.project`):

* **gradient** (eq. 7-8): ``τ0 = −k ∇m_u(q)``; the analytic gradient of
  :meth:`~safemotion.reflected_mass.ReflectedMass.mass_and_gradient_unchecked`. Near an
  extremum the gradient vanishes, and link-side friction holds the robot there (the paper's
  observation; :mod:`qpctrl.sim` ``friction`` shows it).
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
minimum as the pose moves: each cycle probes one step (alternating the direction after a
failed probe) and moves if the mass drops without a bound being violated further; a goal that
the moving pose carried outside the bounds steps back inside first. The search is restarted
(from the current q) when the direction u changes to a new segment.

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
    """

    step: float = 0.01
    max_iter: int = 2
    margin: float | np.ndarray = 0.15
    dq_max: float = 0.3
    gain: float = 1.0
    step_min: float = 0.002
    max_total: int = 5000
    flat: float = 1e-5


@dataclass
class _Eval:
    q: np.ndarray
    m: float
    viol: float
    w: np.ndarray
    corr: np.ndarray
    q3: float
    J: np.ndarray | None = None
    Ainv: np.ndarray | None = None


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
        """e_x of the frame placement last computed (data.oMf) w.r.t. ``target``."""
        oMf = self.data.oMf[self.fid]
        return np.concatenate(
            (target.translation - oMf.translation, pin.log3(target.rotation @ oMf.rotation.T))
        )

    def mass_at(self, q: np.ndarray, u: np.ndarray) -> float:
        Jv = pin.computeFrameJacobian(self.model, self.data, q, self.poi_fid, LWA)[:3]
        return self.mass(q, Jv, u)

    def jac_pose(self, q: np.ndarray, target: pin.SE3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        model, data = self.model, self.data
        J = pin.computeFrameJacobian(model, data, q, self.fid, LWA)  # also sets oMf[fid]
        oMf = data.oMf[self.fid]
        e = np.concatenate(
            (target.translation - oMf.translation, pin.log3(target.rotation @ oMf.rotation.T))
        )
        if self.poi_fid == self.fid:
            return J, e, J[:3]
        J = J.copy()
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
        J, e, Jv = self.ev.jac_pose(q, target)
        w_prev = self.cur.w if self.cur is not None else None
        J = J.copy()
        w, corr, Ainv = _kernel_and_correction(J, e, self.coordinate, self._others, w_prev)
        m = self.ev.mass(q, Jv, self.u)
        return _Eval(
            q, m, self.ev.violation(q), w, self.cfg.gain * corr, float(q[self.coordinate]), J, Ainv
        )

    def _retarget(self, ev: _Eval, target: pin.SE3) -> _Eval:
        """Move an iterate onto the self-motion of a new task pose (one drift-correction step
        with its stored J, (J Jᵀ)⁻¹) and re-evaluate its mass there; w is kept (it changes
        little over one control period) and recomputed by the next step."""
        q = ev.q + ev.corr
        pin.framesForwardKinematics(self.ev.model, self.ev.data, q)
        e = self.ev.pose_error(target)
        assert ev.J is not None and ev.Ainv is not None
        q = q + self.cfg.gain * (ev.J.T @ (ev.Ainv @ e))
        m = self.ev.mass_at(q, self.u)
        return _Eval(
            q,
            m,
            self.ev.violation(q),
            ev.w,
            np.zeros_like(q),
            float(q[self.coordinate]),
            ev.J,
            ev.Ainv,
        )

    def _step_from(self, ev: _Eval, d: float, target: pin.SE3) -> _Eval:
        return self._evaluate(ev.q + d * self.cfg.step * ev.w + ev.corr, target)

    def _descent_direction(self, q: np.ndarray, w: np.ndarray) -> float:
        _, g = self.rm.mass_and_gradient_unchecked(q, self.ev.poi_fid, self.u)
        dm = float(g @ w)
        return -1.0 if dm > 0 else 1.0

    # ------------------------------------------------------------------------ public
    def restart(self, q: np.ndarray, u: np.ndarray, target: pin.SE3) -> None:
        """Start a new search from the current configuration q (n,) for direction u (3,)."""
        self.u = np.asarray(u, float) / np.linalg.norm(u)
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
        self, target: pin.SE3, u: np.ndarray | None = None, max_iter: int | None = None
    ) -> np.ndarray:
        """Run up to ``max_iter`` iterations toward the goal for the task pose ``target``.

        Returns:
            the current goal q* (n,).
        """
        if self.cur is None:
            raise RuntimeError("GoalSearch.iterate before restart")
        if u is not None:
            self.u = np.asarray(u, float) / np.linalg.norm(u)
        budget = self.cfg.max_iter if max_iter is None else max_iter
        st = self.state
        # drift-correct the current iterate to this cycle's pose (cheap: no new kernel)
        self.cur = self._retarget(self.cur, target)
        if st.mode == TRACK:
            self._track(target, budget)
            return self.goal  # type: ignore[return-value]
        while budget > 0 and not st.terminated:
            budget -= 1
            st.iterations += 1
            self._one(target)
            if st.iterations > self.cfg.max_total and not st.terminated:
                self._terminate(self.cur, None)
        return self.goal  # type: ignore[return-value]

    def _track(self, target: pin.SE3, budget: int) -> None:
        """After termination: one probe step per cycle in the last direction; move if the
        mass drops without violating the bounds further, else probe the other way next
        cycle (the goal follows the minimum as the task pose moves)."""
        cur = self.cur
        assert cur is not None
        self._set_goal(cur)
        if budget <= 0:
            return
        self.state.iterations += 1
        if cur.viol > 0:
            # the moving task pose carried the goal outside the conservative bounds: step
            # back inside along the self-motion, whatever the mass does (as in case 3)
            gv = (cur.q > self.ev.hi).astype(float) - (cur.q < self.ev.lo).astype(float)
            d_in = -1.0 if float(gv @ cur.w) > 0 else 1.0
            self.cur = self._step_from(cur, d_in, target)
            self._set_goal(self.cur)
            return
        d = self.state.d
        nxt = self._step_from(cur, d, target)
        if nxt.m < cur.m and nxt.viol <= cur.viol + 1e-12:
            self.cur = nxt
            self._set_goal(nxt)
        else:
            self.state.d = -d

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


class GoalSearch2D:
    """Iterative gradient descent on the 2-D self-motion manifold of an 8-DOF robot (sec. V).

    Args: as :class:`GoalSearch`; ``axis`` is the index of the linear axis.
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
        self.q: np.ndarray | None = None
        self.goal: np.ndarray | None = None
        self.goal_mass = math.nan
        self.h = self.cfg.step
        self.u = np.array([0.0, 1.0, 0.0])
        self.state = SearchState()

    def __repr__(self) -> str:
        return f"GoalSearch2D({self.robot.name!r}, step={self.cfg.step}, h={self.h:.3g})"

    def restart(self, q: np.ndarray, u: np.ndarray, target: pin.SE3) -> None:
        self.u = np.asarray(u, float) / np.linalg.norm(u)
        self.q = np.asarray(q, float).copy()
        self.h = self.cfg.step
        self.state = SearchState()
        self.goal, self.goal_mass = self.q.copy(), math.nan

    def _eval(
        self, q: np.ndarray, target: pin.SE3
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        J, e, _ = self.ev.jac_pose(q, target)
        w, w_perp, corr = _pair_and_correction(J, e, self.axis)
        corr = self.cfg.gain * corr
        m, g = self.rm.mass_and_gradient_unchecked(q, self.ev.poi_fid, self.u)
        return m, g, w, w_perp, corr, self.ev.violation(q)

    def iterate(
        self, target: pin.SE3, u: np.ndarray | None = None, max_iter: int | None = None
    ) -> np.ndarray:
        if self.q is None:
            raise RuntimeError("GoalSearch2D.iterate before restart")
        if u is not None:
            self.u = np.asarray(u, float) / np.linalg.norm(u)
        budget = self.cfg.max_iter if max_iter is None else max_iter
        q = self.q
        m, g, w, wp, corr, viol = self._eval(q, target)
        self.goal, self.goal_mass = q.copy(), m
        for _ in range(budget - 1):
            self.state.iterations += 1
            if viol > 0:
                # the task pose moved the goal outside the conservative bounds: step back
                # inside along the null-space direction that reduces the violation (case 3
                # of Fig. 3 in two dimensions), whatever the mass does
                gv = (q > self.ev.hi).astype(float) - (q < self.ev.lo).astype(float)
                a, b = float(gv @ w), float(gv @ wp)
                nv = math.hypot(a, b)
                if nv > 1e-12:
                    if 3 not in self.state.cases:
                        self.state.cases.append(3)
                    q = q - self.cfg.step * (a * w + b * wp) / nv + corr
                    m, g, w, wp, corr, viol = self._eval(q, target)
                    continue
            gw, gp = float(g @ w), float(g @ wp)
            norm = math.hypot(gw, gp)
            if norm < 1e-12:
                break
            cand = []
            full = -(gw * w + gp * wp) / norm
            cand.append(full)
            cand.append(-math.copysign(1.0, gw) * w)
            cand.append(-math.copysign(1.0, gp) * wp)
            moved = False
            for dirn in cand:
                q_try = q + self.h * dirn + corr
                v_try = self.ev.violation(q_try)
                if v_try > viol + 1e-12:
                    continue
                m2, g2, w2, wp2, c2, v2 = self._eval(q_try, target)
                if m2 < m:
                    q, m, g, w, wp, corr, viol = q_try, m2, g2, w2, wp2, c2, v2
                    moved = True
                    self.h = min(self.h * 1.5, self.cfg.step)
                else:
                    self.h = max(self.h * 0.5, self.cfg.step_min)
                break
            else:
                if 2 not in self.state.cases:
                    self.state.cases.append(2)
            if not moved:
                continue
        self.q = q + corr
        self.goal, self.goal_mass = q + corr, m
        return self.goal


def _kernel_and_correction(
    J: np.ndarray,
    e: np.ndarray,
    coordinate: int,
    others: np.ndarray,
    w_prev: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit kernel vector w of a 6×7 J with w[coordinate] > 0, J⁺ e and (J Jᵀ)⁻¹.

    Fast paths instead of an SVD (numpy's LAPACK wrappers cost ~6-15 µs per call, pinocchio's
    kinematics ~1 µs): with the previous iterate's kernel vector, one 6×6 solve gives both,
    w = (I − J⁺J) w_prev and J⁺ e = Jᵀ (J Jᵀ)⁻¹ e; without it, w = [−J_o⁻¹ J_c; 1] normalised
    (J_c the coordinate's column, J_o the others: q3 parametrises the self-motion, so J_o is
    regular wherever the paper's parametrisation holds). Falls back to the SVD where these
    are ill-conditioned.
    """
    JT = J.T
    try:
        Ainv = np.linalg.inv(J @ JT)
    except np.linalg.LinAlgError:
        Ainv = None
    if w_prev is not None and Ainv is not None:
        w = w_prev - JT @ (Ainv @ (J @ w_prev))
        nw = math.sqrt(float(w @ w))
        if nw > 0.5 and w[coordinate] > 0:
            return w / nw, JT @ (Ainv @ e), Ainv
    Jo = J[:, others]
    try:
        x = np.linalg.solve(Jo, -J[:, coordinate])
        ok = bool(np.all(np.isfinite(x))) and float(x @ x) < 1e8
    except np.linalg.LinAlgError:
        ok = False
    if ok:
        w = np.empty(J.shape[1])
        w[others] = x
        w[coordinate] = 1.0
        w /= math.sqrt(float(w @ w))
        if Ainv is not None:
            return w, JT @ (Ainv @ e), Ainv
    U, s, Vt = np.linalg.svd(J)
    if s[-1] < 1e-9 * s[0]:
        raise SingularityError("goal search: task Jacobian is singular")
    w = Vt[-1]
    if w[coordinate] < 0:
        w = -w
    Ainv = (U / s**2) @ U.T
    return w, Vt[:6].T @ ((U.T @ e) / s), Ainv


def _pair_and_correction(
    J: np.ndarray, e: np.ndarray, axis: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """w, w⊥ of eq. 16 (as :func:`safemotion.selfmotion.null_space_pair`) and J⁺ e, from one
    SVD of the 6×8 J."""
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

    def __repr__(self) -> str:
        return f"MassMinimizer({self.robot.name!r}, variant={self.variant!r}, {self.search!r})"

    def restart(self, q: np.ndarray, u: np.ndarray, target: pin.SE3) -> None:
        if self.K is None:
            self._scale(q)
        if self.search is not None:
            self.search.restart(q, u, target)

    def _scale(self, q: np.ndarray) -> None:
        m = np.diag(self.robot.mass_matrix(q))
        self.K = self.k_rate * m
        self.D = self.d_rate * m
        self.D_grad = self.dg_rate * m

    def torque(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        u: np.ndarray,
        target: pin.SE3,
        project: Callable[[np.ndarray], np.ndarray],
    ) -> np.ndarray:
        """Projected null-space torque Nᵀ τ0 (n,) for direction u (3,, unit) at the task pose
        ``target``; ``project`` is Nᵀ (:meth:`qpctrl.impedance.TaskTerms.project`).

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
        goal = self.search.iterate(target, u)
        self.m_u = self.search.goal_mass
        pull = self.K * (goal - q)
        if self.v_lim is not None:
            cap = self.D * self.v_lim
            pull = np.clip(pull, -cap, cap)
        return project(pull - self.D * qd)


def _saturate(tau: np.ndarray, D: np.ndarray, v_lim: np.ndarray | None) -> np.ndarray:
    """Scale τ uniformly so that |τ_k| <= D_k v_lim_k for every joint (direction kept: a
    per-joint clip would change the torque's null-space component)."""
    if v_lim is None:
        return tau
    cap = D * v_lim
    ratio = float(np.max(np.abs(tau) / np.maximum(cap, 1e-12)))
    return tau / ratio if ratio > 1.0 else tau
