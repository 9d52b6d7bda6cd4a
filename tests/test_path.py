"""Cartesian lines and the smooth time law."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from safemotion.path import Line, TimeLaw


@pytest.mark.parametrize("length", [0.05, 0.3, 1.5])
def test_time_law_is_consistent(length: float) -> None:
    law = TimeLaw(length, v=0.5, a=2.0)
    t = np.linspace(0, law.duration, 4001)
    s, sd, sdd = (np.array(x) for x in zip(*(law.at(ti) for ti in t), strict=True))
    assert s[0] == 0 and s[-1] == pytest.approx(length, abs=1e-12)
    assert sd[0] == pytest.approx(0, abs=1e-12) and sd[-1] == pytest.approx(0, abs=1e-9)
    assert sd.max() <= 0.5 + 1e-12 and np.abs(sdd).max() <= 2.0 + 1e-9
    dt = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(s, dt), sd, atol=2e-3)
    np.testing.assert_allclose(np.gradient(sd, dt), sdd, atol=2e-2)
    assert np.all(np.diff(s) >= -1e-15)


def test_line_pose_interpolates_orientation() -> None:
    R0 = np.eye(3)
    R1 = pin.exp3(np.array([0.0, 0.0, 0.8]))
    line = Line(pin.SE3(R0, np.zeros(3)), pin.SE3(R1, np.array([0.0, 0.4, 0.0])))
    mid = line.pose(0.2)
    np.testing.assert_allclose(mid.translation, [0, 0.2, 0], atol=1e-12)
    np.testing.assert_allclose(pin.log3(mid.rotation), [0, 0, 0.4], atol=1e-12)
    np.testing.assert_allclose(line.direction, [0, 1, 0])
    np.testing.assert_allclose(line.angular_rate(), [0, 0, 2.0], atol=1e-12)
    assert line.distance_to(np.array([0.1, 0.2, 0.0])) == pytest.approx(0.1)
