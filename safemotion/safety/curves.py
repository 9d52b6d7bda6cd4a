"""Safety curves: the maximum safe speed as a function of the robot's reflected mass.

A safety curve maps the robot's reflected (effective) mass ``m`` [kg] at a point of interest,
in the direction of motion, to the largest relative impact speed ``v_safe(m)`` [m/s] that a
given body region tolerates. Every curve is non-increasing in ``m``.

One definition, three backends
------------------------------
Each formula is written once against a tiny backend helper (:func:`_ops`) that supplies
``sqrt``, ``fmin`` and ``fmax`` for either numpy or CasADi. The same curve therefore
evaluates on

* python floats (float in -> float out),
* numpy arrays (elementwise; ndarray in -> ndarray out),
* CasADi ``SX`` / ``MX`` / ``DM`` expressions (casadi in -> casadi of the same type out),

and the three evaluations agree to rounding (the test suite checks 1e-12).

Curve types
-----------
* :class:`ReducedMassCurve` -- the transfer-energy model of ISO/TS 15066 Annex A,
  ``v_safe = sqrt(C / mu)`` with the reduced mass ``mu = (1/m_H + 1/m)^-1``; built by
  :func:`iso_force_limit`, :func:`iso_pressure_limit`, :func:`energy_limit`,
  :func:`energy_limit_region`, :func:`energy_limit_geometry` and
  :func:`sphere_12_5mm_surrogate`.
* :class:`TableCurve` -- a tabulated, piecewise-linear, monotone curve.
* :class:`ShiftedCurve` -- ``max(scale * base(m) + offset, 0)``.

:func:`curve_from_spec` builds any of them from a scenario-file dictionary.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

import casadi as ca
import numpy as np
import yaml

from safemotion.exceptions import CurveError, unknown_choice
from safemotion.num import NumOrSym

__all__ = [
    "SafetyCurve",
    "ReducedMassCurve",
    "TableCurve",
    "ShiftedCurve",
    "iso_force_limit",
    "iso_pressure_limit",
    "energy_limit",
    "energy_limit_region",
    "energy_limit_geometry",
    "sphere_12_5mm_surrogate",
    "curve_from_spec",
    "available_regions",
    "builtin_curve_names",
    "builtin_curve",
    "CURVE_TYPES",
    "SPHERE_SURROGATE_E_MAX_J",
    "SPHERE_SURROGATE_M_H_KG",
    "GEOMETRY_BODY_M_H_KG",
]


_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)

# ----------------------------------------------------------------------------------------
# Backend helper
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Ops:
    """Elementwise math functions of one backend, plus the input/output conversion.

    Attributes:
        kind: ``"float"``, ``"numpy"`` or ``"casadi"``.
        sqrt: Elementwise square root.
        fmin: Elementwise minimum of two operands.
        fmax: Elementwise maximum of two operands.
    """

    kind: str
    sqrt: Callable[[Any], Any]
    fmin: Callable[[Any, Any], Any]
    fmax: Callable[[Any, Any], Any]

    def prepare(self, x: NumOrSym) -> NumOrSym:
        """Convert an input to the backend's working type.

        Floats become ``np.float64`` so that a division by zero yields ``inf`` instead of
        raising ``ZeroDivisionError`` (:meth:`SafetyCurve.__call__` evaluates under
        ``np.errstate(divide="ignore")``: ``v_safe(0) = inf`` is the curve's value at
        ``m = 0``, not a fault to warn about).
        """
        if self.kind == "casadi":
            return x
        if self.kind == "float":
            return np.float64(x)
        return np.asarray(x, dtype=float)

    def finish(self, y: NumOrSym) -> NumOrSym:
        """Convert a result back to the caller's type (float, ndarray or casadi)."""
        if self.kind == "float":
            return float(y)
        if self.kind == "numpy":
            return np.asarray(y, dtype=float)
        return y


_NUMPY_FLOAT = _Ops("float", np.sqrt, np.minimum, np.maximum)
_NUMPY_ARRAY = _Ops("numpy", np.sqrt, np.minimum, np.maximum)
_CASADI = _Ops("casadi", ca.sqrt, ca.fmin, ca.fmax)


def _ops(*xs: NumOrSym) -> _Ops:
    """Pick the backend for the given operands.

    Any CasADi operand selects CasADi; otherwise any array-like (ndarray, list, tuple)
    selects numpy arrays; otherwise (python/numpy scalars) the float backend.

    Raises:
        CurveError: An operand is of an unsupported type (e.g. a string).
    """
    if any(isinstance(x, _CASADI_TYPES) for x in xs):
        return _CASADI
    if any(isinstance(x, (np.ndarray, list, tuple)) for x in xs):
        return _NUMPY_ARRAY
    for x in xs:
        if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
            raise CurveError(
                f"a safety curve takes a float, numpy array or CasADi expression, "
                f"got {type(x).__name__}"
            )
    return _NUMPY_FLOAT


# ----------------------------------------------------------------------------------------
# Reference data
# ----------------------------------------------------------------------------------------


@cache
def _load_yaml(filename: str) -> dict[str, Any]:
    text = resources.files("safemotion").joinpath("data", filename).read_text(encoding="utf-8")
    data = yaml.safe_load(text)
    if not isinstance(data, dict):  # pragma: no cover - packaged data is a mapping
        raise CurveError(f"reference data file {filename!r} is not a mapping")
    return data


def _iso_data() -> dict[str, Any]:
    return _load_yaml("iso_ts_15066_body_regions.yaml")


def _energy_data() -> dict[str, Any]:
    return _load_yaml("injury_energies.yaml")


def _iso_region(region: str) -> dict[str, Any]:
    regions: dict[str, Any] = _iso_data()["regions"]
    if region not in regions:
        raise CurveError(unknown_choice("ISO/TS 15066 body region", region, list(regions)))
    return regions[region]


def _transient_allowed(region: str) -> bool:
    return bool(_iso_region(region).get("transient_allowed", True))


def _forbid_transient(region: str) -> None:
    if not _transient_allowed(region):
        raise CurveError(
            f"transient contact with body region {region!r} is not permitted by "
            f"ISO/TS 15066 (Annex A); its limits are for quasi-static checks only "
            f"(use transient=False)"
        )


def available_regions() -> list[str]:
    """Names of the ISO/TS 15066 body regions in the reference data.

    Returns:
        Sorted region names (e.g. ``"chest"``, ``"hand_fingers"``).
    """
    return sorted(_iso_data()["regions"])


def _positive(value: Any, what: str, allow_inf: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise CurveError(f"{what} must be a number, got {value!r}")
    v = float(value)
    if math.isnan(v) or v <= 0.0 or (math.isinf(v) and not allow_inf):
        kind = "positive" if allow_inf else "positive and finite"
        raise CurveError(f"{what} must be {kind}, got {value!r}")
    return v


# ----------------------------------------------------------------------------------------
# Curves
# ----------------------------------------------------------------------------------------


class SafetyCurve(ABC):
    """A safety curve ``v_safe(m)`` [m/s] of the reflected mass ``m`` [kg].

    Subclasses implement :meth:`_v` once against the backend helper; :meth:`__call__`
    dispatches floats, numpy arrays and CasADi expressions to it.

    Attributes:
        RESIDUAL_EPS: ``eps`` [m^2/(s^2 kg)] added to ``w`` in the generic residual,
            so that ``m = s / (w + eps)`` is defined at ``v = 0``. Negligible against
            realistic ``w`` (0.1 m/s on 10 kg gives ``w = 1e-3``).
        RESIDUAL_MASS_FLOOR: ``m`` [kg] is floored at this value in the generic residual.
            Flooring the mass can only lower ``v_safe`` (curves are non-increasing), so it is
            conservative; it keeps curves that diverge at ``m -> 0`` finite at ``v = 0``.
    """

    RESIDUAL_EPS: float = 1e-12
    RESIDUAL_MASS_FLOOR: float = 1e-6

    def __init__(self, name: str) -> None:
        if not isinstance(name, str) or not name:
            raise CurveError(f"a safety curve needs a non-empty name, got {name!r}")
        self._name = name

    @property
    def name(self) -> str:
        """Human-readable name of the curve."""
        return self._name

    def __call__(self, m: NumOrSym) -> NumOrSym:
        """Evaluate the safe speed.

        Args:
            m: Reflected mass [kg]; float, ndarray (any shape) or CasADi SX/MX/DM.

        Returns:
            ``v_safe(m)`` [m/s] of the same kind (and shape) as ``m``.
        """
        ops = _ops(m)
        if ops.kind == "casadi":
            return ops.finish(self._v(ops.prepare(m), ops))
        # 1/m at m = 0 is inf by IEEE arithmetic and v_safe(0) = inf is the curve's value
        # there (a massless point limits nothing): no RuntimeWarning for it.
        with np.errstate(divide="ignore"):
            return ops.finish(self._v(ops.prepare(m), ops))

    @abstractmethod
    def _v(self, m: NumOrSym, ops: _Ops) -> NumOrSym:
        """The curve formula, written once against ``ops`` (numpy or casadi)."""

    def speed_residual(self, s: NumOrSym, w: NumOrSym) -> NumOrSym:
        """A constraint expression that is ``<= 0`` iff the speed is safe.

        With the Cartesian velocity ``v`` [m/s] of the point of interest and the operational
        space inertia ``Λ_v`` [kg] of its translation, let ``s = ||v||^2`` [m^2/s^2] and
        ``w = v^T Λ_v^{-1} v`` [m^2/(s^2 kg)]. The reflected mass in the direction of motion
        is ``m = s / w`` and the speed is safe iff ``s <= v_safe(m)^2``.

        The generic implementation is ``s - v_safe(max(s / (w + eps), m_floor))^2`` with
        ``eps = RESIDUAL_EPS`` and ``m_floor = RESIDUAL_MASS_FLOOR`` (both conservative or
        negligible, see the class attributes). Subclasses override it with division-free
        forms where they exist (:class:`ReducedMassCurve`).

        Args:
            s: ``||v||^2`` [m^2/s^2]; float, ndarray or CasADi.
            w: ``v^T Λ_v^{-1} v`` [m^2/(s^2 kg)]; same kind and shape as ``s`` (broadcast).

        Returns:
            The residual, of the kind of the inputs (casadi if either is casadi).
        """
        ops = _ops(s, w)
        if ops.kind == "casadi":
            return ops.finish(self._residual(ops.prepare(s), ops.prepare(w), ops))
        with np.errstate(divide="ignore"):  # as in __call__: 1/0 = inf is the intended value
            return ops.finish(self._residual(ops.prepare(s), ops.prepare(w), ops))

    def _residual(self, s: NumOrSym, w: NumOrSym, ops: _Ops) -> NumOrSym:
        m = ops.fmax(s / (w + self.RESIDUAL_EPS), self.RESIDUAL_MASS_FLOOR)
        return s - self._v(m, ops) ** 2

    def speed_residual_root(self, s: NumOrSym, w: NumOrSym) -> NumOrSym | None:
        """A residual of degree 2 in the velocity, ``<= 0`` iff the speed is safe for
        ``w >= 0`` [m^2/s^2], or None when the curve has none (then use
        :meth:`speed_residual`). Same arguments as :meth:`speed_residual`."""
        return None

    @abstractmethod
    def describe(self) -> str:
        """One-paragraph description: model, parameters with units, source."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self._name!r})"


class ReducedMassCurve(SafetyCurve):
    """Transfer-energy curve of ISO/TS 15066 Annex A.

    A transient contact transfers the kinetic energy of the relative motion of the two-body
    system, ``E = 1/2 mu v^2`` with the reduced mass ``mu = (1/m_H + 1/m)^-1`` of the human
    body region (effective mass ``m_H``) and the robot (reflected mass ``m``). Limiting
    ``E <= C / 2`` gives::

        v_safe(m) = sqrt(C / mu) = sqrt(C * (1/m_H + 1/m))

    which falls with ``m`` and saturates at ``sqrt(C / m_H)`` for heavy robots. For a force
    limit ``C = F^2 / k``, for a pressure limit ``C = (p A)^2 / k``, for an energy limit
    ``C = 2 E_max``.

    Division-free speed residual: the speed is safe iff ``s * mu <= C`` where ``s = ||v||^2``
    and ``mu`` is evaluated at ``m = s / w`` (``w = v^T Λ_v^{-1} v``)::

        mu = (1/m_H + w/s)^-1 = m_H s / (s + m_H w)

        s * mu <= C  <=>  m_H s^2 <= C (m_H w + s)          (multiply by s + m_H w > 0)
                     <=>  m_H s^2 - C (m_H w + s) <= 0
                     <=>  s^2 - C (w + s / m_H) <= 0          (divide by m_H > 0)

    :meth:`speed_residual` returns the last form, ``s^2 - C (w + s/m_H)``: a polynomial in
    ``(s, w)`` (``1/m_H`` is a constant), smooth and defined at ``v = 0``, and valid for
    ``m_H = inf`` (a clamped human who cannot recoil, ``mu = m``). For ``s > 0`` its sign
    equals the sign of ``s - v_safe(s/w)^2`` (it is that times ``s > 0``).

    Root form (:meth:`speed_residual_root`, the planner's row): with ``a = C / (2 m_H)``,
    ``s^2 - 2 a s - C w <= 0  <=>  (s - a)^2 <= a^2 + C w  <=>  s - a - sqrt(a^2 + C w) <= 0``
    for ``s, w >= 0`` (where ``s < a`` both hold). Degree 2 in the velocity instead of 4, and
    smooth wherever ``a^2 + C w > 0``: for ``m_H = inf`` (``a = 0``) not at ``w = 0``, so the
    planner keeps ``v = 0`` out of its rows (rest nodes) and writes ``w`` in a form that is
    never negative (:mod:`planner.groups.safety`).

    Args:
        C: ``2 E_max`` [J = kg m^2/s^2], e.g. ``F^2 / k``; positive, finite.
        m_H: Effective mass of the human body region [kg]; positive, ``inf`` allowed.
        name: Curve name.
        source: Optional provenance text used by :meth:`describe`.

    Raises:
        CurveError: ``C`` or ``m_H`` is not positive.
    """

    def __init__(self, C: float, m_H: float, name: str, source: str = "") -> None:
        super().__init__(name)
        self._C = _positive(C, "C (= 2 E_max) [J]")
        self._m_H = _positive(m_H, "m_H [kg]", allow_inf=True)
        self._inv_m_H = 0.0 if math.isinf(self._m_H) else 1.0 / self._m_H
        self._source = source

    @property
    def C(self) -> float:
        """``2 E_max`` [J]."""
        return self._C

    @property
    def m_H(self) -> float:
        """Effective mass of the human body region [kg]."""
        return self._m_H

    @property
    def E_max(self) -> float:
        """Admissible transferred energy ``C / 2`` [J]."""
        return 0.5 * self._C

    @property
    def v_saturation(self) -> float:
        """Limit of ``v_safe`` for ``m -> inf``: ``sqrt(C / m_H)`` [m/s] (0 if m_H = inf)."""
        return math.sqrt(self._C * self._inv_m_H)

    def _v(self, m: NumOrSym, ops: _Ops) -> NumOrSym:
        return ops.sqrt(self._C * (self._inv_m_H + 1.0 / m))

    def _residual(self, s: NumOrSym, w: NumOrSym, ops: _Ops) -> NumOrSym:
        return s * s - self._C * (w + self._inv_m_H * s)

    def speed_residual_root(self, s: NumOrSym, w: NumOrSym) -> NumOrSym:
        """``s - a - sqrt(a^2 + C w)`` [m^2/s^2] with ``a = C / (2 m_H)`` (class docstring):
        ``<= 0`` iff the speed is safe, for ``w >= 0``."""
        ops = _ops(s, w)
        s_, w_ = ops.prepare(s), ops.prepare(w)
        a = 0.5 * self._C * self._inv_m_H
        return ops.finish(s_ - a - ops.sqrt(a * a + self._C * w_))

    def describe(self) -> str:
        text = (
            f"{self._name}: transfer-energy curve v_safe(m) = sqrt(C (1/m_H + 1/m)) with "
            f"C = {self._C:.6g} J (E_max = {self.E_max:.6g} J), m_H = {self._m_H:.6g} kg; "
            f"saturates at {self.v_saturation:.4g} m/s for heavy robots"
        )
        return f"{text}. {self._source}" if self._source else text + "."

    def __repr__(self) -> str:
        return f"ReducedMassCurve(C={self._C:.6g}, m_H={self._m_H:.6g}, name={self._name!r})"


class TableCurve(SafetyCurve):
    """Tabulated monotone curve, piecewise linear between points, flat outside.

    Evaluated as ``v(m) = v_0 + sum_i slope_i * clip(m - m_i, 0, m_{i+1} - m_i)`` so the
    same expression serves numpy and CasADi (no branching on ``m``).

    Args:
        masses: Reflected masses [kg], strictly increasing, at least 2 points.
        speeds: Safe speeds [m/s], positive and non-increasing, same length.
        name: Curve name.

    Raises:
        CurveError: Fewer than 2 points, lengths differ, non-finite values, masses not
            strictly increasing, speeds not positive or increasing (message names the index).
    """

    def __init__(self, masses: Sequence[float], speeds: Sequence[float], name: str = "table"):
        super().__init__(name)
        try:
            m = np.asarray(masses, dtype=float)
            v = np.asarray(speeds, dtype=float)
        except (TypeError, ValueError) as exc:
            raise CurveError(f"table curve {name!r}: points must be numbers ({exc})") from exc
        if m.ndim != 1 or v.ndim != 1:
            raise CurveError(f"table curve {name!r}: masses and speeds must be 1-D lists")
        if m.size != v.size:
            raise CurveError(
                f"table curve {name!r}: {m.size} masses but {v.size} speeds; lengths must match"
            )
        if m.size < 2:
            raise CurveError(f"table curve {name!r}: needs at least 2 points, got {m.size}")
        for i in range(m.size):
            if not (math.isfinite(m[i]) and math.isfinite(v[i])):
                raise CurveError(f"table curve {name!r}: point {i} is not finite")
            if m[i] < 0.0:
                raise CurveError(f"table curve {name!r}: mass at index {i} is negative ({m[i]})")
            if v[i] <= 0.0:
                raise CurveError(
                    f"table curve {name!r}: speed at index {i} must be positive, got {v[i]}"
                )
            if i > 0 and m[i] <= m[i - 1]:
                raise CurveError(
                    f"table curve {name!r}: masses must be strictly increasing; "
                    f"index {i} ({m[i]}) <= index {i - 1} ({m[i - 1]})"
                )
            if i > 0 and v[i] > v[i - 1]:
                raise CurveError(
                    f"table curve {name!r}: speeds must be non-increasing; "
                    f"index {i} ({v[i]}) > index {i - 1} ({v[i - 1]})"
                )
        self._masses = m
        self._speeds = v
        self._m0 = [float(x) for x in m[:-1]]
        self._dm = [float(x) for x in np.diff(m)]
        self._slopes = [float(x) for x in np.diff(v) / np.diff(m)]

    @property
    def masses(self) -> np.ndarray:
        """Tabulated masses [kg] (copy) [(N,)]."""
        return self._masses.copy()

    @property
    def speeds(self) -> np.ndarray:
        """Tabulated speeds [m/s] (copy) [(N,)]."""
        return self._speeds.copy()

    def _v(self, m: NumOrSym, ops: _Ops) -> NumOrSym:
        # There is at least one segment, so ``out`` takes the type and shape of ``m``.
        out: Any = float(self._speeds[0])
        for m_i, dm_i, slope_i in zip(self._m0, self._dm, self._slopes, strict=True):
            out = out + slope_i * ops.fmin(ops.fmax(m - m_i, 0.0), dm_i)
        return out

    def describe(self) -> str:
        pts = ", ".join(
            f"({a:.4g} kg, {b:.4g} m/s)" for a, b in zip(self._masses, self._speeds, strict=True)
        )
        return (
            f"{self._name}: tabulated curve, piecewise linear with flat extrapolation, "
            f"{self._masses.size} points: {pts}."
        )

    def __repr__(self) -> str:
        return (
            f"TableCurve(masses={self._masses.tolist()}, speeds={self._speeds.tolist()}, "
            f"name={self._name!r})"
        )


class ShiftedCurve(SafetyCurve):
    """A scaled and shifted curve, ``v(m) = max(scale * base(m) + offset, 0)``.

    The first paper shifted its safety curve so that the safe motion unit becomes active in
    the demonstration; this reproduces that manipulation explicitly.

    With ``offset == 0`` the speed residual stays division-free when the base's is:
    ``s <= scale^2 v_b(s/w)^2`` is the base's condition at ``(s/scale^2, w/scale^2)``
    (same mass ``m = s/w``), so the base residual is reused there. Otherwise the generic
    residual of :class:`SafetyCurve` applies.

    Args:
        base: The curve to transform.
        scale: Multiplicative factor [-], positive.
        offset: Additive offset [m/s] (negative lowers the curve); result clipped at 0.
        name: Curve name; default derived from the base's.

    Raises:
        CurveError: ``scale`` not positive or ``offset`` not finite.
    """

    def __init__(
        self, base: SafetyCurve, scale: float = 1.0, offset: float = 0.0, name: str | None = None
    ) -> None:
        if not isinstance(base, SafetyCurve):
            raise CurveError(f"ShiftedCurve needs a SafetyCurve base, got {type(base).__name__}")
        scale_f = _positive(scale, "scale")
        if isinstance(offset, bool) or not isinstance(
            offset, (int, float, np.integer, np.floating)
        ):
            raise CurveError(f"offset [m/s] must be a number, got {offset!r}")
        offset_f = float(offset)
        if not math.isfinite(offset_f):
            raise CurveError(f"offset [m/s] must be finite, got {offset!r}")
        if name is None:
            name = f"{base.name} (x{scale_f:g} {offset_f:+g} m/s)"
        super().__init__(name)
        self._base = base
        self._scale = scale_f
        self._offset = offset_f

    @property
    def base(self) -> SafetyCurve:
        """The transformed curve."""
        return self._base

    @property
    def scale(self) -> float:
        """Multiplicative factor [-]."""
        return self._scale

    @property
    def offset(self) -> float:
        """Additive offset [m/s]."""
        return self._offset

    def _v(self, m: NumOrSym, ops: _Ops) -> NumOrSym:
        return ops.fmax(self._scale * self._base._v(m, ops) + self._offset, 0.0)

    def _residual(self, s: NumOrSym, w: NumOrSym, ops: _Ops) -> NumOrSym:
        if self._offset == 0.0:
            k = 1.0 / (self._scale * self._scale)
            return self._base._residual(k * s, k * w, ops)
        return super()._residual(s, w, ops)

    def speed_residual_root(self, s: NumOrSym, w: NumOrSym) -> NumOrSym | None:
        """The base's root form at ``(s/scale^2, w/scale^2)`` when ``offset == 0`` (as
        :meth:`_residual`), else None."""
        if self._offset != 0.0:
            return None
        k = 1.0 / (self._scale * self._scale)
        return self._base.speed_residual_root(k * s, k * w)

    def describe(self) -> str:
        return (
            f"{self._name}: max({self._scale:g} * base(m) {self._offset:+g} m/s, 0) of "
            f"[{self._base.describe()}]"
        )

    def __repr__(self) -> str:
        return (
            f"ShiftedCurve({self._base!r}, scale={self._scale:g}, offset={self._offset:g}, "
            f"name={self._name!r})"
        )


# ----------------------------------------------------------------------------------------
# Constructors from reference data
# ----------------------------------------------------------------------------------------


def iso_force_limit(region: str, transient: bool = True) -> ReducedMassCurve:
    """ISO/TS 15066 force-limit curve of a body region.

    ``F = transient_factor * F_qs`` (transient, factor 2) or ``F = F_qs`` (quasi-static)
    [N], ``k`` [N/mm] -> ``1000 k`` [N/m], ``C = F^2 / k`` and ``m_H`` from Table A.2/A.3.

    Args:
        region: Body region, one of :func:`available_regions`.
        transient: Transient (free) contact limits if True, quasi-static if False. The
            quasi-static variant applies the same transfer-energy model to ``F_qs``.

    Returns:
        The curve, named ``iso_force[<region>, transient|quasi_static]``.

    Raises:
        CurveError: Unknown region, or transient use of a region where transient contact is
            not permitted (skull/forehead, face).
    """
    row = _iso_region(region)
    if transient:
        _forbid_transient(region)
    factor = float(_iso_data()["transient_factor"]) if transient else 1.0
    F = factor * float(row["F_qs"])
    k = 1000.0 * float(row["k"])
    mode = "transient" if transient else "quasi_static"
    return ReducedMassCurve(
        F * F / k,
        float(row["m_H"]),
        f"iso_force[{region}, {mode}]",
        source=(
            f"ISO/TS 15066 Annex A force limit of {region}: F = {F:g} N, "
            f"k = {k / 1000.0:g} N/mm, C = F^2/k"
        ),
    )


def iso_pressure_limit(
    region: str, area_m2: float, location: str | None = None, transient: bool = True
) -> ReducedMassCurve:
    """ISO/TS 15066 pressure-limit curve of a body region for a contact area.

    ``p = transient_factor * p_qs`` (transient) or ``p_qs`` [N/cm^2] -> ``1e4 p`` [Pa],
    ``F = p A`` [N], ``C = F^2 / k``.

    Args:
        region: Body region, one of :func:`available_regions`.
        area_m2: Contact area ``A`` [m^2], positive (1 cm^2 = 1e-4 m^2).
        location: Key of the region's ``p_qs`` table (e.g. ``"sternum"``); default the
            location with the lowest pressure limit.
        transient: Transient limits if True, quasi-static if False.

    Returns:
        The curve, named ``iso_pressure[<region>/<location>, <A> cm2, <mode>]``.

    Raises:
        CurveError: Unknown region or location, non-positive area, or transient use of a
            region where transient contact is not permitted.
    """
    row = _iso_region(region)
    if transient:
        _forbid_transient(region)
    area = _positive(area_m2, "contact area [m^2]")
    p_table: dict[str, float] = row["p_qs"]
    if location is None:
        location = min(p_table, key=lambda key: float(p_table[key]))
    elif location not in p_table:
        raise CurveError(
            unknown_choice(f"pressure location of {region!r}", location, list(p_table))
        )
    factor = float(_iso_data()["transient_factor"]) if transient else 1.0
    p = factor * float(p_table[location]) * 1e4
    F = p * area
    k = 1000.0 * float(row["k"])
    mode = "transient" if transient else "quasi_static"
    return ReducedMassCurve(
        F * F / k,
        float(row["m_H"]),
        f"iso_pressure[{region}/{location}, {area * 1e4:g} cm2, {mode}]",
        source=(
            f"ISO/TS 15066 Annex A pressure limit of {region}/{location}: "
            f"p = {p / 1e4:g} N/cm^2 on A = {area * 1e4:g} cm^2 -> F = {F:.4g} N, "
            f"k = {k / 1000.0:g} N/mm, C = (pA)^2/k"
        ),
    )


def energy_limit(E_max_J: float, m_H: float, name: str = "energy") -> ReducedMassCurve:
    """Curve of an admissible transferred energy: ``v_safe = sqrt(2 E_max / mu)``.

    Args:
        E_max_J: Admissible energy [J], positive.
        m_H: Effective human mass [kg], positive (``inf`` for a clamped contact).
        name: Curve name.

    Returns:
        ``ReducedMassCurve(C = 2 E_max, m_H)``.
    """
    E = _positive(E_max_J, "E_max [J]")
    return ReducedMassCurve(2.0 * E, m_H, name, source=f"energy limit E_max = {E:g} J")


#: ``iso_transient`` keys of injury_energies.yaml that are not ISO body-region names.
_ENERGY_REGION_ALIASES: dict[str, tuple[str, ...]] = {
    "head_face": ("skull_forehead", "face"),
}


def energy_limit_region(region: str) -> ReducedMassCurve:
    """Transient energy-limit curve of a body region (``iso_transient`` table).

    The energy keys equal ISO region names (``hand_fingers``, ``lower_arm_wrist``,
    ``upper_arm_elbow``, ``chest``, ``abdomen``, ``back_shoulders``); ``m_H`` is that ISO
    region's. ``head_face`` maps to ``skull_forehead``/``face``, where transient contact is
    not permitted, so it (and those two region names) raise.

    Args:
        region: An ISO region name with an energy value (or ``head_face``).

    Raises:
        CurveError: No energy value for the region (lists the valid ones), or transient
            contact is not permitted.
    """
    table: dict[str, float] = _energy_data()["iso_transient"]
    for alias, iso_regions in _ENERGY_REGION_ALIASES.items():
        if region == alias or region in iso_regions:
            raise CurveError(
                f"transient contact with {region!r} ({'/'.join(iso_regions)}) is not "
                f"permitted by ISO/TS 15066; the {alias!r} energy "
                f"({table.get(alias)} J) is for reference only"
            )
    valid = [r for r in table if r not in _ENERGY_REGION_ALIASES]
    if region not in valid:
        raise CurveError(unknown_choice("energy-limit body region", region, valid))
    _forbid_transient(region)
    E = float(table[region])
    m_H = float(_iso_region(region)["m_H"])
    return ReducedMassCurve(
        2.0 * E,
        m_H,
        f"energy[{region}]",
        source=f"transient energy limit E_max = {E:g} J (ISO/TS 15066-derived), m_H of {region}",
    )


#: Effective human mass [kg] used for each ``impactor_geometry`` body of injury_energies.yaml.
#: A larger ``m_H`` gives a lower curve, so where a body spans two ISO regions the heavier is
#: taken: hand/forearm -> lower_arm_wrist (2 kg, not hand_fingers 0.6 kg); upper arm/torso ->
#: chest (40 kg, not upper_arm_elbow 3 kg); constrained (clamped) contact -> inf (the human
#: cannot recoil, ``mu = m``, no saturation).
GEOMETRY_BODY_M_H_KG: dict[str, float] = {
    "unconstrained_hand_forearm": 2.0,
    "unconstrained_upper_arm_torso": 40.0,
    "constrained": math.inf,
}


def energy_limit_geometry(body: str, geometry: str) -> ReducedMassCurve:
    """Geometry-dependent energy-limit curve (Kirschner et al. 2024).

    ``E_max`` from ``impactor_geometry[body][geometry]``, ``m_H`` from
    :data:`GEOMETRY_BODY_M_H_KG` (hand/forearm 2 kg, upper arm/torso 40 kg, constrained inf).

    Args:
        body: ``unconstrained_hand_forearm``, ``unconstrained_upper_arm_torso`` or
            ``constrained``.
        geometry: ``wedge``, ``edge`` or ``sheet``.

    Raises:
        CurveError: Unknown body or geometry, or ``head_eye`` (transient head contact is not
            permitted; the value is for reference only).
    """
    table: dict[str, Any] = _energy_data()["impactor_geometry"]
    if body == "head_eye":
        raise CurveError(
            f"transient contact with the head is not permitted by ISO/TS 15066; the "
            f"'head_eye' energy ({table.get('head_eye')} J, Duma 2005) is for reference only"
        )
    bodies = [b for b in table if isinstance(table[b], dict)]
    if body not in bodies:
        raise CurveError(unknown_choice("impactor-geometry body", body, bodies))
    geometries: dict[str, float] = table[body]
    if geometry not in geometries:
        raise CurveError(
            unknown_choice(f"impactor geometry of {body!r}", geometry, list(geometries))
        )
    E = float(geometries[geometry])
    m_H = GEOMETRY_BODY_M_H_KG[body]
    return ReducedMassCurve(
        2.0 * E,
        m_H,
        f"energy[{body}/{geometry}]",
        source=(
            f"Kirschner et al. 2024 {geometry} impactor on {body}: E_max = {E:g} J, "
            f"m_H = {m_H:g} kg (documented choice)"
        ),
    )


#: Energy [J] of the 12.5 mm sphere surrogate curve (not data of the paper).
SPHERE_SURROGATE_E_MAX_J: float = 0.5
#: Effective human mass [kg] of the 12.5 mm sphere surrogate curve (lower_arm_wrist's m_H).
SPHERE_SURROGATE_M_H_KG: float = 2.0


def sphere_12_5mm_surrogate() -> ReducedMassCurve:
    """SURROGATE for the first paper's 12.5 mm spherical-impactor safety curve.

    No digitised data points of the Haddadin et al. (2012) drop-test curves exist, so an
    energy-limited curve of the same monotone, saturating shape stands in for it:
    ``E_max = 0.5 J``, ``m_H = 2 kg`` (the forearm's ISO effective mass). It falls from
    1.58 m/s at 0.5 kg over 1.22 m/s at 1 kg to 0.74 m/s at 20 kg and saturates at
    ``sqrt(2 E / m_H) = 0.71 m/s``. It is NOT the paper's curve.
    """
    return ReducedMassCurve(
        2.0 * SPHERE_SURROGATE_E_MAX_J,
        SPHERE_SURROGATE_M_H_KG,
        "sphere_12_5mm_surrogate",
        source=(
            "SURROGATE for the 12.5 mm sphere curve of Haddadin et al. (2012): no digitised "
            f"data exist, energy-limited stand-in with E_max = {SPHERE_SURROGATE_E_MAX_J:g} J, "
            f"m_H = {SPHERE_SURROGATE_M_H_KG:g} kg; not the paper's data"
        ),
    )


# ----------------------------------------------------------------------------------------
# Factory for scenario files
# ----------------------------------------------------------------------------------------

_COMMON_KEYS = ("type", "name", "scale", "offset")


def _req(spec: Mapping[str, Any], key: str, ctype: str) -> Any:
    if key not in spec:
        raise CurveError(f"curve spec of type {ctype!r} needs key {key!r}")
    return spec[key]


def _str(value: Any, key: str) -> str:
    if not isinstance(value, str):
        raise CurveError(f"curve spec key {key!r} must be a string, got {value!r}")
    return value


def _bool(value: Any, key: str) -> bool:
    if not isinstance(value, bool):
        raise CurveError(f"curve spec key {key!r} must be true or false, got {value!r}")
    return value


def _build_iso_force(spec: Mapping[str, Any]) -> SafetyCurve:
    region = _str(_req(spec, "region", "iso_force"), "region")
    return iso_force_limit(region, transient=_bool(spec.get("transient", True), "transient"))


def _build_iso_pressure(spec: Mapping[str, Any]) -> SafetyCurve:
    region = _str(_req(spec, "region", "iso_pressure"), "region")
    has_cm2, has_m2 = "area_cm2" in spec, "area_m2" in spec
    if has_cm2 == has_m2:
        raise CurveError(
            "curve spec of type 'iso_pressure' needs exactly one of 'area_cm2', 'area_m2'"
        )
    area = (
        _positive(spec["area_cm2"], "area_cm2") * 1e-4
        if has_cm2
        else _positive(spec["area_m2"], "area_m2")
    )
    location = spec.get("location")
    if location is not None:
        location = _str(location, "location")
    transient = _bool(spec.get("transient", True), "transient")
    return iso_pressure_limit(region, area, location=location, transient=transient)


def _build_energy(spec: Mapping[str, Any]) -> SafetyCurve:
    E = _req(spec, "E_max_J", "energy")
    m_H = _req(spec, "m_H_kg", "energy")
    _positive(m_H, "m_H_kg", allow_inf=True)
    return energy_limit(E, m_H, name=f"energy[{float(E):g} J, m_H {float(m_H):g} kg]")


def _build_energy_region(spec: Mapping[str, Any]) -> SafetyCurve:
    return energy_limit_region(_str(_req(spec, "region", "energy_region"), "region"))


def _build_energy_geometry(spec: Mapping[str, Any]) -> SafetyCurve:
    body = _str(_req(spec, "body", "energy_geometry"), "body")
    geometry = _str(_req(spec, "geometry", "energy_geometry"), "geometry")
    return energy_limit_geometry(body, geometry)


def _build_sphere(spec: Mapping[str, Any]) -> SafetyCurve:
    return sphere_12_5mm_surrogate()


def _build_table(spec: Mapping[str, Any]) -> SafetyCurve:
    if "points" in spec:
        if "masses_kg" in spec or "speeds_m_s" in spec:
            raise CurveError("table curve spec: give either 'points' or 'masses_kg'/'speeds_m_s'")
        points = spec["points"]
        if not isinstance(points, (list, tuple)) or not all(
            isinstance(p, (list, tuple)) and len(p) == 2 for p in points
        ):
            raise CurveError("table curve spec: 'points' must be a list of [mass_kg, speed_m_s]")
        masses = [p[0] for p in points]
        speeds = [p[1] for p in points]
    else:
        masses = _req(spec, "masses_kg", "table")
        speeds = _req(spec, "speeds_m_s", "table")
    return TableCurve(masses, speeds, name="table")


#: Curve types of :func:`curve_from_spec` -> (builder, type-specific keys).
_BUILDERS: dict[str, tuple[Callable[[Mapping[str, Any]], SafetyCurve], tuple[str, ...]]] = {
    "iso_force": (_build_iso_force, ("region", "transient")),
    "iso_pressure": (
        _build_iso_pressure,
        ("region", "area_cm2", "area_m2", "location", "transient"),
    ),
    "energy": (_build_energy, ("E_max_J", "m_H_kg")),
    "energy_region": (_build_energy_region, ("region",)),
    "energy_geometry": (_build_energy_geometry, ("body", "geometry")),
    "sphere_surrogate": (_build_sphere, ()),
    "table": (_build_table, ("masses_kg", "speeds_m_s", "points")),
}

#: Valid ``type`` values of a curve spec.
CURVE_TYPES: tuple[str, ...] = tuple(_BUILDERS)


def curve_from_spec(spec: Mapping[str, Any]) -> SafetyCurve:
    """Build a safety curve from a scenario-file dictionary.

    Types and keys (``name``, ``scale`` and ``offset`` are allowed on every type; a
    ``scale`` [-] or ``offset`` [m/s] wraps the curve in :class:`ShiftedCurve`)::

        {type: iso_force, region: hand_fingers, transient: true}
        {type: iso_pressure, region: chest, area_cm2: 1.0, location: sternum}  # or area_m2
        {type: energy, E_max_J: 0.375, m_H_kg: 2.0}
        {type: energy_region, region: lower_arm_wrist}
        {type: energy_geometry, body: unconstrained_hand_forearm, geometry: edge}
        {type: sphere_surrogate}
        {type: table, masses_kg: [1, 5, 20], speeds_m_s: [2.0, 1.0, 0.8]}  # or points: [[m, v]]

    Args:
        spec: The mapping.

    Returns:
        The curve.

    Raises:
        CurveError: Not a mapping, unknown type (lists the valid types), unknown or missing
            keys, unknown region/body/geometry (lists the valid ones), invalid values.
    """
    if not isinstance(spec, Mapping):
        raise CurveError(f"a curve spec must be a mapping, got {type(spec).__name__}")
    if "type" not in spec:
        raise CurveError(f"a curve spec needs a 'type'; valid choices: {', '.join(CURVE_TYPES)}")
    ctype = spec["type"]
    if not isinstance(ctype, str) or ctype not in _BUILDERS:
        raise CurveError(unknown_choice("curve type", str(ctype), CURVE_TYPES))
    builder, keys = _BUILDERS[ctype]
    allowed = set(keys) | set(_COMMON_KEYS)
    extra = sorted(str(k) for k in spec if k not in allowed)
    if extra:
        raise CurveError(
            f"curve spec of type {ctype!r} has unknown key(s) {', '.join(extra)}; "
            f"valid keys: {', '.join(sorted(allowed))}"
        )
    curve = builder(spec)
    name = spec.get("name")
    if name is not None:
        _str(name, "name")
    if "scale" in spec or "offset" in spec:
        return ShiftedCurve(
            curve, scale=spec.get("scale", 1.0), offset=spec.get("offset", 0.0), name=name
        )
    if name is not None:
        curve._name = name
    return curve


# ----------------------------------------------------------------------------------------
# Builtin names for a CLI
# ----------------------------------------------------------------------------------------


def builtin_curve_names() -> list[str]:
    """Short names of the builtin curves, for a command-line interface.

    ``sphere_surrogate``, ``iso_force:<region>`` for every region where transient contact is
    permitted, and ``energy_region:<region>`` for every region with an energy value.
    """
    names = ["sphere_surrogate"]
    names += [f"iso_force:{r}" for r in available_regions() if _transient_allowed(r)]
    energy = _energy_data()["iso_transient"]
    names += [f"energy_region:{r}" for r in energy if r not in _ENERGY_REGION_ALIASES]
    return names


def builtin_curve(name: str) -> SafetyCurve:
    """Build a curve from one of :func:`builtin_curve_names`.

    Raises:
        CurveError: Unknown name (lists the valid ones).
    """
    names = builtin_curve_names()
    if name not in names:
        raise CurveError(unknown_choice("builtin curve", name, names))
    if name == "sphere_surrogate":
        return sphere_12_5mm_surrogate()
    kind, region = name.split(":", 1)
    return iso_force_limit(region) if kind == "iso_force" else energy_limit_region(region)
