"""The planner's entry points for the application (``safemotion plan``, ``compare``): one
call per method, so that both make the same Plan for the same scenario and options.

``make_plan(scenario, method)`` returns a :class:`~safemotion.artifacts.Plan` whose ``meta``
records ``method``, ``solve_time_s``, ``control_margin``, the ``planner_options`` it was made
with, the scenario file's sha256 and the planner code's fingerprint; ``cached_plan`` reuses a
Plan only when all of these match. ``lower_bound(scenario)`` returns the cycle-time lower
bound [s] (:mod:`planner.lower_bound`) and the details, for plans made the same way.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from planner.progress import unless_named
from safemotion.artifacts import Plan
from safemotion.exceptions import PlannerError
from safemotion.scenario import Scenario

if TYPE_CHECKING:
    from planner.lower_bound import LowerBound
    from planner.stats import PlanStats

METHODS = ("ocp", "toppra", "nosafety")


@functools.cache
def planner_fingerprint() -> str:
    """sha256 of the code a plan depends on: the planner's (sub-packages included) and the
    kernel's (``safemotion``: robot models, safety curves, scenario semantics, the checker
    the refinement runs), with the kernel's data files. A cached Plan is reused only by the
    same code: a kernel change (a curve's residual, a robot's limits) makes new plans too.
    Each Python file counts by its syntax tree without docstrings (``ast.dump``), so a change
    of wording or comments keeps the plans; a change of any statement, name or string the
    code uses does not. Computed once per process; each file's tree digest is kept on disk
    by the sha256 of its text (:func:`_tree_digest`). Not covered: the installed packages
    (pinocchio, CasADi, IPOPT, example-robot-data), whose versions the plan's ``meta``
    records."""
    h = hashlib.sha256()
    planner_root = Path(__file__).resolve().parent
    top = planner_root.parent
    kernel = top / "safemotion"
    files = sorted(planner_root.rglob("*.py")) + sorted(kernel.rglob("*.py"))
    for f in files:
        h.update(str(f.relative_to(top)).encode())
        h.update(_tree_digest(f.read_text(encoding="utf-8")).encode())
    for f in sorted(p for p in (kernel / "data").rglob("*") if p.is_file()):
        h.update(str(f.relative_to(top)).encode())
        h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def _tree_digest(source: str) -> str:
    """sha256 of :func:`_code_of` ``(source)``, read from the code cache's digest file when
    this exact text was seen before: parsing and dumping the planner's trees costs about a
    second per process, its digest file a millisecond."""
    from safemotion.codegen import cache_dir

    key = hashlib.sha256(source.encode()).hexdigest()
    path = Path(cache_dir()) / "planner_tree_digests.json"
    try:
        known = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        known = {}
    if key not in known:
        known[key] = hashlib.sha256(_code_of(source).encode()).hexdigest()
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        try:  # written whole and renamed: a concurrent reader sees the old or the new file
            tmp.write_text(json.dumps(known), encoding="utf-8")
            os.replace(tmp, path)
        except OSError:
            pass
    return str(known[key])


def _code_of(source: str) -> str:
    """The syntax tree of ``source`` without its docstrings (module, class, function), as
    text: comments and docstrings do not change it."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            first = node.body[0] if node.body else None
            doc = first.value if isinstance(first, ast.Expr) else None
            if isinstance(doc, ast.Constant) and isinstance(doc.value, str):
                node.body = node.body[1:] or [ast.Pass()]
    return ast.dump(tree)


def planner_options(scenario: Scenario) -> dict[str, Any]:
    """The planner settings a Plan is made with (``scenario.spec.planner``, JSON)."""
    return scenario.spec.planner.model_dump(mode="json")


def cached_plan(path: Path, scenario: Scenario, method: str) -> Plan | None:
    """The Plan at ``path`` if it was made by this planner code, with this method and these
    planner options (margin included), for this exact scenario file (sha256); otherwise None
    (it must be solved again)."""
    from safemotion.artifacts import load_artifact
    from safemotion.exceptions import ArtifactError

    if not Path(path).is_file():
        return None
    try:
        plan = load_artifact(path)
    except ArtifactError:
        return None
    if not isinstance(plan, Plan):
        return None
    m = plan.meta
    ok = (
        m.get("method") == method
        and m.get("scenario_sha256") == scenario.hash
        and m.get("planner_fingerprint") == planner_fingerprint()
        and m.get("planner_options") == planner_options(scenario)
    )
    return plan if ok else None


def with_control_margin(scenario: Scenario, margin: float) -> Scenario:
    """A copy of ``scenario`` planned with ``margin`` left to the tracking controller under
    every limit the controller holds as a hard constraint: v_max and a_max scaled by
    (1 − margin), and the safety curves too (the planner's speed margin m becomes
    1 − (1 − m)(1 − margin)). Without the last, a plan at nearly the safe speed left the QP
    controller almost no headroom: on pick_place_iiwa its safe-speed row bound while it caught
    up a lag in the sideways return 3→1, which then took far longer than planned.
    """
    robot = scenario.robot
    lim = robot.limits.replace(
        v_max=(1 - margin) * robot.limits.v_max, a_max=(1 - margin) * robot.limits.a_max
    )
    p = scenario.spec.planner
    planner = p.model_copy(update={"safety_margin": 1 - (1 - p.safety_margin) * (1 - margin)})
    spec = scenario.spec.model_copy(update={"planner": planner})
    return dataclasses.replace(scenario, robot=dataclasses.replace(robot, limits=lim), spec=spec)


def make_plan(
    scenario: Scenario,
    method: str,
    quiet: bool = False,
    start_from: Plan | None = None,
    parallel: bool = True,
) -> tuple[Plan, PlanStats]:
    """Plan ``scenario`` with ``method`` (``ocp``, ``toppra`` or ``nosafety``), leaving
    ``planner.control_margin`` of the velocity and acceleration limits to the tracking
    controller; ``start_from``: a plan of the same task as one more OCP start;
    ``parallel``: the OCP's starts in forked processes, else one after another
    (:func:`planner.solve.plan_ocp`).

    Returns:
        The Plan (``meta``: ``method``, ``solve_time_s``, ``control_margin``,
        ``planner_options``, ``scenario_sha256``, ``planner_fingerprint``, ``planner_stats``)
        and the planner's stats.
    """
    if method not in METHODS:
        raise PlannerError(f"unknown planning method {method!r}; valid: {', '.join(METHODS)}")
    options = planner_options(scenario)
    spec = scenario.plan_relevant_spec()
    control_margin = float(scenario.spec.planner.control_margin)
    scenario = with_control_margin(scenario, control_margin) if control_margin else scenario
    if method in ("ocp", "nosafety"):
        from planner.solve import plan_ocp

        with unless_named("cycle" if method == "ocp" else "no-safety cycle"):
            plan, stats = plan_ocp(
                scenario,
                safety=method == "ocp",
                verbose=not quiet,
                start_from=start_from,
                parallel=parallel,
            )
    else:
        from planner.toppra_baseline import plan_toppra

        plan, stats = plan_toppra(scenario)
    solve = stats.solve_time_s
    meta = {
        **plan.meta,
        "method": method,
        "solve_time_s": solve,
        "control_margin": control_margin,
        "planner_options": options,
        "scenario_spec": spec,
        "scenario_sha256": scenario.hash,
        "planner_fingerprint": planner_fingerprint(),
        "planner_stats": _jsonable(stats.to_json()),
    }
    return dataclasses.replace(plan, meta=meta), stats


def lower_bound(
    scenario: Scenario,
    nosafety_T: float | None = None,
    verbose: bool = False,
    cycle: Plan | None = None,
) -> LowerBound:
    """The cycle-time lower bound of plans made with ``planner.control_margin`` (as
    :func:`make_plan` makes them; :class:`planner.lower_bound.LowerBound`). ``cycle``: the
    OCP's Plan of the scenario (made here when not given): every relaxation is started from
    it too, so that no part of the bound is a worse local optimum than the plan it bounds."""
    from planner.lower_bound import lower_bound as bound

    if cycle is None:
        cycle, _ = make_plan(scenario, "ocp", quiet=not verbose)
    control_margin = float(scenario.spec.planner.control_margin)
    if control_margin:
        scenario = with_control_margin(scenario, control_margin)
    return bound(scenario, nosafety_T=nosafety_T, cycle=cycle, verbose=verbose)


def discretisation_error(
    scenario: Scenario, plan: Plan, factor: int = 2, verbose: bool = False
) -> dict[str, Any]:
    """The default N's discretisation error on this scenario: the OCP at ``factor`` N nodes
    per segment started from ``plan`` (the OCP's Plan, made by :func:`make_plan`, with the
    same control margin), both cycle times from the checker at 1 ms
    (:func:`planner.solve.refined_cycle`; ``verbose``: its progress lines on stderr).

    Returns ``nodes_per_segment``, ``refined_nodes_per_segment``, ``T_s``, ``T_refined_s``
    (None when the finer problem did not converge), ``relative_error`` (``T / T_refined -
    1``), ``refined_unsafe_samples``, ``status``, ``iterations``, ``solve_time_s``.
    """
    from planner.solve import refined_cycle
    from safemotion.metrics import evaluate

    control_margin = float(scenario.spec.planner.control_margin)
    planned = with_control_margin(scenario, control_margin) if control_margin else scenario
    N = int(scenario.spec.planner.nodes_per_segment)
    if scenario.spec.planner.between_nodes == "refine":
        raise PlannerError(
            "discretisation error: not measured with planner.between_nodes: refine (the plan "
            "may already be on a finer grid)"
        )
    fine, res = refined_cycle(planned, plan, factor, verbose=verbose)
    T = evaluate(scenario, plan).cycle_time_s
    out: dict[str, Any] = {
        "nodes_per_segment": N,
        "refined_nodes_per_segment": N * factor,
        "T_s": T,
        "T_refined_s": None,
        "relative_error": None,
        "refined_unsafe_samples": None,
        "status": res.status,
        "iterations": res.iterations,
        "solve_time_s": res.solve_time_s,
    }
    if fine is not None:
        m = evaluate(scenario, fine)
        out["T_refined_s"] = m.cycle_time_s
        out["refined_unsafe_samples"] = m.unsafe_samples
        if T and m.cycle_time_s:
            out["relative_error"] = T / m.cycle_time_s - 1.0
    return out


def _jsonable(stats: dict[str, Any]) -> dict[str, Any]:
    import json

    return json.loads(json.dumps(stats, default=lambda x: getattr(x, "tolist", str)()))
