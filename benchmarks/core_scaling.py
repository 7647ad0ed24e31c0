"""How much slower one multi-start case runs when both cores run one: the ceiling of any
2-worker speed-up on this machine, whatever the scheduling.

    python benchmarks/core_scaling.py [--repeat 3] [--cases 2]

Each run is one or two fresh processes at once (no Dask, no client: nothing else of
gaitopt's running), each importing gaitopt.cases, solving one start to fill its per-process
caches (the model, the NLP's pieces, the loaded libraries) and then timing ``--cases`` more
starts of the bench's multi-start (benchmarks/bench_sweep.py: problems/max_speed.yaml, 16
Sobol starts), by wall and by CPU time. Alone, a process has the other core to itself; as
one of two, both cores are busy. If the per-case CPU time grows by a factor k when two run
(the cores' shared caches and memory bandwidth, a lower clock with both busy, or a shared
physical core), 2 workers can be at most 2/k times faster than 1 on these cases; the
multi-start's target (1.7x) needs k <= 2/1.7 = 1.18 before its start and its tail are
counted. The settings are alternated, ``--repeat`` times; other processes only add time,
so the load is printed with each run.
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
sys.path.insert(0, sys.argv[1])
from bench_sweep import multistart_problem
from gaitopt.cases import optimize_case
from gaitopt.studies import multistart_tasks
tasks, _ = multistart_tasks(multistart_problem(16))
first, count = int(sys.argv[2]), int(sys.argv[3])
optimize_case(tasks[first].argument)                  # the per-process caches filled
w0, c0 = time.perf_counter(), time.process_time()
for i in range(first + 1, first + 1 + count):
    optimize_case(tasks[i].argument)
print(json.dumps({"wall": time.perf_counter() - w0, "cpu": time.process_time() - c0}))
"""


def run(processes: int, cases: int) -> list[dict[str, float]]:
    """``processes`` children at once, each timing the same ``cases`` starts (after one to
    warm up): their wall and CPU times [s]."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), os.environ.get("PYTHONPATH", "")])}
    children = [subprocess.Popen([sys.executable, "-c", CHILD, str(ROOT / "benchmarks"), "0",
                                  str(cases)], env=env, stdout=subprocess.PIPE, text=True)
                for _ in range(processes)]
    out = []
    for child in children:
        stdout, _ = child.communicate()
        if child.returncode:
            sys.exit(f"a child failed (exit {child.returncode})")
        out.append(json.loads(stdout.strip().splitlines()[-1]))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--cases", type=int, default=2, help="timed starts per process")
    args = parser.parse_args()
    best: dict[int, float] = {}
    for r in range(args.repeat):
        for n in (1, 2):
            load = os.getloadavg()[0]
            t0 = time.perf_counter()
            figures = run(n, args.cases)
            cpu = max(f["cpu"] for f in figures)
            best[n] = min(best.get(n, cpu), cpu)
            print(f"{n} process{'es' if n > 1 else ''} at once (load average {load:.2f}): "
                  + ", ".join(f"wall {f['wall']:.2f} s, CPU {f['cpu']:.2f} s" for f in figures)
                  + f"; {time.perf_counter() - t0:.1f} s in all", flush=True)
    k = best[2] / best[1]
    print(f"CPU time of {args.cases} starts (best of {args.repeat}): alone {best[1]:.2f} s, "
          f"two at once {best[2]:.2f} s each: k = {k:.3f}, so 2 workers at most {2 / k:.2f}x "
          "faster than 1 on these cases (before the start and the tail)")


if __name__ == "__main__":
    main()
