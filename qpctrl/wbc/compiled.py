"""The QP controller's per-step arithmetic as compiled C (CasADi code generation), called
through ctypes on fixed buffers.

A CasADi ``Function`` called from Python spends more time converting its arguments than on
the arithmetic it replaces; the generated C is called through ctypes with its argument and
result pointer arrays set once. Every input is read in place: pinocchio's ``data.M``,
``data.nle``, ``data.J``, ``data.dJ`` and the frame placements are numpy views of fixed
addresses into the controller's ``pin.Data`` (written by ``computeAllTerms`` and
``updateFramePlacements``), the state and the reference row are numpy buffers of the
controller; every output goes straight into the controller's QP arrays.

The expressions come from the controller's task and constraint objects (``qpctrl.wbc.tasks``,
``qpctrl.wbc.constraints``) evaluated on a symbolic :class:`qpctrl.wbc.step.StepData`, the
same objects and definitions as the numpy build. Two functions per controller (dimensions,
gains, POI faces and curves are constants of the code; the shared library is cached by the
functions' serialised form, :mod:`safemotion.codegen`):

* ``wbc_build``: the step's data (observer update, h = nle − d̂, the frame Jacobians and
  drift accelerations from the world joint Jacobians and their time variation, the POI
  beliefs: direction, reflected mass by a Cholesky solve of M, exposure and safety curves),
  then every task's H, g and memory and every constraint's rows (bounds, inequality rows,
  equality rows), the POI beliefs and the POI frame Jacobians (for the tasks' host parts);
* ``wbc_check``: the independent residual check of a solution and τ = M q̈ + h with its
  limit check, and the observer's memory of the step.

Each function has two entry points taking one context pointer: ``<name>_call`` and
``<name>_call_copy``, the call followed by a list of buffer copies done in C
(:meth:`CFunction.set_copies`): the controller's build copies its new memory into the state
it reads and the QP's rows and bounds into the solver's buffers (daqp's or proxsuite's
model), where numpy assignments cost about a microsecond each. With CasADi's daqp found, the
library also holds the controller's daqp solver in C (:data:`_DAQP_C`, :class:`CompiledDaqp`).

:meth:`QPTrackingController.build_reference` (numpy and pinocchio) is the reference these are
tested against (``tests/test_wbc.py``: 1e-10 on recorded states).
"""

from __future__ import annotations

import ctypes
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
import pinocchio as pin

from qpctrl.wbc.constraints.base import BOUNDS, EQUALITY
from qpctrl.wbc.step import (
    BIG,
    CASADI,
    FrameData,
    PoiData,
    Rows,
    StepData,
    monitor_terms,
    observe,
    poi_direction,
    poi_safe_speed,
)
from safemotion.codegen import compile_library
from safemotion.exceptions import SafemotionError

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController

_P = ctypes.c_void_p


# a one-argument entry point per function, ``<name>_call(&context)``: ctypes converts one
# pointer per call instead of five arguments (most of the call's cost). The context holds one
# controller's pointers (the controllers of the same code share a library).
_CALL_TYPE = """typedef struct {
  const casadi_real** arg; casadi_real** res; casadi_int* iw; casadi_real* w;
} safemotion_call_t;
"""
_CALL_FN = """CASADI_SYMBOL_EXPORT int {name}_call(const safemotion_call_t* c) {{
  return {name}(c->arg, c->res, c->iw, c->w, 0);
}}
"""


# and ``<name>_call_copy(&context)``: the call, then copies of buffers (a column-major
# rows × cols source into a row-major destination; a vector is rows × 1), so that the
# Python around the call needs no numpy assignment (~1 µs each)
_COPY_TYPE = """typedef struct {
  safemotion_call_t call;
  long long n; const casadi_real** src; casadi_real** dst; const long long* rows;
  const long long* cols;
} safemotion_copy_call_t;
"""
_COPY_FN = """CASADI_SYMBOL_EXPORT int {name}_call_copy(const safemotion_copy_call_t* c) {{
  long long k, i, j, m, n;
  int r = {name}(c->call.arg, c->call.res, c->call.iw, c->call.w, 0);
  if (r) return r;
  for (k = 0; k < c->n; ++k) {{
    const casadi_real* s = c->src[k];
    casadi_real* d = c->dst[k];
    m = c->rows[k];
    n = c->cols[k];
    for (i = 0; i < m; ++i)
      for (j = 0; j < n; ++j) d[i * n + j] = s[j * m + i];
  }}
  return 0;
}}
"""
MAX_COPIES = 16  # copies one ``_call_copy`` context holds


class _CallContext(ctypes.Structure):
    """``safemotion_call_t``: the four pointer arguments of a CasADi function."""

    _fields_ = [("arg", ctypes.c_void_p), ("res", ctypes.c_void_p)]
    _fields_ += [("iw", ctypes.c_void_p), ("w", ctypes.c_void_p)]


class _CopyCallContext(ctypes.Structure):
    """``safemotion_copy_call_t``: a call context and its list of copies."""

    _fields_ = [("call", _CallContext), ("n", ctypes.c_longlong)]
    _fields_ += [(f, ctypes.c_void_p) for f in ("src", "dst", "rows", "cols")]


def compile_functions(
    functions: list[ca.Function], flags: tuple[str, ...] = ("-O2",), extra_c: str = ""
) -> ctypes.PyDLL:
    """The functions and their entry points ``<name>_call`` (and ``extra_c``) as one shared
    library (``safemotion.codegen``), loaded with ctypes."""
    extra = _CALL_TYPE + _COPY_TYPE
    extra += "".join(_CALL_FN.format(name=f.name()) for f in functions)
    extra += "".join(_COPY_FN.format(name=f.name()) for f in functions)
    # PyDLL: the call keeps the GIL (no release/re-acquire around a microsecond function)
    return ctypes.PyDLL(compile_library(functions, flags, extra + extra_c))


# daqp's C API, as CasADi's wheel ships it (its headers and libdaqp.so), on one controller's
# buffers: the QP the build writes is solved by one call. Why not daqp's Python ``solve``:
# on the controller's recorded QPs its wrapper (argument conversion, allocations, the result
# dictionary) was two thirds of each call, 9.4 µs against 3.4 µs for the same solve in C
# (iiwa14 with the mass task; 4.3 against 11.8 µs with rcm_panda's trocar rows). Each solve
# is cold, as ``daqp.solve``'s: the workspace's constraint marks are reset from ``sense``
# (daqp keeps its last working set marked there; without the reset a row marked active but
# not in the emptied working set is never added, and a violated row went unseen), the
# working set is emptied, then the equality rows (sense 5) are activated again.
_DAQP_C = r"""
#include <stdlib.h>
#include "api.h"
#include "auxiliary.h"
#include "utils.h"
typedef char safemotion_daqp_double[sizeof(c_float) == sizeof(double) ? 1 : -1];
typedef struct {
  DAQPProblem qp; DAQPWorkspace work; DAQPResult res; int ready; c_float primal_tol;
} safemotion_daqp_t;
CASADI_SYMBOL_EXPORT void* safemotion_daqp_new(int n, int m, int ms, c_float* H, c_float* f,
    c_float* A, c_float* bu, c_float* bl, int* sense, c_float* x, c_float* lam,
    double primal_tol) {
  safemotion_daqp_t* s = calloc(1, sizeof *s);
  if (!s) return 0;
  s->qp.n = n; s->qp.m = m; s->qp.ms = ms; s->qp.H = H; s->qp.f = f; s->qp.A = A;
  s->qp.bupper = bu; s->qp.blower = bl; s->qp.sense = sense;
  s->res.x = x; s->res.lam = lam; s->primal_tol = primal_tol;
  return s;
}
/* the exit flag (1: optimal); setup (first call) and update failures below -100 */
CASADI_SYMBOL_EXPORT int safemotion_daqp_solve(safemotion_daqp_t* s) {
  int flag;
  c_float setup_time;
  if (!s->ready) {
    flag = setup_daqp(&s->qp, &s->work, &setup_time);
    if (flag < 0) return -100 + flag;
    s->work.settings->primal_tol = s->primal_tol;
    s->ready = 1;
  } else {
    /* UPDATE_sense: the workspace's sense from ours (its last working set's marks dropped) */
    flag = update_ldp(UPDATE_sense | UPDATE_Rinv | UPDATE_M | UPDATE_v | UPDATE_d, &s->work);
    if (flag < 0) return -200 + flag;
  }
  reset_daqp_workspace(&s->work);
  flag = activate_constraints(&s->work);
  if (flag < 0) return -300 + flag;
  daqp_solve(&s->res, &s->work);
  return s->res.exitflag;
}
CASADI_SYMBOL_EXPORT void safemotion_daqp_free(safemotion_daqp_t* s) {
  if (s && s->ready) {
    free_daqp_workspace(&s->work);
    free_daqp_ldp(&s->work);
  }
  free(s);
}
"""


def daqp_c_flags() -> tuple[str, ...] | None:
    """Compiler and linker flags of :data:`_DAQP_C` (CasADi's daqp headers and library, the
    library found at run time by its path), or None when CasADi's wheel has no daqp."""
    root = Path(ca.__file__).resolve().parent
    include = root / "include" / "daqp"
    if not (include / "api.h").is_file() or not (root / "libdaqp.so").is_file():
        return None
    # --no-as-needed: the library is named before the source that uses it
    return (f"-I{include}", f"-L{root}", f"-Wl,-rpath,{root}", "-Wl,--no-as-needed", "-ldaqp")


class CompiledDaqp:
    """:data:`_DAQP_C`'s solver on fixed buffers (H (n, n) symmetric, f (n,), the rows
    (m − n, n) row-major, their bounds bu, bl (m,) with the n simple bounds first, sense (m,)
    int, the solution x (n,)); ``solve()`` returns daqp's exit flag. Freed with the object."""

    def __init__(
        self, lib: ctypes.PyDLL, buffers: dict[str, np.ndarray], primal_tol: float
    ) -> None:
        H, f, rows, bu, bl, sense, x = (
            buffers[k] for k in ("H", "f", "rows", "bu", "bl", "sense", "x")
        )
        n, m = f.size, bu.size
        self._keep = {**buffers, "lam": np.zeros(m)}
        new = lib.safemotion_daqp_new
        new.restype = ctypes.c_void_p
        new.argtypes = [ctypes.c_int] * 3 + [_P] * 8 + [ctypes.c_double]
        pointers = (a.ctypes.data for a in (H, f, rows, bu, bl, sense, x, self._keep["lam"]))
        self._handle = new(n, m, n, *pointers, primal_tol)
        if not self._handle:
            raise SafemotionError("safemotion_daqp_new: out of memory")
        self._fn = lib.safemotion_daqp_solve
        self._fn.restype = ctypes.c_int
        self._fn.argtypes = [_P]
        free = lib.safemotion_daqp_free
        free.argtypes = [_P]
        weakref.finalize(self, free, self._handle)

    def solve(self) -> int:
        return int(self._fn(self._handle))


class CFunction:
    """A generated CasADi function bound to numpy buffers: ``bind_in``/``bind_out`` set the
    pointer of an argument once (the buffer must stay alive and keep its address);
    ``__call__`` runs it."""

    def __init__(self, lib: ctypes.PyDLL, f: ca.Function):
        self.f = f
        self._fn = getattr(lib, f.name() + "_call")
        self._fn.restype = ctypes.c_int
        self.arg = (_P * max(f.n_in(), 1))()
        self.res = (_P * max(f.n_out(), 1))()
        self._iw = (ctypes.c_longlong * max(f.sz_iw(), 1))()
        self._w = (ctypes.c_double * max(f.sz_w(), 1))()
        self._keep: dict[tuple[str, int], Any] = {}
        # f(arg, res, iw, w, 0) through <name>_call(&context): the context made once
        self._context = _CallContext(
            *(ctypes.addressof(a) for a in (self.arg, self.res, self._iw, self._w))
        )
        self._context_ref = ctypes.byref(self._context)
        # the call followed by copies (set_copies)
        self._fn_copy = getattr(lib, f.name() + "_call_copy")
        self._fn_copy.restype = ctypes.c_int
        self._src, self._dst = (_P * MAX_COPIES)(), (_P * MAX_COPIES)()
        self._rows, self._cols = (
            (ctypes.c_longlong * MAX_COPIES)(),
            (ctypes.c_longlong * MAX_COPIES)(),
        )
        self._copy_context = _CopyCallContext(
            self._context,
            0,
            *(ctypes.addressof(a) for a in (self._src, self._dst, self._rows, self._cols)),
        )
        self._copy_context_ref = ctypes.byref(self._copy_context)
        self._copies: list[tuple[np.ndarray, np.ndarray]] = []
        self.index_in = {f.name_in(i): i for i in range(f.n_in())}
        self.index_out = {f.name_out(i): i for i in range(f.n_out())}
        # sizes read once: a CasADi query from Python costs microseconds, and the host tasks
        # bind fresh arrays while the controller runs
        self._nnz_in = [int(f.nnz_in(i)) for i in range(f.n_in())]
        self._nnz_out = [int(f.nnz_out(i)) for i in range(f.n_out())]

    def _check(self, a: np.ndarray, numel: int, name: str, writable: bool) -> None:
        if a.dtype != np.float64 or a.size != numel:
            raise SafemotionError(
                f"{self.f.name()}.{name}: needs {numel} float64, got {a.dtype} {a.shape}"
            )
        # column-major, as CasADi (a symmetric H reads the same either way)
        if not a.flags["F_CONTIGUOUS"] and not (name == "H" and a.flags["C_CONTIGUOUS"]):
            raise SafemotionError(f"{self.f.name()}.{name}: needs contiguous column-major memory")
        if writable and not a.flags["WRITEABLE"]:
            raise SafemotionError(f"{self.f.name()}.{name}: needs writable memory")

    def bind_in(self, name: str, a: np.ndarray) -> None:
        i = self.index_in[name]
        self._check(a, self._nnz_in[i], name, False)
        self._keep[("in", i)] = a
        self.arg[i] = a.ctypes.data

    def bind_out(self, name: str, a: np.ndarray) -> None:
        i = self.index_out[name]
        self._check(a, self._nnz_out[i], name, True)
        self._keep[("out", i)] = a
        self.res[i] = a.ctypes.data

    def address(self, name: str) -> int:
        return int(self.arg[self.index_in[name]] or 0)

    def set_copies(self, pairs: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """After each call through :attr:`copy_entry`, copy each ``src`` into its ``dst``
        (float64 arrays of one shape, ``src`` column-major, ``dst`` row-major: a matrix is
        transposed in memory, a vector copied). The arrays must stay alive and keep their
        addresses; replaces the previous list."""
        if len(pairs) > MAX_COPIES:
            raise SafemotionError(f"{self.f.name()}: {len(pairs)} copies, at most {MAX_COPIES}")
        for k, (src, dst) in enumerate(pairs):
            if src.dtype != np.float64 or dst.dtype != np.float64 or src.shape != dst.shape:
                raise SafemotionError(
                    f"{self.f.name()}: copy {k} needs float64 arrays of one shape, got "
                    f"{src.dtype} {src.shape} and {dst.dtype} {dst.shape}"
                )
            if src.ndim > 2 or not src.flags["F_CONTIGUOUS"] or not dst.flags["C_CONTIGUOUS"]:
                raise SafemotionError(
                    f"{self.f.name()}: copy {k} needs a column-major source and a row-major "
                    "destination (vectors or matrices)"
                )
            if not dst.flags["WRITEABLE"]:
                raise SafemotionError(f"{self.f.name()}: copy {k} needs a writable destination")
            self._src[k], self._dst[k] = src.ctypes.data, dst.ctypes.data
            self._rows[k] = src.shape[0] if src.ndim else 1
            self._cols[k] = src.shape[1] if src.ndim == 2 else 1
        self._copies = list(pairs)  # kept alive
        self._copy_context.n = len(pairs)

    @property
    def copy_entry(self) -> tuple[Any, Any]:
        """(the ctypes entry point of the call followed by the copies of
        :meth:`set_copies`, its argument): ``fn(arg)`` returns the call's status (0: done)."""
        return self._fn_copy, self._copy_context_ref

    @property
    def entry(self) -> tuple[Any, Any]:
        """(the ctypes entry point, its argument): ``fn(arg)`` runs the function and returns
        its status (0: done), for a caller that saves the Python frame of :meth:`__call__`."""
        return self._fn, self._context_ref

    def __call__(self) -> None:
        if self._fn(self._context_ref):
            raise SafemotionError(f"{self.f.name()} failed")


# ------------------------------------------------------------------------------ symbolic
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
    J = ca.vertcat(Jm[:3, :] - CASADI.skew(p) @ Jm[3:, :], Jm[3:, :])
    aO = dJm @ qd
    w, vp = J[3:, :] @ qd, J[:3, :] @ qd
    acc = ca.vertcat(aO[:3] - CASADI.cross(p, aO[3:]) + CASADI.cross(w, vp), aO[3:])
    return J, acc


POI_INFO = 10  # per POI: v (3), m_u, v_safe, active, speed, u (3); then y (n)


def build_functions(ctrl: QPTrackingController) -> tuple[ca.Function, ca.Function]:
    """(wbc_build, wbc_check) for the controller's layout, tasks, constraints and POIs (all
    constants of the code)."""
    lay, model = ctrl.layout, ctrl.model
    n, n_eq, m_in = lay.n, lay.n_eq, lay.n_in
    SX = ca.SX
    M, nle = SX.sym("M", n, n), SX.sym("nle", n)
    Jw, dJw = SX.sym("J", 6, n), SX.sym("dJ", 6, n)
    s = SX.sym("s", 2 * n)
    ref = SX.sym("ref", lay.ref_width)
    state = SX.sym("state", lay.state_width)
    prev = SX.sym("prev", 2 * n + n * n)
    flags = SX.sym("flags", 2)
    placements = [(SX.sym(f"p_f{j}", 3), SX.sym(f"R_f{j}", 3, 3)) for j in range(len(lay.frames))]
    qd = s[n:]
    frames = {}
    for fid, (p, R) in zip(lay.frames, placements, strict=True):
        J, acc = _frame_terms(Jw, dJw, qd, p, _support_mask(model, fid))
        frames[fid] = FrameData(fid, J, acc, p, R)
    d_hat = state[:n]
    d_new = observe(d_hat, prev, qd, lay.observer_alpha, lay.observer_limit, CASADI)
    d_hat = ca.if_else(flags[0], d_new, d_hat)
    d = StepData(
        q=s[:n],
        qd=qd,
        M=M,
        h=nle - d_hat,
        ref=ref,
        state=state,
        integrate=flags[1],
        frames=frames,
        pois=[PoiData(poi, frames[ctrl.robot.frame_id(poi.frame)]) for poi in ctrl.pois],
        v_ref=ref[lay.v_ref],
    )
    # the POI beliefs: direction, reflected mass (one Cholesky factorisation), safe speed
    for poi in d.pois:
        poi_direction(poi, qd, d.v_ref, CASADI)
    # the reflected mass is link-side: M less the armature the controller's dynamics include
    M_link = M - ca.DM(ctrl._armature_M)
    for poi, y in zip(d.pois, _cholesky_solve(M_link, [poi.f for poi in d.pois]), strict=True):
        poi.y, poi.m_u = y, 1.0 / ca.dot(poi.f, y)
        poi_safe_speed(poi, lay.grazing_cos, CASADI)
    # the tasks: H, g and their memories
    H, g = SX.zeros(n, n), SX.zeros(n, 1)
    state_out = [d_hat] + [state[n + i] for i in range(lay.state_width - n)]
    for task in ctrl.tasks:
        c = task.cost(d, CASADI)
        if c.H is not None:
            H = H + c.H
        if c.g is not None:
            g = g + c.g
        if c.state is not None:
            for i, j in enumerate(range(task.state_slice.start, task.state_slice.stop)):
                state_out[1 + j - n] = c.state[i]
    H = 0.5 * (H + H.T)  # exactly symmetric: row- and column-major layouts coincide
    # the constraints, in row order per kind
    lb, ub = ca.DM.ones(n) * -BIG, ca.DM.ones(n) * BIG
    first_bounds = True
    eq: list[Rows] = []
    ineq: list[Rows] = []
    for con in ctrl.constraints:
        rows = con.rows(d, CASADI)
        if con.kind == BOUNDS:
            lb = rows.lo if first_bounds else ca.fmax(lb, rows.lo)
            ub = rows.up if first_bounds else ca.fmin(ub, rows.up)
            first_bounds = False
        elif con.kind == EQUALITY:
            eq.append(rows)
        else:
            ineq.append(rows)
    outputs = {"H": H, "g": g, "lb": SX(lb), "ub": SX(ub)}
    outputs["C"] = ca.vertcat(*[r.C for r in ineq]) if ineq else SX.zeros(0, n)
    outputs["l"] = ca.vertcat(*[r.lo for r in ineq]) if ineq else SX.zeros(0, 1)
    outputs["u"] = ca.vertcat(*[r.up for r in ineq]) if ineq else SX.zeros(0, 1)
    outputs["h"] = d.h
    outputs["state_out"] = ca.vertcat(*state_out)
    outputs["monitor"] = monitor_terms(
        frames[ctrl.fid].J, d_hat, ctrl.model.gravity.linear, ctrl._overload_at, CASADI
    )
    info = [ca.vertcat(p.v, p.m_u, p.v_safe, p.active, p.speed, p.u, p.y) for p in d.pois]
    outputs["info"] = ca.vertcat(*info) if info else SX.zeros(0, 1)
    for i, poi in enumerate(d.pois):
        outputs[f"J{i}"] = poi.frame.J
    if n_eq:
        outputs["A"] = ca.vertcat(*[r.C for r in eq])
        outputs["b"] = ca.vertcat(*[r.lo for r in eq])
    inputs = {"M": M, "nle": nle, "J": Jw, "dJ": dJw, "s": s, "ref": ref, "state": state}
    inputs |= {"prev": prev, "flags": flags}
    for j, (p, R) in enumerate(placements):
        inputs[f"p_f{j}"], inputs[f"R_f{j}"] = p, R
    build = ca.Function(
        "wbc_build", list(inputs.values()), list(outputs.values()), list(inputs), list(outputs)
    )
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
    ok = 1
    for j in range(n):
        ok = ca.logic_and(ok, ca.fabs(tau[j]) <= lay.tau_tol[j])
    prev_out = ca.vertcat(qd, ca.reshape(M * (1.0 / lay.dt), n * n, 1), nle - tau)
    check = ca.Function(
        "wbc_check",
        [x, M, hs, lbs, ubs, Cs, ls, us, As, bs, s, nle],
        [ca.vertcat(r, ok), tau, prev_out],
        ["x", "M", "h", "lb", "ub", "C", "l", "u", "A", "b", "s", "nle"],
        ["r", "tau", "prev"],
    )
    return build, check


def compile_controller(
    ctrl: QPTrackingController,
) -> tuple[CFunction, CFunction, ctypes.PyDLL | None]:
    """The controller's compiled build and check functions (unbound), and their library when
    it holds :data:`_DAQP_C` too (CasADi's daqp found), else None."""
    build, check = build_functions(ctrl)
    daqp = daqp_c_flags()
    if daqp is None:
        lib = compile_functions([build, check])
    else:
        lib = compile_functions([build, check], ("-O2", *daqp), _DAQP_C)
    return CFunction(lib, build), CFunction(lib, check), lib if daqp else None
