"""The checked store of compiled libraries: where entries live, how they are named and
checked before loading, and ``gaitopt cache info|clear``.

A loaded library is code run in this process, and a damaged one crashes it (a truncated
``.so`` raises SIGBUS when it is mapped). So an entry is never loaded unchecked:

- **entry** ``gaitopt-<name>-<key>-<digest>.so``: ``key`` hashes what determines the code
  (the caller's key text, the compiler command and flags, the source's split layout,
  CasADi's version, :data:`FORMAT`);
  ``digest`` is the first 32 hex digits of the file's own sha256. The builder
  (:mod:`gaitopt.codegen.build`) links it to a unique hidden ``.part`` beside it, flushes,
  hashes and renames it into place: one atomic step, so a reader sees a whole entry or none,
  and concurrent writers each leave a valid one.
- **check before loading**: a regular file owned by this user, not writable by others, whose
  sha256 matches its name and which contains the marker ``gaitopt-entry:<name>-<key>``
  (compiled into it, so an entry copied under another function's or key's name is caught).
  After loading, its inputs and outputs must have the shapes asked for. A bad entry is
  deleted (and so rebuilt when next needed); it is never handed to ``dlopen``.
- **the folder** (``$GAITOPT_CACHE``, default ``$XDG_CACHE_HOME/gaitopt`` or
  ``~/.cache/gaitopt``) must be a folder owned by this user and writable by nobody else; a
  folder others can write to could be handed code, so it is refused (decision: the
  uncompiled functions are used, with a warning naming the fix; no private temporary cache,
  which would leave compiled code behind in a shared temporary folder after a kill).

- **one compiler per entry**: a process about to compile an entry first takes its lock
  (:class:`EntryLock`, ``flock`` on ``.gaitopt-<name>-<key>.lock``, released and removed
  when the entry is committed or the build abandoned); a process that finds the lock taken
  compiles its other entries, then waits for the holder and loads the holder's entry (or
  compiles it itself if the holder failed). So two workers starting on a cold cache (a
  ``--jobs 2`` sweep, the test suite's processes) never run gcc for the same entry at once.
  The kernel drops a lock with its process, so a killed holder blocks nobody.

:func:`cache_info` and :func:`clear_cache` back ``gaitopt cache info|clear``; clearing removes
only gaitopt's own files (entries, their ``.part`` and ``.lock`` files and the entries of
earlier gaitopt versions), never anything else in the folder.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import re
import stat
import threading
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import casadi as ca

FORMAT = "2"          # part of every key: bump when the entry layout or the checks change


ENTRY = re.compile(r"^gaitopt-(?P<name>[A-Za-z][A-Za-z0-9_]*)-(?P<key>[0-9a-f]{16})-"
                   r"(?P<digest>[0-9a-f]{32})\.so$")


PART = re.compile(r"^\.gaitopt-[A-Za-z][A-Za-z0-9_]*-[0-9a-f]{16}-\d+-[0-9a-z_]+\.so\.part$")


LOCKFILE = re.compile(r"^\.gaitopt-[A-Za-z][A-Za-z0-9_]*-[0-9a-f]{16}\.lock$")


# files of gaitopt versions before FORMAT 2 (unchecked entries and mkstemp's .part files)
LEGACY = re.compile(r"^(gaitopt_[a-z_]+_[0-9a-f]{16}\.so|tmp[0-9a-z_]{8}\.so\.part)$")


Shape = tuple[int, int]


class CacheWarning(RuntimeWarning):
    """Compiling or caching is impossible: the uncompiled functions are used (slower)."""


class CacheUnusable(Exception):
    """The cache folder cannot hold entries (the message says why and what to do)."""


@dataclass
class CompileStats:
    """What this process compiled: gcc runs and their wall time, cache hits."""

    compiled: int = 0
    compile_seconds: float = 0.0
    loaded: int = 0
    rebuilt_bad: int = 0
    waited: int = 0           # entries another process was compiling: waited for, loaded


STATS = CompileStats()


WARNED: set[str] = set()


LOCK = threading.Lock()


# --------------------------------------------------------------------------- the folder
def cache_dir() -> Path:
    """The cache folder as configured (not created, not checked)."""
    root = os.environ.get("GAITOPT_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "gaitopt")
    return Path(root).expanduser()


def folder_problem(path: Path) -> str | None:
    """Why ``path`` cannot be used as a cache folder as it stands, or None.

    A missing folder is no problem (it is created, private, when first written).
    """
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    except OSError as exc:
        return f"cannot be read ({exc.strerror})"
    if not stat.S_ISDIR(st.st_mode):
        return "is not a folder"
    if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
        return "is owned by another user (a loaded library is code: use a folder of your own)"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return (f"is writable by others (mode {stat.S_IMODE(st.st_mode):04o}; a loaded library "
                f"is code): `chmod go-w {path}` or set GAITOPT_CACHE to a private folder")
    return None


def usable_folder(create: bool) -> Path:
    """The cache folder, checked (and created private if ``create``); else CacheUnusable."""
    path = cache_dir()
    problem = folder_problem(path)
    if problem is None and create and not path.exists():
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.mkdir(mode=0o700, exist_ok=True)
        except OSError as exc:
            raise CacheUnusable(f"compile cache {path}: cannot be created "
                                f"({exc.strerror})") from None
        problem = folder_problem(path)
    if problem is not None:
        raise CacheUnusable(f"compile cache {path}: {problem}")
    return path


# --------------------------------------------------------------------------- entries
def entry_key(key_text: str, cc: list[str], flags: str, layout: str = "") -> str:
    """The 16 hex digits naming what determines an entry's code (``layout``: how the builder
    cuts the source into functions and files, :data:`gaitopt.codegen.split.LAYOUT`)."""
    text = "\0".join([FORMAT, key_text, " ".join(cc), flags, layout, ca.__version__])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def marker(name: str, key: str) -> str:
    """The text compiled into an entry that says which function and key it holds."""
    return f"gaitopt-entry:{name}-{key}"


def candidates(folder: Path, name: str, key: str) -> list[Path]:
    """The files of ``folder`` named as entries of this function and key (unchecked)."""
    prefix = f"gaitopt-{name}-{key}-"
    try:
        return sorted(p for p in folder.iterdir() if p.name.startswith(prefix)
                      and p.name.endswith(".so"))
    except FileNotFoundError:
        return []
    except OSError as exc:
        raise CacheUnusable(f"compile cache {folder}: cannot be listed ({exc.strerror})") \
            from None


def sha256_of(path: Path) -> str:
    """The sha256 of a file, in hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def entry_problem(path: Path, name: str | None = None, key: str | None = None) -> str | None:
    """Why the file at ``path`` is not a good entry (of ``name`` and ``key`` if given)."""
    match = ENTRY.match(path.name)
    if match is None:
        return "not named as an entry"
    try:
        st = path.lstat()
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
        return "owned by another user"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return "writable by others"
    if st.st_size == 0:
        return "empty"
    try:
        data = path.read_bytes()
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    if hashlib.sha256(data).hexdigest()[:32] != match["digest"]:
        return "checksum mismatch (damaged or truncated)"
    if marker(match["name"], match["key"]).encode() not in data:
        return "not the library its name says (marker missing)"
    if name is not None and (match["name"], match["key"]) != (name, key):
        return "another function's entry"
    return None


def load_checked(path: Path, name: str, key: str,
                  signature: tuple[Sequence[Shape], Sequence[Shape]] | None
                  ) -> ca.Function | None:
    """The entry at ``path`` loaded, if it passes every check; a bad one is deleted."""
    if entry_problem(path, name, key) is not None:
        discard(path)
        return None
    try:
        # Finite differences stand in for derivatives that were not compiled: a solver
        # that only builds a Jacobian (CVODES with functional iteration does) never uses them.
        fun = ca.external(name, str(path), {"enable_fd": True})
    except RuntimeError:
        discard(path)
        return None
    if signature is not None and signature_of(fun) != normal_signature(signature):
        discard(path)
        return None
    return fun


def discard(path: Path) -> None:
    """Delete a bad entry (it is rebuilt when next needed)."""
    STATS.rebuilt_bad += 1
    try:
        path.unlink()
    except OSError:
        pass          # a read-only folder: the entry stays, is skipped, and is rebuilt elsewhere


def signature_of(fun: ca.Function) -> tuple[tuple[Shape, ...], tuple[Shape, ...]]:
    """A function's (input shapes, output shapes)."""
    return (tuple(fun.size_in(i) for i in range(fun.n_in())),
            tuple(fun.size_out(i) for i in range(fun.n_out())))


def normal_signature(signature) -> tuple[tuple[Shape, ...], tuple[Shape, ...]]:
    """(input shapes, output shapes) as tuples, to compare."""
    ins, outs = signature
    return tuple(tuple(s) for s in ins), tuple(tuple(s) for s in outs)


def _read_umask() -> int:
    """The process's umask, read without changing it where the system says it (Linux)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    return 0o022


UMASK = _read_umask()


def warn_once(cause: str, message: str) -> None:
    """A :class:`CacheWarning`, once per cause and process."""
    with LOCK:
        if cause in WARNED:
            return
        WARNED.add(cause)
    warnings.warn(message, CacheWarning, stacklevel=4)


# --------------------------------------------------------------------------- one compiler
class EntryLock:
    """The right to compile one entry (``name``, ``key``) into ``folder``: an exclusive
    ``flock`` on ``.gaitopt-<name>-<key>.lock``, never waited for while held (see
    :meth:`acquire`), released by :meth:`release`, which removes the file.

    Removing a lock file races with a process that opened it just before: that process may
    then hold a lock on a file no longer in the folder. So :meth:`acquire` succeeds only if,
    once locked, the path still names the file it locked; otherwise it lets go and reports
    the lock as taken (the caller tries again).
    """

    HELD: set[Path] = set()       # the lock files this process holds (under LOCK)

    def __init__(self, folder: Path, name: str, key: str):
        self.path = folder / f".gaitopt-{name}-{key}.lock"
        self.fd: int | None = None

    def acquire(self) -> bool | None:
        """Take the lock if nobody holds it, without waiting: True if now held, False if
        another process holds it, None if this process does (another batch of its own:
        waiting for it could wait for ourselves, so the caller compiles without the lock,
        as before locks existed). An ``OSError`` (a folder we cannot write) propagates."""
        if self.fd is not None:
            return True
        with LOCK:
            if self.path in EntryLock.HELD:
                return None
        fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        try:
            same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:              # released and removed by its holder meanwhile
            os.close(fd)
            return False
        self.fd = fd
        with LOCK:
            EntryLock.HELD.add(self.path)
        return True

    def release(self) -> None:
        """Let go of the lock (if held) and remove its file: remove first, then unlock,
        so that nobody can lock the file once it has left the folder and think it valid."""
        if self.fd is None:
            return
        try:
            self.path.unlink()
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None
        with LOCK:
            EntryLock.HELD.discard(self.path)


# --------------------------------------------------------------------------- info and clear
@dataclass(frozen=True)
class CacheInfo:
    """The state of the cache folder (``gaitopt cache info``).

    Attributes
    ----------
    folder : Path
    exists : bool
    problem : str or None
        Why the folder is refused (see :func:`folder_problem`), or None.
    entries : dict of str to int
        Good entries per kind (the compiled function's name).
    total_bytes : int
        Size of every gaitopt file in the folder (good, bad, stale, temporary).
    bad : tuple of (str, str)
        Entries that fail their check: (file name, why); rebuilt when next needed.
    stale : tuple of str
        Files of earlier gaitopt versions (never loaded now) and leftover ``.part`` and
        ``.lock`` files (a lock file is also there while a compile runs).
    other : int
        Files that are not gaitopt's (left alone by ``clear``).
    """

    folder: Path
    exists: bool
    problem: str | None
    entries: dict[str, int] = field(default_factory=dict)
    total_bytes: int = 0
    bad: tuple[tuple[str, str], ...] = ()
    stale: tuple[str, ...] = ()
    other: int = 0

    @property
    def n_entries(self) -> int:
        return sum(self.entries.values())


def _own_files(folder: Path) -> tuple[list[Path], list[Path], int]:
    """(entries by name pattern, stale and temporary files, count of other files)."""
    entries, stale, other = [], [], 0
    for path in sorted(folder.iterdir()):
        if ENTRY.match(path.name):
            entries.append(path)
        elif PART.match(path.name) or LOCKFILE.match(path.name) or LEGACY.match(path.name):
            stale.append(path)
        else:
            other += 1
    return entries, stale, other


def cache_info(folder: Path | None = None) -> CacheInfo:
    """Inspect the cache folder (default :func:`cache_dir`) without changing it."""
    folder = folder or cache_dir()
    problem = folder_problem(folder)
    if not folder.exists() or (problem is not None and not folder.is_dir()):
        return CacheInfo(folder, folder.exists(), problem)
    entries, stale, other = _own_files(folder)
    kinds: dict[str, int] = {}
    bad, size = [], 0
    for path in entries + stale:
        try:
            size += path.lstat().st_size
        except OSError:
            pass
    for path in entries:
        why = entry_problem(path)
        if why is None:
            kind = ENTRY.match(path.name)["name"]
            kinds[kind] = kinds.get(kind, 0) + 1
        else:
            bad.append((path.name, why))
    return CacheInfo(folder, True, problem, dict(sorted(kinds.items())), size, tuple(bad),
                     tuple(p.name for p in stale), other)


def clear_cache(folder: Path | None = None) -> tuple[int, int, list[str]]:
    """Remove gaitopt's own files from the cache folder: (files removed, bytes, failures).

    Only entries, their ``.part`` files and the files of earlier gaitopt versions are
    removed; anything else in the folder stays. The folder itself stays.
    """
    folder = folder or cache_dir()
    if not folder.is_dir():
        return 0, 0, []
    entries, stale, _ = _own_files(folder)
    removed, size, failed = 0, 0, []
    for path in entries + stale:
        try:
            st = path.lstat()
            path.unlink()
        except FileNotFoundError:
            continue
        except OSError as exc:
            failed.append(f"{path.name}: {exc.strerror}")
            continue
        removed += 1
        size += st.st_size
    return removed, size, failed
