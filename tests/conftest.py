"""Shared fixtures: catalogue robots are built once per test session."""

from __future__ import annotations

import os

import matplotlib
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
matplotlib.use("Agg")

from safemotion.model import RobotModel  # noqa: E402
from safemotion.robots import load_robot, robot_names  # noqa: E402

_CACHE: dict[str, RobotModel] = {}


def robot(name: str) -> RobotModel:
    if name not in _CACHE:
        _CACHE[name] = load_robot(name)
    return _CACHE[name]


@pytest.fixture(params=robot_names())
def any_robot(request: pytest.FixtureRequest) -> RobotModel:
    return robot(request.param)


@pytest.fixture
def iiwa() -> RobotModel:
    return robot("iiwa14")
