"""The command line: parse the arguments, run the job (:mod:`gaitopt.jobs`), print, exit.

Exit codes: 0 success, 1 a failed computation (integration, solve, verification), 2 bad input
(including an output target gaitopt will not write, or one another gaitopt run is writing),
130 / 143 interrupted by SIGINT / SIGTERM. A sweep exits 1 if any of its cases failed (its
table and figures are still written, the failed cases recorded with their errors).

Outputs are checked (and locked) before any work and written atomically
(:mod:`gaitopt.output`); SIGINT and SIGTERM end a job at once with the one line
``gaitopt: interrupted`` and nothing written (:mod:`gaitopt.interrupt`). The library is
imported in :func:`main` once the signal handlers are set (so an early signal is handled).
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
import warnings
from typing import Any

from . import __version__, interrupt

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
# s after SIGINT/SIGTERM at which a program still running is ended (its scratch folders
# removed first): the normal way out takes 0.1-0.6 s; the requirement is 2 s
INTERRUPT_DEADLINE = 1.5


def _error(message: str) -> None:
    """Print an error line (an interrupt, if one came, is reported instead)."""
    interrupt.check()
    print(f"gaitopt: error: {message}", file=sys.stderr)


def _positive_int(text: str) -> int:
    """An argparse type: an integer of at least 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1, got {text!r}")
    return value


def _positive(text: str) -> float:
    """An argparse type: a positive finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _run(args: argparse.Namespace) -> Any:
    """The job of the parsed command: its :class:`gaitopt.jobs.Outcome` (None: an unknown
    report, reported). The library is imported here, after the signal handlers are set."""
    if (getattr(args, "executor", None) == "dask" and getattr(args, "scheduler", None) is None
            and args.command in ("sweep", "optimize")):
        # a LocalCluster's forkserver starts now, its imports overlapping this process's
        from .parallel import prestart_forkserver                  # (gaitopt.parallel)

        prestart_forkserver()
    from . import jobs, progress

    display = progress.QUIET if getattr(args, "quiet", True) else progress.Rich()
    execution = jobs.Execution(jobs=getattr(args, "jobs", None),
                               executor=getattr(args, "executor", "auto"),
                               scheduler=getattr(args, "scheduler", None),
                               resume=getattr(args, "resume", False))
    command = args.command
    if command == "check":
        return jobs.check_job(args.problem)
    if command == "cache":
        return jobs.cache_job(args.action)
    if command == "simulate":
        return jobs.simulate_job(args.problem, args.out, display)
    if command == "optimize":
        return jobs.optimize_job(args.problem, args.out, display, execution,
                                 race=not args.no_animation)
    if command == "sweep":
        return jobs.sweep_job(args.problem, args.out, execution, display)
    if command == "calibrate":
        return jobs.calibrate_job(args.problem, args.out, args.write_robot, display)
    if command == "animate":
        return jobs.animate_job(args.result_dir, args.out, args.fps, args.speedup,
                                args.max_seconds)
    if args.name == "validation":
        return jobs.validation_report_job(args.problems, args.out, display)
    if args.name == "paper":
        return jobs.paper_report_job(args.problems, args.out, execution, display)
    _error(f"report: unknown report '{args.name}' (known: paper, validation)")
    return None


def _problem_job(sub: Any, name: str, summary: str, section: str | None) -> Any:
    """A subcommand on one problem file: its positional problem, --out and --quiet."""
    job = sub.add_parser(name, help=summary)
    job.add_argument("problem", help="problem YAML file" + (
        f" with {'an' if section[0] in 'aeiou' else 'a'} {section}: section" if section else ""))
    job.add_argument("--out", help="output folder (default: results/<problem name>)")
    job.add_argument("--quiet", action="store_true", help="no progress display")
    return job


def _jobs_option(parser: Any, help_text: str) -> None:
    """How independent cases run (:class:`gaitopt.jobs.Execution`): further options of
    execution (a scheduler, resuming) belong beside this one."""
    parser.add_argument("--jobs", type=_positive_int, default=None, help=help_text)


def build_parser() -> argparse.ArgumentParser:
    from .parallel import add_executor_flags     # (NumPy: after main's signal handlers)

    parser = argparse.ArgumentParser(
        prog="gaitopt", description="Simulate and optimise the gaits of CPG-driven swimming "
        "robots (the model of Ding et al., IFAC 2011) from YAML problem files.")
    parser.add_argument("--version", action="version", version=f"gaitopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    _problem_job(sub, "simulate", "simulate a problem file forward in time", None)
    chk = sub.add_parser("check", help="validate a problem file (every section it has) "
                                       "without running it; print the work it asks for")
    chk.add_argument("problem", help="problem YAML file (plain, optimize, sweep or calibrate)")

    ani = sub.add_parser("animate", help="animate a result folder of `gaitopt simulate` or "
                                            "`gaitopt optimize`")
    ani.add_argument("result_dir", help="folder written by `gaitopt simulate` or `optimize`")
    ani.add_argument("--out", help="output file, .gif or .mp4 (needs ffmpeg); an existing one "
                                   "is replaced, a folder refused; default: "
                                   "RESULT_DIR/animation.gif")
    ani.add_argument("--fps", type=_positive, default=25.0, help="frames per second (25)")
    ani.add_argument("--speedup", type=_positive, default=1.0,
                     help="simulated seconds per second of animation (1)")
    ani.add_argument("--max-seconds", type=_positive, default=None,
                     help="animate only this much simulated time from the start [s]")

    opt = _problem_job(sub, "optimize", "optimise a gait (IPOPT) and verify it by "
                       "simulation", "optimize")
    swp = _problem_job(sub, "sweep", "simulate (or, with an optimize: section, optimise) a "
                       "grid of cases of a sweep problem file", "sweep")
    _jobs_option(swp, "worker processes (default: the CPUs available, at most one per case)")
    # the executor (process pool or Dask) and resumable runs (gaitopt.parallel, study_jobs)
    add_executor_flags(swp, _positive_int, jobs=False)
    add_executor_flags(opt, _positive_int)
    opt.add_argument("--no-animation", action="store_true",
                     help="do not draw race.gif (the problem's own gait and the optimum "
                          "swimming side by side from rest; about half of a small problem's "
                          "run time)")
    cal = _problem_job(sub, "calibrate", "fit uncertain parameters to target figures (IPOPT "
                       "through the dynamics), verify by simulation", "calibrate")
    cal.add_argument("--write-robot", metavar="PATH",
                     help="also write the robot file with the fitted values, marked as "
                          "fitted (every fitted parameter must be a robot parameter)")

    rep = sub.add_parser("report", help="regenerate a report: paper (the reproduction of "
                                        "Figs. 5-8 and the calibration) or validation (cases "
                                        "outside the paper)")
    rep.add_argument("name", help="the report: paper or validation")
    rep.add_argument("--out", help="output folder (default: results/paper or "
                                   "results/validation)")
    rep.add_argument("--problems", default="problems",
                     help="folder of the shipped problem files (default: problems)")
    _jobs_option(rep, "worker processes for the sweeps (default: the CPUs available)")
    rep.add_argument("--quiet", action="store_true", help="no progress display")

    cache = sub.add_parser("cache", help="the compile cache: `info` (folder, entries, size, "
                                         "bad entries) or `clear` (remove gaitopt's files)")
    cache.add_argument("action", choices=["info", "clear"])
    return parser


@functools.lru_cache(maxsize=1)
def _parser() -> argparse.ArgumentParser:
    """The parser, built once per process (building it costs milliseconds per call)."""
    return build_parser()


def _format_warning(message, category, filename, lineno, line=None) -> str:
    """gaitopt's own warnings as one line (``gaitopt: warning: ...``); others as Python's."""
    from .codegen import CacheWarning

    if issubclass(category, CacheWarning):
        return f"gaitopt: warning: {message}\n"
    return _PYTHON_FORMAT(message, category, filename, lineno, line)


_PYTHON_FORMAT = warnings.formatwarning


def _exit_code(outcome: Any) -> int:
    """Print a job's outcome; its exit code."""
    if outcome is None:
        return EXIT_BAD_INPUT
    for stream, text in outcome.messages:
        if stream == "out":
            print(text)
        else:
            _error(text)
    return EXIT_FAILED if outcome.failed else EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Run one job; its exit code (see the module docstring).

    SIGINT and SIGTERM are handled from here on (:mod:`gaitopt.interrupt`); the library is
    imported after, so that an early signal is handled too. Run as the program (``argv``
    None), the process ignores them once the job has ended, while the interpreter exits."""
    program = argv is None
    with interrupt.handled(final=program, notice="gaitopt: interrupted",
                           deadline=INTERRUPT_DEADLINE if program else None):
        try:
            parser = _parser()
            args = parser.parse_args(argv)
            warnings.simplefilter("default")
            warnings.formatwarning = _format_warning
            from .reader import ProblemError     # (yaml: after the handlers are set)

            try:
                code = _exit_code(_run(args))
                interrupt.check()                 # an interrupt some library swallowed
                return code
            except ProblemError as exc:
                _error(str(exc))
                return EXIT_BAD_INPUT
            except OSError as exc:                # writing results: a full disk, say
                _error(f"{exc.filename or 'gaitopt'}: {exc.strerror or exc}")
                return EXIT_FAILED
        except BaseException:
            signum = interrupt.received()
            if signum is None:
                raise
            # whatever the interrupt turned into (CasADi reports it as a solver error, SWIG
            # as a NotImplementedError): one line
            interrupt.notify()                    # gaitopt: interrupted
            warnings.simplefilter("ignore", ResourceWarning)   # files the interrupt left open
            return 128 + signum


if __name__ == "__main__":
    sys.exit(main())
