"""The type of the values a formula written once for numpy and CasADi takes and returns."""

from __future__ import annotations

from typing import Any, TypeAlias

NumOrSym: TypeAlias = Any
"""A float, a numpy array or a CasADi expression (SX, MX, DM): the inputs and results of the
formulas both backends evaluate (safety curves, the RCM rows, the QP rows). ``Any`` to the
type checker: numpy and CasADi share no protocol it could check; the name says which."""
