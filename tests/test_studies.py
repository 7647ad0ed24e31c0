"""The executor (gaitopt.parallel) and the studies (gaitopt.studies): case store, resume,
warm-start chains, Dask with a lost worker, optimisation sweeps, sampled starts, Pareto input.

Equalities of tables between runs are exact (to the 9 digits of the CSV): every case is the
same computation on the same compiled functions whichever process runs it, and a warm start
reads its predecessor's optimum from the store, where JSON keeps floats to the last bit.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing.forkserver
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

import gaitopt.parallel as parallel
import gaitopt.studies as studies
from gaitopt.cli import main
from gaitopt.parallel import (RECORD, WORKER_PRELOAD, Backend, CaseStore, PartialError, Task,
                              Workers, copy_cases, forkserver_ended, partial_folder,
                              partial_path, run_tasks, worker_environ)
from gaitopt.problem import problem_from_dict
from gaitopt.serialize import plain
from gaitopt.study_jobs import multistart_line
from gaitopt.studies import (OBJECTIVE_RTOL, OWN_GAIT, PARAMETER_TOL, Cluster,
                             EarlyFinalRun, angle_distance, case_id, cluster, final_start,
                             optimize_case, run_multistart, sampled_gaits, simulation_tasks,
                             sweep_tasks, warm_raw)
from gaitopt.spec import read_sweep as load_sweep

from .conftest import PROBLEMS, error_line

ROOT = Path(__file__).resolve().parents[1]


def _square(argument: dict) -> dict:
    """A task for the executor's own tests: its record says who computed it."""
    if argument.get("fail"):
        raise ValueError("asked to fail")
    return {"status": "ok", "value": argument["x"] ** 2, "worker": os.getpid(),
            "from": argument.get("from")}


def _after(argument: dict, record: dict) -> dict:
    return {**argument, "from": record["value"]}


# --------------------------------------------------------------------------- the executor
def test_store_resume_and_chains_serially(tmp_path):
    """Finished cases are read from the store and not run again; a chained case gets its
    predecessor's record (read from the store too); a failing case is recorded, not raised."""
    folder, found, _ = partial_folder(tmp_path / "out", "key1", "test", resume=False)
    assert found == 0 and folder == partial_path(tmp_path / "out")
    store = CaseStore(folder)
    store.put("a", {"status": "ok", "value": 100, "worker": -1})      # finished before
    tasks = [Task("a", _square, {"x": 1}), Task("b", _square, {"x": 2}, after="a",
                                                 prepare=_after),
             Task("c", _square, {"x": 3, "fail": True})]
    seen = []
    records = run_tasks(tasks, Backend("serial"), store,
                        on_record=lambda i, r, done, total: seen.append((i, done, total)))
    assert records["a"] == {"status": "ok", "value": 100, "worker": -1}   # not recomputed
    assert records["b"]["value"] == 4 and records["b"]["from"] == 100
    assert records["c"]["status"] == "failed" and "asked to fail" in records["c"]["error"]
    assert [s[0] for s in seen] == ["a", "b", "c"] and seen[-1][1:] == (3, 3)
    assert store.ids() == ["a", "b", "c"]
    assert not list(store.folder.glob(".*.tmp"))                  # written atomically
    # --resume of the same problem keeps them; another problem's partial run is refused
    assert partial_folder(tmp_path / "out", "key1", "test", resume=True)[1] == 3
    with pytest.raises(PartialError, match="another problem"):
        partial_folder(tmp_path / "out", "key2", "test", resume=True)
    assert partial_folder(tmp_path / "out", "key2", "test", resume=False)[1] == 0


def test_a_stored_record_edited_or_moved_is_computed_again(tmp_path):
    """A case file of the partial run edited to ``{"status": "ok"}`` was trusted by
    --resume (the table took it as the case's record); so would be a record edited in one
    field, another case's file copied in its place, or a file of another problem's partial
    run. The store seals each record (its text, case id and the run's key): any of these is
    not a finished case, is computed again, and is named in ``refused``."""
    folder = partial_folder(tmp_path / "out", "key1", "test", resume=False)[0]
    tasks = [Task(f"t{i}", _square, {"x": i}) for i in range(4)]
    first = run_tasks(tasks, Backend("serial"), CaseStore(folder))
    cases = folder / "cases"
    (cases / "t0.json").write_text('{"status": "ok"}')                      # hand-made
    edited = json.loads((cases / "t1.json").read_text())
    edited["record"]["value"] = 99                                        # one field
    (cases / "t1.json").write_text(json.dumps(edited))
    shutil.copy(cases / "t3.json", cases / "t2.json")                     # another case's
    other = partial_folder(tmp_path / "other", "key2", "test", resume=False)[0]
    run_tasks([Task("t3", _square, {"x": 5})], Backend("serial"), CaseStore(other))
    shutil.copy(other / "cases" / "t3.json", cases / "t3.json")           # another run's
    store = CaseStore(folder)
    assert partial_folder(tmp_path / "out", "key1", "test", resume=True)[1:] == \
        (0, ["t0", "t1", "t2", "t3"])
    again = run_tasks(tasks, Backend("serial"), store)
    assert again == first                                     # all four computed again
    assert CaseStore(folder).ids() == ["t0", "t1", "t2", "t3"]


def test_resume_says_which_stored_records_it_computed_again(tmp_path, capsys):
    """The CLI's --resume names the case files it did not trust (one line on stderr)."""
    from gaitopt.study_jobs import _resume_folder
    target = SimpleNamespace(path=tmp_path / "out")
    folder, store, _ = _resume_folder(target, "k", "sweep", False)
    store.put("case00001", {"status": "ok", "value": 1})
    (folder / "cases" / "case00002.json").write_text('{"status": "ok"}')
    _, store, found = _resume_folder(target, "k", "sweep", True)
    assert found == 1 and store.ids() == ["case00001"]
    err = capsys.readouterr().err
    assert "1 stored case record(s) not as this run wrote them" in err
    assert err.rstrip().endswith("computed again (case00002)")


def _strict(text: str):
    """json.loads refusing Python's NaN/Infinity tokens (not JSON)."""
    def refuse(token):
        raise ValueError(f"not JSON: {token}")
    return json.loads(text, parse_constant=refuse)


def test_copied_cases_are_strict_json_and_the_store_keeps_nan(tmp_path):
    """A record with an undefined value (an energy per distance at no speed, a failed
    case's metric): its copy in the result folder is strict JSON with null, as every
    result file; the store keeps NaN, so a resumed run reads back the very record (and a
    warm start its floats to the last bit)."""
    folder = partial_folder(tmp_path / "out", "k", "test", resume=False)[0]
    store = CaseStore(folder)
    record = {"status": "solver failed", "objective": float("nan"), "x": 0.1 + 0.2,
              "metrics": {"forward_speed": float("-inf"), "frequency": 1.0 / 3.0}}
    store.put("case00001", record)
    store.put("case00002", {"status": "ok", "value": 4})
    copy_cases(folder, tmp_path / "result")
    copies = sorted((tmp_path / "result" / "cases").glob("*.json"))
    assert [p.name for p in copies] == ["case00001.json", "case00002.json"]
    first = _strict(copies[0].read_text())
    assert first == {"status": "solver failed", "objective": None, "x": 0.1 + 0.2,
                     "metrics": {"forward_speed": None, "frequency": 1.0 / 3.0}}
    assert _strict(copies[1].read_text()) == {"status": "ok", "value": 4}
    again = CaseStore(folder).get("case00001")              # what --resume reads
    assert math.isnan(again["objective"]) and again["metrics"]["forward_speed"] == -math.inf
    assert again["x"] == record["x"] and again["metrics"]["frequency"] == 1.0 / 3.0


def test_a_folder_without_the_manifest_is_never_touched(tmp_path):
    mine = partial_path(tmp_path / "out")
    mine.mkdir()
    (mine / "notes.txt").write_text("user data")
    for resume in (False, True):
        with pytest.raises(PartialError, match="not a gaitopt partial-work folder"):
            partial_folder(tmp_path / "out", "k", "test", resume)
    assert (mine / "notes.txt").read_text() == "user data"


def test_pool_runs_chains_and_independent_cases(tmp_path):
    tasks = [Task(f"t{i}", _square, {"x": i}) for i in range(4)]
    tasks.append(Task("after", _square, {"x": 5}, after="t3", prepare=_after))
    records = run_tasks(tasks, Backend("pool", 2))
    assert [records[f"t{i}"]["value"] for i in range(4)] == [0, 1, 4, 9]
    assert records["after"]["from"] == 9
    assert {r["worker"] for r in records.values()} != {os.getpid()}   # ran in workers


def test_known_records_start_chains_and_orphans_are_refused():
    known = {"end": {"status": "ok", "value": 7}}
    out = run_tasks([Task("p", _square, {"x": 1}, after="end", prepare=_after)],
                    Backend("serial"), known=known)
    assert out["p"]["from"] == 7 and "end" not in out
    with pytest.raises(ValueError, match="not given"):
        run_tasks([Task("p", _square, {"x": 1}, after="nowhere")], Backend("serial"))


@pytest.mark.slow
def test_dask_local_cluster_survives_a_killed_worker(tmp_path):
    """A real LocalCluster of 2 workers; one worker process is killed (SIGKILL) once it has
    finished a case and holds more: its cases run again elsewhere, every case is recorded
    once, and the table equals a serial run's."""
    sweep = load_sweep(_short_sweep(tmp_path, 12))
    tasks = simulation_tasks(sweep)
    serial = run_tasks(tasks, Backend("serial"))
    store = CaseStore(tmp_path / "store")
    killed = []

    def kill_first(case_id, record, done, total):
        if not killed and done < total - 2:
            killed.append(record["worker"])
            os.kill(record["worker"], signal.SIGKILL)

    records = run_tasks(tasks, Backend("dask", 2), store, on_record=kill_first)
    assert killed and len(records) == len(tasks) == len(store.ids())
    assert all(r["status"] == "ok" for r in records.values())
    later = [r["worker"] for r in records.values()]
    assert later.count(killed[0]) < len(tasks)       # the others ran somewhere else
    for key, r in records.items():
        assert r["metrics"] == serial[key]["metrics"], key
        assert store.get(key)["metrics"] == r["metrics"]


def _worker_state(argument: dict) -> dict:
    """A task reporting its Dask worker's environment and preloads (the worker's own list:
    this module imports gaitopt.cases itself, so sys.modules could not tell)."""
    from distributed import get_worker       # (in the worker: distributed is running there)

    import dask

    parent = Path(f"/proc/{os.getppid()}")
    return {"status": "ok", "trim": os.environ.get("MALLOC_TRIM_THRESHOLD_"),
            "preloaded": [p.name for p in get_worker().preloads],
            "omp": os.environ.get("OMP_NUM_THREADS"),
            "profiler": dask.config.get("distributed.worker.profile.enabled"),
            "forked by": ("forkserver" if b"forkserver" in (parent / "cmdline").read_bytes()
                          else "another process"),
            "its threads": len(list((parent / "task").iterdir())),
            "worker": os.getpid(), "server": os.getppid()}


def test_local_cluster_workers_preload_and_keep_glibcs_malloc_defaults():
    """gaitopt's LocalCluster: workers start with gaitopt.cases imported, without Dask's
    MALLOC_TRIM_THRESHOLD_ (12 % more CPU per sweep case, gaitopt.parallel) and without the
    statistical profiler, the rest of Dask's worker environment kept (OMP_NUM_THREADS=1).
    They are forked by the standard library's forkserver, a process of one thread (no lock
    of another thread inherited). Workers started ahead
    serve two run_tasks calls (one worker process for both), and once released take no more
    cases. The forkserver ends with the cluster's close (it used to live as long as this
    interpreter), and the context's preload is set back."""
    assert worker_environ({"MALLOC_TRIM_THRESHOLD_": 65536, "OMP_NUM_THREADS": 1}) == {
        "OMP_NUM_THREADS": 1}
    preload = list(multiprocessing.forkserver._forkserver._preload_modules)
    backend = Backend("dask", 1)
    with Workers(backend) as workers:
        first = run_tasks([Task("env", _worker_state, {})], backend, workers=workers)
        again = run_tasks([Task("again", _worker_state, {})], backend, workers=workers)
        workers.release()
        with pytest.raises(RuntimeError, match="released"):
            run_tasks([Task("late", _worker_state, {})], backend, workers=workers)
        with pytest.raises(ValueError, match="workers of"):
            run_tasks([Task("other", _worker_state, {})], Backend("dask", 2), workers=workers)
    pid, server = first["env"].pop("worker"), first["env"].pop("server")
    assert forkserver_ended(timeout=60)
    with pytest.raises(ProcessLookupError):
        os.kill(server, 0)                         # (ended and reaped, not a zombie)
    assert multiprocessing.forkserver._forkserver._preload_modules == preload
    assert first["env"] == {"status": "ok", "trim": None, "preloaded": list(WORKER_PRELOAD),
                            "omp": "1", "profiler": False, "forked by": "forkserver",
                            "its threads": 1}
    assert again["again"]["worker"] == pid


def _holds_next(argument: dict) -> dict:
    """A case that waits (at most ``wait`` s) until its Dask worker holds another case ready
    to run, and says whether it did."""
    from distributed import get_worker       # (in the worker: distributed is running there)

    state = get_worker().state
    end = time.monotonic() + argument["wait"]
    while not state.ready and time.monotonic() < end:
        time.sleep(0.01)
    return {"status": "ok", "held": bool(state.ready), "worker": os.getpid()}


def test_a_local_cluster_worker_holds_its_next_case_while_one_runs():
    """gaitopt's LocalCluster sends each worker its next case while one runs
    (worker-saturation 2.0), so that a worker starts it as the last ends, not a round trip
    through the scheduler later (gaitopt.parallel). Every case but each worker's last sees
    one held; at Dask's 1.0 only the first case of each worker would (the first four cases
    go to the workers before any is queued), the others waiting here in vain."""
    # (each worker's last case waits it out: none comes after it; a held case is there
    # within milliseconds, gaitopt.parallel)
    tasks = [Task(f"c{i:02d}", _holds_next, {"wait": 2.0}) for i in range(12)]
    records = run_tasks(tasks, Backend("dask", 2))
    assert len({r["worker"] for r in records.values()}) == 2
    assert sum(r["held"] for r in records.values()) >= len(tasks) - 2


def test_the_forkservers_preload_holds_the_simulation_not_the_optimisation():
    """gaitopt.cases, which the forkserver imports for every Dask worker, imports what a
    simulation case runs and leaves the optimisation's modules to the first optimize_case
    (0.09 s of CPU off the cluster's start: gaitopt.cases)."""
    code = ("import sys, gaitopt.cases; print(sorted(m for m in sys.modules if "
            "m.startswith('gaitopt.optimize')), 'gaitopt.simulate' in sys.modules, "
            "'gaitopt.model.dynamics' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, env={**os.environ, "PYTHONPATH": os.pathsep.join(
                              [str(ROOT), os.environ.get("PYTHONPATH", "")])})
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["[]", "True", "True"]


HELD_PORT = r"""
import sys
from gaitopt.cases import per_distance
from gaitopt.parallel import Backend, Task, Workers, run_tasks

if __name__ == "__main__":
    backend = Backend("dask", 1)
    with Workers(backend) as workers:
        record = run_tasks([Task("one", per_distance, {"forward_speed": 0.0,
                                                        "energy_per_cycle": 0.0,
                                                        "frequency": 1.0})],
                           backend, workers=workers)
    print(record["one"])
"""


def _omp(argument: dict) -> dict:
    return {"status": "ok", "omp": os.environ.get("OMP_NUM_THREADS")}


USER_CONFIG = r"""
import sys
sys.path.insert(0, sys.argv[1])
from tests.test_studies import _omp
from gaitopt.parallel import Backend, Task, Workers, run_tasks

if __name__ == "__main__":
    backend = Backend("dask", 1)
    with Workers(backend) as workers:
        print(run_tasks([Task("omp", _omp, {})], backend, workers=workers)["omp"]["omp"])
    import os
    print(os.environ.get("OMP_NUM_THREADS"))
"""


def test_a_users_dask_configuration_reaches_the_forked_workers(tmp_path):
    """The forkserver starts with distributed's default pre-spawn environment before dask is
    imported (gaitopt.parallel._Dask); a user's Dask configuration that changes it starts
    the server again with theirs: the workers see OMP_NUM_THREADS as configured, and after
    the run the script's own environment has none again (the guess's and the user's values
    both set back)."""
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "mine.yaml").write_text(
        "distributed:\n  nanny:\n    pre-spawn-environ:\n      OMP_NUM_THREADS: 2\n")
    script = tmp_path / "user.py"
    script.write_text(USER_CONFIG)
    env = {**os.environ, "DASK_CONFIG": str(tmp_path / "config"),
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    env.pop("OMP_NUM_THREADS", None)
    done = subprocess.run([sys.executable, str(script), str(ROOT)], capture_output=True,
                          text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["2", "None"]


def test_a_library_callers_environment_is_as_it_was_after_a_dask_run(monkeypatch):
    """The forkserver's start sets Dask's pre-spawn environment in this process's os.environ
    (as Dask's nannies do before each worker: PYTHONHASHSEED, OMP_NUM_THREADS, ..., and
    their own __DASK_PARENT_PID); after
    the last cluster closes, a library caller's os.environ is as it was before the run: a
    variable it did not have is gone again, one it had has its value back, and one it set
    itself while the cluster ran is kept. (Without gaitopt.parallel.restore_environ the
    nannies' values stayed.)"""
    for name in ("PYTHONHASHSEED", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "__DASK_PARENT_PID"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    before = dict(os.environ)
    backend = Backend("dask", 1)
    with Workers(backend) as workers:
        record = run_tasks([Task("omp", _omp, {})], backend, workers=workers)
        assert (os.environ["OMP_NUM_THREADS"], os.environ["OPENBLAS_NUM_THREADS"]) == (
            "1", "1")                       # (set in this process during the run)
        os.environ["MKL_NUM_THREADS"] = "7"          # the caller's own, meanwhile
    assert record["omp"]["omp"] == "1"
    assert dict(os.environ) == {**before, "MKL_NUM_THREADS": "7"}


def test_the_forkserver_environment_is_the_nannies():
    """Dask's pre-spawn environment as its nanny sets it: strings, PYTHONHASHSEED 6640 unless
    configured (0 counts as unset), and a variable configured as None left out (Dask's way
    of not setting it), not set to the string 'None'."""
    assert parallel.server_environ({"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": None}) == {
        "OMP_NUM_THREADS": "1", "PYTHONHASHSEED": "6640"}
    assert parallel.server_environ({"PYTHONHASHSEED": 0}) == {"PYTHONHASHSEED": "6640"}
    assert parallel.server_environ({"PYTHONHASHSEED": 12}) == {"PYTHONHASHSEED": "12"}


def test_a_local_cluster_says_nothing_when_port_8787_is_taken(tmp_path):
    """Dask's scheduler serves HTTP on port 8787 unless told otherwise, and warns on stderr
    ("Perhaps you already have a cluster running?") when another program holds it, even with
    the dashboard off. gaitopt's LocalCluster listens on a free loopback port: with 8787 held
    here, a run's stderr has no such line. (Not "stderr is empty": under heavy load Dask's
    workers may log a heartbeat that raced the scheduler's close, another matter.)"""
    import socket

    holder = socket.socket()
    try:
        holder.bind(("", 8787))
        holder.listen()
    except OSError:                  # held already, by another program: the same situation
        pass
    script = tmp_path / "held.py"
    script.write_text(HELD_PORT)
    try:
        done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                              timeout=120, env={**os.environ, "PYTHONPATH": os.pathsep.join(
                                  [str(ROOT), os.environ.get("PYTHONPATH", "")])})
    finally:
        holder.close()
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "nan"
    assert "8787" not in done.stderr and "already have a cluster" not in done.stderr


def test_gaitopt_sweep_on_dask_prestarts_the_forkserver_and_ends_it(tmp_path):
    """``gaitopt sweep --executor dask`` starts its cluster's forkserver before it reads the
    problem (gaitopt.parallel.prestart_forkserver, its imports overlapping the job's): the
    cluster forks its workers from that server, the table is the pool's, to the digit, and
    the server is gone once the job is."""
    problem = _short_sweep(tmp_path, 4)
    assert main(["sweep", str(problem), "--quiet", "--jobs", "2", "--out",
                 str(tmp_path / "pool")]) == 0
    server = multiprocessing.forkserver._forkserver
    started: list[int | None] = []
    ended: list[int | None] = []
    prestart, end = parallel.prestart_forkserver, parallel.end_forkserver

    def recorded_prestart() -> None:
        prestart()
        started.append(server._forkserver_pid)

    def recorded_end() -> None:
        ended.append(server._forkserver_pid)          # (the cluster's, as it closes)
        end()

    parallel.prestart_forkserver, parallel.end_forkserver = recorded_prestart, recorded_end
    try:
        assert main(["sweep", str(problem), "--quiet", "--executor", "dask", "--jobs", "2",
                     "--out", str(tmp_path / "dask")]) == 0
    finally:
        parallel.prestart_forkserver, parallel.end_forkserver = prestart, end
    assert started and started[0] is not None and ended == started
    assert forkserver_ended(timeout=60)
    with pytest.raises(ProcessLookupError):
        os.kill(started[0], 0)
    assert ((tmp_path / "dask" / "sweep.csv").read_text()
            == (tmp_path / "pool" / "sweep.csv").read_text())


def _short_sweep(tmp_path: Path, n: int) -> Path:
    raw = yaml.safe_load((PROBLEMS / "paper_fig5.yaml").read_text())
    raw.update(name="short", robot=str(PROBLEMS / raw["robot"]))
    raw["simulation"].update(duration=4.0, average_cycles=2)
    raw["sweep"] = {"gait.angle_of_attack": [round(0.02 * i, 3) for i in range(n)]}
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


# --------------------------------------------------------------------------- bad input
def _optimize_raw(**optimize) -> dict:
    raw = yaml.safe_load((PROBLEMS / "max_speed.yaml").read_text())
    raw["robot"] = str(PROBLEMS / raw["robot"])
    raw["optimize"].update(optimize)
    if "pareto" in optimize:           # the front's objectives replace the objective
        del raw["optimize"]["objective"]
    return raw


@pytest.mark.parametrize("change, words", [
    ({"pareto": {"objectives": ["max_speed", "min_energy"], "points": 4}},
     ["optimize.pareto.objectives.1", "min_energy"]),
    ({"pareto": {"objectives": ["min_peak_moment", "min_energy_per_distance"], "points": 4},
      "min_speed": 0.3}, ["one of the two must be max_speed"]),
    ({"pareto": {"objectives": ["max_speed", "min_energy_per_distance"], "points": 4}},
     ["pareto: needs min_speed"]),
    ({"starts": {"sample": "halton", "count": 4, "over": ["gait.frequency"]}},
     ["optimize.starts"]),
    ({"starts": {"sample": "sobol", "count": 4, "over": ["gait.angle_of_attack"]}},
     ["fixed variable"]),
])
def test_bad_study_input_is_one_line_exit_2(change, words, tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(_optimize_raw(**change)))
    assert main(["optimize", str(path), "--quiet", "--out", str(tmp_path / "o")]) == 2
    line = error_line(capsys)
    assert all(w in line for w in words), line
    assert not (tmp_path / "o").exists()


def test_study_flags_on_one_optimisation_and_an_unreachable_scheduler_exit_2(tmp_path,
                                                                             capsys):
    path = tmp_path / "one.yaml"
    path.write_text(yaml.safe_dump(_optimize_raw()))
    assert main(["optimize", str(path), "--quiet", "--resume"]) == 2
    assert "--resume: for sampled starts" in error_line(capsys)
    sweep = _short_sweep(tmp_path, 2)
    start = time.perf_counter()
    assert main(["sweep", str(sweep), "--quiet", "--scheduler", "tcp://127.0.0.1:9",
                 "--out", str(tmp_path / "s")]) == 2
    assert time.perf_counter() - start < 10
    assert "--scheduler: cannot reach a Dask scheduler" in error_line(capsys)
    assert not (tmp_path / "s").exists() and not partial_path(tmp_path / "s").exists()


@pytest.mark.parametrize("address, words", [
    ("nonsense", "expected tcp://HOST:PORT"),              # no port (it was Dask's 5 s wait)
    ("tcp://127.0.0.1:x", "expected tcp://HOST:PORT"),
    ("127.0.0.1:{free}", "cannot reach a Dask scheduler"),  # no scheme: Dask's tcp, probed
])
def test_a_malformed_or_schemeless_scheduler_address_fails_at_once(address, words):
    with socket.socket() as s:              # a port nothing listens on (was bound, now closed)
        s.bind(("127.0.0.1", 0))
        free = s.getsockname()[1]
    address = address.format(free=free)
    start = time.perf_counter()
    with pytest.raises(parallel.SchedulerError, match=words):
        parallel.connect(address)
    assert time.perf_counter() - start < 2        # refused or malformed: no client's retries


def test_a_sweep_refuses_a_study_in_its_optimize_section(tmp_path, capsys):
    raw = _optimize_raw(starts={"sample": "sobol", "count": 2, "over": ["gait.frequency"]})
    raw["sweep"] = {"optimize.limits.joint_angle": [0.9, 1.0]}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    assert main(["sweep", str(path), "--quiet", "--out", str(tmp_path / "o")]) == 2
    assert "optimize.starts: not in a sweep" in error_line(capsys)


# --------------------------------------------------------------------------- studies
def test_sampled_starts_are_seeded_and_within_the_bounds():
    raw = _optimize_raw(starts={"sample": "latin_hypercube", "count": 6, "seed": 3,
                                "over": ["gait.frequency", "gait.phase_lags"]})
    problem = problem_from_dict(raw, "t.yaml", PROBLEMS)
    gaits = sampled_gaits(problem)
    assert gaits == sampled_gaits(problem_from_dict(raw, "t.yaml", PROBLEMS))   # seeded
    assert len(gaits) == 6
    V = problem.spec.optimize.variables
    freqs = sorted(g["frequency"] for g in gaits)
    assert all(V.frequency.min <= f <= V.frequency.max for f in freqs)
    # Latin hypercube: one start in each sixth of the frequency range
    width = (V.frequency.max - V.frequency.min) / 6
    assert [int((f - V.frequency.min) // width) for f in freqs] == list(range(6))
    assert all(len(g["phase_lags"]) == 3 and len(set(g["phase_lags"])) == 1 for g in gaits)
    sobol = dict(raw["optimize"]["starts"], sample="sobol", count=4)
    raw["optimize"]["starts"] = sobol
    assert sampled_gaits(problem_from_dict(raw, "t.yaml", PROBLEMS)) != gaits[:4]


def _optimum(objective: float, frequency: float, status: str = "verified") -> dict:
    return {"status": status, "objective": objective,
            "parameters": {"frequency": [frequency], "amplitudes": [0.2] * 5,
                           "phase_lags": [1.0] * 3, "fin_phase": [0.0]}}


def test_clustering_rule():
    """Within OBJECTIVE_RTOL and PARAMETER_TOL of the range: one optimum; else two; failed
    solves are not clustered; the best first."""
    problem = problem_from_dict(_optimize_raw(), "t.yaml", PROBLEMS)
    span = 2.5 - 0.5                                    # max_speed.yaml's frequency bounds
    records = {"s1": _optimum(-1.0, 2.0),
               "s2": _optimum(-1.0 * (1 - 0.5 * OBJECTIVE_RTOL), 2.0 + 0.5 * PARAMETER_TOL * span),
               "s3": _optimum(-1.0, 2.0 + 2 * PARAMETER_TOL * span),   # same value, elsewhere
               "s4": _optimum(-0.8, 1.0),
               "s5": _optimum(float("nan"), 1.0, status="solver failed")}
    found = cluster(records, problem)
    assert [c.members for c in found] == [("s1", "s2"), ("s3",), ("s4",)]


def test_clustering_compares_phases_on_the_circle():
    """Fin phases pi - 0.01 and -pi + 0.01 rad are 0.02 rad apart on the circle, within
    PARAMETER_TOL (0.01) of the fin phase's bound range 2 pi (0.063 rad): one optimum, as the
    CPG gives the same joint motion; 2 pi - 0.5 rad apart (0.5 on the circle) and the lags
    2 pi apart likewise, the fin phases far apart on the circle and near on the line: two."""
    problem = problem_from_dict(_optimize_raw(), "t.yaml", PROBLEMS)
    span = 2 * math.pi                                  # max_speed.yaml's fin phase range

    def at(fin_phase: float, lag: float = 1.0) -> dict:
        record = _optimum(-1.0, 2.0)
        record["parameters"].update(fin_phase=[fin_phase], phase_lags=[lag] * 3)
        return record

    assert PARAMETER_TOL * span > 0.02
    wrapped = {"a": at(math.pi - 0.01), "b": at(-math.pi + 0.01, 1.0 + 2 * math.pi)}
    assert [c.members for c in cluster(wrapped, problem)] == [("a", "b")]
    apart = {"a": at(math.pi - 0.01), "b": at(math.pi - 0.51)}
    assert [c.members for c in cluster(apart, problem)] == [("a",), ("b",)]
    assert angle_distance(3.0, -3.0) == pytest.approx(2 * math.pi - 6.0)
    assert angle_distance(0.3, 0.3 + 4 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_warm_start_sets_the_free_gait_variables_only():
    problem = problem_from_dict(_optimize_raw(), "t.yaml", PROBLEMS)
    record = _optimum(-1.0, 2.1)
    record["parameters"]["angle_of_attack"] = [0.3]             # fixed: not taken
    raw = warm_raw(problem.raw, record, problem, keep=("gait.phase_lags",))
    assert raw["gait"]["frequency"] == 2.1 and raw["gait"]["amplitudes"] == [0.2] * 5
    assert raw["gait"]["fin_phase"] == 0.0
    assert "angle_of_attack" not in raw["gait"]
    assert raw["gait"]["phase_lags"] == problem.raw["gait"]["phase_lags"]       # kept
    assert warm_raw(problem.raw, {"status": "failed"}, problem) is problem.raw
    problem_from_dict(raw, "t.yaml", PROBLEMS)                  # a valid problem


# --------------------------------------------------------------------------- optimisation sweeps
def _optimization_sweep(tmp_path: Path) -> Path:
    raw = _optimize_raw(objective="min_energy_per_distance", min_speed=0.3,
                        transcription={"intervals": 24, "substeps": 1},
                        verification={"settle_cycles": 0})
    raw["name"] = "osweep"
    raw["sweep"] = {"optimize.min_speed": [0.3, 0.35, 0.4],
                    "optimize.limits.joint_angle": [0.9, 1.0]}
    path = tmp_path / "osweep.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def _table(folder: Path) -> list[dict[str, str]]:
    with (folder / "sweep.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
def test_optimisation_sweep_interrupted_and_resumed(tmp_path, monkeypatch):
    """6 optimisations (3 along the warm-started first axis x 2): SIGINT once 2 cases are
    stored, then --resume: the table equals an uninterrupted run's, and the resumed run
    computed exactly the cases that were not stored (counted by the run token each record
    carries).

    Every run is one process running its cases one after another (``--jobs 1``): the
    interrupted one a ``gaitopt`` process (the signal's boundary), the uninterrupted and the
    resumed one this test's (a resume reads only the store on disk, which a process of its
    own would read the same way; in this process it spares one start of the CLI, its
    imports and its figure's matplotlib). What this test adds is the whole table through the
    CLI; the pool's side (2 workers, cases in flight at the interrupt, records computed in
    workers equal to this process's to the last bit) is the 200-case test's below. A case
    is the same computation whichever process runs it (the module docstring), so the tables
    must agree to the last digit all the same, and the pools' four worker processes are
    spared: ``gaitopt sweep`` of these 6 cases took 10.0 and 10.7 s of CPU with ``--jobs 1``
    against 16.4 and 12.7 s with ``--jobs 2`` (by turns, load 9-11)."""
    path = _optimization_sweep(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    whole = tmp_path / "whole"
    assert main(["sweep", str(path), "--quiet", "--jobs", "1", "--out", str(whole)]) == 0
    out = tmp_path / "out"
    cases = partial_path(out) / "cases"
    proc = subprocess.Popen([sys.executable, "-m", "gaitopt.cli", "sweep", str(path),
                             "--quiet", "--jobs", "1", "--out", str(out)],
                            env={**env, "GAITOPT_RUN_TOKEN": "first"}, cwd=tmp_path)
    deadline = time.monotonic() + 300
    while len(list(cases.glob("*.json"))) < 2 and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=30) == 130
    assert not out.exists()            # no result folder, no scratch: only the resume folder
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == [
        partial_path(out).name]
    stored = len(list(cases.glob("*.json")))
    assert 2 <= stored < 6
    # the run token, $GAITOPT_RUN_TOKEN of a process of its own, read at import
    monkeypatch.setattr(studies, "RUN_TOKEN", "second")
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", str(path), "--quiet", "--jobs", "1", "--out", str(out),
                 "--resume"]) == 0
    assert not partial_path(out).exists()
    runs = [json.loads(p.read_text())["run"] for p in sorted((out / "cases").glob("*.json"))]
    assert runs.count("first") == stored and runs.count("second") == 6 - stored
    assert _table(out) == _table(whole)
    rows = _table(out)
    assert all(r["status"] == "verified" for r in rows)
    speeds = [float(r["forward_speed [m/s]"]) for r in rows]
    floors = [float(r["optimize.min_speed"]) for r in rows]
    # the speed constraint is met to the verification's tolerance (1e-2 relative)
    assert all(s >= 0.99 * f for s, f in zip(speeds, floors))
    assert (out / "sweep.png").is_file()


def _large_sweep(tmp_path: Path, chain: int = 50) -> Path:
    """200 small optimisations: 4 warm-started chains of ``chain`` along the frequency's
    upper bound, one per servo torque (0.06-0.2 N*m: the servo envelope binds in about two
    thirds of the cases, the frequency bound in the others). Small so that a case costs
    ~0.7 s on an idle core (~1.8 s per worker with 2 workers on a loaded 2-core machine):
    frequency and fin phase free, the other variables fixed; 10 intervals x 2 RK4 substeps
    (the verification's node test, 1e-3 of the orbit's range, passes from 20 RK4 steps a
    cycle: at 10 x 1 it finds 1.4e-2); no run from rest (settle_cycles 0); 5 fine-grid
    points per interval. The verification is the full one otherwise: a case that fails it is
    recorded as not verified, and the table compares all the same."""
    raw = _optimize_raw(startup="free", transcription={"intervals": 10, "substeps": 2},
                        verification={"settle_cycles": 0, "grid_per_interval": 5},
                        variables={"frequency": {"min": 0.3, "max": 1.0},
                                   "amplitudes": {"fixed": True},
                                   "phase_lags": {"fixed": True},
                                   "fin_phase": {"min": -3.1416, "max": 3.1416}})
    raw["name"] = "large"
    raw["gait"]["frequency"] = 1.0
    raw["sweep"] = {"optimize.variables.frequency.max":
                    [round(0.6 + 0.6 * i / (chain - 1), 6) for i in range(chain)],
                    "optimize.limits.torque": [0.06, 0.08, 0.1, 0.2]}
    path = tmp_path / "large.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def _cell(value: float | None) -> str:
    """A float as the table writes it (9 digits; an undefined value, null in JSON: nan)."""
    return "nan" if value is None or math.isnan(value) else f"{value:.9g}"


def _records(folder: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))}


# a record's computed content (not who computed it, when, or how long it took)
COMPUTED = ("status", "objective", "return_status", "parameters", "metrics",
            "energy_per_distance", "active", "failures", "iterations", "paper_gait",
            "verified")


def test_a_resume_key_changes_with_the_robot_file_and_the_warm_start(tmp_path):
    """The resume key hashes what a run reads besides its problem mappings: each robot
    file's content and each initial_guess folder's manifest. Measured before: a sweep
    interrupted, its robot's head made 2.4 -> 4.0 kg, resumed its 10 stored cases of the
    old robot (0.6064 m/s where the new one swims 0.5907 m/s afresh) under the new name."""
    from gaitopt.parallel import problem_key
    from gaitopt.study_jobs import files_read

    robot = tmp_path / "robot.yaml"
    robot.write_text((PROBLEMS / "robots" / "ding2011_estimated.yaml").read_text())
    raw = _optimize_raw()
    raw["robot"] = str(robot)
    guess = tmp_path / "guess"
    shutil.copytree(ROOT / "results" / "max_speed", guess)
    raw["optimize"]["initial_guess"] = str(guess)

    def key() -> str:
        problem = problem_from_dict(raw, "p.yaml", tmp_path)
        return problem_key("starts", problem.raw, files_read([problem]))

    first = key()
    assert key() == first                                    # nothing changed: resumable
    robot.write_text(robot.read_text().replace("value: 2.4,", "value: 4.0,", 1))
    second = key()
    assert second != first
    manifest = guess / ".gaitopt-result.json"             # the warm start's folder rewritten
    written = json.loads(manifest.read_text())             # without its animation: another
    written["entries"].remove("race.gif")                  # folder, another key
    manifest.write_text(json.dumps(written))
    assert key() != second


def test_a_case_records_every_iteration_of_its_optimum(monkeypatch):
    """A case's ``iterations`` (sweep.csv, starts.csv, pareto.csv) are those of its chosen
    start's solve and of the re-solves that refined it, as ``summary.json``'s solver
    iterations + refine_iterations: the record held the last re-solve's alone (5 for a
    start whose solve took 37)."""
    from gaitopt.optimize import driver

    raw = _small()
    problem = problem_from_dict(raw, "max_speed.yaml (test variant)", PROBLEMS)
    result = driver.run(problem)
    solving = result.solving()
    assert solving["refine_iterations"] > 0        # refined: the last solve is not the first
    # (optimize_case imports driver.run when it runs: gaitopt.cases' module docstring)
    monkeypatch.setattr(driver, "run", lambda problem: result)
    record = optimize_case({"raw": raw, "where": "max_speed.yaml", "base_dir": str(PROBLEMS)})
    assert record["iterations"] == solving["iterations"] + solving["refine_iterations"]
    assert record["iterations"] > result.solution.iterations


@pytest.mark.slow
@pytest.mark.xdist_group("two_processes")    # never beside tests/test_interrupt.py (-n auto)
def test_a_200_case_optimisation_sweep_interrupted_half_way_and_resumed(tmp_path,
                                                                       monkeypatch):
    """The acceptance's 200 cases (:func:`_large_sweep`) on 2 pool workers: SIGINT once 100
    are stored, then --resume. Checked: the resumed run computed exactly the cases not
    stored (counted by the run token of each record), the interrupted run's records are in
    the result unchanged, the table is the records', and the resumed run's cases are what an
    uninterrupted run computes.

    That last check recomputes, in this process, the case of each chain the resumed run
    started with (its warm start read from the interrupted run's store) and the sweep's last
    case, from their predecessors' records, and asks for the same record to the last bit: a
    case is a deterministic function of its problem and its predecessor's optimum
    (tests/test_studies.py's module docstring), so by induction along each chain equal
    records mean an equal table. A second uninterrupted 200-case run would double the
    test's ~3 minutes; test_optimisation_sweep_interrupted_and_resumed compares whole
    tables of an interrupted and an uninterrupted run on a 6-case sweep."""
    n = 200
    path = _large_sweep(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    out = tmp_path / "out"
    cases = partial_path(out) / "cases"
    command = [sys.executable, "-m", "gaitopt.cli", "sweep", str(path), "--quiet",
               "--jobs", "2", "--out", str(out)]
    proc = subprocess.Popen(command, env={**env, "GAITOPT_RUN_TOKEN": "first"}, cwd=tmp_path)
    deadline = time.monotonic() + 900
    while len(list(cases.glob("*.json"))) < n // 2 and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 130
    assert not out.exists()
    before = {p.stem: p.read_text() for p in sorted(cases.glob("*.json"))}
    stored = len(before)
    assert n // 2 <= stored < n        # (cases in flight at the interrupt may finish)
    # the resumed run in this process (its pool's 2 workers are processes all the same): it
    # reads only the store on disk, as a process of its own would
    # the run token, $GAITOPT_RUN_TOKEN of a process of its own, read at import
    monkeypatch.setattr(studies, "RUN_TOKEN", "second")
    monkeypatch.chdir(tmp_path)
    again = main(command[3:] + ["--resume"])
    assert not partial_path(out).exists()
    records = _records(out / "cases")
    assert len(records) == n
    runs = {key: r["run"] for key, r in records.items()}
    assert [k for k, run in runs.items() if run == "first"] == sorted(before)
    assert list(runs.values()).count("second") == n - stored
    # the interrupted run's records, unchanged (the copies strict JSON: NaN as null; the
    # store's files hold each beside its seal)
    for key, text in before.items():
        assert records[key] == plain(json.loads(text)[RECORD]), key
    for text in (out / "cases").glob("*.json"):
        _strict(text.read_text())
    # the table is the records'; exit 0 only if every optimum is verified
    rows = _table(out)
    assert [r["case"] for r in rows] == [str(i + 1) for i in range(n)]
    for row in rows:
        r = records[case_id(int(row["case"]) - 1)]
        assert row["status"] == r["status"]
        assert row["objective"] == _cell(r["objective"])
        assert row["forward_speed [m/s]"] == _cell(r["metrics"]["forward_speed"])
        assert row["parameters"] == json.dumps(r["parameters"])
    verified = sum(r["status"] == "verified" for r in rows)
    assert again == (0 if verified == n else 1)
    assert verified >= 0.9 * n                  # (one of 200 failed the fine-grid test)
    assert sum("envelope_limit" in r["active_limits"] for r in rows) >= n // 2
    # the resumed run's cases are an uninterrupted run's: recomputed here
    tasks = {t.id: t for t in sweep_tasks(load_sweep(path))}
    heads = [t.id for t in tasks.values() if runs[t.id] == "second" and t.after is not None
             and runs[t.after] == "first"]
    assert heads                                   # some chain was cut half way
    for key in [*heads, case_id(n - 1)]:
        task = tasks[key]
        argument = task.prepare(task.argument, records[task.after])
        fresh = plain(optimize_case(argument))
        assert {k: fresh[k] for k in COMPUTED} == {k: records[key][k] for k in COMPUTED}, key


def test_check_describes_the_studies(capsys):
    assert main(["check", str(PROBLEMS / "pareto_speed_energy.yaml")]) == 0
    assert ("a Pareto front of max_speed and min_energy_per_distance: 10 optimisations"
            in capsys.readouterr().out)


def test_check_names_each_transcription_of_a_sweep_over_it(tmp_path, capsys):
    """A sweep over the transcription's size names each size (it said "20 intervals x 1
    substep each" of a sweep over 20 and 40 intervals, the first case's)."""
    raw = _optimize_raw()
    raw["sweep"] = {"optimize.transcription.intervals": [20, 40]}
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(raw))
    assert main(["check", str(path)]) == 0
    assert ("(20 intervals x 1 substep or 40 intervals x 1 substep by case, warm-started "
            "along optimize.transcription.intervals)") in capsys.readouterr().out


# --------------------------------------------------------------------------- end to end
def _small(**optimize) -> dict:
    """max_speed.yaml without the settling check: a few seconds a solve (its 40 intervals:
    at 24 the fastest gait's limit violations between the nodes exceed the verification's
    1e-2)."""
    return _optimize_raw(transcription={"intervals": 40, "substeps": 1},
                         verification={"settle_cycles": 0}, **optimize)


@pytest.mark.slow
def test_sampled_multistart_end_to_end(tmp_path, capsys):
    """3 Latin-hypercube starts, one process: every start is recorded, the clusters cover
    the solved starts, and the full report is of the best verified optimum."""
    raw = _small(starts={"sample": "latin_hypercube", "count": 3, "seed": 0,
                         "over": ["gait.frequency", "gait.fin_phase"]})
    path = tmp_path / "ms.yaml"
    path.write_text(yaml.safe_dump(raw))
    out = tmp_path / "out"
    code = main(["optimize", str(path), "--quiet", "--executor", "serial", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    data = json.loads((out / "multistart.json").read_text())
    assert data["n_starts"] == 3 and len(list((out / "cases").glob("start*.json"))) == 3
    assert sum(c["reached_by"] for c in data["distinct_optima"]) <= 3
    best = min((c for c in data["distinct_optima"] if c["status"] == "verified"),
               key=lambda c: c["objective"])
    assert data["best_verified"] == best["best_start"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "verified"
    # The driver solves from the problem's gait and from the best start's optimum and keeps
    # the better: before its refinement, at least as good as the best start's (to IPOPT's
    # tol). The refinement then backs the limits off by the violations it finds between the
    # nodes (here ~0.5 %), from that solution and not from the start's own, so the reported
    # optimum may differ from the start's by up to that fraction (speed changes less than
    # proportionally with a limit: at the 40-interval optimum, 1.4e-4 for a 4.8e-3 back-off).
    chosen = next(s for s in summary["starts"] if s.get("chosen"))
    scale = abs(best["objective"])
    assert chosen["objective"] <= best["objective"] + 1e-6 * scale
    backoff = max((max(r["backoff"].values()) for r in chosen["refinements"]), default=0.0)
    assert summary["objective"]["value"] <= best["objective"] + (backoff + 1e-6) * scale
    assert "Distinct local optima" in (out / "multistart.md").read_text()
    # the summary line: the best start's figures together, the final run's together
    printed = capsys.readouterr().out
    assert (f"objective {best['objective']:.6g}, forward speed "
            f"{best['forward_speed'] * 100:.2f} cm/s; final run") in printed
    assert (f": objective {summary['objective']['value']:.6g}, forward speed "
            f"{summary['comparison']['optimised']['forward_speed'] * 100:.2f} cm/s "
            "(verified)") in printed
    assert f"final run from {data['final_run_from']}: " in printed
    # the problem's own gait was solved with the starts; the final run once, from the best
    assert (out / "cases" / "own_gait.json").is_file()
    assert [s["start"] for s in summary["starts"]] == [{"initial_guess":
                                                        data["final_run_from"]}]


@pytest.mark.slow
def test_the_final_run_begun_during_the_last_start_is_the_final_run():
    """On workers, a multi-start's final run begins in a thread of this process as soon as
    one start is left running, from the best optimum in so far (studies.EarlyFinalRun); it
    is kept only when the last start leaves that choice unchanged. Either way the final
    optimum is the one-process run's, to the last bit; an early run from another choice
    than the final one is dropped, not returned. (Which of the two happens here depends on
    the order the starts finish in: that it is kept when it should be is tested below with
    stubbed solves, test_the_early_final_run_is_kept_only_if_the_last_start_changes_nothing.)"""
    raw = _small(starts={"sample": "latin_hypercube", "count": 3, "seed": 0,
                         "over": ["gait.frequency", "gait.fin_phase"]})
    problem = problem_from_dict(raw, "multistart", ROOT)
    serial = run_multistart(problem, Backend("serial"))
    pooled = run_multistart(problem, Backend("pool", 2))
    assert serial.final is not None and not serial.wall_times["final_early"]
    assert pooled.final_source == serial.final_source
    assert pooled.final.solution.objective == serial.final.solution.objective
    assert (pooled.final.solution.w == serial.final.solution.w).all()
    assert pooled.wall_times["final_solve"] > 0
    chosen = final_start(serial.records, serial.own, problem)
    early = EarlyFinalRun(problem, None)
    early.start({**serial.records, OWN_GAIT: serial.own})
    assert early.result((dict(chosen[0]), chosen[1])) is None      # another record
    assert not early.kept


class _InOrder:
    """Workers whose executor hands back canned records one at a time, in a given order of
    ids (the real run_tasks drives it): a multi-start's arrivals made deterministic."""

    def __init__(self, backend: Backend, records: dict[str, dict], order: list[str]):
        self.backend, self.records, self.order = backend, records, order
        self.submitted: set[str] = set()

    def executor(self) -> "_InOrder":
        return self

    def release(self) -> None:
        pass

    def submit(self, function, argument, key: str) -> str:
        self.submitted.add(key)
        return key

    def wait_any(self, handles: list[str]):
        key = next(k for k in self.order if k in handles)
        yield key, self.records[key]


@pytest.mark.parametrize("last, kept", [(-0.40, True), (-0.60, False)])
def test_the_early_final_run_is_kept_only_if_the_last_start_changes_nothing(
        monkeypatch, last, kept):
    """run_multistart on workers begins the final run in a thread when one start is left
    (studies.EarlyFinalRun), from the best optimum in so far (start0002's, -0.5). A last
    start that is worse (-0.4) leaves that choice: the early run is the final run, the only
    solve, and final_early says so. A better one (-0.6) changes it: the early run is
    dropped and the final run solved again, in this thread, from the new choice. (Solves
    stubbed: each returns where it started from and in which thread it ran.)"""
    raw = _small(starts={"sample": "latin_hypercube", "count": 3, "seed": 0,
                         "over": ["gait.frequency", "gait.fin_phase"]})
    problem = problem_from_dict(raw, "multistart", ROOT)
    solves: list[SimpleNamespace] = []

    def solve(problem, stage=None, guess=None):
        solves.append(SimpleNamespace(guess=guess, thread=threading.current_thread().name))
        return solves[-1]

    monkeypatch.setattr(studies, "optimize_run", solve)
    monkeypatch.setattr(studies, "warm_start_of", lambda record, source: record["id"])
    objectives = {OWN_GAIT: -0.1, "start0001": -0.3, "start0002": -0.5, "start0003": last}
    records = {k: {"id": k, "status": "verified", "objective": f, "parameters": {}}
               for k, f in objectives.items()}
    backend = Backend("pool", 2)
    workers = _InOrder(backend, records, list(objectives))
    outcome = run_multistart(problem, backend, workers=workers)
    assert workers.submitted == set(objectives)
    best = "start0002" if kept else "start0003"
    assert outcome.final_source == f"{best}'s optimum" and outcome.final.guess == best
    assert outcome.wall_times["final_early"] is kept
    assert [s.guess for s in solves] == (["start0002"] if kept else ["start0002", best])
    assert outcome.final.thread == ("gaitopt-final-run" if kept else "MainThread")


def test_multistart_line_pairs_each_runs_figures():
    """The best start's objective beside its own speed, the final run's beside its own
    (they differ by up to the refinement's back-off): never one run's objective beside the
    other's speed."""
    best = Cluster("start0003", ("start0003", "start0007"), -0.51,
                   {"metrics": {"forward_speed": 0.51}})
    final = SimpleNamespace(solution=SimpleNamespace(objective=-0.505), verified=True,
                            comparison=lambda: {"optimised": {"forward_speed": 0.505}})
    line = multistart_line(best, 16, final, "start0003's optimum")
    assert line == ("best start start0003 (reached by 2/16): objective -0.51, forward speed "
                    "51.00 cm/s; final run from start0003's optimum: objective -0.505, "
                    "forward speed 50.50 cm/s (verified)")


@pytest.mark.slow
def test_pareto_front_end_to_end(tmp_path, capsys):
    """3 points between the energy optimum at 0.3 m/s and the fastest gait: verified, the
    speed constraint met (the verification's 1e-2), energy per distance rising with speed."""
    raw = _small(min_speed=0.3, pareto={"objectives": ["max_speed",
                                                      "min_energy_per_distance"],
                                        "points": 3})
    path = tmp_path / "pf.yaml"
    path.write_text(yaml.safe_dump(raw))
    out = tmp_path / "out"
    code = main(["optimize", str(path), "--quiet", "--jobs", "2", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    with (out / "pareto.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3 and all(r["status"] == "verified" for r in rows)
    speeds = [float(r["forward_speed [m/s]"]) for r in rows]
    floors = [float(r["min_speed [m/s]"]) for r in rows]
    energy = [float(r["energy_per_distance [J/m]"]) for r in rows]
    assert floors[0] == pytest.approx(0.3, rel=1e-3)
    assert all(s >= 0.99 * f for s, f in zip(speeds, floors))
    assert energy == sorted(energy) and speeds == sorted(speeds)
    assert (out / "pareto.png").stat().st_size > 10_000
