"""Planner: the compiled per-point derivatives equal CasADi's own, and its Jacobian is the
finite-difference Jacobian of the constraints.

The OCP hands IPOPT a Jacobian and a Hessian of the Lagrangian scattered from compiled
per-point pieces (planner.compiled); an index slip there would not fail loudly, IPOPT would
just converge badly or to a wrong point. So every configuration the planner builds (safety on
and off, trocar) is compared entry by entry against CasADi's automatic derivatives of the
same NLP (``compiled=False``) at random points, on the free mesh (the default) and the
uniform grid.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from planner.ocp import OcpOptions, TaskOcp
from safemotion.scenario import load_scenario, load_scenario_dict
from tests.test_planner_ocp import _small

ROOT = Path(__file__).resolve().parents[1] / "scenarios"


def _derivatives(sc, **kw):
    out = {}
    for compiled in (True, False):
        ocp = TaskOcp(
            sc, OcpOptions.from_scenario(sc, nodes_per_segment=3, compiled=compiled, **kw)
        )
        rng = np.random.default_rng(1)
        lo = np.where(np.isfinite(ocp.lbx), ocp.lbx, -1.0)
        hi = np.where(np.isfinite(ocp.ubx), ocp.ubx, 1.0)
        x = rng.uniform(np.maximum(lo, -2.0), np.minimum(hi, 2.0))
        lam = rng.normal(size=ocp.g.shape[0])
        H = ocp.solver.get_function("nlp_hess_l")(x, [], 0.7, lam)
        g, J = ocp.solver.get_function("nlp_jac_g")(x, [])
        out[compiled] = (ca.DM(H).full(), np.asarray(g).ravel(), ca.DM(J).full(), ocp, x)
    return out


@pytest.mark.parametrize(
    ("name", "kw"),
    [
        ("small", {}),
        ("small", {"safety": False}),
        ("rcm_ur5", {"interval_ratio": 2}),  # the scenario runs on the uniform grid
        ("small", {"interval_ratio": 1}),
    ],
    ids=["safety", "no_safety", "trocar", "uniform_grid"],
)
def test_compiled_derivatives_equal_casadis(name, kw):
    sc = (
        load_scenario_dict(_small(), "small")
        if name == "small"
        else load_scenario(ROOT / f"{name}.yaml").segments_scenario(0, 2)  # its first two
    )
    assert name == "small" or sc.trocar is not None
    d = _derivatives(sc, **kw)
    (Hc, gc, Jc, ocp, x), (Ha, ga, Ja, _, _) = d[True], d[False]
    assert Hc.shape == Ha.shape and Jc.shape == Ja.shape
    np.testing.assert_allclose(gc, ga, rtol=0, atol=1e-12 * max(1.0, np.abs(ga).max()))
    np.testing.assert_allclose(Jc, Ja, rtol=0, atol=1e-9 * max(1.0, np.abs(Ja).max()))
    np.testing.assert_allclose(Hc, Ha, rtol=0, atol=1e-9 * max(1.0, np.abs(Ha).max()))
    # and the Jacobian is the derivative of g (central differences along a random direction)
    rng = np.random.default_rng(2)
    dx = rng.normal(size=x.shape)
    eps = 1e-6
    fd = (np.asarray(ocp.g_fun(x + eps * dx)) - np.asarray(ocp.g_fun(x - eps * dx))).ravel() / (
        2 * eps
    )
    np.testing.assert_allclose(Jc @ dx, fd, rtol=1e-5, atol=1e-5 * max(1.0, np.abs(fd).max()))


def test_the_relaxations_point_functions_compile_at_their_own_flags_to_the_same_numbers(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Without safety rows the point functions are compiled with RELAXATION_FLAGS (quick to
    compile), with them at the default flags; the relaxation's derivatives are bitwise those
    that the default flags give."""
    import planner.compiled as pc
    from safemotion.codegen import FLAGS

    sc = load_scenario_dict(_small(), "small")

    def derivatives(safety: bool) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        ocp = TaskOcp(sc, OcpOptions.from_scenario(sc, nodes_per_segment=3, safety=safety))
        rng = np.random.default_rng(3)
        x = rng.uniform(-1.0, 1.0, size=ocp.lbx.shape)
        lam = rng.normal(size=ocp.g.shape[0])
        H = ca.DM(ocp.solver.get_function("nlp_hess_l")(x, [], 0.7, lam)).full()
        J = ca.DM(ocp.solver.get_function("nlp_jac_g")(x, [])[1]).full()
        return H, J, ocp.point_flags

    assert derivatives(True)[2] == FLAGS
    H0, J0, flags = derivatives(False)
    assert flags == pc.RELAXATION_FLAGS != FLAGS
    monkeypatch.setattr(pc, "RELAXATION_FLAGS", FLAGS)
    H1, J1, flags = derivatives(False)
    assert flags == FLAGS
    np.testing.assert_array_equal(H0, H1)
    np.testing.assert_array_equal(J0, J1)
