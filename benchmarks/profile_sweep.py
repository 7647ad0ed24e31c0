"""Where the parallel runs of bench_sweep.py spend their time: a breakdown, not a benchmark.

    python benchmarks/profile_sweep.py [--jobs 2] [--starts 16] [--skip-sweep] [--skip-starts]

For the Fig. 8 sweep on the process pool and on a Dask LocalCluster, and for the sampled
multi-start on Dask, it prints

- the executor's start: importing ``distributed``, the LocalCluster (scheduler, nannies,
  worker processes), the client; the pool starts its processes lazily, at the first submit;
- per worker, its first case's extra latency: from the worker process's creation to the start
  of its first case, then in that case importing gaitopt, building the symbolic model and
  loading the compiled functions (each measured once per process, cold);
- per case its duration and worker; per worker its busy time and idle tail (the makespan
  minus the time its last case ended), i.e. the imbalance of the split;
- closing the executor;
- for the multi-start: the stages of each start (building the NLP, the reference gait, the
  solve, the refinement, the slower rise, the verification) and the final full run of the
  best start in this process (``gaitopt optimize`` runs it after the starts).

Wall times are shown with the load of the machine (other processes' busy cores) before each
part: on a shared machine they are what they were, not what they would be alone.
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
FIG8 = ROOT / "problems" / "paper_fig8_fish_vs_dolphin.yaml"
STARTS = ROOT / "problems" / "max_speed.yaml"


# --------------------------------------------------------------------------- in the workers
# (gaitopt is imported inside these functions on purpose: the import's cost in a fresh worker
# process is one of the things measured)
def _process_age() -> float:
    """Seconds since this process was created (Linux /proc)."""
    import os

    ticks = os.sysconf("SC_CLK_TCK")
    start = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19]) / ticks
    uptime = float(Path("/proc/uptime").read_text().split()[0])
    return uptime - start


def profiled_simulation(argument: dict) -> dict:
    """A simulation sweep's case, with its worker's first-case costs measured cold."""
    import os

    import importlib

    t_start = time.time()
    age = _process_age()
    first = not getattr(sys, "gaitopt_profiled", False)     # this process's first case
    sys.gaitopt_profiled = True
    t0 = time.perf_counter()
    importlib.import_module(argument.get("module", "gaitopt.cases"))
    from gaitopt.model.dynamics import build_model
    from gaitopt.model.parameters import Topology
    from gaitopt.problem import problem_from_dict
    from gaitopt.cases import simulate_case
    from gaitopt.sweep import simulator_for
    t_import = time.perf_counter() - t0
    t_model = t_sim = 0.0
    if first:
        problem = problem_from_dict(argument["raw"], argument["where"],
                                    Path(argument["base_dir"]))
        t1 = time.perf_counter()
        build_model(Topology.of(problem.robot))
        t_model = time.perf_counter() - t1
        t2 = time.perf_counter()
        simulator_for(problem)
        t_sim = time.perf_counter() - t2
    t3, c3 = time.perf_counter(), time.process_time()
    record = simulate_case(argument)
    cpu = time.process_time() - c3
    return {"status": record["status"], "worker": os.getpid(), "first": first,
            "age": age if first else None, "import": t_import if first else 0.0,
            "model": t_model, "compiled": t_sim, "case": time.perf_counter() - t3, "cpu": cpu,
            "start": t_start, "end": time.time()}


def profiled_start(argument: dict) -> dict:
    """A sampled start's optimisation, timed by the driver's stages."""
    import os

    t_start = time.time()
    first = not getattr(sys, "gaitopt_profiled", False)     # this process's first case
    sys.gaitopt_profiled = True
    t0 = time.perf_counter()
    from gaitopt.optimize.driver import run
    from gaitopt.problem import problem_from_dict
    t_import = time.perf_counter() - t0
    problem = problem_from_dict(argument["raw"], argument["where"], Path(argument["base_dir"]))
    stages = StageClock()
    result = run(problem, stage=stages)
    stages("end")
    return {"worker": os.getpid(), "first": first, "import": t_import if first else 0.0,
            "stages": stages.times, "iterations": result.solution.iterations,
            "objective": result.solution.objective, "verified": result.verified,
            "status": "verified" if result.verified else "solved, not verified",
            "parameters": {k: [float(x) for x in v] for k, v in result.solution.theta.items()},
            "start": t_start, "end": time.time()}


class StageClock:
    """The driver's ``stage`` callback: seconds spent in each stage (by its first words)."""

    def __init__(self) -> None:
        self.times: dict[str, float] = {}
        self.name, self.t = None, time.perf_counter()

    def __call__(self, text: str) -> None:
        now = time.perf_counter()
        if self.name is not None:
            self.times[self.name] = self.times.get(self.name, 0.0) + now - self.t
        self.name = " ".join(text.split()[:2]).split(" (")[0]
        self.t = now


# --------------------------------------------------------------------------- in this process
def load_now() -> float:
    from benchmarks.bench_sweep import others_busy  # noqa: E402  (the bench's own measure)

    return others_busy(0.5)


class DaskRun:
    """A LocalCluster of ``jobs`` workers, its start timed in parts."""

    def __init__(self, jobs: int, gaitopt_settings: bool = True):
        import logging
        import warnings

        t0 = time.perf_counter()
        import dask
        from distributed import Client, LocalCluster
        from gaitopt.parallel import (LOCAL_CLUSTER_CONFIG, SPAWN_ENVIRON, WORKER_PRELOAD,
                                      worker_environ)
        self.t_import = time.perf_counter() - t0
        environ = dask.config.get(SPAWN_ENVIRON, {})
        settings = ({"preload": list(WORKER_PRELOAD)} if gaitopt_settings else {})
        t1 = time.perf_counter()
        with warnings.catch_warnings(), dask.config.set(
                {**(LOCAL_CLUSTER_CONFIG if gaitopt_settings else {}),
                 SPAWN_ENVIRON: worker_environ(environ) if gaitopt_settings else environ}):
            warnings.simplefilter("ignore", UserWarning)
            self.cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                        dashboard_address=None, silence_logs=logging.ERROR,
                                        **settings)
        self.t_cluster = time.perf_counter() - t1
        t2 = time.perf_counter()
        self.client = Client(self.cluster)
        self.t_client = time.perf_counter() - t2

    def map(self, function, arguments: list) -> list:
        futures = [self.client.submit(function, a, pure=False) for a in arguments]
        return self.client.gather(futures)

    def close(self) -> float:
        t0 = time.perf_counter()
        self.client.close(timeout=5)
        self.cluster.close(timeout=5)
        return time.perf_counter() - t0


def timeline(records: list[dict], t0: float) -> None:
    """Per worker: cases, busy time, first-case costs, the idle tail before the last end."""
    end = max(r["end"] for r in records) - t0
    workers = sorted({r["worker"] for r in records})
    print(f"  {'worker':>8} {'cases':>5} {'busy [s]':>9} {'cases CPU [s]':>14} "
          f"{'first start [s]':>16} {'idle tail [s]':>14}")
    for w in workers:
        mine = [r for r in records if r["worker"] == w]
        busy = sum(r["end"] - r["start"] for r in mine)
        first = min(r["start"] for r in mine) - t0
        tail = end - (max(r["end"] for r in mine) - t0)
        cpu = sum(r.get("cpu", math.nan) for r in mine)
        print(f"  {w:>8} {len(mine):>5} {busy:>9.2f} {cpu:>14.2f} {first:>16.2f} "
              f"{tail:>14.2f}")
    print(f"  makespan of the cases {end:.2f} s from the executor's first submit")


def profile_sweep(jobs: int) -> None:
    from concurrent.futures import ProcessPoolExecutor
    import multiprocessing

    from gaitopt.studies import simulation_tasks
    from gaitopt.sweep import load_sweep, simulator_for

    sweep = load_sweep(FIG8)
    simulator_for(sweep.cases[0].problem)
    tasks = simulation_tasks(sweep)
    print(f"== {sweep.name}: {len(tasks)} cases; other processes' busy cores {load_now():.2f}")
    by_id = {t.id: t for t in tasks}
    in_case_order = [by_id[k].argument for k in sorted(by_id)]
    for label, arguments, gaitopt_settings in (
            ("as before: case order, gaitopt.studies imported, Dask's worker environment",
             [{**a, "module": "gaitopt.studies"} for a in in_case_order], False),
            ("now: longest first, gaitopt.cases preloaded, no MALLOC_TRIM_THRESHOLD_",
             [t.argument for t in tasks], True)):
        # the pool
        t0 = time.perf_counter()
        w0 = time.time()
        pool = ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"))
        records = list(pool.map(profiled_simulation,             # as gaitopt.sweep's
                                [{**a, "module": "gaitopt.sweep"} for a in arguments]))
        t_cases = time.perf_counter() - t0
        t1 = time.perf_counter()
        pool.shutdown()
        t_close = time.perf_counter() - t1
        print(f"-- pool of {jobs}, {label}: {t_cases + t_close:.2f} s wall = cases "
              f"{t_cases:.2f} + close {t_close:.2f}")
        first_costs(records)
        timeline(records, w0)
        # Dask
        t0 = time.perf_counter()
        dask = DaskRun(jobs, gaitopt_settings)
        w0 = time.time()
        t1 = time.perf_counter()
        records = dask.map(profiled_simulation, arguments)
        t_cases = time.perf_counter() - t1
        t_close = dask.close()
        print(f"-- Dask, {jobs} workers, {label}: {time.perf_counter() - t0:.2f} s wall = "
              f"import distributed {dask.t_import:.2f} + LocalCluster {dask.t_cluster:.2f} + "
              f"client {dask.t_client:.2f} + cases {t_cases:.2f} + close {t_close:.2f}")
        first_costs(records)
        timeline(records, w0)
    durations = sorted((r["case"] for r in records), reverse=True)
    print("  case durations [s] (without first-case costs), longest first: "
          + " ".join(f"{d:.2f}" for d in durations))


def first_costs(records: list[dict]) -> None:
    for r in sorted((r for r in records if r["first"]), key=lambda r: r["worker"]):
        print(f"  worker {r['worker']}: process age at its first case {r['age']:.2f} s; "
              f"import gaitopt {r['import']:.2f} s, build model {r['model']:.2f} s, load "
              f"compiled rhs {r['compiled']:.2f} s, then the case {r['case']:.2f} s")


def profile_starts(jobs: int, count: int) -> None:
    from benchmarks.bench_sweep import multistart_problem
    from gaitopt.optimize.driver import run
    from gaitopt.problem import problem_from_dict
    from gaitopt.cases import warm_start_of
    from gaitopt.studies import multistart_tasks, warm_raw

    problem = multistart_problem(count)
    tasks, _ = multistart_tasks(problem)
    tasks[0].function(tasks[0].argument)          # compile (or find) the NLP's functions
    print(f"== {count} sampled starts of {STARTS.name}; other processes' busy cores "
          f"{load_now():.2f}")
    for n in (1, jobs):
        t0 = time.perf_counter()
        dask = DaskRun(n)
        w0 = time.time()
        t1 = time.perf_counter()
        records = dask.map(profiled_start, [t.argument for t in tasks])
        t_cases = time.perf_counter() - t1
        t_close = dask.close()
        print(f"-- Dask, {n} worker(s): {time.perf_counter() - t0:.2f} s wall = import "
              f"distributed {dask.t_import:.2f} + LocalCluster {dask.t_cluster:.2f} + client "
              f"{dask.t_client:.2f} + starts {t_cases:.2f} + close {t_close:.2f}")
        timeline(records, w0)
    names = sorted({k for r in records for k in r["stages"]})
    print("  per start [s]: " + " | ".join(names) + " | total | iterations")
    for t, r in zip(tasks, records):
        total = sum(r["stages"].values())
        print(f"  {t.id}: " + " ".join(f"{r['stages'].get(k, 0.0):6.2f}" for k in names)
              + f" | {total:6.2f} | {r['iterations']}")
    for k in names:
        print(f"  sum over starts, {k}: {sum(r['stages'].get(k, 0.0) for r in records):.2f} s")
    # the final run of the best start, in this process: as gaitopt optimize did (solves from
    # the problem's gait and from the best start's gait) and as it does now (one solve, warm
    # from the best optimum's parameters and node states)
    best = min((t for t, r in zip(tasks, records) if r["verified"]),
               key=lambda t: records[tasks.index(t)]["objective"])
    record = best.function(best.argument)                  # its record, with the nodes
    before = copy.deepcopy(problem.raw)
    before["optimize"] = {**before["optimize"],
                          "starts": [warm_raw({"gait": {}}, record, problem)["gait"]]}
    now = copy.deepcopy(problem.raw)
    now["optimize"] = {k: v for k, v in now["optimize"].items() if k != "starts"}
    for label, raw, guess in (("before", before, None),
                              ("now", now, warm_start_of(record, best.id))):
        stages = StageClock()
        t0 = time.perf_counter()
        final = run(problem_from_dict(raw, problem.path, Path(problem.base_dir)),
                    stage=stages, guess=guess)
        stages("end")
        print(f"-- the final full run of the best start, {label}: "
              f"{time.perf_counter() - t0:.2f} s: " + ", ".join(
                  f"{k} {v:.2f}" for k, v in stages.times.items())
              + f"; iterations per start {[s['iterations'] for s in final.starts]}, "
              f"objective {final.solution.objective:.9g}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--starts", type=int, default=16)
    parser.add_argument("--skip-sweep", action="store_true")
    parser.add_argument("--skip-starts", action="store_true")
    args = parser.parse_args()
    if not args.skip_sweep:
        profile_sweep(args.jobs)
    if not args.skip_starts:
        profile_starts(args.jobs, args.starts)


if __name__ == "__main__":
    main()
