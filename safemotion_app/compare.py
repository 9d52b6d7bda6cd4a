"""The comparison: every controller on the same scenario, judged by the checker.

Controllers (labels used in tables, files and figures):

* ``nominal``: Cartesian impedance, no safety layer (paper 1, black line);
* ``smu``: the Safe Motion Unit's velocity scaling only (blue);
* ``smu+massmin``: SMU + null-space reflected-mass minimisation, attractive potential (green);
* ``toppra+qp``: the fixed-path toppra plan (null space held nominally) tracked by the QP
  controller — the best a velocity-scaling layer can do without the null space;
* ``ocp+qp``: the OCP plan (ours) tracked by the QP controller.

The plans themselves (``plan:toppra``, ``plan:ocp``) are checked too, and the certificate of
the OCP plan (the lower bound of the cycle time, with the ratio of every cycle time to it, and
the default N's discretisation error) is computed unless ``certificate`` is False; it is
cached by fingerprint in the output folder like the plans (:mod:`safemotion_app.certificate`).
"""

from __future__ import annotations

import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

from safemotion.artifacts import Log, Plan, software_versions
from safemotion.exceptions import PlannerError, SafemotionError
from safemotion.metric_types import Metrics
from safemotion.metrics import CheckSeries, metrics_from_series, series
from safemotion.scenario import Scenario

if TYPE_CHECKING:
    from planner.lower_bound import LowerBound

LOCAL = ("nominal", "smu", "smu+massmin")
PLANNED = (("toppra+qp", "toppra"), ("ocp+qp", "ocp"))
CONTROLLERS = (*LOCAL, *(label for label, _ in PLANNED))
SCHEMA = "safemotion.comparison/1"


@dataclass
class Run:
    """One controller's result: its artifact (Log or Plan), the checker's series and metrics
    of it, and what the run itself measured (``extra``: controller timing, tracking, planner
    statistics). The report and its figures render ``series``; nothing judges it again."""

    label: str
    artifact: Log | Plan
    series: CheckSeries
    metrics: Metrics
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def judge(
        cls,
        scenario: Scenario,
        label: str,
        artifact: Log | Plan,
        extra: dict[str, Any] | None = None,
    ) -> Run:
        """The checker on ``artifact`` (its series on the 1 ms grid, then its metrics)."""
        s = series(scenario, artifact)
        return cls(label, artifact, s, metrics_from_series(scenario, artifact, s), extra or {})

    def to_json(self) -> dict[str, Any]:
        return {**self.metrics.to_json(), **self.extra}


@dataclass
class Comparison:
    scenario: Scenario
    runs: dict[str, Run] = field(default_factory=dict)
    plans: dict[str, Run] = field(default_factory=dict)
    lower_bound_s: float | None = None
    #: the bound and its parts (planner.lower_bound)
    lower_bound: LowerBound | None = None
    #: the default N's discretisation error (planner.api.discretisation_error)
    discretisation: dict[str, Any] | None = None
    notes: list[str] = field(default_factory=list)
    #: ``computed``, ``reused`` (from the output folder's certificate.json) or ``not computed``
    certificate: str = "computed"
    #: the certificate's key and computed parts, written as certificate.json (save_artifacts)
    certificate_cache: dict[str, Any] | None = None
    #: steps that raised (a bug, a simulation that broke down): also in ``notes``; the runs
    #: that finished are kept, and ``compare`` exits 1 after writing them
    failures: list[str] = field(default_factory=list)

    def fail(self, step: str, exc: BaseException) -> str:
        """Record that ``step`` raised ``exc`` (a note and a failure); returns the text."""
        text = f"{step} FAILED: {type(exc).__name__}: {exc}"
        self.failures.append(text)
        self.notes.append(text)
        return text

    def controllers_json(self) -> dict[str, dict[str, Any]]:
        """Every run's metrics and measurements by label (the plans as ``plan:<method>``),
        with its cycle time's ratio to the lower bound: ``metrics.json``'s ``controllers``."""
        lb = self.lower_bound_s
        controllers = {}
        for label, run in {**self.runs, **{f"plan:{k}": v for k, v in self.plans.items()}}.items():
            m = run.to_json()
            cycle = run.metrics.cycle_time_s
            m["ratio_to_lower_bound"] = cycle / lb if (lb and cycle) else None
            controllers[label] = m
        return controllers

    def as_json(self) -> dict[str, Any]:
        """The documented ``metrics.json`` object (schema ``safemotion.comparison/1``)."""
        sc = self.scenario
        lb = self.lower_bound_s
        controllers = self.controllers_json()
        return {
            "schema": SCHEMA,
            "scenario": sc.name,
            "scenario_hash": sc.hash,
            "robot": sc.robot.name,
            "generated_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "software": software_versions(),
            "machine": {
                "python": platform.python_version(),
                "platform": platform.platform(),
                "processor": platform.processor() or platform.machine(),
            },
            "lower_bound_s": lb,
            "lower_bound": None if self.lower_bound is None else self.lower_bound.to_json(),
            "discretisation": self.discretisation,
            "certificate": self.certificate,
            "controllers": controllers,
            "notes": self.notes,
        }


def _say(quiet: bool, text: str) -> None:
    if not quiet:
        print(text, file=sys.stderr, flush=True)


def run_comparison(
    scenario: Scenario,
    quiet: bool = False,
    controllers: tuple[str, ...] = CONTROLLERS,
    plan_dir: Path | None = None,
    replan: bool = False,
    certificate: bool = True,
) -> Comparison:
    """Run the requested controllers on ``scenario`` and check every result.

    The OCP's C code (with safety, and without it for the certificate) is compiled in the
    background while the simulations run (:func:`safemotion_app.codecache.compile_ahead`): on a
    robot the code cache has not seen, the solves then find it compiled or being compiled.

    Args:
        plan_dir: where up-to-date plans and the certificate may be reused from
            (``planner.api.cached_plan``, :mod:`safemotion_app.certificate`).
        replan: solve every plan and the certificate again even if up-to-date ones exist.
        certificate: compute the lower bound (with the no-safety plan) and the discretisation
            error; False: the plans and their tracking only.
    """
    from safemotion_app.codecache import compile_ahead, finish

    ahead = None
    if "ocp+qp" in controllers and not _solved_before(scenario, plan_dir, replan, certificate):
        ahead = compile_ahead(scenario, (True, False) if certificate else (True,))
    try:
        return _run_comparison(scenario, quiet, controllers, plan_dir, replan, certificate)
    finally:
        finish(ahead)


def _solved_before(
    scenario: Scenario, plan_dir: Path | None, replan: bool, certificate: bool
) -> bool:
    """Whether the OCPs of this comparison were solved before: its up-to-date OCP plans (and
    the certificate's file, when it is asked for) are in ``plan_dir``. Then no code is
    compiled ahead (the certificate's key is checked when it is read)."""
    from planner.api import cached_plan
    from safemotion_app.certificate import FILE

    if plan_dir is None or replan:
        return False
    methods = ("ocp", "nosafety") if certificate else ("ocp",)
    if any(cached_plan(plan_dir / f"plan_{m}.npz", scenario, m) is None for m in methods):
        return False
    return not certificate or (plan_dir / FILE).is_file()


def _run_comparison(
    scenario: Scenario,
    quiet: bool,
    controllers: tuple[str, ...],
    plan_dir: Path | None,
    replan: bool,
    certificate: bool,
) -> Comparison:
    """:func:`run_comparison`'s runs, in order."""
    from qpctrl.local.scheme import run_local
    from qpctrl.sim import stderr_progress
    from qpctrl.wbc import run_tracking

    comp = Comparison(scenario)
    for c in LOCAL:
        if c not in controllers:
            continue
        _say(quiet, f"[{c}] local scheme in MuJoCo")
        t0 = time.perf_counter()
        try:
            progress = None if quiet else stderr_progress(f"  {c}")
            log = run_local(scenario, c, "potential", progress=progress)
        except (SafemotionError, ValueError) as e:  # e.g. more redundancy than the scheme has
            comp.notes.append(f"{c} omitted: {e}")
            _say(quiet, f"\r  {c}: not applicable: {e}")
            continue
        except Exception as e:  # any other failure: keep the runs that finished
            _say(quiet, f"\r  {comp.fail(c, e)}")
            continue
        _say(quiet, f"\r  {c}: done in {time.perf_counter() - t0:.1f} s")
        comp.runs[c] = Run.judge(scenario, c, log, _controller_timing(log))
    if scenario.trocar is not None and any(c in comp.runs for c in LOCAL):
        comp.notes.append(
            "the local scheme (nominal, smu, smu+massmin) is paper 1's: a Cartesian impedance "
            "at the task frame with no trocar constraint and no joint-limit avoidance, so on a "
            "trocar scenario the shaft leaves the trocar (RCM error) and the joints the task "
            "leaves free run into their hard stops (limit violations, not finished); paper 2's "
            "controllers (safemotion rcm) and ocp+qp keep the trocar"
        )
    from planner.api import cached_plan, make_plan

    def plan_for(method: str, start_from: Plan | None = None) -> Plan:
        """Offline plans are artifacts: reuse the one in ``plan_dir`` when the same planner
        code made it for this exact scenario file, else solve (and say which)."""
        cached = (
            cached_plan(plan_dir / f"plan_{method}.npz", scenario, method)
            if (plan_dir is not None and not replan)
            else None
        )
        if cached is not None and plan_dir is not None:
            comp.notes.append(
                f"plan {method}: reused {plan_dir / f'plan_{method}.npz'} (same "
                "scenario sha256 and planner code; solve time as measured then)"
            )
            _say(quiet, f"  {method}: reusing the up-to-date plan in {plan_dir}")
            return cached
        plan, _ = make_plan(scenario, method, quiet=quiet, start_from=start_from)
        return plan

    for label, method in PLANNED:
        if label not in controllers:
            continue
        _say(quiet, f"[{label}] planning ({method})")
        try:
            plan = plan_for(method)
        except PlannerError as e:
            comp.notes.append(f"{label} omitted: the {method} planner failed: {e}")
            _say(quiet, f"  {method}: FAILED: {e}")
            continue
        except Exception as e:  # keep the runs that finished
            _say(quiet, f"  {comp.fail(f'{label} (planning, {method})', e)}")
            continue
        solve_time = float(plan.meta["solve_time_s"])
        status = str(plan.meta.get("planner_stats", {}).get("status", ""))
        comp.plans[method] = Run.judge(
            scenario,
            f"plan:{method}",
            plan,
            {"planner_solve_time_s": solve_time, "planner_status": status},
        )
        pm = comp.plans[method].metrics
        _say(
            quiet,
            f"  {method}: T = {pm.cycle_time_s or float('nan'):.3f} s, solved in "
            f"{solve_time:.1f} s; tracking with the QP controller",
        )
        try:
            log, extra = run_tracking(scenario, plan, progress=not quiet)
        except Exception as e:  # the plan is kept; the failure is reported
            _say(quiet, f"  {comp.fail(f'{label} (tracking)', e)}")
            continue
        comp.runs[label] = Run.judge(
            scenario, label, log, {**extra, "planner_solve_time_s": solve_time}
        )
    if not certificate:
        comp.certificate = "not computed"
        comp.notes.append(
            "certificate not computed (--no-certificate): no lower bound, no no-safety "
            "optimum, no discretisation error; the plans and their tracking only"
        )
        return comp
    if "ocp+qp" not in comp.runs:
        comp.certificate = "not computed"
        comp.notes.append("no OCP plan: no lower bound computed (it needs the OCP)")
        return comp
    artifact = comp.plans["ocp"].artifact
    ocp_plan = artifact if isinstance(artifact, Plan) else None
    if ocp_plan is None:
        comp.certificate = "not computed"
        comp.notes.append("no lower bound and discretisation error: the OCP artifact is not a Plan")
        return comp
    _certify(comp, ocp_plan, plan_for, quiet, None if replan else plan_dir)
    return comp


def _certify(
    comp: Comparison,
    ocp_plan: Plan,
    plan_for: Callable[..., Plan],
    quiet: bool,
    cache_dir: Path | None,
) -> None:
    """The certificate of ``ocp_plan`` into ``comp``: the lower bound (with the no-safety
    plan, from ``plan_for``) and the discretisation error, each reused from ``cache_dir``'s
    certificate.json when its key matches (:mod:`safemotion_app.certificate`)."""
    from planner.api import discretisation_error, lower_bound
    from planner.lower_bound import LowerBound
    from planner.progress import problem
    from safemotion_app.certificate import FILE, certificate_key, load_certificate

    scenario = comp.scenario
    key = certificate_key(scenario, ocp_plan)
    source = None if cache_dir is None else cache_dir / FILE
    cached = (load_certificate(source, key) if source is not None else None) or {}
    parts: dict[str, Any] = {}
    reused: list[str] = []
    _say(quiet, "[lower bound] kinematic bound, no-safety optimum, segments separated (± safety)")
    try:
        # the safe plan is feasible for the relaxed problem: one more start for it
        with problem("bound (b) no-safety cycle"):
            nosafety = plan_for("nosafety", start_from=ocp_plan)
        comp.plans["nosafety"] = Run.judge(scenario, "plan:nosafety", nosafety)
        if "lower_bound" in cached:
            bound = LowerBound(**cached["lower_bound"])
            reused.append("lower bound")
            _say(quiet, f"  reusing the lower bound of {source}")
        else:
            T_free = float(nosafety.segments[-1].t1 - nosafety.segments[0].t0)
            bound = lower_bound(scenario, nosafety_T=T_free, cycle=ocp_plan, verbose=not quiet)
        parts["lower_bound"] = bound.to_json()
        comp.lower_bound_s = bound.lower_bound_s
        comp.lower_bound = bound
        comp.notes.append(_bound_note(bound))
        _say(quiet, f"  lower bound {bound.lower_bound_s:.3f} s")
    except SafemotionError as e:
        comp.notes.append(f"lower bound not available: {e}")
    except Exception as e:
        comp.fail("lower bound", e)
    N = int(scenario.spec.planner.nodes_per_segment)
    _say(quiet, f"[discretisation] the OCP at N = {2 * N} nodes per segment, from its plan")
    try:
        if "discretisation" in cached:
            d = cached["discretisation"]
            reused.append("discretisation error")
            _say(quiet, f"  reusing the discretisation error of {source}")
        else:
            d = discretisation_error(scenario, ocp_plan, verbose=not quiet)
        comp.discretisation = parts["discretisation"] = d
        T2 = d["T_refined_s"]
        _say(
            quiet,
            f"  discretisation N={d['refined_nodes_per_segment']}: T = "
            f"{'–' if T2 is None else f'{T2:.3f}'} s ({d['status']}, {d['iterations']} it, "
            f"{d['solve_time_s']:.1f} s)",
        )
        comp.notes.append(_discretisation_note(d))
    except SafemotionError as e:
        comp.notes.append(f"discretisation error not measured: {e}")
    except Exception as e:
        comp.fail("discretisation", e)
    comp.certificate_cache = {"key": key, "parts": parts}
    if reused:
        comp.certificate = "reused" if len(reused) == 2 else "computed"
        comp.notes.append(
            f"certificate: {' and '.join(reused)} reused from {source} (same scenario "
            "sha256, planner code and options, and OCP plan; solve times as measured then)"
        )


def _discretisation_note(d: dict[str, Any]) -> str:
    """The report's line on the default N's discretisation error."""
    N, N2 = d["nodes_per_segment"], d["refined_nodes_per_segment"]
    if d["relative_error"] is None:
        return (
            f"discretisation error not measured: the OCP at N = {N2} nodes per segment, "
            f"started from the plan, did not converge ({d['status']}, {d['iterations']} it)"
        )
    return (
        f"discretisation: the OCP at N = {N2} nodes per segment, started from the plan "
        f"(N = {N}), takes {d['T_refined_s']:.3f} s ({d['refined_unsafe_samples']} unsafe "
        f"samples, checker at 1 ms; {d['iterations']} it, {d['solve_time_s']:.0f} s): the "
        f"plan is {100 * d['relative_error']:+.2f} % longer (the default N's discretisation "
        "error on this scenario)"
    )


def _bound_note(bound: LowerBound) -> str:
    """The report's line on the lower bound: its four parts (planner/lower_bound.py)."""
    parts = [
        f"kinematic safety bound {bound.a_kinematic_s:.3f} s",
        f"no-safety optimum {bound.b_nosafety_s:.3f} s",
    ]
    if bound.c_separated_s is not None and bound.c_segments_s is not None:
        per = ", ".join(f"{x:.3f}" for x in bound.c_segments_s)
        parts.append(
            f"segments separated {bound.c_separated_s:.3f} s (per segment the larger of the "
            f"kinematic bound and the segment's own no-safety optimum: {per} s)"
        )
    if bound.d_separated_safe_s is not None and bound.d_segments_s is not None:
        per = ", ".join(f"{x:.3f}" for x in bound.d_segments_s)
        parts.append(
            f"segments separated with safety {bound.d_separated_safe_s:.3f} s (per segment "
            f"the larger of that and the segment's own safe optimum: {per} s)"
        )
    note = f"lower bound = max({'; '.join(parts)}) (planner/lower_bound.py)"
    if bound.c_failed_segments:
        failed = ", ".join(bound.c_failed_segments)
        note += f"; segments without a converged no-safety solve (counted as 0 s): {failed}"
    if bound.d_failed_segments:
        failed = ", ".join(bound.d_failed_segments)
        note += f"; segments without a converged safe solve (counted as 0 s): {failed}"
    return note


def _controller_timing(log: Log) -> dict[str, Any]:
    """Step-time statistics [µs] of a Log that records them, and its deadline misses: steps
    whose measured time exceeds the control period (the simulator's ``dt`` from the Log's
    ``sim_options``, else the Log's median sample step)."""
    import numpy as np

    us = log.controller_step_us
    if us is None or not len(us):
        return {}
    dt = (log.meta.get("sim_options") or {}).get("dt")
    if dt is None and len(log.t) > 1:
        dt = float(np.median(np.diff(log.t)))
    out: dict[str, Any] = {
        "controller_step_us": {
            "median": float(np.median(us)),
            "p95": float(np.percentile(us, 95)),
            "p99": float(np.percentile(us, 99)),
            "max": float(np.max(us)),
        }
    }
    if dt is not None:
        period_us = float(dt) * 1e6
        out["deadline_misses"] = {
            "count": int(np.count_nonzero(np.asarray(us) > period_us)),
            "steps": int(len(us)),
            "period_us": period_us,
        }
    return out
