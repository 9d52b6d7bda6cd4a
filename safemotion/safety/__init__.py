"""Biomechanical safety: safety curves v_safe(m) and points of interest with faces."""

from __future__ import annotations

from safemotion.safety.curves import (
    CURVE_TYPES,
    GEOMETRY_BODY_M_H_KG,
    SPHERE_SURROGATE_E_MAX_J,
    SPHERE_SURROGATE_M_H_KG,
    ReducedMassCurve,
    SafetyCurve,
    ShiftedCurve,
    TableCurve,
    available_regions,
    builtin_curve,
    builtin_curve_names,
    curve_from_spec,
    energy_limit,
    energy_limit_geometry,
    energy_limit_region,
    iso_force_limit,
    iso_pressure_limit,
    sphere_12_5mm_surrogate,
)
from safemotion.safety.poi import DEFAULT_CONE_DEG, EXPOSURE_TOL, POI, ZERO_SPEED_THRESHOLD, Face

__all__ = [
    "CURVE_TYPES",
    "DEFAULT_CONE_DEG",
    "EXPOSURE_TOL",
    "GEOMETRY_BODY_M_H_KG",
    "POI",
    "SPHERE_SURROGATE_E_MAX_J",
    "SPHERE_SURROGATE_M_H_KG",
    "ZERO_SPEED_THRESHOLD",
    "Face",
    "ReducedMassCurve",
    "SafetyCurve",
    "ShiftedCurve",
    "TableCurve",
    "available_regions",
    "builtin_curve",
    "builtin_curve_names",
    "curve_from_spec",
    "energy_limit",
    "energy_limit_geometry",
    "energy_limit_region",
    "iso_force_limit",
    "iso_pressure_limit",
    "sphere_12_5mm_surrogate",
]
