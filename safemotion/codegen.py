"""CasADi functions compiled to C by the machine's compiler, cached by the hash of their source.

Used where CasADi's virtual machine is the bottleneck (the OCP's per-point derivatives). The
library is built once per source (``~/.cache/safemotion/jit``, or a temporary directory when
the home is read-only) and loaded with ``casadi.external``; ``-O1`` compiled the OCP's
per-point Hessian (75k instructions) in 7 s and ran it as fast as ``-O2`` (98 s to compile).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile

import casadi as ca

from safemotion.exceptions import SafemotionError

__all__ = ["compile_function", "compile_library"]


def _cache_dir() -> str:
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    d = os.path.join(root, "safemotion", "jit")
    try:
        os.makedirs(d, exist_ok=True)
        return d
    except OSError:  # read-only home: a temporary directory
        d = os.path.join(tempfile.gettempdir(), "safemotion_jit")
        os.makedirs(d, exist_ok=True)
        return d


def compile_library(
    functions: list[ca.Function], flags: tuple[str, ...] = ("-O1",), extra_c: str = ""
) -> str:
    """Path of a shared library with the C of ``functions`` compiled by the system's compiler
    (``$CC``, else ``cc``), cached by the hash of the source and the flags. ``extra_c`` is C
    appended to CasADi's (it may use CasADi's ``casadi_real``, ``casadi_int`` and
    ``CASADI_SYMBOL_EXPORT``).

    Raises:
        SafemotionError: No C compiler, or the compilation failed.
    """
    name = "_".join(f.name() for f in functions)
    with tempfile.TemporaryDirectory() as tmp:
        src = os.path.join(tmp, name + ".c")
        cg = ca.CodeGenerator(name + ".c", {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + os.sep)
        if extra_c:
            with open(src, "a") as fh:
                fh.write("\n" + extra_c)
        with open(src, "rb") as fh:
            digest = hashlib.sha256(fh.read() + " ".join(flags).encode()).hexdigest()[:20]
        lib = os.path.join(_cache_dir(), f"{name}_{digest}.so")
        if not os.path.exists(lib):
            cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
            if cc is None:
                raise SafemotionError(
                    "no C compiler found (set CC): CasADi functions are compiled to C"
                )
            part = lib + f".{os.getpid()}.tmp"
            proc = subprocess.run(
                [cc, *flags, "-shared", "-fPIC", src, "-o", part, "-lm"],
                capture_output=True,
                text=True,
            )
            if proc.returncode != 0:
                raise SafemotionError(f"compiling {name} failed: {proc.stderr[-2000:]}")
            os.replace(part, lib)  # atomic: concurrent builders never load half a library
    return lib


def compile_function(f: ca.Function, flags: tuple[str, ...] = ("-O1",)) -> ca.Function:
    """``f`` compiled (:func:`compile_library`) and loaded as a CasADi external function."""
    return ca.external(f.name(), compile_library([f], flags))
