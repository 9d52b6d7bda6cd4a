"""Where a new robot's compile time goes: the OCP's compiled point functions, per function.

    .venv/bin/python bench/bench_codegen.py [--scenario NAME] [--levels -O0,-O1] [--quick]

For the scenario's whole-cycle OCP with and without safety (``planner.control_margin``
applied, as ``compare`` builds them; every segment problem and the cycle at 2N share these
sources, so a ``compare`` on a robot the cache has not seen compiles exactly these
libraries), each point function of :mod:`planner.compiled` (``hess0``/``jac0``: the nodes,
``hess1``/``jac1``: the check points between them):

* its size: CasADi instructions, work variables, kB of C;
* per optimisation level (``--levels``, default ``-O0,-O1``; ``-O2`` and ``-O3`` take minutes
  on the Hessians): the compiler's CPU time, and the CPU time of one call mapped over all its
  points (one call per IPOPT iteration for a Hessian, about one for a Jacobian);
* the same call through CasADi's virtual machine (no compilation);
* the break-even: the calls after which compiling at each level has paid back its compile
  time against the virtual machine, and against the next-lower level.

Every compiled result is compared with the virtual machine's (largest relative difference).
CPU times (``resource.getrusage``), so that other work sharing the machine changes them less
than wall times. Saved as JSON through ``bench/common.py`` (``bench/out/bench_codegen.json``).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import save  # noqa: E402

import planner.compiled as pc  # noqa: E402
from planner.api import with_control_margin  # noqa: E402
from planner.ocp import OcpOptions, TaskOcp  # noqa: E402
from safemotion.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def point_functions(scenario: Any, safety: bool) -> list[tuple[ca.Function, int]]:
    """The OCP's point functions (SX) and their number of points, captured while the OCP is
    built (nothing is compiled)."""
    found: list[tuple[ca.Function, int]] = []
    points: dict[str, int] = {}
    local_h, local_j = pc._local_hessian, pc._local_jacobian

    def hess(kind: Any, name: str) -> Any:
        points[name] = kind.z_index.shape[1]
        return local_h(kind, name)

    def jac(kind: Any, name: str) -> Any:
        points[name] = kind.z_index.shape[1]
        return local_j(kind, name)

    def keep(functions: Sequence[ca.Function], flags: tuple[str, ...] = ()) -> list[ca.Function]:
        found.extend((f, points[f.name()]) for f in functions)
        return list(functions)  # the SX functions themselves: the OCP is built, not solved

    saved = pc._local_hessian, pc._local_jacobian, pc.compile_functions
    pc._local_hessian, pc._local_jacobian, pc.compile_functions = hess, jac, keep
    try:
        TaskOcp(scenario, OcpOptions.from_scenario(scenario, safety=safety))
    finally:
        pc._local_hessian, pc._local_jacobian, pc.compile_functions = saved
    return found


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _call_cpu_ms(f: ca.Function, args: list[np.ndarray], repeats: int) -> float:
    """CPU time of one call [ms], after one warm-up call."""
    f(*args)
    t0 = time.process_time()
    for _ in range(repeats):
        f(*args)
    return (time.process_time() - t0) / repeats * 1e3


def measure(f: ca.Function, P: int, levels: list[str], repeats: int) -> dict[str, Any]:
    rng = np.random.default_rng(0)
    args = [rng.uniform(-1.0, 1.0, (f.size1_in(i), P)) for i in range(f.n_in())]
    mapped = f.map(P, "serial")
    ref = [np.asarray(r) for r in ca.Function.call(mapped, args)]
    out: dict[str, Any] = {
        "function": f.name(),
        "points": P,
        "instructions": int(f.n_instructions()),
        "work_variables": int(f.sz_w()),
        "vm_call_ms": _call_cpu_ms(mapped, args, max(2, repeats // 10)),
        "levels": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f.name() + ".c", {"with_header": False})
        cg.add(f)
        cg.generate(tmp + os.sep)
        src = os.path.join(tmp, f.name() + ".c")
        out["kB_of_C"] = os.path.getsize(src) / 1e3
        cc = os.environ.get("CC") or "cc"
        for level in levels:
            lib = os.path.join(tmp, f"{f.name()}{level}.so")
            cpu0, t0 = _children_cpu(), time.perf_counter()
            subprocess.run([cc, level, "-shared", "-fPIC", src, "-o", lib, "-lm"], check=True)
            compile_cpu, compile_wall = _children_cpu() - cpu0, time.perf_counter() - t0
            ext = ca.external(f.name(), lib).map(P, "serial")
            got = [np.asarray(r) for r in ca.Function.call(ext, args)]
            diff = max(
                float(
                    np.max(np.abs(g - r), initial=0.0) / max(np.max(np.abs(r), initial=0), 1e-300)
                )
                for g, r in zip(got, ref, strict=True)
            )
            out["levels"][level] = {
                "compile_cpu_s": compile_cpu,
                "compile_wall_s": compile_wall,
                "call_ms": _call_cpu_ms(ext, args, repeats),
                "max_rel_diff_vs_vm": diff,
            }
    prev_cpu, prev_call = 0.0, out["vm_call_ms"]
    for level in levels:
        lv = out["levels"][level]
        gain_vm = out["vm_call_ms"] - lv["call_ms"]
        gain = prev_call - lv["call_ms"]
        lv["pays_back_vm_after_calls"] = (
            lv["compile_cpu_s"] * 1e3 / gain_vm if gain_vm > 0 else None
        )
        extra = lv["compile_cpu_s"] - prev_cpu
        lv["pays_back_lower_level_after_calls"] = extra * 1e3 / gain if gain > 0 else None
        prev_cpu, prev_call = lv["compile_cpu_s"], lv["call_ms"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="pick_place_iiwa")
    ap.add_argument("--levels", default="-O0,-O1", help="comma-separated, e.g. -O0,-O1,-O2")
    ap.add_argument("--quick", action="store_true", help="fewer timed calls")
    args = ap.parse_args()
    levels = args.levels.split(",")
    sc = load_scenario(ROOT / "scenarios" / f"{args.scenario}.yaml")
    sc = with_control_margin(sc, float(sc.spec.planner.control_margin))
    repeats = 5 if args.quick else 30
    results: dict[str, Any] = {"scenario": args.scenario, "levels": levels, "problems": {}}
    for safety in (True, False):
        label = "safe" if safety else "no safety"
        rows = [measure(f, P, levels, repeats) for f, P in point_functions(sc, safety)]
        results["problems"][label] = rows
        print(f"== {args.scenario}, {label}")
        print(
            f"{'function':<12} {'points':>6} {'instr':>7} {'kB C':>6} {'VM ms':>7}  "
            + "  ".join(f"{lv + ' cc s':>9} {lv + ' ms':>7} {'pays':>6}" for lv in levels)
        )
        for r in rows:
            cells = []
            for lv in levels:
                d = r["levels"][lv]
                pays = d["pays_back_lower_level_after_calls"]
                cells.append(
                    f"{d['compile_cpu_s']:9.1f} {d['call_ms']:7.2f} "
                    + (f"{pays:6.0f}" if pays is not None else f"{'-':>6}")
                )
            print(
                f"{r['function']:<12} {r['points']:6d} {r['instructions']:7d} "
                f"{r['kB_of_C']:6.0f} {r['vm_call_ms']:7.1f}  " + "  ".join(cells)
            )
        for lv in levels:
            total = sum(r["levels"][lv]["compile_cpu_s"] for r in rows)
            longest = max(r["levels"][lv]["compile_cpu_s"] for r in rows)
            print(f"   {lv}: {total:.1f} s compile CPU in all, the longest {longest:.1f} s")
    print(
        "pays: calls after which the level's extra compile time is paid back by its faster "
        "calls, against the level before it (the first: against the virtual machine)"
    )
    path = save("bench_codegen", results)
    print(f"saved {path}")


if __name__ == "__main__":
    main()
