"""Ending a job on SIGINT or SIGTERM: at once, in one line, with nothing half-written.

gaitopt's jobs spend their time in C (CVODES, IPOPT, compiled right-hand sides, gcc). A Python
signal handler runs only between bytecodes: when control comes back to Python, or when CasADi
polls for signals from inside its solvers (it does, from IPOPT's and the integrators' loops).
An exception the handler raises inside such a poll is not propagated as it was raised: IPOPT
turns it into ``NonIpopt_Exception_Thrown`` (and CasADi prints a warning), CVODES into
``CV_RHSFUNC_FAIL`` ("integration failed"), and SWIG's argument conversion into a
``NotImplementedError: Wrong number or type of arguments`` -- what an interrupted
``gaitopt simulate`` used to print. So:

- the handler records the first signal, ends the job's child processes (gcc and its passes,
  ffmpeg, sweep workers: :func:`end_children`) and, in plain Python code, raises
  :class:`Interrupted` at once;
- calls into CasADi's solvers run :func:`deferred`: there the handler only records, the solver
  is stopped by its own means (IPOPT's iteration callback asks it to stop, see
  :func:`requested`; a simulation runs in short chunks) and the block raises Interrupted
  when it ends, replacing whatever error the solver reported;
- the record persists, so :func:`check` and the command line turn any error an interrupt
  caused into Interrupted; later signals add nothing (a second Ctrl-C cannot cut short the
  cleanup of the first);
- cleanup runs :func:`shielded` (never raises), and a job whose results are in place calls
  :func:`job_complete`: a signal after that is too late to undo anything and is ignored.

Some work no signal reaches: a thread pool building symbolic derivatives (seconds of C++)
before starting gcc on them, which the interpreter waits for on its way out. For a program
(``handled(deadline=...)``) a watchdog thread therefore starts with the first signal: it
keeps ending child processes, and if the process still runs at the deadline it runs the
cleanups registered with :func:`on_abort` (the scratch folders), prints the notice and ends
the process. Normally the process has long exited by then (0.1-0.6 s measured).

Only the main thread of the process that called :func:`handled` is concerned; worker
processes ignore SIGINT (:func:`ignore_in_worker`) and are ended by their parent.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
import warnings
from dataclasses import dataclass, field
from typing import Callable, Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)
WATCH_PERIOD = 0.05      # s between the watchdog's rounds of ending child processes
RESEND_PERIOD = 0.005    # s between the sends of a signal whose Interrupted was swallowed


class Interrupted(KeyboardInterrupt):
    """The job was interrupted by ``signum``; the process exits with ``128 + signum``."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """The shell's convention: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum


@dataclass
class _State:
    received: int | None = None    # the first signal of this job
    depth: int = 0                 # nesting of deferred/shielded blocks
    complete: bool = False         # results in place: later signals change nothing
    notice: str | None = None      # the program's one line, printed once
    deadline: float | None = None  # s after the signal for the watchdog to end the process
    aborts: list[Callable[[], None]] = field(default_factory=list)
    lost: bool = False             # the signal's Interrupted was swallowed: raise it again
    lock: threading.RLock = field(default_factory=threading.RLock)   # notice, aborts


_state = _State()


def _in_importlib(frame) -> bool:
    """Whether ``frame`` is one of importlib's own (frozen or not): an exception raised there
    can be lost or leave a file open. Seen at random moments of a job's first second
    (tests/test_interrupt.py): raised in a module lock's weakref callback, it was printed as
    "Exception ignored" and swallowed; raised between importlib's opening a module's file
    and its ``with`` block, it left the file to the collector (a ResourceWarning). The
    module code an import runs is not importlib's frame: a signal is raised there as
    anywhere."""
    return frame is not None and frame.f_globals.get("__name__", "").startswith("importlib.")


def _unraisable(unraisable) -> None:
    """``sys.unraisablehook`` while :func:`handled`: an :class:`Interrupted` raised where
    Python ignores exceptions (a weakref callback or a ``__del__`` run by the garbage
    collector: seen in matplotlib's ``TransformNode`` callbacks at random moments of a job,
    tests/test_interrupt.py) would be printed as "Exception ignored in" with a traceback and
    lost. It is not printed; the same signal is sent again a moment later, and raised where
    the program runs (:func:`_handler`). Anything else goes to the previous hook."""
    if isinstance(unraisable.exc_value, Interrupted) and not _state.complete:
        _state.lost = True
        threading.Thread(target=_send_again, args=(unraisable.exc_value.signum,), daemon=True,
                         name="gaitopt-resend").start()
        return
    _previous_unraisable(unraisable)


def _send_again(signum: int) -> None:
    """The swallowed signal sent again every :data:`RESEND_PERIOD` until the handler has
    raised it. Not once: a send can land while this hook still runs (starting this thread
    can take longer than the period on a loaded machine), and an exception raised in the
    hook is lost as well ("Exception ignored in sys.unraisablehook"): the handler then
    leaves it for the next send (:func:`_in_hook`). It stops when the block that handles
    signals has ended too (:func:`handled` clears ``lost``; its handler is no longer this
    module's): the caller's own handler would get a signal every period."""
    while True:
        time.sleep(RESEND_PERIOD)
        if not _state.lost or _state.complete or signal.getsignal(signum) is not _handler:
            return
        os.kill(os.getpid(), signum)


def _in_hook(frame) -> bool:
    """Whether ``frame`` runs inside :func:`_unraisable` (or what it calls)."""
    while frame is not None:
        if frame.f_code is _unraisable.__code__:
            return True
        frame = frame.f_back
    return False


_previous_unraisable = sys.unraisablehook


def _handler(signum: int, frame) -> None:
    if _state.lost and not _state.complete:
        # the first signal's Interrupted was swallowed (_unraisable): raise it here instead,
        # unless here is the hook itself (it would be swallowed again: the next send)
        if _in_hook(frame):
            return
        _state.lost = False
        if _state.depth == 0:
            raise Interrupted(_state.received or signum)
        return                     # (a deferred block raises it at its end)
    if _state.received is not None or _state.complete:
        return                     # the first signal is being handled, or too late
    if _state.depth == 0 and _in_importlib(frame):
        # not raised inside importlib: the same signal again, a moment later, outside it
        threading.Timer(RESEND_PERIOD, os.kill, (os.getpid(), signum)).start()
        return
    _state.received = signum
    # the Interrupted may leave a file open (raised between its open and its with, in
    # pathlib or an import's tokenize): freed while the exception unwinds, before the job's
    # one line, it would print a ResourceWarning; the OS closes it at exit
    warnings.simplefilter("ignore", ResourceWarning)
    end_children()
    if _state.deadline is not None:
        threading.Thread(target=_watch, args=(signum, _state.deadline), daemon=True,
                         name="gaitopt-interrupt").start()
    if _state.depth == 0:
        raise Interrupted(signum)


@contextlib.contextmanager
def handled(final: bool = False, notice: str | None = None,
            deadline: float | None = None) -> Iterator[None]:
    """Handle SIGINT and SIGTERM as this module describes, for the duration of the block.

    Parameters
    ----------
    final : bool
        The process ends with the block: leave both signals ignored after it instead of
        restoring the previous handlers (a signal during the interpreter's exit would
        otherwise kill it by the default action or raise KeyboardInterrupt in an exit hook).
    notice : str, optional
        The line :func:`notify` prints (once).
    deadline : float, optional
        Seconds after the signal at which the watchdog ends the process (see the module
        docstring); None: no watchdog (a library caller keeps its process).

    A no-op outside the main thread (signal handlers can be set only there).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    global _previous_unraisable
    previous = {s: signal.signal(s, _handler) for s in SIGNALS}
    hook, _previous_unraisable = sys.unraisablehook, sys.unraisablehook
    sys.unraisablehook = _unraisable
    saved = (_state.received, _state.depth, _state.complete, _state.notice, _state.deadline)
    # the handler's ResourceWarning filter undone after (and cli.main's "default" one): the
    # warnings module has no public call that removes one entry, only catch_warnings' restore
    # of the whole list, so a filter something else adds within the block goes too
    filters = warnings.catch_warnings()
    filters.__enter__()
    _state.received, _state.depth, _state.complete = None, 0, False
    _state.notice, _state.deadline, _state.lost = notice, deadline, False
    try:
        yield
    finally:
        _state.lost = False        # (no more sends: _send_again)
        sys.unraisablehook = hook
        if final:                  # (the state stays: a watchdog may still read it)
            for s in SIGNALS:
                signal.signal(s, signal.SIG_IGN)
        else:
            for s, h in previous.items():
                signal.signal(s, h)
            (_state.received, _state.depth, _state.complete, _state.notice,
             _state.deadline) = saved
            filters.__exit__(None, None, None)


def received() -> int | None:
    """The signal that interrupted the job, if any (None after :func:`job_complete`)."""
    return None if _state.complete else _state.received


def requested() -> bool:
    """Whether a solver should stop now (for callbacks polled from C)."""
    return received() is not None


def check() -> None:
    """Raise :class:`Interrupted` if the job was interrupted."""
    if received() is not None:
        raise Interrupted(_state.received)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """A block in which a signal is only recorded; Interrupted is raised when it ends.

    For calls into CasADi's solvers, which must be stopped through their own means, and for
    steps that must not be cut in two (creating a scratch folder and registering it). An
    exception raised inside the block after a signal is replaced by Interrupted."""
    _state.depth += 1
    try:
        yield
    finally:
        _state.depth -= 1
        if _state.depth == 0:
            check()


@contextlib.contextmanager
def shielded() -> Iterator[None]:
    """A block a signal cannot interrupt (recorded for later, never raised here): cleanup."""
    _state.depth += 1
    try:
        yield
    finally:
        _state.depth -= 1


@contextlib.contextmanager
def on_abort(cleanup: Callable[[], None]) -> Iterator[None]:
    """Register ``cleanup`` for the watchdog to run before it ends a stuck process.

    It may run in the watchdog's thread while the main thread runs it too: it must be
    idempotent and take a lock of its own."""
    with _state.lock:
        _state.aborts.append(cleanup)
    try:
        yield
    finally:
        with _state.lock:
            _state.aborts.remove(cleanup)


def job_complete() -> None:
    """The job's results are in place: from now on a signal is ignored."""
    _state.complete = True


def notify() -> None:
    """Print the program's notice (``handled(notice=...)``) on stderr, once."""
    with _state.lock:
        if _state.notice is not None:
            print(_state.notice, file=sys.stderr, flush=True)
            _state.notice = None


def _watch(signum: int, deadline: float) -> None:
    """The watchdog (see the module docstring)."""
    end = time.monotonic() + deadline
    while time.monotonic() < end:
        end_children()
        time.sleep(WATCH_PERIOD)
    if _state.complete:
        return
    with _state.lock:                  # the main thread may be cleaning up meanwhile
        for cleanup in list(_state.aborts):
            with contextlib.suppress(Exception):
                cleanup()
        end_children()
        notify()
        with contextlib.suppress(Exception):
            sys.stdout.flush()
        os._exit(128 + signum)


def end_children() -> None:
    """Send SIGTERM to every descendant process, multiprocessing's resource tracker excepted
    (it must outlive the workers to release their semaphores, and exits after them).

    A child may be waited for by a thread the interrupt cannot reach (gcc started by a
    compile thread), and a compiler's own passes (cc1, as) outlive a killed driver. Linux
    only (``/proc``); elsewhere a no-op."""
    for pid in descendants(os.getpid()):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                if b"resource_tracker" in fh.read():
                    continue
            os.kill(pid, signal.SIGTERM)
        except OSError:            # gone meanwhile
            pass


def descendants(pid: int) -> list[int]:
    """The processes descended from ``pid`` (children first), from ``/proc``; empty where
    there is none."""
    found: list[int] = []
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return found
    for task in tasks:
        try:
            with open(f"/proc/{pid}/task/{task}/children") as fh:
                children = [int(c) for c in fh.read().split()]
        except OSError:
            continue
        for child in children:
            found += [child, *descendants(child)]
    return found


def ignore_in_worker() -> None:
    """Initializer of worker processes: SIGINT (a terminal's Ctrl-C reaches the whole
    process group) is ignored; the parent ends its workers itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def end_pool_workers(grace: float = 1.0) -> None:
    """Terminate this process's ``multiprocessing`` children; kill those alive after
    ``grace`` seconds; reap them all."""
    workers = multiprocessing.active_children()
    for worker in workers:
        worker.terminate()
    for worker in workers:
        worker.join(grace)
        if worker.is_alive():
            worker.kill()
            worker.join()
