"""SIGINT and SIGTERM at random moments of simulate, optimize and sweep, and two runs into one
target at once (issue 8, section 3), each a real ``gaitopt`` process.

The rule for an interrupted run: it exits within 2 s of the signal with exit code 130
(SIGINT) or 143 (SIGTERM) and the single stderr line ``gaitopt: interrupted``; the earlier
result in its output folder is byte-identical; nothing else is left beside it (no hidden
scratch folder, no lock file); and every process it started (sweep workers, the
``multiprocessing`` resource tracker, gcc) is gone. A signal that comes once the new result
is in place is too late to undo it: the run then exits as if it had not come, with the new
result complete (counted as "completed"; most tries must be real interrupts).

Moments: 7 of each job's 10 tries are uniform over the job's running time (fixed seed), 3
come the moment its scratch folder holds its first result file (while writing). SIGINT and
SIGTERM alternate. The tries of simulate and optimize run in two lanes at once, each with its
own output folder and earlier result (a sweep, with two worker processes, in one); optimize's
second lane runs with ``--no-animation``, so that its tries fall on the rest of the run. Tiny
problems (1 s simulations, K = 10) keep each run to a few seconds; the file took 3.5 min on
the shared 2 cores at a load average of 4.7 (README, Tests).
"""

from __future__ import annotations

import hashlib
import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

import gaitopt
from gaitopt.codegen.cache import cache_dir
from gaitopt.interrupt import descendants
from gaitopt.optimize.driver import build_nlp
from gaitopt.problem import load_problem
from gaitopt.sweep import simulator_for

from .conftest import PROBLEMS, short_fig5

# One worker runs these one after another (pytest-xdist's loadgroup), together with the
# 200-case sweep of tests/test_studies.py: each keeps two gaitopt processes busy on its own,
# and the 2 s exit rule is about gaitopt, not about how many of them a scheduler put side by
# side on 2 cores.
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("two_processes")]

SEED = 8
TRIES = 10            # per job
WRITING_TRIES = 3     # of which timed at the first result file in the scratch folder
LANES = 2
EXIT_WITHIN = 2.0     # s from the signal to the process's exit (the requirement)
CHILD_GRACE = 1.0     # s after the exit for a child to be gone (the tracker reads EOF)
MANIFEST = ".gaitopt-result.json"
SIGNALS = (signal.SIGINT, signal.SIGTERM)
POLL = 0.02           # s between two looks at a running child (its children, its scratch)


# --------------------------------------------------------------------------- processes
def gaitopt_env() -> dict[str, str]:
    """The environment of a child ``gaitopt``: the package under test first on its path."""
    path = [str(Path(gaitopt.__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in path if p),
            "MPLBACKEND": "Agg"}


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped by init, does not)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def survivors(children: set[int]) -> list[int]:
    """The processes of ``children`` still alive ``CHILD_GRACE`` after their parent ended."""
    deadline = time.monotonic() + CHILD_GRACE
    while any(alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    return sorted(c for c in children if alive(c))


def compiled_entries() -> set[str]:
    """The names in the compile cache the children use (they inherit this environment's
    ``GAITOPT_CACHE``): a run that adds one has compiled."""
    try:
        return {p.name for p in cache_dir().iterdir()}
    except OSError:
        return set()


def snapshot(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def writing(parent: Path, name: str) -> bool:
    """Whether a scratch folder of target ``name`` holds a result file yet."""
    for entry in parent.glob(f".{name}.gaitopt-partial-*"):
        try:
            if any(p.name != MANIFEST for p in entry.iterdir()):
                return True
        except OSError:
            pass
    return False


@dataclass
class Run:
    """One finished ``gaitopt`` process and what was seen of it."""

    code: int
    stdout: str
    stderr: str
    exit_after_signal: float | None = None      # s, None if no signal was sent
    children: set[int] = field(default_factory=set)


def run(argv: list[str], cwd: Path, signum: int | None = None,
        when: float | None = None, on_write: tuple[Path, str] | None = None,
        on_child: bool = False, env: dict[str, str] | None = None) -> Run:
    """Run gaitopt, sending ``signum`` after ``when`` seconds or, with ``on_write``, once the
    target's scratch folder holds a file, or with ``on_child`` once it has a child process
    (at ``when`` at the latest); record its children."""
    proc = subprocess.Popen([sys.executable, "-m", "gaitopt.cli", *argv], cwd=cwd,
                            env={**gaitopt_env(), **(env or {})}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    streams: dict[str, str] = {}                    # read as it runs: pipes never fill up
    readers = [threading.Thread(target=lambda k=k, s=s: streams.__setitem__(k, s.read()))
               for k, s in (("out", proc.stdout), ("err", proc.stderr))]
    for r in readers:
        r.start()
    children: set[int] = set()
    start, sent = time.monotonic(), None
    while proc.poll() is None:
        children |= set(descendants(proc.pid))
        now = time.monotonic() - start
        due = signum is not None and sent is None and (
            (when is not None and now >= when) or (on_write is not None and writing(*on_write))
            or (on_child and bool(children)))
        if due:
            proc.send_signal(signum)
            sent = time.monotonic()
        if sent is not None and time.monotonic() - sent > 30:
            proc.kill()
        time.sleep(POLL)
    ended = time.monotonic()
    for r in readers:
        r.join()
    return Run(proc.returncode, streams["out"], streams["err"],
               None if sent is None else ended - sent, children)


# --------------------------------------------------------------------------- the jobs
def tiny_problems(folder: Path) -> dict[str, list[str]]:
    """Each job's command line on a tiny problem written into ``folder`` (robots absolute)."""
    sim = short_fig5()
    sweep = {**sim, "sweep": {"gait.angle_of_attack": [0.0, 0.1, 0.2, 0.3]}}
    opt = yaml.safe_load((PROBLEMS / "max_speed.yaml").read_text())
    opt["robot"] = str(PROBLEMS / opt["robot"])
    opt["optimize"]["transcription"] = {"intervals": 10, "substeps": 1}
    opt["optimize"]["verification"] = {"settle_cycles": 3, "grid_per_interval": 4}
    argv = {}
    for job, raw, extra in (("simulate", sim, []), ("sweep", sweep, ["--jobs", "2"]),
                            ("optimize", opt, [])):
        raw = {**raw, "name": f"tiny_{job}"}
        (folder / f"{job}.yaml").write_text(yaml.safe_dump(raw))
        argv[job] = [job, f"{job}.yaml", "--quiet", *extra]
    return argv


def compile_for(problem_file: Path, optimize: bool) -> None:
    """Load, or compile into the shared compile cache, what a run of the problem needs (the
    simulation's right-hand side and outputs; with ``optimize`` the stage derivatives too),
    here in the test's process.

    Why: a lane's first run times the job for the random moments, and a run that compiles is
    no warm run (:meth:`Lane.prepare`), so it ran again: on the suite's cold cache, where
    these tests start first, one whole extra run per job (~4 s of CPU for simulate, ~10 s
    for optimize, measured). Compiling here costs what that first run's compile cost, and a
    warm cache only loading the libraries (~1 s). The same keys: the cache is keyed by the
    functions' structure, whichever process builds them."""
    problem = load_problem(problem_file)
    simulator_for(problem)
    if optimize:
        build_nlp(problem)[0].interval_derivatives()


@dataclass
class Lane:
    """One output folder with an earlier result, and the tries run into it."""

    folder: Path
    argv: list[str]
    duration: float = 0.0
    baseline_code: int = 0
    earlier: dict[str, str] = field(default_factory=dict)
    entries: set[str] = field(default_factory=set)
    failures: list[str] = field(default_factory=list)
    interrupted: int = 0
    completed: int = 0

    def out(self) -> list[str]:
        return [*self.argv, "--out", "out"]

    def prepare(self) -> bool:
        """The earlier result, and the job's running time; whether that run compiled (the
        compile cache gained an entry while it ran, a cold cache's first run for this shape,
        or another test's compile beside it). A compiling run's time is no warm run's: it
        would put most random moments after a warm try has already finished, so the caller
        prepares again. (One lane's first run warms the cache for all: they share it.)"""
        before = compiled_entries()
        start = time.monotonic()
        first = run(self.out(), self.folder)
        self.duration = time.monotonic() - start
        assert first.code in (0, 1), first.stderr            # (optimize: 1 = not verified)
        self.baseline_code = first.code
        self.earlier = snapshot(self.folder / "out")
        self.entries = {p.name for p in self.folder.iterdir()}
        return compiled_entries() != before

    def attempt(self, i: int, signum: int, when: float, on_write: bool) -> None:
        res = run(self.out(), self.folder, signum, when,
                  (self.folder, "out") if on_write else None)
        what = (f"try {i} ({signal.Signals(signum).name} "
                + ("while writing" if on_write else f"at {when:.2f} s") + ")")
        left = survivors(res.children)
        debris = sorted({p.name for p in self.folder.iterdir()} - self.entries)
        problems = []
        if res.code == 128 + signum:
            self.interrupted += 1
            if res.stderr.strip().splitlines() != ["gaitopt: interrupted"]:
                problems.append(f"stderr {res.stderr[-1500:]!r}")
            if res.stdout:
                problems.append(f"stdout {res.stdout!r}")
            if res.exit_after_signal is not None and res.exit_after_signal > EXIT_WITHIN:
                problems.append(f"exited {res.exit_after_signal:.2f} s after the signal")
            if snapshot(self.folder / "out") != self.earlier:
                problems.append("the earlier result changed")
        elif res.code == self.baseline_code:               # the result was in place first
            self.completed += 1
            now = snapshot(self.folder / "out")
            if set(now) != set(self.earlier):
                problems.append(f"incomplete new result: {sorted(set(self.earlier) ^ set(now))}")
            self.earlier = now
        else:
            problems.append(f"exit code {res.code}, stderr {res.stderr[-1500:]!r}")
        if debris:
            problems.append(f"left {debris}")
        if left:
            problems.append(f"processes alive after exit: {left}")
        if problems:
            self.failures.append(f"{what}: " + "; ".join(problems))


@pytest.mark.parametrize("job", ["simulate", "optimize", "sweep"])
def test_interrupts_at_random_moments_are_clean(job, tmp_path):
    argv = tiny_problems(tmp_path)[job]
    lanes = []
    for k in range(1 if job == "sweep" else LANES):      # (a sweep has its own 2 workers)
        folder = tmp_path / f"lane{k}"
        folder.mkdir()
        (folder / f"{job}.yaml").write_bytes((tmp_path / f"{job}.yaml").read_bytes())
        # optimize's second lane without race.gif (--no-animation): the first lane's tries
        # still fall on drawing it, the second's on the rest of the run, at half the cost
        lanes.append(Lane(folder, argv + (["--no-animation"] if job == "optimize" and k
                                          else [])))
    rng = random.Random(f"{SEED}-{job}")
    # (a sweep's cases are simulate's problem with another angle of attack: the same shape)
    compile_for(tmp_path / ("optimize.yaml" if job == "optimize" else "simulate.yaml"),
                optimize=job == "optimize")
    if lanes[0].prepare():          # it compiled all the same (another test's new entry
        lanes[0].prepare()          # beside it): again, warm
    threads = [threading.Thread(target=lane.prepare) for lane in lanes[1:]]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    plan = []
    for i in range(TRIES):
        k, j = divmod(i, len(lanes))                       # k-th try of lane j
        lane, signum = lanes[j], SIGNALS[(k + j) % 2]      # alternating in every lane
        on_write = i >= TRIES - WRITING_TRIES
        when = lane.duration if on_write else rng.uniform(0.2, lane.duration)
        plan.append((lane, i, signum, when, on_write))

    def work(lane: Lane) -> None:
        for entry in plan:
            if entry[0] is lane:
                lane.attempt(*entry[1:])

    threads = [threading.Thread(target=work, args=(lane,)) for lane in lanes]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    failures = [f for lane in lanes for f in lane.failures]
    assert not failures, "\n".join(failures)
    interrupted = sum(lane.interrupted for lane in lanes)
    assert interrupted >= TRIES - 3, (f"only {interrupted} of {TRIES} tries were interrupted "
                                      "(the others completed first): the test tested little")


def test_two_runs_into_one_target_at_once(tmp_path):
    """Two identical sweeps into one --out at the same time (one crashed with ENOTEMPTY on
    main): one wins; the other says so in one line, exit 2, before doing any work; the
    target holds the winner's complete result, and nothing else is left."""
    argv = [*tiny_problems(tmp_path)["sweep"], "--out", "out"]
    before = {p.name for p in tmp_path.iterdir()}
    runs: list[Run] = []
    threads = [threading.Thread(target=lambda: runs.append(run(argv, tmp_path)))
               for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    runs.sort(key=lambda r: r.code)
    assert [r.code for r in runs] == [0, 2], [r.stderr for r in runs]
    lines = runs[1].stderr.strip().splitlines()
    assert len(lines) == 1 and "another gaitopt run (pid" in lines[0], lines
    assert not runs[1].stdout and not runs[1].children      # refused before any work
    assert {p.name for p in tmp_path.iterdir()} - before == {"out"}
    assert {"sweep.csv", "sweep.json", "sweep.png", MANIFEST} <= {
        p.name for p in (tmp_path / "out").iterdir()}
    assert not survivors(runs[0].children | runs[1].children)


@pytest.fixture(scope="module")
def rhs_only_cache(tmp_path_factory) -> Path:
    """A compile cache holding the simulation's right-hand side only (a simulation filled
    it): the optimiser's per-interval derivatives are not in it."""
    folder = tmp_path_factory.mktemp("rhs_only")
    argv = tiny_problems(folder)["simulate"]
    assert run([*argv, "--out", "sim"], folder,
               env={"GAITOPT_CACHE": str(folder / "cache")}).code == 0
    return folder / "cache"


@pytest.mark.parametrize("signum", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_an_interrupt_during_a_compile_ends_the_compiler_too(signum, rhs_only_cache,
                                                             tmp_path):
    """Without them in the cache, the optimiser's per-interval derivatives are built and
    compiled by gcc in two threads (about a minute), which no signal reaches: the run must
    end all the same within 2 s, gcc and its passes with it. The signal comes with the first
    child process, that compile."""
    argv = tiny_problems(tmp_path)
    shutil.copytree(rhs_only_cache, tmp_path / "cache")
    cache = {"GAITOPT_CACHE": str(tmp_path / "cache")}
    before = {p.name for p in tmp_path.iterdir()}
    res = run([*argv["optimize"], "--out", "opt"], tmp_path, signum, when=120,
              on_child=True, env=cache)
    assert res.children, "no compile started (was the cache not empty?)"
    assert res.code == 128 + signum, res.stderr
    assert res.stderr.strip().splitlines() == ["gaitopt: interrupted"]
    assert res.exit_after_signal <= EXIT_WITHIN
    assert not survivors(res.children)
    assert {p.name for p in tmp_path.iterdir()} == before


SWALLOWED = '''
import os, signal, sys, threading, time, weakref
from gaitopt import interrupt

if {slow_start}:
    started = threading.Thread.start
    def slow_start(self):        # a thread's start returns late, as on a loaded machine: the
        started(self)            # signal sent again lands while the hook that started the
        time.sleep(0.05)         # sending thread still runs
    threading.Thread.start = slow_start

class Node:
    pass

def callback(_):                 # the signal arrives while a weakref callback runs
    os.kill(os.getpid(), signal.{name})
    time.sleep(0.01)

try:
    with interrupt.handled(final=True):
        node = Node()
        ref = weakref.ref(node, callback)
        del node                 # the callback runs here
        start = time.monotonic()
        while time.monotonic() - start < 5:
            sum(range(1000))
    print("not interrupted")
except interrupt.Interrupted as exc:
    print("interrupted", exc.signum)
'''


@pytest.mark.parametrize("signum, slow_start", [(signal.SIGINT, False), (signal.SIGTERM, False),
                                               (signal.SIGINT, True)])
def test_a_signal_inside_a_weakref_callback_still_interrupts_in_one_line(signum, slow_start):
    """Python ignores an exception raised in a weakref callback (or a ``__del__``): it prints
    "Exception ignored in" with a traceback and goes on. A job's signal that lands there (seen
    at random moments of a simulate job, in matplotlib's TransformNode callbacks during
    garbage collection) must neither print that nor be lost: it is raised again where the
    program runs, well within the 5 s the loop waits (it is sent again 5 ms later). Also when
    the signal sent again lands while the hook still runs (``slow_start``: a thread that
    starts late, as under load: a failure of the suite at load 6-7), where an exception is
    swallowed too."""
    name = signal.Signals(signum).name
    proc = subprocess.run([sys.executable, "-c", SWALLOWED.format(name=name,
                                                                  slow_start=slow_start)],
                          capture_output=True, text=True, timeout=60)
    assert proc.stdout.strip() == f"interrupted {int(signum)}", proc.stdout + proc.stderr
    assert proc.stderr == ""


def test_a_library_callers_warning_filters_are_restored_after_a_signal():
    """The handler ignores ResourceWarnings from the signal on (a file freed while the
    Interrupted unwinds would print one before the job's line); a caller that keeps its
    process (``final=False``: a notebook, a program calling gaitopt) gets its filters back."""
    import warnings

    from gaitopt import interrupt

    before = list(warnings.filters)
    with pytest.raises(interrupt.Interrupted):
        with interrupt.handled(final=False):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)                       # the handler raises here
    assert list(warnings.filters) == before


def test_a_swallowed_signal_is_not_sent_again_after_its_block():
    """A signal whose Interrupted was swallowed is sent again until the handler raises it
    (tests above); if the block ends first, the sends stop with it: the caller's own handler,
    back in place, would get one every 5 ms (SIGTERM's default would end the process)."""
    from types import SimpleNamespace

    from gaitopt import interrupt

    got = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    try:
        try:
            with interrupt.handled(final=False):
                # as Python calls the hook for an Interrupted raised in a weakref callback
                interrupt._unraisable(SimpleNamespace(
                    exc_value=interrupt.Interrupted(signal.SIGINT)))
        except interrupt.Interrupted:
            pass                           # (a send that landed before the block's end)
        time.sleep(20 * interrupt.RESEND_PERIOD)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert got == []
