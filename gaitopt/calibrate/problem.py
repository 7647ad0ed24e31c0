"""The calibration problem: its parameters and their resolution into the problem, and its
validation (:func:`calibration_from_dict`). The ``calibrate:`` section's schema is
:mod:`gaitopt.spec.calibrate`."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from .. import dotted
from ..reader import ProblemError, field_name, quote, read_input
from ..spec import (Problem, RobotCache, format_error, load_robot, problem_from_dict,
                    unit_of)
from ..spec.calibrate import CALIBRATE_KEY, MAX_PARAMETERS, QUANTITIES, CalibrateSpec
from .parameter_map import ParameterMap

_NOT_FITTABLE = {
    "cpg.drive_low": "a saturation threshold (the drive's range), not a smooth parameter",
    "cpg.drive_high": "a saturation threshold (the drive's range), not a smooth parameter",
    "cpg.convergence_rate": "it does not change the CPG's limit cycle, which the fit swims",
    "cpg.coupling_weight": "it does not change the CPG's limit cycle, which the fit swims",
    "gait.initial_phase": "it only shifts the start: the periodic orbit does not change",
}


# --------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class Parameter:
    """One fitted parameter: its path, estimate (the initial value), bounds and unit."""

    path: str
    estimate: float
    min: float
    max: float
    unit: str

    @property
    def robot_path(self) -> str | None:
        """The path inside the robot file, for a robot parameter."""
        head, _, rest = self.path.partition(".")
        return rest if head == "robot_overrides" else None

    @property
    def scale(self) -> float:
        return abs(self.estimate) if self.estimate != 0 else self.max - self.min


@dataclass(frozen=True)
class Calibration:
    """A validated calibration problem."""

    name: str
    path: str
    base_dir: Path
    raw: dict[str, Any] = field(repr=False)        # the problem without its calibrate section
    robot_raw: dict[str, Any] = field(repr=False)  # the robot file merged with the overrides
    problem: Problem = field(repr=False)           # the problem at the estimates
    spec: CalibrateSpec = field(repr=False)
    parameters: tuple[Parameter, ...]
    modes: tuple[str, ...]                         # the orbits the targets need
    maps: dict[str, "ParameterMap"] = field(repr=False)
    robots: RobotCache = field(default_factory=RobotCache, repr=False)   # for the variants
    section: dict[str, Any] = field(default_factory=dict, repr=False)    # as written

    def replace(self, **changes: Any) -> "Calibration":
        """This calibration with values changed at dotted paths, validated again as a whole,
        as :meth:`gaitopt.spec.Problem.replace`.

        >>> heavier = calibration.replace(**{"robot_overrides.head.mass": 2.5,
        ...                                  "calibrate.targets.speed.value": 0.30})

        The section's parameters are keyed by dotted paths, so a path does not run into
        ``calibrate.parameters``: give the whole mapping (``**{"calibrate.parameters":
        {...}}``) to change them.

        Raises
        ------
        ProblemError
            One line naming the file and the field.
        """
        raw = {**copy.deepcopy(self.raw), CALIBRATE_KEY: copy.deepcopy(self.section)}
        dotted.set_paths(raw, changes, self.path)
        return calibration_from_dict(raw, self.path, self.base_dir)

    def target_modes(self, name: str) -> tuple[str, ...]:
        q = QUANTITIES[name]
        return q.modes or (self.problem.spec.mode,)

    def variant_raw(self, values: dict[str, float], mode: str | None = None) -> dict[str, Any]:
        """The problem mapping with parameter values set (and the mode, if given)."""
        raw = copy.deepcopy(self.raw)
        for par in self.parameters:
            if par.path in values:
                _set_value(raw, self.robot_raw, par, float(values[par.path]))
        if mode is not None:
            raw["mode"] = mode
        return raw

    def variant(self, values: dict[str, float], mode: str | None = None,
                where: str | None = None) -> Problem:
        """The problem with parameter values set, validated."""
        raw = self.variant_raw(values, mode)
        return problem_from_dict(raw, where or self.path, self.base_dir, self.robots)

    @property
    def estimates(self) -> dict[str, float]:
        return {p.path: p.estimate for p in self.parameters}


def _set_value(raw: dict, robot_raw: dict, par: Parameter, value: float) -> None:
    """Set a parameter in a problem mapping. A robot value goes into ``robot_overrides``,
    carrying its whole top-level entry from the merged robot (lists replace, not merge)."""
    if par.robot_path is None:
        dotted.set_path(raw, par.path, value, CALIBRATE_KEY)
        return
    overrides = raw.setdefault("robot_overrides", {})
    top = dotted.root(par.robot_path)
    if top not in overrides or not isinstance(overrides[top], type(robot_raw.get(top))):
        overrides[top] = copy.deepcopy(robot_raw.get(top, {}))
    dotted.set_path(overrides, par.robot_path, value, CALIBRATE_KEY, keep_quantity=True)


def _resolve(problem: Problem, path: str, where: str) -> tuple[float, str]:
    """The current value and unit of a parameter path; ProblemError if it is no parameter."""
    entry = f"{where}: {field_name([CALIBRATE_KEY, 'parameters', path])}"
    parts = dotted.split(path)
    if not dotted.is_path(path):
        raise ProblemError(f"{entry}: expected a dotted path (e.g. cpg.amplitude_gain)")
    if path in _NOT_FITTABLE:
        raise ProblemError(f"{entry}: cannot be fitted: {_NOT_FITTABLE[path]}")
    roots = {"robot_overrides": problem.robot, "cpg": problem.spec.cpg,
             "gait": problem.spec.gait}
    if parts[0] not in roots or len(parts) < 2:
        raise ProblemError(f"{entry}: not a model parameter (a path starts with "
                           "robot_overrides., cpg. or gait.)")
    node: Any = roots[parts[0]]
    unit, owner, name = "", None, ""
    for depth, part in enumerate(parts[1:], start=1):
        here = ".".join(parts[: depth + 1])
        if isinstance(node, BaseModel):
            if part not in type(node).model_fields:
                known = ", ".join(type(node).model_fields)
                raise ProblemError(f"{entry}: no parameter {quote(part)} at "
                                   f"{field_name([here])} (known: {known})")
            owner, name = type(node), part
            node = dotted.child(node, part)
        elif isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ProblemError(f"{entry}: no item {part} at {here} (a list of "
                                   f"{len(node)} values)")
            node = dotted.child(node, part)
        elif node is None:
            raise ProblemError(f"{entry}: {'.'.join(parts[:depth])} is not set")
        else:
            raise ProblemError(f"{entry}: {'.'.join(parts[:depth])} is a number, not a "
                               "mapping or list")
    if node is None:
        raise ProblemError(f"{entry}: not set in the problem (it takes its value from "
                           "elsewhere, e.g. the drive): set it to fit it")
    if isinstance(node, bool) or not isinstance(node, float):
        kind = type(node).__name__ if not isinstance(node, BaseModel) else "a mapping"
        raise ProblemError(f"{entry}: not a real-valued parameter ({kind})")
    if owner is not None:
        unit = unit_of(owner.model_fields[name])
    return float(node), unit


def calibration_from_dict(raw: dict[str, Any], where: str, base_dir: Path) -> Calibration:
    """Validate a calibration problem mapping: the problem, the section, every parameter and
    target, and the parameters' map to the model at the corners of their bounds.

    Raises
    ------
    ProblemError
        One line naming the field.
    """
    if CALIBRATE_KEY not in raw:
        raise ProblemError(f"{where}: {CALIBRATE_KEY}: missing: a calibration problem needs a "
                           "calibrate section (parameters and targets)")
    section = raw[CALIBRATE_KEY]
    if not isinstance(section, dict):
        raise ProblemError(f"{where}: {CALIBRATE_KEY}: expected a mapping with parameters "
                           f"and targets, got {quote(section)}")
    for key in ("sweep", "optimize"):
        if key in raw:
            raise ProblemError(f"{where}: {key}: a calibration problem cannot also be a "
                               f"{'sweep' if key == 'sweep' else 'gait optimisation'}")
    try:
        spec = CalibrateSpec.model_validate(section)
    except ValidationError as err:
        raise ProblemError(format_error(err, where, prefix=f"{CALIBRATE_KEY}.")) from None
    base = {k: copy.deepcopy(v) for k, v in raw.items() if k != CALIBRATE_KEY}
    robots = RobotCache()
    problem = problem_from_dict(base, where, base_dir, robots)
    if problem.spec.frequency <= 0:
        raise ProblemError(f"{where}: gait.drive: the gait rests (drive below "
                           "cpg.drive_low): there is no orbit to calibrate on")
    for name in spec.targets:
        if name not in QUANTITIES:
            raise ProblemError(f"{where}: {field_name([CALIBRATE_KEY, 'targets', name])}: not "
                               f"a computed quantity (computed: {', '.join(QUANTITIES)})")
    if len(spec.parameters) > MAX_PARAMETERS:
        raise ProblemError(f"{where}: {CALIBRATE_KEY}.parameters: {len(spec.parameters)} "
                           f"parameters, at most {MAX_PARAMETERS}")
    params = []
    for path, bounds in spec.parameters.items():
        estimate, unit = _resolve(problem, path, where)
        if not bounds.min <= estimate <= bounds.max:
            raise ProblemError(f"{where}: {CALIBRATE_KEY}.parameters.{path}: the estimate "
                               f"{estimate:g} lies outside the bounds [{bounds.min:g}, "
                               f"{bounds.max:g}] (it is the fit's initial value)")
        params.append(Parameter(path, estimate, bounds.min, bounds.max, unit))
    modes = []
    for name in spec.targets:
        q = QUANTITIES[name]
        for m in q.modes or (problem.spec.mode,):
            if m not in modes:
                modes.append(m)
    robot_path = (base_dir / problem.spec.robot).resolve()
    _, robot_raw = load_robot(robot_path, problem.spec.robot_overrides, where, robots)
    name = raw.get("name") if isinstance(raw.get("name"), str) else Path(where).stem
    cal = Calibration(name=name, path=where, base_dir=base_dir, raw=base, robot_raw=robot_raw,
                      problem=problem, spec=spec, parameters=tuple(params),
                      modes=tuple(modes), maps={}, robots=robots,
                      section=copy.deepcopy(section))
    # the maps are built from the calibration without them (its variants need no map)
    cal = replace(cal, maps={mode: ParameterMap.build(cal, mode) for mode in modes})
    for par in cal.parameters:
        if all(not cal.maps[m].moves(par.path) for m in modes):
            raise ProblemError(f"{where}: {CALIBRATE_KEY}.parameters.{par.path}: changes "
                               f"none of the model's parameters in the mode(s) the targets "
                               f"need ({', '.join(modes)}): it cannot be fitted")
    return cal


def load_calibration(path: str | Path) -> Calibration:
    """Read and validate a calibration problem file (:func:`calibration_from_dict`)."""
    path = Path(path)
    return calibration_from_dict(read_input(path), str(path), path.parent)
