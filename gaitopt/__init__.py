"""gaitopt: simulate and optimise the gaits of CPG-driven swimming robots.

The Python API (the functions the command line runs, :mod:`gaitopt.api`)::

    import gaitopt

    problem = gaitopt.load("problems/paper_fig5.yaml")        # validated, immutable
    variant = problem.replace(**{"gait.frequency": 2.0})      # validated again
    run = gaitopt.simulate(variant)                           # a SimulationRun
    run.arrays["t"], run.arrays["F_X"], run.units["F_X"]      # NumPy arrays, SI units
    run.summary["average_speed"]["forward"]                   # summary.json's content
    run.save("results/fig5_2hz")                              # the folder the CLI writes
    again = gaitopt.Result.load("results/fig5_2hz")           # reloaded: kind, arrays

load(path)
    A problem file: a Problem, a Sweep (``sweep:``) or a Calibration (``calibrate:``).
simulate(problem), optimize(problem), sweep(grid), calibrate(calibration)
    Run it; a Result (SimulationRun, OptimizationRun, SweepRun, CalibrationRun).
Result.load(folder)
    A result folder gaitopt wrote, read back (also a Pareto front's: a ParetoRun).
ProblemError
    Bad input: one line naming the file and the field.
SimulationError
    A failed integration.

The names are imported on first use (``import gaitopt`` itself loads no numerical library).
The four verbs share their names with the modules that implement them (``gaitopt.simulate``
is also the module :mod:`gaitopt.simulate`): calling the module runs the verb of
:mod:`gaitopt.api`, so both ``gaitopt.simulate(problem)`` and
``from gaitopt.simulate import SimulationResult`` work. For type checkers, import the
functions from :mod:`gaitopt.api`.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any

__version__ = "0.1.0"

# name -> module that defines it
_API = {
    "load": "api", "Result": "api", "SimulationRun": "api", "OptimizationRun": "api",
    "SweepRun": "api", "ParetoRun": "api", "CalibrationRun": "api", "Problem": "spec",
    "ProblemError": "reader", "OutputError": "output", "SimulationError": "simulate",
}
VERBS = ("simulate", "optimize", "sweep", "calibrate")    # modules that are API verbs too

__all__ = ["__version__", *_API, *VERBS]


class _Verb(types.ModuleType):
    """A module of gaitopt that is also the API verb of its name (see the package's
    docstring): calling it calls :mod:`gaitopt.api`'s function of that name."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        verb = getattr(importlib.import_module(f"{__name__}.api"), self.__name__.rsplit(".")[-1])
        return verb(*args, **kwargs)


class _Package(types.ModuleType):
    """The package: makes each verb's module a :class:`_Verb` as it is bound here (which
    the import system does as it loads a submodule)."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in VERBS and type(value) is types.ModuleType:
            value.__class__ = _Verb
        super().__setattr__(name, value)


def __getattr__(name: str) -> Any:
    """The API's names, imported on first use (PEP 562)."""
    if name in VERBS:
        return importlib.import_module(f".{name}", __name__)    # bound (as a _Verb) by now
    if name not in _API:
        raise AttributeError(f"module 'gaitopt' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_API[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_API, *VERBS})


sys.modules[__name__].__class__ = _Package
