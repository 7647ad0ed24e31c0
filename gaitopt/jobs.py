"""The jobs behind the command line: each loads its input, runs it and writes its folder.

One function per verb (:func:`check_job`, :func:`simulate_job`, :func:`optimize_job`,
:func:`sweep_job`, :func:`calibrate_job`, :func:`animate_job`, :func:`paper_report_job`,
:func:`validation_report_job`, :func:`cache_job`). Each checks and locks its outputs before any work
(:class:`~gaitopt.output.Outputs`: the one atomic writer), runs through the public API
(:mod:`gaitopt.api`: the functions a notebook calls), writes through the result's own writer
(:meth:`gaitopt.api.Result.write`, JSON through :func:`gaitopt.serialize.dumps`), and returns
an :class:`Outcome`: the lines to print and whether the computation failed. Bad input is
raised as :class:`~gaitopt.reader.ProblemError` (exit 2); :mod:`gaitopt.cli` only parses the
arguments, picks the progress display (:mod:`gaitopt.progress`) and maps outcomes to exit
codes.

How a sweep runs (worker processes today) is the :class:`Execution` a job is given: the
place for further ways of running (a scheduler, resuming) to go.
"""

from __future__ import annotations

import argparse
import contextlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from . import api
from .output import Outputs, Target, default_folder, named_target
from . import spec
from .progress import QUIET, Display
from .reader import ProblemError
from .simulate import SimulationError

# A job imports the modules of its own verb where it runs (the optimiser, the calibration,
# the reports, the animation): a process runs one job, and ``gaitopt simulate`` need not
# import the others' (docs/measurements.md, "A small job's own cost").

Stream = Literal["out", "error"]


@dataclass(frozen=True)
class Outcome:
    """What a job reports: its lines in order (``out`` to stdout, ``error`` to stderr as
    ``gaitopt: error: ...``), and whether a computation failed (exit 1)."""

    failed: bool = False
    messages: tuple[tuple[Stream, str], ...] = ()

    @staticmethod
    def of(failed: bool, *messages: tuple[Stream, str]) -> "Outcome":
        return Outcome(failed, tuple(messages))


@dataclass(frozen=True)
class Execution:
    """How a job's independent cases run.

    Attributes
    ----------
    jobs : int or None
        Worker processes; None: the CPUs available (at most one per case).
    """

    jobs: int | None = None
    executor: Literal["auto", "serial", "pool", "dask"] = "auto"
    scheduler: str | None = None        # tcp://HOST:PORT of an existing Dask cluster
    resume: bool = False                # continue from the run's resume folder

    @property
    def is_study(self) -> bool:
        """Whether the executor of :mod:`gaitopt.study_jobs` is asked for."""
        return self.resume or self.scheduler is not None or self.executor == "dask"

    def arguments(self, problem_file: str, out: str | None, display: Display
                  ) -> argparse.Namespace:
        """The options as :mod:`gaitopt.study_jobs` reads them."""
        return argparse.Namespace(problem=problem_file, out=out, quiet=display is QUIET,
                                  jobs=self.jobs, executor=self.executor,
                                  scheduler=self.scheduler, resume=self.resume)


def _case_progress(display: Display):
    """:meth:`Display.cases` as :mod:`gaitopt.study_jobs` calls it, never None."""
    @contextlib.contextmanager
    def progress(description: str, total: int, enabled: bool = True):
        with display.cases(description, total) as update:
            yield update or (lambda res, done, total: None)
    return progress


def _study(code: int) -> Outcome:
    """A study job's outcome (:mod:`gaitopt.study_jobs` prints its own lines)."""
    return Outcome.of(code != 0)


@dataclass(frozen=True)
class Destination:
    """Where a job writes: ``--out``, else ``results/<name>``."""

    out: str | None = None
    problem_file: str = field(default="")

    def target(self, name: str) -> Target:
        return (default_folder(name, self.problem_file) if self.out is None
                else named_target(self.out, f"{self.out}: --out"))

    def shown(self, name: str) -> str:
        """The result folder as the summary line shows it."""
        return str(Path("results") / name) if self.out is None else self.out


def check_job(problem_file: str) -> Outcome:
    """Validate only: one line of the work the file asks for."""
    from .check import check

    return Outcome.of(False, ("out", f"{problem_file}: valid: {check(problem_file)}"))


def cache_job(action: Literal["info", "clear"]) -> Outcome:
    """``gaitopt cache info``: the compile cache's folder, entries, size, per-kind counts and
    bad entries; ``gaitopt cache clear``: remove gaitopt's own files from it (nothing else);
    failed if a file could not be removed."""
    from .codegen import cache_dir, cache_info, clear_cache

    folder = cache_dir()
    if folder.exists() and not folder.is_dir():
        raise ProblemError(f"{folder}: the compile cache (GAITOPT_CACHE) is not a folder")
    if action == "clear":
        removed, size, failed = clear_cache(folder)
        return Outcome.of(bool(failed), ("out", (
            f"{folder}: removed {removed} file{'s' if removed != 1 else ''} of gaitopt's "
            f"({size / 1e6:.1f} MB)")), *[("error", f"{folder}: could not remove {line}")
                                          for line in failed])
    info = cache_info(folder)
    kinds = ", ".join(f"{name} {count}" for name, count in info.entries.items()) or "none"
    lines = [f"folder: {folder}" + ("" if info.exists else " (does not exist yet)"),
             "usable: " + ("yes" if info.problem is None else f"no, it {info.problem}"),
             f"entries: {info.n_entries} ({kinds})",
             f"total size: {info.total_bytes / 1e6:.1f} MB",
             f"bad entries: {len(info.bad)}" + "".join(f"\n  {name}: {why}"
                                                       for name, why in info.bad),
             f"stale files (older gaitopt versions, interrupted builds): {len(info.stale)}",
             f"other files (not gaitopt's, left alone): {info.other}"]
    return Outcome.of(False, *[("out", line) for line in lines])


def simulate_job(problem_file: str, out: str | None = None,
                 display: Display = QUIET) -> Outcome:
    """``gaitopt simulate``: simulate, write summary, trajectory, figures, motion."""
    problem = spec.read(problem_file)
    api.require_verb(problem, "simulate")
    where = Destination(out, problem_file)
    try:
        with Outputs("simulate", problem_file, api.problem_inputs(problem)) as outputs:
            scratch = outputs.folder(where.target(problem.name))
            with display.simulation(f"simulating {problem.name}") as update:
                run = api.simulate(problem, progress=update)
            run.write(scratch)
    except SimulationError as exc:                # nothing written, an earlier result kept
        return Outcome.of(True, ("error", f"{problem_file}: {exc}"))
    data = run.summary
    speed = data["average_speed"]
    return Outcome.of(False, ("out", (
        f"{problem.name}: forward speed {speed['forward'] * 100:.2f} cm/s, vertical "
        f"{speed['vertical'] * 100:.2f} cm/s (last {data['average_window']['cycles']} cycles); "
        f"peak |M_Theta| {data['peak_abs_moment']:.3f} N*m; frequency "
        f"{data['frequency']:.3f} Hz -> {where.shown(problem.name)}")))


def optimize_job(problem_file: str, out: str | None = None,
                 display: Display = QUIET, execution: Execution = Execution(),
                 race: bool = True) -> Outcome:
    """``gaitopt optimize``: failed if the solver failed or the optimum is not verified
    (the status and diagnostics are written all the same); ``race``: with ``race.gif``
    (``--no-animation``: without)."""
    from .optimize.heading import notice as tail_notice
    from .report.optimization import failure_text

    problem = spec.read(problem_file)     # a missing optimize: section fails in run()
    if spec.is_study(problem.spec.optimize):         # sampled starts, a Pareto front
        from . import study_jobs     # scipy and Dask: imported by the runs that use them
        return _study(study_jobs.optimize_job(
            execution.arguments(problem_file, out, display), problem,
            [Path(p) for p in api.problem_inputs(problem)], _case_progress(display),
            lambda result, folder: api.optimization_run(result).write(folder, race)))
    for flag, given in (("--jobs", execution.jobs is not None), ("--resume", execution.resume),
                        ("--scheduler", execution.scheduler is not None),
                        ("--executor", execution.executor != "auto")):
        if given:
            raise ProblemError(f"{problem_file}: {flag}: for sampled starts "
                               "(optimize.starts: {sample: ...}) and Pareto fronts "
                               "(optimize.pareto) only: this problem is one optimisation")
    where = Destination(out, problem_file)
    shown = where.shown(problem.name)
    try:
        with Outputs("optimize", problem_file, api.problem_inputs(problem)) as outputs:
            scratch = outputs.folder(where.target(problem.name))
            with display.solver(problem.name) as (callback, stage):
                run = api.optimize(problem, callback=callback, stage=stage)
            run.write(scratch, race)
    except SimulationError as exc:                # nothing written, an earlier result kept
        return Outcome.of(True, ("error", f"{problem_file}: {exc}"))
    result, data = run.details, run.summary
    sol, comp = result.solution, data["comparison"]
    if not sol.success:
        return Outcome.of(True, ("error", f"{problem_file}: the solver failed ({sol.status} "
                                          f"after {sol.iterations} iterations); diagnostics "
                                          f"in {shown}"))
    speed, work = comp["optimised"]["forward_speed"], result.solving()
    line = (f"{problem.name}: {data['objective']['name']} -> forward speed "
            f"{speed * 100:.2f} cm/s (own gait {comp['paper_gait']['forward_speed'] * 100:.2f}"
            f"), peak |M_Theta| {comp['optimised']['peak_abs_moment']:.3f} N*m, "
            f"{work['iterations']}"
            + (f" + {work['refine_iterations']} refining" if work["refine_iterations"] else "")
            + f" iterations, {work['solve_time_s']:.2f} s solve"
            + (f", {result.compile_time:.1f} s compiling" if result.compile_time >= 0.5 else "")
            + (f" (best of {len(result.starts)} starts)" if len(result.starts) > 1 else "")
            + f" -> {shown}")
    notices = [("out", f"{problem.name}: notice: start {i + 1}: {tail_notice(r['tail_first'])}")
               for i, r in enumerate(result.starts) if "tail_first" in r]
    if not result.verification.verified:
        return Outcome.of(True, *notices, ("out", line), (
            "error", f"{problem_file}: solved but NOT verified by simulation: "
                     + failure_text(result.verification.failures, result.verification.hint)))
    return Outcome.of(False, *notices, ("out", line))


def sweep_job(problem_file: str, out: str | None = None, execution: Execution = Execution(),
              display: Display = QUIET) -> Outcome:
    """``gaitopt sweep``: every case; failed if any case failed (the table and figures are
    written all the same, the failed cases recorded with their errors)."""
    from .sweep import available_cpus

    grid = spec.read_sweep(problem_file)             # every case validated before any runs
    jobs = min(execution.jobs or available_cpus(), len(grid.cases))
    where = Destination(out, problem_file)
    inputs = [Path(problem_file)] + sorted(
        {Path(grid.base_dir) / c.problem.spec.robot for c in grid.cases})
    if "optimize" in grid.base or execution.is_study:    # optimisation sweeps, Dask, resume
        from . import study_jobs     # scipy and Dask: imported by the runs that use them
        return _study(study_jobs.sweep_job(execution.arguments(problem_file, out, display),
                                           grid, inputs, _case_progress(display)))
    with Outputs("sweep", problem_file, inputs) as outputs:
        scratch = outputs.folder(where.target(grid.name))              # before any case
        with display.cases(f"sweep {grid.name} ({jobs} process{'es' if jobs > 1 else ''})",
                           len(grid.cases)) as update:
            run = api.sweep(grid, jobs=jobs, on_result=update)
        run.write(scratch)
    result = run.details
    n, failed = len(result.results), result.n_failed
    lines: list[tuple[Stream, str]] = [("out", (
        f"{grid.name}: {n} cases, {n - failed} ok, {failed} failed in "
        f"{result.wall_time:.1f} s on {result.jobs} process{'es' if result.jobs > 1 else ''}"
        f" -> {where.shown(grid.name)}"))]
    lines += [("error", f"{case.where}: {res.error}")
              for case, res in zip(grid.cases, result.results) if res.status != "ok"]
    return Outcome.of(bool(failed), *lines)


def calibrate_job(problem_file: str, out: str | None = None, write_robot: str | None = None,
                  display: Display = QUIET) -> Outcome:
    """``gaitopt calibrate``: failed if the solver failed, the simulation disagrees or a
    target is not met (everything is written all the same)."""
    from .calibrate import check_robot_output, load_calibration, robot_file_text, \
        written_by_calibrate

    cal = load_calibration(problem_file)
    if write_robot is not None:
        check_robot_output(cal)
    where = Destination(out, problem_file)
    shown = where.shown(cal.name)
    with Outputs("calibrate", problem_file, api.problem_inputs(cal.problem)) as outputs:
        scratch = outputs.folder(where.target(cal.name))
        robot = outputs.file(
            named_target(write_robot, f"{write_robot}: --write-robot"),
            written_by_calibrate, "exists and was not written by gaitopt calibrate (its first "
            "line is not '# GENERATED by `gaitopt calibrate ...'): gaitopt does not overwrite "
            "a robot file of yours; name a new file") if write_robot is not None else None
        with display.solver(cal.name) as (_, stage):
            run = api.calibrate(cal, stage=stage)
        run.write(scratch)
        result, data = run.details, run.summary
        if robot is not None and result.fit.success:   # (a robot file not written: left)
            robot.write_text(robot_file_text(result, f"gaitopt calibrate {problem_file}"))
            spec.load_robot(robot)              # the written file must load as a robot
    fitted = ", ".join(f"{p['path']} = {p['fitted']:.4g}" for p in data["parameters"])
    lines: list[tuple[Stream, str]] = [("out", (
        f"{cal.name}: {result.status}; {fitted}; residuals "
        + ", ".join(f"{t['name']} {t['residual_simulation']:+.2%}" for t in data["targets"])
        + f" -> {shown}"))]
    if not result.fit.success:
        return Outcome.of(True, *lines, ("error", f"{problem_file}: the solver failed "
                                                  f"({result.fit.status}); diagnostics in "
                                                  f"{shown}"))
    if robot is not None:
        lines.append(("out", f"{cal.name}: calibrated robot -> {write_robot}"))
    if not result.verified:
        return Outcome.of(True, *lines, (
            "error", f"{problem_file}: the fitted orbits disagree with the simulation from "
                     "rest beyond calibrate.verification.agreement"))
    if not all(result.met.values()):
        missed = [t for t in data["targets"] if not t["met"]]
        return Outcome.of(True, *lines, (
            "error", f"{problem_file}: the fit does not meet "
                     + "; ".join(f"{t['name']} ({t['achieved_simulation']:.4g} vs target "
                                 f"{t['target']:.4g}, {t['residual_simulation']:+.1%})"
                                 for t in missed)))
    return Outcome.of(False, *lines)


def animate_job(result_dir: str, out: str | None = None, fps: float = 25.0,
                speedup: float = 1.0, max_seconds: float | None = None) -> Outcome:
    """``gaitopt animate``: a result folder's saved motion drawn (no re-simulation)."""
    from .report.animation import MAX_FRAMES, MOTION_FILE, animate, frame_count, load_motion

    folder = Path(result_dir)
    if not folder.is_dir():
        raise ProblemError(f"{folder}: not a result folder (no such folder)")
    if not (folder / MOTION_FILE).is_file():
        what = ("has no " + MOTION_FILE + " (re-run the job: older versions did not save "
                "it)") if (folder / "summary.json").is_file() else (
                "has neither summary.json nor " + MOTION_FILE)
        raise ProblemError(f"{folder}: not a result folder of `gaitopt simulate` or "
                           f"`gaitopt optimize`: it {what}")
    try:
        motion = load_motion(folder / MOTION_FILE)
    except ValueError as exc:
        raise ProblemError(str(exc)) from None
    span = float(motion.time[-1] - motion.time[0])
    try:                                 # bounded before any frame is drawn
        frames = frame_count(span, fps, speedup, max_seconds)
    except ValueError as exc:            # (argparse made them positive): fps too high
        raise ProblemError(f"{folder}: --fps: {exc}") from None
    if frames > MAX_FRAMES:
        raise ProblemError(
            f"{folder}: --speedup: {min(span, max_seconds or span):g} s of motion at "
            f"{fps:g} fps and {speedup:g}x speed-up make {frames:.3g} frames, at most "
            f"{MAX_FRAMES}: raise --speedup, or lower --fps or --max-seconds")
    out = str(folder / "animation.gif") if out is None else out
    with Outputs("animate") as outputs:
        scratch = outputs.file(named_target(out, f"{out}: --out"), is_animation,
                               "exists and is not an animation (.gif or .mp4) to replace")
        try:
            animate(motion, scratch, fps=fps, speedup=speedup, max_seconds=max_seconds)
        except ValueError as exc:        # format, ffmpeg: checked before the first frame
            raise ProblemError(f"{out}: --out: {str(exc).replace(str(scratch), out)}") \
                from None
    if max_seconds is not None:
        span = min(span, max_seconds)
    return Outcome.of(False, ("out", f"{folder}: animation of {span:.2f} s of motion"
                              + (f" at {speedup:g}x" if speedup != 1 else "") + f" -> {out}"))


def is_animation(path: Path) -> bool:
    """Whether an existing file at ``animate --out`` may be replaced: a GIF or an MP4 (the
    user named it as the animation's file; any other kind of file is refused)."""
    try:
        with path.open("rb") as fh:
            head = fh.read(12)
    except OSError:
        return False
    return head[:6] in (b"GIF87a", b"GIF89a") or head[4:8] == b"ftyp"


def _report_target(out: str | None, name: str) -> tuple[Path, Target]:
    folder = Path(Destination(out).shown(name))
    return folder, named_target(folder, f"{folder}: --out" if out is not None else
                                f"{folder}: the report's output folder (--out)")


def _verdicts(label: str, checks, out: Path, clean: bool) -> Outcome:
    """A report's summary line and its failed checks (the verdicts are its content)."""
    n_pass = sum(c.passed is True for c in checks)
    n_fail = sum(c.passed is False for c in checks)

    def text(s: str) -> str:
        return s.replace(chr(92), "") if clean else s

    return Outcome.of(False, ("out", f"{label}: {n_pass} PASS, {n_fail} FAIL -> "
                                     f"{out / 'REPORT.md'}"),
                      *[("out", f"  FAIL {c.figure}: {text(c.criterion)}: {text(c.value)}")
                        for c in checks if c.passed is False])


def paper_report_job(problems: str = "problems", out: str | None = None,
                     execution: Execution = Execution(), display: Display = QUIET) -> Outcome:
    """``gaitopt report paper``: Figs. 5-8 and the calibration; failed (nothing written) if a
    computation failed."""
    from . import reproduction
    from .report.paper import ReportConfig
    from .sweep import available_cpus

    config = ReportConfig.paper(problems)
    files = [config.fig5, config.fig6, config.fig7, config.fig8, config.calibration]
    for path in files:
        if not path.is_file():
            raise ProblemError(f"{path}: file not found (--problems names the folder of the "
                               "shipped problem files)")
    folder, target = _report_target(out, "paper")
    try:
        with Outputs("report paper", None, files) as outputs:
            scratch = outputs.folder(target)
            with display.solver("report paper") as (_, stage):
                sections = reproduction.build_report(config, scratch,
                                                     jobs=execution.jobs or available_cpus(),
                                                     stage=stage)
    except (SimulationError, RuntimeError) as exc:    # nothing written
        return Outcome.of(True, ("error", f"report paper: {' '.join(str(exc).split())}"))
    return _verdicts("report paper", [c for s in sections.values() for c in s.checks], folder,
                     clean=True)


def validation_report_job(problems: str = "problems", out: str | None = None,
                          display: Display = QUIET) -> Outcome:
    """``gaitopt report validation`` (Kelasidi et al.'s Mamba, Lighthill's thrust)."""
    from .report.validation import write_report
    from .validation.run import ValidationConfig, run as run_validation

    config = ValidationConfig.shipped(problems)
    folder, target = _report_target(out, "validation")
    try:
        with Outputs("report validation", None, list(config.problems.values())) as outputs:
            scratch = outputs.folder(target)
            with display.solver("report validation") as (_, stage):
                result = run_validation(config, stage=stage or (lambda text: None))
            write_report(result, scratch)
    except (SimulationError, RuntimeError) as exc:    # nothing written
        return Outcome.of(True, ("error", f"report validation: {' '.join(str(exc).split())}"))
    return _verdicts("report validation", result.checks, folder, clean=False)
