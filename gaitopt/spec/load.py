"""Loading: a problem file read, validated as a whole, then immutable (:class:`Problem`).

Files are read by :func:`gaitopt.reader.read_input` (safe on hostile YAML); every section
is checked against its schema, the robot file (with ``robot_overrides`` merged in), the gait
against the robot, the work against :mod:`gaitopt.limits` (:mod:`.work`), and each of
``optimize.starts`` as a gait of its own. All input errors are raised as
:class:`~gaitopt.reader.ProblemError` with a one-line message naming the file, the field and
the problem.
"""

from __future__ import annotations

import copy
import json
import stat
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ..dotted import deep_merge, merged_from, set_paths
from ..reader import QUOTE_CHARS, ProblemError, plain_copy, quote, read_input
from .base import Frozen
from .errors import error_location, format_error
from .problem import CPGConstants, Gait, ProblemSpec, Simulation
from .robot import Robot
from .work import check_optimize, check_work


class Problem(Frozen):
    """A validated problem: the robot resolved and every cross-field rule checked."""

    name: str
    path: str
    spec: ProblemSpec
    robot: Robot
    raw: dict[str, Any]
    base_dir: str = "."      # the folder the robot path is relative to (for variants)

    @property
    def gait(self) -> Gait:
        return self.spec.gait

    @property
    def cpg(self) -> CPGConstants:
        return self.spec.cpg

    @property
    def simulation(self) -> Simulation:
        return self.spec.simulation

    def replace(self, **changes: Any) -> "Problem":
        """This problem with values changed at dotted paths, validated again as a whole.

        >>> faster = problem.replace(**{"gait.frequency": 2.0,
        ...                             "robot_overrides.hydrodynamics.current": 0.1})

        Parameters
        ----------
        **changes
            ``path: value``; a path runs through the problem file's mappings and list
            indices (``cpg.amplitude_scales.2``), missing mappings are created. Robot values
            go through ``robot_overrides``.

        Returns
        -------
        Problem
            A new problem (this one is unchanged), checked exactly as a file with these
            values would be (the schema, the robot, the gait, the work, ``optimize``).

        Raises
        ------
        ProblemError
            One line naming the problem file and the field (``<file>: gait.frequency:
            ...``), also for a path that names no field.
        """
        raw = copy.deepcopy(self.raw)
        set_paths(raw, changes, self.path)
        return problem_from_dict(raw, self.path, Path(self.base_dir))


def provenance(raw_robot: dict[str, Any], prefix: str = "") -> dict[str, str]:
    """Map dotted field paths to the 'source' given for them in a robot file."""
    found: dict[str, str] = {}
    items = raw_robot.items() if isinstance(raw_robot, dict) else enumerate(raw_robot)
    for key, value in items:
        path = f"{prefix}{key}"
        if isinstance(value, dict) and "value" in value:
            found[path] = str(value.get("source", "unspecified"))
        elif isinstance(value, (dict, list)):
            found.update(provenance(value, path + "."))
    return found



class RobotCache:
    """Robots validated once per (file, overrides) within one validation run.

    The cases of a sweep, a calibration's corners and an optimisation's starts share one
    robot file and mostly its overrides: read and validated once, not once per case (a
    10,000-case sweep spent 300 s re-reading its robot file). Failures are not cached (each
    names its own case). By default meant for one run: it does not notice a file changing
    meanwhile. With ``watch_files`` it does (a file is known by its path and its status:
    size, modification time, inode), for a process that outlives one run (a study's worker
    process, :mod:`gaitopt.cases`), and keeps the newest ``max_robots`` robots.
    """

    def __init__(self, watch_files: bool = False, max_robots: int | None = None) -> None:
        self.paths: dict[tuple[Path, str], Path] = {}   # (folder, robot: as written) -> file
        self._files: dict[str, dict[str, Any]] = {}
        self._robots: dict[tuple[str, str], tuple[Robot, dict[str, Any]]] = {}
        self.reads = 0                  # files read (for tests of the sharing)
        self.watch_files = watch_files
        self.max_robots = max_robots

    def read(self, path: Path) -> dict[str, Any]:
        key = self._file(path)
        if key not in self._files:
            self._files[key] = read_input(path)
            self.reads += 1
            if self.max_robots is not None and len(self._files) > self.max_robots:
                del self._files[next(iter(self._files))]
        return self._files[key]

    def get(self, path: Path, overrides: dict[str, Any] | None) -> tuple | None:
        return self._robots.get(self._key(path, overrides))

    def put(self, path: Path, overrides: dict[str, Any] | None,
            loaded: tuple[Robot, dict[str, Any]]) -> None:
        self._robots[self._key(path, overrides)] = loaded
        if self.max_robots is not None and len(self._robots) > self.max_robots:
            del self._robots[next(iter(self._robots))]          # the oldest

    def _file(self, path: Path) -> str:
        """The file's key: its path, and with ``watch_files`` its status (a file that cannot
        be stat'ed gets a key of its own each time: read_input then reports why)."""
        if not self.watch_files:
            return str(path)
        try:
            st = path.stat()
        except (OSError, ValueError):
            return f"{path}\0unreadable\0{self.reads}"
        return f"{path}\0{st.st_size}:{st.st_mtime_ns}:{st.st_ino}"

    def _key(self, path: Path, overrides: dict[str, Any] | None) -> tuple[str, str]:
        return self._file(path), json.dumps(overrides or {}, sort_keys=True, default=repr)


def load_robot(path: str | Path, overrides: dict[str, Any] | None = None,
               overrides_from: str | None = None,
               cache: RobotCache | None = None) -> tuple[Robot, dict]:
    """Read and validate a robot file; ``overrides`` (from file ``overrides_from``) merged in.

    ``cache`` shares robots already validated in this run (:class:`RobotCache`).
    """
    path = Path(path)
    found = cache.get(path, overrides) if cache is not None else None
    if found is not None:
        return found
    raw = cache.read(path) if cache is not None else read_input(path)
    if overrides:
        try:
            raw = deep_merge(raw, overrides)
        except LookupError as exc:
            raise ProblemError(f"{overrides_from or '(problem)'}: robot_overrides.{exc.args[0]}") \
                from None
    try:
        loaded = Robot.model_validate(raw), raw
    except ValidationError as err:
        if overrides and merged_from(overrides, error_location(err)):
            raise ProblemError(format_error(err, overrides_from or "(problem)",
                                            prefix="robot_overrides.")) from None
        applied = " (after robot_overrides)" if overrides else ""
        raise ProblemError(format_error(err, str(path)) + applied) from None
    if cache is not None:
        cache.put(path, overrides, loaded)
    return loaded


def _check_gait(problem: ProblemSpec, robot: Robot, where: str) -> None:
    gait, cpg = problem.gait, problem.cpg
    for side in ("left", "right"):
        d = getattr(gait.drive, side)
        if d > cpg.drive_high:
            raise ProblemError(f"{where}: gait.drive.{side}: {d} is above cpg.drive_high "
                               f"{cpg.drive_high} (the paper's maximum drive is 5)")
    if gait.phase_lags is not None and len(gait.phase_lags) != robot.n_body - 1:
        raise ProblemError(f"{where}: gait.phase_lags: {len(gait.phase_lags)} values given, "
                           f"the robot has {robot.n_body - 1} body joint pairs")
    if gait.amplitudes is not None and len(gait.amplitudes) != robot.n_joints:
        raise ProblemError(f"{where}: gait.amplitudes: {len(gait.amplitudes)} values given, "
                           f"the robot has {robot.n_joints} joints {robot.joint_names()}")
    scales = cpg.amplitude_scales
    if scales is not None and len(scales) != robot.n_joints:
        raise ProblemError(f"{where}: cpg.amplitude_scales: {len(scales)} values given, "
                           f"the robot has {robot.n_joints} joints {robot.joint_names()}")
    if gait.angle_of_attack != 0 and robot.fins is None:
        raise ProblemError(f"{where}: gait.angle_of_attack: the robot has no fins")
    if robot.fins is None and "fin_phase" in gait.model_fields_set:
        raise ProblemError(f"{where}: gait.fin_phase: the robot has no fins")
    variables = problem.optimize.variables if problem.optimize is not None else None
    if robot.fins is None and variables is not None:
        for name in ("fin_phase", "angle_of_attack"):    # (their defaults: no word of fins)
            if name in variables.model_fields_set:
                raise ProblemError(f"{where}: optimize.variables.{name}: the robot has no "
                                   "fins (a bound on a variable of the fins)")


def _check_mode(problem: ProblemSpec, robot: Robot, where: str, robot_path: Path) -> None:
    """Fish mode needs the head's side area (its lateral motion meets the side of the head)."""
    if problem.mode == "fish" and robot.head.lateral_area is None:
        raise ProblemError(f"{where}: mode: fish mode needs head.lateral_area (the head's side "
                           f"area); the robot ({robot_path.name}) has none")
    if (problem.mode == "fish" and robot.hydrodynamics.added_mass
            and robot.head.normal_area == 0):
        raise ProblemError(f"{where}: mode: fish mode with hydrodynamics.added_mass needs "
                           "head.normal_area > 0 (the head's height is estimated as span * "
                           "lateral_area / normal_area)")


def _robot_path(spec: ProblemSpec, where: str, base_dir: Path,
                robots: RobotCache | None) -> Path:
    """The robot file's resolved path; ProblemError if it is no file (a folder, or nothing)."""
    if robots is not None and not robots.watch_files and (base_dir, spec.robot) in robots.paths:
        return robots.paths[base_dir, spec.robot]
    path = base_dir / spec.robot
    try:
        path = path.resolve()
        mode = path.stat().st_mode          # (one stat tells a file, a folder or neither)
    except (OSError, ValueError):           # none there, a NUL byte, a name too long
        mode = 0
    if not stat.S_ISREG(mode):
        what = "is a folder, not a file" if stat.S_ISDIR(mode) else "not found"
        raise ProblemError(f"{where}: robot: robot file {quote(spec.robot)} {what} "
                           f"(looked at {quote(str(path), 2 * QUOTE_CHARS)})")
    if robots is not None and not robots.watch_files:    # (read only then: above)
        robots.paths[base_dir, spec.robot] = path
    return path


def problem_from_dict(raw: dict[str, Any], where: str, base_dir: Path,
                      robots: RobotCache | None = None) -> Problem:
    """Validate a problem mapping (as read from YAML) whose robot path is relative to base_dir.

    Every section is checked: the schema, the robot file (with ``robot_overrides``), the gait
    against the robot, the work against :mod:`gaitopt.limits`, and each of
    ``optimize.starts`` as a gait of its own. ``robots`` shares robot files already read in
    this run (a sweep's cases).

    Raises
    ------
    ProblemError
        One line naming the file (``where``), the field and the problem.
    """
    try:
        spec = ProblemSpec.model_validate(raw)
    except ValidationError as err:
        raise ProblemError(format_error(err, where)) from None
    robot_path = _robot_path(spec, where, base_dir, robots)
    robot, _ = load_robot(robot_path, spec.robot_overrides, where, robots)
    _check_gait(spec, robot, where)
    _check_mode(spec, robot, where, robot_path)
    check_work(spec, where)
    check_optimize(spec, where)
    name = spec.name or Path(where).stem
    problem = Problem(name=name, path=where, spec=spec, robot=robot, raw=plain_copy(raw),
                      base_dir=str(base_dir))
    start_problems(problem, robots)
    return problem


def start_problems(problem: Problem,
                   robots: RobotCache | None = None) -> list[tuple[dict[str, Any], Problem]]:
    """Each of ``optimize.starts`` merged into the problem's gait, validated as a problem
    (the optimisation section left out: a start is a gait, not another optimisation).

    Returns
    -------
    list of (dict, Problem)
        Per start: its override as written, and the problem it makes.
    """
    opt = problem.spec.optimize
    out = []
    listed = opt.starts if opt is not None and isinstance(opt.starts, list) else ()
    for i, override in enumerate(listed):      # (sampled starts: gaitopt.studies)
        raw = {key: value for key, value in problem.raw.items() if key != "optimize"}
        raw["gait"] = {**(raw.get("gait") or {}), **copy.deepcopy(override)}
        where = f"{problem.path}: optimize.starts.{i}"
        out.append((dict(override),
                    problem_from_dict(raw, where, Path(problem.base_dir), robots)))
    return out


def read(path: str | Path) -> Problem:
    """Read and validate a problem file (not a sweep's or a calibration's).

    Raises
    ------
    ProblemError
        One line naming the file, the field and the problem.
    """
    path = Path(path)
    raw = read_input(path)
    if "sweep" in raw:
        raise ProblemError(f"{path}: sweep: a sweep problem (a grid of cases): run "
                           f"`gaitopt sweep {path}`")
    if "calibrate" in raw:
        raise ProblemError(f"{path}: calibrate: a calibration problem (parameters fitted to "
                           f"targets): run `gaitopt calibrate {path}`")
    return problem_from_dict(raw, str(path), path.parent, RobotCache())
