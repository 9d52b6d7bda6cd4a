"""QP whole-body controller benchmark: the time of one control step for 7, 8 and 9 DOF, with
and without the reflected-mass task, and on the trocar scenarios (RCM equality), measured
inside the closed loop on a tracked plan.

    .venv/bin/python bench/bench_wbc.py [--runs R] [--baseline REV] [--cases TEXT]
                                        [--qp-solver daqp|proxqp|quadprog]
    .venv/bin/python bench/bench_wbc.py --profile "iiwa14 (without mass task)"

A control step is ``controller.step(t, q, q̇)``: model update (one pinocchio pass), QP build,
proxsuite solve, the independent residual and torque checks, the observer, the load monitors
and the segment bookkeeping; its wall time is what ``run_closed_loop`` logs
(``Log.controller_step_us``), with the garbage collector paused during the loop as the
simulator does (``gc_paused_in_loop`` is read inside the loop). Every step of every run counts,
the first one (solver set-up) too.

The machine may be shared: a step during which the process was descheduled shows as a wall
time far above its CPU time. Each step's CPU time (``time.thread_time_ns``, taken by a thin
wrapper around the step, ~0.3 µs) is recorded too: ``preempted_steps`` counts the steps whose
wall time exceeds their CPU time by more than 50 µs, and ``cpu_*`` gives the CPU-time
statistics.

Every case runs in a process of its own (a process pool, one task per case and checkout, a
fresh interpreter per task) that imports the package from the checkout it measures.
``--baseline REV`` checks REV out as a temporary git worktree under the system's temporary
directory (removed at the end; nothing is committed), runs every case on both checkouts in the
same pool, alternating case by case, and prints the ratios (this checkout / REV) of the
median and p99 wall times and of the median CPU time: a cost added to the step shows in the
same run, under the same load. ``--qp-solver NAME`` runs this checkout's controller with
another of its QP solvers (e.g. ``proxqp`` beside the default daqp); the baseline keeps its own
default.

Per-phase split (``phases``): one more run per case with each phase of the step timed
(exclusive times, mean and median per step [µs]): ``model update`` (pinocchio's
computeAllTerms and frame placements), ``QP build`` (the compiled C build: observer, POI
beliefs, every task and constraint, the load monitors' terms), ``host tasks`` (the tasks'
numpy parts: the reflected-mass gradient), ``build glue`` (the Python around the build),
``solve`` (proxsuite's update and solve), ``check`` (the compiled residual and torque check
and the observer's record), ``solve glue``, ``load monitors``, ``bookkeeping`` (reference
time, segments) and ``step other`` (the rest of ``step``). The timers add ~0.3 µs per phase,
so this run is kept out of the statistics above. A phase the measured checkout does not have
is absent (its time is in the enclosing phase).

``--profile CASE`` runs cProfile over ``controller.step`` in one run of CASE and prints the
functions by own time (written to bench/out/wbc_profile.txt); C extension calls (pinocchio,
proxsuite) are not seen by cProfile and count in their Python caller.

Writes bench/out/wbc.json: per case ``median_us``, ``p95_us``, ``p99_us``, ``max_us`` (wall,
all runs pooled), the median of each run, the CPU-time statistics and the phase split; with
``--baseline`` also the baseline's record and the ratios.
"""

from __future__ import annotations

import argparse
import gc
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from common import OUT_DIR, save, stats

# no import of the package at module level: each worker imports it from its own checkout
ROOT = Path(__file__).resolve().parents[1]
CURVE = {"type": "energy_geometry", "body": "unconstrained_upper_arm_torso", "geometry": "edge"}
ROBOTS = ("iiwa14", "iiwa14_linear_axis", "panda_rcm")
TROCAR_SCENARIOS = ("rcm_ur5", "rcm_panda")  # their toppra plans, the RCM rows in the QP
TARGET_MEDIAN_US, TARGET_P99_US = 100.0, 100.0
PREEMPTED_US = 50.0  # wall − CPU time of a step above this: the process was descheduled


def cases() -> list[tuple[str, dict[str, Any]]]:
    """(key, spec) of every case, in run order."""
    out = []
    for name in ROBOTS:
        for w in (0.0, 1.0):
            key = f"{name} ({'with' if w else 'without'} mass task)"
            out.append((key, {"robot": name, "w_mass": w}))
    for name in TROCAR_SCENARIOS:
        out.append((f"{name} (trocar equality)", {"scenario": name}))
    return out


# ------------------------------------------------------------------------ in the worker
def _use_checkout(root: str) -> None:
    """Import the package (and the tests' plan helpers) from ``root``, ahead of any installed
    copy; in a fresh worker, before any import of it."""
    if "qpctrl" in sys.modules:
        raise RuntimeError("the worker imported the package before choosing its checkout")
    sys.path[:0] = [root, str(Path(root) / "tests")]


class PhaseTimer:
    """Exclusive wall time per phase within one step [ns]: a phase's time less the phases
    called inside it."""

    def __init__(self) -> None:
        self.acc: dict[str, int] = {}
        self._stack: list[list[Any]] = []

    def wrap(self, name: str, fn: Any) -> Any:
        def timed(*args: Any, **kwargs: Any) -> Any:
            frame = [name, time.perf_counter_ns(), 0]  # name, start, children's time
            self._stack.append(frame)
            try:
                return fn(*args, **kwargs)
            finally:
                self._stack.pop()
                total = time.perf_counter_ns() - frame[1]
                self.acc[name] = self.acc.get(name, 0) + total - frame[2]
                if self._stack:
                    self._stack[-1][2] += total

        return timed


class _TimedCall:
    """A callable object (a compiled C function) whose calls are timed; attributes pass
    through."""

    def __init__(self, inner: Any, timed: Any) -> None:
        object.__setattr__(self, "_inner", inner)
        object.__setattr__(self, "_timed", timed)

    def __call__(self, *args: Any) -> Any:
        return self._timed(*args)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


def _instrument(ctrl: Any, timer: PhaseTimer) -> None:
    """Time the phases of ``ctrl.step`` that this checkout's controller has."""
    import pinocchio as pin

    for fn in ("computeAllTerms", "updateFramePlacements"):
        setattr(pin, fn, timer.wrap("model update", getattr(pin, fn)))
    for attr, name in (("_cbuild", "QP build"), ("_ccheck", "check")):
        inner = getattr(ctrl, attr, None)
        if inner is not None:
            setattr(ctrl, attr, _TimedCall(inner, timer.wrap(name, inner.__call__)))
    # a checkout that calls the compiled functions' ctypes entry points directly
    for attr, name in (("_build_entry", "QP build"), ("_check_entry", "check")):
        entry = getattr(ctrl, attr, None)
        if entry is not None:
            setattr(ctrl, attr, timer.wrap(name, entry))
    methods = {
        "_build_compiled": "build glue",
        "_solve_checked": "solve glue",
        "_monitor_overload": "load monitors",
        "_reference_time": "bookkeeping",
        "_ref_index": "bookkeeping",
        "_bookkeeping": "bookkeeping",
    }
    for attr, name in methods.items():
        if hasattr(ctrl, attr):
            setattr(ctrl, attr, timer.wrap(name, getattr(ctrl, attr)))
    for task in getattr(ctrl, "_host_tasks", []):
        task.host_cost = timer.wrap("host tasks", task.host_cost)
    ctrl.solver.solve_status = timer.wrap("solve", ctrl.solver.solve_status)


def _controller_class(phases: bool, profile: Any = None, region: Any = None) -> type:
    """The controller, recording whether the GC runs in the loop, each step's CPU time and,
    with ``phases``, each step's phase split; with ``profile`` (a cProfile.Profile) profiling
    the steps; with ``region`` (:func:`_step_region`) each step run inside the marker
    function the instruction count collects in."""
    from qpctrl.wbc import QPTrackingController

    class Timed(QPTrackingController):  # type: ignore[misc, valid-type]
        def reset(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
            super().reset(t, q, qd)
            self.gc_enabled_in_loop = gc.isenabled()
            self.cpu_us: list[float] = []
            self.phase_steps: list[dict[str, int]] = []
            self.timer = PhaseTimer() if phases else None
            if self.timer is not None:
                _instrument(self, self.timer)
                self._step = self.timer.wrap("step other", super().step)

        def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> Any:
            c0 = time.thread_time_ns()
            if self.timer is not None:
                self.timer.acc = {}
                out = self._step(t, q, qd)
                self.phase_steps.append(self.timer.acc)
            elif region is not None:
                self._call = (t, q, qd)
                region[0](self._cb)
                out = self._out
            elif profile is not None:
                profile.enable()
                out = super().step(t, q, qd)
                profile.disable()
            else:
                out = super().step(t, q, qd)
            self.cpu_us.append((time.thread_time_ns() - c0) / 1e3)
            return out

        def _region_step(self) -> None:
            self._out = super().step(*self._call)

    return Timed


# callgrind's client requests around the step: ``--toggle-collect=FUNCTION`` does not see a
# function of a library loaded by ctypes (it collected nothing)
MARKER_C = """#include <valgrind/callgrind.h>
void safemotion_step_region(void (*step)(void)) {
    CALLGRIND_TOGGLE_COLLECT;
    step();
    CALLGRIND_TOGGLE_COLLECT;
}
"""
MARKER = "safemotion_step_region"


def _step_region() -> tuple[Any, Any]:
    """[the C marker function, its callback type]: a C function that calls back into Python
    between two callgrind client requests (valgrind's ``callgrind.h``), so that callgrind
    counts exactly the instructions of the steps."""
    import ctypes

    tmp = Path(tempfile.mkdtemp(prefix="safemotion-marker-"))
    (tmp / "marker.c").write_text(MARKER_C)
    lib = tmp / "marker.so"
    cc = os.environ.get("CC", "cc")
    subprocess.run(
        [cc, "-O0", "-shared", "-fPIC", "-o", str(lib), str(tmp / "marker.c")], check=True
    )
    fn = getattr(ctypes.PyDLL(str(lib)), MARKER)
    fn.restype = None
    return fn, ctypes.CFUNCTYPE(None)


def _run_once(
    root: str,
    spec: dict[str, Any],
    phases: bool = False,
    profile: Any = None,
    region: Any = None,
) -> dict[str, Any]:
    """One closed-loop run of a case on the checkout at ``root`` (imported): per-step wall
    and CPU times [µs] and bookkeeping."""
    from qpctrl.sim import Simulator, run_closed_loop
    from qpctrl.wbc import WBCGains

    cls = _controller_class(phases, profile, region)
    solver = {"qp_solver": spec["qp_solver"]} if "qp_solver" in spec else {}  # else the default
    if "robot" in spec:
        import pinocchio as pin
        from plans import joint_plan

        from safemotion.robots import load_robot
        from safemotion.safety import POI, Face, curve_from_spec

        robot = load_robot(spec["robot"])
        q0 = robot.q_home.copy()
        q1 = q0 + 0.25 * np.sign(np.random.default_rng(0).normal(size=robot.n)) * 0.5
        q1 = np.clip(q1, robot.limits.q_min + 0.1, robot.limits.q_max - 0.1)
        plan = joint_plan(robot, [q0, q1, q0], ["a", "b", "a"], [1.5, 1.5])
        pois = [POI("tip", robot.tcp_frame, [Face([0, 0, 1], curve_from_spec(CURVE))])]

        def pose(q: np.ndarray) -> Any:
            p, R = robot.frame_pose(q, robot.tcp_frame)
            return pin.SE3(R, p)

        waypoints = {"a": pose(q0), "b": pose(q1)}
        gains = WBCGains(w_mass=spec["w_mass"])
        ctrl = cls(robot, plan, robot.tcp_frame, pois, waypoints, gains=gains, **solver)
        frame, settle, q_start = robot.tcp_frame, 0.05, q0
    else:
        from planner.toppra_baseline import plan_toppra
        from safemotion.scenario import load_scenario

        sc = load_scenario(Path(root) / "scenarios" / f"{spec['scenario']}.yaml")
        plan, _ = plan_toppra(sc)
        robot, pois = sc.robot, sc.pois
        ctrl = cls(robot, plan, sc.task_frame, pois, sc.waypoints, trocar=sc.trocar, **solver)
        frame, settle, q_start = sc.task_frame, 0.0, plan.q[0]
    if region is not None:
        ctrl._cb = region[1](ctrl._region_step)  # kept alive by the controller
    sim = Simulator(robot, frame)
    wall = time.perf_counter()
    log = run_closed_loop(robot, sim, ctrl, q_start, plan.t[-1] + 0.5, pois, settle=settle)
    wall = time.perf_counter() - wall
    assert log.controller_step_us is not None and log.qp_status is not None
    out = {
        "wall_us": np.asarray(log.controller_step_us),
        "cpu_us": np.asarray(ctrl.cpu_us),
        "realtime_factor": float(log.duration / wall),
        "qp_solved_fraction": float(np.mean(log.qp_status == 0)),
        "qp_cold_restarts": ctrl.solver.cold_restarts,
        "gc_paused_in_loop": not ctrl.gc_enabled_in_loop,
        "n_joints": robot.n,
        "mass_gradient_period": ctrl.gains.mass_gradient_period,
    }
    if phases:
        out["phase_steps"] = ctrl.phase_steps
    return out


def _phase_split(steps: list[dict[str, int]]) -> dict[str, dict[str, float]]:
    """Per phase: mean and median exclusive time per step [µs] (0 in steps without it)."""
    names = list(dict.fromkeys(k for s in steps for k in s))
    split = {}
    for name in names:
        us = np.array([s.get(name, 0) for s in steps]) / 1e3
        split[name] = {"mean_us": float(us.mean()), "median_us": float(np.median(us))}
    total = np.array([sum(s.values()) for s in steps]) / 1e3
    split["total"] = {"mean_us": float(total.mean()), "median_us": float(np.median(total))}
    return split


def measure_run(root: str, spec: dict[str, Any], phases: bool) -> dict[str, Any]:
    """Worker task: one timed run of a case on the checkout at ``root`` (with ``phases``: the
    run with the phase timers, reduced to its split)."""
    _use_checkout(root)
    r = _run_once(root, spec, phases)
    if phases:
        return {"phases": _phase_split(r["phase_steps"])}
    return r


def count_case(root: str, key: str) -> None:
    """Worker (a process of its own under callgrind): one run of case ``key`` on the checkout
    at ``root`` with every step inside the marker; prints the number of steps."""
    _use_checkout(root)
    r = _run_once(root, dict(cases())[key], region=_step_region())
    print(f"steps {r['wall_us'].size}", flush=True)


def instructions(root: str, key: str) -> dict[str, float]:
    """Instructions per control step of case ``key`` on the checkout at ``root``: one run
    under ``valgrind --tool=callgrind``, collecting only inside the steps (independent of
    the machine's load; the first step, the solver's set-up, included)."""
    with tempfile.TemporaryDirectory(prefix="safemotion-callgrind-") as tmp:
        out = Path(tmp) / "callgrind.out"
        cmd = [
            "valgrind",
            "--tool=callgrind",
            "--collect-atstart=no",
            f"--callgrind-out-file={out}",
            sys.executable,
            str(Path(__file__).resolve()),
            "--count-worker",
            root,
            key,
        ]
        proc = subprocess.run(cmd, check=True, capture_output=True, text=True)
        steps = int(proc.stdout.split("steps ")[-1].split()[0])
        totals = [
            ln for ln in out.read_text().splitlines() if ln.startswith(("summary:", "totals:"))
        ]
        ir = int(totals[-1].split()[1])
    if ir == 0:
        raise RuntimeError(f"callgrind counted no instructions in the steps of {key!r}")
    return {"instructions_per_step": ir / steps, "steps": steps}


def profile_case(root: str, spec: dict[str, Any], top: int) -> str:
    """Worker task: cProfile over ``controller.step`` in one run; the report (own time)."""
    import cProfile
    import io
    import pstats

    _use_checkout(root)
    prof = cProfile.Profile()
    r = _run_once(root, spec, profile=prof)
    text = io.StringIO()
    print(f"{r['wall_us'].size} steps, median {np.median(r['wall_us']):.1f} us", file=text)
    pstats.Stats(prof, stream=text).sort_stats("tottime").print_stats(top)
    return text.getvalue()


# ------------------------------------------------------------------------- in the parent
def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    wall = np.concatenate([r["wall_us"] for r in runs])
    cpu = np.concatenate([r["cpu_us"] for r in runs])
    return {
        **stats(wall),
        "run_medians_us": [float(np.median(r["wall_us"])) for r in runs],
        "first_step_us": [float(r["wall_us"][0]) for r in runs],
        "cpu_median_us": float(np.median(cpu)),
        "cpu_p99_us": float(np.percentile(cpu, 99)),
        "preempted_steps": int(np.sum(wall - cpu > PREEMPTED_US)),
        "steps": int(wall.size),
        "runs": len(runs),
        "gc_paused_in_loop": all(r["gc_paused_in_loop"] for r in runs),
        "realtime_factor": float(np.median([r["realtime_factor"] for r in runs])),
        "qp_solved_fraction": float(np.mean([r["qp_solved_fraction"] for r in runs])),
        "qp_cold_restarts": int(sum(r["qp_cold_restarts"] for r in runs)),
        "n_joints": runs[0]["n_joints"],
        "mass_gradient_period": runs[0]["mass_gradient_period"],
        "target_median_us": TARGET_MEDIAN_US,
        "target_p99_us": TARGET_P99_US,
    }


def _report(key: str, r: dict[str, Any], label: str = "") -> None:
    print(
        f"{key:<36}{label:>9} n={r['n_joints']}  median {r['median_us']:6.1f} us  "
        f"p99 {r['p99_us']:6.1f} us  max {r['max_us']:7.1f} us  "
        f"(cpu: median {r['cpu_median_us']:6.1f}, p99 {r['cpu_p99_us']:6.1f}; "
        f"{r['preempted_steps']} preempted)",
        flush=True,
    )


def _report_phases(r: dict[str, Any]) -> None:
    split = r.get("phases")
    if split:
        parts = ", ".join(f"{k} {v['mean_us']:.1f}" for k, v in split.items() if k != "total")
        print(f"{'':<36}{'phases':>9} mean us/step: {parts}", flush=True)


def ratios(new: dict[str, Any], old: dict[str, Any]) -> dict[str, float]:
    """This checkout's statistics over the baseline's."""
    return {
        "median": new["median_us"] / old["median_us"],
        "p99": new["p99_us"] / old["p99_us"],
        "cpu_median": new["cpu_median_us"] / old["cpu_median_us"],
    }


def _git(*args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(ROOT), *args], check=True, capture_output=True, text=True
    ).stdout.strip()


def _add_worktree(rev: str) -> tuple[str, str]:
    """A detached git worktree of ``rev`` in a new temporary directory: (path, commit)."""
    commit = _git("rev-parse", "--verify", f"{rev}^{{commit}}")
    path = tempfile.mkdtemp(prefix=f"safemotion-baseline-{commit[:8]}-")
    _git("worktree", "add", "--detach", path, commit)
    return path, commit


def _pool(jobs: int) -> ProcessPoolExecutor:
    # a fresh interpreter per task: a process imports the package of one checkout only
    return ProcessPoolExecutor(
        max_workers=jobs, mp_context=multiprocessing.get_context("spawn"), max_tasks_per_child=1
    )


def _count_instructions(
    selected: list[tuple[str, Any]], checkouts: list[tuple[str, str]], results: dict, jobs: int
) -> None:
    """Instructions per step (:func:`instructions`) of every selected case and checkout, into
    ``results`` (and their ratio with a baseline)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {
            (key, label): pool.submit(instructions, root, key)
            for key, _ in selected
            for label, root in checkouts
        }
        for key, _ in selected:
            counts = {label: futures[key, label].result() for label, _ in checkouts}
            results[key]["instructions"] = counts["this"]
            line = f"{key:<36} instructions/step {counts['this']['instructions_per_step']:,.0f}"
            if "baseline" in counts:
                results[key]["baseline"]["instructions"] = counts["baseline"]
                ratio = (
                    counts["this"]["instructions_per_step"]
                    / counts["baseline"]["instructions_per_step"]
                )
                results[key]["ratio"]["instructions"] = ratio
                line += (
                    f", baseline {counts['baseline']['instructions_per_step']:,.0f}"
                    f" (ratio {ratio:.3f})"
                )
            print(line, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="closed-loop runs per case")
    parser.add_argument("--baseline", metavar="REV", help="also run the cases on git REV")
    parser.add_argument("--cases", metavar="TEXT", help="only the cases whose key contains it")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--no-phases", action="store_true", help="skip the phase-split runs")
    parser.add_argument(
        "--qp-solver",
        metavar="NAME",
        help="this checkout's controller solver (daqp, proxqp, quadprog; default: its default)",
    )
    parser.add_argument("--profile", metavar="CASE", help="cProfile one run of CASE and stop")
    parser.add_argument(
        "--instructions",
        action="store_true",
        help="also count the instructions per step of each case under callgrind (slow)",
    )
    parser.add_argument("--count-worker", nargs=2, metavar=("ROOT", "CASE"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.count_worker is not None:
        count_case(*args.count_worker)
        return
    if args.runs < 1 or args.jobs < 1:
        parser.error("--runs and --jobs must be at least 1")
    selected = [(k, s) for k, s in cases() if args.cases is None or args.cases in k]
    if not selected:
        parser.error(f"no case matches {args.cases!r}; cases: {', '.join(k for k, _ in cases())}")
    if args.profile is not None:
        spec = dict(cases()).get(args.profile)
        if spec is None:
            parser.error(f"unknown case {args.profile!r}; cases: {', '.join(dict(cases()))}")
        with _pool(1) as pool:
            text = pool.submit(profile_case, str(ROOT), spec, 30).result()
        OUT_DIR.mkdir(parents=True, exist_ok=True)
        (OUT_DIR / "wbc_profile.txt").write_text(f"{args.profile}\n{text}")
        print(text)
        return
    load_start = list(os.getloadavg())
    print(f"load average at start: {load_start} ({os.cpu_count()} cores)", flush=True)
    base = _add_worktree(args.baseline) if args.baseline else None
    try:
        checkouts = [("this", str(ROOT))] + ([("baseline", base[0])] if base else [])
        own = {"qp_solver": args.qp_solver} if args.qp_solver else {}  # this checkout's only
        results: dict[str, Any] = {}
        with _pool(args.jobs) as pool:
            # case by case; within a case the checkouts alternate run by run, so that both
            # see the same load
            futures = {}
            for key, spec in selected:
                for i in [*range(args.runs), *([] if args.no_phases else [None])]:
                    for label, root in checkouts:
                        run_spec = {**spec, **own} if label == "this" else spec
                        futures[key, label, i] = pool.submit(measure_run, root, run_spec, i is None)
            for key, _ in selected:
                for label, root in checkouts:
                    runs = [futures[key, label, i].result() for i in range(args.runs)]
                    r = summarise(runs)
                    if (key, label, None) in futures:
                        r["phases"] = futures[key, label, None].result()["phases"]
                    r["checkout"] = root
                    _report(key, r, label if base else "")
                    _report_phases(r)
                    if label == "this":
                        results[key] = r
                    else:
                        results[key]["baseline"] = r
                        results[key]["ratio"] = q = ratios(results[key], r)
                        print(
                            f"{'':<36}{'ratio':>9} median {q['median']:.3f}  "
                            f"p99 {q['p99']:.3f}  cpu median {q['cpu_median']:.3f}",
                            flush=True,
                        )
        if args.instructions:
            _count_instructions(selected, checkouts, results, args.jobs)
    finally:
        if base is not None:
            _git("worktree", "remove", "--force", base[0])
    results["conditions"] = {
        "runs_per_case": args.runs,
        "qp_solver": args.qp_solver or "the controller's default",
        "jobs": args.jobs,
        "load_average_start": load_start,  # 1, 5, 15 min; this machine has os.cpu_count() cores
        "load_average_end": list(os.getloadavg()),
        "preempted_threshold_us": PREEMPTED_US,
        "commit": _git("rev-parse", "HEAD"),
        "worktree_clean": _git("status", "--porcelain", "--untracked-files=no") == "",
        "baseline": None if base is None else {"rev": args.baseline, "commit": base[1]},
    }
    print(f"load average at end: {results['conditions']['load_average_end']}")
    print(f"saved {save('wbc', results)}")


if __name__ == "__main__":
    main()
