"""Planner benchmark: OCP solve time against nodes per segment N and against the DOF.

    .venv/bin/python bench/bench_planner.py [--quick] [--sections ...] [--baseline REV]

* whole cycle (``--baseline REV``: side by side with git REV, in a temporary worktree, the
  order alternating run by run): ``plan_ocp`` of ``pick_place_iiwa``, ``pick_place_panda`` and
  ``rcm_ur5`` as the CLI runs it (``planner.control_margin`` applied, build, guesses, the
  starts as ``plan_ocp`` runs them on this machine: racing with the detours with
  ``planner.solve.RACE_MIN_CORES`` cores or more, else one after another), each in its own
  process: wall and CPU
  time (the process and its forked starts), cycle time, and this checkout's checker on the
  plan (closure of the cycle, unsafe samples, limit violations); medians and ratios;
* split: where one IPOPT iteration's CPU time goes on the whole cycle from the toppra start,
  for the safe plan's barrier target (factorisations, back-solves, evaluations, the share of
  iterations with an inertia correction);
* vs N: ``pick_place_iiwa`` (whole cycle) at N in (10, 20, 40, 80) (``--nodes``;
  ``--quick``: (8, 12)): the default N from the nominal start, each finer N from the last
  solution (exact on the finer grid), so that every N refines the same local optimum (from
  their own nominal starts, different N can end in different local optima, which is not
  discretisation error); the default N's discretisation error: its cycle time against the
  finest N's (target: within 0.5 %);
* solvers: the whole cycle of ``pick_place_iiwa`` from the toppra start with IPOPT (TaskOcp's
  NLP, MUMPS, compiled derivatives) and with FATROP (the same NLP in stage order,
  :mod:`planner.stage_nlp`, CasADi's AD), both on the uniform grid (``interval_ratio`` 1),
  then IPOPT on the default free mesh: wall time, iterations, time per iteration, where it
  goes (linear algebra: IPOPT's time outside function evaluations, FATROP's search-direction
  time; function evaluations) and the cycle time, side by side;
* floor: the whole-cycle NLP of both pick-and-place scenarios (control margin applied)
  started at its own optimum, the committed ``results/<scenario>/plan_ocp.npz`` on its own
  knots: no start can be closer, so its build time plus its IPOPT solve is what one start
  costs at best (against the 10 s target); then the same NLP warm-started with that solve's
  multipliers too (``warm_start_init_point``, ``mu_init`` 1e-9), which shows where the
  iterations go (finding the multipliers and re-centring, not the primal point);
* vs DOF: a two-segment task (1->2->1) of the iiwa (7), the iiwa on a linear axis (8) and a
  9-joint robot when the catalogue has one, at N = 10.

For each run: build time (symbolic construction + expansion), IPOPT wall time, iterations,
time per iteration, IPOPT's function-evaluation times (where the time goes) and the rows of
``g`` per constraint group. The growth
exponent is the slope of log(time per iteration) against log(N) (resp. log(n)). Saved as JSON
through ``bench/common.py`` (``bench/out/bench_planner.json``).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import OUT_DIR, baseline_checkout, save  # noqa: E402

from planner.api import with_control_margin  # noqa: E402
from planner.guesses import guesses, plan_on_grid  # noqa: E402
from planner.ocp import SAFE_PLAN_BARRIER, OcpOptions, TaskOcp  # noqa: E402
from planner.solve import finer_start  # noqa: E402
from safemotion.artifacts import Plan  # noqa: E402
from safemotion.metrics import evaluate  # noqa: E402
from safemotion.scenario import load_scenario, load_scenario_dict  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def run(sc, N: int, coarser=None) -> tuple[dict, object]:
    """One solve at N nodes per segment: from ``coarser`` (a solution at N / k nodes, exactly
    on the finer grid, ``finer_start``) when given, so that every N measures the same local
    optimum; else from the nominal start (toppra)."""
    opt = OcpOptions.from_scenario(sc, nodes_per_segment=N, max_iter=3000)
    ocp = TaskOcp(sc, opt)
    if coarser is not None:
        factor = N // coarser[0]
        q, qd, qdd, durations, h = finer_start(coarser[1], factor)
        h = h if ocp.free_mesh else None
        x0, start = ocp.pack(q, durations, qd=qd, qdd=qdd, h=h), f"N={coarser[0]} solution"
    else:
        g = guesses(sc, ocp.exposure, N, 1)[0]
        x0, start = ocp.pack(g.q, g.durations), g.name
    res = ocp.solve(x0)
    it = max(res.iterations, 1)
    rows: dict[str, int] = {}
    for label, a, b in ocp.blocks:
        rows[label] = rows.get(label, 0) + b - a
    return {
        "N": N,
        "n": sc.robot.n,
        "build_s": ocp.build_time_s,
        "solve_s": res.solve_time_s,
        "iterations": res.iterations,
        "per_iteration_s": res.solve_time_s / it,
        "status": res.status,
        "start": start,
        "T_s": res.total_time,
        "eval_s": res.t_wall_eval,
        "constraint_groups": [grp.name for grp in ocp.constraint_groups],
        "rows_by_group": rows,
    }, res


def solvers(sc) -> list[dict]:
    """IPOPT and FATROP on the same OCP (the uniform grid: FATROP's stage NLP has no free
    interval lengths) from the same (toppra) start, then IPOPT on the default free mesh
    (module docstring)."""
    out = []
    default_ratio = float(sc.spec.planner.interval_ratio)
    for solver, ratio in (("ipopt", 1.0), ("fatrop", 1.0), ("ipopt", default_ratio)):
        t0 = time.perf_counter()
        ocp = TaskOcp(sc, OcpOptions.from_scenario(sc, solver=solver, interval_ratio=ratio))
        g = guesses(sc, ocp.exposure, ocp.N, 1)[0]
        res = ocp.solve(ocp.pack(g.q, g.durations))
        evals = sum(v for k, v in res.t_wall_eval.items() if k.startswith("nlp_"))
        row = {
            "solver": solver,
            "interval_ratio": ratio,
            "wall_s": time.perf_counter() - t0,
            "build_s": ocp.build_time_s,
            "solve_s": res.solve_time_s,
            "iterations": res.iterations,
            "per_iteration_s": res.solve_time_s / max(res.iterations, 1),
            "function_evaluations_s": evals,
            "status": res.status,
            "success": res.success,
            "T_s": res.total_time,
            "violated_groups": res.worst_groups(1e-6),
        }
        if ocp.stage_nlp is not None:
            st = ocp.stage_nlp.solver.stats()["fatrop"]
            row["linear_algebra_s"] = st["compute_sd_time"]
            row["fatrop_stats"] = st
        else:
            row["linear_algebra_s"] = res.solve_time_s - evals
        out.append(row)
        print(
            f"{solver} (interval_ratio {ratio:g}): build {row['build_s']:.1f} s, "
            f"solve {row['solve_s']:.1f} s, "
            f"{row['iterations']} it, {row['per_iteration_s'] * 1e3:.0f} ms/it (linear algebra "
            f"{row['linear_algebra_s']:.1f} s, evaluations {evals:.1f} s), "
            f"T = {row['T_s']:.4f} s, {row['status']}",
            flush=True,
        )
    return out


WARM_START = (
    ("warm_start_init_point", "yes"),
    ("mu_init", 1e-9),
    ("warm_start_bound_push", 1e-9),
    ("warm_start_mult_bound_push", 1e-9),
)


def floor() -> list[dict]:
    """Each pick-and-place NLP started at its own optimum, then with its multipliers too
    (module docstring)."""
    out = []
    for name in ("pick_place_iiwa", "pick_place_panda"):
        sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
        sc = with_control_margin(sc, float(sc.spec.planner.control_margin))
        plan = Plan.load(ROOT / "results" / name / "plan_ocp.npz")
        row: dict = {"scenario": name, "committed_T_s": float(plan.meta["solver_stats"]["T_s"])}
        lam: dict = {}
        for label, extra in (("primal", ()), ("primal_dual", WARM_START)):
            ocp = TaskOcp(sc, OcpOptions.from_scenario(sc, ipopt_options=extra))
            q, qd, acc, durations, h = plan_on_grid(plan, ocp.N, on_knots=ocp.free_mesh)
            x0 = ocp.pack(q, durations, qd=qd, qdd=acc, h=h if ocp.free_mesh else None)
            ocp.monitor.begin(label)
            t0 = time.perf_counter()
            sol = ocp.solver(
                x0=lam.get("x", x0),
                lbx=ocp.lbx,
                ubx=ocp.ubx,
                lbg=ocp.lbg,
                ubg=ocp.ubg,
                **{k: v for k, v in lam.items() if k != "x"},
            )
            wall = time.perf_counter() - t0
            st = ocp.solver.stats()
            lam = {"x": sol["x"], "lam_x0": sol["lam_x"], "lam_g0": sol["lam_g"]}
            it = int(st["iter_count"])
            row[label] = {
                "build_s": ocp.build_time_s,
                "solve_s": wall,
                "iterations": it,
                "per_iteration_s": wall / max(it, 1),
                "status": str(st["return_status"]),
                "T_s": float(np.sum(ocp.unpack(np.asarray(sol["x"]).ravel())["T"])),
            }
            r = row[label]
            print(
                f"{name} from its optimum ({label}): build {r['build_s']:.1f} s, solve "
                f"{r['solve_s']:.1f} s, {it} it, {r['per_iteration_s'] * 1e3:.0f} ms/it, "
                f"T = {r['T_s']:.4f} s, {r['status']}",
                flush=True,
            )
        row["one_start_floor_s"] = row["primal"]["build_s"] + row["primal"]["solve_s"]
        out.append(row)
    return out


def exponent(xs: list[float], ys: list[float]) -> float | None:
    if len(xs) < 2:
        return None
    return float(np.polyfit(np.log(xs), np.log(ys), 1)[0])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--nodes", type=int, nargs="+", default=[10, 20, 40, 80])
    sections = ("whole", "split", "solvers", "floor", "N", "dof")
    ap.add_argument(
        "--sections",
        nargs="+",
        choices=sections,
        default=list(sections),
        help="run these sections only (the others keep their last saved results)",
    )
    ap.add_argument("--baseline", metavar="REV", help="whole: also run git REV, side by side")
    ap.add_argument("--runs", type=int, default=1, help="whole: runs per scenario and checkout")
    ap.add_argument("--scenarios", nargs="+", help=f"whole: default {WHOLE_CYCLE_SCENARIOS}")
    args = ap.parse_args()
    Ns = (8, 12) if args.quick else tuple(args.nodes)
    out = _previous()
    if "whole" in args.sections and not args.quick:
        names = tuple(args.scenarios or WHOLE_CYCLE_SCENARIOS)
        out["whole_cycle"] = whole_cycle(args.baseline, args.runs, names)
    if "split" in args.sections and not args.quick:
        out["iteration_split"] = iteration_split()
    sc = load_scenario(ROOT / "scenarios" / "pick_place_iiwa.yaml")
    if "solvers" in args.sections and not args.quick:
        out["solvers"] = solvers(sc)
    if "floor" in args.sections and not args.quick:
        out["floor"] = floor()
    if "N" in args.sections:
        out.update(vs_nodes(sc, Ns))
    if "dof" in args.sections:
        out.update(vs_dofs())
    print(f"saved {save('bench_planner', out)}")


def _previous() -> dict:
    """The last saved results (sections not run keep them)."""
    path = OUT_DIR / "bench_planner.json"
    return json.loads(path.read_text())["results"] if path.is_file() else {}


#: One whole-cycle plan as the CLI makes it, run in a checkout's own directory (``python -c``
#: imports that checkout's code); the plan is saved for this checkout's checker to judge.
WHOLE_CYCLE_SCRIPT = """
import json, sys, time
from planner.api import with_control_margin
from planner.solve import plan_ocp
from safemotion.scenario import load_scenario
sc = load_scenario(sys.argv[1])
t0 = time.perf_counter()
plan, st = plan_ocp(with_control_margin(sc, float(sc.spec.planner.control_margin)))
wall = time.perf_counter() - t0
plan.save(sys.argv[2])
print(json.dumps({"wall_s": wall, **st.to_json()}, default=str))
"""

WHOLE_CYCLE_SCENARIOS = ("pick_place_iiwa", "pick_place_panda", "rcm_ur5")


def _whole_cycle_once(checkout: Path, name: str) -> dict:
    """One whole-cycle plan of ``scenario`` in ``checkout``: wall and CPU time (the process
    and its forked starts), cycle time and this checkout's checker verdict."""
    scenario = ROOT / "scenarios" / f"{name}.yaml"
    with tempfile.TemporaryDirectory() as tmp:
        plan_path = Path(tmp) / "plan.npz"
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        out = subprocess.run(
            [sys.executable, "-c", WHOLE_CYCLE_SCRIPT, str(scenario), str(plan_path)],
            cwd=checkout,
            capture_output=True,
            text=True,
        )
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if out.returncode:
            return {"scenario": name, "error": out.stderr.strip().splitlines()[-1:]}
        rec = json.loads(out.stdout.strip().splitlines()[-1])
        plan = Plan.load(plan_path)
    cpu = sum(getattr(after, f) - getattr(before, f) for f in ("ru_utime", "ru_stime"))
    m = evaluate(load_scenario(scenario), plan)
    return {
        "scenario": name,
        "wall_s": rec["wall_s"],
        "cpu_s": cpu,
        "build_time_s": rec.get("build_time_s"),
        "T_s": rec["T_s"],
        "best_guess": rec.get("best_guess"),
        "starts": rec.get("starts"),
        "closure_rad": float(np.max(np.abs(plan.q[-1] - plan.q[0]))),
        "unsafe_samples": m.unsafe_samples,
        "limit_violations": m.limit_violations_total,
        "load_average": os.getloadavg()[0],
    }


def whole_cycle(baseline: str | None, runs: int, names: tuple[str, ...]) -> dict:
    """``plan_ocp`` as the CLI runs it, per scenario, in this checkout and (``baseline``) in
    a worktree of that git revision, alternating which goes first run by run so that both
    see the same machine; medians and the ratios this / baseline."""
    with contextlib.ExitStack() as stack:
        checkouts = [("this", ROOT)]
        commit = None
        if baseline:
            path, commit = stack.enter_context(baseline_checkout(baseline))
            checkouts.append(("baseline", path))
        records: dict[str, dict[str, list[dict]]] = {}
        for name in names:
            for r in range(runs):
                order = checkouts if r % 2 == 0 else checkouts[::-1]
                for label, path in order:
                    rec = _whole_cycle_once(path, name)
                    records.setdefault(name, {}).setdefault(label, []).append(rec)
                    print(f"{name} [{label}] {_whole_line(rec)}", flush=True)
    table = []
    for name, by in records.items():
        row: dict = {"scenario": name}
        for label, recs in by.items():
            ok = [x for x in recs if "error" not in x]
            row[label] = {
                "runs": recs,
                **{
                    f"median_{k}": float(np.median([x[k] for x in ok])) if ok else None
                    for k in ("wall_s", "cpu_s", "T_s")
                },
            }
        if "baseline" in row and row["this"]["median_cpu_s"] and row["baseline"]["median_cpu_s"]:
            row["ratio"] = {
                k: row["this"][f"median_{k}"] / row["baseline"][f"median_{k}"]
                for k in ("wall_s", "cpu_s", "T_s")
            }
        table.append(row)
    _print_whole(table)
    return {
        "baseline": None if not baseline else {"rev": baseline, "commit": commit},
        "target_wall_s": {"pick_place_iiwa": 10.0, "pick_place_panda": 10.0, "rcm_ur5": 20.0},
        "scenarios": table,
    }


def _whole_line(rec: dict) -> str:
    if "error" in rec:
        return f"failed: {rec['error']}"
    return (
        f"wall {rec['wall_s']:.1f} s, CPU {rec['cpu_s']:.1f} s, T = {rec['T_s']:.4f} s, "
        f"closure {rec['closure_rad']:.1e} rad, {rec['unsafe_samples']} unsafe, "
        f"{rec['limit_violations']} over limits (load {rec['load_average']:.1f})"
    )


def _print_whole(table: list[dict]) -> None:
    print(f"{'scenario':<18} {'':<9} {'wall [s]':>9} {'CPU [s]':>9} {'T [s]':>9}")
    for row in table:
        for label in ("this", "baseline"):
            if label in row:
                r = row[label]
                cells = [r[f"median_{k}"] for k in ("wall_s", "cpu_s", "T_s")]
                print(
                    f"{row['scenario']:<18} {label:<9} "
                    + " ".join(f"{c:9.4g}" if c is not None else f"{'-':>9}" for c in cells)
                )
        if "ratio" in row:
            print(
                f"{'':<18} {'ratio':<9} "
                + " ".join(f"{row['ratio'][k]:9.3f}" for k in ("wall_s", "cpu_s", "T_s"))
            )


def iteration_split(names: tuple[str, ...] = ("pick_place_iiwa", "pick_place_panda")) -> list:
    """Where one IPOPT iteration's CPU time goes, the whole cycle from the toppra start (for
    the safe plan's barrier target, as the planner solves it):
    IPOPT's timing statistics (``print_timing_statistics``, CPU columns) per iteration,
    the KKT factorisations (MUMPS factorises inside the augmented-system solve: its time less
    the back-solves), the back-solves, the function evaluations, and the share of iterations
    that needed a Hessian regularisation (``lg(rg)`` set: inertia correction, at least one
    factorisation more)."""
    out = []
    for name in names:
        sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
        sc = with_control_margin(sc, float(sc.spec.planner.control_margin))
        with tempfile.TemporaryDirectory() as tmp:
            log = Path(tmp) / "ipopt.out"
            extra = (
                ("output_file", str(log)),
                ("file_print_level", 5),
                ("print_timing_statistics", "yes"),
            )
            opt = OcpOptions.from_scenario(
                sc, ipopt_options=extra, barrier_target=SAFE_PLAN_BARRIER
            )
            ocp = TaskOcp(sc, opt)
            g = guesses(sc, ocp.exposure, ocp.N, 1)[0]
            c0 = time.process_time()
            res = ocp.solve(ocp.pack(g.q, g.durations), g.name)
            cpu = time.process_time() - c0
            text = log.read_text()
        n = max(res.iterations, 1)
        t = _timing(text)
        rows = [ln.split() for ln in text.splitlines() if re.match(r"^\s*\d+r?\s+[-+]?\d", ln)]
        regularised = sum(1 for r in rows if len(r) > 6 and r[6] != "-")
        per_it = {
            "total_cpu_ms": 1e3 * cpu / n,
            "factorisations_ms": 1e3
            * (t["StdAugSystemSolverMultiSolve"] - t["LinearSystemBackSolve"])
            / n,
            "back_solves_ms": 1e3 * t["LinearSystemBackSolve"] / n,
            "evaluations_ms": 1e3 * t["Function Evaluations"] / n,
            "hessian_ms": 1e3 * t["Lagrangian Hessian"] / n,
        }
        per_it["rest_ms"] = per_it["total_cpu_ms"] - sum(
            per_it[k] for k in ("factorisations_ms", "back_solves_ms", "evaluations_ms")
        )
        rec = {
            "scenario": name,
            "iterations": res.iterations,
            "status": res.status,
            "T_s": res.total_time,
            "regularised_share": regularised / max(len(rows), 1),
            "per_iteration": per_it,
            "nx": int(ocp.lbx.size),
            "ng": int(ocp.lbg.size),
        }
        out.append(rec)
        print(
            f"{name}: {res.iterations} it, {per_it['total_cpu_ms']:.0f} ms CPU/it = "
            f"factorisations {per_it['factorisations_ms']:.0f} + back-solves "
            f"{per_it['back_solves_ms']:.0f} + evaluations {per_it['evaluations_ms']:.0f} "
            f"(Hessian {per_it['hessian_ms']:.0f}) + rest {per_it['rest_ms']:.0f}; "
            f"{100 * rec['regularised_share']:.0f} % of iterations regularised",
            flush=True,
        )
    return out


def _timing(text: str) -> dict[str, float]:
    """IPOPT's timing statistics: name -> CPU seconds."""
    found = re.findall(r"^\s*([A-Za-z][A-Za-z0-9 ]*?)\.+:\s*([\d.]+) \(sys", text, re.M)
    return {k.strip(): float(v) for k, v in found}


def vs_nodes(sc, Ns: tuple[int, ...]) -> dict:
    """T and solve time against N, each finer N from the last solution (module docstring)."""
    vs_n = []
    default_N = int(sc.spec.planner.nodes_per_segment)
    # the default N first (nominal start), then each finer N from the last solution it divides
    order = sorted(Ns, key=lambda k: (k != default_N, k < default_N, k))
    last = None
    for nodes in order:
        finer = last is not None and nodes > last[0] and nodes % last[0] == 0
        r, res = run(sc, nodes, last if finer else None)
        if nodes >= default_N and res.success:
            last = (nodes, res)
        vs_n.append(r)
        print(
            f"N={nodes:3d}: build {r['build_s']:.1f} s, solve {r['solve_s']:.1f} s, "
            f"{r['iterations']} it, {r['per_iteration_s'] * 1e3:.0f} ms/it, "
            f"T = {r['T_s']:.4f} s (from {r['start']})",
            flush=True,
        )
    vs_n.sort(key=lambda r: r["N"])
    finest = max(vs_n, key=lambda r: r["N"])
    at_default = next((r for r in vs_n if r["N"] == default_N), None)
    error = at_default["T_s"] / finest["T_s"] - 1.0 if at_default else None
    if error is not None:
        print(f"discretisation: T(N={default_N}) / T(N={finest['N']}) - 1 = {100 * error:+.3f} %")
    slope = exponent([r["N"] for r in vs_n], [r["per_iteration_s"] for r in vs_n])
    print(f"growth exponent (time/iteration vs N): {slope}")
    return {
        "vs_N": vs_n,
        "discretisation": {
            "default_N": default_N,
            "finest_N": finest["N"],
            "relative_error": error,
            "target": 0.005,
        },
        "growth_exponent_N": slope,
    }


def vs_dofs() -> dict:
    """Time per iteration against the number of joints (module docstring)."""
    vs_dof = []
    data = yaml.safe_load((ROOT / "scenarios" / "pick_place_iiwa.yaml").read_text())
    data["task"]["sequence"] = [1, 2, 1]
    for robot in ("iiwa14", "iiwa14_linear_axis", "panda_rcm"):
        d = copy.deepcopy(data)
        d["robot"] = {"name": robot}
        if robot == "panda_rcm":  # 9 joints; its tool frame is "ee"
            d["pois"][0]["frame"] = "ee"
            d["task"]["frame"] = "ee"
            for wp in d["task"]["waypoints"].values():
                wp["position"] = [0.45, wp["position"][1] * 0.4, wp["position"][2] + 0.1]
        try:
            s2 = load_scenario_dict(d, robot)
        except Exception as exc:  # noqa: BLE001 - a robot the catalogue lacks is skipped
            print(f"{robot}: skipped ({str(exc).splitlines()[0][:100]})")
            continue
        try:
            r, _ = run(s2, 10)
        except Exception as exc:  # noqa: BLE001 - report and continue
            print(f"{robot}: failed ({exc})")
            continue
        vs_dof.append(r)
        print(
            f"n={r['n']}: solve {r['solve_s']:.1f} s, {r['per_iteration_s'] * 1e3:.0f} ms/it",
            flush=True,
        )
    slope = exponent([r["n"] for r in vs_dof], [r["per_iteration_s"] for r in vs_dof])
    print(f"growth exponent (time/iteration vs n): {slope}")
    return {"vs_dof": vs_dof, "growth_exponent_dof": slope}


if __name__ == "__main__":
    main()
