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
from typing import Callable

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

    Only the function itself is compiled (no derivatives); the cache key is its C code.
    """
    if compiler() is None:
        _warn_once()
        return fun
    source = _source(fun)
    return _load(fun.name(), _build(fun.name(), source, _key(source + flags), flags))


def compiled_lazy(name: str, key_text: str, make: "Callable[[], ca.Function]", *,
                  flags: str = "-O1") -> ca.Function:
    """Like :func:`compiled` for a function that is expensive to even build symbolically
    (e.g. a Hessian): the cache key is ``key_text`` (say, the serialised function it derives
    from), so a cache hit skips building it. Returns ``make()`` uncompiled without gcc."""
    if compiler() is None:
        _warn_once()
        return make()
    lib = cache_dir() / f"{name}_{_key(key_text + flags)}.so"
    if not lib.exists():
        fun = make()
        if fun.name() != name:
            raise ValueError(f"make() built '{fun.name()}', expected '{name}'")
        _build(name, _source(fun), _key(key_text + flags), flags)
    return _load(name, lib)


def _warn_once() -> None:
    global _WARNED
    if not _WARNED:
        warnings.warn("no C compiler found: using CasADi's virtual machine (slower)",
                      RuntimeWarning, stacklevel=3)
        _WARNED = True


def _key(text: str) -> str:
    return hashlib.sha256((text + ca.__version__).encode()).hexdigest()[:16]


def _source(fun: ca.Function) -> str:
    gen = ca.CodeGenerator(f"{fun.name()}.c", {"with_header": False})
    gen.add(fun)
    with tempfile.TemporaryDirectory() as tmp:
        gen.generate(tmp + os.sep)          # a prefix: no chdir, which is process-wide
        return Path(tmp, f"{fun.name()}.c").read_text()


def _build(name: str, source: str, key: str, flags: str) -> Path:
    lib = cache_dir() / f"{name}_{key}.so"
    if lib.exists():
        return lib
    cc = compiler()
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp, f"{name}.c")
        src.write_text(source)
        # compile beside the cache entry, then rename: atomic on one file system, so a
        # concurrent process never loads a half-written library
        fd, partial = tempfile.mkstemp(suffix=".so.part", dir=lib.parent)
        os.close(fd)
        cmd = [cc, *flags.split(), "-shared", "-fPIC", str(src), "-o", partial, "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            os.unlink(partial)
            raise RuntimeError(f"compiling {name} failed: {proc.stderr.strip()[:500]}")
        os.replace(partial, lib)
    return lib


def _load(name: str, lib: Path) -> ca.Function:
    # Finite differences stand in for derivatives that were not compiled: a solver that only
    # builds a Jacobian (CVODES with functional iteration does) never evaluates them.
    return ca.external(name, str(lib), {"enable_fd": True})
