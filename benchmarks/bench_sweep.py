"""Wall time of the Fig. 8 sweep on 1 process, on 2 and on Dask with 2 workers, and of 16
multi-starts on 1 and 2 Dask workers, in one run.

    python benchmarks/bench_sweep.py [--problem problems/paper_fig8_fish_vs_dolphin.yaml]
                                     [--starts 16]

Both runs go through :func:`gaitopt.sweep.run_sweep` end to end, the parallel one including
the start of its spawned worker processes (each imports gaitopt and loads the compiled
right-hand side once). The compiled right-hand side is cached on disk before either run, so
neither pays for gcc. Also shown: the CPU time used (this process and its workers) over the
wall time, i.e. how many cores were busy on average, the number of worker processes that ran
cases, and that both runs give the same table. Target (issue 3): the Fig. 8 sweep in under
2 minutes on this 2-core machine, using both cores.

Issue 12: the same sweep through :func:`gaitopt.parallel.run_tasks` on a Dask LocalCluster
of 2 workers (target: within 10 % of the pool's wall time), timed as the pool is: from
starting the workers (:class:`gaitopt.parallel.Workers`, in a thread while the cases are
listed) to their close, waited for. The LocalCluster's workers are forked by a forkserver
that gaitopt.parallel starts with the cluster and ends with its close, so every Dask run
here pays for starting it, as every `gaitopt` process does. Then the
sweep as a user runs it, ``gaitopt sweep`` in a
fresh process, end to end (the interpreter's start, reading the problem, the workers, the
cases, the table and figures written), on the pool (``--jobs 2``) and on Dask (``--executor
dask --jobs 2``): there the LocalCluster starts while the job prepares and closes while it
draws its figures, as for every user; the two tables must be identical to the digit.

16 sampled starts of problems/max_speed.yaml (Sobol over frequency, phase lags and fin phase)
on a LocalCluster of 1 and of 2 workers (target: 2 workers at least 1.7x faster), through
:func:`gaitopt.studies.run_multistart` as ``gaitopt optimize`` runs them: the workers start
(while the starts are sampled), the starts and the problem's own gait run on them, then
the best optimum's final run in this process (warm from its solution and multipliers),
begun as soon as one start is left running (kept if the last start leaves the best optimum
unchanged), while the workers close. Shown: the starts (from the workers' start to the
last start's record), the final run (what it adds after the starts, and its own length),
and the total (to the workers' close, waited for); the speed-up of the starts and of the
total.
Where the time goes: benchmarks/profile_sweep.py.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# Every spawned worker process (the pool's, a LocalCluster's) runs its parent's main file
# again, as "__mp_main__", before its first case. The workers of `gaitopt sweep` and
# `gaitopt optimize` so import gaitopt.cli, a few milliseconds (its imports are lazy); this
# file's imports, gaitopt.studies and scipy.stats among them (~1.5 s of CPU in a fresh
# interpreter), would be paid by every worker of the bench alone: they are skipped there.
if __name__ != "__mp_main__":
    from gaitopt.parallel import Backend, Workers, forkserver_ended, run_tasks  # noqa: E402
    from gaitopt.problem import load_problem, problem_from_dict  # noqa: E402
    from gaitopt.studies import (multistart_tasks, run_multistart,  # noqa: E402
                                 simulation_tasks, sweep_result)
    from gaitopt.sweep import (METRICS, available_cpus, load_sweep,  # noqa: E402
                               run_sweep, simulator_for)

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_fig8_fish_vs_dolphin.yaml"
STARTS = Path(__file__).resolve().parents[1] / "problems" / "max_speed.yaml"


def cpu_seconds() -> float:
    """User + system CPU time of this process and its finished children [s]."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def others_busy(seconds: float = 1.0) -> float:
    """Cores kept busy by other processes over ``seconds``, from /proc/stat (Linux)."""
    def sample():
        fields = [float(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
        return sum(fields), fields[3] + fields[4]          # total, idle + iowait
    try:
        total0, idle0 = sample()
        time.sleep(seconds)
        total1, idle1 = sample()
    except OSError:
        return float("nan")
    return available_cpus() * (1 - (idle1 - idle0) / (total1 - total0))


def timed(sweep, jobs: int):
    cpu0, t0 = cpu_seconds(), time.perf_counter()
    result = run_sweep(sweep, jobs=jobs)
    wall = time.perf_counter() - t0
    return result, wall, (cpu_seconds() - cpu0) / wall


def timed_tasks(sweep, backend: Backend):
    """Wall time of the sweep's cases on the backend, from starting its workers (in a
    thread, while the cases are listed and their right-hand sides found, as
    ``gaitopt sweep`` does) to their close, waited for."""
    cpu0, t0 = cpu_seconds(), time.perf_counter()
    with Workers(backend) as workers:
        tasks = simulation_tasks(sweep)
        for case in sweep.cases:
            simulator_for(case.problem)
        records = run_tasks(tasks, backend, workers=workers)
    wall = time.perf_counter() - t0
    forkserver_ended()       # (its interpreter's exit, after the close: not timed, but the
    return records, wall, (cpu_seconds() - cpu0) / wall      # next run starts after it)


def cli_sweep(problem: str, flags: list[str], out: Path) -> tuple[float, list[list[str]]]:
    """``gaitopt sweep`` in a fresh process, end to end: its wall time and its table."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(Path(__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")]),
        "MPLBACKEND": "Agg"}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "gaitopt.cli", "sweep", problem, "--quiet",
                    "--out", str(out), *flags], check=True, env=env)
    wall = time.perf_counter() - t0
    with (out / "sweep.csv").open(newline="") as fh:
        return wall, list(csv.reader(fh))


def multistart_problem(count: int):
    """problems/max_speed.yaml with ``count`` Sobol starts."""
    base = load_problem(STARTS)
    raw = dict(base.raw)
    raw["optimize"] = {**raw["optimize"], "starts": {
        "sample": "sobol", "count": count, "seed": 0,
        "over": ["gait.frequency", "gait.phase_lags", "gait.fin_phase"]}}
    return problem_from_dict(raw, str(STARTS), STARTS.parent)


def equal(a: float, b: float, rel_tol: float = 1e-12, abs_tol: float = 1e-15) -> bool:
    """Two metrics agree: to round-off, or both undefined (NaN: the Strouhal number of a
    case at rest, say; NaN != NaN would call identical tables different)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return math.isclose(a, b, rel_tol=rel_tol, abs_tol=abs_tol)


def pairs(label: str, names: tuple[str, str], times: dict[str, list[float]]) -> str:
    """The repeats of two alternated runs and their best (the least disturbed: other
    processes only ever add time)."""
    a, b = (times[n] for n in names)
    return (f"{label}: {names[0]} " + ", ".join(f"{t:.2f}" for t in a) + f" s; {names[1]} "
            + ", ".join(f"{t:.2f}" for t in b) + f" s; best {min(a):.2f} against "
            f"{min(b):.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", default=str(PROBLEM))
    parser.add_argument("--jobs", type=int, default=2, help="processes of the parallel run")
    parser.add_argument("--starts", type=int, default=16, help="sampled starts")
    parser.add_argument("--repeat", type=int, default=2,
                        help="runs of each parallel setting, alternated (the best shown)")
    parser.add_argument("--sweep-only", action="store_true",
                        help="the Fig. 8 sweep on 1 process, the pool and Dask only")
    args = parser.parse_args()

    sweep = load_sweep(args.problem)
    simulator_for(sweep.cases[0].problem)          # compile (or find) the cached rhs first
    print(f"{sweep.name}: {len(sweep.cases)} cases, {sweep.cases[0].problem.simulation.duration:g}"
          f" s simulated each; {available_cpus()} CPUs available; each parallel setting run "
          f"{args.repeat} times, alternated with the one it is compared with (the machine is "
          "shared: the best of the repeats is the least disturbed)")

    before = others_busy()
    print(f"cores busy with other processes before the runs: {before:.2f}"
          + ("  (the machine is shared: a speed-up needs free cores)" if before > 0.3 else ""))
    serial, t1, busy1 = timed(sweep, 1)
    times: dict[str, list[float]] = {"pool": [], "Dask": [], "CLI pool": [], "CLI Dask": []}
    same = same_dask = same_cli = True
    print("(the pool's time: starting its spawned processes, the cases, ending the pool; "
          "Dask's: importing distributed, starting the LocalCluster (the forkserver, the "
          "scheduler, the nannies, worker processes forked with gaitopt.cases imported) while "
          "the cases are listed, the cases, closing the cluster)")
    for _ in range(args.repeat):
        parallel, t2, busy2 = timed(sweep, args.jobs)
        records, t3, busy3 = timed_tasks(sweep, Backend("dask", args.jobs))
        dask = sweep_result(sweep, records, args.jobs, t3)
        for result in (serial, parallel, dask):
            if result.n_failed:
                sys.exit(f"{result.n_failed} case(s) failed: "
                         f"{[r.error for r in result.results]}")
        same &= all(equal(a.metrics[m.name], b.metrics[m.name])
                    for a, b in zip(serial.results, parallel.results) for m in METRICS)
        same_dask &= all(equal(a.metrics[m.name], b.metrics[m.name])
                         for a, b in zip(serial.results, dask.results) for m in METRICS)
        times["pool"].append(t2)
        times["Dask"].append(t3)
        print(f"  pool of {args.jobs}: {t2:.2f} s ({busy2:.2f} busy cores, "
              f"{len({r.worker for r in parallel.results})} workers); Dask, {args.jobs} "
              f"workers: {t3:.2f} s ({busy3:.2f} busy cores); others busy now "
              f"{others_busy(0.5):.2f}")
    print(f"1 process: {t1:.2f} s ({busy1:.2f} busy cores); speed-up of the best pool run "
          f"{t1 / min(times['pool']):.2f}x; identical tables: pool {same}, Dask {same_dask}")
    print(pairs("the Fig. 8 sweep's cases", ("pool", "Dask"), times)
          + f": Dask {min(times['Dask']) / min(times['pool']):.2f}x the pool's wall time "
          "(target <= 1.10)")
    if args.sweep_only:
        return

    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeat):
            t, table_pool = cli_sweep(args.problem, ["--jobs", str(args.jobs)],
                                      Path(tmp) / f"pool{r}")
            times["CLI pool"].append(t)
            t, table_dask = cli_sweep(args.problem, ["--executor", "dask", "--jobs",
                                                     str(args.jobs)], Path(tmp) / f"dask{r}")
            times["CLI Dask"].append(t)
            same_cli &= table_pool == table_dask
    print(pairs("`gaitopt sweep` end to end in a fresh process", ("CLI pool", "CLI Dask"),
                times) + f": Dask {min(times['CLI Dask']) / min(times['CLI pool']):.2f}x the "
          f"pool's (target <= 1.10); identical sweep.csv: {same_cli}")

    problem = multistart_problem(args.starts)
    tasks, _ = multistart_tasks(problem)
    tasks[0].function(tasks[0].argument)      # compile (or find) the NLP's functions first
    runs: dict[int, list] = {1: [], args.jobs: []}
    for _ in range(args.repeat):
        for n in (1, args.jobs):
            cpu0 = cpu_seconds()
            outcome = run_multistart(problem, Backend("dask", n))
            forkserver_ended()
            busy = cpu_seconds() - cpu0
            runs[n].append(outcome)
            wall = outcome.wall_times
            print(f"  {args.starts} sampled starts and the problem's gait on {n} Dask worker"
                  f"{'s' if n > 1 else ''}: {wall['starts']:.2f} s (the LocalCluster's start "
                  f"included), then {wall['final']:.2f} s until the final run in this "
                  f"process ended ({wall['final_solve']:.2f} s, "
                  + ("begun during the last start" if wall["final_early"] else
                     "after the starts") + f"; the cluster closing meanwhile), "
                  f"{wall['total']:.2f} s in all; "
                  f"{busy / wall['total']:.2f} busy cores; others busy now "
                  f"{others_busy(0.5):.2f}")
    one, two = runs[1][0], runs[args.jobs][0]
    agree = all(math.isclose(a.records[k]["objective"], b.records[k]["objective"],
                             rel_tol=1e-9)
                for a in runs[1] for b in runs[args.jobs]
                for k in a.records if a.records[k]["status"] != "failed")
    same_final = all(r.final is not None and r.final.solution.objective
                     == one.final.solution.objective for rs in runs.values() for r in rs)
    starts = {"1 worker": [r.wall_times["starts"] for r in runs[1]],
              f"{args.jobs} workers": [r.wall_times["starts"] for r in runs[args.jobs]]}
    total = {"1 worker": [r.wall_times["total"] for r in runs[1]],
             f"{args.jobs} workers": [r.wall_times["total"] for r in runs[args.jobs]]}
    names = ("1 worker", f"{args.jobs} workers")
    print(pairs("the starts", names, starts) + ": speed-up "
          f"{min(starts[names[0]]) / min(starts[names[1]]):.2f}x (target >= 1.7)")
    print(pairs("in all, with the final run", names, total) + ": speed-up "
          f"{min(total[names[0]]) / min(total[names[1]]):.2f}x")
    print(f"same optima: {agree}, same final optimum: {same_final}; distinct optima "
          f"{len(two.clusters)}, final run from {two.final_source} "
          f"({two.final.starts[0]['iterations'] if two.final else '-'} iterations, "
          f"{two.final.starts[0].get('warm_start', '') if two.final else ''})")


if __name__ == "__main__":
    main()
