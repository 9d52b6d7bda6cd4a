"""CasADi functions compiled to C by the machine's compiler, cached by the hash of their source.

Used where CasADi's virtual machine is the bottleneck (the OCP's per-point derivatives, the QP
controller's step). A library is built once per source and flags, in the code cache
(``$SAFEMOTION_CODE_CACHE``, else ``$XDG_CACHE_HOME/safemotion/jit``, else
``~/.cache/safemotion/jit``; a temporary directory when that is read-only), and loaded with
``casadi.external``. Several libraries asked for at once (:func:`compile_libraries`) are
compiled in parallel, one compiler per core. Every compilation says so on stderr (name, size
of its C, flags) when it starts and when it ends: on a robot the cache has not seen, this is
the part of the first plan that a cached run does not have. ``-O1`` is the default: it runs
the OCP's derivatives about as fast as ``-O2`` at a fraction of the compile time, and up to
twice as fast as ``-O0`` (``bench/bench_codegen.py`` measures both); the OCP without safety
rows compiles at ``-O0`` (``planner.compiled.RELAXATION_FLAGS`` says why).
"""

from __future__ import annotations

import contextlib
import fcntl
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
from typing import Any

import casadi as ca

from safemotion.exceptions import SafemotionError

__all__ = [
    "cache_dir",
    "compile_function",
    "compile_functions",
    "compile_libraries",
    "set_progress",
    "set_workers",
]

FLAGS: tuple[str, ...] = ("-O1",)
"""Default compiler flags."""

PROGRESS_EVERY_S: float = 5.0
"""Seconds between two "still compiling" lines while compilers run: half of the longest
silence a long run may have (10 s), so that the line before and the work around a
compilation still leave the terminal silent for less."""

_PROGRESS = [True]
_WORKERS: list[int | None] = [None]


def set_progress(enabled: bool) -> None:
    """Say on stderr what is compiled (the default) or not (a command's ``--json``)."""
    _PROGRESS[0] = bool(enabled)


def set_workers(workers: int | None) -> None:
    """Compilers run at a time by default (None: one per core)."""
    _WORKERS[0] = workers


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
    proc: subprocess.Popen[bytes] | None = None
    log: Any = None
    lock: int | None = None
    t0: float = 0.0


def _compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise SafemotionError("no C compiler found (set CC): CasADi functions are compiled to C")
    return cc


def _say(text: str) -> None:
    if _PROGRESS[0]:
        print(f"  [cc] {text}", file=sys.stderr, flush=True)


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _try_lock(job: _Job) -> bool:
    """Take the library's lock (``<lib>.lock`` in the cache), unless another process holds it
    (it is compiling the same source: forked starts or detour blocks on a robot the cache has
    not seen); then the caller waits for that library instead of compiling it twice."""
    fd = os.open(job.lib + ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return False
    job.lock = fd
    return True


def _unlock(job: _Job) -> None:
    """Release the library's lock; once the library is in place its lock file goes too (a
    process still waiting on it finds the library when it gets the lock, and a later one
    finds it without one)."""
    if job.lock is None:
        return
    if os.path.exists(job.lib):
        with contextlib.suppress(FileNotFoundError):
            os.unlink(job.lib + ".lock")
    os.close(job.lock)  # releases the flock
    job.lock = None


def _part(job: _Job) -> str:
    """The temporary name a library is compiled to before it is renamed into place."""
    return job.lib + f".{os.getpid()}.tmp"


def _discard(job: _Job) -> None:
    if job.log is not None and not job.log.closed:
        job.log.close()
    if os.path.exists(_part(job)):
        os.unlink(_part(job))


def _start(job: _Job, cc: str, flags: tuple[str, ...]) -> None:
    _say(f"compiling {job.name} ({job.kb:.0f} kB of C, {' '.join(flags)})")
    job.t0 = time.perf_counter()
    job.log = tempfile.TemporaryFile()  # noqa: SIM115 - closed by _finish or _run
    job.proc = subprocess.Popen(
        [cc, *flags, "-shared", "-fPIC", job.src, "-o", _part(job), "-lm"],
        stdout=job.log,
        stderr=subprocess.STDOUT,
    )


def _finish(job: _Job) -> None:
    assert job.proc is not None and job.log is not None
    job.log.seek(0)
    out = job.log.read().decode(errors="replace")
    if job.proc.returncode != 0:
        _discard(job)
        raise SafemotionError(f"compiling {job.name} failed: {out[-2000:]}")
    job.log.close()
    os.replace(_part(job), job.lib)  # atomic: never half a library
    _say(f"{job.name}: compiled in {time.perf_counter() - job.t0:.1f} s")


def _run(jobs: list[_Job], flags: tuple[str, ...], workers: int) -> None:
    """Compile ``jobs`` with at most ``workers`` compilers at a time. A library another
    process is compiling (its lock is held) is waited for, not compiled again."""
    cc = _compiler()
    todo, running = list(jobs), list[_Job]()
    cpu0, t_all = _children_cpu(), time.perf_counter()
    said: set[str] = set()
    last = time.perf_counter()
    try:
        while todo or running:
            for job in list(todo):
                if len(running) >= workers:
                    break
                if not _try_lock(job):
                    if job.lib not in said:
                        said.add(job.lib)
                        _say(f"waiting for {job.name}: another process is compiling it")
                    continue
                todo.remove(job)
                if os.path.exists(job.lib):  # the other process finished it
                    _unlock(job)
                    continue
                _start(job, cc, flags)
                running.append(job)
            done = next((j for j in running if j.proc and j.proc.poll() is not None), None)
            if done is None:
                if time.perf_counter() - last >= PROGRESS_EVERY_S:
                    last = time.perf_counter()
                    busy = [f"{j.name} ({last - j.t0:.0f} s)" for j in running]
                    waiting = [j.name for j in todo if j.lib in said]
                    _say(
                        "still compiling "
                        + (", ".join(busy) or "nothing here")
                        + (f"; waiting for {', '.join(waiting)}" if waiting else "")
                    )
                time.sleep(0.05)
                continue
            running.remove(done)
            try:
                _finish(done)
            finally:
                _unlock(done)
    finally:
        for job in running:  # an error or Ctrl-C: no compiler outlives the call
            if job.proc is not None and job.proc.poll() is None:
                job.proc.kill()
                job.proc.wait()
            _discard(job)
            _unlock(job)
    if len(jobs) > 1:
        _say(
            f"{len(jobs)} libraries in {time.perf_counter() - t_all:.1f} s "
            f"({_children_cpu() - cpu0:.1f} s CPU, up to {workers} at a time)"
        )


def _digest(functions: Sequence[ca.Function], flags: tuple[str, ...], extra_c: str) -> str:
    """The cache key of a library: the functions' serialised form (deterministic, and about a
    third of the time of generating their C: ``pick_place_iiwa``'s point derivatives 0.35 s
    against 0.9 s, so a cached plan's build skips the C), CasADi's version (its code
    generator), the appended C and the flags."""
    h = hashlib.sha256(f"casadi {ca.__version__}\n{' '.join(flags)}\n{extra_c}".encode())  # type: ignore[attr-defined]  # casadi has no stubs for it
    for f in functions:
        h.update(f.serialize().encode())
    return h.hexdigest()[:20]


def compile_libraries(
    groups: Sequence[Sequence[ca.Function]],
    flags: tuple[str, ...] = FLAGS,
    workers: int | None = None,
    extra_c: Sequence[str] | None = None,
) -> list[str]:
    """Paths of shared libraries, one per group of functions, each with the C of its group
    compiled by the system's compiler (``$CC``, else ``cc``), cached by :func:`_digest`; the
    missing ones are compiled in parallel (``workers`` compilers, default one per core).
    ``extra_c[k]`` is C appended to group k's (it may use CasADi's ``casadi_real``,
    ``casadi_int`` and ``CASADI_SYMBOL_EXPORT``).

    Raises:
        SafemotionError: No C compiler, or a compilation failed.
    """
    paths: list[str] = []
    jobs: list[_Job] = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, functions in enumerate(groups):
            name = "_".join(f.name() for f in functions)
            extra = extra_c[k] if extra_c and extra_c[k] else ""
            lib = os.path.join(cache_dir(), f"{name}_{_digest(functions, flags, extra)}.so")
            paths.append(lib)
            if os.path.exists(lib) or any(j.lib == lib for j in jobs):
                continue
            folder = os.path.join(tmp, str(k))
            os.makedirs(folder)
            src = os.path.join(folder, name + ".c")
            cg = ca.CodeGenerator(name + ".c", {"with_header": False})
            for f in functions:
                cg.add(f)
            cg.generate(folder + os.sep)
            if extra:
                with open(src, "a") as fh:
                    fh.write("\n" + extra)
            jobs.append(_Job(name, src, lib, os.path.getsize(src) / 1e3))
        if jobs:
            n = workers or _WORKERS[0] or os.cpu_count() or 1
            _run(jobs, flags, max(1, min(n, len(jobs))))
    return paths


def compile_library(
    functions: list[ca.Function], flags: tuple[str, ...] = FLAGS, extra_c: str = ""
) -> str:
    """Path of one shared library with the C of ``functions`` and ``extra_c`` appended
    (:func:`compile_libraries`)."""
    return compile_libraries([functions], flags, extra_c=[extra_c])[0]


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
