"""Wall time of the Fig. 8 sweep on 1 and on 2 processes, and the speed-up, in one run.

    python benchmarks/bench_sweep.py [--problem problems/paper_fig8_fish_vs_dolphin.yaml]

Both runs go through :func:`gaitopt.sweep.run_sweep` end to end, the parallel one including
the start of its spawned worker processes (each imports gaitopt and loads the compiled
right-hand side once). The compiled right-hand side is cached on disk before either run, so
neither pays for gcc. Also shown: the CPU time used (this process and its workers) over the
wall time, i.e. how many cores were busy on average, the number of worker processes that ran
cases, and that both runs give the same table. Target (issue 3): the Fig. 8 sweep in under
2 minutes on this 2-core machine, using both cores.
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gaitopt.sweep import METRICS, available_cpus, load_sweep, run_sweep, simulator_for  # noqa: E402

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_fig8_fish_vs_dolphin.yaml"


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", default=str(PROBLEM))
    parser.add_argument("--jobs", type=int, default=2, help="processes of the parallel run")
    args = parser.parse_args()

    sweep = load_sweep(args.problem)
    simulator_for(sweep.cases[0].problem)          # compile (or find) the cached rhs first
    print(f"{sweep.name}: {len(sweep.cases)} cases, {sweep.cases[0].problem.simulation.duration:g}"
          f" s simulated each; {available_cpus()} CPUs available")

    before = others_busy()
    print(f"cores busy with other processes before the runs: {before:.2f}"
          + ("  (the machine is shared: a speed-up needs free cores)" if before > 0.3 else ""))
    serial, t1, busy1 = timed(sweep, 1)
    parallel, t2, busy2 = timed(sweep, args.jobs)
    for result in (serial, parallel):
        if result.n_failed:
            sys.exit(f"{result.n_failed} case(s) failed: {[r.error for r in result.results]}")
    same = all(math.isclose(a.metrics[m.name], b.metrics[m.name], rel_tol=1e-12, abs_tol=1e-15)
               for a, b in zip(serial.results, parallel.results) for m in METRICS)
    workers = len({r.worker for r in parallel.results})

    print(f"{'processes':>10} {'wall [s]':>9} {'busy cores':>11} {'workers':>8}")
    print(f"{1:>10} {t1:>9.2f} {busy1:>11.2f} {1:>8}")
    print(f"{parallel.jobs:>10} {t2:>9.2f} {busy2:>11.2f} {workers:>8}")
    print(f"speed-up {t1 / t2:.2f}x on {parallel.jobs} processes; identical tables: {same}; "
          f"under 2 minutes: {max(t1, t2) < 120}")


if __name__ == "__main__":
    main()
