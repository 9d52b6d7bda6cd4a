"""Kernel benchmarks: reflected mass + gradient, CasADi twin evaluation, self-motion trace.

    .venv/bin/python bench/bench_kernel.py        (or: make bench)

Prints one line per benchmark and writes bench/out/kernel.json.
"""

from __future__ import annotations

import time

import numpy as np
from common import report, save, time_calls

from safemotion.ik import pose, solve_ik
from safemotion.reflected_mass import ReflectedMass
from safemotion.robots import load_robot
from safemotion.selfmotion import trace_self_motion


def main() -> None:
    results: dict[str, object] = {}
    iiwa = load_robot("iiwa14")
    rng = np.random.default_rng(0)
    qs = [iiwa.random_configuration(rng) for _ in range(64)]
    u = np.array([0.0, 0.0, -1.0])
    rm = ReflectedMass(iiwa)
    fid = iiwa.frame_id("tcp")
    k = iter(range(10**9))

    def grad_unchecked() -> None:
        rm.mass_and_gradient_unchecked(qs[next(k) % 64], fid, u)

    def grad_checked() -> None:
        rm.mass_and_gradient(qs[next(k) % 64], "tcp", u)

    def mass_only() -> None:
        rm.mass(qs[next(k) % 64], "tcp", u)

    for name, fn, target in (
        ("m_u + grad m_u (7 DOF, control-loop entry)", grad_unchecked, 20),
        ("m_u + grad m_u (7 DOF, validated entry)", grad_checked, None),
        ("m_u only (7 DOF)", mass_only, None),
    ):
        stats = time_calls(fn, 20000)
        report(name, stats, target)
        results[name] = {**stats, "target_median_us": target}

    twin = iiwa.casadi
    M_fun, J_fun, h_fun = twin.mass_matrix_fun(), twin.jacobian_fun("tcp"), twin.bias_fun()
    v = rng.normal(size=7)
    for name, fn in (
        ("casadi twin M(q) (7 DOF)", lambda: M_fun(qs[next(k) % 64])),
        ("casadi twin J_tcp(q) (7 DOF)", lambda: J_fun(qs[next(k) % 64])),
        ("casadi twin bias(q, v) (7 DOF)", lambda: h_fun(qs[next(k) % 64], v)),
    ):
        stats = time_calls(fn, 5000)
        report(name, stats)
        results[name] = stats
    for name, fn in (
        ("pinocchio M(q) (7 DOF)", lambda: iiwa.mass_matrix(qs[next(k) % 64])),
        ("pinocchio J_tcp(q) (7 DOF)", lambda: iiwa.frame_jacobian(qs[next(k) % 64], "tcp")),
    ):
        stats = time_calls(fn, 20000)
        report(name, stats)
        results[name] = stats

    q0 = solve_ik(
        iiwa,
        pose((0.55, -0.25, 0.15), np.diag([1.0, -1, -1])),
        np.array([-0.43, 0.7, 0, -1.5, 0, 0.9, 0]),
        posture_gain=0.05,
    )
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        sm = trace_self_motion(iiwa, q0, u)
        times.append(time.perf_counter() - t0)
    stats = {
        "median_us": float(np.median(times) * 1e6),
        "p95_us": float(np.max(times) * 1e6),
        "p99_us": float(np.max(times) * 1e6),
        "repeats": 5,
        "samples": len(sm.q),
        "step_rad": 0.01,
    }
    report("full self-motion trace (iiwa14, step 0.01)", stats)
    results["full self-motion trace"] = stats
    print(f"saved {save('kernel', results)}")


if __name__ == "__main__":
    main()
