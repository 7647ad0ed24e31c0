"""Where results go: gaitopt replaces only what it wrote itself, atomically, one run at a time.

The rule (the README's "Output folders and interrupts"):

- Every result folder gaitopt writes holds a manifest, :data:`MANIFEST`
  (``.gaitopt-result.json``: tool, version, job, problem file, time, and every entry written).
- An existing target folder is replaced only if it is such a folder and holds nothing that its
  manifest does not list (an empty folder is taken too). Anything else at the target is refused
  with one line (:class:`OutputError`, exit 2) before any work starts: a folder gaitopt did not
  write or with entries added since, a file, a symbolic link, the working folder or a folder
  containing it, a folder containing one of the job's input files.
- Missing parent folders are created; a parent that is a file or cannot be written to is
  refused the same way, before any work.
- A folder is written as a hidden scratch folder beside its target
  (``.NAME.gaitopt-partial-PID-XXXXXXXX``) and renamed into place when complete; an earlier
  result is first renamed aside (``.NAME.gaitopt-old-...``) and removed once the new one is in
  place. A failed or interrupted run removes its scratch folder and leaves the earlier result
  as it was (:mod:`gaitopt.interrupt` keeps a signal from cutting either step short).
  Folders get the user's umask.
- One run per target: a lock file ``.NAME.gaitopt-lock`` beside it (``flock``, so the kernel
  releases it if the process dies), taken before any work; a second run into the same target
  is refused at once, exit 2. The leftovers of a killed run (``kill -9``) are tidied by the
  next run into that target, under its lock: scratch folders removed, a result renamed aside
  renamed back.
- A single file (``animate --out``, ``calibrate --write-robot``) is written beside its target
  and renamed over it; an existing file is replaced only if the job's ``replaceable`` test
  accepts it. A file written into a gaitopt result folder is added to its manifest.
"""

from __future__ import annotations

import datetime
import fcntl
import json
import os
import re
import secrets
import shutil
import stat
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

from . import __version__, interrupt
from .spec import ProblemError, plain_name

MANIFEST = ".gaitopt-result.json"
MANIFEST_MAX_BYTES = 1_000_000        # a manifest lists a few dozen entries
TOOL = "gaitopt"
RESULTS = Path("results")             # default parent of result folders: results/<name>


class OutputError(ProblemError):
    """A target gaitopt will not write: a one-line error, exit 2, before any work."""


# --------------------------------------------------------------------------- targets
@dataclass(frozen=True)
class Target:
    """An output path and how it was named, for messages.

    Attributes
    ----------
    path : Path
        Absolute; its parent resolved, its last component as given.
    real : Path
        Fully resolved (symbolic links followed), for containment checks.
    where : str
        ``<file>: <field>`` of the messages, e.g. ``out: --out`` or ``p.yaml: name``.
    """

    path: Path
    real: Path
    where: str

    def refuse(self, problem: str) -> OutputError:
        return OutputError(f"{self.where}: {problem}")


def named_target(value: str | Path, where: str) -> Target:
    """The target a user named, e.g. ``--out`` (``where``: ``"<value>: --out"``)."""
    given = Path(os.path.abspath(Path.cwd() / value))      # '..' and '.' folded, links kept
    real = given.resolve()
    path = real if given.name in ("", ".", "..") else given.parent.resolve() / given.name
    return Target(path, real, where)


def default_folder(name: str, problem_file: str) -> Target:
    """``results/<name>`` for a job without ``--out``; the name must be plain."""
    try:
        plain_name(name)
    except ValueError as exc:
        raise OutputError(f"{problem_file}: name: {exc} (give name: or --out)") from None
    return named_target(RESULTS / name, f"{problem_file}: name: output folder {RESULTS / name}")


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def _check_parent(target: Target) -> None:
    """The nearest existing ancestor must be a folder we may write in."""
    parent = target.path.parent
    while not parent.exists() and not parent.is_symlink():
        parent = parent.parent
    if not parent.is_dir():
        raise target.refuse(f"{parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise target.refuse(f"cannot write in {parent} (permission denied)")


# --------------------------------------------------------------------------- manifests
def read_manifest(folder: Path) -> dict | None:
    """The manifest of a complete gaitopt result folder, or None (missing, unreadable,
    malformed, not gaitopt's, or a scratch folder's)."""
    path = folder / MANIFEST
    try:
        if path.is_symlink() or not path.is_file() or path.stat().st_size > MANIFEST_MAX_BYTES:
            return None
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    ok = (isinstance(data, dict) and data.get("tool") == TOOL and data.get("state") == "complete"
          and isinstance(data.get("entries"), list)
          and all(isinstance(e, str) for e in data["entries"]))
    return data if ok else None


def entries(folder: Path) -> list[str]:
    """Every file and folder below ``folder`` (relative, ``/``-separated), the manifest
    excepted; symbolic links are entries, not followed."""
    found = []
    for root, dirs, files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        found += [(rel / n).as_posix() for n in dirs + files]
    return sorted(e for e in found if e != MANIFEST)


def _size(path: Path) -> int | None:
    """A regular file's size in bytes (links not followed); None for anything else."""
    try:
        info = path.lstat()
    except OSError:
        return None
    return info.st_size if stat.S_ISREG(info.st_mode) else None


def _write_manifest(folder: Path, state: str, job: str, problem: str | None) -> None:
    listed = entries(folder) if state == "complete" else []
    sizes = {e: n for e in listed if (n := _size(folder / e)) is not None}
    data = {"tool": TOOL, "version": __version__, "job": job, "problem": problem,
            "written": datetime.datetime.now(datetime.timezone.utc).isoformat(
                timespec="seconds"),
            "state": state, "entries": listed, "sizes": sizes}
    (folder / MANIFEST).write_text(json.dumps(data, indent=2) + "\n")


def changed_since_written(folder: Path, manifest: dict, names: Iterable[str]) -> str | None:
    """Why a file of a result folder is not as gaitopt wrote it, or None.

    The manifest records each file's size (``sizes``): a file cut short (a copy interrupted,
    a full disk outside gaitopt's own atomic write) or edited to another length differs from
    it, and a reader would otherwise take the rows left for the whole result. A manifest
    written before sizes were recorded cannot tell: None.
    """
    sizes = manifest.get("sizes")
    if not isinstance(sizes, dict):
        return None
    for name in names:
        recorded, now = sizes.get(name), _size(folder / name)
        if isinstance(recorded, int) and now != recorded:
            return (f"{name}: {now:,} bytes, but gaitopt wrote {recorded:,} (cut short or "
                    "edited since)" if now is not None else f"{name}: no longer a file")
    return None


def add_to_manifest(folder: Path, name: str) -> None:
    """Record an entry written later into a gaitopt result folder (e.g. by ``animate``),
    with its size (also when it replaced an entry of that name)."""
    data = read_manifest(folder)
    if data is None:
        return
    sizes = data.get("sizes")
    size = _size(folder / name)
    if name in data["entries"] and (not isinstance(sizes, dict) or sizes.get(name) == size):
        return
    data["entries"] = sorted({*data["entries"], name})
    if isinstance(sizes, dict) and size is not None:
        sizes[name] = size
    scratch = folder / f".{MANIFEST}.{os.getpid()}.partial"
    try:
        scratch.write_text(json.dumps(data, indent=2) + "\n")
        os.replace(scratch, folder / MANIFEST)
    finally:
        scratch.unlink(missing_ok=True)


def _why_not_replaceable(folder: Path) -> str | None:
    """None if gaitopt may replace this existing folder, else why not."""
    try:
        manifest = read_manifest(folder)
        found = entries(folder) if manifest is not None or not any(folder.iterdir()) else None
    except OSError as exc:
        return f"cannot read it ({exc.strerror})"
    if manifest is None:
        if found == []:
            return None                  # an empty folder: nothing to lose
        return (f"exists and is not a gaitopt result folder (no {MANIFEST}); gaitopt replaces "
                "only folders it wrote: remove it or write elsewhere")
    extra = [e for e in found if e not in set(manifest["entries"])]
    if extra:
        shown = ", ".join(extra[:3]) + (f" and {len(extra) - 3} more" if len(extra) > 3 else "")
        return (f"is a gaitopt result folder with entries gaitopt did not write ({shown}); "
                "move them out or write elsewhere")
    return None


# --------------------------------------------------------------------------- locks
def _lock(path: Path, target: Target) -> int:
    """Take the lock file ``path`` (flock, non-blocking); its open descriptor."""
    for _ in range(100):                  # retried only when a holder unlinked it meanwhile
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
        except OSError as exc:
            raise target.refuse(f"cannot create the lock file {path.name} in {path.parent} "
                                f"({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip()
            os.close(fd)
            raise target.refuse(f"another gaitopt run{f' (pid {holder})' if holder else ''} "
                                "is writing it; wait for it to finish or write elsewhere") \
                from None
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(path, follow_symlinks=False))
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        os.close(fd)
    raise target.refuse(f"cannot take the lock file {path}")


def _unlock(path: Path, fd: int) -> None:
    path.unlink(missing_ok=True)          # while still holding it: see _lock's retry
    os.close(fd)


# --------------------------------------------------------------------------- staging
def _scratch_name(name: str, kind: str, suffix: str = "") -> str:
    return f".{name}.gaitopt-{kind}-{os.getpid()}-{secrets.token_hex(4)}{suffix}"


def _scratch_pattern(name: str, kind: str) -> re.Pattern:
    return re.compile(rf"\.{re.escape(name)}\.gaitopt-{kind}-\d+-[0-9a-f]{{8}}")


class _StagedFolder:
    """A result folder being written: its target, lock and scratch folder."""

    def __init__(self, target: Target, job: str, problem: str | None):
        path = target.path
        lock_path = path.parent / f".{path.name}.gaitopt-lock"
        self.target, self.job, self.problem, self.finished = target, job, problem, False
        self.lock_path, self.lock_fd = lock_path, _lock(lock_path, target)
        self.scratch = path.parent / _scratch_name(path.name, "partial")
        try:
            self._tidy()
            self._check_existing(target)
            os.mkdir(self.scratch, 0o777)         # the umask applies (mkdtemp would be 0700)
            _write_manifest(self.scratch, "partial", job, problem)   # marks it as gaitopt's
        except BaseException:
            self.discard()
            raise

    @staticmethod
    def _check_existing(target: Target) -> None:
        path = target.path
        if path.is_symlink():
            raise target.refuse("is a symbolic link; gaitopt does not write through links")
        if path.exists() and not path.is_dir():
            raise target.refuse("exists and is not a folder")
        if path.is_dir():
            why = _why_not_replaceable(path)
            if why is not None:
                raise target.refuse(why)

    def _tidy(self) -> None:
        """Leftovers of a killed run into this target (we hold its lock)."""
        parent, name = self.target.path.parent, self.target.path.name
        partial, old = _scratch_pattern(name, "partial"), _scratch_pattern(name, "old")
        for entry in parent.iterdir():
            if partial.fullmatch(entry.name) and (entry / MANIFEST).is_file():
                shutil.rmtree(entry, ignore_errors=True)
            elif old.fullmatch(entry.name) and read_manifest(entry) is not None:
                if os.path.lexists(self.target.path):
                    shutil.rmtree(entry, ignore_errors=True)
                else:                             # killed between its two renames
                    os.rename(entry, self.target.path)

    def commit(self) -> None:
        target = self.target
        self._check_existing(target)              # still replaceable after the work?
        _write_manifest(self.scratch, "complete", self.job, self.problem)
        if os.path.lexists(target.path):
            old = target.path.parent / _scratch_name(target.path.name, "old")
            os.rename(target.path, old)
            try:
                os.rename(self.scratch, target.path)
            except BaseException:
                os.rename(old, target.path)       # the earlier result back in place
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(self.scratch, target.path)
        self.finished = True
        _unlock(self.lock_path, self.lock_fd)

    def discard(self) -> None:
        if not self.finished:
            self.finished = True
            shutil.rmtree(self.scratch, ignore_errors=True)
            _unlock(self.lock_path, self.lock_fd)


class _StagedFile:
    """A single file being written beside its target."""

    def __init__(self, target: Target, replaceable: Callable[[Path], bool], refusal: str):
        path = target.path
        if path.is_symlink():
            raise target.refuse("is a symbolic link; gaitopt does not write through links")
        if path.is_dir() or target.real.is_dir():
            raise target.refuse("is a folder; name a file")
        if path.exists():
            if not path.is_file():
                raise target.refuse("exists and is not a regular file")
            if not replaceable(path):
                raise target.refuse(refusal)
        self.target, self.finished = target, False
        self.scratch = path.parent / _scratch_name(path.name, "partial", path.suffix)

    def commit(self) -> None:
        self.finished = True
        if not self.scratch.exists():
            return                                # the job did not write it: left alone
        os.replace(self.scratch, self.target.path)
        add_to_manifest(self.target.path.parent, self.target.path.name)

    def discard(self) -> None:
        if not self.finished:
            self.finished = True
            self.scratch.unlink(missing_ok=True)


class Outputs:
    """The outputs of one job: checked (and folders locked) before any work, written to
    scratch paths, put in place together when the block completes, discarded if it fails or
    is interrupted.

    Parameters
    ----------
    job : str
        The job's name, for the manifest (``simulate``, ``sweep``, ...).
    problem : str, optional
        The problem file, for the manifest.
    inputs : iterable of path
        Files the job reads: a target folder containing one is refused.

    Examples
    --------
    >>> with Outputs("simulate", "p.yaml", ["p.yaml"]) as outputs:  # doctest: +SKIP
    ...     folder = outputs.folder(named_target("out", "out: --out"))   # before any work
    ...     (folder / "summary.json").write_text("{}")
    """

    def __init__(self, job: str, problem: str | None = None,
                 inputs: Iterable[str | Path] = ()):
        self.job, self.problem = job, problem
        self.inputs = [Path(p).resolve() for p in inputs]
        self._staged: list[_StagedFolder | _StagedFile] = []
        self._created: list[Path] = []           # parent folders made for the outputs
        self._mutex = threading.RLock()           # staging and discarding: main thread or
                                                  # the interrupt's watchdog
        self._abort = interrupt.on_abort(self._discard)

    def __enter__(self) -> "Outputs":
        self._abort.__enter__()
        return self

    def folder(self, target: Target) -> Path:
        """Check and lock a result folder target; the scratch folder to write into."""
        try:
            return self._folder(target)
        except OutputError:
            raise
        except OSError as exc:                    # e.g. a name too long for the system
            raise target.refuse(f"cannot write there ({exc.strerror or exc})") from None

    def _folder(self, target: Target) -> Path:
        self._check_common(target)
        cwd = Path.cwd().resolve()
        if _inside(cwd, target.real):
            raise target.refuse("is the working folder" if cwd == target.real
                                else "contains the working folder")
        for path in self.inputs:
            if _inside(path, target.real):
                raise target.refuse(f"contains the input file {path.name}")
        outer = next((p for p in target.real.parents if read_manifest(p) is not None), None)
        if outer is not None:     # it would add entries its manifest does not list: a rerun
            raise target.refuse(  # into that result would then be refused until moved
                f"is inside the gaitopt result folder {outer}: write it beside that folder")
        with interrupt.deferred(), self._mutex:   # lock and scratch registered together
            self._make_parents(target)
            staged = _StagedFolder(target, self.job, self.problem)
            self._staged.append(staged)
        return staged.scratch

    def file(self, target: Target, replaceable: Callable[[Path], bool], refusal: str) -> Path:
        """Check a single-file target; the scratch path to write (same suffix).

        ``replaceable(path)`` says whether an existing file may be replaced; ``refusal`` is
        the message if not."""
        try:
            return self._file(target, replaceable, refusal)
        except OutputError:
            raise
        except OSError as exc:
            raise target.refuse(f"cannot write there ({exc.strerror or exc})") from None

    def _file(self, target: Target, replaceable: Callable[[Path], bool], refusal: str) -> Path:
        self._check_common(target)
        staged = _StagedFile(target, replaceable, refusal)
        with interrupt.deferred(), self._mutex:
            self._make_parents(target)
            self._staged.append(staged)
        return staged.scratch

    @staticmethod
    def _check_common(target: Target) -> None:
        if target.path.parent == target.path:
            raise target.refuse("is the root folder")
        _check_parent(target)

    def _make_parents(self, target: Target) -> None:
        missing = [p for p in target.path.parents if not p.exists()]
        for parent in reversed(missing):
            try:
                parent.mkdir()
            except FileExistsError:
                continue
            except OSError as exc:
                raise target.refuse(f"cannot create {parent} ({exc.strerror})") from None
            self._created.append(parent)

    def __exit__(self, kind, exc, tb) -> bool:
        try:
            if kind is None:
                with interrupt.shielded(), self._mutex:
                    if interrupt.received() is None:
                        try:
                            for staged in self._staged:
                                staged.commit()
                        except BaseException:
                            self._discard()
                            raise
                        interrupt.job_complete()
                        self._staged = []
                        return False
            with interrupt.shielded():
                self._discard()
        finally:
            self._abort.__exit__(None, None, None)
        interrupt.check()                         # a signal that came while writing
        return False

    def _discard(self) -> None:
        """Remove the scratch paths and the parents made for them; release the locks.
        Idempotent, for the main thread and the interrupt's watchdog alike."""
        with self._mutex:
            for staged in self._staged:
                try:
                    staged.discard()
                except OSError:
                    pass
            for parent in reversed(self._created):    # only the ones still empty
                try:
                    parent.rmdir()
                except OSError:
                    break
            self._staged, self._created = [], []
