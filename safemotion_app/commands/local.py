"""``safemotion local FILE --controller nominal|smu|smu+massmin [--variant potential|gradient]
[--json] [--out DIR] [--figures]``: run one controller of paper 1's local scheme in MuJoCo,
write its Log and print the checker's metrics.

The Log goes to ``results/<scenario>/local_<controller>[_<variant>].npz`` (``--out DIR``
replaces ``results/<scenario>``; ``smu+massmin`` is spelled ``smu_massmin`` in file names).
Progress goes to stderr (quiet with ``--json``). The metrics are the independent checker's
(:func:`safemotion.metrics.evaluate`) plus ``path_deviation`` (largest distance of the task
frame from its segment's line [m]).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def log_name(controller: str, variant: str) -> str:
    """File stem of a local controller's Log."""
    stem = "local_" + controller.replace("+", "_")
    return stem + (f"_{variant}" if controller == "smu+massmin" else "")


def register(subparsers: Any) -> None:
    s = subparsers.add_parser(
        "local",
        help="run paper 1's local scheme (nominal | SMU | "
        "SMU + null-space mass minimisation) in MuJoCo",
    )
    s.add_argument("file", help="scenario YAML")
    s.add_argument("--controller", default="nominal", choices=["nominal", "smu", "smu+massmin"])
    s.add_argument(
        "--variant",
        default="potential",
        choices=["potential", "gradient"],
        help="mass-minimisation scheme (with smu+massmin)",
    )
    s.add_argument("--out", help="output directory (default results/<scenario>)")
    s.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    s.add_argument(
        "--figures",
        action="store_true",
        help="also redraw the figures from the Logs present in the output directory",
    )
    s.set_defaults(func=cmd_local)


def cmd_local(args: argparse.Namespace) -> int:
    from qpctrl.local.scheme import path_deviation, run_local
    from qpctrl.sim import stderr_progress
    from safemotion.metrics import metrics_from_series, series
    from safemotion_app.outputs import check_out_dir, check_out_file, locked_file
    from safemotion_app.reach import load_reachable
    from safemotion_app.report.console import format_metrics

    sc = load_reachable(args.file)
    out_dir = check_out_dir(Path(args.out) if args.out else Path("results") / sc.name)
    target = check_out_file(out_dir / log_name(args.controller, args.variant))
    with locked_file(target):
        progress = None if args.json else stderr_progress(f"{sc.name} {args.controller}")
        log = run_local(sc, args.controller, args.variant, progress=progress)
        if progress is not None:
            print(file=sys.stderr)
        path = log.save(target)
    s = series(sc, log)
    checked = metrics_from_series(sc, log, s)
    deviation = path_deviation(sc, log, s.task_position)
    metrics = {**checked.to_json(), "path_deviation": deviation, "log": str(path)}
    figures: list[str] = []
    if args.figures:
        from safemotion_app.report.local_figures import figures_for

        judged = {str(log.meta.get("controller", target.stem)): s}
        figures = metrics["figures"] = [str(p) for p in figures_for(sc, out_dir, judged)]
    code = 0 if checked.finished else 1
    if args.json:
        print(json.dumps(metrics, indent=2))
        return code
    print(format_metrics(checked))
    print(f"path deviation: max {deviation['max_m'] * 1e3:.3f} mm")
    print(f"log: {path}")
    for fig in figures:
        print(f"figure: {fig}")
    return code
