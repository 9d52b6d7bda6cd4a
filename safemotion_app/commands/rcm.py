"""``safemotion rcm FILE --controller position|impedance|hybrid [--json] [--out DIR]``.

Simulates one RCM controller (:mod:`qpctrl.rcm.control`) on a trocar scenario in MuJoCo,
writes the Log (``DIR/rcm_<controller>.npz``, default ``DIR = results/<scenario>``) and two
figures (``rcm_<controller>_error.png``: lateral RCM error and trocar force over time;
``rcm_<controller>_path.png``: end-effector path vs reference), and prints the checker's
metrics (:func:`safemotion.metrics.evaluate`) plus the RCM numbers: max lateral error, max
trocar force, end-effector tracking RMS, controller step time median / p99, and per
controller the measured contact stiffness (impedance) or force error (hybrid).

Exit codes: 0 the run finished within the RCM tolerance (0.1 mm) without limit or insertion
range events; 1 it finished with such a violation (reported, never hidden); 2 invalid input
(scenario, no trocar, a waypoint not reachable through the trocar).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

CONTROLLER_CHOICES = ("position", "impedance", "hybrid")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "rcm", help="simulate RCM control through a trocar (paper 2): position|impedance|hybrid"
    )
    p.add_argument("file", help="scenario file with a trocar")
    p.add_argument("--controller", choices=CONTROLLER_CHOICES, default="position")
    p.add_argument("--out", help="output directory (default results/<scenario>)")
    p.add_argument("--no-figures", action="store_true", help="do not write the PNG figures")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=handle)


def _default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x)}")


def _violations(summary: dict[str, Any]) -> list[str]:
    out = []
    if not summary["lateral_error_within_tolerance"]:
        out.append(
            f"max lateral RCM error {summary['max_lateral_error_m'] * 1e3:.4f} mm exceeds "
            f"{summary['lateral_error_tolerance_m'] * 1e3:g} mm"
        )
    for kind, count in summary["events"].items():
        if kind != "timeout":
            out.append(f"{count} {kind} event(s)")
    if not summary["finished"]:
        out.append("the task did not finish")
    return out


def handle(args: argparse.Namespace) -> int:
    from safemotion.scenario import load_scenario
    from safemotion_app.outputs import check_out_dir, check_out_file, locked_file

    sc = load_scenario(Path(args.file))
    out_dir = check_out_dir(Path(args.out) if args.out else Path("results") / sc.name)
    with locked_file(check_out_file(out_dir / f"rcm_{args.controller}.npz")):
        return _handle(args, sc, out_dir)


def _handle(args: argparse.Namespace, sc: Any, out_dir: Path) -> int:
    from qpctrl.rcm.control import simulate
    from qpctrl.sim import stderr_progress
    from safemotion.metrics import evaluate
    from safemotion_app.report.console import format_metrics

    quiet = bool(args.json)

    progress = None if quiet else stderr_progress(f"  {args.controller}")
    run = simulate(sc, args.controller, progress=progress)
    if not quiet:
        print(file=sys.stderr)
    log_path = run.log.save(out_dir / f"rcm_{args.controller}.npz")
    figures: list[str] = []
    if not args.no_figures:
        from safemotion_app.report.rcm_figures import plot_rcm_error, plot_rcm_path

        title = f"{sc.name}: {args.controller} control through the trocar"
        figures.append(
            str(plot_rcm_error(run.log, out_dir / f"rcm_{args.controller}_error.png", title))
        )
        tissue = sc.spec.simulation.tissue
        flat = (
            tissue is not None and abs(abs(tissue.normal[2]) - np.linalg.norm(tissue.normal)) < 1e-9
        )
        height = float(tissue.point[2]) if tissue is not None and flat else None
        figures.append(
            str(plot_rcm_path(run.log, out_dir / f"rcm_{args.controller}_path.png", title, height))
        )
    metrics = evaluate(sc, run.log)
    s = run.summary
    violations = _violations(s)
    if args.json:
        print(
            json.dumps(
                {
                    "scenario": sc.name,
                    "controller": args.controller,
                    "log": str(log_path),
                    "figures": figures,
                    "rcm": s,
                    "violations": violations,
                    "metrics": metrics.to_json(),
                },
                indent=2,
                default=_default,
            )
        )
        return 1 if violations else 0
    # one RCM line: the checker's summary line ("max force" to 0.01 N) is replaced by it
    print("\n".join(ln for ln in format_metrics(metrics).splitlines() if not ln.startswith("RCM:")))
    checker_force = metrics.rcm_max_force_n
    print(
        f"RCM ({args.controller}): max lateral error {s['max_lateral_error_m'] * 1e3:.4f} mm "
        f"(tolerance {s['lateral_error_tolerance_m'] * 1e3:g} mm); max trocar force "
        f"{s['max_trocar_force_n']:.4f} N simulated (body wall k = "
        f"{s['trocar_stiffness_n_m']:g} N/m), "
        + (
            "-"
            if checker_force is None
            else f"{checker_force:.4f} N by the checker (trocar lateral stiffness x max error)"
        )
    )
    free = s["ee_tracking_rms_free_m"]
    print(
        f"  end-effector tracking RMS {s['ee_tracking_rms_m'] * 1e3:.4f} mm "
        f"(max {s['ee_tracking_max_m'] * 1e3:.4f} mm; out of contact "
        f"{'-' if free is None else f'{free * 1e3:.4f}'} mm), max tissue force "
        f"{s['max_tissue_force_n']:.3f} N"
    )
    print(
        f"  controller step median {s['controller_step_median_us']:.1f} us, "
        f"p99 {s['controller_step_p99_us']:.1f} us"
    )
    if "impedance" in s:
        imp = s["impedance"]
        k = imp["measured_stiffness_n_m"]
        print(
            f"  impedance: commanded K_c {imp['commanded_stiffness_n_m']:g} N/m, measured "
            f"{'-' if k is None else f'{k:.1f}'} N/m "
            f"({'-' if k is None else format(imp['relative_error'] * 100, '.1f')} %, "
            f"{imp['samples']} samples)"
        )
    if "hybrid" in s:
        h = s["hybrid"]
        rms = h["force_rms_error_n"]
        print(
            f"  hybrid: force set point {h['force_set_point_n']:g} N, RMS error "
            f"{'-' if rms is None else f'{rms:.3f}'} N over {h['force_mode_samples']} samples"
        )
    for v in violations:
        print(f"VIOLATION: {v}")
    print(f"log: {log_path}")
    for f in figures:
        print(f"figure: {f}")
    return 1 if violations else 0
