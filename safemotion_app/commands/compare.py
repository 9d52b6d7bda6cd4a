"""``safemotion compare FILE [--json] [--out DIR] [--only LABEL ...] [--nodes N]
[--multistart K] [--replan] [--no-certificate]``: run every controller
on one scenario (see :mod:`safemotion_app.compare`), check them all, and write the report into
``DIR`` (default ``results/<scenario>/``): ``report.md``, ``metrics.json``, ``metrics.csv``,
the Logs and Plans, ``certificate.json`` (the lower bound and discretisation error, reused by
the next run when nothing they depend on changed), and the figures (Fig. 5 layout, speed vs
safe speed and reflected mass per POI, cycle times, Fig. 2b at the pick pose, Fig. 6 for the
linear axis). Progress goes to stderr; ``--json`` prints ``metrics.json`` on stdout and
nothing else.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> None:
    from safemotion_app.compare import CONTROLLERS

    s = subparsers.add_parser("compare", help="run and compare every controller on a scenario")
    s.add_argument("file", help="scenario YAML")
    s.add_argument("--out", help="output directory (default results/<scenario>)")
    s.add_argument("--only", nargs="+", choices=CONTROLLERS, help="run only these controllers")
    s.add_argument(
        "--replan",
        action="store_true",
        help="solve the plans and the certificate again even if up-to-date ones are in the "
        "output dir",
    )
    s.add_argument(
        "--no-certificate",
        dest="certificate",
        action="store_false",
        help="plan and track only: no lower bound (no-safety optimum, separated segments) and "
        "no discretisation error (the report says they were not computed)",
    )
    s.add_argument("--nodes", type=int, default=None, help="override planner.nodes_per_segment")
    s.add_argument("--multistart", type=int, default=None, help="override planner.multistart")
    s.add_argument("--json", action="store_true", help="print metrics.json on stdout")
    s.set_defaults(func=cmd_compare)


def cmd_compare(args: Any) -> int:
    from safemotion.scenario import load_scenario
    from safemotion_app.compare import CONTROLLERS, run_comparison
    from safemotion_app.outputs import check_out_dir, locked_dir, staged_dir
    from safemotion_app.reach import require_reachable, warn_nominal_path
    from safemotion_app.report.artifacts import save_artifacts
    from safemotion_app.report.compare_figures import comparison_figures
    from safemotion_app.report.comparison import json_text, report_json, write_report
    from safemotion_app.report.console import console_table

    scenario = load_scenario(Path(args.file)).with_planner(
        nodes_per_segment=args.nodes, multistart=args.multistart
    )
    out_dir = check_out_dir(Path(args.out) if args.out else Path("results") / scenario.name)
    require_reachable(scenario)
    warn_nominal_path(scenario, args.file)
    # one writer per folder; the run is written next to it and moved into place when complete
    with locked_dir(out_dir), staged_dir(out_dir) as stage:
        comp = run_comparison(
            scenario,
            quiet=args.json,
            controllers=tuple(args.only or CONTROLLERS),
            plan_dir=out_dir,
            replan=args.replan,
            certificate=args.certificate,
        )
        save_artifacts(comp, stage)
        try:
            figs = comparison_figures(comp, stage)
        except Exception as e:  # the runs and the report are written all the same
            comp.fail("figures", e)
            figs = []
        data = report_json(comp)
        written = write_report(comp, stage, figs, data)
    code = 1 if comp.failures else 0
    for failure in comp.failures:
        print(f"safemotion compare: {failure}", file=sys.stderr)
    if args.json:
        print(json_text(data))
        return code
    print(console_table(comp))
    print(f"report: {out_dir / written['md'].name}")
    return code
