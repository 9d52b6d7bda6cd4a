"""Safety of every POI's faces at the moving nodes and the check points (division-free
residual of the face's curve), the lifted ``M y = Jvᵀ v`` and the hidden faces' prediction.

For POI p and face f with curve c: ``r(k s, k w) <= 0`` with ``s = |v|²``, ``w = yᵀ M(q) y``,
``M(q) y = Jvᵀ v`` and ``k = (1 − safety_margin)⁻²`` (the curve's condition at speed
``|v| / (1 − margin)``); ``r`` is the curve's root form ``c.speed_residual_root`` where it
has one (degree 2 in the velocity), else ``c.speed_residual``. ``M y`` is ``RNEA(q, 0, y)``
without gravity (O(n), much smaller than the twin's mass matrix).

Why ``w = yᵀ M y`` and not ``(Jvᵀ v)ᵀ y``: the two are equal where the lifted equality
holds (both are ``vᵀ Λ⁻¹ v``), but only the first is never negative at the iterates that
break it, and the root form takes ``sqrt(a² + C w)``. Measured on the toppra start of every
shipped scenario (``bench/bench_planner.py``): the root form with ``yᵀ M y`` needs fewer
IPOPT iterations than the polynomial on each (``rcm_panda`` 185 against 379), the root form
with ``(Jvᵀ v)ᵀ y`` 895 on ``rcm_panda`` (iterates with ``a² + C w`` near 0), the polynomial
with ``yᵀ M y`` more than with ``(Jvᵀ v)ᵀ y``. Hidden faces (exposure table of
:mod:`planner.ocp`) get no speed limit but ``v·a − (c_f − grazing_cos) n(v) <= 0``: the motion
stays outside the face's exposure cone by the controller's margin (``n``: :func:`hidden_row`).
At rest nodes both are off: the residual's gradient vanishes there and it holds trivially.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from planner.groups.base import ConstraintGroup, GroupContext, Nlp, Point, Rows

RESIDUAL_SCALE = 0.0625
"""The polynomial residual in units of (0.5 m/s)⁴ (O(1) near the limit)."""

ROOT_RESIDUAL_SCALE = 0.25
"""The root-form residual in units of (0.5 m/s)²."""


def speed_row(curve: Any, s: Any, w: Any) -> Any:
    """The scaled safety row of ``curve`` at ``s = |v|²``, ``w = vᵀ Λ⁻¹ v`` (module
    docstring): the root form where the curve has one, else the polynomial residual."""
    root = curve.speed_residual_root(s, w)
    if root is not None:
        return root / ROOT_RESIDUAL_SCALE
    return curve.speed_residual(s, w) / RESIDUAL_SCALE


SPEED_SMOOTHING = 1e-3
"""ε [m/s] of the smooth speed bounds ``sqrt(|v|² + ε²) (− ε)`` of the hidden-face row."""


def hidden_row(va: Any, s: Any, factor: float) -> Any:
    """Hidden-face row ``v·a − factor · n(v)`` (<= 0 enforced) for ``va = v·a`` [m/s] and
    ``s = |v|²`` [m²/s²]: ``n(v) <= |v|`` for ``factor >= 0`` and ``>= |v|`` otherwise, so the
    row implies ``v·a <= factor |v|`` (cosine at most ``factor``) and is smooth at rest."""
    root = ca.sqrt(s + SPEED_SMOOTHING**2)
    n = root - SPEED_SMOOTHING if factor >= 0 else root
    return va - factor * n


def _names(poi: str) -> tuple[str, str, str]:
    return f"lifted ({poi})", f"safety ({poi})", f"exposure ({poi})"


class Safety(ConstraintGroup):
    """Per POI: the lifted equality (n rows), one residual and one exposure row per face."""

    name = "safety"

    def active(self, ctx: GroupContext) -> bool:
        return ctx.use_safety

    def _outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        def build() -> dict[str, Any]:
            twin, sc, n = ctx.robot.casadi, ctx.sc, ctx.n
            k = 1.0 / (1.0 - ctx.opt.safety_margin) ** 2
            zero = ca.DM.zeros(n)
            out: dict[str, Any] = {}
            for poi, y in zip(sc.pois, pt.ys, strict=True):
                J = twin.frame_jacobian_expr(pt.q, poi.frame)
                _, Rp = twin.frame_pose_expr(pt.q, poi.frame)
                Jv = J[:3, :]
                vp = Jv @ pt.v
                f = Jv.T @ vp
                My = twin.rnea_expr(pt.q, zero, y, gravity=False)
                if sc.with_armature:
                    My = My + ca.DM(ctx.robot.armature) * y
                s = ca.dot(vp, vp)
                w = ca.dot(y, My)
                res, dots = [], []
                for face in poi.faces:
                    res.append(speed_row(face.curve, k * s, k * w))
                    if face.axis is None:
                        dots.append(ca.SX(0))
                    else:
                        va = ca.dot(vp, Rp @ ca.DM(face.axis))
                        factor = face.exposure_cos - ctx.opt.grazing_cos
                        dots.append(hidden_row(va, s, factor))
                lifted, safety, exposure = _names(poi.name)
                out[lifted] = My - f
                out[safety] = ca.vertcat(*res)
                out[exposure] = ca.vertcat(*dots)
            return out

        return dict(pt.shared("safety", build))

    def node_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        return self._outputs(ctx, pt)

    def mid_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        return self._outputs(ctx, pt)

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        out: list[Rows] = []
        for j, poi in enumerate(ctx.sc.pois):
            lo_r, hi_r, lo_d, hi_d = self.bounds(ctx, nlp, j, len(poi.faces))
            lifted, safety, exposure = _names(poi.name)
            eq = f"lifted M y = Jv^T v ({poi.name})"
            res, exp = f"safety ({poi.name})", f"exposure prediction ({poi.name})"
            out += [
                Rows.at_nodes(eq, lifted, 0, 0),
                Rows.at_nodes(res, safety, lo_r[0], hi_r[0]),
                Rows.at_nodes(exp, exposure, lo_d[0], hi_d[0]),
            ]
            if nlp.has_checks:
                out += [
                    Rows.at_checks(eq, lifted, 0, 0),
                    Rows.at_checks(res, safety, lo_r[1], hi_r[1]),
                    Rows.at_checks(exp, exposure, lo_d[1], hi_d[1]),
                ]
        return out

    @staticmethod
    def bounds(
        ctx: GroupContext, nlp: Nlp, j: int, F: int
    ) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
        """Bounds (nodes, check points) of the residual and exposure rows of POI j, point by
        point (F faces each) in the order of ``nlp.nodes`` and of the check points."""
        inf = np.inf
        n_checks = sum(len(c) for c in nlp.segment_checks)
        col = {k: c for c, k in enumerate(nlp.nodes)}
        shapes = ((F, len(nlp.nodes)), (F, n_checks))
        lo_r = [np.full(sh, -inf) for sh in shapes]
        hi_r = [np.full(sh, inf) for sh in shapes]
        lo_d = [np.full(sh, -inf) for sh in shapes]
        hi_d = [np.full(sh, inf) for sh in shapes]
        for i, kinds in enumerate(ctx.exposure):
            node_idx = [col[k] for k in nlp.segment_nodes[i]]
            mid_idx = nlp.segment_checks[i]
            for f, kind in enumerate(kinds[j]):
                for arr_r, arr_d, idx in (
                    (hi_r[0], hi_d[0], node_idx),
                    (hi_r[1], hi_d[1], mid_idx),
                ):
                    if kind == "hidden":
                        arr_d[f, idx] = np.minimum(arr_d[f, idx], 0.0)
                    else:
                        arr_r[f, idx] = 0.0
        for k in nlp.rest_nodes:
            hi_r[0][:, col[k]] = inf
            hi_d[0][:, col[k]] = inf
        # where one face is hidden on one side of a non-rest node and exposed on the other,
        # the exposed side wins (the hidden prediction is dropped)
        hi_d[0][np.isfinite(hi_r[0])] = inf
        return (
            [x.T.reshape(-1) for x in lo_r],
            [x.T.reshape(-1) for x in hi_r],
            [x.T.reshape(-1) for x in lo_d],
            [x.T.reshape(-1) for x in hi_d],
        )
