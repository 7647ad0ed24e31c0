"""Parameter sweeps: a grid over a problem's parameters, each case simulated, in parallel.

The grid (its axes, aliases, derived paths and zip groups) and its cases, each validated
before anything runs, are the input layer's: :mod:`gaitopt.spec.sweep`.

Cases run in worker processes (``spawn``). Each process builds the symbolic model once per
topology (:func:`gaitopt.model.dynamics.build_model` is cached per process) and keeps one
:class:`~gaitopt.simulate.Simulator` per topology and integrator settings, so the compiled
right-hand side is loaded once per process, not once per case. A case that fails (the
integrator gives up, no whole cycle to average over, ...) is recorded as failed with its error
and the sweep goes on.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Literal

import numpy as np

from . import __version__, interrupt
from .metrics import Samples, evaluate, peak_servo_usage, stride_figures
from .spec import Problem, RobotCache, problem_from_dict
from .spec.sweep import Case, Sweep
from .spec.sweep import read_sweep as load_sweep, sweep_from_dict  # noqa: F401  (old path)

TRAJECTORY_PLOT_MAX = 10     # keep the (X, Z) paths for an overlay plot up to this many cases
                             # (the ten distinct colours of the default cycle)


@dataclass(frozen=True)
class Metric:
    """One column of the sweep table."""

    name: str
    unit: str
    label: str


METRICS: tuple[Metric, ...] = (
    Metric("forward_speed", "m/s", "average forward speed"),
    Metric("vertical_speed", "m/s", "average vertical speed"),
    Metric("resultant_speed", "m/s", "average resultant speed"),
    Metric("pitch_rate", "rad/s", r"pitch rate, mean $\dot\Theta$"),
    Metric("mean_pitch", "rad", r"mean pitch $\Theta$"),
    Metric("peak_abs_moment", "N*m", r"peak $|M_\Theta|$"),
    Metric("peak_abs_torque", "N*m", "peak servo torque (any joint)"),
    Metric("frequency", "Hz", "CPG frequency"),
    Metric("peak_servo_usage", "1", "peak use of the servo envelope (1: on its limit)"),
    Metric("body_lengths_per_cycle", "1", "body lengths per cycle (plausible 0.26-0.5)"),
    Metric("strouhal", "1", "Strouhal number f A / U (plausible 0.2-0.4)"),
)



# --------------------------------------------------------------------------- running
@dataclass(frozen=True)
class CaseResult:
    """The outcome of one case.

    Attributes
    ----------
    index : int
    status : {'ok', 'failed'}
    error : str or None
        One line, for a failed case.
    metrics : dict of float
        By the names of :data:`METRICS`; NaN for a failed case.
    trajectory : ndarray, shape (3, n_samples), or None
        t, X and Z, kept for an overlay plot of small sweeps.
    wall_time : float
        Seconds the case took in its process.
    worker : int
        Id of the process that ran it (0 if it never ran: its worker died).
    """

    index: int
    status: Literal["ok", "failed"]
    error: str | None
    metrics: dict[str, float]
    trajectory: np.ndarray | None = field(default=None, repr=False)
    wall_time: float = 0.0
    worker: int = 0


# per process: one simulator per (topology, integrator settings), built on first use
_SIMULATORS: dict[tuple, Any] = {}


def _simulator_key(problem: Problem) -> tuple:
    from .model.parameters import Topology

    s = problem.simulation
    return (Topology.of(problem.robot), s.integrator, s.rtol, s.atol, s.rk4_step)


def simulator_for(problem: Problem):
    """This process's simulator for the problem's topology and integrator settings."""
    from .model.dynamics import build_model
    from .model.parameters import Topology
    from .simulate import Simulator

    s = problem.simulation
    top = Topology.of(problem.robot)
    key = _simulator_key(problem)
    if key not in _SIMULATORS:
        _SIMULATORS[key] = Simulator(build_model(top), s.integrator, s.rtol, s.atol,
                                     s.rk4_step)
    return _SIMULATORS[key]


# the table's columns (METRICS) from gaitopt.metrics: over the averaging window, over the run
CASE_STEADY = {"forward_speed": "speed", "vertical_speed": "vertical_speed",
               "resultant_speed": "resultant_speed", "pitch_rate": "pitch_rate",
               "mean_pitch": "mean_pitch"}
CASE_WHOLE = {"peak_abs_moment": "peak_moment", "peak_abs_torque": "peak_servo_torque",
              "frequency": "frequency"}


def case_metrics(problem: Problem, result) -> dict[str, float]:
    """The sweep table's metrics of one simulation: speeds and pitch over the problem's
    averaging window, peaks over the whole run (gaitopt.metrics)."""
    w = result.window(problem.simulation.average_cycles)
    steady = Samples.of(result, w)
    whole = Samples.of(result)
    servos = problem.robot.servos
    stride = stride_figures(result.points[:, :, w], result.time[w], result.frequency,
                            len(problem.robot.body))
    return {**evaluate(CASE_STEADY, steady), **evaluate(CASE_WHOLE, whole),
            "peak_servo_usage": peak_servo_usage(whole, servos.stall_torque,
                                                 servos.no_load_speed, "envelope"),
            "body_lengths_per_cycle": stride["body_lengths_per_cycle"],
            "strouhal": stride["strouhal"]}


def _failed(index: int, error: str, wall_time: float = 0.0, worker: int = 0) -> CaseResult:
    return CaseResult(index, "failed", " ".join(error.split()) or "failed",
                      {m.name: math.nan for m in METRICS}, None, wall_time, worker)


# The robots this worker process has read, shared by its cases, simulations (run_case) and
# optimisations (gaitopt.cases) alike: a sweep's or a study's cases name one robot file, and
# reading it (YAML) again took 60 ms of each ~0.5 s optimisation case of the 200-case sweep in
# tests/test_studies.py. Files are known by their status as well as their path, so a robot
# edited between two runs on a long-lived worker (an existing Dask cluster's) is read again.
ROBOTS = RobotCache(watch_files=True, max_robots=16)


def run_case(index: int, raw: dict[str, Any], where: str, base_dir: str,
             keep_trajectory: bool = False) -> CaseResult:
    """Simulate one case (in a worker process); never raises for a failure of the case.

    The case is re-validated from its mapping (cheap, and a mapping pickles simply).
    """
    from .simulate import simulate

    start = time.perf_counter()
    try:
        problem = problem_from_dict(raw, where, Path(base_dir), ROBOTS)
        result = simulate(problem, simulator=simulator_for(problem))
        metrics = case_metrics(problem, result)
    except Exception as exc:        # the case failed: record it, the sweep goes on
        return _failed(index, f"{type(exc).__name__}: {exc}", time.perf_counter() - start,
                       os.getpid())
    trajectory = (np.vstack([result.time, result["X"], result["Z"]])
                  if keep_trajectory else None)
    return CaseResult(index, "ok", None, metrics, trajectory, time.perf_counter() - start,
                      os.getpid())


def case_cost(case: Case) -> float:
    """Rough relative cost of a case: integrator steps grow with duration x frequency."""
    p = case.problem
    d = 0.5 * (p.gait.drive.left + p.gait.drive.right)
    nu = p.gait.frequency or p.cpg.frequency(d)
    return p.simulation.duration * max(nu, 0.2)


def available_cpus() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:           # not on Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class SweepResult:
    """All cases of a sweep, in case order."""

    sweep: Sweep
    results: tuple[CaseResult, ...]
    jobs: int
    wall_time: float

    @property
    def n_failed(self) -> int:
        return sum(r.status != "ok" for r in self.results)

    @property
    def columns(self) -> tuple[Metric, ...]:
        """The metrics of the table, in order (:data:`METRICS`): the figures plot them."""
        return METRICS

    def rows(self) -> list[dict[str, Any]]:
        """One mapping per case: case, swept values, status, metrics, error."""
        out = []
        for case, res in zip(self.sweep.cases, self.results):
            row: dict[str, Any] = {"case": case.index + 1}
            for axis, i in zip(self.sweep.axes, case.coords):
                if axis.merged:         # one path, or an alias: one column, named as written
                    row[axis.name] = axis.values[i][0]
                else:                   # a zip group: a column per path
                    row.update(zip(axis.paths, axis.values[i]))
            row["status"] = res.status
            row.update(res.metrics)
            row["error"] = res.error or ""
            out.append(row)
        return out

    def save_csv(self, path: str | Path) -> None:
        """Write ``sweep.csv``: one row per case, metric columns with their units."""
        rows = self.rows()
        units = {m.name: m.unit for m in METRICS}
        names = list(rows[0])
        header = [f"{n} [{units[n]}]" if n in units else n for n in names]
        with Path(path).open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(header)
            for row in rows:
                writer.writerow([_cell(row[n]) for n in names])

    def to_json(self) -> dict[str, Any]:
        """The content of ``sweep.json``."""
        return {
            "name": self.sweep.name,
            "problem_file": self.sweep.path,
            "gaitopt_version": __version__,
            "jobs": self.jobs,
            "wall_time": self.wall_time,
            "n_cases": len(self.results),
            "n_failed": self.n_failed,
            "axes": [{"name": a.name, "paths": list(a.paths),
                      "values": [list(v) for v in a.values]} for a in self.sweep.axes],
            "units": {m.name: m.unit for m in METRICS},
            "cases": [{**row, "error": row["error"] or None,
                       "settings": dict(case.settings),
                       "wall_time": res.wall_time, "worker": res.worker}
                      for row, case, res in zip(self.rows(), self.sweep.cases, self.results)],
            "base_problem": self.sweep.base,
        }


def _cell(value: Any) -> Any:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.9g}"
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return value


def run_sweep(sweep: Sweep, jobs: int = 1,
              on_result: Callable[[CaseResult, int, int], None] | None = None) -> SweepResult:
    """Run every case of a validated sweep.

    Parameters
    ----------
    sweep : Sweep
    jobs : int
        Worker processes. 1 runs the cases in this process (no pool); more starts a pool of
        ``min(jobs, n_cases)`` spawned processes.
    on_result : callable, optional
        Called as ``on_result(case_result, done, total)`` as each case finishes.

    Returns
    -------
    SweepResult
        Cases in case order, failed ones included.
    """
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1 (got {jobs})")
    cases = sweep.cases
    keep = len(cases) <= TRAJECTORY_PLOT_MAX
    jobs = min(jobs, len(cases))
    results: dict[int, CaseResult] = {}
    start = time.perf_counter()

    def record(res: CaseResult) -> None:
        results[res.index] = res
        if on_result is not None:
            on_result(res, len(results), len(cases))

    # biggest cases first: the last case to start is a short one (better load balance)
    order = sorted(cases, key=case_cost, reverse=True)
    args = [(c.index, c.raw, c.where, str(sweep.base_dir), keep) for c in order]
    if jobs == 1:
        for a in args:
            record(run_case(*a))
            interrupt.check()          # a case an interrupt cut short is no result
    else:
        # Compile (or find) the right-hand sides here first: the workers then only load the
        # cached library instead of racing to compile it.
        for case in {_simulator_key(c.problem): c for c in cases}.values():
            simulator_for(case.problem)
        _run_in_workers(args, jobs, record)
    ordered = tuple(results[c.index] for c in cases)
    return SweepResult(sweep, ordered, jobs, time.perf_counter() - start)


def _run_in_workers(args: list[tuple], jobs: int,
                    record: Callable[[CaseResult], None]) -> None:
    """Run the cases in ``jobs`` spawned worker processes, recording each as it finishes.

    The workers ignore SIGINT (:func:`gaitopt.interrupt.ignore_in_worker`: a terminal's
    Ctrl-C reaches the whole process group); this process ends them. On any exception here,
    an interrupt above all, the queued cases are cancelled and the workers terminated (then
    killed if they linger) before it propagates, so no worker outlives the sweep; the
    resource tracker of ``multiprocessing`` exits with the last of them."""
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context,
                               initializer=interrupt.ignore_in_worker)
    try:
        futures = {pool.submit(run_case, *a): a[0] for a in args}
        for future in as_completed(futures):
            try:
                res = future.result()
            except Exception as exc:       # the worker itself died
                res = _failed(futures[future], f"{type(exc).__name__}: {exc}")
            record(res)
    except BaseException:
        with interrupt.shielded():
            pool.shutdown(wait=False, cancel_futures=True)
            interrupt.end_pool_workers()
        raise
    pool.shutdown()



