"""The work of one (point, method) task, run on a Dask worker: the same library calls the
commands make (``plan``, ``track``, ``local``, ``massmap``), judged by the checker.

:func:`run_task` never raises for a property of the point: it returns a :class:`TaskResult`
whose ``record`` has ``status``

* ``ok``: the method ran (its verdict may still be unsafe, over a limit, not finished);
* ``infeasible``: a :class:`~safemotion.exceptions.NoSolutionError` (an infeasible plan, a
  solver that did not converge): the diagnosis is the result;
* ``invalid``: the substituted scenario fails the scenario loader or a waypoint is out of reach
  (any other :class:`~safemotion.exceptions.SafemotionError`), with the problem lines;
* ``error``: any other exception (a bug), with its type, message and traceback tail.

Methods (:data:`METHODS`): ``toppra``, ``ocp``, ``nosafety`` (plans, :func:`planner.api.make_plan`),
``oracle`` (the lower bound, which solves the OCP first to start every relaxation from it;
its ``cycle_time_s`` column is the bound), ``toppra+qp`` and
``ocp+qp`` (the plan tracked by the QP controller in MuJoCo, :func:`qpctrl.wbc.run_tracking`; a
plan already made by the same study's ``toppra`` / ``ocp`` task of the point is passed in, not
solved again), ``nominal``, ``smu``, ``smu+massmin`` (paper 1's local scheme,
:func:`qpctrl.local.scheme.run_local`), ``selfmotion`` (the reflected mass over the self-motion
at the pick pose, :func:`safemotion.selfmotion.pick_pose`).

OCP multistart in a Dask worker: with ``TaskSpec.parallel_starts`` the planner forks one
process per start (:mod:`planner.solve`), and a daemonic process cannot have children.
``safemotion sweep``'s own ``LocalCluster`` starts its workers with
``distributed.worker.daemon: False``; workers started by hand need
``DASK_DISTRIBUTED__WORKER__DAEMON=False`` in their environment. In a daemonic worker an OCP
method with ``planner.multistart`` > 1 and parallel starts is recorded as ``error`` saying so.
Without ``parallel_starts`` (the engine's choice when its workers have a core each) the
starts run one after another in the worker: the toppra start first, the detour blocks and
their start only when it fails (:func:`planner.solve.plan_ocp`), so a point costs one start's
CPU time where the race of two forked starts cost about two; where the other start would have
won the race, the point's cycle is that start's local optimum instead (the record's
``parallel_starts`` and ``planner.starts`` say which ran).
"""

from __future__ import annotations

import functools
import hashlib
import multiprocessing
import os
import socket
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

PLANS = ("toppra", "ocp", "nosafety")
TRACKED = {"toppra+qp": "toppra", "ocp+qp": "ocp"}
LOCAL = ("nominal", "smu", "smu+massmin")
#: Every method a study may list.
METHODS: tuple[str, ...] = (*PLANS, "oracle", *TRACKED, *LOCAL, "selfmotion")
#: Methods that solve an OCP (fork a multistart pool).
OCP_METHODS = ("ocp", "nosafety", "oracle", "ocp+qp")

#: Top-level keys a method adds to the checker's metrics (a record's ``extra``).
EXTRA_KEYS: frozenset[str] = frozenset(
    {
        "solve_time_s",
        "planner_status",
        "iterations",
        "control_margin",
        "parallel_starts",
        "planner",
        "joint_limit_margin",
        "lower_bound_s",
        "lower_bound",
        "plan",
        "cycle_time_ratio_to_plan",
        "controller",
        "controller_step_us",
        "deadline_misses",
        "qp_status_counts",
        "qp_cold_restarts",
        "tracking",
        "plan_cycle_time_s",
        "events",
        "realtime_factor",
        "mass_task_weight",
        "path_deviation",
        "selfmotion",
        "m_min_kg",
        "m_nominal_kg",
        "m_max_kg",
        "v_safe_gain",
    }
)

#: Roots whose source decides a record (the key's code fingerprint).
_ROOT = Path(__file__).resolve().parents[2]
_FINGERPRINTED = ("safemotion", "planner", "qpctrl")
_FINGERPRINTED_FILES = (
    "safemotion_app/sweep/tasks.py",
    "safemotion_app/reach.py",
)


def checker_keys() -> frozenset[str]:
    """The top-level keys of :meth:`safemotion.metric_types.Metrics.to_json`."""
    from safemotion.metric_types import Metrics

    props = {"consistent", "limit_violations_total", "mean_reflected_mass_kg", "tracking"}
    return frozenset(Metrics.__dataclass_fields__) | props


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """sha256 of the code a record depends on: the kernel, planner and controllers (sources
    and data files) and this module. :func:`planner.api.planner_fingerprint` decides whether a
    Plan is fresh; a record depends on the checker and the controllers too."""
    h = hashlib.sha256()
    files = [
        f
        for root in _FINGERPRINTED
        for f in sorted((_ROOT / root).rglob("*"))
        if f.suffix in (".py", ".yaml", ".json")
    ]
    files += [_ROOT / f for f in _FINGERPRINTED_FILES]
    for f in files:
        h.update(str(f.relative_to(_ROOT)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def warm_up(methods: tuple[str, ...] = METHODS) -> None:
    """Import what ``methods`` need (several seconds: toppra imports scipy and matplotlib),
    so that the first task on a worker does not count the imports in its solve time."""
    import importlib

    modules = ["safemotion.metrics", "safemotion.scenario", "safemotion_app.reach", "planner.api"]
    wanted = set(methods)
    if wanted & {"toppra", "toppra+qp"}:
        modules.append("planner.toppra_baseline")
    if wanted & set(OCP_METHODS):
        modules += ["planner.solve", "planner.lower_bound"]
    if wanted & set(TRACKED):
        modules.append("qpctrl.wbc")
    if wanted & set(LOCAL):
        modules.append("qpctrl.local.scheme")
    if "selfmotion" in wanted:
        modules.append("safemotion.selfmotion")
    for name in modules:
        importlib.import_module(name)


@dataclass(frozen=True)
class TaskSpec:
    """What a worker needs for one task (pickled to it)."""

    key: str
    study: str
    point: int
    params: dict[str, Any]
    method: str
    data: dict[str, Any]
    digest: str
    #: return the Plan too (a tracked task of the same point takes it)
    keep_plan: bool = False
    #: the OCP's starts in forked processes (else one after another, in the worker)
    parallel_starts: bool = True


@dataclass
class TaskResult:
    """A task's record (JSON-ready) and, for a plan method, the Plan (for tracked methods)."""

    record: dict[str, Any]
    plan: Any = None


def _worker_info() -> dict[str, Any]:
    address = None
    try:
        from distributed import get_worker

        address = get_worker().address
    except (ImportError, ValueError):
        pass
    return {"host": socket.gethostname(), "pid": os.getpid(), "address": address}


def _cpu_time() -> float:
    """User + system CPU time [s] of this process and of its children that have ended (the
    OCP's forked starts): a task's cost independent of the machine's load."""
    import resource

    own, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _jsonable(x: Any) -> Any:
    """Numpy scalars and arrays to Python, non-finite floats to None (records are strict JSON)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)


def run_task(spec: TaskSpec, upstream: TaskResult | None = None) -> TaskResult:
    """Run ``spec.method`` on the point's scenario; the record of the outcome (never raises
    for the point: see the module docstring). ``upstream``: the point's plan task result, for
    a tracked method."""
    t0, cpu0 = time.perf_counter(), _cpu_time()
    record: dict[str, Any] = {
        "key": spec.key,
        "study": spec.study,
        "point": spec.point,
        "params": spec.params,
        "method": spec.method,
        "scenario_sha256": spec.digest,
        "status": "ok",
        "metrics": None,
        "extra": {},
        "diagnosis": None,
    }
    plan = None
    try:
        metrics, extra, plan = _run(spec, upstream)
        record["metrics"], record["extra"] = metrics, extra
    except Exception as exc:  # noqa: BLE001 - every failure of a point is its record
        record["status"], record["diagnosis"] = _diagnose(exc)
    record["wall_time_s"] = time.perf_counter() - t0
    record["cpu_time_s"] = _cpu_time() - cpu0  # this process and its finished children
    record["worker"] = _worker_info()
    record["worker_code_fingerprint"] = code_fingerprint()
    return TaskResult(_jsonable(record), plan if spec.keep_plan else None)


def _diagnose(exc: BaseException) -> tuple[str, dict[str, Any]]:
    from safemotion.exceptions import NoSolutionError, PlannerError, SafemotionError, ScenarioError

    diagnosis: dict[str, Any] = {"type": type(exc).__name__, "message": str(exc)}
    if isinstance(exc, NoSolutionError):
        if isinstance(exc, PlannerError):
            diagnosis["failing_groups"] = [g for g, _ in exc.groups]
        if "time limit" in str(exc):  # depends on the machine's load: run again next time
            diagnosis["time_limit"] = True
        return "infeasible", diagnosis
    if isinstance(exc, ScenarioError):
        diagnosis["problems"] = list(exc.problems)
        return "invalid", diagnosis
    if isinstance(exc, SafemotionError):
        return "invalid", diagnosis
    diagnosis["traceback"] = traceback.format_exc(limit=-4)
    return "error", diagnosis


def _scenario(spec: TaskSpec) -> Any:
    import dataclasses

    from safemotion.scenario import load_scenario_dict
    from safemotion_app.reach import require_reachable

    source = f"{spec.study} point {spec.point} {spec.params}"
    sc = load_scenario_dict(spec.data, source)
    sc = dataclasses.replace(sc, hash=spec.digest)  # artifacts record the point's digest
    return require_reachable(sc)


def _run(
    spec: TaskSpec, upstream: TaskResult | None
) -> tuple[dict[str, Any] | None, dict[str, Any], Any]:
    from safemotion.exceptions import SafemotionError
    from safemotion.metrics import evaluate

    if spec.method not in METHODS:
        raise SafemotionError(f"unknown method {spec.method!r}; valid: {', '.join(METHODS)}")
    sc = _scenario(spec)
    # the lower bound's relaxations fork their starts (planner.solve) whatever parallel_starts
    forks = spec.method == "oracle" or (spec.parallel_starts and sc.spec.planner.multistart > 1)
    if spec.method in OCP_METHODS and forks and multiprocessing.current_process().daemon:
        raise RuntimeError(
            "this Dask worker is a daemonic process and cannot fork the OCP's multistart pool "
            f"(method {spec.method}, planner.multistart = {sc.spec.planner.multistart}): start "
            "the workers with DASK_DISTRIBUTED__WORKER__DAEMON=False (safemotion sweep's own "
            "cluster does)"
        )
    if spec.method in PLANS:
        plan, extra = _plan(sc, spec.method, spec.parallel_starts)
        return (
            evaluate(sc, plan).to_json(),
            {**extra, "joint_limit_margin": _margin(sc, plan.q)},
            plan,
        )
    if spec.method == "oracle":
        from planner.api import lower_bound

        lb = lower_bound(sc)
        extra = {
            "lower_bound_s": lb.lower_bound_s,
            "lower_bound": lb.to_json(),
            "solve_time_s": lb.time_s,
        }
        return None, extra, None
    if spec.method in TRACKED:
        return (*_tracked(sc, spec.method, upstream, spec.parallel_starts), None)
    if spec.method in LOCAL:
        from qpctrl.local.scheme import path_deviation, run_local

        log = run_local(sc, spec.method, "potential")
        extra = {
            "path_deviation": path_deviation(sc, log),
            "joint_limit_margin": _margin(sc, log.q),
        }
        return evaluate(sc, log).to_json(), extra, None
    return None, _selfmotion(sc), None


def _plan(sc: Any, method: str, parallel: bool = True) -> tuple[Any, dict[str, Any]]:
    from planner.api import make_plan

    plan, st = make_plan(sc, method, quiet=True, parallel=parallel)
    return plan, {
        "parallel_starts": parallel if method != "toppra" else None,
        "solve_time_s": plan.meta["solve_time_s"],
        "planner_status": st.status,
        "iterations": st.iterations,
        "control_margin": plan.meta["control_margin"],
        "planner": st.to_json(),
    }


def _tracked(
    sc: Any, method: str, upstream: TaskResult | None, parallel: bool = True
) -> tuple[dict[str, Any], dict[str, Any]]:
    from qpctrl.wbc import run_tracking
    from safemotion.exceptions import NoSolutionError
    from safemotion.metrics import evaluate

    base = TRACKED[method]
    if upstream is not None and upstream.record["status"] != "ok":
        d = upstream.record["diagnosis"] or {}
        raise NoSolutionError(
            f"the {base} plan failed ({upstream.record['status']}): {d.get('message', '')}"
        )
    if upstream is not None and upstream.plan is not None:
        plan, plan_extra, reused = upstream.plan, upstream.record["extra"], True
        plan_metrics = upstream.record["metrics"] or {}
    else:
        plan, plan_extra = _plan(sc, base, parallel)
        plan_metrics, reused = evaluate(sc, plan).to_json(), False
    log, extra = run_tracking(sc, plan)
    checked = evaluate(sc, log)
    out = {
        **extra,
        "joint_limit_margin": _margin(sc, log.q),
        "solve_time_s": plan_extra["solve_time_s"],
    }
    out["plan"] = {
        "method": base,
        "reused_from_task": reused,
        "cycle_time_s": plan_metrics.get("cycle_time_s"),
        "verdict": plan_metrics.get("verdict"),
        "unsafe_samples": plan_metrics.get("unsafe_samples"),
        "limit_violations_total": plan_metrics.get("limit_violations_total"),
        "solve_time_s": plan_extra["solve_time_s"],
        "planner_status": plan_extra["planner_status"],
    }
    if checked.cycle_time_s and extra.get("plan_cycle_time_s"):
        out["cycle_time_ratio_to_plan"] = checked.cycle_time_s / extra["plan_cycle_time_s"]
    metrics = {**checked.to_json(), "tracking": extra["tracking"]}
    return metrics, out


def _margin(sc: Any, q: np.ndarray) -> dict[str, Any]:
    """Smallest distance of any joint from its position limits over a trajectory [rad or m]
    (negative: past a limit) and the joint."""
    lim = sc.robot.limits
    q = np.asarray(q, dtype=float)
    d = np.minimum(q - lim.q_min, lim.q_max - q).min(axis=0)
    j = int(np.argmin(d))
    return {"min": float(d[j]), "joint": sc.robot.joint_names[j]}


def _selfmotion(sc: Any) -> dict[str, Any]:
    """m_u of the first POI over the self-motion at the pick pose, in the direction of the
    segment that arrives there: min and max within the joint limits, at the IK posture, and
    the safe-speed gain v_safe(m_min) / v_safe(m_nominal)."""
    from safemotion.exceptions import SafemotionError
    from safemotion.selfmotion import pick_pose, trace_self_motion

    robot = sc.robot
    leading = robot.n - 7
    if leading not in (0, 1) or (leading == 1 and robot.joint_kind(0) != "prismatic"):
        raise SafemotionError(
            f"selfmotion needs a 7-joint arm (optionally on a linear axis); {robot.name} "
            f"has {robot.n} joints"
        )
    wp, seg = pick_pose(sc)
    u = sc.segment_direction(seg)
    poi = sc.pois[0]
    q0 = sc.waypoint_configuration(wp)
    sm = trace_self_motion(
        robot,
        q0,
        u,
        frame=sc.task_frame,
        poi_frame=poi.frame,
        fixed=tuple(range(leading)),
        coordinate=leading + 2,
        with_armature=sc.with_armature,
    )
    reach = sm.m_u[sm.reachable]
    m_nom = float(sm.m_u[0])
    m_min = float(reach.min()) if reach.size else m_nom
    m_max = float(reach.max()) if reach.size else m_nom
    _, R = robot.frame_pose(q0, poi.frame)
    v_min, v_nom = poi.safe_speed_along(m_min, R, u), poi.safe_speed_along(m_nom, R, u)
    return {
        "m_min_kg": m_min,
        "m_nominal_kg": m_nom,
        "m_max_kg": m_max,
        "v_safe_gain": v_min / v_nom if np.isfinite(v_min) and np.isfinite(v_nom) else None,
        "selfmotion": {
            "waypoint": wp,
            "segment": sc.segment_names()[seg],
            "direction": u.tolist(),
            "poi": poi.name,
            "samples": len(sm.q),
            "closed": sm.closed,
            "reachable_fraction": float(sm.reachable.mean()),
            "v_safe_min_mass_m_s": v_min,
            "v_safe_nominal_m_s": v_nom,
            "extrema": [e.as_dict() for e in sm.extrema],
        },
    }
