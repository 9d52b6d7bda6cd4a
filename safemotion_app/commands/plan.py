"""``safemotion plan FILE [--method ocp|toppra|nosafety|oracle] [--json] [--out PATH]
[--nodes N] [--multistart K] [--control-margin F] [--no-baseline]``.

Plans the scenario's task offline through :func:`planner.api.make_plan`, the call
``compare`` uses, so the two make the same Plan for the same options (the control margin of
``planner.control_margin`` included, recorded in the Plan). Writes the Plan
(``results/<scenario>/plan_<method>.npz`` by default; the oracle writes nothing: it prints
its lower bound) and prints the checker's metrics (:func:`safemotion.metrics.evaluate`)
plus the planner's keys ``solve_time_s``, ``control_margin``,
``iterations``, ``status``, ``plan_path`` and, where computed, ``lower_bound_s`` and
``t_toppra_s``. IPOPT's progress goes to stderr unless ``--json``. An infeasible problem exits
with code 1, names the constraint groups that were not met and writes no Plan. Every waypoint's
inverse kinematics runs first, before any method's work (:mod:`safemotion_app.reach`: the
same cached solution the planners start from; on a trocar scenario the planners' trocar
path): an unreachable waypoint is invalid input, exit 2 for every method, naming it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from safemotion.exceptions import NoSolutionError, PlannerError
from safemotion.scenario import Scenario

METHODS = ("ocp", "toppra", "nosafety", "oracle")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("plan", help="plan a scenario offline (OCP, toppra, oracle)")
    p.add_argument("file", help="scenario YAML file")
    p.add_argument("--method", choices=METHODS, default="ocp")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--out", default=None, help="Plan file (default results/<name>/plan_<m>.npz)")
    p.add_argument("--nodes", type=int, default=None, help="override planner.nodes_per_segment")
    p.add_argument("--multistart", type=int, default=None, help="override planner.multistart")
    p.add_argument(
        "--control-margin",
        type=float,
        default=None,
        metavar="F",
        help="override planner.control_margin (fraction of the limits left to the controller)",
    )
    p.add_argument("--no-baseline", action="store_true", help="skip t_toppra_s for --method ocp")
    p.set_defaults(func=run)


def _default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(type(x).__name__)


def run(args: argparse.Namespace) -> int:
    from safemotion.metrics import evaluate
    from safemotion.scenario import load_scenario
    from safemotion_app.reach import require_reachable
    from safemotion_app.summary import format_metrics

    sc = load_scenario(Path(args.file)).with_planner(
        nodes_per_segment=args.nodes,
        multistart=args.multistart,
        control_margin=args.control_margin,
    )
    require_reachable(sc)
    verbose = not args.json
    try:
        out = _plan(sc, args, verbose)
    except NoSolutionError as exc:
        print(f"safemotion plan: {exc}", file=sys.stderr)
        groups = [g for g, _ in exc.groups] if isinstance(exc, PlannerError) else []
        if args.json:
            print(json.dumps({"status": "infeasible", "error": str(exc), "failing_groups": groups}))
        return 1
    plan, extra = out
    checked = None
    if plan is None:
        result = extra
    else:
        checked = evaluate(sc, plan)
        path = Path(args.out) if args.out else Path("results") / sc.name / f"plan_{args.method}.npz"
        written = plan.save(path)
        result = {**checked.to_json(), **extra, "plan_path": str(written)}
    if args.json:
        print(json.dumps(result, default=_default))
    else:
        if checked is not None:
            print(format_metrics(checked))
        keys = (
            "solve_time_s",
            "iterations",
            "status",
            "lower_bound_s",
            "t_toppra_s",
            "t_nosafety_s",
            "plan_path",
        )
        for k in keys:
            if k in result:
                print(f"{k}: {result[k]}")
    return 0


def _plan(sc: Scenario, args: argparse.Namespace, verbose: bool) -> tuple[Any, dict[str, Any]]:
    """The same Plan ``compare`` makes for these options (:func:`planner.api.make_plan`)."""
    from planner.api import lower_bound, make_plan

    if args.method == "oracle":
        lb = lower_bound(sc, verbose=verbose)
        return None, {**lb.to_json(), "status": "ok", "solve_time_s": lb.time_s}
    plan, st = make_plan(sc, args.method, quiet=not verbose)
    extra: dict[str, Any] = {
        "solve_time_s": plan.meta["solve_time_s"],
        "iterations": st.iterations,
        "status": st.status,
        "control_margin": plan.meta["control_margin"],
    }
    if args.method == "toppra":
        extra["t_toppra_s"] = st.T_s
        return plan, extra
    extra.update(starts=st.to_json()["starts"], best_guess=st.best_guess)
    if args.method == "ocp" and not args.no_baseline:
        try:
            _, tst = make_plan(sc, "toppra", quiet=True)
            extra["t_toppra_s"] = tst.T_s
            extra["ratio_ocp_toppra"] = st.T_s / tst.T_s
        except PlannerError as exc:
            extra["t_toppra_s"] = None
            extra["toppra_error"] = str(exc)
    return plan, extra
