"""The nominal path's judgement (:mod:`safemotion.nominal`) on paths made to fail one way."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from test_init import KINOVA

from safemotion.nominal import nominal_path, path_warnings
from safemotion.scenario import load_scenario


def _jump_of(warning: str, joint: str) -> float:
    """The step [rad] the warning gives for ``joint`` (printed with 2 decimals)."""
    m = re.search(rf"{joint} (\d+\.\d+)", warning)
    assert m, warning
    return float(m.group(1))


def test_a_full_turn_is_told_from_a_branch_switch(tmp_path: Path) -> None:
    """The clean Kinova task's path a -> b, its last node turned by 2 pi in joint 1 (the same
    pose), then by 3 rad (another posture), then left alone."""
    path = tmp_path / "beside.yaml"
    path.write_text(KINOVA.format(b="[0.0, 0.576, 0.43]"))
    sc = load_scenario(path)
    clean = nominal_path(sc)
    assert clean.warnings == []
    wq, (ab, ba) = clean.waypoint_q, clean.segments

    turned = ab.copy()
    turned[-1, 0] += 2 * np.pi
    (w,) = path_warnings(sc, wq, [turned, turned[::-1]])
    assert w.startswith("segment a->b (and back): ") and "a full turn, the same pose" in w
    assert "robot.q_home" in w
    step = abs(turned[-1, 0] - ab[-2, 0])
    assert _jump_of(w, "j2s6s200_joint_1") == pytest.approx(step, abs=6e-3)

    flipped = ab.copy()
    flipped[-1, 0] += 3.0
    (w,) = path_warnings(sc, wq, [flipped, ba])
    assert "different branches" in w
    step = abs(flipped[-1, 0] - ab[-2, 0])
    assert _jump_of(w, "j2s6s200_joint_1") == pytest.approx(step, abs=6e-3)
