"""Where the fixed cost of gaitopt's Dask LocalCluster goes, against the process pool's.

    python benchmarks/profile_dask_start.py [--repeat 3] [--jobs 2]

Each run is a fresh interpreter that imports gaitopt.cases (as a job has, before it starts
its workers), then times: importing ``distributed``; starting the workers
(:class:`gaitopt.parallel.Workers` until its executor is ready: for Dask the forkserver, the
scheduler, the nannies and the worker processes with their preload, ``distributed``'s import
included); the first round trip (one trivial case of gaitopt.cases per worker: a pool
worker imports gaitopt.cases for it, a Dask worker has it preloaded); and the close. The
settings are run alternated, ``--repeat`` times each (the best shown: other processes on a
shared machine only add time), and Dask's worker start method both ways: ``forkserver``
(gaitopt's) and ``spawn`` (Dask's default). The importing of ``distributed`` is timed in a
process of its own (a second import costs nothing).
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
if __name__ == "__main__":
    if method == "import":
        t0 = time.perf_counter()
        import distributed
        print(json.dumps({"import distributed": time.perf_counter() - t0}))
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


if __name__ == "__main__":
    main()
