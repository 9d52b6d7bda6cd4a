"""``safemotion plan FILE [--method ocp|toppra|nosafety|oracle] [--json] [--out PATH] [--nodes N]
[--multistart K] [--control-margin F] [--no-baseline]``.

Plans the scenario's task offline through :func:`planner.api.make_plan`, the call ``compare``
uses, so the two make the same Plan for the same options (the control margin of
``planner.control_margin`` included, recorded in the Plan). Writes the Plan
(``results/<scenario>/plan_<method>.npz`` by default; the oracle prints its lower bound, parts
(a), (b), (c) one a line, and writes its JSON to ``--out`` when given) and prints the checker's
metrics (:func:`safemotion.metrics.evaluate`) plus the planner's keys ``solve_time_s``,
``control_margin``, ``iterations``, ``status``, ``plan_path`` and, where computed,
``lower_bound_s`` and ``t_toppra_s``. The output path is checked before any work (a folder, or
a path under a file, exits 2) and locked while the command runs (a second ``plan`` onto the
same file, or a ``compare`` writing its folder, exits 2 at once:
:mod:`safemotion_app.outputs`). IPOPT's progress goes to stderr unless ``--json``. An
infeasible problem exits with code 1, names the constraint groups that were not met and writes
no Plan. Every waypoint's inverse kinematics runs first, before any method's work
(:mod:`safemotion_app.reach`: the same cached solution the planners start from; on a trocar
scenario the planners' trocar path): an unreachable waypoint is invalid input, exit 2 for every
method, naming it.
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
    from safemotion.scenario import load_scenario
    from safemotion_app.outputs import check_out_file, locked_file
    from safemotion_app.reach import require_reachable, warn_nominal_path

    sc = load_scenario(Path(args.file)).with_planner(
        nodes_per_segment=args.nodes,
        multistart=args.multistart,
        control_margin=args.control_margin,
    )
    if args.method == "oracle":  # the bound's JSON, written only where asked
        out = None if args.out is None else check_out_file(args.out, suffix="")
    else:
        default = Path("results") / sc.name / f"plan_{args.method}.npz"
        out = check_out_file(args.out or default, suffix=".npz")
    require_reachable(sc)
    warn_nominal_path(sc, args.file)
    if out is None:
        return _run(sc, args, None)
    with locked_file(out):
        return _run(sc, args, out)


def _run(sc: Scenario, args: argparse.Namespace, out: Path | None) -> int:
    from safemotion.io import atomic_write_text
    from safemotion.metrics import evaluate
    from safemotion_app.report.console import format_metrics

    verbose = not args.json
    try:
        made = _plan(sc, args, verbose)
    except NoSolutionError as exc:
        print(f"safemotion plan: {exc}", file=sys.stderr)
        groups = [g for g, _ in exc.groups] if isinstance(exc, PlannerError) else []
        if args.json:
            print(json.dumps({"status": "infeasible", "error": str(exc), "failing_groups": groups}))
        return 1
    plan, extra = made
    checked = None
    if plan is None:
        result = extra
        if out is not None:
            text = json.dumps(result, indent=2, default=_default, allow_nan=False)
            result = {**result, "bound_path": str(atomic_write_text(out, text + "\n"))}
    else:
        assert out is not None
        checked = evaluate(sc, plan)
        written = plan.save(out)
        result = {**checked.to_json(), **extra, "plan_path": str(written)}
    if args.json:
        print(json.dumps(result, default=_default))
        return 0
    if checked is not None:
        print(format_metrics(checked))
    if args.method == "oracle":
        print(format_bound(result))
    keys = (
        "solve_time_s",
        "iterations",
        "status",
        "lower_bound_s",
        "t_toppra_s",
        "t_nosafety_s",
        "plan_path",
        "bound_path",
    )
    for k in keys:
        if k in result:
            print(f"{k}: {_rounded(k, result[k])}")
    return 0


def _rounded(key: str, value: Any) -> str:
    """Times as people read them: solve times to 0.1 s, cycle times to 1 ms."""
    if isinstance(value, float) and key.endswith("_s"):
        return f"{value:.1f}" if key == "solve_time_s" else f"{value:.3f}"
    return str(value)


def format_bound(b: dict[str, Any]) -> str:
    """The lower bound and its parts (a)-(d) (:mod:`planner.lower_bound`), one a line."""

    def per(xs: list[float] | None) -> str:
        return "" if not xs else f" (per segment: {', '.join(f'{x:.3f}' for x in xs)} s)"

    lines = [
        f"lower bound {b['lower_bound_s']:.3f} s = max of",
        f"  (a) kinematic safety bound {b['a_kinematic_s']:.3f} s{per(b.get('a_segments_s'))}",
        f"  (b) no-safety optimum      {b['b_nosafety_s']:.3f} s",
    ]
    if b.get("c_separated_s") is None:
        lines.append("  (c) segments separated     - (the robot does not rest at the waypoints)")
    else:
        lines.append(
            f"  (c) segments separated     {b['c_separated_s']:.3f} s, per segment "
            f"max(a_i, b_i){per(b.get('c_segments_s'))}"
        )
    if b.get("c_failed_segments"):
        lines.append(
            "      no converged no-safety solve (counted as 0 s): "
            + ", ".join(b["c_failed_segments"])
        )
    if b.get("d_separated_safe_s") is not None:
        lines.append(
            f"  (d) separated, with safety {b['d_separated_safe_s']:.3f} s, per segment "
            f"max(a_i, b_i, s_i){per(b.get('d_segments_s'))}"
        )
    if b.get("d_failed_segments"):
        lines.append(
            "      no converged safe solve (counted as 0 s): " + ", ".join(b["d_failed_segments"])
        )
    if b.get("t_ocp_s") is not None:
        lines.append(f"OCP plan {b['t_ocp_s']:.3f} s = {b['ratio_ocp_bound']:.3f} x the bound")
    return "\n".join(lines)


def _plan(sc: Scenario, args: argparse.Namespace, verbose: bool) -> tuple[Any, dict[str, Any]]:
    """The same Plan ``compare`` makes for these options (:func:`planner.api.make_plan`)."""
    from planner.api import lower_bound, make_plan

    if args.method == "oracle":
        cycle, cst = make_plan(sc, "ocp", quiet=not verbose)
        lb = lower_bound(sc, verbose=verbose, cycle=cycle)
        return None, {
            **lb.to_json(),
            "t_ocp_s": cycle.duration,
            "ratio_ocp_bound": cycle.duration / lb.lower_bound_s,
            "status": "ok",
            "solve_time_s": cst.solve_time_s + lb.time_s,
        }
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
