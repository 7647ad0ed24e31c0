"""The public Python API: load a problem, change it, run it, save and reload its result.

>>> import gaitopt
>>> problem = gaitopt.load("problems/paper_fig5.yaml")                  # doctest: +SKIP
>>> faster = problem.replace(**{"gait.frequency": 2.0})                 # re-validated
>>> run = gaitopt.simulate(faster)                                      # a SimulationRun
>>> run.summary["average_speed"]["forward"], run.units["F_X"]           # (m/s), "N"
>>> run.save("results/fig5_2hz")                                        # the CLI's folder
>>> gaitopt.Result.load("results/fig5_2hz").arrays["t"]                 # reloaded

:func:`load` reads any problem file and returns what its sections make: a
:class:`~gaitopt.spec.Problem` (plain, or with an ``optimize:`` section), a
:class:`~gaitopt.sweep.Sweep` (a ``sweep:`` section) or a
:class:`~gaitopt.calibrate.Calibration` (a ``calibrate:`` section). :func:`simulate`,
:func:`optimize`, :func:`sweep` and :func:`calibrate` run them and return a :class:`Result`:
``arrays`` (NumPy, SI), ``units`` (one per array), ``summary`` (the JSON document the job
writes, NaN as None), ``save(folder)`` (the folder ``gaitopt <verb>`` writes, through the
same :class:`~gaitopt.output.Outputs`: the same refusals, atomic, locked) and
:meth:`Result.load` (a saved folder back: kind, summary, arrays, units). The command line
(:mod:`gaitopt.jobs`) calls these same functions.

Bad input raises :class:`~gaitopt.reader.ProblemError` with the CLI's one-line message; a
failed integration :class:`~gaitopt.simulate.SimulationError`. A verb refuses a section it
would ignore (:func:`require_verb`).
"""

from __future__ import annotations

import csv
import json
import operator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, ClassVar

import numpy as np

from . import simulate as simulation
from .output import Outputs, changed_since_written, named_target, read_manifest
from .reader import ProblemError, read_input
from .spec import SWEEP_KEY, Problem, RobotCache, Sweep, problem_from_dict, sweep_from_dict
from .report import animation, figures
from .serialize import dumps, plain
from .simulate import SimulationResult

if TYPE_CHECKING:
    from .calibrate import Calibration, CalibrationResult
    from .optimize.driver import OptimizationResult
    from .sweep import SweepResult

    Loaded = Problem | Sweep | Calibration        # what load() returns

# The library's functions are called through their modules (``simulation.simulate``), bound
# when called: a wrapper here stays thin, and a test that replaces one sees it replaced.
# The modules of simulate's path are imported here; those of the other verbs (the optimiser,
# the calibration, the sweeps and their figures) where those verbs run, so that a process
# that only simulates (``gaitopt simulate``) does not import them (docs/measurements.md,
# "A small job's own cost").

__all__ = ["load", "simulate", "optimize", "sweep", "calibrate", "require_verb", "problem_inputs",
           "Result", "SimulationRun", "OptimizationRun", "SweepRun", "ParetoRun",
           "CalibrationRun"]


# --------------------------------------------------------------------------- loading
def load(path: str | Path) -> Loaded:
    """Read and validate a problem file by its sections.

    Parameters
    ----------
    path : str or Path
        A problem YAML file; its robot file is read relative to its folder.

    Returns
    -------
    Problem or Sweep or Calibration
        A :class:`~gaitopt.sweep.Sweep` for a file with a ``sweep:`` section, a
        :class:`~gaitopt.calibrate.Calibration` for one with ``calibrate:``, else a
        :class:`~gaitopt.spec.Problem` (change it with :meth:`Problem.replace`).

    Raises
    ------
    ProblemError
        One line naming the file, the field and the problem.
    """
    from .spec.calibrate import CALIBRATE_KEY

    path = Path(path)
    raw = read_input(path)
    if SWEEP_KEY in raw:
        return sweep_from_dict(raw, str(path), path.parent)
    if CALIBRATE_KEY in raw:
        from .calibrate import calibration_from_dict

        return calibration_from_dict(raw, str(path), path.parent)
    return problem_from_dict(raw, str(path), path.parent, RobotCache())


def require_verb(problem: Problem, verb: str) -> None:
    """Refuse a section the verb would ignore: ``simulate`` on a problem with an
    ``optimize:`` section (it would simulate the initial guess and drop the optimisation).

    (``optimize`` needs its section: :func:`gaitopt.optimize.driver.build_nlp`; a sweep's
    and a calibration's rules are checked where they are validated.)

    Raises
    ------
    ProblemError
        ``<file>: optimize: ...``, naming the section and the verb that uses it.
    """
    if verb == "simulate" and problem.spec.optimize is not None:
        raise ProblemError(
            f"{problem.path}: optimize: `gaitopt simulate` would ignore this section (it "
            f"simulates the gait only): run `gaitopt optimize {problem.path}`, or remove the "
            "section to simulate the gait")


# --------------------------------------------------------------------------- results
def _columns(named: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Split CSV-style column names ``"name [unit]"`` into arrays by name and their units."""
    arrays, units = {}, {}
    for key, value in named.items():
        name, unit = _split_unit(key)
        arrays[name], units[name] = np.asarray(value), unit
    return arrays, units


def _split_unit(header: str) -> tuple[str, str]:
    if header.endswith("]") and " [" in header:
        name, unit = header[:-1].rsplit(" [", 1)
        return name, unit
    return header, ""


def _read_csv(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """A CSV table back as arrays by column: numbers as floats (``nan`` and empty cells as
    NaN), any other column as text."""
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ProblemError(f"{path}: empty table")
    header, body = rows[0], rows[1:]
    ragged = next((i for i, row in enumerate(body, 2) if len(row) != len(header)), None)
    if ragged is not None:            # a row cut short: the table is not whole
        raise ProblemError(f"{path}: line {ragged} has {len(body[ragged - 2])} cells, the "
                           f"header {len(header)}")
    named = {}
    for j, key in enumerate(header):
        cells = [row[j] for row in body]
        try:
            named[key] = np.array([float(c) if c != "" else np.nan for c in cells])
        except ValueError:
            named[key] = np.array(cells, dtype=object)
    return _columns(named)


@dataclass(frozen=True)
class Result:
    """What a job returns: arrays with units, the summary it writes, and its folder.

    Attributes
    ----------
    name : str
        The problem's name (the default result folder is ``results/<name>``).
    summary : dict
        The job's JSON document as written (``summary.json``, ``sweep.json`` or
        ``calibration.json``), NaN as None.
    arrays : dict of ndarray
        Time series (simulate, optimize: the verified orbit), one per column of
        ``trajectory.csv`` (``t`` [s] first), or table columns (sweep: one entry per case;
        calibrate: one per fitted parameter).
    units : dict of str
        The SI unit of each array ('' if dimensionless or text).
    problem_file : str or None
        The file the problem was read from.
    details : object or None
        The library's own result (e.g. :class:`~gaitopt.simulate.SimulationResult`) for
        figures and further analysis; None for a result loaded from a folder.
    """

    kind: ClassVar[str] = ""
    files: ClassVar[tuple[str, ...]] = ()          # the files load() reads
    name: str
    summary: dict[str, Any] = field(repr=False)
    arrays: dict[str, np.ndarray] = field(repr=False)
    units: dict[str, str] = field(repr=False)
    problem_file: str | None = None
    inputs: tuple[str, ...] = field(default=(), repr=False)    # files a folder may not hold
    details: Any = field(default=None, repr=False, compare=False)

    def write(self, folder: Path) -> None:
        """Write the result's files into an (empty, scratch) folder: what ``save`` puts in
        place. Needs :attr:`details`."""
        raise NotImplementedError

    def save(self, folder: str | Path) -> Path:
        """Write the result folder, as ``gaitopt <kind> --out folder`` does.

        Checked and locked first, written to a scratch folder and renamed into place
        (:class:`~gaitopt.output.Outputs`): a folder gaitopt did not write, or one with
        entries added since, is refused with :class:`~gaitopt.output.OutputError`.

        Returns
        -------
        Path
            ``folder``.
        """
        if self.details is None:
            raise ValueError(f"{self.name}: a result loaded from a folder is saved already "
                             "(it has no figures to draw): copy its folder instead")
        with Outputs(self.kind, self.problem_file, self.inputs) as outputs:
            scratch = outputs.folder(named_target(folder, f"{folder}: folder"))
            self.write(scratch)
        return Path(folder)

    @staticmethod
    def load(folder: str | Path) -> "Result":
        """A result folder gaitopt wrote (``simulate``, ``optimize``, ``sweep``, ``calibrate``)
        read back: its kind (the class), summary, arrays and units; no details.

        Raises
        ------
        ProblemError
            ``<folder>: ...`` if it is not a complete gaitopt result folder of these jobs.
        """
        folder = Path(folder)
        if not folder.is_dir():
            raise ProblemError(f"{folder}: not a result folder (no such folder)")
        manifest = read_manifest(folder)
        if manifest is None:
            raise ProblemError(f"{folder}: not a gaitopt result folder (no complete manifest)")
        classes = (SimulationRun, OptimizationRun, ParetoRun, SweepRun, CalibrationRun)
        of_job = [cls for cls in classes if cls.kind == manifest.get("job")]
        if not of_job:
            kinds = dict.fromkeys(cls.kind for cls in classes)
            raise ProblemError(f"{folder}: a result of `gaitopt {manifest.get('job')}`, not "
                               f"of {', '.join(kinds)}")
        # one job, two results (`gaitopt optimize` of a pareto section writes a front): the
        # class whose files the manifest lists, else the first (its missing file is named)
        listed = set(manifest["entries"])
        cls = next((c for c in of_job if listed.issuperset(c.files)), of_job[0])
        missing = [f for f in cls.files if not (folder / f).is_file()]
        if missing:
            raise ProblemError(f"{folder}: {missing[0]}: missing from the result folder")
        changed = changed_since_written(folder, manifest, cls.files)
        if changed:
            raise ProblemError(f"{folder}: {changed}")
        return cls.read(folder, manifest)

    @classmethod
    def read(cls, folder: Path, manifest: dict[str, Any]) -> "Result":
        """The result from its folder's files (checked complete by :meth:`load`): the JSON
        document ``files[0]`` and the table ``files[1]``, by column."""
        data = _json(folder / cls.files[0])
        arrays, units = _read_csv(folder / cls.files[1])
        return cls(_name_from(data, folder), data, arrays, units, data.get("problem_file"))


def _json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ProblemError(f"{path}: unreadable ({exc})") from None
    if not isinstance(data, dict):
        raise ProblemError(f"{path}: expected a JSON object")
    return data


def problem_inputs(problem: Problem) -> tuple[str, ...]:
    """The files a validated problem was read from: its own file and its robot's (a result
    folder must not contain them)."""
    return (problem.path, str(Path(problem.base_dir) / problem.spec.robot))


def _name_from(data: dict[str, Any], folder: Path) -> str:
    raw = data.get("problem")
    return data.get("name") or (raw.get("name") if isinstance(raw, dict) else None) \
        or folder.name


@dataclass(frozen=True)
class SimulationRun(Result):
    """The result of :func:`simulate`: the trajectory's columns as arrays (``t``, ``X``,
    ``F_X``, ``tau_J1``, ...), ``summary.json``'s content; details a
    :class:`~gaitopt.simulate.SimulationResult`."""

    kind: ClassVar[str] = "simulate"
    files: ClassVar[tuple[str, ...]] = ("summary.json", "trajectory.csv")

    @property
    def mode(self) -> str:
        """dolphin or fish: the plane the robot swims in."""
        raw = self.summary.get("problem") or {}
        return raw.get("mode") or "dolphin"

    def write(self, folder: Path) -> None:
        result: SimulationResult = self.details
        (folder / "summary.json").write_text(dumps(self.summary) + "\n")
        result.save_csv(folder / "trajectory.csv")
        figures.simulation_figures(result, folder, title=self.name)
        animation.save_motion(result, folder / animation.MOTION_FILE, mode=self.mode)    # for `animate`


@dataclass(frozen=True)
class OptimizationRun(SimulationRun):
    """The result of :func:`optimize`: the verified orbit's columns as arrays, the summary
    (status, solver, parameters, verification, comparison); details an
    :class:`~gaitopt.optimize.driver.OptimizationResult`."""

    kind: ClassVar[str] = "optimize"

    @property
    def verified(self) -> bool:
        """Solved, and the optimum verified by simulation."""
        return self.summary.get("status") == "verified"

    def write(self, folder: Path, race: bool = True) -> None:
        """Write the result's files; ``race``: also ``race.gif`` (the problem's own gait and the
        optimum side by side, about half of a small problem's run; ``--no-animation`` skips
        it)."""
        from .optimize.warm_start import SOLUTION_FILE, save_solution
        from .report import optimization

        result: OptimizationResult = self.details
        (folder / "summary.json").write_text(dumps(self.summary) + "\n")
        result.verification.orbit.save_csv(folder / "trajectory.csv")
        if result.nlp_shape:          # the solution and multipliers: a warm start's, later
            save_solution(folder / SOLUTION_FILE, result.solution, result.nlp_shape)
        optimization.write_figures(result, folder)
        animation.save_motion(result.verification.orbit, folder / animation.MOTION_FILE,
                              mode=result.problem.spec.mode)
        race = race and optimization.write_race(result, folder) is not None
        (folder / "report.md").write_text(optimization.report_markdown(self.summary, self.name,
                                                                    race=race))


@dataclass(frozen=True)
class SweepRun(Result):
    """The result of :func:`sweep`: ``sweep.csv``'s columns as arrays (one entry per case:
    the swept values, ``status``, the metrics, ``error``), ``sweep.json``'s content;
    details a :class:`~gaitopt.sweep.SweepResult`."""

    kind: ClassVar[str] = "sweep"
    files: ClassVar[tuple[str, ...]] = ("sweep.json", "sweep.csv")

    @property
    def n_failed(self) -> int:
        return int(self.summary["n_failed"])

    def write(self, folder: Path) -> None:
        from .report import sweep_figures

        result: SweepResult = self.details
        result.save_csv(folder / "sweep.csv")
        (folder / "sweep.json").write_text(dumps(self.summary) + "\n")
        sweep_figures.sweep_figures(result, folder)


@dataclass(frozen=True)
class ParetoRun(Result):
    """A Pareto front read back (``gaitopt optimize`` of a problem with ``optimize.pareto``):
    ``pareto.csv``'s columns as arrays (one entry per point: the speed constraint, status,
    verified speed and energy per distance, ...), ``pareto.json``'s content. Loaded only:
    the API's :func:`optimize` runs one optimisation, the command line traces fronts."""

    kind: ClassVar[str] = "optimize"
    files: ClassVar[tuple[str, ...]] = ("pareto.json", "pareto.csv")


@dataclass(frozen=True)
class CalibrationRun(Result):
    """The result of :func:`calibrate`: per fitted parameter (in order) the arrays
    ``estimate``, ``fitted``, ``min``, ``max`` (SI; ``units`` gives each parameter's unit
    under its path) and ``path``; ``calibration.json``'s content; details a
    :class:`~gaitopt.calibrate.CalibrationResult`."""

    kind: ClassVar[str] = "calibrate"
    files: ClassVar[tuple[str, ...]] = ("calibration.json",)

    def write(self, folder: Path) -> None:
        from . import calibrate as calibration_jobs
        from .report import calibration as calibration_report

        result: CalibrationResult = self.details
        (folder / "calibration.json").write_text(dumps(self.summary) + "\n")
        (folder / "calibration.md").write_text(calibration_jobs.report_markdown(result))
        calibration_report.write_calibration_figure(result, folder)

    @classmethod
    def read(cls, folder: Path, manifest: dict[str, Any]) -> "CalibrationRun":
        data = _json(folder / "calibration.json")
        arrays, units = _parameter_arrays(data)
        return cls(_name_from(data, folder), data, arrays, units, data.get("problem_file"))


def _parameter_arrays(data: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    params = data.get("parameters") or []
    arrays: dict[str, np.ndarray] = {"path": np.array([p["path"] for p in params], dtype=object)}
    for key in ("estimate", "fitted", "min", "max"):
        arrays[key] = np.array([np.nan if p.get(key) is None else p[key] for p in params],
                               dtype=float)
    return arrays, {"path": "", **{p["path"]: p.get("unit") or "" for p in params}}


# --------------------------------------------------------------------------- running
def simulate(problem: Problem,
             progress: Callable[[float, float], None] | None = None) -> SimulationRun:
    """Simulate a problem forward from its initial state with its own settings.

    Parameters
    ----------
    problem : Problem
        Without an ``optimize:`` section (:func:`require_verb`).
    progress : callable, optional
        Called as ``progress(time reached [s], total time [s])``.

    Returns
    -------
    SimulationRun

    Raises
    ------
    ProblemError
        A section simulate would ignore.
    SimulationError
        The integration failed.
    """
    require_verb(problem, "simulate")
    result = simulation.simulate(problem, progress=progress)
    data = plain(simulation.summary(problem, result))
    arrays, units = _columns(result.columns())
    return SimulationRun(problem.name, data, arrays, units, problem.path,
                         problem_inputs(problem), result)


def optimize(problem: Problem, callback: Callable[[int, float, float], None] | None = None,
             stage: Callable[[str], None] | None = None) -> OptimizationRun:
    """Optimise a problem's gait (IPOPT), verify the optimum by simulation, compare it with
    the problem's own gait.

    Parameters
    ----------
    problem : Problem
        With an ``optimize:`` section.
    callback : callable, optional
        Called per IPOPT iteration as ``callback(iteration, objective, infeasibility)``.
    stage : callable, optional
        Called with each stage's description ("building the NLP", "solving", ...).

    Returns
    -------
    OptimizationRun
        Also when the solver failed or the optimum is not verified: see
        ``summary["status"]`` and :attr:`OptimizationRun.verified`.

    Raises
    ------
    ProblemError
        Bad input, before any solve; among it a study of many optimisations (sampled starts,
        a Pareto front: :func:`gaitopt.optimize.driver.require_one_optimisation`), which
        ``gaitopt optimize`` runs.
    """
    from .optimize import driver

    return optimization_run(driver.run(problem, callback=callback, stage=stage))


def optimization_run(result: OptimizationResult) -> OptimizationRun:
    """The :class:`OptimizationRun` of a finished :func:`gaitopt.optimize.driver.run`."""
    problem = result.problem
    data = plain(result.summary())
    arrays, units = _columns(result.verification.orbit.columns())
    return OptimizationRun(problem.name, data, arrays, units, problem.path,
                           problem_inputs(problem), result)


def _jobs(jobs: Any) -> int:
    """``jobs`` as the command line's ``--jobs`` takes it: None for the CPUs available, else
    a whole number >= 1 (0 was read as "the default" and 2.5 as 2 or 3 by chance).

    Raises
    ------
    TypeError
        Not a whole number (text, a float, a bool).
    ValueError
        Below 1.
    """
    if jobs is None:
        from .sweep import available_cpus

        return available_cpus()
    if isinstance(jobs, bool):
        raise TypeError(f"jobs must be a whole number of processes, got {jobs!r}")
    try:
        count = operator.index(jobs)
    except TypeError:
        raise TypeError(f"jobs must be a whole number of processes, got {jobs!r}") from None
    if count < 1:
        raise ValueError(f"jobs must be at least 1 (got {count})")
    return count


def sweep(grid: Sweep, jobs: int | None = None,
          on_result: Callable[[Any, int, int], None] | None = None) -> SweepRun:
    """Simulate every case of a sweep (cases that fail are recorded, not raised).

    Parameters
    ----------
    grid : Sweep
        From :func:`load` of a file with a ``sweep:`` section.
    jobs : int, optional
        Worker processes (default: the CPUs available, at most one per case); 1 runs the
        cases in this process.
    on_result : callable, optional
        Called as ``on_result(case_result, done, total)`` as each case finishes.

    Returns
    -------
    SweepRun
    """
    if "optimize" in grid.base:
        raise ProblemError(f"{grid.path}: optimize: sweep() simulates each case and would "
                           "ignore this section: optimise the grid with `gaitopt sweep` "
                           "(gaitopt.jobs.sweep_job), or remove it")
    from . import sweep as sweeps

    jobs = min(_jobs(jobs), len(grid.cases))
    result = sweeps.run_sweep(grid, jobs=jobs, on_result=on_result)
    units = {m.name: m.unit for m in sweeps.METRICS}
    named = {}
    rows = result.rows()
    for key in rows[0]:
        values = [row[key] for row in rows]
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        named[f"{key} [{units[key]}]" if key in units else key] = np.array(
            values, dtype=float if numeric else object)
    arrays, array_units = _columns(named)
    inputs = tuple([grid.path] + sorted({str(Path(grid.base_dir) / c.problem.spec.robot)
                                         for c in grid.cases}))
    return SweepRun(grid.name, plain(result.to_json()), arrays, array_units, grid.path,
                    inputs, result)


def calibrate(calibration: Calibration,
              stage: Callable[[str], None] | None = None) -> CalibrationRun:
    """Fit a calibration's parameters to its targets and verify the fit by simulation.

    Parameters
    ----------
    calibration : Calibration
        From :func:`load` of a file with a ``calibrate:`` section.
    stage : callable, optional
        Called with each stage's description.

    Returns
    -------
    CalibrationRun
        Also when the solver failed or a target is not met (``summary["status"]``).
    """
    from . import calibrate as calibration_jobs

    result = calibration_jobs.run_calibration(calibration, stage=stage)
    data = plain(result.to_json())
    arrays, units = _parameter_arrays(data)
    return CalibrationRun(calibration.name, data, arrays, units, calibration.path,
                          problem_inputs(calibration.problem), result)

