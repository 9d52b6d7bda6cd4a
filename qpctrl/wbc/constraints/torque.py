"""Torque limits as linear rows on q̈ (τ = M q̈ + h)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from qpctrl.wbc.constraints.base import INEQUALITY, Constraint
from qpctrl.wbc.step import Ops, Rows, StepData

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController


class TorqueLimits(Constraint):
    """−τ_max − h ≤ M q̈ ≤ τ_max − h [N m] (n rows).

    Args:
        tau_max: torque limits [(n,)] [N m].
    """

    name = "torque"
    kind = INEQUALITY

    def __init__(self, tau_max: np.ndarray) -> None:
        super().__init__(len(tau_max))
        self.tau_max = np.asarray(tau_max, dtype=float)

    @classmethod
    def from_controller(cls, ctrl: QPTrackingController) -> list[Constraint]:
        return [cls(ctrl.robot.limits.tau_max)]

    def rows(self, d: StepData, ops: Ops) -> Rows:
        tau = ops.const(self.tau_max)
        return Rows(d.M, -tau - d.h, tau - d.h)
