"""The standard library's forkserver started as a fork of this process, not afresh.

Why. gaitopt's Dask LocalCluster has its worker processes forked by the standard library's
forkserver (:mod:`gaitopt.parallel`). The standard library starts that server as a fresh
interpreter, which then imports its preload (``distributed`` and ``gaitopt.cases``: ~1.3 s
of CPU on this machine): the longest chain of the cluster's start, while the process pool's
spawned workers import only what a case needs (``gaitopt.sweep``, ~0.8 s) and run their
first case. A job that starts a cluster has imported ``gaitopt.cases`` already (and loaded
its compiled functions, built its robots): forked from the job, the server has only
``distributed`` left to import (~0.4 s), and does so while the job imports it too; the
workers it forks inherit the job's loaded libraries and caches.

When (:func:`can_fork`). A fork copies one thread; a lock another thread held at that
moment stays held in the child for ever. So the server is forked only from the main thread
of a process that runs no other Python thread, except the idle thread of ``distributed``'s
offload executor (a job that ran a LocalCluster before keeps one: the scheduler computes
in it; the child gets an executor of its own, :func:`_serve`). Native threads of OpenBLAS
(numpy's and scipy's keep one each) are stopped and started again by OpenBLAS's own
fork handlers, as for every ``multiprocessing`` "fork" on Linux (numpy's keeps this
process's thread count in the workers, as the pool's spawned workers have it, and so does
CasADi's; a job that has run IPOPT, whose MUMPS threads it, gets the fresh server:
:func:`_ipopt_loaded`). CPython 3.12 deprecates
forking a process with more than one native thread, so there, and wherever the standard
library's ``forkserver.main`` is not the one this module calls (3.13 added a handshake) or
``os.fork`` is missing, :func:`can_fork` is False and the server is the standard library's
fresh interpreter, as before.

What the child does before it serves (what ``exec`` would have given the fresh
interpreter): it closes this process's end of the "alive" pipe (the server leaves when the
last client's end closes), sets the signals this process catches back to their defaults
(``gaitopt.interrupt``'s handlers are the job's, not the workers'; ignored ones stay ignored,
as across ``exec``), and leaves by ``os._exit``: it never returns into the job's code and
never runs the job's ``atexit`` handlers or finalizers (a job's temporary folders).
"""

from __future__ import annotations

import inspect
import multiprocessing.forkserver
import os
import signal
import socket
import sys
import threading
import traceback
from concurrent.futures import ThreadPoolExecutor
from multiprocessing import connection, resource_tracker, util

# The parameters of the standard library's forkserver.main that _serve calls (3.10-3.12).
SERVER_MAIN = ("listener_fd", "alive_r", "preload", "main_path", "sys_path")


def can_fork() -> bool:
    """Whether the forkserver may be forked from this process now (module docstring)."""
    if not hasattr(os, "fork") or sys.version_info >= (3, 12):
        return False
    try:
        names = tuple(inspect.signature(multiprocessing.forkserver.main).parameters)
    except (TypeError, ValueError):
        return False
    if names != SERVER_MAIN or threading.current_thread() is not threading.main_thread():
        return False
    if _ipopt_loaded():
        return False
    idle = _idle_offload_threads()
    return all(t is threading.main_thread() or t in idle for t in threading.enumerate())


def _ipopt_loaded() -> bool:
    """Whether IPOPT (with its MUMPS) is loaded here (True when that cannot be read: not
    Linux). MUMPS runs CasADi's OpenBLAS, which takes its thread count from the environment
    as it loads (CasADi loads it with its first linear solver, a simulation's too): forked
    once IPOPT has run here, workers would solve with the job's thread per core instead of
    Dask's ``OPENBLAS_NUM_THREADS=1``, which changes MUMPS's round-off, IPOPT's path and
    its CPU time (README, the 16-link cold start). A simulation's small QR solves were
    measured alike either way (Fig. 8: every forked run's table the serial one's)."""
    try:
        with open("/proc/self/maps") as maps:
            return any("libcoinmumps" in line or "libipopt" in line for line in maps)
    except OSError:
        return True


def _idle_offload_threads() -> set[threading.Thread]:
    """The threads of distributed's offload executor if all are idle (none when it has work
    queued or running); empty if distributed is not imported."""
    executor = getattr(sys.modules.get("distributed.utils"), "_offload_executor", None)
    threads = set(getattr(executor, "_threads", ()))
    queue = getattr(executor, "_work_queue", None)
    tokens = getattr(getattr(executor, "_idle_semaphore", None), "_value", -1)
    if not threads or queue is None or not queue.empty() or tokens < len(threads):
        return set()                       # (a thread that is idle has released its token)
    return threads


def start(server: multiprocessing.forkserver.ForkServer) -> None:
    """Fork ``server``'s process from this one and register it with ``server`` as the
    standard library's ``ensure_running`` does with the interpreter it starts (its listener,
    its alive pipe, its pid), so that the context's processes are forked by it and its
    ``_stop`` ends it. Call only when :func:`can_fork` (no server running)."""
    resource_tracker.ensure_running()     # (as ensure_running does first)
    preload = list(server._preload_modules)
    address = connection.arbitrary_address("AF_UNIX")
    with socket.socket(socket.AF_UNIX) as listener:
        listener.bind(address)
        if not util.is_abstract_socket_namespace(address):
            os.chmod(address, 0o600)
        listener.listen()
        alive_r, alive_w = os.pipe()
        util._flush_std_streams()         # (else the child's copy of a buffer prints twice)
        try:
            pid = os.fork()
        except BaseException:
            os.close(alive_r)
            os.close(alive_w)
            raise
        if pid == 0:
            _serve(listener.fileno(), alive_r, alive_w, preload)   # (never returns)
        os.close(alive_r)
    with server._lock:
        server._forkserver_address = address
        server._forkserver_alive_fd = alive_w
        server._forkserver_pid = pid


def _serve(listener_fd: int, alive_r: int, alive_w: int, preload: list[str]) -> None:
    """The forked child: a fresh interpreter's signals, then the standard library's server
    loop, then ``os._exit`` (0 when the last client has gone)."""
    code = 1
    try:
        os.close(alive_w)
        for sig in signal.valid_signals():
            with_handler = callable(signal.getsignal(sig))
            if with_handler and sig != signal.SIGINT:
                signal.signal(sig, signal.SIG_DFL)
        if callable(signal.getsignal(signal.SIGINT)):
            signal.signal(signal.SIGINT, signal.default_int_handler)
        utils = sys.modules.get("distributed.utils")
        old = getattr(utils, "_offload_executor", None)
        if old is not None:               # (the parent's thread is not in the child)
            utils._offload_executor = ThreadPoolExecutor(
                max_workers=getattr(old, "_max_workers", 1),
                thread_name_prefix=getattr(old, "_thread_name_prefix", "Dask-Offload"))
        multiprocessing.forkserver.main(listener_fd, alive_r, preload)
        code = 0
    except SystemExit as exc:             # the server's way out: no client left
        code = exc.code if isinstance(exc.code, int) else 0
    except BaseException:
        traceback.print_exc()
        sys.stderr.flush()
    finally:
        os._exit(code)
