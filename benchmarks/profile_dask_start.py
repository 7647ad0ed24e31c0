"""Where the fixed cost of gaitopt's Dask LocalCluster goes, against the process pool's.

    python benchmarks/profile_dask_start.py [--repeat 3] [--jobs 2]

Each run is a fresh interpreter that imports gaitopt.cases (as a job has, before it starts
its workers), then times: importing ``distributed``; starting the workers
(:class:`gaitopt.parallel.Workers` until its executor is ready: for Dask the forkserver, the
scheduler, the nannies and the worker processes with their preload, ``distributed``'s import
included); the first round trip (one trivial case of gaitopt.cases per worker: a pool
worker imports gaitopt.cases for it, a Dask worker has it preloaded); and the close (the
forkserver's own exit after it runs in a thread: :func:`gaitopt.parallel.end_forkserver`). The
settings are run alternated, ``--repeat`` times each (the best shown: other processes on a
shared machine only add time), and Dask's worker start method both ways: ``forkserver``
(gaitopt's) and ``spawn`` (Dask's default). The importing of ``distributed`` is timed in a
process of its own (a second import costs nothing).

Then Dask's own CPU time while the workers run cases that sleep (20 cases of 1 s on the
workers, so that whatever CPU is used is Dask's: the event loops' ticks, the monitors, the
heartbeats, work stealing): this process's (scheduler, nannies, client) and the workers',
in % of a core, with Dask's defaults for those chores and with gaitopt's
(:data:`gaitopt.parallel.LOCAL_CLUSTER_CONFIG`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
import gaitopt.cases
from gaitopt.cases import per_distance
import gaitopt.parallel as parallel
from gaitopt.parallel import Backend, Task, Workers, run_tasks
kind, method, jobs = sys.argv[1], sys.argv[2], int(sys.argv[3])
CHORES = ("distributed.admin.tick.interval", "distributed.admin.system-monitor.interval",
          "distributed.worker.memory.monitor-interval",
          "distributed.scheduler.worker-saturation", "distributed.scheduler.work-stealing")

def cpu():
    import resource
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime

def sleep_case(seconds):
    import os
    time.sleep(seconds)
    return {"cpu": cpu(), "pid": os.getpid()}

def chores(backend, cases=20):
    with Workers(backend) as workers:
        run_tasks([Task(f"w{i}", sleep_case, 0.0) for i in range(backend.jobs)], backend,
                  workers=workers)
        c0, t0 = cpu(), time.perf_counter()
        records = run_tasks([Task(f"s{i}", sleep_case, 1.0) for i in range(cases)], backend,
                            workers=workers)
        c1, t1 = cpu(), time.perf_counter()
    by_worker = {}
    for r in records.values():
        by_worker.setdefault(r["pid"], []).append(r["cpu"])
    # (a worker's CPU between the ends of its first and its last sleep: its chores)
    workers = sum(max(v) - min(v) for v in by_worker.values())
    return {"this process [% of a core]": 100 * (c1 - c0) / (t1 - t0),
            "workers [% of a core]": 100 * workers / (t1 - t0)}

if __name__ == "__main__":
    if method == "import":
        t0 = time.perf_counter()
        import distributed
        print(json.dumps({"import distributed": time.perf_counter() - t0}))
        sys.exit()
    if method.startswith("chores"):
        if method == "chores, Dask's defaults":
            for key in CHORES:
                parallel.LOCAL_CLUSTER_CONFIG.pop(key)
        print(json.dumps(chores(Backend("dask", jobs))))
        sys.exit()
    if kind == "dask":
        parallel.LOCAL_CLUSTER_CONFIG["distributed.worker.multiprocessing-method"] = method
    backend = Backend(kind, jobs)
    figures = {"forward_speed": 0.0, "energy_per_cycle": 0.0, "frequency": 1.0}
    t0 = time.perf_counter()
    workers = Workers(backend)
    workers.executor()
    t1 = time.perf_counter()
    run_tasks([Task(f"t{i}", per_distance, figures) for i in range(jobs)], backend,
              workers=workers)
    t2 = time.perf_counter()
    workers.close()
    t3 = time.perf_counter()
    print(json.dumps({"start": t1 - t0, "first round trip": t2 - t1, "close": t3 - t2,
                      "total": t3 - t0}))
"""


def run(kind: str, method: str, jobs: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", CHILD, kind, method, str(jobs)], check=True,
                         env=env, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    settings = [("dask", "import"), ("pool", "spawn"), ("dask", "forkserver"),
                ("dask", "spawn")]
    runs: dict[tuple[str, str], list[dict[str, float]]] = {s: [] for s in settings}
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    for _ in range(args.repeat):
        for kind, method in settings:
            runs[kind, method].append(run(kind, method, args.jobs))
    print(f"load average after: {os.getloadavg()[0]:.2f}; best of {args.repeat}, "
          f"{args.jobs} workers [s]:")
    for (kind, method), rs in runs.items():
        best = {k: min(r[k] for r in rs) for k in rs[0]}
        name = "import distributed" if method == "import" else \
            ("process pool" if kind == "pool" else f"Dask, {method}")
        print(f"  {name:20s} " + "  ".join(f"{k} {v:.2f}" for k, v in best.items()))
    print("Dask's chores while its workers sleep (20 cases of 1 s; best of "
          f"{args.repeat}):")
    chores = {m: [] for m in ("chores, Dask's defaults", "chores, gaitopt's")}
    for _ in range(args.repeat):
        for method in chores:
            chores[method].append(run("dask", method, args.jobs))
    for method, rs in chores.items():
        best = {k: min(r[k] for r in rs) for k in rs[0]}
        print(f"  {method:25s} " + "  ".join(f"{k} {v:.1f}" for k, v in best.items()))


if __name__ == "__main__":
    main()
