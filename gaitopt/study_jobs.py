"""Command-line jobs of the studies: parallel, resumable sweeps, multi-starts and fronts.

Called by :mod:`gaitopt.cli` for ``gaitopt sweep`` (every sweep run with ``--resume``,
``--scheduler`` or ``--executor dask``, and every sweep of optimisations) and ``gaitopt
optimize`` (sampled starts, Pareto fronts). Outputs as for every job (:mod:`gaitopt.output`:
checked and locked first, written atomically). The cases' records go to a resume folder
next to the result folder, ``.NAME.gaitopt-resume/`` (manifest-marked; distinct from the
scratch folders ``.NAME.gaitopt-partial-PID-XXXX`` of :mod:`gaitopt.output`), as each
finishes; ``--resume`` continues from it; a finished run copies them into ``cases/`` of the
result folder and removes it. An interrupted run (SIGINT, SIGTERM: :mod:`gaitopt.interrupt`)
writes no result folder and keeps its resume folder.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Callable

from .api import problem_inputs
from .codegen.cache import sha256_of
from .optimize.driver import OptimizationResult
from .spec.optimize import SampledStarts
from .optimize.warm_start import folder_of
from .output import MANIFEST, Outputs, default_folder, named_target
from .parallel import (Backend, CaseStore, PartialError, SchedulerError, Workers, connect,
                       copy_cases, partial_folder, problem_key, run_tasks)
from .spec import Problem, ProblemError
from .report.pareto_figure import save_pareto
from .report.sweep_figures import sweep_figures
from .serialize import dumps
from .studies import (OPT_COLUMNS, Cluster, best_verified, multistart_markdown,
                      multistart_rows, optimization_rows, pareto_ends,
                      pareto_objectives, pareto_retries, pareto_rows, pareto_speeds,
                      pareto_tasks,
                      point_id, run_multistart, save_table, simulation_tasks, sweep_result,
                      sweep_tasks)
from .sweep import Sweep, available_cpus, simulator_for


EXIT_OK, EXIT_FAILED = 0, 1
Progress = Callable[[str, int, bool], Any]      # cli.case_progress


def backend_for(args: argparse.Namespace, n_cases: int) -> Backend:
    """The backend the flags ask for; an unreachable scheduler: ProblemError (exit 2)."""
    jobs = max(1, min(args.jobs or available_cpus(), n_cases))
    if args.scheduler is not None:
        try:
            connect(args.scheduler).close()      # reachable: checked before any work
        except SchedulerError as exc:
            raise ProblemError(str(exc)) from None
        return Backend("dask", jobs, args.scheduler)
    if args.executor == "dask":
        return Backend("dask", jobs)
    if args.executor == "serial" or jobs == 1:
        return Backend("serial", 1)
    return Backend("pool", jobs)


def _target(out: str | None, name: str, problem_file: str):
    return (default_folder(name, problem_file) if out is None
            else named_target(out, f"{out}: --out"))


def _resume_folder(target, key: str, job: str, resume: bool) -> tuple[Path, CaseStore, int]:
    """The run's resume folder, its case store and the cases it already holds."""
    try:
        folder, found, refused = partial_folder(target.path, key, job, resume)
    except PartialError as exc:
        raise ProblemError(str(exc)) from None
    if refused:
        shown = ", ".join(refused[:5]) + (", ..." if len(refused) > 5 else "")
        print(f"gaitopt: warning: --resume: {len(refused)} stored case record(s) not "
              f"as this run wrote them (edited, or another case's or run's): computed again "
              f"({shown})", file=sys.stderr)
    return folder, CaseStore(folder), found


class _Counter:
    """Adapts :func:`~gaitopt.parallel.run_tasks`' ``on_record`` to the CLI's progress bar
    of cases (``update(result, done, total)``, a result with a ``status``)."""

    def __init__(self, update: Callable, total: int):
        self.update, self.total = update, total

    def __call__(self, case_id: str, record: dict, done: int, total: int) -> None:
        self.update(_Shown(record), done, self.total)


class _Shown:
    """A record as the progress bar counts it: ``ok`` (verified), or ``failed``."""

    def __init__(self, record: dict):
        self.status = "ok" if record.get("status") in ("ok", "verified") else "failed"


# --------------------------------------------------------------------------- sweeps
def sweep_job(args: argparse.Namespace, sweep: Sweep, inputs: list[Path],
              progress: Progress) -> int:
    """A sweep through the executor: simulations, or optimisations when the problem has an
    ``optimize:`` section (warm-started along the first axis)."""
    optimise = "optimize" in sweep.base
    if optimise:
        opt = sweep.cases[0].problem.spec.optimize
        if opt.pareto is not None or isinstance(opt.starts, SampledStarts):
            what = "pareto" if opt.pareto is not None else "starts"
            raise ProblemError(f"{args.problem}: optimize.{what}: not in a sweep (a sweep "
                               "optimises each case once; run the study with `gaitopt "
                               "optimize` on one problem)")
    backend = backend_for(args, len(sweep.cases))
    # the workers start (in a thread) while this process prepares; they close while it
    # writes the table and figures (gaitopt.parallel.Workers)
    with Outputs("sweep", args.problem, inputs) as outputs, Workers(backend) as workers:
        start = time.perf_counter()
        target = _target(args.out, sweep.name, args.problem)
        tmp = outputs.folder(target)
        key = problem_key("sweep", optimise, [c.raw for c in sweep.cases],
                          files_read([c.problem for c in sweep.cases]))
        folder, store, found = _resume_folder(target, key, "sweep", args.resume)
        tasks = sweep_tasks(sweep) if optimise else simulation_tasks(sweep)
        if not optimise and backend.kind != "serial":
            for case in sweep.cases:          # compile (or find) each rhs here first: the
                simulator_for(case.problem)   # workers then only load it (cached per key)
        kind = "optimisation sweep" if optimise else "sweep"
        with progress(f"{kind} {sweep.name} ({backend.describe()})", len(tasks),
                      not args.quiet) as update:
            records = run_tasks(tasks, backend, store, _Counter(update, len(tasks)),
                                workers=workers)
        workers.release()
        result = sweep_result(sweep, records, backend.jobs, time.perf_counter() - start)
        data = result.to_json()
        data["executor"] = backend.describe()
        data["resumed_cases"] = found
        if optimise:
            rows = optimization_rows(result, records)
            save_table(rows, dict((n, u) for n, u in OPT_COLUMNS), tmp / "sweep.csv")
            data["optima"] = rows
        else:
            result.save_csv(tmp / "sweep.csv")
        (tmp / "sweep.json").write_text(dumps(data) + "\n")
        sweep_figures(result, tmp)
        copy_cases(folder, tmp)
    shutil.rmtree(folder, ignore_errors=True)
    n, failed = len(result.results), result.n_failed
    shown = str(Path("results") / sweep.name) if args.out is None else args.out
    print(f"{sweep.name}: {n} cases{' optimised' if optimise else ''}, {n - failed} "
          f"{'verified' if optimise else 'ok'}, {failed} {'not' if optimise else 'failed'} "
          f"in {result.wall_time:.1f} s on {backend.describe()}"
          + (f" ({found} finished before, resumed)" if found else "") + f" -> {shown}")
    for case, res in zip(sweep.cases, result.results):
        if res.status != "ok":
            print(f"gaitopt: error: {case.where}: {res.error}", file=sys.stderr)
    return EXIT_FAILED if failed else EXIT_OK


def files_read(problems: list[Problem]) -> list[tuple[str, str | None]]:
    """What a run reads beyond its problem mappings, for the resume key: each robot file's
    content and each ``initial_guess`` folder's manifest (its files and their sizes), by
    path. A mapping names its robot by path only, so a robot file edited between an
    interrupt and ``--resume`` was resumed: the table mixed cases of the old robot (head
    2.4 kg: 0.6064 m/s) under the new one's name (4.0 kg: 0.5907 m/s afresh)."""
    paths = set()
    for problem in problems:
        paths.add(Path(problem_inputs(problem)[1]).resolve())      # its robot file
        guess = folder_of(problem)
        if guess is not None:
            paths.add((guess / MANIFEST).resolve())
    return [(str(path), sha256_of(path) if path.is_file() else None) for path in sorted(paths)]


# --------------------------------------------------------------------------- optimize studies
def optimize_job(args: argparse.Namespace, problem: Problem, inputs: list[Path],
                 progress: Progress, write_result: Callable[[Any, Path], dict]) -> int:
    """Sampled multi-start or a Pareto front (``write_result(result, folder)`` writes an
    optimisation's usual files and returns its summary)."""
    pareto = problem.spec.optimize.pareto is not None
    with Outputs("optimize", args.problem, inputs) as outputs:
        target = _target(args.out, problem.name, args.problem)
        tmp = outputs.folder(target)
        key = problem_key("pareto" if pareto else "starts", problem.raw, files_read([problem]))
        folder, store, found = _resume_folder(target, key, "optimize", args.resume)
        if pareto:
            code, line = _pareto(args, problem, store, progress, tmp)
        else:
            code, line = _multistart(args, problem, store, progress, tmp, write_result)
        copy_cases(folder, tmp)
    shutil.rmtree(folder, ignore_errors=True)
    shown = str(Path("results") / problem.name) if args.out is None else args.out
    print(line + (f" ({found} cases finished before, resumed)" if found else "")
          + f" -> {shown}")
    return code


def _multistart(args, problem: Problem, store: CaseStore, progress: Progress, tmp: Path,
                write_result) -> tuple[int, str]:
    n = problem.spec.optimize.starts.count + 1          # (and the problem's own gait)
    backend = backend_for(args, n)
    with progress(f"{problem.name}: {n - 1} starts and the problem's gait "
                  f"({backend.describe()})", n, not args.quiet) as update:
        outcome = run_multistart(problem, backend, store, _Counter(update, n))   # its own
                                                 # workers, closed while its final run solves
    records, clusters, final = outcome.records, outcome.clusters, outcome.final
    spec = problem.spec.optimize.starts
    (tmp / "multistart.md").write_text(multistart_markdown(problem, clusters, records,
                                                           outcome.gaits, spec))
    save_table(multistart_rows(records, outcome.gaits, clusters), {"forward_speed": "m/s"},
               tmp / "starts.csv")
    best = best_verified(clusters)
    wall = outcome.wall_times
    data = {"problem_file": problem.path, "executor": backend.describe(),
            "wall_time": wall["total"], "wall_times": wall,
            "n_starts": len(records), "distinct_optima": [
                {"best_start": c.best, "reached_by": c.count, "objective": c.objective,
                 "status": c.record["status"], "parameters": c.record["parameters"],
                 "forward_speed": c.record["metrics"]["forward_speed"]} for c in clusters],
            "best_verified": None if best is None else best.best,
            "own_gait": {k: outcome.own.get(k) for k in ("status", "objective", "parameters")},
            "final_run_from": outcome.final_source or None}
    (tmp / "multistart.json").write_text(dumps(data) + "\n")
    line = (f"{problem.name}: {len(records)} starts in {wall['starts']:.1f} s on "
            f"{backend.describe()}: {len(clusters)} distinct optima")
    if best is None or final is None:
        print(f"gaitopt: error: {problem.path}: no start gave a verified optimum",
              file=sys.stderr)
        return EXIT_FAILED, line
    write_result(final, tmp)
    line += "; " + multistart_line(best, len(records), final, outcome.final_source)
    return (EXIT_OK if final.verified else EXIT_FAILED), line


def multistart_line(best: Cluster, n_starts: int, final: OptimizationResult,
                    source: str) -> str:
    """The summary's figures, each pair of one run: the best start's objective and its
    verified speed, then the final run's (re-solved from ``source``, its limits refined:
    the objectives differ by up to the back-off, :func:`gaitopt.optimize.driver.
    refine_limits`), labelled so."""
    own = best.record["metrics"]["forward_speed"]
    speed = final.comparison()["optimised"]["forward_speed"]
    return (f"best start {best.best} (reached by {best.count}/{n_starts}): objective "
            f"{best.objective:.6g}, forward speed {own * 100:.2f} cm/s; final run from "
            f"{source}: "
            f"objective {final.solution.objective:.6g}, forward speed {speed * 100:.2f} cm/s"
            f" ({'verified' if final.verified else 'NOT verified'})")


def _pareto(args, problem: Problem, store: CaseStore, progress: Progress,
            tmp: Path) -> tuple[int, str]:
    _, other = pareto_objectives(problem)
    n = problem.spec.optimize.pareto.points
    ends_tasks = pareto_ends(problem)
    backend = backend_for(args, 2)          # two ends, then two chains, then the retries:
    start = time.perf_counter()             # one set of workers for the three
    with Workers(backend) as workers:
        with progress(f"{problem.name}: the front's ends ({backend.describe()})", 2,
                      not args.quiet) as update:
            ends = run_tasks(ends_tasks, backend, store, _Counter(update, 2), workers=workers)
        try:
            speeds = pareto_speeds(problem, ends)
        except RuntimeError as exc:
            print(f"gaitopt: error: {exc}", file=sys.stderr)
            return EXIT_FAILED, f"{problem.name}: no Pareto front"
        tasks = pareto_tasks(problem, speeds)
        with progress(f"{problem.name}: {n} points of the front ({backend.describe()})", n,
                      not args.quiet) as update:
            points = run_tasks(tasks, backend, store, _Counter(update, n), known=ends,
                               workers=workers)
        retries = pareto_retries(problem, speeds, tasks, points)
        if retries:
            with progress(f"{problem.name}: {len(retries)} points again, from their other "
                          "neighbour", len(retries), not args.quiet) as update:
                again = run_tasks(retries, backend, store, _Counter(update, len(retries)),
                                  known={**ends, **points}, workers=workers)
            for retry in retries:
                first = retry.id.removesuffix("_retry")
                if again[retry.id]["status"] == "verified":
                    points[first] = {**again[retry.id], "retried_from": retry.after,
                                     "first_try": points[first]}
        wall = time.perf_counter() - start
        workers.release()                   # closing while the table and figure are drawn
        rows = pareto_rows(problem, speeds, points)
        save_table(rows, {"min_speed": "m/s", "forward_speed": "m/s",
                          "energy_per_distance": "J/m"}, tmp / "pareto.csv")
        save_pareto([points[point_id(i)] for i in range(n)], ends, other,
                    f"{problem.name}: max_speed against {other}", tmp / "pareto.png")
        unverified = [r["point"] for r in rows if r["status"] != "verified"]
        data = {"problem_file": problem.path, "objectives": ["max_speed", other],
                "executor": backend.describe(), "wall_time": wall, "speeds": speeds.tolist(),
                "ends": ends, "points": [points[point_id(i)] for i in range(n)]}
        (tmp / "pareto.json").write_text(dumps(data) + "\n")
        line = (f"{problem.name}: Pareto front max_speed / {other}, {n} points, "
                f"{n - len(unverified)} verified, in {wall:.1f} s on {backend.describe()}")
        if unverified:
            print(f"gaitopt: error: {problem.path}: Pareto points {unverified} not verified",
                  file=sys.stderr)
            return EXIT_FAILED, line
        return EXIT_OK, line
