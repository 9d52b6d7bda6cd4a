"""Tests of safemotion.safety.curves."""

from __future__ import annotations

import math
from importlib import resources
from typing import Any

import casadi as ca
import numpy as np
import pytest
import yaml

from safemotion.exceptions import CurveError, SafemotionError
from safemotion.safety import curves as C
from safemotion.safety.curves import (
    CURVE_TYPES,
    ReducedMassCurve,
    SafetyCurve,
    ShiftedCurve,
    TableCurve,
    available_regions,
    builtin_curve,
    builtin_curve_names,
    curve_from_spec,
    energy_limit,
    energy_limit_geometry,
    energy_limit_region,
    iso_force_limit,
    iso_pressure_limit,
    sphere_12_5mm_surrogate,
)


def _iso_yaml() -> dict:
    text = resources.files("safemotion").joinpath("data", "iso_ts_15066_body_regions.yaml")
    return yaml.safe_load(text.read_text(encoding="utf-8"))


def _all_curves() -> dict[str, SafetyCurve]:
    table = TableCurve([0.5, 2.0, 8.0, 20.0], [2.5, 1.5, 1.0, 1.0], name="t")
    return {
        "iso_force": iso_force_limit("hand_fingers"),
        "iso_force_qs": iso_force_limit("skull_forehead", transient=False),
        "iso_pressure": iso_pressure_limit("chest", 1e-4),
        "energy": energy_limit(0.375, 2.0),
        "energy_clamped": energy_limit(0.02, math.inf),
        "energy_region": energy_limit_region("lower_arm_wrist"),
        "energy_geometry": energy_limit_geometry("unconstrained_hand_forearm", "edge"),
        "sphere": sphere_12_5mm_surrogate(),
        "table": table,
        "shifted": ShiftedCurve(iso_force_limit("chest"), scale=0.8, offset=-0.2),
        "shifted_table": ShiftedCurve(table, scale=1.3, offset=0.1),
        "shifted_scale_only": ShiftedCurve(sphere_12_5mm_surrogate(), scale=0.7),
    }


CURVES = _all_curves()
GRID = np.linspace(0.1, 50.0, 2000)


# ---------------------------------------------------------------------------- ISO values


def test_iso_force_reproduces_check_values() -> None:
    data = _iso_yaml()
    assert data["check_values"], "reference data has check values"
    n = 0
    for region, points in data["check_values"].items():
        curve = iso_force_limit(region)
        for m, v in points.items():
            assert curve(float(m)) == pytest.approx(v, abs=0.01), (region, m)
            n += 1
    assert n == 16


def test_iso_force_formula_units() -> None:
    # chest: F = 2 * 140 N, k = 25 N/mm, m_H = 40 kg -> C = 280^2 / 25000
    c = iso_force_limit("chest")
    c_value = c.C
    assert c_value == pytest.approx(280.0**2 / 25000.0)
    assert c.m_H == 40.0
    mu = 1.0 / (1.0 / 40.0 + 1.0 / 3.0)
    assert c(3.0) == pytest.approx(280.0 / math.sqrt(mu * 25000.0), rel=1e-12)
    qs = iso_force_limit("chest", transient=False)
    assert qs(3.0) == pytest.approx(0.5 * c(3.0), rel=1e-12)


def test_iso_pressure_limit() -> None:
    # chest lowest p_qs = sternum 120 N/cm^2 -> transient 240 N/cm^2 = 2.4e6 Pa on 1 cm^2 = 240 N
    c = iso_pressure_limit("chest", 1e-4)
    assert "sternum" in c.name
    c_value = c.C
    assert c_value == pytest.approx(240.0**2 / 25000.0)
    pect = iso_pressure_limit("chest", 1e-4, location="pectoral_muscle")
    assert pect(2.0) > c(2.0)
    with pytest.raises(CurveError, match="sternum"):
        iso_pressure_limit("chest", 1e-4, location="nose")
    with pytest.raises(CurveError, match="area"):
        iso_pressure_limit("chest", 0.0)


@pytest.mark.parametrize("region", ["skull_forehead", "face"])
def test_transient_not_allowed(region: str) -> None:
    with pytest.raises(CurveError, match="not permitted"):
        iso_force_limit(region)
    with pytest.raises(CurveError, match="not permitted"):
        iso_pressure_limit(region, 1e-4)
    with pytest.raises(CurveError, match="not permitted"):
        energy_limit_region(region)
    iso_force_limit(region, transient=False)  # quasi-static is allowed


def test_unknown_region_lists_choices() -> None:
    with pytest.raises(CurveError, match="hand_fingers") as info:
        iso_force_limit("elbow")
    assert isinstance(info.value, SafemotionError)
    assert "chest" in available_regions()
    assert len(available_regions()) == 12


def test_energy_constructors() -> None:
    e = energy_limit(0.375, 2.0)
    e_c = e.C
    assert e_c == pytest.approx(0.75)
    assert e.v_saturation == pytest.approx(math.sqrt(0.75 / 2.0))
    r = energy_limit_region("hand_fingers")
    assert r.E_max == pytest.approx(0.49)
    assert r.m_H == 0.6
    g = energy_limit_geometry("unconstrained_hand_forearm", "edge")
    assert g.E_max == pytest.approx(0.375)
    assert g.m_H == 2.0
    assert energy_limit_geometry("unconstrained_upper_arm_torso", "wedge").m_H == 40.0
    clamp = energy_limit_geometry("constrained", "sheet")
    assert math.isinf(clamp.m_H)
    assert clamp(4.0) == pytest.approx(math.sqrt(2 * 0.11 / 4.0))
    with pytest.raises(CurveError, match="not permitted"):
        energy_limit_region("head_face")
    with pytest.raises(CurveError, match="not permitted"):
        energy_limit_geometry("head_eye", "edge")
    with pytest.raises(CurveError, match="lower_arm_wrist"):
        energy_limit_region("neck")
    with pytest.raises(CurveError, match="edge"):
        energy_limit_geometry("constrained", "needle")
    with pytest.raises(CurveError, match="constrained"):
        energy_limit_geometry("foot", "edge")
    with pytest.raises(CurveError):
        energy_limit(-1.0, 2.0)
    with pytest.raises(CurveError):
        ReducedMassCurve(1.0, 0.0, "x")


def test_sphere_surrogate_is_labelled_and_saturates() -> None:
    s = sphere_12_5mm_surrogate()
    assert "surrogate" in s.name.lower()
    assert "surrogate" in s.describe().lower()
    m = np.linspace(0.5, 20.0, 200)
    v = s(m)
    assert np.all(np.diff(v) < 0)
    assert v[0] > 1.5 * v[-1]  # falls clearly ...
    assert v[-1] < 1.06 * s.v_saturation  # ... and saturates by 20 kg


# ------------------------------------------------------------------- shape and backends


@pytest.mark.parametrize("key", list(CURVES))
def test_non_increasing(key: str) -> None:
    v = CURVES[key](GRID)
    assert v.shape == GRID.shape
    assert np.all(np.isfinite(v))
    assert np.all(np.diff(v) <= 1e-15)
    assert np.all(v >= 0.0)


@pytest.mark.parametrize("key", list(CURVES))
def test_backends_agree(key: str) -> None:
    curve = CURVES[key]
    masses = np.concatenate([GRID[::50], [0.5, 2.0, 8.0, 20.0, 60.0]])
    v_np = curve(masses)
    assert isinstance(v_np, np.ndarray)
    v_float = np.array([curve(float(m)) for m in masses])
    assert all(isinstance(curve(float(m)), float) for m in masses[:3])
    x = ca.SX.sym("m")
    expr = curve(x)
    assert isinstance(expr, ca.SX)
    f = ca.Function("f", [x], [expr])
    v_sx = np.array([float(f(m)) for m in masses])
    # vector SX input evaluates elementwise
    xv = ca.SX.sym("mv", masses.size)
    v_sx_vec = np.asarray(ca.Function("g", [xv], [curve(xv)])(masses)).ravel()
    mx = ca.MX.sym("m")
    v_mx = np.array([float(ca.Function("h", [mx], [curve(mx)])(m)) for m in masses[:5]])
    v_dm = curve(ca.DM(masses))
    assert isinstance(v_dm, ca.DM)
    np.testing.assert_allclose(v_float, v_np, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v_sx, v_np, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v_sx_vec, v_np, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v_mx, v_np[:5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(v_dm).ravel(), v_np, rtol=0, atol=1e-12)


def test_numpy_shape_preserved_and_int_input() -> None:
    c = CURVES["iso_force"]
    m = np.array([[1.0, 2.0], [3.0, 4.0]])
    assert c(m).shape == (2, 2)
    assert isinstance(c(2), float)
    assert c(np.float32(2.0)) == pytest.approx(c(2.0))
    with pytest.raises(CurveError):
        c("heavy")


# ------------------------------------------------------------------------------ residual


def _rng_sw(n: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    s = 10.0 ** rng.uniform(-3, 1.3, n)  # speeds ~0.03 .. 4.5 m/s
    m = 10.0 ** rng.uniform(-1, 1.7, n)  # masses 0.1 .. 50 kg
    return s, s / m


@pytest.mark.parametrize("key", list(CURVES))
def test_residual_sign(key: str) -> None:
    curve = CURVES[key]
    s, w = _rng_sw()
    reference = s - curve(s / w) ** 2
    res = curve.speed_residual(s, w)
    assert isinstance(res, np.ndarray)
    clear = np.abs(reference) > 1e-9
    assert clear.sum() > 1500
    np.testing.assert_array_equal(np.sign(res[clear]), np.sign(reference[clear]))
    # float path agrees with the numpy path
    assert curve.speed_residual(float(s[0]), float(w[0])) == pytest.approx(res[0], rel=1e-12)


def test_reduced_mass_residual_is_division_free() -> None:
    c = iso_force_limit("chest")
    s, w = ca.SX.sym("s"), ca.SX.sym("w")
    expr = c.speed_residual(s, w)
    assert "/" not in str(expr)
    # explicit formula m_H s^2 - C (m_H w + s) up to the positive factor m_H
    sv, wv = 0.7, 0.3
    brief = c.m_H * sv**2 - c.C * (c.m_H * wv + sv)
    assert float(ca.Function("r", [s, w], [expr])(sv, wv)) == pytest.approx(brief / c.m_H)
    # defined at zero velocity (s = w = 0)
    assert c.speed_residual(0.0, 0.0) == 0.0
    # scale-only ShiftedCurve reuses the division-free form
    sh = ShiftedCurve(c, scale=0.5)
    assert "/" not in str(sh.speed_residual(s, w))


@pytest.mark.parametrize("key", list(CURVES))
def test_root_residual_sign_matches_the_curve(key: str) -> None:
    """The root form, where a curve has one, has the sign of ``s - v_safe(s/w)^2``; a
    curve without one says so (None), and a shifted curve has one only without offset."""
    curve = CURVES[key]
    s, w = _rng_sw()
    root = curve.speed_residual_root(s, w)
    if root is None:
        assert not isinstance(curve, ReducedMassCurve)
        if isinstance(curve, ShiftedCurve):
            assert curve.offset != 0.0 or curve.base.speed_residual_root(s, w) is None
        return
    reference = s - curve(s / w) ** 2
    clear = np.abs(reference) > 1e-9
    assert clear.sum() > 1500
    np.testing.assert_array_equal(np.sign(root[clear]), np.sign(reference[clear]))
    assert curve.speed_residual_root(float(s[0]), float(w[0])) == pytest.approx(root[0], rel=1e-12)


def test_generic_residual_at_zero_speed_is_safe() -> None:
    for key in ("table", "shifted", "shifted_table"):
        r = CURVES[key].speed_residual(0.0, 0.0)
        assert math.isfinite(r) and r < 0.0


@pytest.mark.parametrize(
    ("form", "key"),
    [("speed_residual", k) for k in ("iso_force", "energy_clamped", "table", "shifted", "sphere")]
    + [("speed_residual_root", k) for k in ("iso_force", "energy_clamped")],
)
def test_residual_gradient_matches_finite_differences(form: str, key: str) -> None:
    residual = getattr(CURVES[key], form)
    s, w = ca.SX.sym("s"), ca.SX.sym("w")
    expr = residual(s, w)
    grad = ca.Function("g", [s, w], [ca.jacobian(expr, ca.vertcat(s, w))])
    rng = np.random.default_rng(7)
    for _ in range(20):
        sv = float(10.0 ** rng.uniform(-2, 0.5))
        mv = float(10.0 ** rng.uniform(-0.5, 1.5))
        wv = sv / mv
        g = np.asarray(grad(sv, wv)).ravel()
        hs, hw = 1e-6 * sv, 1e-6 * wv
        fd_s = (residual(sv + hs, wv) - residual(sv - hs, wv)) / (2 * hs)
        fd_w = (residual(sv, wv + hw) - residual(sv, wv - hw)) / (2 * hw)
        scale = 1.0 + np.abs(g)
        # kinks of the table/clip are crossed with probability ~0; tolerance covers FD error
        np.testing.assert_allclose(g, [fd_s, fd_w], rtol=0, atol=1e-5 * scale.max())


# ------------------------------------------------------------------------------ TableCurve


def test_table_interpolation_and_extrapolation() -> None:
    t = TableCurve([1.0, 5.0, 20.0], [2.0, 1.0, 0.8])
    assert t(0.1) == 2.0
    assert t(3.0) == pytest.approx(1.5)
    assert t(12.5) == pytest.approx(0.9)
    assert t(100.0) == pytest.approx(0.8)
    assert t(math.inf) == pytest.approx(0.8)
    np.testing.assert_allclose(t.masses, [1, 5, 20])
    assert "TableCurve" in repr(t)


@pytest.mark.parametrize(
    ("masses", "speeds", "match"),
    [
        ([1.0, 2.0, 3.0], [2.0, 2.5, 1.0], "index 1"),  # not monotone
        ([1.0, 3.0, 2.0], [2.0, 1.5, 1.0], "index 2"),  # unsorted masses
        ([1.0, 1.0], [2.0, 1.0], "index 1"),  # repeated mass
        ([1.0], [2.0], "at least 2"),  # too few points
        ([1.0, 2.0], [2.0, -1.0], "index 1"),  # negative speed
        ([1.0, 2.0], [0.0, 0.0], "index 0"),  # zero speed
        ([1.0, 2.0], [2.0], "lengths"),
        ([1.0, float("nan")], [2.0, 1.0], "finite"),
    ],
)
def test_table_validation(masses: list[float], speeds: list[float], match: str) -> None:
    with pytest.raises(CurveError, match=match):
        TableCurve(masses, speeds)


def test_shifted_curve() -> None:
    base = sphere_12_5mm_surrogate()
    sh = ShiftedCurve(base, scale=2.0, offset=-0.5)
    assert sh(1.0) == pytest.approx(2.0 * base(1.0) - 0.5)
    clipped = ShiftedCurve(base, offset=-1.0)
    assert clipped(20.0) == 0.0
    with pytest.raises(CurveError, match="scale"):
        ShiftedCurve(base, scale=0.0)
    with pytest.raises(CurveError, match="scale"):
        ShiftedCurve(base, scale=-1.0)
    assert "ShiftedCurve" in repr(sh) and "surrogate" in sh.describe()


# ------------------------------------------------------------------------------ factory


def test_curve_from_spec_all_types() -> None:
    specs: list[dict[str, Any]] = [
        {"type": "iso_force", "region": "hand_fingers"},
        {"type": "iso_force", "region": "face", "transient": False},
        {"type": "iso_pressure", "region": "chest", "area_cm2": 1.0},
        {"type": "iso_pressure", "region": "chest", "area_m2": 1e-4, "location": "sternum"},
        {"type": "energy", "E_max_J": 0.375, "m_H_kg": 2.0},
        {"type": "energy_region", "region": "chest"},
        {"type": "energy_geometry", "body": "unconstrained_hand_forearm", "geometry": "edge"},
        {"type": "sphere_surrogate"},
        {"type": "table", "masses_kg": [1, 5, 20], "speeds_m_s": [2.0, 1.0, 0.8]},
        {"type": "table", "points": [[1, 2.0], [5, 1.0]]},
    ]
    seen = set()
    for spec in specs:
        curve = curve_from_spec(spec)
        assert isinstance(curve, SafetyCurve)
        assert curve(2.0) > 0.0
        seen.add(spec["type"])
    assert seen == set(CURVE_TYPES)
    a = curve_from_spec({"type": "iso_pressure", "region": "chest", "area_cm2": 1.0})
    b = iso_pressure_limit("chest", 1e-4)
    assert a(3.0) == pytest.approx(b(3.0), rel=1e-12)
    g = curve_from_spec(specs[6])
    assert g(2.0) == pytest.approx(energy_limit(0.375, 2.0)(2.0))


def test_curve_from_spec_shift_and_name() -> None:
    sh = curve_from_spec({"type": "sphere_surrogate", "scale": 1.5, "offset": 0.1, "name": "x"})
    assert isinstance(sh, ShiftedCurve) and sh.name == "x"
    assert sh(2.0) == pytest.approx(1.5 * sphere_12_5mm_surrogate()(2.0) + 0.1)
    assert curve_from_spec({"type": "sphere_surrogate", "name": "y"}).name == "y"


def test_curve_from_spec_errors() -> None:
    with pytest.raises(CurveError, match="unknown curve type 'banana'") as info:
        curve_from_spec({"type": "banana"})
    for t in CURVE_TYPES:
        assert t in str(info.value)
    with pytest.raises(CurveError, match="type"):
        curve_from_spec({})
    with pytest.raises(CurveError, match="hand_fingers"):
        curve_from_spec({"type": "iso_force", "region": "tail"})
    with pytest.raises(CurveError, match="region"):
        curve_from_spec({"type": "iso_force"})
    with pytest.raises(CurveError, match="unknown key"):
        curve_from_spec({"type": "iso_force", "region": "chest", "colour": "red"})
    with pytest.raises(CurveError, match="area"):
        curve_from_spec({"type": "iso_pressure", "region": "chest"})
    with pytest.raises(CurveError, match="index"):
        curve_from_spec({"type": "table", "masses_kg": [2, 1], "speeds_m_s": [1.0, 1.0]})
    with pytest.raises(CurveError, match="scale"):
        curve_from_spec({"type": "sphere_surrogate", "scale": -1})
    with pytest.raises(CurveError, match="mapping"):
        curve_from_spec(["iso_force"])  # type: ignore[arg-type]


def test_builtin_names() -> None:
    names = builtin_curve_names()
    assert "sphere_surrogate" in names
    assert "iso_force:skull_forehead" not in names
    for name in names:
        assert builtin_curve(name)(2.0) > 0.0
    with pytest.raises(CurveError, match="sphere_surrogate"):
        builtin_curve("nope")


def test_repr_and_describe() -> None:
    for curve in CURVES.values():
        assert curve.name
        assert curve.name in curve.describe()
        assert type(curve).__name__ in repr(curve)
    assert C.SPHERE_SURROGATE_E_MAX_J == 0.5
