"""``safemotion curves [--scenario FILE] [--curve NAME ...] [--out PNG] [--json]``: tabulate
and plot safety curves (paper 1, Fig. 1)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from safemotion.exceptions import SafemotionError
from safemotion_app.commands import print_json


def register(subparsers: Any) -> None:
    s = subparsers.add_parser("curves", help="tabulate and plot safety curves (paper 1, Fig. 1)")
    s.add_argument("--scenario", help="plot the curves of this scenario")
    s.add_argument(
        "--curve",
        action="append",
        help="curve (repeatable): a builtin short name (iso_force:hand_fingers) or a name "
        "the table shows (iso_force[chest, transient], energy[unconstrained_hand_forearm/edge])",
    )
    s.add_argument("--out", help="PNG file")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_curves)


DEFAULT_CURVES = ("sphere_surrogate", "iso_force:hand_fingers", "iso_force:chest")


def _curve_by_name(name: str) -> Any:
    """A builtin curve by its short name (``iso_force:chest``) or by the name its table shows
    (``iso_force[chest, transient]``, ``sphere_12_5mm_surrogate``,
    ``energy[<body>/<geometry>]``)."""
    import re

    from safemotion.exceptions import CurveError
    from safemotion.safety import builtin_curve, curve_from_spec
    from safemotion.safety.curves import builtin_curve_names

    short = builtin_curve_names()
    if name in short:
        return builtin_curve(name)
    for n in short:
        curve = builtin_curve(n)
        if curve.name == name:
            return curve
    m = re.fullmatch(r"energy\[([^/\]]+)/([^/\]]+)\]", name)
    if m:
        try:
            return curve_from_spec(
                {"type": "energy_geometry", "body": m.group(1), "geometry": m.group(2)}
            )
        except (CurveError, ValueError) as exc:
            raise SafemotionError(f"--curve {name!r}: {exc}") from None
    raise SafemotionError(
        f"--curve: unknown curve {name!r}; valid: {', '.join(short)}, the names the table "
        "shows (e.g. sphere_12_5mm_surrogate, iso_force[chest, transient]) or "
        "energy[<body>/<geometry>] (e.g. energy[unconstrained_hand_forearm/edge])"
    )


def cmd_curves(args: argparse.Namespace) -> int:
    from safemotion.safety import curve_from_spec
    from safemotion_app.report.kernel_figures import plot_curves

    curves = []
    if args.scenario:
        from safemotion.scenario import load_scenario

        curves += list(load_scenario(Path(args.scenario)).curves.values())
    for name in args.curve or ([] if args.scenario else DEFAULT_CURVES):
        curves.append(_curve_by_name(name))
    if not args.scenario and not args.curve:
        curves.append(
            curve_from_spec(
                {
                    "type": "energy_geometry",
                    "body": "unconstrained_hand_forearm",
                    "geometry": "edge",
                }
            )
        )
    masses = [0.5, 1.0, 2.0, 3.5, 5.0, 8.0, 12.0, 20.0]
    table = {c.name: {f"{m:g}": float(c(m)) for m in masses} for c in curves}
    out = None
    if args.out:
        out = str(plot_curves(curves, Path(args.out)))
    if args.json:
        print_json(
            {
                "curves": [
                    {"name": c.name, "description": c.describe(), "v_safe_m_s": table[c.name]}
                    for c in curves
                ],
                "figure": out,
            }
        )
        return 0
    width = max(len(c.name) for c in curves)
    print(f"{'v_safe [m/s] at m_u [kg]':<{width}}  " + "  ".join(f"{m:>6g}" for m in masses))
    for c in curves:
        print(f"{c.name:<{width}}  " + "  ".join(f"{table[c.name][f'{m:g}']:6.3f}" for m in masses))
    if out:
        print(f"figure: {out}")
    return 0
