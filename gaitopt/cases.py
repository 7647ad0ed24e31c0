"""One case of a study, as a worker runs it: a plain mapping in, a plain record out.

The functions the executor (:mod:`gaitopt.parallel`) sends to worker processes. They live in
this small module, apart from the studies' planning (:mod:`gaitopt.studies`: sampling,
clustering, tables), so that a worker imports only what a case runs: importing
:mod:`gaitopt.studies` also imports ``scipy.stats`` for its samplers, 1.5 s of CPU per fresh
worker process measured on this machine (CPU time of a fresh interpreter importing
``gaitopt.optimize.driver`` and ``gaitopt.sweep``, what this module imported then: ~0.8 s;
``gaitopt.studies``: 2.2 s), which a Dask worker used to pay before its first case.

A Dask LocalCluster's forkserver imports this module once for all its workers
(:data:`gaitopt.parallel.FORKSERVER_PRELOAD`), on the longest chain of the cluster's start.
So it imports what a simulation case runs (the sweep, the model, the simulator, which
:func:`gaitopt.sweep.run_case` would import on its first call), and the optimisation's
modules only in :func:`optimize_case` and :func:`warm_start_of`, the first time a process
optimises: 0.09 s of the server's ~1.1 s of CPU (``/usr/bin/time python -c "import
distributed, gaitopt.cases"`` with and without them, 4 runs each, load average 6).
"""

from __future__ import annotations

import math
import os
import socket
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import simulate  # noqa: F401  (what run_case runs: preloaded, the module docstring)
from .metrics import Samples, evaluate
from .parallel import Record
from .spec import problem_from_dict
from .sweep import CASE_STEADY, CASE_WHOLE, ROBOTS, run_case

if TYPE_CHECKING:
    from .optimize.warm_start import WarmStart


def optimize_case(argument: dict[str, Any]) -> Record:
    """Optimise one problem mapping (in a worker); the record of its optimum.

    Parameters
    ----------
    argument : dict
        ``raw`` (the problem mapping), ``where`` (for messages), ``base_dir``, ``run``
        (a token of the run that computed it: a resumed run's cases are counted by it), and
        optionally ``solution`` (True: the record keeps the NLP's solution and multipliers,
        a warm start's for a solve of the same shape: :func:`warm_start_of`).

    Returns
    -------
    dict
        ``status`` (``verified``, ``solved, not verified``, ``solver failed``; a case that
        cannot run raises, and :func:`gaitopt.parallel.run_tasks` records it ``failed``),
        ``objective``, ``parameters`` (the optimum's CPG parameters by name), ``metrics``
        (the sweep table's, over the objective's window of the verification simulation),
        ``energy_per_distance`` [J/m] (verified, unsmoothed), ``active`` constraints,
        ``failures`` of the verification, ``iterations`` (IPOPT's, of the chosen start's
        solve and the re-solves that refined it: the last re-solve's alone were recorded,
        6 where summary.json says 37 + 6), ``nodes`` (the body's node
        states, shape (6, K + 1): with ``parameters`` a warm start, :func:`warm_start_of`),
        ``paper_gait`` (the problem's own gait's speed and energy per distance),
        ``wall_time``, ``worker``, ``host``, ``run``; with ``solution`` asked for, also
        ``solution``: ``w``, ``lam_g``, ``lam_x`` (lists) and the NLP's ``shape``
        (:func:`gaitopt.optimize.warm_start.nlp_shape`).
    """
    from .optimize.driver import run as optimize_run   # (not preloaded: module docstring)
    from .shooting import N_BODY_STATES

    start = time.perf_counter()
    problem = problem_from_dict(argument["raw"], argument["where"], Path(argument["base_dir"]),
                                ROBOTS)
    result = optimize_run(problem)
    sol, ver = result.solution, result.verification
    comp = result.comparison()
    solving = result.solving()
    window = Samples.of(ver.orbit, slice(result.solution_window_first(), None))
    metrics = {**evaluate(CASE_STEADY, window), **evaluate(CASE_WHOLE, window)}
    return {
        "status": ("verified" if result.verified else
                   "solved, not verified" if result.solved else "solver failed"),
        "error": None, "objective": sol.objective, "return_status": sol.status,
        "parameters": {k: [float(x) for x in v] for k, v in sol.theta.items()},
        "metrics": metrics,
        "energy_per_distance": per_distance(comp["optimised"]),
        "active": list(sol.active), "failures": list(ver.failures),
        "iterations": sum(solving[k] for k in ("iterations", "refine_iterations")),
        "nodes": sol.states[:N_BODY_STATES].tolist(),
        "paper_gait": {**comp["paper_gait"],
                       "energy_per_distance": per_distance(comp["paper_gait"])},
        "verified": {**comp["optimised"],
                     "energy_per_distance": per_distance(comp["optimised"])},
        **({"solution": {"w": sol.w.tolist(), "lam_g": sol.multipliers.lam_g.tolist(),
                         "lam_x": sol.multipliers.lam_x.tolist(), "shape": result.nlp_shape}}
           if argument.get("solution") and sol.multipliers is not None else {}),
        "wall_time": time.perf_counter() - start, "worker": os.getpid(),
        "host": socket.gethostname(), "run": argument.get("run", ""),
    }


def per_distance(figures: dict[str, float]) -> float:
    """Energy per distance [J/m] from a comparison's energy per cycle, frequency and speed."""
    speed = figures["forward_speed"]
    return figures["energy_per_cycle"] * figures["frequency"] / speed if speed > 0 else math.nan


def simulate_case(argument: dict[str, Any]) -> Record:
    """A simulation sweep's case (:func:`gaitopt.sweep.run_case`) as a plain record."""
    res = run_case(argument["index"], argument["raw"], argument["where"],
                   argument["base_dir"], argument["keep"])
    return {"status": res.status, "error": res.error, "metrics": res.metrics,
            "trajectory": None if res.trajectory is None else res.trajectory.tolist(),
            "wall_time": res.wall_time, "worker": res.worker, "host": socket.gethostname(),
            "run": argument.get("run", "")}


def warm_start_of(record: Record, source: str) -> WarmStart:
    """A case's optimum (its CPG parameters and the body's node states, and its NLP's solution
    and multipliers if the record keeps them) as the first start of another solve of the same
    problem shape (:func:`gaitopt.optimize.driver.run`'s ``guess``; the multipliers are used
    if that NLP has the same shape)."""
    from .optimize.nlp import Multipliers                # (not preloaded: module docstring)
    from .optimize.warm_start import SavedSolution, WarmStart

    theta = {name: np.atleast_1d(np.asarray(v, dtype=float))
             for name, v in record["parameters"].items()}
    kept = record.get("solution")
    solution = None if not kept else SavedSolution(
        np.asarray(kept["w"], dtype=float),
        Multipliers(np.asarray(kept["lam_g"], dtype=float),
                    np.asarray(kept["lam_x"], dtype=float)), kept["shape"])
    return WarmStart(Path("."), theta, np.asarray(record["nodes"], dtype=float), source,
                     solution=solution,
                     missing="" if kept else "the case's record keeps no multipliers")

