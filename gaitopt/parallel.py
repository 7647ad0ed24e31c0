"""Running independent cases: in this process, on a process pool or on Dask, resumably.

A *case* is one unit of work of a study (a sweep case, a sampled start, a Pareto point): an
id, a module-level function and its plain argument (a problem mapping and the like: data
that pickles simply, never CasADi objects). A case may name the case it is warm-started
from (``after``): it is submitted when that one has finished, with the argument its
``prepare`` builds from that one's record. Records are JSON-able mappings.

Backends (:class:`Backend`):

- ``serial``: the cases run one after another in this process;
- ``pool``: a pool of ``jobs`` spawned processes on this machine (workers ignore SIGINT and
  are ended by this process, :mod:`gaitopt.interrupt`);
- ``dask``: a ``dask.distributed`` cluster: a LocalCluster of ``jobs`` single-threaded
  worker processes by default, or the existing scheduler at ``scheduler``
  (``tcp://HOST:PORT``; unreachable within :data:`CONNECT_TIMEOUT`: :class:`SchedulerError`).
  A worker that is lost mid-case has its cases rerun on another one by the scheduler.

Every worker builds the symbolic model once per topology (``build_model`` is cached per
process) and loads the compiled functions from the disk cache (``$GAITOPT_CACHE``), which the
parent fills first (:func:`gaitopt.sweep.simulator_for`, or a first case in this process).

Starting and ending workers (:class:`Workers`). A pool's processes, a LocalCluster's
scheduler and worker processes, or a client of an existing scheduler are started in a thread
as soon as a job knows its backend, so that the start runs while the job prepares (its
problem's cases, the compiled right-hand sides, the multi-start's samples), and one set of
workers serves every :func:`run_tasks` call of the job (a Pareto front's ends, points and
retries). Once a job has submitted its last case it may release them
(:meth:`Workers.release`): the close runs in a thread while the job writes its results or
runs its final solve, and the job waits for it at the end (:meth:`Workers.close`), so no
worker outlives it.

The case store (:class:`CaseStore`) receives each record as its case finishes, written
atomically (a temporary file renamed over ``cases/<id>.json``), by this process only: a case
is recorded once however many times a worker loss made it run, and a run that is interrupted
keeps every finished case for ``--resume``.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import importlib.util
import json
import logging
import multiprocessing
import multiprocessing.forkserver
import os
import shutil
import socket
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Literal

from . import __version__, interrupt
from .serialize import dumps

CONNECT_TIMEOUT = 5.0           # s to reach an existing Dask scheduler (the requirement: an
                                # unreachable one reported within 10 s, imports included)
# A LocalCluster's worker processes import the module of the cases' functions as they start
# (Dask's preload), not before their first case: a worker restarted after a loss is ready too.
WORKER_PRELOAD = ("gaitopt.cases",)
# The environment Dask's nannies give the worker processes they spawn; gaitopt's LocalCluster
# leaves out MALLOC_TRIM_THRESHOLD_ (Dask sets 65536 to hand freed memory back to the system
# at once). Setting it also turns off glibc's dynamic mmap threshold, so every array of the
# integrator's output is mapped and unmapped afresh: measured here, a Fig. 8 sweep case took
# 12 % more CPU with it (1.55 against 1.38 s; system time 0.68 against 0.35 s), a cost the
# process pool does not pay. The worker processes live for one run, so nothing is gained.
SPAWN_ENVIRON = "distributed.nanny.pre-spawn-environ"
START_METHOD = "distributed.worker.multiprocessing-method"
UNSET_IN_WORKERS = ("MALLOC_TRIM_THRESHOLD_",)
# Dask settings of gaitopt's LocalCluster. The workers' statistical profiler samples the
# running task's stack every 10 ms (for the dashboard's profile page, which gaitopt's
# LocalCluster does not serve: dashboard_address=None); off, it takes no CPU from the cases.
# Dask's periodic chores, slowed: the event loops' health tick (every 20 ms in the scheduler,
# each nanny, each worker and the client, for a warning after 3 s unresponsive: 1 s still
# catches that), the system monitor (every 500 ms, for the dashboard: 5 s), the memory
# monitor (every 100 ms, for a worker's pause and terminate thresholds: 1 s; a case holds a
# few hundred MB). Measured with 2 workers running cases that sleep
# (benchmarks/profile_dask_start.py): this process and the workers together used 10 % of a
# core with Dask's defaults, 4 % with these.
# Each worker holds its next case while one runs (worker-saturation 2.0: ceil(2.0 x 1
# thread) = 2 cases sent to a worker; the rest wait at the scheduler, in the order given),
# so it starts the next as the last finishes, not one round trip through the scheduler
# later (task-finished, then the next compute-task: at 1.0, a worker's idle time between
# its 10 cases of the Fig. 8 sweep was 0.16-0.33 s at a load average of 8, against
# 0.09-0.18 s at 2.0 and 0.05-0.07 s on the pool, whose queue holds jobs + 1 calls too;
# between cases that sleep, benchmarks/profile_case_gaps.py: 4.5-5.8 ms, 1.2-3.8 ms, 0.3 ms).
# Work stealing is off: a held case stays on its worker (no estimate moves it, no
# steal handshake). The cost is at the end: the last case may wait behind a running one
# while the other worker is idle, at most one case, and the shortest when the cases are
# given longest first (a Monte Carlo of 17 cases of similar length on 2 workers: +0.3-0.5 %
# against sending each case as a worker frees, before that rule's round trips are counted).
# (A worker of an existing cluster, --scheduler, runs as its owner set it up.)
LOCAL_CLUSTER_CONFIG = {"distributed.worker.profile.enabled": False,
                        START_METHOD: "forkserver",
                        "distributed.admin.tick.interval": "1s",
                        "distributed.admin.system-monitor.interval": "5s",
                        "distributed.worker.memory.monitor-interval": "1s",
                        "distributed.scheduler.worker-saturation": 2.0,
                        "distributed.scheduler.work-stealing": False}
# How the nannies start their worker processes: forked from one server process (the
# standard library's forkserver) that imports FORKSERVER_PRELOAD once, not spawned (a fresh
# interpreter per worker, each importing distributed and gaitopt.cases: ~1.5 s of CPU). The
# server is itself a fresh interpreter, started first, before this process imports
# distributed (:func:`start_forkserver`), with Dask's pre-spawn environment
# (OMP_NUM_THREADS, OPENBLAS_NUM_THREADS = 1): it holds one thread
# when it forks (checked by tests/test_studies.py), so a worker inherits no lock held by
# another thread, which forking this process (threads: the workers' start, Dask's event
# loop, gcc's compile threads) could not promise ("fork"). A worker loads the compiled
# functions from the disk cache itself, after the fork. The server is ended when the last
# of this process's LocalClusters closes (:func:`end_forkserver`; the variables set in this
# process's os.environ for it are then set back, :func:`restore_environ`), and exits with this
# interpreter if that close never comes (Python's own rule: it exits when its parent does,
# killed or not); a later LocalCluster starts a fresh one. (A
# worker the nanny starts again after a loss is spawned: Dask reads the method as it starts
# each process, after the cluster's start has left these settings; it preloads
# gaitopt.cases as Dask's preload.)
FORKSERVER_PRELOAD = ("distributed", *WORKER_PRELOAD)
# What else Dask's nannies set in this process's os.environ (and never set back): the mark
# of the process whose children set their process titles (distributed.proctitle), its pid.
# Set back with the pre-spawn environment after the last cluster (:func:`restore_environ`).
NANNY_ENVIRON = ("__DASK_PARENT_PID",)
# The scheduler's HTTP server (Dask starts one even without a dashboard: its health and
# metrics routes) listens on a free port of the loopback interface, not on Dask's default
# 8787: when another program holds 8787, Dask would warn on stderr ("Port 8787 is already in
# use. Perhaps you already have a cluster running?"), a line a user of gaitopt has no use
# for; and a job's cluster is nothing to serve to the network.
SCHEDULER_HTTP = {"dashboard_address": "127.0.0.1:0"}
# The nannies stay: a LocalCluster's nanny is an object in this process (not a process of
# its own) that spawns its worker process and starts it again if it dies, so a lost worker's
# cases go on two workers, not one; a worker started without one (Dask's SubprocessCluster)
# is a process of `python -m dask spec` that imports the same modules.
PARTIAL_MANIFEST = "gaitopt-resume.json"
CASES = "cases"
SEAL, RECORD = "seal", "record"     # a stored case file: {"seal": hash, "record": {...}}

Record = dict[str, Any]


class SchedulerError(RuntimeError):
    """The Dask scheduler given by ``--scheduler`` cannot be reached (bad input: exit 2)."""


class PartialError(RuntimeError):
    """A partial-work folder that is not gaitopt's, or of another problem (exit 2)."""


@dataclass(frozen=True)
class Backend:
    """Where cases run.

    Attributes
    ----------
    kind : {'serial', 'pool', 'dask'}
    jobs : int
        Worker processes (pool, and a Dask LocalCluster).
    scheduler : str or None
        Address of an existing Dask scheduler (``tcp://HOST:PORT``); None: a LocalCluster.
    """

    kind: Literal["serial", "pool", "dask"] = "serial"
    jobs: int = 1
    scheduler: str | None = None

    @staticmethod
    def choose(jobs: int, scheduler: str | None = None, dask: bool = False) -> "Backend":
        """Dask with a scheduler or when asked; else the pool for jobs > 1; else serial."""
        if scheduler is not None or dask:
            return Backend("dask", jobs, scheduler)
        return Backend("pool" if jobs > 1 else "serial", jobs)

    def describe(self) -> str:
        """For progress and summary lines."""
        if self.kind == "dask":
            return (f"Dask at {self.scheduler}" if self.scheduler else
                    f"Dask, {self.jobs} local worker{'s' if self.jobs > 1 else ''}")
        return f"{self.jobs} process{'es' if self.jobs > 1 else ''}"


@dataclass(frozen=True)
class Task:
    """One case to run: ``function(argument)`` returns its record.

    ``after``: the id of the case it is warm-started from; then ``prepare(argument,
    that_record)`` gives the argument actually run (None: run ``argument`` unchanged).
    """

    id: str
    function: Callable[[Any], Record]
    argument: Any
    after: str | None = None
    prepare: Callable[[Any, Record], Any] | None = field(default=None, repr=False)


def add_executor_flags(job: argparse.ArgumentParser, positive_int: Callable[[str], int],
                       jobs: bool = True) -> None:
    """--jobs, --executor, --scheduler and --resume of a verb that runs many cases."""
    if jobs:
        job.add_argument("--jobs", type=positive_int, default=None,
                         help="worker processes (default: the available CPUs)")
    job.add_argument("--executor", choices=("auto", "serial", "pool", "dask"), default="auto",
                     help="where cases run: auto (Dask with --scheduler, else the process "
                     "pool for --jobs > 1), serial, pool, or dask (a LocalCluster of --jobs "
                     "workers)")
    job.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                     help="run the cases on an existing Dask cluster")
    job.add_argument("--resume", action="store_true",
                     help="continue an interrupted run from its partial folder "
                     "(.NAME.gaitopt-resume next to the result folder)")


def wants_executor(args: argparse.Namespace) -> bool:
    """Whether a sweep's command line asks for the executor (resume, Dask), not the pool."""
    return bool(args.resume or args.scheduler or args.executor == "dask")


# --------------------------------------------------------------------------- the store
class CaseStore:
    """Finished cases' records, one JSON file each under ``folder/cases``.

    Each file is sealed: it holds, beside the record, a hash of the record's text, its case
    id and the partial run's problem key (:data:`SEAL`). :meth:`get` returns a record only if
    the seal matches, so a file edited by hand (``{"status": "ok"}`` in place of a case's
    record), copied from another case or from another problem's partial run, is not taken
    as finished: the case is computed again, as a torn file's is. Recomputing, not refusing
    the run, because the other cases' records are sound and the one in doubt costs one case;
    :meth:`scan` names the files set aside for the caller to say so.

    Parameters
    ----------
    folder : Path
        The run's partial-work folder (created by :func:`partial_folder`; its manifest's
        key enters the seal).
    """

    def __init__(self, folder: Path):
        self.folder = Path(folder) / CASES
        self.folder.mkdir(parents=True, exist_ok=True)
        try:
            self.key = str(json.loads((Path(folder) / PARTIAL_MANIFEST).read_text())["key"])
        except (OSError, ValueError, KeyError, TypeError):
            self.key = ""

    def _path(self, case_id: str) -> Path:
        return self.folder / f"{case_id}.json"

    def _seal(self, case_id: str, text: str) -> str:
        return hashlib.sha256(json.dumps([self.key, case_id, text]).encode()).hexdigest()

    @staticmethod
    def _text(record: Record) -> str:
        """The record's text (what the seal hashes). A read-back record gives the same text:
        JSON floats round-trip exactly, NaN and infinities as Python's tokens, and the keys
        keep their order (not sorted: the tables print a record's mappings in its order)."""
        return json.dumps(record, default=float, allow_nan=True)

    def _read(self, case_id: str) -> tuple[Record | None, bool]:
        """The record of a finished case (or None), and whether its file was set aside: read
        whole, but its seal does not match its record."""
        try:
            stored = json.loads(self._path(case_id).read_text())
        except (OSError, ValueError):
            return None, False                  # none, or torn: not finished
        record = stored.get(RECORD) if isinstance(stored, dict) else None
        if (not isinstance(record, dict)
                or stored.get(SEAL) != self._seal(case_id, self._text(record))):
            return None, True
        return record, False

    def get(self, case_id: str) -> Record | None:
        """The record of a finished case, or None: no file, a torn or unreadable one (not
        finished), or one whose seal does not match its record."""
        return self._read(case_id)[0]

    def put(self, case_id: str, record: Record) -> None:
        """Write a record atomically (a reader sees the whole file or none), sealed."""
        tmp = self.folder / f".{case_id}.json.tmp"
        text = self._text(record)
        tmp.write_text(f'{{"{SEAL}": "{self._seal(case_id, text)}", "{RECORD}": {text}}}')
        os.replace(tmp, self._path(case_id))

    def scan(self) -> tuple[list[str], list[str]]:
        """The ids of the finished cases (files whose seal matches) and of the files set
        aside (their seal does not: edited, or another case's or run's), each file read
        once; sorted."""
        finished, refused = [], []
        for case_id in sorted(p.stem for p in self.folder.glob("*.json")):
            record, set_aside = self._read(case_id)
            if record is not None:
                finished.append(case_id)
            elif set_aside:
                refused.append(case_id)
        return finished, refused

    def ids(self) -> list[str]:
        """The ids of the finished cases (files whose seal matches)."""
        return self.scan()[0]


def problem_key(*parts: Any) -> str:
    """A hash of what a run computes (its problem mappings): a partial run of another problem
    is never resumed."""
    text = json.dumps([__version__, *parts], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def partial_path(target: Path) -> Path:
    """Where a run writing ``target`` keeps its partial work: ``.NAME.gaitopt-resume/``
    next to the target (hidden, and marked by a manifest as gaitopt's)."""
    target = Path(target)
    return target.parent / f".{target.name}.gaitopt-resume"


def partial_folder(target: Path, key: str, job: str,
                   resume: bool) -> tuple[Path, int, list[str]]:
    """The partial-work folder of a run writing ``target``, the number of cases it already
    holds, and the ids of the case files it set aside (:meth:`CaseStore.scan`).

    Without ``resume`` an earlier partial folder of gaitopt's is started afresh; with it, it
    is continued if it is of the same problem (``key``). A folder there without gaitopt's
    manifest is never touched (:class:`PartialError`).
    """
    folder = partial_path(target)
    manifest = folder / PARTIAL_MANIFEST
    if folder.exists() or folder.is_symlink():
        try:
            mark = json.loads(manifest.read_text())
        except (OSError, ValueError):
            raise PartialError(f"{folder}: exists and is not a gaitopt partial-work folder "
                               "(no readable manifest): move it away") from None
        if resume and mark.get("key") != key:
            raise PartialError(f"{folder}: --resume: the partial run is of another problem "
                               "or gaitopt version (run without --resume to start afresh)")
        if not resume:
            shutil.rmtree(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if not manifest.exists():
        tmp = folder / f".{PARTIAL_MANIFEST}.tmp"
        tmp.write_text(json.dumps({"gaitopt": __version__, "job": job, "key": key,
                                   "target": str(target), "created": time.time()}) + "\n")
        os.replace(tmp, manifest)
    finished, refused = CaseStore(folder).scan()
    return folder, len(finished), refused


def copy_cases(folder: Path, destination: Path) -> None:
    """Copy the case store of a resume folder into the result folder being written (the
    resume folder itself is removed once the result folder is in place).

    The copies are strict JSON, like every result file (:func:`gaitopt.serialize.dumps`: an
    undefined value, NaN, as null). The store itself keeps NaN (``allow_nan``) so that a
    resumed run reads back exactly the records it wrote, a warm start's floats included.
    """
    src = Path(folder) / CASES
    if not src.is_dir():
        return
    out = Path(destination) / CASES
    out.mkdir(parents=True, exist_ok=True)
    store = CaseStore(folder)
    for path in sorted(src.glob("*.json")):
        record = store.get(path.stem)           # (a file set aside is no finished case)
        if record is not None:
            (out / path.name).write_text(dumps(record, indent=None) + "\n")


# --------------------------------------------------------------------------- running
def run_tasks(tasks: list[Task], backend: Backend, store: CaseStore | None = None,
              on_record: Callable[[str, Record, int, int], None] | None = None,
              known: dict[str, Record] | None = None,
              workers: "Workers | None" = None) -> dict[str, Record]:
    """Run the tasks on the backend; skip those the store already holds.

    Parameters
    ----------
    tasks : list of Task
        Ids unique; an ``after`` names a task of the list.
    backend : Backend
    store : CaseStore, optional
        Finished cases are read from it and new ones written to it as they finish.
    on_record : callable, optional
        ``on_record(id, record, done, total)`` as each case is finished (or found finished).
    known : dict, optional
        Records of cases run before (an ``after`` may name them); not returned again.
    workers : Workers, optional
        Workers started before (of this backend), used and left running for the caller to
        close; without them the backend's workers are started here and closed on return.

    Returns
    -------
    dict
        Id -> record, for every task.

    A function that raises gives the record ``{"status": "failed", "error": ...}``; so does a
    case whose worker process died (on the pool) or that killed Dask workers repeatedly,
    marked ``lost`` and not stored (a resumed run tries it again).
    """
    by_id = {t.id: t for t in tasks}
    if len(by_id) != len(tasks):
        raise ValueError("task ids must be unique")
    records: dict[str, Record] = {}
    earlier = dict(known or {})
    total = len(tasks)

    def finished(task_id: str, record: Record, stored: bool = False) -> None:
        records[task_id] = record
        if store is not None and not stored and not record.get("lost"):
            store.put(task_id, record)          # (a lost case is not stored: resume reruns it)
        if on_record is not None:
            on_record(task_id, record, len(records), total)

    if store is not None:
        for t in tasks:
            found = store.get(t.id)
            if found is not None:
                finished(t.id, found, stored=True)
    dependents: dict[str, list[Task]] = {}
    ready: list[Task] = []
    for t in tasks:
        if t.id in records:
            continue
        if t.after is not None and t.after not in records and t.after not in earlier:
            dependents.setdefault(t.after, []).append(t)
        else:
            ready.append(t)

    def argument(t: Task) -> Any:
        if t.after is None or t.prepare is None:
            return t.argument
        return t.prepare(t.argument, records.get(t.after) or earlier[t.after])

    def release(task_id: str) -> None:
        ready.extend(dependents.pop(task_id, []))

    orphans = [t.id for ts in dependents.values() for t in ts
               if t.after not in by_id and t.after not in earlier]
    if orphans:
        raise ValueError(f"tasks after a case that is not given: {orphans[:3]}")
    if backend.kind == "serial":
        while ready:
            t = ready.pop(0)
            finished(t.id, _call(t.function, argument(t)))
            interrupt.check()          # a case an interrupt cut short is no result
            release(t.id)
    else:
        with _executor(backend, workers) as ex:
            pending: dict[Any, str] = {}
            while ready or pending:
                while ready:
                    t = ready.pop(0)
                    pending[ex.submit(t.function, argument(t), t.id)] = t.id
                for handle, record in ex.wait_any(list(pending)):
                    task_id = pending.pop(handle)
                    finished(task_id, record)
                    release(task_id)
    return records


def _call(function: Callable[[Any], Record], argument: Any) -> Record:
    try:
        return function(argument)
    except Exception as exc:            # the case failed: record it, the run goes on
        return failed_record(f"{type(exc).__name__}: {exc}")


def failed_record(error: str, lost: bool = False) -> Record:
    """The record of a case that raised; ``lost``: its worker died (not the case's fault)."""
    record = {"status": "failed", "error": " ".join(error.split()) or "failed",
              "worker": os.getpid()}
    if lost:
        record["lost"] = True
    return record


class _Pool:
    """The process pool behind :func:`run_tasks` (spawned workers ignoring SIGINT)."""

    def __init__(self, jobs: int):
        self.pool = ProcessPoolExecutor(max_workers=jobs,
                                        mp_context=multiprocessing.get_context("spawn"),
                                        initializer=interrupt.ignore_in_worker)

    def submit(self, function, argument, key: str) -> Future:
        return self.pool.submit(_call, function, argument)

    def wait_any(self, handles: list[Future]) -> Iterator[tuple[Future, Record]]:
        done, _ = wait(handles, return_when=FIRST_COMPLETED)
        for f in done:
            try:
                yield f, f.result()
            except Exception as exc:                # the worker process itself died
                yield f, failed_record(f"{type(exc).__name__}: {exc}", lost=True)

    def close(self, error: bool) -> None:
        if error:
            self.pool.shutdown(wait=False, cancel_futures=True)
            interrupt.end_pool_workers()
        else:
            self.pool.shutdown()


class _Dask:
    """A dask.distributed client: to a LocalCluster of our own, or to ``scheduler``."""

    def __init__(self, backend: Backend):
        # (dask and distributed are imported here, not with the module: they take ~1 s, and
        # the CLI imports this module at start for its flags; only Dask runs pay for them)
        self.cluster = None
        self.forked = False
        if backend.scheduler is None:
            forked = LOCAL_CLUSTER_CONFIG[START_METHOD] == "forkserver"
            if forked:
                # The server's imports (~1.5 s of CPU: the start's longest chain) run while
                # this process imports dask and distributed: it starts first, with
                # distributed's default pre-spawn environment, and again below in the rare
                # case that a user's Dask configuration changes that environment.
                guess = worker_environ(default_spawn_environ())
                start_forkserver(guess)
            try:
                import dask

                dask_defaults()
                settings = {**LOCAL_CLUSTER_CONFIG, SPAWN_ENVIRON: worker_environ(
                    dask.config.get(SPAWN_ENVIRON, {}))}
                if forked and (server_environ(settings[SPAWN_ENVIRON])
                               != server_environ(guess)):
                    end_forkserver()             # (the guess's variables set back with it)
                    forked = False
                    forkserver_ended()
                    start_forkserver(settings[SPAWN_ENVIRON])
                    forked = True
                from distributed import Client, LocalCluster

                # (the nannies copy dask's configuration as they are made: their workers,
                # and those they start again after a loss, run with these settings)
                with dask.config.set(settings):
                    self.cluster = LocalCluster(n_workers=backend.jobs, threads_per_worker=1,
                                                processes=True, dashboard_address=None,
                                                silence_logs=logging.ERROR,
                                                preload=list(WORKER_PRELOAD),
                                                scheduler_kwargs=SCHEDULER_HTTP)
                self.client = Client(self.cluster)
            except BaseException:
                if self.cluster is not None:
                    with contextlib.suppress(Exception):
                        self.cluster.close(timeout=5)
                if forked:
                    end_forkserver()
                raise
            self.forked = forked
        else:
            self.client = connect(backend.scheduler)
        self.futures: dict[str, Any] = {}

    def submit(self, function, argument, key: str):
        # a fresh key per submission (pure=False): a rerun is a new task, not a cached one
        return self.client.submit(_call, function, argument, pure=False,
                                  key=f"gaitopt-{key}-{os.urandom(4).hex()}")

    def wait_any(self, handles: list) -> Iterator[tuple[Any, Record]]:
        from distributed import wait as dask_wait

        done, _ = dask_wait(handles, return_when="FIRST_COMPLETED")
        for f in done:
            try:
                yield f, f.result()
            except Exception as exc:   # e.g. KilledWorker: it took down workers repeatedly
                yield f, failed_record(f"{type(exc).__name__}: {exc}", lost=True)

    def close(self, error: bool) -> None:
        with contextlib.suppress(Exception):
            self.client.close(timeout=5)
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close(timeout=5)
            if self.forked:
                self.forked = False            # (counted once, however often closed)
                end_forkserver()


def dask_defaults() -> None:
    """Dask's configuration with distributed's defaults (the nannies' pre-spawn environment
    among them) before distributed is imported: read from its ``distributed.yaml`` as its
    own ``distributed.config`` does on import (which imports all of distributed first)."""
    import dask

    if "distributed" in sys.modules:
        return
    defaults = distributed_defaults()
    if defaults:
        dask.config.update_defaults(defaults)


def distributed_defaults() -> dict[str, Any]:
    """distributed's own defaults (its ``distributed.yaml``), read without importing dask or
    distributed; empty if it is not installed or unreadable. (With libyaml's loader when
    PyYAML has it: 5 ms of CPU against 48 ms for the pure-Python one, on the start's chain.)"""
    import yaml

    spec = importlib.util.find_spec("distributed")
    if spec is None or spec.origin is None:
        return {}                        # (then importing distributed fails, and says so)
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    with contextlib.suppress(OSError, yaml.YAMLError):
        return yaml.load((Path(spec.origin).parent / "distributed.yaml").read_text(),
                         Loader=loader)
    return {}


def default_spawn_environ() -> dict[str, Any]:
    """The nannies' pre-spawn environment as distributed's defaults give it (before a user's
    Dask configuration, which :class:`_Dask` checks once dask is imported).

    (Why a guess, not dask's configuration itself: importing dask first delays the server's
    spawn by 0.11 s of CPU, 0.3-0.5 s at a load average of 9-10, measured with
    benchmarks/profile_forkserver_spawn.py; on a quiet machine the server's imports are the
    longest chain of a start of ~1 s, README "Performance".)"""
    defaults = distributed_defaults()
    with contextlib.suppress(AttributeError, KeyError, TypeError):
        return dict(defaults["distributed"]["nanny"]["pre-spawn-environ"])
    return {}


class _ForkserverUse:
    """Who uses this process's forkserver: how many of gaitopt's LocalClusters are open, and
    whether gaitopt started the server (and with which preload it found the context), so
    that the last cluster's close ends a server gaitopt started and leaves anyone else's;
    and which variables of ``os.environ`` were set, over what (:func:`restore_environ`)."""

    lock = threading.Lock()
    clusters = 0
    started = False
    preload: list[str] | None = None
    ending: threading.Thread | None = None
    reserved = False                 # started by prestart_forkserver, for the next cluster
    # os.environ's variables the starts set: name -> (value before the first, value set)
    environ: dict[str, tuple[str | None, str]] = {}


def start_forkserver(environ: dict[str, Any]) -> None:
    """Start this process's forkserver (:data:`FORKSERVER_PRELOAD`) with the environment
    Dask's nannies give the processes they start (and count one more cluster using it:
    :func:`end_forkserver`).

    Dask's nanny sets its pre-spawn environment (``environ``, with ``PYTHONHASHSEED`` 6640
    unless it names a seed) in this process's ``os.environ`` before it starts each worker
    process; the forkserver, whose environment its workers inherit, is started here the same
    way, before the first nanny. (Dask's own forkserver preload, set as it first uses the
    context, does not apply to a server already running.)"""
    env = server_environ(environ)
    server = multiprocessing.forkserver._forkserver
    with _ForkserverUse.lock:
        if _ForkserverUse.reserved:           # (prestart_forkserver counted this cluster)
            _ForkserverUse.reserved = False
        else:
            _ForkserverUse.clusters += 1
            if _ForkserverUse.clusters == 1:
                _ForkserverUse.preload = list(getattr(server, "_preload_modules",
                                                      ["__main__"]))
        for k, v in {**env, **dict.fromkeys(NANNY_ENVIRON, str(os.getpid()))}.items():
            before, _ = _ForkserverUse.environ.get(k, (os.environ.get(k), v))
            _ForkserverUse.environ[k] = (before, v)
        os.environ.update(env)
        multiprocessing.get_context("forkserver").set_forkserver_preload(
            list(FORKSERVER_PRELOAD))
        before = getattr(server, "_forkserver_pid", 0)
        # (a server being ended by end_forkserver's thread is waited for here, then a new
        # one started: a new pid, which is then gaitopt's to end)
        multiprocessing.forkserver.ensure_running()
        if getattr(server, "_forkserver_pid", 0) != before:
            _ForkserverUse.started = True


def prestart_forkserver() -> None:
    """Start the forkserver of this process's next LocalCluster now, before the job has read
    its problem: its imports (~1.5 s of CPU, the longest chain of a cluster's start) then
    run while this process imports and validates (``gaitopt sweep|optimize --executor
    dask``, :mod:`gaitopt.cli`). The next :class:`_Dask` uses it; if none comes (bad input),
    the server exits with this process."""
    if (LOCAL_CLUSTER_CONFIG[START_METHOD] != "forkserver" or _ForkserverUse.reserved
            or importlib.util.find_spec("distributed") is None):
        return
    start_forkserver(worker_environ(default_spawn_environ()))
    with _ForkserverUse.lock:
        _ForkserverUse.reserved = True


def server_environ(environ: dict[str, Any]) -> dict[str, str]:
    """The environment the forkserver is started with, from the nannies' pre-spawn
    environment (as the nanny sets it: strings, a variable configured as None left out,
    PYTHONHASHSEED 6640 unless given)."""
    env = {k: str(v) for k, v in environ.items() if v is not None}
    if env.get("PYTHONHASHSEED") in (None, "0"):
        env["PYTHONHASHSEED"] = "6640"
    return env


def end_forkserver() -> None:
    """One cluster less on the forkserver; after the last, end the server if gaitopt started
    it (its workers are closed by then, and a worker started again after a loss is spawned:
    ``FORKSERVER_PRELOAD``), so that no idle interpreter of ~90 MB outlives the run in a
    process that goes on (a notebook, a test session, a program calling gaitopt.sweep); the
    next cluster starts a fresh one. The context's preload is set back as it was.

    The standard library has no public way to end it: its ``ForkServer._stop`` (used by its
    own tests) closes the server's alive pipe, on which the server leaves its loop, and
    waits for it. The server's interpreter then shuts down (distributed and CasADi loaded:
    1.5 s measured at a load average of 11), so the wait runs in a thread of its own
    (:func:`forkserver_ended`) and the close of the cluster, which the job waits for, does
    not include it; a server that outlives this process exits as before."""
    server = multiprocessing.forkserver._forkserver
    with _ForkserverUse.lock:
        _ForkserverUse.clusters = max(0, _ForkserverUse.clusters - 1)
        if _ForkserverUse.clusters:
            return
        restore_environ()
        if not _ForkserverUse.started:
            return
        _ForkserverUse.started = False
        stop = getattr(server, "_stop", None)
        if _ForkserverUse.preload is not None:
            server.set_forkserver_preload(_ForkserverUse.preload)
        if stop is None:
            return

        def end() -> None:
            with contextlib.suppress(OSError, ChildProcessError):
                stop()           # (holds the server's lock: a new cluster's start waits)

        _ForkserverUse.ending = threading.Thread(target=end, daemon=True,
                                                 name="gaitopt-forkserver-end")
        _ForkserverUse.ending.start()


def restore_environ() -> None:
    """Set back the variables of ``os.environ`` that :func:`start_forkserver` and the
    clusters' nannies set (the pre-spawn environment: PYTHONHASHSEED, OMP_NUM_THREADS, ...;
    :data:`NANNY_ENVIRON`), each only if it still has the value they set: a library caller's
    environment is as it was after the last cluster, and a variable the caller has set since
    is theirs. (A nanny sets the same values before each worker it starts and never sets
    them back; a nanny of a cluster not gaitopt's sets them again before its next worker.)
    Called with :attr:`_ForkserverUse.lock` held."""
    for k, (before, ours) in _ForkserverUse.environ.items():
        if os.environ.get(k) != ours:
            continue                               # (changed since: not ours to undo)
        if before is None:
            del os.environ[k]
        else:
            os.environ[k] = before
    _ForkserverUse.environ = {}


def forkserver_ended(timeout: float | None = None) -> bool:
    """Wait until the forkserver :func:`end_forkserver` ended has exited and been reaped
    (for tests, and for benchmarks that start their next run on a settled machine)."""
    ending = _ForkserverUse.ending
    if ending is not None:
        ending.join(timeout)
        return not ending.is_alive()
    return True


def worker_environ(environ: dict[str, Any]) -> dict[str, Any]:
    """Dask's pre-spawn environment of worker processes without :data:`UNSET_IN_WORKERS`."""
    return {k: v for k, v in environ.items() if k not in UNSET_IN_WORKERS}


def connect(address: str):
    """A client of the Dask scheduler at ``address``; SchedulerError if it cannot be reached
    within :data:`CONNECT_TIMEOUT` seconds."""
    from distributed import Client

    _probe(address)
    try:
        return Client(address, timeout=f"{CONNECT_TIMEOUT}s")
    except Exception as exc:          # refused, timed out, or not a Dask scheduler at all
        text = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise SchedulerError(f"{address}: --scheduler: no Dask scheduler answered there "
                             f"within {CONNECT_TIMEOUT:g} s ({type(exc).__name__}: "
                             f"{text})") from None


def _probe(address: str) -> None:
    """A plain TCP connection to a ``tcp://HOST:PORT`` scheduler first: a refused or
    unroutable address fails at once (Dask's client retries until its timeout). An address
    without a scheme is Dask's tcp (``HOST:PORT``)."""
    scheme, _, rest = address.partition("://") if "://" in address else ("tcp", "", address)
    if scheme != "tcp" or not rest:
        return                           # other schemes (tls, ucx, inproc): Dask's checks
    host, _, port = rest.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        raise SchedulerError(f"{address}: --scheduler: expected tcp://HOST:PORT "
                             f"(or HOST:PORT)") from None
    try:
        with socket.create_connection((host.strip("[]"), number), timeout=CONNECT_TIMEOUT):
            pass
    except OSError as exc:
        raise SchedulerError(f"{address}: --scheduler: cannot reach a Dask scheduler there "
                             f"({exc.strerror or type(exc).__name__})") from None


class Workers:
    """A backend's workers, started in a thread as this is made (module docstring).

    Parameters
    ----------
    backend : Backend
        Serial: no workers (nothing starts; :meth:`executor` is None).

    Use as a context manager around a job's preparation and its :func:`run_tasks` calls
    (``workers=``): on leaving it the workers are closed and waited for, at once and
    without a graceful drain if an exception (an interrupt) ends the block.
    """

    def __init__(self, backend: Backend):
        self.backend = backend
        self._executor: _Pool | _Dask | None = None
        self._failure: BaseException | None = None
        self._closing: threading.Thread | None = None
        self._starting: threading.Thread | None = None
        self._closed = False
        if backend.kind != "serial":
            self._starting = threading.Thread(target=self._start, daemon=True,
                                              name="gaitopt-workers-start")
            self._starting.start()

    def _start(self) -> None:
        try:
            self._executor = _Pool(self.backend.jobs) if self.backend.kind == "pool" \
                else _Dask(self.backend)
        except BaseException as exc:            # raised where the workers are first used
            self._failure = exc

    def executor(self) -> "_Pool | _Dask | None":
        """The started executor (waiting for its start); its start's error raised here."""
        if self._starting is not None:
            self._starting.join()
        if self._failure is not None:
            raise self._failure
        if self._closing is not None or self._closed:
            raise RuntimeError("the workers were released: no more cases can run")
        return self._executor

    def release(self) -> None:
        """No more cases: close the workers in a thread (wait with :meth:`close`)."""
        if self._closing is not None or self._starting is None:
            return
        self._starting.join()
        if self._executor is None:
            return
        ex = self._executor
        self._closing = threading.Thread(target=ex.close, args=(False,), daemon=True,
                                         name="gaitopt-workers-close")
        self._closing.start()

    def close(self, error: bool = False) -> None:
        """Close the workers (``error``: at once, ending a pool's processes) and wait."""
        if self._starting is not None:
            self._starting.join()
        if self._closing is None and self._executor is not None:
            self._executor.close(error)
        elif self._closing is not None:
            self._closing.join()
        self._executor, self._starting, self._closed = None, None, True

    def __enter__(self) -> "Workers":
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            self.close()
        else:
            with interrupt.shielded():
                self.close(error=True)


@contextlib.contextmanager
def _executor(backend: Backend, workers: Workers | None = None):
    """The executor of ``workers`` (left running), or one started and closed here."""
    if workers is not None:
        if workers.backend != backend:
            raise ValueError(f"workers of {workers.backend}, not of {backend}")
        yield workers.executor()
        return
    ex = _Pool(backend.jobs) if backend.kind == "pool" else _Dask(backend)
    try:
        yield ex
    except BaseException:
        with interrupt.shielded():
            ex.close(error=True)
        raise
    ex.close(error=False)


