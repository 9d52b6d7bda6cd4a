"""The MuJoCo simulation every controller runs in: model mismatch (friction, armature), payload,
force pulse, sensor noise (:mod:`qpctrl.sim.simulator`) and the trocar's body wall and tissue
as force fields (:mod:`qpctrl.sim.bodywall`)."""

from qpctrl.sim.bodywall import BodyWall, TissueSurface
from qpctrl.sim.simulator import (
    Controller,
    ForcePulse,
    SimOptions,
    Simulator,
    StepOutput,
    run_closed_loop,
    stderr_progress,
)

__all__ = [
    "BodyWall",
    "Controller",
    "ForcePulse",
    "SimOptions",
    "Simulator",
    "StepOutput",
    "TissueSurface",
    "run_closed_loop",
    "stderr_progress",
]
