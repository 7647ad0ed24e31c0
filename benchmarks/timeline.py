"""Timelines of bench_sweep.py's parallel runs: which worker ran which case, when.

    python benchmarks/timeline.py [--starts 16] [--jobs 1 2] [--sweep]

For each number of workers, one :func:`gaitopt.studies.run_multistart` of
problems/max_speed.yaml with ``--starts`` Sobol starts (as bench_sweep.py runs it) on Dask;
with ``--sweep``, the Fig. 8 sweep's cases through :func:`gaitopt.parallel.run_tasks` on the
process pool and on Dask instead. Per case: its worker, its start and end in seconds from
the workers' start (the end when this process received the record, the start that minus the
case's own ``wall_time``) and the CPU time it took in its worker, so the gaps are what is
not a case's work: the cluster's start, the round trips, and the idle tail of a worker
waiting for the other; a case that took longer on 2 workers than on 1 for the same CPU
time waited for a core. Then the parts that run in this process alone (the final run) and
the total. Printed with the load average, since the machine may be shared; and the CPU
time of this process (client, scheduler, nannies) and of the forkserver with its workers.
With runs on 1 and on n workers, where the n-worker run loses against 1/n of the 1-worker
run (:func:`split_loss`): the start, the cases' extra CPU time, the cases' wait for a core,
the round trips between cases and the tail.
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import resource
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

if __name__ != "__mp_main__":
    from bench_sweep import multistart_problem  # noqa: E402
    from bench_sweep import PROBLEM  # noqa: E402
    from gaitopt.parallel import Backend, Workers, forkserver_ended, run_tasks  # noqa: E402
    import gaitopt.studies as studies  # noqa: E402
    from gaitopt.studies import multistart_tasks, run_multistart, simulation_tasks  # noqa: E402
    from gaitopt.sweep import load_sweep, simulator_for  # noqa: E402


def _timed(function, argument):
    began, c0 = time.time(), time.process_time()
    record = function(argument)
    c1 = time.process_time()
    return {**record, "cpu_time": c1 - c0, "worker_cpu": c1, "began": began,
            "ended": time.time()}


def cpu_timed(function):
    """``function`` with the CPU time its call took in the worker added to its record, and
    the worker process's CPU time so far (its start and its Dask chores included), and when
    the call began and ended by the worker's clock (``time.time``: with a case queued on a
    worker ahead of its start, the time between the worker's cases is no longer the time
    between this process's receipts of them less their length). A
    partial of a module-level function: the process pool pickles tasks by reference (a
    nested function failed there, "attribute lookup ... on __main__ failed")."""
    return functools.partial(_timed, function)


def own_cpu() -> float:
    """CPU time of this process so far [s] (all its threads: the client, the scheduler,
    the nannies, the final run)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def children_cpu() -> float:
    """CPU time of this process's reaped children [s]: the forkserver, once it has exited,
    with the worker processes it forked and reaped."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


@dataclass(frozen=True)
class Run:
    """One multi-start's timeline, as :func:`split_loss` compares two."""

    jobs: int
    starts: float                     # workers' start to the last start's record [s]
    first: dict[int, float]           # worker -> its first case's start [s]
    busy: dict[int, float]            # worker -> its cases' wall time [s]
    gaps: dict[int, float]            # worker -> its idle time between cases [s]
    ends: dict[int, float]            # worker -> its last case's record [s]
    cpu: float                        # the cases' CPU time in the workers [s]
    walls: dict[str, float]           # case -> its wall time [s], in submission order


def cases_by_worker(records, arrivals) -> dict[int, list[tuple[float, float, str]]]:
    """Worker -> its cases as (start, end, case id), in the order they ran: each ends when
    this process received its record (``arrivals``) and starts its ``wall_time`` before."""
    cases: dict[int, list[tuple[float, float, str]]] = {}
    for k, r in records.items():
        cases.setdefault(r["worker"], []).append((arrivals[k] - r["wall_time"], arrivals[k], k))
    return {w: sorted(cases[w]) for w in sorted(cases)}


def busy_and_idle(cases: list[tuple[float, float, str]]) -> tuple[float, float]:
    """One worker's time in its cases and its idle time between them [s]."""
    return (sum(end - start for start, end, _ in cases),
            sum(b[0] - a[1] for a, b in zip(cases, cases[1:])))


def timeline_of(jobs: int, starts: float, records, arrivals) -> Run:
    """The per-worker figures of ``records`` (each with ``wall_time``, ``worker`` and
    ``cpu_time``) received at ``arrivals``."""
    first, busy, gaps, ends = {}, {}, {}, {}
    for w, cases in cases_by_worker(records, arrivals).items():
        first[w], ends[w] = cases[0][0], cases[-1][1]
        busy[w], gaps[w] = busy_and_idle(cases)
    order = ["own_gait", *sorted(k for k in records if k != "own_gait")]
    return Run(jobs, starts, first, busy, gaps, ends,
               sum(r.get("cpu_time", math.nan) for r in records.values()),
               {k: records[k]["wall_time"] for k in order if k in records})


def packed(lengths: list[float], workers: int) -> float:
    """When the last of ``lengths`` ends, each started in turn on the first free worker
    (as the scheduler does: one case at a time per worker)."""
    free = [0.0] * workers
    for length in lengths:
        free[free.index(min(free))] += length
    return max(free)


def split_loss(one: Run, many: Run) -> None:
    """Where the run on ``many.jobs`` workers loses against ``1/jobs`` of the 1-worker run.

    Each worker's last record comes at its first case's start plus its cases' wall time
    plus its gaps, so with n workers

        T_n - T_1/n = (mean first start - first start_1/n)       the start
                    + (sum of busy_n - busy_1)/n                 the cases took longer
                    + (sum of gaps_n - gaps_1)/n                 the round trips
                    + (T_n - mean last record)                   the tail: a worker idle
                    - (T_1 - last record_1)/n                    (0: the 1-worker run's end)

    and the cases' extra wall time splits into their extra CPU time (/n) and the rest
    (waiting for a core: other processes', or this process's)."""
    n = many.jobs
    mean = lambda d: sum(d.values()) / len(d)            # noqa: E731
    parts = {
        "the start (the workers' first case)": mean(many.first) - mean(one.first) / n,
        "the cases' extra CPU time": (many.cpu - one.cpu) / n,
        "the cases waiting for a core": ((sum(many.busy.values()) - mean(one.busy))
                                         - (many.cpu - one.cpu)) / n,
        "the round trips between cases": (sum(many.gaps.values()) - mean(one.gaps)) / n,
        "the tail (a worker idle at the end)": many.starts - mean(many.ends),
        "(the 1-worker run's end)": -(one.starts - mean(one.ends)) / n,
    }
    print(f"{n} workers against 1/{n} of 1 worker: starts {many.starts:.2f} s against "
          f"{one.starts / n:.2f} s ({one.starts / many.starts:.2f}x), "
          f"{many.starts - one.starts / n:+.2f} s:")
    for name, value in parts.items():
        print(f"  {name:40s} {value:+6.2f} s")
    print(f"  {'(sum)':40s} {sum(parts.values()):+6.2f} s; the cases' CPU time "
          f"{one.cpu:.2f} s on 1 worker, {many.cpu:.2f} s on {n} "
          f"({many.cpu / one.cpu - 1:+.1%})")
    # what the order could win: the 1-worker run's cases (undisturbed by a second worker)
    # packed onto n workers in the order submitted, and longest first (knowing every
    # case's length beforehand, which no estimate does), against a perfect split
    lengths = list(one.walls.values())
    longest_first = packed(sorted(lengths, reverse=True), n)
    print(f"  the 1-worker run's case times on {n} workers: in the order submitted "
          f"{packed(lengths, n):.2f} s, longest first {longest_first:.2f} s, a perfect "
          f"split {sum(lengths) / n:.2f} s")


def multistart_timeline(problem, jobs: int) -> Run:
    """One multi-start on ``jobs`` Dask workers, printed case by case, with the CPU time of
    this process until the last start was left running (before the final run begins: the
    client, the scheduler and the nannies' share) and of the forkserver and workers."""
    t0, c0, k0 = time.perf_counter(), own_cpu(), children_cpu()
    arrivals: dict[str, float] = {}
    client: list[float] = []

    def on_record(case_id, record, done, total):
        arrivals[case_id] = time.perf_counter() - t0
        if done == total - 1:
            client.append(own_cpu() - c0)

    t0_clock = time.time()
    outcome = run_multistart(problem, Backend("dask", jobs), on_record=on_record)
    forkserver_ended()
    records = {**outcome.records, "own_gait": outcome.own}
    cases = sum(r.get("cpu_time", 0.0) for r in records.values())
    print(f"{jobs} worker(s), load average {os.getloadavg()[0]:.2f}: starts "
          f"{outcome.wall_times['starts']:.2f} s, final {outcome.wall_times['final']:.2f} s, "
          f"total {outcome.wall_times['total']:.2f} s; CPU: the cases {cases:.2f} s, this "
          f"process until one start was left {client[0] if client else math.nan:.2f} s (in "
          f"all {own_cpu() - c0:.2f} s), the forkserver and workers "
          f"{children_cpu() - k0:.2f} s")
    show(records, arrivals, t0_clock)
    return timeline_of(jobs, outcome.wall_times["starts"], records, arrivals)


def sweep_timeline(sweep, backend) -> None:
    """The Fig. 8 sweep's cases on ``backend``, timed as bench_sweep.py times them."""
    t0, t0_clock = time.perf_counter(), time.time()
    arrivals: dict[str, float] = {}

    def on_record(case_id, record, done, total):
        arrivals[case_id] = time.perf_counter() - t0

    with Workers(backend) as workers:
        tasks = simulation_tasks(sweep)
        for case in sweep.cases:
            simulator_for(case.problem)
        records = run_tasks(tasks, backend, on_record=on_record, workers=workers)
        t_last = time.perf_counter() - t0
    print(f"{backend.describe()}, load average {os.getloadavg()[0]:.2f}: last case in at "
          f"{t_last:.2f} s, closed at {time.perf_counter() - t0:.2f} s")
    show(records, arrivals, t0_clock)


def show(records, arrivals, t0_clock: float) -> None:
    """Per worker: its cases' start and end, its busy time and the idle gaps (as this
    process received the records), and the worker's own idle time between its cases (by
    its clock: ``began``, ``ended``; ``t0_clock`` the run's start by the same clock)."""
    for w, mine in cases_by_worker(records, arrivals).items():
        busy, gaps = busy_and_idle(mine)
        total = max((r.get("worker_cpu", math.nan) for r in records.values()
                     if r["worker"] == w), default=math.nan)
        clock = sorted((r["began"], r["ended"]) for r in records.values()
                       if r["worker"] == w and "began" in r)
        idle = sum(b[0] - a[1] for a, b in zip(clock, clock[1:])) if clock else math.nan
        first = clock[0][0] - t0_clock if clock else math.nan
        print(f"  worker {w}: {len(mine)} cases, busy {busy:.2f} s, first case starts at "
              f"{mine[0][0]:.2f} s, last ends at {mine[-1][1]:.2f} s, idle between cases "
              f"{gaps:.2f} s (by the worker's clock: first case at {first:.2f} s, idle "
              f"{idle:.2f} s); its CPU time {total:.2f} s by its last case's end")
        for start, end, k in mine:
            print(f"    {k:10s} {start:6.2f} -> {end:6.2f} ({end - start:5.2f} s, CPU "
                  f"{records[k].get('cpu_time', math.nan):5.2f} s, "
                  f"{records[k].get('iterations')} iterations)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=16)
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--sweep", action="store_true", help="the Fig. 8 sweep instead")
    args = parser.parse_args()
    # (each case's record then carries its CPU time in the worker: a case slower on 2 workers
    # than on 1 at the same CPU time waited for a core; at more CPU, the two shared one)
    studies.optimize_case = cpu_timed(studies.optimize_case)
    studies.simulate_case = cpu_timed(studies.simulate_case)
    if args.sweep:
        sweep = load_sweep(PROBLEM)
        simulator_for(sweep.cases[0].problem)
        for jobs in args.jobs:
            for kind in ("pool", "dask"):
                sweep_timeline(sweep, Backend(kind, jobs))
        return
    problem = multistart_problem(args.starts)
    tasks, _ = multistart_tasks(problem)
    tasks[0].function(tasks[0].argument)        # the compiled functions cached first
    runs = [multistart_timeline(problem, jobs) for jobs in args.jobs]
    ones = [r for r in runs if r.jobs == 1]
    for many in (r for r in runs if r.jobs > 1):
        for one in ones:
            split_loss(one, many)


if __name__ == "__main__":
    main()
