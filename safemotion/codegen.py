"""CasADi functions compiled to C by the machine's compiler, cached by the hash of their source.

Used where CasADi's virtual machine is the bottleneck (the OCP's per-point derivatives, the QP
controller's step). A library is built once per source and flags, in the code cache
(``$SAFEMOTION_CODE_CACHE``, else ``$XDG_CACHE_HOME/safemotion/jit``, else
``~/.cache/safemotion/jit``; a temporary directory when that is read-only), and loaded with
``casadi.external``. Several libraries asked for at once (:func:`compile_libraries`) are
compiled in parallel, one compiler per core. Every compilation says so on stderr (name, size
of its C, flags) when it starts and when it ends: on a robot the cache has not seen, this is
the part of the first plan that a cached run does not have. ``-O1`` is the default: it runs
the OCP's derivatives about as fast as ``-O2`` at a fraction of the compile time, and several
times faster than ``-O0`` (``bench/bench_codegen.py`` measures both).
"""

from __future__ import annotations

import hashlib
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca

from safemotion.exceptions import SafemotionError

__all__ = ["cache_dir", "compile_function", "compile_functions", "compile_libraries"]

FLAGS: tuple[str, ...] = ("-O1",)
"""Default compiler flags."""


def cache_dir() -> str:
    """The code cache folder (module docstring), created when missing."""
    explicit = os.environ.get("SAFEMOTION_CODE_CACHE")
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    d = explicit or os.path.join(root, "safemotion", "jit")
    try:
        os.makedirs(d, exist_ok=True)
        return d
    except OSError:  # read-only home: a temporary directory
        d = os.path.join(tempfile.gettempdir(), "safemotion_jit")
        os.makedirs(d, exist_ok=True)
        return d


@dataclass
class _Job:
    name: str
    src: str
    lib: str
    kb: float
    proc: subprocess.Popen[str] | None = None
    t0: float = 0.0


def _compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise SafemotionError("no C compiler found (set CC): CasADi functions are compiled to C")
    return cc


def _say(text: str) -> None:
    print(f"  [cc] {text}", file=sys.stderr, flush=True)


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(jobs: list[_Job], flags: tuple[str, ...], workers: int) -> None:
    """Compile ``jobs`` with at most ``workers`` compilers at a time; each library is
    written to a temporary name and renamed (concurrent builders never load half of one)."""
    cc = _compiler()
    todo, running = list(jobs), []
    cpu0, t_all = _children_cpu(), time.perf_counter()
    try:
        while todo or running:
            while todo and len(running) < workers:
                job = todo.pop(0)
                _say(f"compiling {job.name} ({job.kb:.0f} kB of C, {' '.join(flags)})")
                part = job.lib + f".{os.getpid()}.tmp"
                job.t0 = time.perf_counter()
                job.proc = subprocess.Popen(
                    [cc, *flags, "-shared", "-fPIC", job.src, "-o", part, "-lm"],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT,
                    text=True,
                )
                running.append(job)
            done = next((j for j in running if j.proc and j.proc.poll() is not None), None)
            if done is None:
                time.sleep(0.05)
                continue
            running.remove(done)
            assert done.proc is not None
            out = done.proc.communicate()[0]
            part = done.lib + f".{os.getpid()}.tmp"
            if done.proc.returncode != 0:
                raise SafemotionError(f"compiling {done.name} failed: {out[-2000:]}")
            os.replace(part, done.lib)
            _say(f"{done.name}: compiled in {time.perf_counter() - done.t0:.1f} s")
    finally:
        for job in running:  # an error or Ctrl-C: no compiler outlives the call
            if job.proc is not None and job.proc.poll() is None:
                job.proc.kill()
                job.proc.wait()
    if len(jobs) > 1:
        _say(
            f"{len(jobs)} libraries in {time.perf_counter() - t_all:.1f} s "
            f"({_children_cpu() - cpu0:.1f} s CPU, {workers} at a time)"
        )


def compile_libraries(
    groups: Sequence[Sequence[ca.Function]],
    flags: tuple[str, ...] = FLAGS,
    workers: int | None = None,
) -> list[str]:
    """Paths of shared libraries, one per group of functions, each with the C of its group
    compiled by the system's compiler (``$CC``, else ``cc``), cached by the hash of the
    source and the flags; the missing ones are compiled in parallel (``workers`` compilers,
    default one per core).

    Raises:
        SafemotionError: No C compiler, or a compilation failed.
    """
    paths: list[str] = []
    jobs: list[_Job] = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, functions in enumerate(groups):
            name = "_".join(f.name() for f in functions)
            folder = os.path.join(tmp, str(k))
            os.makedirs(folder)
            src = os.path.join(folder, name + ".c")
            cg = ca.CodeGenerator(name + ".c", {"with_header": False})
            for f in functions:
                cg.add(f)
            cg.generate(folder + os.sep)
            with open(src, "rb") as fh:
                code = fh.read()
            digest = hashlib.sha256(code + " ".join(flags).encode()).hexdigest()[:20]
            lib = os.path.join(cache_dir(), f"{name}_{digest}.so")
            paths.append(lib)
            if not os.path.exists(lib) and all(j.lib != lib for j in jobs):
                jobs.append(_Job(name, src, lib, len(code) / 1e3))
        if jobs:
            n = workers or os.cpu_count() or 1
            _run(jobs, flags, max(1, min(n, len(jobs))))
    return paths


def compile_library(functions: list[ca.Function], flags: tuple[str, ...] = FLAGS) -> str:
    """Path of one shared library with the C of ``functions`` (:func:`compile_libraries`)."""
    return compile_libraries([functions], flags)[0]


def compile_functions(
    functions: Sequence[ca.Function], flags: tuple[str, ...] = FLAGS
) -> list[ca.Function]:
    """Every function compiled in a library of its own, in parallel, and loaded as a CasADi
    external function (:func:`compile_libraries`)."""
    libs = compile_libraries([[f] for f in functions], flags)
    return [ca.external(f.name(), lib) for f, lib in zip(functions, libs, strict=True)]


def compile_function(f: ca.Function, flags: tuple[str, ...] = FLAGS) -> ca.Function:
    """``f`` compiled (:func:`compile_libraries`) and loaded as a CasADi external function."""
    return compile_functions([f], flags)[0]
