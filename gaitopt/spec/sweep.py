"""The ``sweep:`` section: a grid over a problem's parameters, every case validated.

A sweep problem is a problem file with a ``sweep:`` section. Each entry of the section is one
*axis* of the grid, in the order written (the first is the x-axis of the plots); the cases
are the full factorial product of the axes::

    sweep:
      gait.angle_of_attack: [0.0, 0.1, 0.2]     # a dotted path into the problem: its values
      mode: [dolphin, fish]
      gait.drive.both: [1, 3, 5]                # alias: gait.drive.left and .right together
      gait.drive.difference: [0, -1, -2]        # derived: d_l = d_r + value (d_r as set)
      pitching:                                 # a zip group: its paths take their i-th
        gait.drive.left: [5, 4]                 # values together (one axis of 2 values)
        gait.drive.right: [5, 5]

Paths name keys of the problem mapping (list items by their index, e.g.
``cpg.amplitude_scales.4``), including ``robot_overrides.<robot field>`` for the robot's
parameters; missing mappings on the way are created. Every case is the base problem with its
values set, validated by :func:`gaitopt.spec.problem_from_dict` before anything runs, so a
path that is not a parameter, a bad value or an empty grid stops the sweep with a one-line
:class:`~gaitopt.reader.ProblemError`.

The cases are run by :mod:`gaitopt.sweep`.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from .. import dotted
from ..limits import MAX_CASES
from ..reader import QUOTE_CHARS, ProblemError, field_name, plain_copy, quote, read_input
from .load import Problem, RobotCache, problem_from_dict
from .problem import NAME_MAX_LENGTH, plain_name
from .robot import FISH_MODE_EDGE_ON

SWEEP_KEY = "sweep"
ALIASES: dict[str, tuple[str, ...]] = {
    # d = d_l = d_r (the paper's Fig. 8): one swept value sets both drives
    "gait.drive.both": ("gait.drive.left", "gait.drive.right"),
}
# Derived paths: swept value v sets target = reference + v, after every plain path of the
# case is set (so the reference may itself be swept).
DERIVED: dict[str, tuple[str, str]] = {
    # d_l - d_r (the paper's Fig. 6 pitching manoeuvre), the right drive held
    "gait.drive.difference": ("gait.drive.left", "gait.drive.right"),
}


# --------------------------------------------------------------------------- the grid
@dataclass(frozen=True)
class Axis:
    """One axis of the grid: one or more problem paths set together.

    Attributes
    ----------
    name : str
        As written in the sweep section (a path, an alias or a zip group's name).
    paths : tuple of str
        The problem paths this axis sets.
    values : tuple of tuple
        Per grid index, one value per path.
    """

    name: str
    paths: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]

    @cached_property
    def merged(self) -> bool:
        """Whether all paths take the same value at every index (one path, or an alias).
        Computed once: each case's label asks (it was once per case, quadratic in cases)."""
        return all(len(set(map(_key, row))) == 1 for row in self.values)

    def display(self, i: int) -> Any:
        """The value at index i as shown in tables and plots (a scalar where possible)."""
        row = self.values[i]
        if self.merged:
            return row[0]
        return ", ".join(f"{path.rsplit('.', 1)[-1]}={_text(v)}"
                         for path, v in zip(self.paths, row))

    def describe(self, i: int) -> str:
        """``name=value`` for index i (a zip group: its paths' last parts and values)."""
        return f"{self.name}={_text(self.display(i))}" if self.merged else self.display(i)

    @property
    def numeric(self) -> bool:
        """Whether every displayed value is a number (a numeric x-axis)."""
        return all(_is_number(self.display(i)) for i in range(len(self.values)))


@dataclass(frozen=True)
class Case:
    """One point of the grid: the base problem with its values set, validated."""

    index: int
    coords: tuple[int, ...]                 # index along each axis
    settings: tuple[tuple[str, Any], ...]   # (path, value) for every swept path
    label: str
    where: str
    raw: dict[str, Any] = field(repr=False)
    problem: Problem = field(repr=False)


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: its axes and every case, ready to run."""

    name: str
    path: str
    base_dir: Path
    base: dict[str, Any] = field(repr=False)    # the problem without its sweep section
    axes: tuple[Axis, ...]
    cases: tuple[Case, ...]
    section: dict[str, Any] = field(default_factory=dict, repr=False)   # as written

    def replace(self, **changes: Any) -> "Sweep":
        """This sweep with values changed at dotted paths of its base problem (every case),
        validated again as a whole, as :meth:`gaitopt.spec.Problem.replace`.

        >>> longer = sweep.replace(**{"simulation.duration": 60.0})
        >>> finer = sweep.replace(sweep={"gait.drive.both": [1, 2, 3, 4, 5]})

        The sweep section's own keys are dotted paths, so a path does not run into it: give
        the whole section (``sweep=``) to change the grid.

        Raises
        ------
        ProblemError
            One line naming the file and the field, or the first case that does not
            validate.
        """
        raw = {**copy.deepcopy(self.base), SWEEP_KEY: copy.deepcopy(self.section)}
        dotted.set_paths(raw, changes, self.path)
        return sweep_from_dict(raw, self.path, self.base_dir)


def _key(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def _text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _expand(path: str) -> tuple[str, ...]:
    return ALIASES.get(path, (path,))


def _check_path(path: Any, where: str, entry: str) -> str:
    if not dotted.is_path(path):
        raise ProblemError(f"{where}: {entry}: expected a dotted path into the problem "
                           f"(e.g. gait.angle_of_attack), got {quote(path)}")
    if dotted.root(path) == SWEEP_KEY:
        raise ProblemError(f"{where}: {entry}: a sweep cannot set its own sweep section")
    return path


def _values(raw: Any, where: str, entry: str) -> list[Any]:
    if not isinstance(raw, list):
        raise ProblemError(f"{where}: {entry}: expected a list of values, got {quote(raw)}")
    if not raw:
        raise ProblemError(f"{where}: {entry}: empty list of values (an empty grid)")
    return raw


def parse_axes(section: Any, where: str) -> tuple[Axis, ...]:
    """The axes of a sweep section (see the module docstring); ProblemError if malformed."""
    if section is None or section == {}:
        raise ProblemError(f"{where}: {SWEEP_KEY}: empty grid (give at least one path with "
                           "a list of values)")
    if not isinstance(section, dict):
        raise ProblemError(f"{where}: {SWEEP_KEY}: expected a mapping of paths to lists of "
                           f"values, got {type(section).__name__}")
    axes, owner = [], {}
    for name, spec in section.items():
        entry = field_name([SWEEP_KEY, name])
        if isinstance(spec, dict):               # a zip group
            if not spec:
                raise ProblemError(f"{where}: {entry}: empty zip group (an empty grid)")
            paths, columns = [], []
            for path, raw in spec.items():
                sub = field_name([SWEEP_KEY, name, path])
                values = _values(raw, where, sub)
                for target in _expand(_check_path(path, where, sub)):
                    paths.append(target)
                    columns.append(values)
            lengths = {len(col) for col in columns}
            if len(lengths) > 1:
                given = ", ".join(f"{p}: {len(c)}" for p, c in zip(paths, columns))
                raise ProblemError(f"{where}: {entry}: a zip group's lists must have equal "
                                   f"lengths ({given})")
            rows = tuple(zip(*columns))
        else:
            _check_path(name, where, entry)
            values = _values(spec, where, entry)
            paths = list(_expand(name))
            rows = tuple(tuple(v for _ in paths) for v in values)
        for path in (DERIVED[p][0] if p in DERIVED else p for p in paths):
            if path in owner:
                raise ProblemError(f"{where}: {entry}: {path} is also swept by "
                                   f"{SWEEP_KEY}.{owner[path]}")
            for other in owner:                   # a path inside another swept path
                if path.startswith(other + ".") or other.startswith(path + "."):
                    raise ProblemError(f"{where}: {entry}: {path} overlaps {other}, swept "
                                       f"by {SWEEP_KEY}.{owner[other]}")
            owner[path] = str(name)
        axes.append(Axis(str(name), tuple(paths), rows))
    n_cases = math.prod(len(axis.values) for axis in axes)
    if n_cases > MAX_CASES:
        raise ProblemError(f"{where}: {SWEEP_KEY}: {n_cases:,} cases, more than the limit of "
                           f"{MAX_CASES:,}")
    return tuple(axes)


def _derived(raw: dict[str, Any], path: str, reference: str, value: Any, where: str) -> float:
    """reference + value for a derived path; ProblemError if either is not a number."""
    node = dotted.get(raw, reference)
    if not _is_number(node):
        raise ProblemError(f"{where}: {path}: needs a number at {reference} (it sets "
                           f"{DERIVED[path][0]} = {reference} + value), got {quote(node)}")
    if not _is_number(value):
        raise ProblemError(f"{where}: {path}: expected a number, got {quote(value)}")
    return float(node) + float(value)


def sweep_from_dict(raw: dict[str, Any], where: str, base_dir: Path) -> Sweep:
    """Validate a sweep problem mapping and every one of its cases.

    Parameters
    ----------
    raw : dict
        The problem file as read from YAML, with its ``sweep`` section.
    where : str
        The file name for messages.
    base_dir : Path
        The folder the robot path is relative to.

    Returns
    -------
    Sweep

    Raises
    ------
    ProblemError
        A one-line message: no or an empty sweep section, a malformed axis, or the first
        case that does not validate (naming the case and the field).
    """
    if SWEEP_KEY not in raw:
        raise ProblemError(f"{where}: {SWEEP_KEY}: missing: a sweep problem needs a sweep "
                           "section (a grid of paths and values)")
    base = {k: copy.deepcopy(v) for k, v in raw.items() if k != SWEEP_KEY}
    axes = parse_axes(raw[SWEEP_KEY], where)
    name = Path(where).stem if base.get("name") is None else _sweep_name(base["name"], where)
    n_cases = math.prod(len(axis.values) for axis in axes)
    robots = RobotCache()                 # one robot file for every case: read it once
    cases = []
    for index, coords in enumerate(itertools.product(*(range(len(a.values)) for a in axes))):
        settings = [(path, value) for axis, i in zip(axes, coords)
                    for path, value in zip(axis.paths, axis.values[i])]
        label = ", ".join(axis.describe(i) for axis, i in zip(axes, coords))
        shown = (label if label.isprintable() and len(label) <= 2 * QUOTE_CHARS
                 else quote(label, 2 * QUOTE_CHARS))       # one line, short
        case_where = f"{where}: sweep case {index + 1}/{n_cases} ({shown})"
        case_raw = plain_copy(base)
        for path, value in settings:
            if path not in DERIVED:
                dotted.set_path(case_raw, path, value, case_where)
        for path, value in settings:
            if path in DERIVED:
                target, reference = DERIVED[path]
                dotted.set_path(case_raw, target,
                         _derived(case_raw, path, reference, value, case_where), case_where)
        # (cut so that a name of the longest plain length still makes a valid case name)
        case_raw["name"] = f"{name[:NAME_MAX_LENGTH - 11]}_case{index + 1}"
        problem = problem_from_dict(case_raw, case_where, base_dir, robots)
        cases.append(Case(index, coords, tuple(settings), label, case_where, case_raw,
                          problem))
    _check_effect(axes, cases, where)
    return Sweep(name, where, base_dir, base, axes, tuple(cases),
                 plain_copy(raw[SWEEP_KEY]))


# What fish mode holds (MODEL.md section 5; gaitopt.model.parameters): the fins edge-on and
# still, so their angle of attack is set to 0, their area and span meet no flow, and their
# coefficients normal to the plane (FISH_MODE_EDGE_ON) are set to 0.
NO_EFFECT_IN_FISH_MODE = {
    "gait.angle_of_attack": "the fins are held: alpha is set to 0",
    "robot_overrides.fins.area": "the fins are edge-on: no area",
    "robot_overrides.fins.span": "the fins are edge-on: no span",
    **{f"robot_overrides.fins.{name}": f"the fins are edge-on: {name} is set to 0"
       for name in FISH_MODE_EDGE_ON}}


def _check_effect(axes: tuple[Axis, ...], cases: list[Case], where: str) -> None:
    """Refuse an axis that changes nothing in any case: a sweep of the fins' angle of attack
    or area in fish mode alone ran, and tabulated and plotted the same figures for every
    value (gaitopt sweep, alpha 0 / 0.3 / 0.6 and area 0.003 / 0.02 m^2: 0.344226836 m/s
    each) as if they were a curve."""
    if not cases or any(case.problem.spec.mode != "fish" for case in cases):
        return
    for axis in axes:
        if all(path in NO_EFFECT_IN_FISH_MODE for path in axis.paths):
            why = "; ".join(NO_EFFECT_IN_FISH_MODE[path] for path in axis.paths)
            raise ProblemError(f"{where}: {SWEEP_KEY}.{axis.paths[0]}: has no effect in fish "
                               f"mode, the mode of every case ({why}): every case would be "
                               "the same")


def _sweep_name(name: Any, where: str) -> str:
    """The sweep's own name (its cases get derived names): a plain name, as a problem's."""
    try:
        if not isinstance(name, str):
            raise ValueError(f"expected text, got {type(name).__name__}")
        return plain_name(name)
    except ValueError as exc:
        raise ProblemError(f"{where}: name: {exc}") from None


def read_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep problem file (:func:`sweep_from_dict`)."""
    path = Path(path)
    return sweep_from_dict(read_input(path), str(path), path.parent)
