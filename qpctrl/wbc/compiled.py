"""The QP controller's per-step arithmetic as compiled C (CasADi code generation), called
through ctypes on fixed buffers.

A CasADi ``Function`` called from Python costs ~35 µs of argument conversion, more than the
arithmetic it replaces; the generated C called through ctypes with its argument and result
pointer arrays set once costs ~0.7 µs. Every input is read in place: pinocchio's ``data.M``,
``data.nle``, ``data.J``, ``data.dJ`` and the frame placements are numpy views of fixed
addresses into the controller's ``pin.Data`` (written by ``computeAllTerms`` and
``updateFramePlacements``), the state and the reference row are numpy buffers of the
controller; every output goes straight into the controller's QP arrays.

Two functions per controller (dimensions, gains, POI faces and curves are constants of the
code; the shared library is cached by the hash of its source):

* ``wbc_build``: observer update, the pose error (log3 of the rotation error), the integral,
  the frame Jacobians and drift accelerations (from the world joint Jacobians and their time
  variation), the QP's H, g, bounds, torque rows and one safe-speed row per POI (reflected
  mass by a Cholesky solve of M, exposure, the POI's safety curves), h = nle − d̂, and on
  trocar scenarios the RCM equality rows;
* ``wbc_check``: the independent residual check of a solution and τ = M q̈ + h with its
  limit check, and the observer's memory of the step.

:meth:`QPTrackingController.build_reference` (numpy and pinocchio) is the reference these are
tested against (``tests/test_wbc.py``: 1e-10 on recorded states).
"""

from __future__ import annotations

import ctypes
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
import pinocchio as pin

from safemotion.codegen import compile_library
from safemotion.exceptions import SafemotionError

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController

BIG = 1e20
_P = ctypes.c_void_p


def _compile(functions: list[ca.Function], flags: tuple[str, ...] = ("-O2",)) -> ctypes.PyDLL:
    """The functions as one shared library (``safemotion.codegen``), loaded with ctypes."""
    # PyDLL: the call keeps the GIL (no release/re-acquire around a ~1 µs function)
    return ctypes.PyDLL(compile_library(functions, flags))


class CFunction:
    """A generated CasADi function bound to numpy buffers: ``bind_in``/``bind_out`` set the
    pointer of an argument once (the buffer must stay alive and keep its address);
    ``__call__`` runs it (~0.7 µs of call overhead)."""

    def __init__(self, lib: ctypes.PyDLL, f: ca.Function):
        self.f = f
        self._fn = getattr(lib, f.name())
        self._fn.argtypes = [_P, _P, _P, _P, ctypes.c_int]
        self._fn.restype = ctypes.c_int
        self.arg = (_P * max(f.n_in(), 1))()
        self.res = (_P * max(f.n_out(), 1))()
        self._iw = (ctypes.c_longlong * max(f.sz_iw(), 1))()
        self._w = (ctypes.c_double * max(f.sz_w(), 1))()
        self._keep: dict[tuple[str, int], Any] = {}
        self._ptrs = (
            ctypes.addressof(self.arg),
            ctypes.addressof(self.res),
            ctypes.addressof(self._iw),
            ctypes.addressof(self._w),
        )
        self.index_in = {f.name_in(i): i for i in range(f.n_in())}
        self.index_out = {f.name_out(i): i for i in range(f.n_out())}

    def _check(self, a: np.ndarray, numel: int, name: str, writable: bool) -> None:
        f = self.f.name()
        if a.dtype != np.float64 or a.size != numel:
            raise SafemotionError(f"{f}.{name}: needs {numel} float64, got {a.dtype} {a.shape}")
        # column-major, as CasADi (a symmetric H reads the same either way)
        if not a.flags["F_CONTIGUOUS"] and not (name == "H" and a.flags["C_CONTIGUOUS"]):
            raise SafemotionError(f"{f}.{name}: needs contiguous column-major memory")
        if writable and not a.flags["WRITEABLE"]:
            raise SafemotionError(f"{f}.{name}: needs writable memory")

    def bind_in(self, name: str, a: np.ndarray) -> None:
        i = self.index_in[name]
        self._check(a, self.f.nnz_in(i), name, False)
        self._keep[("in", i)] = a
        self.arg[i] = a.ctypes.data

    def bind_out(self, name: str, a: np.ndarray) -> None:
        i = self.index_out[name]
        self._check(a, self.f.nnz_out(i), name, True)
        self._keep[("out", i)] = a
        self.res[i] = a.ctypes.data

    def address(self, name: str) -> int:
        return int(self.arg[self.index_in[name]] or 0)

    def __call__(self) -> None:
        if self._fn(*self._ptrs, 0):
            raise SafemotionError(f"{self.f.name()} failed")


# ------------------------------------------------------------------------------ symbolic
def _skew(p: ca.SX) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(0, -p[2], p[1]), ca.horzcat(p[2], 0, -p[0]), ca.horzcat(-p[1], p[0], 0)
    )


def _cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.vertcat(
        a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]
    )


def _log3(R: ca.SX) -> ca.SX:
    """so(3) logarithm: θ a with s = vee(R − Rᵀ)/2 = sin θ a, θ = atan2(|s|, (tr R − 1)/2)
    (accurate at small angles, where the tracking errors are; as pinocchio's log3 away from
    θ = π)."""
    s = 0.5 * ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
    ns = ca.sqrt(ca.dot(s, s))
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    theta = ca.atan2(ns, c)
    ratio = ca.if_else(ns > 1e-12, theta / ns, 1.0 + ns * ns / 6.0)
    return ratio * s


def _cholesky_solve(M: ca.SX, rhs: list[ca.SX]) -> list[ca.SX]:
    """M⁻¹ b for each b of rhs (M symmetric positive definite): L Lᵀ = M, once."""
    n = M.shape[0]
    L = [[ca.SX(0)] * n for _ in range(n)]
    for j in range(n):
        d = M[j, j] - sum((L[j][k] * L[j][k] for k in range(j)), ca.SX(0))
        L[j][j] = ca.sqrt(d)
        for i in range(j + 1, n):
            L[i][j] = (M[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0))) / L[j][j]
    out = []
    for b in rhs:
        z = [ca.SX(0)] * n
        for i in range(n):
            z[i] = (b[i] - sum((L[i][k] * z[k] for k in range(i)), ca.SX(0))) / L[i][i]
        y = [ca.SX(0)] * n
        for i in reversed(range(n)):
            y[i] = (z[i] - sum((L[k][i] * y[k] for k in range(i + 1, n)), ca.SX(0))) / L[i][i]
        out.append(ca.vertcat(*y))
    return out


def _support_mask(model: pin.Model, fid: int) -> np.ndarray:
    """Columns (n,) of the joints that move frame ``fid`` (the others are zero in its
    Jacobian)."""
    mask = np.zeros(model.nv, dtype=bool)
    for j in model.supports[model.frames[fid].parentJoint]:
        if j == 0:
            continue
        idx, nv = model.joints[j].idx_v, model.joints[j].nv
        mask[idx : idx + nv] = True
    return mask


def _frame_terms(
    Jw: ca.SX, dJw: ca.SX, qd: ca.SX, p: ca.SX, mask: np.ndarray
) -> tuple[ca.SX, ca.SX]:
    """Frame Jacobian (6, n) LOCAL_WORLD_ALIGNED at the frame origin p and the frame's
    classical drift acceleration J̇ q̇ (6,), from the world joint Jacobians ``data.J`` and
    their time variation ``data.dJ`` (spatial, at the world origin)."""
    n = Jw.shape[1]
    zero = ca.SX.zeros(6, 1)
    Jm = ca.horzcat(*[Jw[:, j] if mask[j] else zero for j in range(n)])
    dJm = ca.horzcat(*[dJw[:, j] if mask[j] else zero for j in range(n)])
    J = ca.vertcat(Jm[:3, :] - _skew(p) @ Jm[3:, :], Jm[3:, :])
    aO = dJm @ qd
    w, vp = J[3:, :] @ qd, J[:3, :] @ qd
    acc = ca.vertcat(aO[:3] - _cross(p, aO[3:]) + _cross(w, vp), aO[3:])
    return J, acc


POI_INFO = 10  # per POI: v (3), m_u, v_safe, active, speed, u (3); then y (n)


def build_functions(ctrl: QPTrackingController) -> tuple[ca.Function, ca.Function]:
    """(wbc_build, wbc_check) for the controller's dimensions, gains and POIs."""
    g_, lim, dt, n = ctrl.gains, ctrl.lim, ctrl.dt, ctrl._n
    model = ctrl.model
    m_in, n_eq, n_poi = n + len(ctrl.rows), ctrl._n_eq, len(ctrl.rows)
    SX = ca.SX
    M, nle = SX.sym("M", n, n), SX.sym("nle", n)
    Jw, dJw = SX.sym("J", 6, n), SX.sym("dJ", 6, n)
    p, R = SX.sym("p", 3), SX.sym("R", 3, 3)
    s = SX.sym("s", 2 * n)
    ref = SX.sym("ref", ctrl._ref_width)
    state = SX.sym("state", n + 6)
    prev = SX.sym("prev", 2 * n + n * n)
    flags = SX.sym("flags", 2)
    p_poi = [SX.sym(f"p{i}", 3) for i in range(n_poi)]
    R_poi = [SX.sym(f"R{i}", 3, 3) for i in range(n_poi)]
    qd = s[n:]
    # observer (``_observe``): d̂ += α (M_prev/dt (q̇ − q̇_prev) + h_prev − τ_prev − d̂), clipped
    d_hat, e_int = state[:n], state[n:]
    M_prev = ca.reshape(prev[n : n + n * n], n, n)
    residual = M_prev @ (qd - prev[:n]) + prev[n + n * n :] - d_hat
    obs_lim = ctrl._obs_lim
    d_new = ca.fmax(ca.fmin(d_hat + ctrl._obs_alpha * residual, obs_lim), -obs_lim)
    d_hat = ca.if_else(flags[0], d_new, d_hat)
    h = nle - d_hat
    # 1. pose task
    J, acc = _frame_terms(Jw, dJw, qd, p, _support_mask(model, ctrl.fid))
    R_ref = ca.reshape(ref[3:12], 3, 3)
    e = ca.vertcat(ref[:3] - p, _log3(R_ref @ R.T))
    clamp = ctrl._i_clamp
    e_int = ca.if_else(flags[1], ca.fmax(ca.fmin(e_int + e * dt, clamp), -clamp), e_int)
    z = ca.vertcat(e, e_int, J @ qd, acc)
    a_w = ca.DM(ctrl._K_ee) @ z + ref[12:18]
    H = g_.w_ee * (J.T @ J) + ca.DM(ctrl._diag)
    grad = J.T @ a_w
    # 2., 4. and the joint bounds
    terms = ca.DM(ctrl._state_map) @ s + ca.DM(ctrl._state_offset)
    grad = grad + terms[:n] + ref[18 : 18 + n]
    X = ca.fmax(ca.fmin(terms[n:], ca.DM(ctrl._x_hi)), ca.DM(ctrl._x_lo))
    ub = ca.fmin(X[:n], X[n : 2 * n])
    lb = ca.fmax(X[2 * n : 3 * n], X[3 * n :])
    ub = ca.fmax(ub, lb)
    # hard rows: torques, then the POIs
    C_rows, lo, up = [M], [-ca.DM(lim.tau_max) - h], [ca.DM(lim.tau_max) - h]
    vr = ref[18 + n : 21 + n]
    nr = ca.sqrt(ca.dot(vr, vr))
    pois, mass_active = [], []
    for i, row in enumerate(ctrl.rows):
        Jp_full, acc_p = _frame_terms(Jw, dJw, qd, p_poi[i], _support_mask(model, row.fid))
        Jp = Jp_full[:3, :]
        v = Jp @ qd
        speed = ca.sqrt(ca.dot(v, v))
        moving = speed > 1e-6
        u = ca.if_else(moving, v / speed, vr / nr)
        active = ca.logic_or(moving, nr > 1e-9)
        f = Jp.T @ u
        pois.append((row, Jp_full, acc_p, v, speed, u, active, f))
        mass_active.append(active)
    ys = _cholesky_solve(M, [x[7] for x in pois])
    info, J_out = [], []
    threshold = _exposure_tol() - g_.grazing_cos
    for (row, Jp_full, acc_p, v, speed, u, active, f), y in zip(pois, ys, strict=True):
        m_u = 1.0 / ca.dot(f, y)
        cosines = ca.DM(row.poi._axes) @ (R_poi[ctrl.rows.index(row)].T @ u)
        v_safe = ca.SX(ca.inf)
        for j, face in enumerate(row.poi.faces):
            vj = face.curve(m_u)
            v_safe = (
                ca.fmin(v_safe, vj)
                if face.omnidirectional
                else ca.if_else(cosines[j] > threshold, ca.fmin(v_safe, vj), v_safe)
            )
        limited = ca.logic_and(active, v_safe < ca.inf)
        target = ca.fmax(g_.safety_margin * v_safe, speed - g_.recovery_deceleration * dt)
        C_rows.append(ca.if_else(limited, f.T * dt, ca.SX.zeros(1, n)))
        lo.append(ca.SX(-BIG))
        up.append(ca.if_else(limited, target - speed - dt * ca.dot(u, acc_p[:3]), BIG))
        info.append(ca.vertcat(v, m_u, v_safe, active, speed, u, y))
        J_out.append(Jp_full)
    rcm_in, rcm_out = _trocar_rows(ctrl, Jw, dJw, qd)
    if g_.w_mass > 0 and ctrl._fast_mass:
        for active in mass_active:
            H = H + ca.if_else(active, g_.w_mass, 0.0) * SX.eye(n)
    H = 0.5 * (H + H.T)  # exactly symmetric: row- and column-major layouts coincide
    C = ca.vertcat(*C_rows)
    inputs = [M, nle, Jw, dJw, p, R, s, ref, state, prev, flags, *p_poi, *R_poi]
    names = ["M", "nle", "J", "dJ", "p", "R", "s", "ref", "state", "prev", "flags"]
    names += [f"p{i}" for i in range(n_poi)] + [f"R{i}" for i in range(n_poi)]
    outputs = [H, grad, lb, ub, C, ca.vertcat(*lo), ca.vertcat(*up), h]
    outputs += [ca.vertcat(d_hat, e_int), ca.vertcat(*info) if info else SX.zeros(0, 1)]
    outputs += J_out
    out_names = ["H", "g", "lb", "ub", "C", "l", "u", "h", "state_out", "info"]
    out_names += [f"J{i}" for i in range(n_poi)]
    inputs += list(rcm_in.values())
    names += list(rcm_in)
    outputs += list(rcm_out.values())
    out_names += list(rcm_out)
    build = ca.Function("wbc_build", inputs, outputs, names, out_names)
    # the check of a solution x
    x = SX.sym("x", n)
    lbs, ubs = SX.sym("lb", n), SX.sym("ub", n)
    Cs, ls, us = SX.sym("C", m_in, n), SX.sym("l", m_in), SX.sym("u", m_in)
    As, bs = SX.sym("A", n_eq, n), SX.sym("b", n_eq)
    hs = SX.sym("h", n)
    r = ca.fmax(ca.mmax(ca.fmax(lbs - x, x - ubs)), 0.0)
    if n_eq:
        r = ca.fmax(r, ca.mmax(ca.fabs(As @ x - bs)))
    Cx = Cs @ x
    r = ca.fmax(r, ca.mmax(ca.fmax(ls - Cx, Cx - us)))
    r = ca.if_else(ca.dot(x, x) < ca.inf, r, ca.inf)
    tau = M @ x + hs
    tau_tol = ctrl._tau_tol
    ok = 1
    for j in range(n):
        ok = ca.logic_and(ok, ca.fabs(tau[j]) <= tau_tol[j])
    prev_out = ca.vertcat(qd, ca.reshape(M * (1.0 / dt), n * n, 1), nle - tau)
    check = ca.Function(
        "wbc_check",
        [x, M, hs, lbs, ubs, Cs, ls, us, As, bs, s, nle],
        [ca.vertcat(r, ok), tau, prev_out],
        ["x", "M", "h", "lb", "ub", "C", "l", "u", "A", "b", "s", "nle"],
        ["r", "tau", "prev"],
    )
    return build, check


def _trocar_rows(
    ctrl: QPTrackingController, Jw: ca.SX, dJw: ca.SX, qd: ca.SX
) -> tuple[dict[str, ca.SX], dict[str, ca.SX]]:
    """The trocar equality A q̈ = b (``QPTrackingController._rcm_rows``, the numpy reference):
    inputs ``p_rcm``, ``R_rcm`` (the shaft frame's placement), outputs ``A``, ``b``; none
    without a trocar."""
    rc = ctrl.rcm
    if rc is None:
        return {}, {}
    from safemotion.rcm import _lateral_terms

    g_ = ctrl.gains
    p_s, R_s = ca.SX.sym("p_rcm", 3), ca.SX.sym("R_rcm", 3, 3)
    J_s, acc_s = _frame_terms(Jw, dJw, qd, p_s, _support_mask(ctrl.model, rc.fid))
    p_t, B = ca.DM(rc.position), ca.DM(rc.B)
    e, _, J_r = _lateral_terms(p_s, R_s, J_s[:3, :], J_s[3:, :], p_t, B, ca.DM(rc.axis), _skew)
    corr = g_.kp_rcm * e - g_.kd_rcm * (J_r @ qd)
    norm = ca.sqrt(ca.dot(corr, corr))
    corr = corr * ca.if_else(norm > g_.rcm_max_correction, g_.rcm_max_correction / norm, 1.0)
    # J̇_rcm q̇ (RcmConstraint.jdot_qdot_from_data): Bᵀ Rᵀ (a_o + α × r − ω × (v_o + w))
    r = p_t - p_s
    v_o, w_ = J_s[:3, :] @ qd, J_s[3:, :] @ qd
    w = v_o + _cross(w_, r)
    jdot = B.T @ (R_s.T @ (acc_s[:3] + _cross(acc_s[3:], r) - _cross(w_, v_o + w)))
    return {"p_rcm": p_s, "R_rcm": R_s}, {"A": J_r, "b": corr - jdot}


def _exposure_tol() -> float:
    from safemotion.safety import EXPOSURE_TOL

    return float(EXPOSURE_TOL)


def compile_controller(ctrl: QPTrackingController) -> tuple[CFunction, CFunction]:
    """The controller's compiled build and check functions (unbound)."""
    build, check = build_functions(ctrl)
    lib = _compile([build, check])
    return CFunction(lib, build), CFunction(lib, check)
