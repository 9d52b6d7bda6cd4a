"""Constraint Jacobian and Hessian of the Lagrangian from compiled per-point derivatives.

The OCP's nonlinear constraints are a few point functions ``F(z, p)`` evaluated at many points
(every node, every check point): ``z`` gathers the point's decision variables from ``x``, ``p``
is constant per point. Their contribution to the Hessian of the Lagrangian is
``Σ_k S_kᵀ ∇²_z (λ_kᵀ F)(z_k, p_k) S_k`` and to the constraint Jacobian the rows
``∂F/∂z (z_k, p_k) S_k``. Each point's ``∇²_z (λᵀ F)`` and ``∂F/∂z`` is a small dense SX
expression: it is generated as C, compiled once with the machine's C compiler (cached by the
functions' serialised form, ``safemotion.codegen``; the point functions' libraries in
parallel), mapped over the points and scatter-added into the sparse upper triangle by one
constant sparse matrix product, instead of the expanded SX derivatives of the whole NLP
(evaluated by CasADi's virtual machine). Which rows and points of a point function are rows
of ``g`` comes from the OCP's constraint groups (:mod:`planner.groups`), through
``lam_index``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np

from safemotion.codegen import FLAGS, compile_functions

__all__ = ["RELAXATION_FLAGS", "PointKind", "points_hessian", "points_jacobian"]

RELAXATION_FLAGS: tuple[str, ...] = ("-O0",)
"""Compiler flags of the point functions of an OCP without safety rows (the certificate's
relaxations, ``plan --method nosafety``); the safe OCP's, which every plan calls, keep
:data:`safemotion.codegen.FLAGS`. Why: the node Hessian without safety is the one source on
which GCC's register allocation takes a minute at ``-O1`` (on the 2-core machine, another
job running: example-robot-data's xArm7 33 s CPU, 2.4 s at ``-O0``; the iiwa 67 s against
3.0 s; the safe node Hessians 11 s), and these problems run a few hundred iterations each,
where ``-O0`` calls take 1.2-1.7 times as long (xArm7 144 against 86 µs per point, the least
of three runs). The results are bitwise the same (no flag here reorders arithmetic)."""


@dataclasses.dataclass
class PointKind:
    """One point function and where its points read ``x`` and ``λ``.

    Attributes:
        f: SX function ``(z (nz,), p (np,)) -> (m,)``.
        z_index: (nz, P) indices into ``x`` of every point's ``z``; ``nx`` reads a constant 0.
        p_value: (np, P) parameters of every point.
        lam_index: (m, P) indices into ``λ_g`` of every output row; -1: the row is not a
            constraint of the NLP (multiplier 0).
    """

    f: ca.Function
    z_index: np.ndarray
    p_value: np.ndarray
    lam_index: np.ndarray


def _local_hessian(kind: PointKind, name: str) -> tuple[ca.Function, ca.Sparsity]:
    """SX ``(z, p, λ) -> nonzeros of ∇²_z (λᵀ F)`` and the local sparsity."""
    f = kind.f
    z = ca.SX.sym("z", f.size1_in(0))
    p = ca.SX.sym("p", f.size1_in(1))
    lam = ca.SX.sym("lam", f.size1_out(0))
    H = ca.hessian(ca.dot(lam, f(z, p)), z)[0]
    return ca.Function(name, [z, p, lam], [_nonzeros(H)]), H.sparsity()


def _local_jacobian(kind: PointKind, name: str) -> tuple[ca.Function, ca.Sparsity]:
    """SX ``(z, p) -> (F, nonzeros of ∂F/∂z)`` and the local sparsity of ∂F/∂z."""
    f = kind.f
    z = ca.SX.sym("z", f.size1_in(0))
    p = ca.SX.sym("p", f.size1_in(1))
    F = f(z, p)
    J = ca.jacobian(F, z)
    return ca.Function(name, [z, p], [F, _nonzeros(J)]), J.sparsity()


def _nonzeros(A: Any) -> Any:
    return ca.vertcat(*A.nonzeros()) if A.nnz() else ca.SX(0, 1)


def _scatter(shape: tuple[int, int], rows: Any, cols: Any, srcs: Any, values: Any) -> Any:
    """Sparse MX of ``shape`` whose entry (rows[i], cols[i]) sums ``values[srcs[i]]``."""
    r, c, s = (np.concatenate(a) if len(a) else np.zeros(0, int) for a in (rows, cols, srcs))
    nrow = shape[0]
    lin = c * nrow + r  # column-major linear index: sorted unique = the CCS nonzero order
    uniq = np.unique(lin)
    sp = ca.Sparsity.triplet(nrow, shape[1], (uniq % nrow).tolist(), (uniq // nrow).tolist())
    dest = np.searchsorted(uniq, lin)
    scatter = ca.DM(ca.Sparsity.triplet(sp.nnz(), values.shape[0], dest.tolist(), s.tolist()), 1.0)
    return ca.MX(sp, ca.mtimes(scatter, values))


def _gather(xe: Any, index: np.ndarray) -> Any:
    """MX (rows, P) of ``xe[index]`` for an integer (rows, P) index."""
    return ca.reshape(xe[np.asarray(index, int).reshape(-1, order="F").tolist()], *index.shape)


def points_hessian(
    kinds: list[PointKind],
    x: Any,
    lam_g: Any,
    nx: int,
    name: str = "pts",
    flags: tuple[str, ...] = FLAGS,
) -> Any:
    """Upper triangle (nx, nx) of ``Σ_points S_kᵀ ∇²(λ_kᵀ F) S_k`` as an MX of ``x``, ``λ_g``.

    Args:
        kinds: The point functions.
        x: MX (nx,) decision variables; lam_g: MX (ng,) constraint multipliers.
        nx: Number of decision variables.
        name: Prefix of the compiled functions.
        flags: Compiler flags (:data:`RELAXATION_FLAGS` for an OCP without safety).
    """
    xe = ca.vertcat(x, ca.MX.zeros(1, 1))
    ng = lam_g.shape[0]
    le = ca.vertcat(lam_g, ca.MX.zeros(1, 1))
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    srcs: list[np.ndarray] = []
    vals: list[Any] = []
    offset = 0
    local = [(kind, *_local_hessian(kind, f"{name}_hess{i}")) for i, kind in enumerate(kinds)]
    local = [(kind, hfun, sp) for kind, hfun, sp in local if sp.nnz()]
    compiled = compile_functions([hfun for _, hfun, _ in local], flags)
    for (kind, _, sp), hfun in zip(local, compiled, strict=True):
        P = kind.z_index.shape[1]
        zi = np.asarray(kind.z_index, int)
        L = _gather(le, np.where(kind.lam_index < 0, ng, kind.lam_index))
        out = hfun.map(P, "serial")(_gather(xe, zi), ca.DM(kind.p_value), L)
        vals.append(ca.vec(out))
        a, b = (np.asarray(t) for t in sp.get_triplet())
        for k in range(P):
            ga, gb = zi[a, k], zi[b, k]
            idx = np.flatnonzero((ga < nx) & (gb < nx) & ((ga < gb) | (a == b)))
            rows.append(ga[idx])
            cols.append(gb[idx])
            srcs.append(offset + k * sp.nnz() + idx)
        offset += P * sp.nnz()
    if not vals:
        return ca.MX(nx, nx)
    return _scatter((nx, nx), rows, cols, srcs, ca.vertcat(*vals))


def points_jacobian(
    kinds: list[PointKind],
    x: Any,
    nx: int,
    ng: int,
    name: str = "pts",
    flags: tuple[str, ...] = FLAGS,
) -> tuple[Any, Any]:
    """The point functions' rows of ``g`` (sparse (ng, 1)) and of ``∂g/∂x`` (sparse (ng, nx)).

    Rows of ``g`` are the point outputs with ``lam_index >= 0`` (each row from one point);
    ``flags``: as :func:`points_hessian`'s.
    """
    xe = ca.vertcat(x, ca.MX.zeros(1, 1))
    g_rows: list[np.ndarray] = []
    g_srcs: list[np.ndarray] = []
    j_rows: list[np.ndarray] = []
    j_cols: list[np.ndarray] = []
    j_srcs: list[np.ndarray] = []
    g_vals: list[Any] = []
    j_vals: list[Any] = []
    g_off = j_off = 0
    local = [_local_jacobian(kind, f"{name}_jac{i}") for i, kind in enumerate(kinds)]
    compiled = compile_functions([jfun for jfun, _ in local], flags)
    for kind, (_, sp), jfun in zip(kinds, local, compiled, strict=True):
        P = kind.z_index.shape[1]
        zi = np.asarray(kind.z_index, int)
        li = np.asarray(kind.lam_index, int)
        m = li.shape[0]
        F, J = jfun.map(P, "serial")(_gather(xe, zi), ca.DM(kind.p_value))
        g_vals.append(ca.vec(F))
        j_vals.append(ca.vec(J))
        a, b = (np.asarray(t) for t in sp.get_triplet())
        for k in range(P):
            used = np.flatnonzero(li[:, k] >= 0)
            g_rows.append(li[used, k])
            g_srcs.append(g_off + k * m + used)
            gr, gc = li[a, k], zi[b, k]
            idx = np.flatnonzero((gr >= 0) & (gc < nx))
            j_rows.append(gr[idx])
            j_cols.append(gc[idx])
            j_srcs.append(j_off + k * sp.nnz() + idx)
        g_off += P * m
        j_off += P * sp.nnz()
    g = _scatter((ng, 1), g_rows, [np.zeros_like(r) for r in g_rows], g_srcs, ca.vertcat(*g_vals))
    J = _scatter((ng, nx), j_rows, j_cols, j_srcs, ca.vertcat(*j_vals))
    return g, J
