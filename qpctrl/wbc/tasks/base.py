"""The base class of the QP controller's tasks (soft objectives on q̈)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from qpctrl.wbc.step import Cost, Ops, PlanSamples, PoiData, StepData


class Task(ABC):
    """A weighted least-squares objective on the joint accelerations q̈ [(n,)] [rad/s²].

    A task adds ``H`` [(n, n)] and ``g`` [(n,)] to the QP's cost ½ q̈ᵀ H q̈ + gᵀ q̈ through
    :meth:`cost`, written once for both backends (``ops``: numpy or CasADi). For a task
    ``J q̈ ≈ a`` with weight w: H = w JᵀJ, g = −w Jᵀ a (:meth:`least_squares`).

    A task may also own reference columns (:meth:`reference`, sampled once on the control
    grid; at a step it reads ``d.ref[self.ref_slice]``), a memory of ``state_size`` values
    (``d.state[self.state_slice]``, the new value returned in ``Cost.state``) and a part
    that only numpy can compute (:meth:`host_cost`, e.g. pinocchio derivatives), which both
    builds call after the rest of the QP is written.

    Attributes:
        name: the task's name (its registry key).
        weight: its weight w [-] (the priority levels are ~10³ apart).
        ref_width: columns of the reference table the task owns.
        state_size: size of the task's memory.
        frames: frame indices whose kinematics (``d.frames``) the task reads.
    """

    name: str = "task"
    ref_width: int = 0
    state_size: int = 0

    def __init__(self, weight: float, frames: tuple[int, ...] = ()) -> None:
        self.weight = float(weight)
        self.frames = tuple(frames)
        self.ref_slice = slice(0, 0)
        self.state_slice = slice(0, 0)

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self._params().items())
        return f"{type(self).__name__}(weight={self.weight:g}{', ' if params else ''}{params})"

    def _params(self) -> dict[str, Any]:
        """Parameters shown by ``__repr__`` besides the weight."""
        return {}

    def reference(self, samples: PlanSamples) -> np.ndarray:
        """The task's reference columns [(K, ref_width)] on the control grid."""
        return np.zeros((len(samples.t), self.ref_width))

    @abstractmethod
    def cost(self, d: StepData, ops: Ops) -> Cost:
        """The task's H and g at this step (and its new memory)."""

    def host_cost(  # noqa: B027 (optional hook)
        self, q: np.ndarray, pois: list[PoiData], g: np.ndarray
    ) -> None:
        """Add the part of g computed in numpy only (in place). Default: none."""

    def reset(self) -> None:  # noqa: B027 (optional hook)
        """Forget the host memory (a new run)."""

    def memory(self) -> Any:
        """A copy of the host memory (restored by :meth:`restore`)."""
        return None

    def restore(self, memory: Any) -> None:  # noqa: B027 (optional hook)
        """Restore a copy of :meth:`memory`."""

    @staticmethod
    def least_squares(J: Any, a: Any, weight: float) -> Cost:
        """The cost of w ‖J q̈ − a‖² / 2: H = w JᵀJ [(n, n)], g = −w Jᵀ a [(n,)]."""
        return Cost(H=weight * (J.T @ J), g=-weight * (J.T @ a))
