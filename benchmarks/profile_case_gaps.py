"""How long a worker waits between two of its cases: the process pool against Dask.

    python benchmarks/profile_case_gaps.py [--repeat 3] [--cases 40] [--nap 0.05]
                                           [--saturation 1.0 2.0]

Each setting runs ``--cases`` cases that sleep ``--nap`` seconds on 2 workers (started and
warmed by one case each first, so that only the cases' succession is timed), through
:func:`gaitopt.parallel.run_tasks`: on the process pool and on gaitopt's Dask LocalCluster
at each ``distributed.scheduler.worker-saturation`` given (1.0: a worker is sent its next
case when the last has finished, a round trip through the scheduler; 2.0: it holds the next
one while one runs, gaitopt's setting). A sleeping case takes no CPU, so the gaps are the
executor's own: each worker's time between the end of one case and the start of its next,
by its own clock, and the wall time against the ideal ``cases x nap / 2``. The settings run
alternated, ``--repeat`` times each; printed with the load average (the machine may be
shared: a gap waits for a core when others hold them).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

if __name__ != "__mp_main__":       # (a spawned pool worker runs this file again: skip)
    import gaitopt.parallel as parallel  # noqa: E402
    from gaitopt.parallel import Backend, Task, Workers, forkserver_ended, run_tasks  # noqa: E402

SATURATION = "distributed.scheduler.worker-saturation"


def nap(seconds: float) -> dict:
    """A case that sleeps: its start and end by the worker's clock."""
    began = time.time()
    time.sleep(seconds)
    return {"status": "ok", "began": began, "ended": time.time(), "worker": os.getpid()}


def run(kind: str, saturation: float | None, cases: int, seconds: float):
    """Wall time of the cases, and each gap between a worker's cases [s]."""
    saved = dict(parallel.LOCAL_CLUSTER_CONFIG)
    if saturation is not None:
        parallel.LOCAL_CLUSTER_CONFIG[SATURATION] = saturation
    backend = Backend(kind, 2)
    try:
        with Workers(backend) as workers:
            run_tasks([Task(f"warm{i}", nap, 0.0) for i in range(2)], backend,
                      workers=workers)
            t0 = time.perf_counter()
            records = run_tasks([Task(f"t{i:04d}", nap, seconds) for i in range(cases)],
                                backend, workers=workers)
            wall = time.perf_counter() - t0
        forkserver_ended()
    finally:
        parallel.LOCAL_CLUSTER_CONFIG.clear()
        parallel.LOCAL_CLUSTER_CONFIG.update(saved)
    by_worker: dict[int, list[tuple[float, float]]] = {}
    for r in records.values():
        by_worker.setdefault(r["worker"], []).append((r["began"], r["ended"]))
    gaps = [b[0] - a[1] for spans in by_worker.values()
            for a, b in zip(sorted(spans), sorted(spans)[1:])]
    return wall, gaps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--cases", type=int, default=40)
    parser.add_argument("--nap", type=float, default=0.05, help="each case's sleep [s]")
    parser.add_argument("--saturation", type=float, nargs="+", default=[1.0, 2.0])
    args = parser.parse_args()
    settings = [("pool", None), *(("dask", s) for s in args.saturation)]
    print(f"load average before: {os.getloadavg()[0]:.2f}; {args.cases} cases of "
          f"{args.nap:g} s on 2 workers: ideal {args.cases * args.nap / 2:.2f} s")
    results: dict[tuple, list] = {s: [] for s in settings}
    for _ in range(args.repeat):
        for kind, saturation in settings:
            results[kind, saturation].append(run(kind, saturation, args.cases, args.nap))
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    for (kind, saturation), runs in results.items():
        name = "process pool" if kind == "pool" else f"Dask, saturation {saturation:g}"
        print(f"  {name:24s} " + "; ".join(
            f"wall {wall:.2f} s, gap mean {1000 * sum(g) / len(g):.1f} ms, "
            f"max {1000 * max(g):.0f} ms" for wall, g in runs))


if __name__ == "__main__":
    main()
