"""Shared helpers: problems derived from the shipped ones by deep-merged overrides, and the
CLI's one-line error; the order and grouping of the tests for pytest-xdist.

The suite runs in one process per core (``python -m pytest -q -n auto --dist loadgroup``,
README, .ci/run). Two rules make that fast, neither changes what a test checks:

- the slow tests (``slow`` marker: the end-to-end runs of tens of seconds to minutes) are
  collected first, so that they start at once on the workers and the many short tests fill
  the gaps, instead of one long test starting last and running alone;
- a test that uses one of the expensive module-scoped fixtures in :data:`SHARED_FIXTURES`
  goes to the same worker as the other tests of its module that use it
  (``xdist_group``), so that the fixture is computed once, not once per worker (a module
  may instead name a group for its tests: tests/test_interrupt.py's tests and the 200-case
  sweep, each running two gaitopt processes, run one after another).

Both are about time only: a test is correct in any order and on any worker (each module
fixture is computed wherever it is first needed); without ``-n`` the order is the only
change, and ``--dist load`` ignores the groups.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import pytest
import yaml

from gaitopt.cli import main
from gaitopt.dotted import deep_merge

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"


def make_problem(base: str = "paper_fig5.yaml", **overrides):
    """A validated problem: a shipped problem file with nested overrides merged in."""
    from gaitopt.problem import problem_from_dict

    raw = yaml.safe_load((PROBLEMS / base).read_text())
    raw = deep_merge(raw, overrides)
    return problem_from_dict(raw, f"{base} (test variant)", PROBLEMS)


# Module-scoped fixtures that cost seconds (a simulation, an optimisation, a compile cache
# filled by a real run): their users share a worker. A fixture missing here is only
# computed once more per worker.
SHARED_FIXTURES = frozenset({"paper_orbit", "result_dir", "result", "pitching",
                             "rhs_only_cache", "max_speed"})


@pytest.hookimpl(tryfirst=True)          # before xdist reads the groups (pytest-xdist 3.0)
def pytest_collection_modifyitems(config, items):
    """Slow tests first (a stable sort), and the users of a shared module fixture grouped."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
    for item in items:
        module = getattr(item, "module", None)
        shared = sorted(name for name in SHARED_FIXTURES & set(getattr(item, "fixturenames", ()))
                        if module is not None and hasattr(module, name))
        if shared and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(f"{module.__name__}:{shared[0]}"))


def short_fig5() -> dict:
    """The Fig. 5 problem as a YAML mapping, cut to 1 s (> 1.5 cycles at 1.65 Hz: the body
    moves visibly, a whole run in about a second; one cycle averaged), its robot path made
    absolute so that it can be written into any folder."""
    raw = yaml.safe_load((PROBLEMS / "paper_fig5.yaml").read_text())
    raw["robot"] = str(PROBLEMS / raw["robot"])
    raw["simulation"].update(duration=1.0, average_cycles=1)
    return raw


def short_problem(folder: Path, filename: str = "p.yaml", **top) -> Path:
    """:func:`short_fig5` written into ``folder`` as ``filename``; ``top`` sets top-level
    keys (e.g. name)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / filename
    path.write_text(yaml.safe_dump({**short_fig5(), **top}))
    return path


@pytest.fixture(scope="session")
def short_simulation(tmp_path_factory) -> Path:
    """A result folder of ``gaitopt simulate`` on :func:`short_fig5`, for the tests that
    animate or refuse to animate one (tests/test_cli_animate.py, tests/test_output.py): one
    run per process. A test may add an animation to it, never change what simulate wrote."""
    tmp = tmp_path_factory.mktemp("short_simulation")
    problem = short_problem(tmp, "short.yaml")
    out = tmp / "result"
    assert main(["simulate", str(problem), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture
def problem_factory():
    return make_problem


def error_line(capsys) -> str:
    """The CLI's error output, which must be exactly one ``gaitopt: error:`` line."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("gaitopt: error: ")
    return err[0]
