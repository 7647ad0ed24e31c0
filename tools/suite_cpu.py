"""Where the test suite's time goes: CPU per test, and which worker ran what, when.

As a pytest plugin (no conftest change; works with and without pytest-xdist)::

    SUITE_CPU_LOG=/tmp/suite-cpu PYTHONPATH=$PWD python -m pytest -q -n 2 --dist loadgroup \
        -p tools.suite_cpu

Each process (the controller and every xdist worker) appends one JSON line per test to
``$SUITE_CPU_LOG.<worker>.jsonl``: the test's id, its xdist group, the worker, its wall start
and end (``time.time()``) and its CPU: the test process's own (``time.process_time()``) and
its reaped children's (``resource.getrusage(RUSAGE_CHILDREN)``: gcc, ``gaitopt`` processes,
pool workers), setup, call and teardown together. CPU rather than wall because the machine is
shared: wall time measures the other sessions' load as much as the test. A module fixture's
cost lands on the first test that needs it. A child not yet reaped when the test ends (a
Dask worker reaped at exit) is not counted anywhere.

As a script, the report::

    python tools/suite_cpu.py /tmp/suite-cpu [--top 40]

ranks the tests by CPU, sums them per file and per xdist group, and draws each worker's
timeline: its busy span, its last tests and when the other worker went idle, so that a long
serial tail (a group pinning minutes of work on one worker) shows as the difference between
the two workers' end times.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from collections import defaultdict
from pathlib import Path

import pytest


def _cpu() -> tuple[float, float]:
    """(this process's CPU, its reaped children's CPU), user + system, seconds."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time(), children.ru_utime + children.ru_stime


def _group(item) -> str:
    marker = item.get_closest_marker("xdist_group")
    if marker is None:
        return ""
    return str(marker.args[0] if marker.args else marker.kwargs.get("name", ""))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Time one test's setup, call and teardown; append its record to this worker's log."""
    log = os.environ.get("SUITE_CPU_LOG")
    start, (own0, children0) = time.time(), _cpu()
    yield
    if not log:
        return
    end, (own1, children1) = time.time(), _cpu()
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    record = {"test": item.nodeid, "group": _group(item), "worker": worker,
              "start": start, "end": end, "cpu": own1 - own0, "children": children1 - children0}
    with open(f"{log}.{worker}.jsonl", "a", encoding="utf-8") as out:
        out.write(json.dumps(record) + "\n")


def _read(prefix: str) -> list[dict]:
    base = Path(prefix)
    records = []
    for path in sorted(base.parent.glob(base.name + ".*.jsonl")):
        records += [json.loads(line) for line in path.read_text().splitlines() if line]
    if not records:
        raise SystemExit(f"no records under {prefix}.*.jsonl")
    return records


def report(prefix: str, top: int = 40) -> None:
    """Print the ranking, the sums per file and per group, and the workers' timelines."""
    records = _read(prefix)
    for r in records:
        r["total"] = r["cpu"] + r["children"]
    t0 = min(r["start"] for r in records)
    total = sum(r["total"] for r in records)
    print(f"{len(records)} tests, {total:.0f} s CPU in tests "
          f"({sum(r['children'] for r in records):.0f} s of it in children), "
          f"span {max(r['end'] for r in records) - t0:.0f} s wall")

    print(f"\ntop {top} tests by CPU (s: own + children; wall)")
    for r in sorted(records, key=lambda r: -r["total"])[:top]:
        print(f"{r['total']:7.1f} = {r['cpu']:6.1f} + {r['children']:6.1f}  "
              f"{r['end'] - r['start']:6.1f}  {r['worker']:>5}  {r['test']}")

    for title, key in (("file", lambda r: r["test"].split("::")[0]),
                       ("xdist group", lambda r: r["group"] or "-")):
        sums, counts = defaultdict(float), defaultdict(int)
        for r in records:
            sums[key(r)] += r["total"]
            counts[key(r)] += 1
        print(f"\nCPU per {title}")
        for name, cpu in sorted(sums.items(), key=lambda kv: -kv[1]):
            print(f"{cpu:7.1f}  {counts[name]:4d} tests  {name}")

    print("\nworkers (wall seconds from the first test's start)")
    by_worker = defaultdict(list)
    for r in records:
        by_worker[r["worker"]].append(r)
    for worker, rows in sorted(by_worker.items()):
        rows.sort(key=lambda r: r["start"])
        busy = sum(r["end"] - r["start"] for r in rows)
        cpu = sum(r["total"] for r in rows)
        print(f"{worker}: {len(rows)} tests, {rows[0]['start'] - t0:.0f}-{rows[-1]['end'] - t0:.0f} s, "
              f"busy {busy:.0f} s, {cpu:.0f} s CPU; last tests:")
        for r in rows[-5:]:
            print(f"    {r['start'] - t0:6.0f}-{r['end'] - t0:6.0f}  {r['total']:6.1f} s CPU  {r['test']}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("prefix", help="the SUITE_CPU_LOG prefix of a run")
    parser.add_argument("--top", type=int, default=40)
    args = parser.parse_args()
    report(args.prefix, args.top)
