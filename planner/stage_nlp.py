"""The OCP of :class:`planner.ocp.TaskOcp` in stage order, for FATROP (``planner.solver``).

FATROP (``nlpsol(..., "fatrop")``, shipped with CasADi) is an interior-point solver that
factorises the KKT system of an optimal-control problem by a Riccati recursion over its
stages instead of a general sparse LDLᵀ (MUMPS). It needs the NLP in *stage order*:
variables ``[x_0, u_0, x_1, u_1, ..., x_K-1, u_K-1]``, rows ``[gap_0, path_0, gap_1, ...,
path_K-1]`` with gap rows ``x_{k+1} − F_k(x_k, u_k) = 0`` (coefficient +1 on ``x_{k+1}``),
every other row and every Hessian entry within one stage's ``(x_k, u_k)``.

:class:`TaskOcp`'s NLP is the same problem written with two couplings across stages: one
duration ``T_i`` per segment, read by all its intervals, and the jerk regularisation and the
node torque, which read the accelerations of two neighbouring intervals. Here they become
states (the textbook device, not a different problem):

* stage k, node k and interval k (the last stage: node K-1 only);
* state ``x_k = (q_k, q̇_k, p_k, τ_k)``: ``p_k = a_{k-1}`` (the previous interval's
  normalised acceleration; absent at k = 0, where it is 0) and ``τ_k`` the duration of the
  segment interval k belongs to (``τ_{k+1} = τ_k`` inside a segment);
* control ``u_k = (a_k, [σ_k], y_k..., y_k,c...)``: the interval's acceleration, the next
  segment's duration ``σ_k`` where node k+1 starts a segment (``τ_{k+1} = σ_k``), and the
  lifted variables of the node and of the interval's check points.

Every point function, bound and row of ``g`` is :class:`TaskOcp`'s own (same outputs, same
selection of rows by the constraint groups, same compiled derivatives of
:mod:`planner.compiled`, re-indexed); the gap rows are its dynamics, plus ``p`` and ``τ``.
``unpack`` maps a stage solution back to :class:`TaskOcp`'s vector, so that its violations,
result and plan are computed by the same code. The groups written on the decision variables
directly that are supported: ``dynamics`` (the gaps) and ``limits`` (midpoint positions);
``lock`` (a cross-check) is not.
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

from planner.compiled import PointKind, points_hessian, points_jacobian
from planner.ocp import OcpResult, TaskOcp, _stdout_to_stderr, ipopt_options
from safemotion.exceptions import PlannerError

__all__ = ["StageNlp"]

#: Rows written on the decision variables that are not re-indexed here: ``lock`` (a
#: cross-check) and ``periodic`` (it ties the last stage to the first: not a stage structure;
#: a one-shot motion, ``task.periodic: false``, has none)
_UNSUPPORTED = {"lock": "a cross-check only", "periodic": "set task.periodic: false"}


def _scatter_values(kinds: list[PointKind], x: Any, nx: int, ng: int) -> Any:
    """Sparse (ng, 1) MX of the point functions' rows of ``g`` (SX functions: expandable)."""
    xe = ca.vertcat(x, ca.MX.zeros(1, 1))
    rows, srcs, vals, off = [], [], [], 0
    for kind in kinds:
        zi, li = np.asarray(kind.z_index, int), np.asarray(kind.lam_index, int)
        P, m = zi.shape[1], li.shape[0]
        z = ca.reshape(xe[zi.reshape(-1, order="F").tolist()], *zi.shape)
        vals.append(ca.vec(kind.f.map(P)(z, ca.DM(kind.p_value))))
        used = np.nonzero(li >= 0)  # (row, point)
        rows.append(li[used])
        srcs.append(off + used[1] * m + used[0])
        off += P * m
    r, s = np.concatenate(rows), np.concatenate(srcs)
    sp = ca.Sparsity.triplet(ng, 1, np.sort(r).tolist(), [0] * len(r))
    order = np.argsort(r)
    pick = ca.DM(ca.Sparsity.triplet(len(r), off, list(range(len(r))), s[order].tolist()), 1.0)
    return ca.MX(sp, ca.mtimes(pick, ca.vertcat(*vals)))


class StageNlp:
    """:class:`TaskOcp`'s NLP in stage order, solved by FATROP or IPOPT (module docstring).

    Args:
        ocp: The built OCP (its point functions, bounds and constraint groups).
        solver: ``fatrop`` (Riccati-based, structure from the stage layout) or ``ipopt``.
        solver_options: Options of the solver (FATROP's ``fatrop`` dict, or IPOPT's).
    """

    def __init__(self, ocp: TaskOcp, solver: str = "fatrop", solver_options: dict | None = None):
        t0 = time.perf_counter()
        unsupported = [
            f"{g.name} ({_UNSUPPORTED[g.name]})"
            for g in ocp.constraint_groups
            if g.name in _UNSUPPORTED
        ]
        if unsupported:
            raise PlannerError(
                "stage-ordered NLP (fatrop): constraint groups unsupported: "
                + ", ".join(unsupported)
            )
        if solver not in ("fatrop", "ipopt"):
            raise PlannerError(f"stage-ordered NLP: solver {solver!r}; valid: fatrop, ipopt")
        self.ocp, self.solver_name = ocp, solver
        self._layout()
        self._build(solver, dict(solver_options or {}))
        self.build_time_s = time.perf_counter() - t0

    # ------------------------------------------------------------------ layout
    def _layout(self) -> None:
        ocp = self.ocp
        N, S, K = ocp.N, ocp.S, ocp.K
        P = len(ocp.sc.pois) if ocp.use_safety else 0
        C = len(ocp.fractions()) if ocp.has_checks else 0
        Mmid = S * N * C
        nx_old = ocp.layout.nx
        old_at = ocp.layout.index  # TaskOcp's layout of x
        old: list[np.ndarray] = []  # per new variable: the old index it equals
        idx: dict[str, list[Any]] = {k: [None] * K for k in ("q", "v", "p", "tau", "a", "sig")}
        idx["yn"] = [[None] * P for _ in range(K)]
        idx["ym"] = [[[None] * C for _ in range(P)] for _ in range(K)]
        nxs, nus = [], []
        pos = 0

        def take(old_index: Any) -> np.ndarray:
            nonlocal pos
            new = pos + np.arange(len(old_index))
            pos += len(old_index)
            old.append(np.asarray(old_index, int))
            return new

        for k in range(K):
            start = pos
            idx["q"][k] = take(old_at("q", k))
            idx["v"][k] = take(old_at("v", k))
            if k > 0:
                idx["p"][k] = take(old_at("a_in", k))
            idx["tau"][k] = take(old_at("tau", k))
            nxs.append(pos - start)
            start = pos
            if k < K - 1:
                idx["a"][k] = take(old_at("a_out", k))
                if (k + 1) % N == 0 and k + 1 < K - 1:
                    idx["sig"][k] = take(old_at("tau", k + 1))
            for pp in range(P):
                idx["yn"][k][pp] = take(old_at("yn", k, pp))
            if k < K - 1:
                for pp in range(P):
                    for c in range(C):
                        idx["ym"][k][pp][c] = take(old_at("ym", k, pp, c))
            nus.append(pos - start)
        self.nx = pos
        self.idx, self.nxs, self.nus = idx, nxs, nus
        self.old_of_new = np.concatenate(old)
        # old -> new: every old variable once (T_i: τ at the segment's first stage)
        new_of_old = np.full(nx_old, -1)
        for new, o in enumerate(self.old_of_new):
            if new_of_old[o] < 0:
                new_of_old[o] = new
        assert np.all(new_of_old >= 0)
        self.new_of_old = new_of_old
        self.P, self.C, self.Mmid = P, C, Mmid

    # ------------------------------------------------------------------ the NLP
    def _build(self, solver: str, solver_options: dict) -> None:
        ocp, idx = self.ocp, self.idx
        n, N, K = ocp.n, ocp.N, ocp.K
        C, Mmid = self.C, self.Mmid
        lim = ocp.robot.limits
        nx = self.nx
        x = ca.MX.sym("w", nx)

        # point rows of g: old row -> (kind, stacked row, point)
        point_of_row: dict[int, tuple[str, int, int]] = {}
        for kind, rows, pts, start in ocp.point_rows:
            for jp, pt in enumerate(pts):
                for i, r in enumerate(rows):
                    point_of_row[start + jp * len(rows) + i] = (kind, int(r), int(pt))
        by_point: dict[tuple[str, int], list[int]] = {}
        for row in sorted(point_of_row):
            kind, _, pt = point_of_row[row]
            by_point.setdefault((kind, pt), []).append(row)
        midlimits = "limits" in [g.name for g in ocp.constraint_groups]

        # rows in stage order: gap_k, path_k (node k, checks of interval k, midpoint limits)
        lbg: list[np.ndarray] = []
        ubg: list[np.ndarray] = []
        new_row_of_old: dict[int, int] = {}
        direct: list[tuple[int, Any]] = []  # (first new row, MX expression)
        ngs: list[int] = []
        count = 0
        amax = ca.DM(lim.a_max)
        for k in range(K):
            if k < K - 1:  # gap k -> k+1
                q, v, tau, a = (x[idx[s][k]] for s in ("q", "v", "tau", "a"))
                h, ap = tau / N, a * amax
                tau_next = x[idx["sig"][k]] if idx["sig"][k] is not None else tau
                gap = ca.vertcat(
                    x[idx["q"][k + 1]] - (q + h * v + 0.5 * h**2 * ap),
                    x[idx["v"][k + 1]] - (v + h * ap),
                    x[idx["p"][k + 1]] - a,
                    x[idx["tau"][k + 1]] - tau_next,
                )
                direct.append((count, gap))
                lbg.append(np.zeros(gap.shape[0]))
                ubg.append(np.zeros(gap.shape[0]))
                count += gap.shape[0]
            first = count
            rows_k = list(by_point.get(("node", k), []))
            if k < K - 1:
                for c in range(C):
                    rows_k += by_point.get(("mid", c * ocp.S * N + k), [])
            for r in rows_k:
                new_row_of_old[r] = count
                count += 1
            lbg.append(ocp.lbg[rows_k])
            ubg.append(ocp.ubg[rows_k])
            if midlimits and k < K - 1:
                q, v, tau, a = (x[idx[s][k]] for s in ("q", "v", "tau", "a"))
                h = tau / N
                direct.append((count, q + 0.5 * h * v + 0.125 * h**2 * a * amax))
                lbg.append(lim.q_min.copy())
                ubg.append(lim.q_max.copy())
                count += n
            ngs.append(count - first)
        ng = count
        self.rows_of_point_rows = (  # TaskOcp's point rows of g -> their rows here
            np.array(sorted(new_row_of_old), int),
            np.array([new_row_of_old[r] for r in sorted(new_row_of_old)], int),
        )
        self.ng, self.ngs = ng, ngs
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)

        # the point functions on the stage layout
        lam_node = np.full((int(ocp.node_output_rows[-1]), K), -1)
        lam_mid = np.full((int(ocp.mid_output_rows[-1]), max(Mmid, 1)), -1)
        for row, new in new_row_of_old.items():
            kind, r, pt = point_of_row[row]
            (lam_node if kind == "node" else lam_mid)[r, pt] = new

        def at(block: str, k: int, p: int = 0, c: int = 0) -> np.ndarray | None:
            if block in ("yn", "ym"):
                return idx[block][k][p] if block == "yn" else idx[block][k][p][c]
            return idx[{"a_in": "p", "a_out": "a"}.get(block, block)][k]

        kinds = ocp.point_kinds(at, nx, lam_node, lam_mid if Mmid else None)

        # bounds: TaskOcp's, through the layout; τ / σ: the segment's duration bounds
        self.lbx = ocp.lbx[self.old_of_new].copy()
        self.ubx = ocp.ubx[self.old_of_new].copy()
        for k in range(1, K):  # p_k = a_{k-1}: bounded by the gap, not twice
            self.lbx[idx["p"][k]], self.ubx[idx["p"][k]] = -np.inf, np.inf

        # cost: TaskOcp's (Σ T_i + acceleration and jerk regularisation)
        opt = ocp.opt
        cost: Any = 0
        for k in range(K - 1):
            tau, a = x[idx["tau"][k]], x[idx["a"][k]]
            cost = cost + tau / N + opt.regularisation * (tau / N) * ca.sumsqr(a) / n
            if k > 0:
                cost = cost + opt.jerk_regularisation * ca.sumsqr(a - x[idx["p"][k]]) / (n * N)

        g_points = _scatter_values(kinds, x, nx, ng)
        place_rows = np.concatenate([r0 + np.arange(e.shape[0]) for r0, e in direct])
        place = ca.DM(
            ca.Sparsity.triplet(
                ng, len(place_rows), place_rows.tolist(), list(range(len(place_rows)))
            ),
            1.0,
        )
        g_direct = ca.vertcat(*[e for _, e in direct])
        self.g = g_points + place @ g_direct
        self.g_fun = ca.Function("g_stage", [x], [self.g])
        self.f_fun = ca.Function("f_stage", [x], [cost])

        problem = {"x": x, "f": cost, "g": self.g}
        if solver == "fatrop":
            self.solver = self._fatrop(problem, solver_options)
        else:
            self.solver = self._ipopt(problem, kinds, x, cost, place, g_direct, solver_options)

    def _fatrop(self, problem: dict, solver_options: dict) -> ca.Function:
        """FATROP with the stage structure given (``manual``). FATROP's nlpsol takes no custom
        derivative functions (those are options of CasADi's IPOPT interface): its Jacobian and
        Hessian are CasADi's AD of the expanded NLP, evaluated by CasADi's virtual machine."""
        opt = self.ocp.opt
        opts: dict[str, Any] = {
            "print_time": False,
            "error_on_fail": False,
            "expand": True,
            "structure_detection": "manual",
            "N": self.ocp.K - 1,
            "nx": self.nxs,
            "nu": self.nus,
            "ng": self.ngs,
            "equality": (self.lbg == self.ubg).tolist(),
            "fatrop": {
                "max_iter": int(opt.max_iter),
                "tol": float(opt.tol),
                "print_level": 5 if opt.verbose else 0,
                **solver_options,
            },
        }
        return ca.nlpsol("stage_ocp", "fatrop", problem, opts)

    def _ipopt(
        self,
        problem: dict,
        kinds: list[PointKind],
        x: Any,
        cost: Any,
        place: Any,
        g_direct: Any,
        solver_options: dict,
    ) -> ca.Function:
        """IPOPT on the stage layout with TaskOcp's derivatives: compiled per point (the same C
        as TaskOcp's, cached) plus SX of the direct rows and the cost."""
        opt, n, nx, ng = self.ocp.opt, self.ocp.n, self.nx, self.ng
        xs = ca.SX.sym("x", nx)
        lf, lg = ca.SX.sym("lf"), ca.SX.sym("lg", ng)
        gd = ca.Function("gd", [x], [g_direct]).expand()(xs)
        cost_s = ca.Function("c", [x], [cost]).expand()(xs)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", ng)
        l_rest = lf * cost_s + ca.dot(ca.mtimes(place.T, lg), gd)
        h_rest = ca.Function("h_rest", [xs, lf, lg], [ca.triu(ca.hessian(l_rest, xs)[0])])
        j_rest = ca.Function("j_rest", [xs], [place @ gd, place @ ca.jacobian(gd, xs)])
        flags = self.ocp.point_flags
        g_p, J_p = points_jacobian(kinds, x, nx, ng, f"ocp{n}", flags)
        g_r, J_r = j_rest(x)
        H = ca.triu(h_rest(x, lam_f, lam_g) + points_hessian(kinds, x, lam_g, nx, f"ocp{n}", flags))
        p = ca.MX.sym("p", 0, 1)
        jac = ca.Function(
            "nlp_jac_g", [x, p], [ca.densify(g_p + g_r), J_p + J_r], ["x", "p"], ["g", "jac_g_x"]
        )
        hess = ca.Function(
            "nlp_hess_l",
            [x, p, lam_f, lam_g],
            [H],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )
        ipopt = {**ipopt_options(opt), **solver_options}
        opts: dict[str, Any] = {
            "print_time": False,
            "error_on_fail": False,
            "expand": True,
            "jac_g": jac,
            "hess_lag": hess,
            "ipopt": ipopt,
        }
        return ca.nlpsol("stage_ocp", "ipopt", problem, opts)

    # ------------------------------------------------------------------ use
    def pack(self, x_old: np.ndarray) -> np.ndarray:
        """A :class:`TaskOcp` vector (``TaskOcp.pack``) in stage order."""
        return np.concatenate([np.asarray(x_old, float), [0.0]])[self.old_of_new]

    def unpack(self, w: np.ndarray) -> np.ndarray:
        """The :class:`TaskOcp` vector of a stage-ordered one."""
        return np.asarray(w, float)[self.new_of_old]

    def solve(self, x_old: np.ndarray) -> tuple[OcpResult, dict[str, Any]]:
        """Solve from a :class:`TaskOcp` start; the result in :class:`TaskOcp`'s terms, and
        the solver's statistics."""
        ocp = self.ocp
        t0 = time.perf_counter()
        with _stdout_to_stderr():
            sol = self.solver(
                x0=self.pack(x_old), lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg
            )
        wall = time.perf_counter() - t0
        st = self.solver.stats()
        xo = self.unpack(np.asarray(sol["x"]).reshape(-1))
        parts = ocp.unpack(xo)
        T = parts["T"].reshape(-1)
        h = np.repeat(T / ocp.N, ocp.N)
        a = parts["A"].T * ocp.robot.limits.a_max[None, :]
        res = OcpResult(
            t=np.concatenate([[0.0], np.cumsum(h)]),
            q=parts["Q"].T.copy(),
            qd=parts["V"].T.copy(),
            qdd=np.vstack([a, a[-1:]]),
            durations=T,
            success=bool(st.get("success", False)),
            status=str(st.get("return_status", "?")),
            iterations=int(st.get("iter_count", -1)),
            solve_time_s=wall,
            build_time_s=self.build_time_s,
            objective=float(sol["f"]),
            violations=ocp.violations(xo),
            t_wall_eval={
                k.replace("t_wall_", ""): float(v)
                for k, v in st.items()
                if k.startswith("t_wall_") and isinstance(v, float)
            },
        )
        return res, st
