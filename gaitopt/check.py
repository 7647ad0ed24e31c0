"""Validate any problem file without running it, and say what it would ask for.

``gaitopt check PROBLEM.yaml`` goes by the file's sections: a ``sweep:`` section validates
the grid and every case, a ``calibrate:`` section the calibration (its parameters' map to
the model included), and any other problem the problem with its ``optimize:`` section if it
has one. Each is exactly the validation the running verb does first (an optimisation's or a
calibration's resting gait included), so a file that checks will not stop with an input
error later, except for asking a verb for a section the file lacks (``optimize`` without an
``optimize:`` section); the summary line gives the work (cycles, output samples, cases, NLP
size) that :mod:`gaitopt.limits` bounds.
"""

from __future__ import annotations

from pathlib import Path

from .calibrate import CALIBRATE_KEY, Calibration, calibration_from_dict
from .optimize.warm_start import read_warm_start
from .reader import read_input
from .spec import (SWEEP_KEY, Problem, RobotCache, SimulationWork, Sweep, problem_from_dict,
                   sweep_from_dict)


def check(path: str | Path) -> str:
    """Validate a problem file by its sections; one line describing the work it asks for.

    Raises
    ------
    ProblemError
        The first input error, in one line.
    """
    path = Path(path)
    raw = read_input(path)
    if SWEEP_KEY in raw:
        return describe_sweep(sweep_from_dict(raw, str(path), path.parent))
    if CALIBRATE_KEY in raw:
        return describe_calibration(calibration_from_dict(raw, str(path), path.parent))
    return describe_problem(problem_from_dict(raw, str(path), path.parent, RobotCache()))


def _count(n: int, word: str) -> str:
    return f"{n:,} {word}{'' if n == 1 else 's'}"


def _simulation(problem: Problem) -> str:
    spec, work = problem.spec, SimulationWork.of(problem.spec)
    sim = spec.simulation
    rate = (f"{work.frequency:.4g} Hz, {work.cycles:,.1f} cycles" if work.frequency > 0
            else "at rest")
    steps = f", {_count(work.rk4_steps, 'RK4 step')}" if work.rk4_steps is not None else ""
    return (f"{sim.duration:g} s in {spec.mode} mode ({rate}), "
            f"{_count(work.samples, 'output sample')}, {sim.integrator}{steps}")


def _nlp(intervals: int, substeps: int) -> str:
    return f"{_count(intervals, 'interval')} x {_count(substeps, 'substep')}"


def describe_problem(problem: Problem) -> str:
    """What ``simulate`` (and ``optimize``, with an optimize section) would do."""
    robot = problem.robot
    line = (f"{problem.name} (robot {robot.name}: {_count(robot.n_body, 'body link')}"
            f"{', fins' if robot.fins is not None else ''}): simulate {_simulation(problem)}")
    opt = problem.spec.optimize
    if opt is not None:
        t = opt.transcription
        objective = opt.objective if isinstance(opt.objective, str) else "weighted"
        if opt.pareto is not None:            # issue 12's studies (gaitopt.studies)
            a, b = opt.pareto.objectives
            line += (f"; optimize {opt.kind}, a Pareto front of {a} and {b}: "
                     f"{_count(opt.pareto.points + 2, 'optimisation')} (and retries) of "
                     f"{_nlp(t.intervals, t.substeps)}")
        elif isinstance(opt.starts, list):
            line += (f"; optimize {opt.kind} {objective}, {_nlp(t.intervals, t.substeps)}, "
                     f"{_count(1 + len(opt.starts), 'start')}")
        else:
            line += (f"; optimize {opt.kind} {objective}, {_nlp(t.intervals, t.substeps)}, "
                     f"{_count(opt.starts.count, 'sampled start')} ({opt.starts.sample}) "
                     "and the best again in full")
        if read_warm_start(problem) is not None:       # the folder checked as optimize does
            line += f", warm-started from {opt.initial_guess}"
    return line


def describe_sweep(sweep: Sweep) -> str:
    """What ``sweep`` would do: the grid, the samples of all cases and of the largest."""
    samples = [SimulationWork.of(case.problem.spec).samples for case in sweep.cases]
    axes = " x ".join(f"{axis.name} ({len(axis.values)})" for axis in sweep.axes)
    opt = sweep.cases[0].problem.spec.optimize
    if opt is not None:                       # an optimisation sweep (gaitopt.studies)
        sizes = sorted({(t.intervals, t.substeps) for t in
                        (case.problem.spec.optimize.transcription for case in sweep.cases)})
        nlps = (f"{_nlp(*sizes[0])} each" if len(sizes) == 1 else    # a swept transcription
                f"{' or '.join(_nlp(*size) for size in sizes)} by case")
        return (f"{sweep.name}: sweep {_count(len(sweep.cases), 'optimisation')} over {axes}"
                f" ({nlps}, warm-started along {sweep.axes[0].name})")
    return (f"{sweep.name}: sweep {_count(len(sweep.cases), 'case')} over {axes}, "
            f"{_count(sum(samples), 'output sample')} in all, at most {max(samples):,} per "
            "case")


def describe_calibration(cal: Calibration) -> str:
    """What ``calibrate`` would do: the fit and its check by simulation."""
    t = cal.spec.transcription
    return (f"{cal.name}: calibrate {_count(len(cal.parameters), 'parameter')} to "
            f"{_count(len(cal.spec.targets), 'target')}, periodic orbits in "
            f"{' and '.join(cal.modes)} mode ({_nlp(t.intervals, t.substeps)}); check by "
            f"simulation {_simulation(cal.problem)}")
