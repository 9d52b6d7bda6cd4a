"""``safemotion sweep STUDY.yaml [--scheduler ADDRESS] [--workers N] [--out DIR] [--json]``:
run a study (:mod:`safemotion_app.sweep`) on Dask distributed.

The study file is validated first (exit 2 naming the field path, nothing written), then the
output folder (``results/<study>/`` unless ``--out``; exit 2 when unusable or when another
sweep writes it). Without ``--scheduler`` the tasks run on an in-process ``LocalCluster`` of
``--workers`` processes (default: the cores); with it, on the workers of that running
scheduler. Records already there for the same scenario, method and code are reused (resume);
no cluster is started when nothing is left. Progress goes to stderr (quiet with ``--json``).
Exit 0 when every task returned a record (infeasible and invalid points are results); 1 when a
task failed with a bug (``error``) or never returned (``lost``: run again to retry it).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from safemotion.exceptions import SafemotionError


def register(subparsers: Any) -> None:
    s = subparsers.add_parser(
        "sweep", help="run a study: a scenario swept over a parameter grid, on Dask"
    )
    s.add_argument("study", help="study YAML file (see safemotion_app/sweep/study.py)")
    s.add_argument(
        "--scheduler", metavar="ADDRESS", help="a running Dask scheduler (tcp://HOST:PORT)"
    )
    s.add_argument(
        "--workers", type=int, metavar="N", help="in-process cluster size (default: cores)"
    )
    s.add_argument("--out", help="output folder (default results/<study name>)")
    s.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    s.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    from safemotion_app.outputs import check_out_dir, locked_dir
    from safemotion_app.sweep import load_study, run_study

    study = load_study(args.study)
    if args.workers is not None and args.workers < 1:
        raise SafemotionError(f"--workers: {args.workers} (expected an integer >= 1)")
    if args.workers is not None and args.scheduler:
        raise SafemotionError("--workers sizes the in-process cluster; not with --scheduler")
    out = check_out_dir(Path(args.out) if args.out else Path("results") / study.name)
    with locked_dir(out):
        summary = run_study(
            study, out, scheduler=args.scheduler, workers=args.workers, quiet=args.json
        )
    counts = summary.counts
    code = 1 if counts.get("error") or counts.get("lost") else 0
    if args.json:
        print(json.dumps(summary.to_json(), indent=2))
        return code
    status = ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
    print(
        f"study {summary.study}: {summary.points} points, {summary.jobs} tasks "
        f"({summary.reused} reused, {summary.submitted} run"
        + (f" on {summary.cluster}" if summary.cluster else "")
        + f") in {summary.wall_time_s:.1f} s: {status}"
    )
    for k in ("table_parquet", "table_csv", "report"):
        print(f"{k.replace('_', ' ')}: {summary.files[k]}")
    for f in summary.files["figures"]:
        print(f"figure: {f}")
    if code:
        print(
            "some tasks failed (error) or never returned (lost): see the report; the lost "
            "ones run again next time"
        )
    return code
