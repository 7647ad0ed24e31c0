"""Compile small CasADi functions to C once and cache the shared library on disk.

Recompiling on every run dominates short jobs (casadi issue 1955), and JIT-compiling a whole
NLP blows up (PERFORMANCE.md). So gaitopt compiles only small functions (the right-hand side,
an integration interval, with the derivatives asked for), keyed by a hash of the generated C
code, and loads them with ``casadi.external``. Without a C compiler the uncompiled function is
returned and a warning is issued once.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

_WARNED = False


def cache_dir() -> Path:
    root = os.environ.get("GAITOPT_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "gaitopt")
    path = Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


def compiler() -> str | None:
    if os.environ.get("GAITOPT_NO_COMPILE"):
        return None
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def compiled(fun: ca.Function, *, flags: str = "-O2") -> ca.Function:
    """A compiled copy of ``fun`` (same name and signature), or ``fun`` itself without gcc.

    Only the function itself is compiled (no derivatives): it is meant for forward simulation.
    """
    global _WARNED
    cc = compiler()
    if cc is None:
        if not _WARNED:
            warnings.warn("no C compiler found: using CasADi's virtual machine (slower)",
                          RuntimeWarning, stacklevel=2)
            _WARNED = True
        return fun
    gen = ca.CodeGenerator(f"{fun.name()}.c", {"with_header": False})
    gen.add(fun)
    with tempfile.TemporaryDirectory() as tmp:
        gen.generate(tmp + os.sep)          # a prefix: no chdir, which is process-wide
        source = Path(tmp, f"{fun.name()}.c").read_text()
    key = hashlib.sha256((source + flags + ca.__version__).encode()).hexdigest()[:16]
    lib = cache_dir() / f"{fun.name()}_{key}.so"
    if not lib.exists():
        with tempfile.TemporaryDirectory() as tmp:
            src = Path(tmp, f"{fun.name()}.c")
            src.write_text(source)
            # compile beside the cache entry, then rename: atomic on one file system, so a
            # concurrent process never loads a half-written library
            fd, partial = tempfile.mkstemp(suffix=".so.part", dir=lib.parent)
            os.close(fd)
            cmd = [cc, *flags.split(), "-shared", "-fPIC", str(src), "-o", partial, "-lm"]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                os.unlink(partial)
                raise RuntimeError(f"compiling {fun.name()} failed: {proc.stderr.strip()[:500]}")
            os.replace(partial, lib)
    # Finite differences stand in for derivatives that were not compiled: a solver that only
    # builds a Jacobian (CVODES with functional iteration does) never evaluates them.
    return ca.external(fun.name(), str(lib), {"enable_fd": True})
