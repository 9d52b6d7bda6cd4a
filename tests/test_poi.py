"""Tests of safemotion.safety.poi."""

from __future__ import annotations

import math
import types
from pathlib import Path

import numpy as np
import pytest

from safemotion.exceptions import CurveError
from safemotion.safety.curves import energy_limit, iso_force_limit, sphere_12_5mm_surrogate
from safemotion.safety.poi import EXPOSURE_TOL, POI, ZERO_SPEED_THRESHOLD, Face

SHARP = energy_limit(0.02, 2.0, name="sharp")
BLUNT = iso_force_limit("lower_arm_wrist")
I3 = np.eye(3)


def rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_face_normalises_and_validates() -> None:
    f = Face([0.0, 0.0, 2.0], SHARP)
    assert f.axis is not None
    np.testing.assert_allclose(f.axis, [0, 0, 1])
    assert not f.omnidirectional
    assert Face(None, BLUNT).omnidirectional
    with pytest.raises(CurveError, match="zero length"):
        Face([0.0, 0.0, 0.0], SHARP)
    with pytest.raises(CurveError, match="3-vector"):
        Face([1.0, 0.0], SHARP)
    with pytest.raises(CurveError, match="SafetyCurve"):
        Face([1.0, 0.0, 0.0], "sharp")  # type: ignore[arg-type]
    assert "sharp" in repr(f)


def test_poi_validation() -> None:
    with pytest.raises(CurveError, match="at least one face"):
        POI("tool", "panda_hand", [])
    with pytest.raises(CurveError, match="frame"):
        POI("tool", "", [Face(None, BLUNT)])
    p = POI("tool", "panda_hand", [Face([0, 0, 1], SHARP)])
    assert p.frame == "panda_hand" and p.name == "tool"
    assert "panda_hand" in repr(p) and "sharp" in repr(p)


def test_sharp_face_along_z_identity() -> None:
    p = POI("tool", "ee", [Face([0, 0, 1], SHARP)])
    m = 3.0
    assert p.safe_speed(m, I3, [0.0, 0.0, 0.5]) == pytest.approx(SHARP(m))
    assert p.safe_speed(m, I3, [0.0, 0.0, -0.5]) == math.inf
    assert p.exposed(I3, [0, 0, 1]).tolist() == [True]
    assert p.exposed(I3, [0, 0, -1]).tolist() == [False]
    # oblique motion with a positive z component is exposed
    assert p.safe_speed(m, I3, [1.0, 0.0, 0.1]) == pytest.approx(SHARP(m))
    # exactly perpendicular (grazing) motion is not exposed
    assert p.safe_speed(m, I3, [1.0, 0.0, 0.0]) == math.inf


def test_rotated_frame() -> None:
    p = POI("tool", "ee", [Face([0, 0, 1], SHARP)])
    R = rot_x(math.pi / 2)  # local +z -> world -y
    np.testing.assert_allclose(R @ [0, 0, 1], [0, -1, 0], atol=1e-15)
    assert p.safe_speed(2.0, R, [0.0, -0.3, 0.0]) == pytest.approx(SHARP(2.0))
    assert p.safe_speed(2.0, R, [0.0, 0.3, 0.0]) == math.inf
    # world +z is perpendicular to the rotated axis: rounding (cos = 6e-17) must not expose it
    assert p.safe_speed(2.0, R, [0.0, 0.0, 0.3]) == math.inf
    R2 = rot_x(math.pi)  # local +z -> world -z
    assert p.safe_speed(2.0, R2, [0.0, 0.0, 0.5]) == math.inf
    assert p.safe_speed(2.0, R2, [0.0, 0.0, -0.5]) == pytest.approx(SHARP(2.0))


def test_zero_velocity_is_conservative() -> None:
    p = POI("tool", "ee", [Face([0, 0, 1], SHARP), Face([0, 0, -1], BLUNT)])
    assert p.exposed(I3, [0, 0, 0]).tolist() == [True, True]
    tiny = 0.5 * ZERO_SPEED_THRESHOLD
    assert p.exposed(I3, [0, 0, -tiny]).tolist() == [True, True]
    assert p.safe_speed(2.0, I3, np.zeros(3)) == pytest.approx(min(SHARP(2.0), BLUNT(2.0)))
    # just above the threshold the direction counts again
    above = 2.0 * ZERO_SPEED_THRESHOLD
    assert p.exposed(I3, [0, 0, -above]).tolist() == [False, True]
    assert EXPOSURE_TOL > 0


def test_min_over_two_faces() -> None:
    sphere = sphere_12_5mm_surrogate()
    p = POI(
        "tool",
        "ee",
        [Face([0, 0, 1], SHARP, name="edge"), Face([1, 0, 0], sphere, name="flange")],
    )
    m = 4.0
    assert SHARP(m) < sphere(m)
    # both exposed -> the lower (sharp) curve
    assert p.safe_speed(m, I3, [1.0, 0.0, 1.0]) == pytest.approx(SHARP(m))
    # only the flange exposed
    assert p.safe_speed(m, I3, [1.0, 0.0, -1.0]) == pytest.approx(sphere(m))
    # neither exposed
    assert p.safe_speed(m, I3, [-1.0, 0.0, -1.0]) == math.inf
    assert p.exposed(I3, [1.0, 0.0, -1.0]).tolist() == [False, True]


def test_omnidirectional_face_always_exposed() -> None:
    p = POI("elbow", "link4", [Face(None, BLUNT), Face([0, 0, 1], SHARP)])
    assert p.safe_speed(5.0, I3, [0, 0, -1]) == pytest.approx(BLUNT(5.0))
    assert p.safe_speed(5.0, I3, [0, 0, 1]) == pytest.approx(min(BLUNT(5.0), SHARP(5.0)))


def test_safe_speed_series_matches_pointwise() -> None:
    rng = np.random.default_rng(3)
    p = POI(
        "tool",
        "ee",
        [
            Face([0, 0, 1], SHARP),
            Face([1, 1, 0], sphere_12_5mm_surrogate()),
            Face([0, -1, 0], BLUNT),
        ],
    )
    T = 200
    m = 10.0 ** rng.uniform(-0.5, 1.5, T)
    R = np.stack([rot_x(a) for a in rng.uniform(-math.pi, math.pi, T)])
    v = rng.normal(size=(T, 3))
    v[:5] = 0.0  # zero-velocity samples
    v[5] = [0.0, 0.0, 0.0]
    out = p.safe_speed_series(m, R, v)
    assert out.shape == (T,)
    ref = np.array([p.safe_speed(m[t], R[t], v[t]) for t in range(T)])
    np.testing.assert_array_equal(np.isinf(out), np.isinf(ref))
    np.testing.assert_allclose(out[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-14)
    with pytest.raises(CurveError, match="expected"):
        p.safe_speed_series(m[:3], R, v)


def test_poi_from_spec() -> None:
    p = POI.from_spec(
        {
            "name": "tool",
            "frame": "panda_hand",
            "faces": [
                {
                    "axis": [0, 0, 1],
                    "curve": {
                        "type": "energy_geometry",
                        "body": "unconstrained_hand_forearm",
                        "geometry": "edge",
                    },
                    "name": "edge",
                },
                {"axis": None, "curve": {"type": "sphere_surrogate"}},
            ],
        }
    )
    assert len(p.faces) == 2 and p.faces[1].omnidirectional
    with pytest.raises(CurveError, match="curve"):
        POI.from_spec({"name": "x", "frame": "f", "faces": [{"axis": [0, 0, 1]}]})
    with pytest.raises(CurveError, match="unknown key"):
        POI.from_spec({"name": "x", "frame": "f", "faces": [], "colour": 1})


def _cos_direction(c: float) -> np.ndarray:
    """Unit direction in the x-z plane whose cosine with +z is ``c``."""
    return np.array([math.sqrt(1.0 - c * c), 0.0, c])


@pytest.mark.parametrize(
    ("angle_deg", "checker", "controller"),
    [
        (0.0, True, True),
        (84.0, True, True),  # inside the 85° cone
        (86.0, False, True),  # outside it, but within the controller's 0.05 margin
        (88.5, False, False),  # beyond the margin too
        (89.99, False, False),  # a sideways plan that deviates by 0.01°: not exposed
        (90.0, False, False),
        (95.0, False, False),
    ],
)
def test_exposure_cone_at_small_angles(angle_deg: float, checker: bool, controller: bool) -> None:
    """The exposure rule is a cone (85° by default), not a knife edge at cos = 0; the
    checker (``exposed``, ``safe_speed``), the controller (``poi_safe_speed`` with its grazing
    margin, the rule the compiled step uses too) agree on it and the controller is the stricter."""
    from qpctrl.wbc.step import NUMPY, PoiData, poi_safe_speed

    poi = POI("tip", "tcp", [Face([0.0, 0.0, 1.0], SHARP)])
    u = _cos_direction(math.cos(math.radians(angle_deg)))
    assert poi.exposed(I3, u).tolist() == [checker]
    assert poi.safe_speed(3.0, I3, 0.7 * u) == (pytest.approx(SHARP(3.0)) if checker else math.inf)
    frame = types.SimpleNamespace(R=I3)
    data = PoiData(poi=poi, frame=frame, u=u, m_u=3.0)  # type: ignore[arg-type]
    poi_safe_speed(data, 0.05, NUMPY)
    assert np.isfinite(data.v_safe) == controller
    assert poi.safe_speed(3.0, I3, u, grazing_cos=0.05) == float(data.v_safe)


def test_cone_of_90_degrees_is_the_knife_edge() -> None:
    """``cone_deg: 90`` exposes a face at any positive cosine (above EXPOSURE_TOL); the cone
    is validated."""
    edge = POI("tip", "tcp", [Face([0.0, 0.0, 1.0], SHARP, cone_deg=90.0)])
    assert edge.exposed(I3, _cos_direction(1e-6)).tolist() == [True]
    assert edge.exposed(I3, _cos_direction(0.0)).tolist() == [False]
    narrow = POI("tip", "tcp", [Face([0.0, 0.0, 1.0], SHARP, cone_deg=30.0)])
    assert narrow.exposed(I3, _cos_direction(math.cos(math.radians(31.0)))).tolist() == [False]
    for bad in (0.0, -5.0, 90.5, float("nan")):
        with pytest.raises(CurveError, match="cone_deg"):
            Face([0.0, 0.0, 1.0], SHARP, cone_deg=bad)


def test_planner_exposure_table_uses_the_cone() -> None:
    """The planner's exposure table classifies by the same cone: on pick_place_iiwa the
    fingertip edge (axis down) is exposed on the downward moves, hidden on the upward and the
    sideways ones (at 90° from the axis, 5° outside the 85° cone: beyond the 0.05 margin)."""
    from planner.ocp import exposure_table
    from safemotion.scenario import load_scenario

    sc = load_scenario(Path(__file__).parents[1] / "scenarios" / "pick_place_iiwa.yaml")
    kinds = [seg[0][0] for seg in exposure_table(sc)]
    dz = [float(sc.segment_direction(i)[2]) for i in range(len(sc.segments))]
    for kind, z in zip(kinds, dz, strict=True):
        assert kind == ("exposed" if z < -0.5 else "hidden"), (kinds, dz)
