"""The per-step QP: problem type with its own residual check, and the solvers.

    minimise ½ xᵀ H x + gᵀ x   s.t.  A x = b,  l ≤ C x ≤ u,  lb ≤ x ≤ ub

:class:`DaqpSolver` calls daqp's dual active-set method on buffers laid out once for fixed
dimensions, in C where the controller's compiled build binds it (``qpctrl.wbc.compiled``:
CasADi's daqp, one call per step), else through daqp's Python ``solve``; it is the
controller's default. :class:`ProxQPSolver` wraps proxsuite's dense
API: built once, then ``update`` + warm-started ``solve`` every step (``qpsolvers.solve_qp``
would rebuild the solver at every call); it is the backup of daqp and a choice of its own.
:class:`QpsolversSolver` solves with quadprog through qpsolvers (:func:`make_solver` picks one
of :data:`QP_SOLVERS`). Tolerances are tight (proxsuite checks its duality gap), so that a
second backend (:func:`solve_reference`, qpsolvers with daqp or quadprog) agrees to 1e-6 on
recorded problems.

Why daqp by default: the control QP is small and dense (n = 7-9 accelerations, 8-20 rows).
On the iiwa's recorded QPs daqp's Python ``solve`` takes about 7 µs, the same solve in C about
3.4 µs, proxsuite's update and warm-started solve about 20 µs, and the solutions agree to
5e-9; under callgrind 57 % of a whole control step's instructions were proxsuite's, most of
them its fixed cost per solve (``bench/bench_wbc.py`` measures the step with either solver).

A solution is never trusted because a solver says "solved": :meth:`QPProblem.residuals`
recomputes the constraint violation independently, and :class:`QPSolution.ok` requires both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import daqp
import numpy as np
import proxsuite

from safemotion.exceptions import SafemotionError

# status codes written to the Log (qp_status) with their names
SOLVED, MAX_ITER, PRIMAL_INFEASIBLE, CLOSEST_FEASIBLE, DUAL_INFEASIBLE, NOT_RUN = range(6)
RESIDUAL_CHECK_FAILED = 6
FALLBACK = 7
SOLVED_BY_BACKUP = 8
BACKEND_FAILED = 9
STATUS_NAMES = {
    SOLVED: "solved",
    MAX_ITER: "max_iter_reached",
    PRIMAL_INFEASIBLE: "primal_infeasible",
    CLOSEST_FEASIBLE: "solved_closest_primal_feasible",
    DUAL_INFEASIBLE: "dual_infeasible",
    NOT_RUN: "not_run",
    RESIDUAL_CHECK_FAILED: "residual_check_failed",
    FALLBACK: "fallback_safe_stop",
    SOLVED_BY_BACKUP: "solved_by_backup",
    BACKEND_FAILED: "backend_failed",
}
QP_SOLVERS = ("daqp", "proxqp", "quadprog")  # the controller's choices (scenario qp_solver)
_PROX_STATUS = {
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED: SOLVED,
    proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: MAX_ITER,
    proxsuite.proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE: PRIMAL_INFEASIBLE,
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: CLOSEST_FEASIBLE,
    proxsuite.proxqp.QPSolverOutput.PROXQP_DUAL_INFEASIBLE: DUAL_INFEASIBLE,
    proxsuite.proxqp.QPSolverOutput.PROXQP_NOT_RUN: NOT_RUN,
}
_PROX_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
# daqp's exit flags (https://darnstrom.github.io/daqp/parameters): 1 optimal, -1 infeasible,
# -4 iteration limit; the others (cycling, unbounded, non-convex, ...) a backend failure
_DAQP_STATUS = {1: SOLVED, -1: PRIMAL_INFEASIBLE, -4: MAX_ITER}
_DAQP_EQUALITY = 5  # daqp's ``sense`` of an equality row
FEASIBILITY_TOL = 1e-6  # absolute constraint violation accepted on a solution [units of rows]


class QPError(SafemotionError):
    """A QP is malformed (shapes) or a backend failed."""


@dataclass
class QPProblem:
    """Dense QP data. Shapes: H (n, n), g (n,), A (m_eq, n), b (m_eq,), C (m_in, n),
    l, u (m_in,), lb, ub (n,). Use ±1e20 (not inf) for absent bounds (DESIGN pitfall)."""

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    def check(self) -> None:
        n = self.g.shape[0]
        expected = {
            "H": (n, n),
            "A": (self.b.shape[0], n),
            "C": (self.l.shape[0], n),
            "u": self.l.shape,
            "lb": (n,),
            "ub": (n,),
        }
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise QPError(
                    f"QPProblem.{name} has shape {getattr(self, name).shape}, expected {shape}"
                )

    def residuals(self, x: np.ndarray) -> float:
        """Largest constraint violation of x (independent of any solver); inf if x is not
        finite. (Maxima over ``tolist()``: cheaper than numpy reductions on these sizes.)"""
        if not math.isfinite(float(x @ x)):
            return math.inf
        r = max(max((self.lb - x).tolist()), max((x - self.ub).tolist()), 0.0)
        if self.b.size:
            r = max(r, max(np.abs(self.A @ x - self.b).tolist()))
        if self.l.size:
            Cx = self.C @ x
            r = max(r, max((self.l - Cx).tolist()), max((Cx - self.u).tolist()))
        return r if math.isfinite(r) else math.inf

    def copy(self) -> QPProblem:
        return QPProblem(
            *(np.array(getattr(self, f)) for f in ("H", "g", "A", "b", "C", "l", "u", "lb", "ub"))
        )


@dataclass
class QPSolution:
    x: np.ndarray
    status: int
    iterations: int
    residual: float

    @property
    def ok(self) -> bool:
        """Solved by the backend *and* feasible by the independent residual check."""
        return self.status == SOLVED and self.residual <= FEASIBILITY_TOL


class DaqpSolver:
    """daqp's dual active-set method (its ``solve``) for fixed dimensions, on buffers laid out
    once: the rows ``rows`` = [C (n_in); A (n_eq)] (row-major), their bounds ``bu``/``bl`` =
    [x bounds (n); C's (n_in); b (n_eq)] (daqp reads the first n as simple bounds) and the
    solution ``x`` [(n,)], all of fixed address.

    Each solve starts from an empty working set (daqp's ``Model``, warm-started through its
    keyword ``update``, measured slower than the cold Python call on these sizes).
    :meth:`bind_compiled` solves the controller's own QP in C. ``primal_tol`` = 1e-9:
    a row violated by more is added to the working set (daqp's default 1e-6 would let a
    solution through at the residual check's own limit)."""

    def __init__(self, n: int, n_eq: int, n_in: int, primal_tol: float = 1e-9) -> None:
        self.dims = (n, n_eq, n_in)
        self.primal_tol = primal_tol
        m = n + n_in + n_eq
        self.rows = np.zeros((n_in + n_eq, n))
        self.bu, self.bl = np.zeros(m), np.zeros(m)
        self.sense = np.zeros(m, dtype=np.intc)
        self.sense[n + n_in :] = _DAQP_EQUALITY
        self.x = np.zeros(n)
        self.cold_restarts = 0  # no warm start, nothing to restart
        self.generation = 0  # the buffers never change
        self._compiled: tuple[Any, np.ndarray, np.ndarray] | None = None  # (solver, H, g)
        e = n + n_in
        self._views = [
            ("C", self.rows[:n_in]),
            ("A", self.rows[n_in:]),
            ("lb", self.bl[:n]),
            ("ub", self.bu[:n]),
            ("l", self.bl[n:e]),
            ("u", self.bu[n:e]),
            ("b", self.bl[e:]),
            ("b", self.bu[e:]),
        ]

    def __repr__(self) -> str:
        return f"DaqpSolver(n, n_eq, n_in = {self.dims})"

    def model_views(self) -> list[tuple[str, np.ndarray]]:
        """(:class:`QPProblem` field name, a writable row-major view of the solver's buffers
        that holds it) pairs; ``b`` has two (it bounds its rows from above and below)."""
        return self._views

    def solution_buffer(self) -> np.ndarray:
        """The solution's buffer (fixed address)."""
        return self.x

    def bind_compiled(self, lib: Any, H: np.ndarray, g: np.ndarray) -> None:
        """Solve the problems whose H (n, n) and g (n,) are these arrays (fixed addresses,
        written in place by the caller) in C, one call each (``lib``: a library with
        ``qpctrl.wbc.compiled``'s daqp entry points); other problems through daqp's Python
        ``solve``."""
        from qpctrl.wbc.compiled import CompiledDaqp

        buffers = {"H": H, "f": g, "rows": self.rows, "bu": self.bu, "bl": self.bl}
        solver = CompiledDaqp(lib, buffers | {"sense": self.sense, "x": self.x}, self.primal_tol)
        self._compiled = (solver, H, g)

    def solve(self, p: QPProblem) -> QPSolution:
        status = self.solve_status(p)
        x = self.x.copy()
        return QPSolution(x=x, status=status, iterations=0, residual=p.residuals(x))

    def solve_status(self, p: QPProblem, rows_written: bool = False) -> int:
        """Solve; the status code, the solution in :attr:`x` (NaN when daqp failed). The
        caller checks the solution. ``rows_written``: p's rows and bounds are already in the
        buffers (:meth:`model_views`; then only H and g are read from p)."""
        if not rows_written:
            for name, view in self._views:
                if view.size:
                    view[...] = getattr(p, name)
        c = self._compiled
        if c is not None and p.H is c[1] and p.g is c[2]:
            status = _DAQP_STATUS.get(c[0].solve(), BACKEND_FAILED)  # the solution in x
        else:
            x, _, flag, _ = daqp.solve(
                p.H, p.g, self.rows, self.bu, self.bl, self.sense, primal_tol=self.primal_tol
            )
            status = _DAQP_STATUS.get(flag, BACKEND_FAILED)
            if status == SOLVED:
                self.x[...] = x
        if status != SOLVED:
            self.x[...] = np.nan
        return status


class ProxQPSolver:
    """proxsuite dense QP for fixed dimensions, updated and warm-started every step.

    ``eps_abs`` = 1e-8 (primal, dual and duality-gap residuals): warm-started control QPs
    converge in ~2 iterations and agree with daqp to ~5e-9; 1e-9 costs one more iteration
    for digits that the 1e-6 cross-check does not see.
    """

    def __init__(self, n: int, n_eq: int, n_in: int, eps_abs: float = 1e-8, max_iter: int = 200):
        self.dims = (n, n_eq, n_in)
        self.eps_abs, self.max_iter = eps_abs, max_iter
        self.qp = self._new_qp()
        # the solver's result info, read in place after each solve (proxsuite returns a
        # reference to its member; a new one with every new solver object)
        self._info = self.qp.results.info
        self._initialised = False
        self._views: tuple[Any, dict[str, np.ndarray]] | None = None  # (qp, its views)
        self.cold_restarts = 0

    def _new_qp(self) -> proxsuite.proxqp.dense.QP:
        qp = proxsuite.proxqp.dense.QP(*self.dims, True)
        s = qp.settings
        s.eps_abs = self.eps_abs
        s.eps_rel = 0.0
        s.check_duality_gap = True
        s.eps_duality_gap_abs = self.eps_abs
        s.eps_duality_gap_rel = 0.0
        s.max_iter = self.max_iter
        # the default infeasibility thresholds (1e-4) declare thin feasible sets infeasible
        # (seen when a safe-speed row and the joint acceleration bounds nearly conflict)
        s.eps_primal_inf = 1e-9
        s.eps_dual_inf = 1e-9
        s.verbose = False
        return qp

    def __repr__(self) -> str:
        return f"ProxQPSolver(n, n_eq, n_in = {self.dims})"

    def solve(self, p: QPProblem) -> QPSolution:
        status = self.solve_status(p)
        x = np.array(self.qp.results.x)
        return QPSolution(
            x=x, status=status, iterations=self.qp.results.info.iter, residual=p.residuals(x)
        )

    def solve_status(self, p: QPProblem, rows_written: bool = False) -> int:
        """Update and solve; the status code, with the solution left in ``self.qp.results.x``
        (a view of fixed address until a cold restart replaces ``self.qp``). The caller
        checks the solution (:meth:`solve` does, with :meth:`QPProblem.residuals`).

        An update writes g, the constraints and the bounds straight into the solver's model
        (:meth:`model_views`) and passes H alone to ``update``, which marks the matrices
        changed and scales the whole model again: the solver's state is the one a full
        ``update`` leaves, without converting eight more arrays at every call.
        ``rows_written``: the caller has already written p's A, b, C, l, u, lb and ub into
        the views of this ``self.qp`` (then only g is copied)."""
        qp = self.qp
        if not self._initialised:
            qp.init(*self._init_args(p))
            qp.solve()
            # warm start only once a previous result exists: asking for it before the first
            # solve crashes proxsuite 0.8 (segmentation fault)
            qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            self._initialised = True
        else:
            views = self._model()
            views["g"][...] = p.g
            if not rows_written:
                if p.b.size:
                    views["A"][...] = p.A
                    views["b"][...] = p.b
                if p.l.size:
                    views["C"][...] = p.C
                    views["l"][...] = p.l
                    views["u"][...] = p.u
                views["lb"][...] = p.lb
                views["ub"][...] = p.ub
            qp.update(H=p.H, update_preconditioner=False)  # the preconditioner kept
            qp.solve()
        out = self._info.status
        if out == _PROX_SOLVED:  # the common case, without a dictionary look-up
            return SOLVED
        status = _PROX_STATUS.get(out, NOT_RUN)
        if status != SOLVED:
            # a warm start from a different active set can stall (seen as max_iter at the
            # step where a safe-speed row becomes active): retry once from scratch
            # with a new solver object (re-``init`` keeps the adapted penalty parameters and
            # can stall the same way)
            self.cold_restarts += 1
            self.qp = qp = self._new_qp()
            self._info = qp.results.info
            qp.init(*self._init_args(p))
            qp.solve()
            qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            status = _PROX_STATUS.get(qp.results.info.status, NOT_RUN)
        return status

    @staticmethod
    def _init_args(p: QPProblem) -> tuple[np.ndarray | None, ...]:
        """``init``'s arguments: H, g, A, b, C, l, u, lb, ub (None for absent rows)."""
        A, b = (p.A, p.b) if p.b.size else (None, None)
        C, l, u = (p.C, p.l, p.u) if p.l.size else (None, None, None)
        return p.H, p.g, A, b, C, l, u, p.lb, p.ub

    def _model(self) -> dict[str, np.ndarray]:
        """Writable views of the model of ``self.qp`` by :class:`QPProblem` field name (g,
        A, b, C, l, u, lb, ub; A and C row-major): fixed addresses for the life of that
        solver object (proxsuite's assignments of the same size do not reallocate)."""
        qp = self.qp
        if self._views is None or self._views[0] is not qp:
            m = qp.model
            names = {"g": m.g, "A": m.A, "b": m.b, "C": m.C, "l": m.l, "u": m.u}
            self._views = (qp, names | {"lb": m.l_box, "ub": m.u_box})
        return self._views[1]

    def model_views(self) -> list[tuple[str, np.ndarray]]:
        """(:class:`QPProblem` field name, its view in the model of ``self.qp``) pairs of the
        rows and bounds (A, b, C, l, u, lb, ub), valid until :attr:`generation` changes."""
        return [(name, v) for name, v in self._model().items() if name != "g"]

    def solution_buffer(self) -> np.ndarray:
        """The solution's buffer, ``self.qp.results.x`` (valid until :attr:`generation`
        changes)."""
        return self.qp.results.x

    @property
    def generation(self) -> int:
        """Changes when a cold restart replaces ``self.qp`` (its buffers with it)."""
        return self.cold_restarts


def solve_reference(p: QPProblem, solver: str = "daqp") -> np.ndarray:
    """Solve with qpsolvers (daqp or quadprog) for cross-checks; QPError if it fails."""
    import qpsolvers

    G_rows, h_rows = [], []
    if p.l.size:
        finite_u = p.u < 1e19
        finite_l = p.l > -1e19
        G_rows += [p.C[finite_u], -p.C[finite_l]]
        h_rows += [p.u[finite_u], -p.l[finite_l]]
    G = np.vstack(G_rows) if G_rows else None
    h = np.concatenate(h_rows) if h_rows else None
    try:
        x = qpsolvers.solve_qp(
            p.H,
            p.g,
            G,
            h,
            p.A if p.b.size else None,
            p.b if p.b.size else None,
            lb=p.lb,
            ub=p.ub,
            solver=solver,
        )
    except Exception as e:  # backend errors wrapped in the library's own exception
        raise QPError(f"{solver} failed: {e}") from e
    if x is None:
        raise QPError(f"{solver} found no solution")
    return np.asarray(x)


class QpsolversSolver:
    """quadprog (or daqp) through qpsolvers (:func:`solve_reference`), with the interface of
    :class:`ProxQPSolver`'s ``solve``: the status is SOLVED when the backend returns a
    solution (then :class:`QPSolution` checks its residuals), else BACKEND_FAILED."""

    def __init__(self, name: str, n: int) -> None:
        if name not in ("quadprog", "daqp"):
            raise QPError(f"unknown qpsolvers backend {name!r}; valid: quadprog, daqp")
        self.name, self.n = name, n
        self.cold_restarts = 0  # no warm start, nothing to restart

    def __repr__(self) -> str:
        return f"QpsolversSolver({self.name!r}, n={self.n})"

    def solve(self, p: QPProblem) -> QPSolution:
        try:
            x = solve_reference(p, self.name)
        except QPError:
            return QPSolution(np.full(self.n, np.nan), BACKEND_FAILED, 0, math.inf)
        return QPSolution(x=x, status=SOLVED, iterations=0, residual=p.residuals(x))


def make_solver(
    name: str, n: int, n_eq: int, n_in: int
) -> DaqpSolver | ProxQPSolver | QpsolversSolver:
    """The QP solver ``name`` (one of :data:`QP_SOLVERS`) for these dimensions."""
    if name == "daqp":
        return DaqpSolver(n, n_eq, n_in)
    if name == "proxqp":
        return ProxQPSolver(n, n_eq, n_in)
    if name in QP_SOLVERS:
        return QpsolversSolver(name, n)
    raise QPError(f"unknown QP solver {name!r}; valid: {', '.join(QP_SOLVERS)}")
