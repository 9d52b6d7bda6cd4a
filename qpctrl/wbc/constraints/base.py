"""The base class of the QP controller's hard constraints on q̈."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

from qpctrl.wbc.step import Ops, Rows, StepData

EQUALITY, INEQUALITY, BOUNDS = "equality", "inequality", "bounds"


class Constraint(ABC):
    """Hard rows on the joint accelerations q̈ [(n,)] [rad/s²], written once for both
    backends (:meth:`rows`, ``ops``: numpy or CasADi).

    ``kind`` says where the rows go: ``"equality"`` (A q̈ = b, ``n_rows`` rows),
    ``"inequality"`` (l ≤ C q̈ ≤ u, ``n_rows`` rows) or ``"bounds"`` (lb ≤ q̈ ≤ ub, n
    values; several bound constraints intersect). The controller gives each its row range
    ``row_slice`` when it is created.

    Attributes:
        name: the constraint's name (its registry key).
        n_rows: rows it adds (bounds: n).
        frames: frame indices whose kinematics (``d.frames``) it reads.
    """

    name: str = "constraint"
    kind: ClassVar[str] = INEQUALITY

    def __init__(self, n_rows: int, frames: tuple[int, ...] = ()) -> None:
        self.n_rows = n_rows
        self.frames = tuple(frames)
        self.row_slice = slice(0, 0)

    def __repr__(self) -> str:
        params = "".join(f", {k}={v!r}" for k, v in self._params().items())
        return f"{type(self).__name__}({self.kind}, rows={self.n_rows}{params})"

    def _params(self) -> dict[str, Any]:
        """Parameters shown by ``__repr__``."""
        return {}

    @abstractmethod
    def rows(self, d: StepData, ops: Ops) -> Rows:
        """The rows at this step: ``Rows(C (m, n), l (m,), u (m,))``; equality
        ``Rows(A, b)``; bounds ``Rows(None, lb (n,), ub (n,))``."""
