"""Property-based fuzzing of everything gaitopt reads: problem and robot files, through the CLI.

Each example is a pair of files written to a fresh folder: one of the shipped problems and the
robot file it names, one of the two generated from scratch (one example in 16) or mutated the
way a careless or hostile user would (a key dropped, renamed or given twice, a value of the
wrong type, huge, tiny, NaN or infinite, a subtree replaced by generated data, a ``name`` of
300 characters or with a NUL, YAML aliases, a billion laughs, deep nesting, random bytes,
non-UTF-8, a truncated file). The rule every example must keep, as the README promises:

- exit 0, or 2 with exactly one ``gaitopt: error:`` line on stderr and nothing on stdout, or
  (the running verbs only) 1 for a documented reason: the integration failed, or sweep cases
  failed (each then reported on one line);
- never an exception out of :func:`gaitopt.cli.main` (a traceback for the user);
- never more than 10 s (hypothesis' deadline: it found a stiff problem that took 12 s per
  simulated cycle, now stopped by the integrator's step limit) or 1 GB more peak memory (the
  process's maximum resident set size before and after; peaks only grow, so this bounds each
  example's own peak above what the suite had already reached).

``test_fuzz_check`` runs 2,000 examples through ``gaitopt check`` (validation only, in
process); ``test_fuzz_running_verbs`` 12 through ``simulate`` and ``sweep`` themselves, their
numbers scaled by 10^-6..10^6 so that most still validate and run, simulated time capped at
1.5 s per case. Both are derandomised (the same examples every run) and keep no example
database.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import re
import resource
import tempfile
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from gaitopt.cli import main
from gaitopt.reader import plain_copy

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
ROBOTS = {p.name: yaml.safe_load(p.read_text()) for p in (PROBLEMS / "robots").glob("*.yaml")}
# the bases, weighted by repetition: plain problems are cheap to check, sweeps validate every
# case, a calibration builds its parameter map (about 50 ms)
BASES = [(name, yaml.safe_load((PROBLEMS / name).read_text())) for name in (
    "paper_fig5.yaml", "paper_fig5.yaml", "paper_fig5.yaml", "max_speed.yaml",
    "max_speed_from_rest.yaml", "min_energy.yaml", "paper_fig7_speed_vs_alpha.yaml",
    "paper_fig8_fish_vs_dolphin.yaml", "calibrate_paper.yaml")]
# the running verbs' bases: the Fig. 5 problem, and the Fig. 7 sweep cut to two cases
_SMALL_SWEEP = {**dict(BASES)["paper_fig7_speed_vs_alpha.yaml"],
                "sweep": {"gait.angle_of_attack": [0.0, 0.3]}}
RUNNING = [("simulate", ("paper_fig5.yaml", dict(BASES)["paper_fig5.yaml"])),
           ("sweep", ("paper_fig7_speed_vs_alpha.yaml", _SMALL_SWEEP))]

EXTREMES = [0, -1, 1e-300, -1e-300, 1e-9, 1e9, 1.0e9 + 1, 1e308, -1e308, 10 ** 400,
            float("nan"), float("inf"), float("-inf"), True, None, "", "5", "1e-3", [], {},
            [1, 2], {"value": 1}, "x" * 300]
NAMES = ["x" * 300, "a\x00b", "..", ".", "a/b", "/abs", "", "名前", "con", " spaced "]
KEYS = ["value", "unit", "source", "drive", "left", "right", "gait", "robot", "duration",
        "mass", "length", "sweep", "optimize", "calibrate", "frequency", "<<", "", "x" * 100]
TOP_KEYS = {"problem": ["name", "robot", "gait", "cpg", "simulation", "mode", "sweep",
                        "optimize", "calibrate", "robot_overrides", "description"],
            "robot": ["name", "head", "body", "fins", "hydrodynamics", "buoyancy", "servos",
                      "water_density", "gravity"]}
PEAK_MB_ALLOWED = 1024.0
# examples through `check`: 2,000 (the figure); .ci/run's lowest-versions step asks for
# fewer (it tests that the pinned hypothesis and pydantic run it, not the inputs again)
CHECK_EXAMPLES = int(os.environ.get("GAITOPT_FUZZ_EXAMPLES", "2000"))


# --------------------------------------------------------------------------- mutations
def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path to a value in a mapping/list tree."""
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for key, value in node.items():
            out += _paths(value, prefix + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            out += _paths(value, prefix + (i,))
    return out


def _parent(doc: Any, path: tuple) -> Any:
    for part in path[:-1]:
        doc = doc[part]
    return doc


plain = st.recursive(
    st.none() | st.booleans() | st.integers(-10 ** 12, 10 ** 12)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=8), inner, max_size=4),
    max_leaves=12)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@st.composite
def mutate_tree(draw: st.DrawFn, doc: dict, gentle: bool = False) -> dict:
    """One to three edits of a parsed document: structural ones, or (``gentle``) numbers
    scaled by 10^-6..10^6 only, so that most files still validate and then run."""
    doc = plain_copy(doc)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        if gentle:
            paths = [p for p in paths if _is_number(_parent(doc, p)[p[-1]])]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, last = _parent(doc, path), path[-1]
        kind = "scale" if gentle else draw(st.sampled_from(
            ["drop", "rename", "extreme", "generated", "name", "scale"]))
        if kind == "scale":
            if _is_number(parent[last]) and abs(parent[last]) < 1e300:
                parent[last] = parent[last] * 10.0 ** draw(st.integers(-6, 6))
        elif kind == "drop":
            del parent[last]
        elif kind == "rename" and isinstance(parent, dict):
            parent[draw(st.sampled_from(KEYS) | st.text(max_size=12))] = parent.pop(last)
        elif kind == "extreme":
            parent[last] = plain_copy(draw(st.sampled_from(EXTREMES)))
        elif kind == "generated":
            parent[last] = draw(plain)
        else:
            doc["name"] = draw(st.sampled_from(NAMES))
    return doc


def _laughs() -> str:
    rows = ["lols:", "  l0: &l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    rows += [f"  l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, 9)]
    return "\n".join(rows) + "\n"


@st.composite
def mutate_text(draw: st.DrawFn, text: str) -> bytes:
    """A text-level edit: what a mapping cannot express, or bytes that are no YAML."""
    kind = draw(st.sampled_from(["none"] * 8 + ["duplicate", "alias", "deep", "laughs",
                                             "bytes", "non-utf8", "truncate", "recursive"]))
    lines = text.splitlines(keepends=True)
    keyed = [i for i, line in enumerate(lines) if re.match(r"\s*[A-Za-z_]\w*:", line)]
    if kind == "duplicate" and keyed:
        i = draw(st.sampled_from(keyed))
        lines.insert(i + 1, lines[i])
    elif kind == "alias" and keyed:
        i = draw(st.sampled_from(keyed))
        key = lines[i].split(":")[0]
        lines[i] = f"{key}: *shared\n"
        lines.insert(0, "shared_anchor: &shared [1, 2, {a: 3}]\n")
    elif kind == "deep" and keyed:
        i = draw(st.sampled_from(keyed))
        depth = draw(st.integers(10, 3000))
        lines[i] = lines[i].split(":")[0] + ": " + "[" * depth + "]" * depth + "\n"
    elif kind == "laughs":
        lines.append(_laughs())
    elif kind == "recursive":
        lines.append("loop: &loop {self: *loop}\n")
    data = "".join(lines).encode()
    if kind == "bytes" and data:
        start = draw(st.integers(0, len(data) - 1))
        data = data[:start] + draw(st.binary(min_size=1, max_size=16)) + data[start + 8:]
    elif kind == "non-utf8":
        start = draw(st.integers(0, len(data)))
        data = data[:start] + b"\xff\xfe\xc3" + data[start:]
    elif kind == "truncate" and data:
        data = data[: draw(st.integers(0, len(data) - 1))]
    return data


_Dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)      # libyaml's: 20x faster


def _dump(doc: Any) -> str:
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, allow_unicode=True, width=1000)


@st.composite
def file_pair(draw: st.DrawFn, bases: list[tuple[str, dict]] = BASES,
              cap_seconds: float | None = None) -> tuple[bytes, str, bytes]:
    """(problem file, robot file name, robot file), one of the two mutated; with
    ``cap_seconds`` (the running verbs) numbers only, scaled, and the duration capped."""
    gentle = cap_seconds is not None
    _, problem = draw(st.sampled_from(bases))
    problem = plain_copy(problem)
    robot_name = Path(str(problem.get("robot", ""))).name
    robot_name = robot_name if robot_name in ROBOTS else "ding2011_estimated.yaml"
    robot = ROBOTS[robot_name]            # copied by mutate_tree when it is the one edited
    problem["robot"] = f"robots/{robot_name}"
    if cap_seconds is not None:
        problem.setdefault("simulation", {})["duration"] = cap_seconds
    if not gentle and draw(st.integers(0, 15)) == 0:     # a file generated from scratch
        which = draw(st.sampled_from(["problem", "robot"]))
        doc = draw(st.dictionaries(st.sampled_from(TOP_KEYS[which]), plain, max_size=6))
        if which == "problem":
            doc.setdefault("robot", problem["robot"])
            return _dump(doc).encode(), robot_name, _dumped(robot_name)
        return _dump(problem).encode(), robot_name, _dump(doc).encode()
    if draw(st.booleans()):
        problem = draw(mutate_tree(problem, gentle))
        problem_text = _dump(problem).encode() if gentle else draw(mutate_text(_dump(problem)))
        robot_text = _dumped(robot_name)
    else:
        robot = draw(mutate_tree(robot, gentle))
        problem_text = _dump(problem).encode()
        robot_text = _dump(robot).encode() if gentle else draw(mutate_text(_dump(robot)))
    if cap_seconds is not None and isinstance(problem.get("simulation"), dict):
        duration = problem["simulation"].get("duration")
        if isinstance(duration, (int, float)) and not isinstance(duration, bool) \
                and duration > cap_seconds:     # a mutation may not lengthen the run
            problem["simulation"]["duration"] = cap_seconds
            problem_text = _dump(problem).encode()
    return problem_text, robot_name, robot_text


@functools.lru_cache(maxsize=None)
def _dumped(robot_name: str) -> bytes:
    return _dump(ROBOTS[robot_name]).encode()


# --------------------------------------------------------------------------- running
def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # Linux: kB


def run_cli(args: list[str]) -> tuple[int, str, str]:
    """main(args) in this process: exit code, stdout, stderr; any exception escapes."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    return code, out.getvalue(), err.getvalue()


def check_outcome(verb: str, code: int, out: str, err: str) -> None:
    """The rule of the module docstring for one run."""
    lines = err.splitlines()
    if code == 0:
        assert "Traceback" not in err and "error" not in err, err
        return
    if code == 2:
        assert out == "", out
        assert len(lines) == 1 and lines[0].startswith("gaitopt: error: "), err
        assert len(lines[0]) < 400, f"a long line: {lines[0][:200]}..."
        return
    assert code == 1 and verb != "check", (code, err)
    assert lines and all(line.startswith("gaitopt: error: ") for line in lines), err
    documented = ("integration failed", "non-finite state", "shorter than one cycle")
    assert all(any(reason in line for reason in documented) for line in lines), err


def fuzz_one(files: tuple[bytes, str, bytes], verb: str) -> None:
    problem_text, robot_name, robot_text = files
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "robots").mkdir()
        (folder / "robots" / robot_name).write_bytes(robot_text)
        problem = folder / "problem.yaml"
        problem.write_bytes(problem_text)
        args = (["check", str(problem)] if verb == "check" else
                [verb, str(problem), "--quiet", "--out", str(folder / "out")]
                + (["--jobs", "1"] if verb == "sweep" else []))
        before = _peak_mb()
        code, out, err = run_cli(args)
        assert _peak_mb() - before < PEAK_MB_ALLOWED, "peak memory grew by more than 1 GB"
        check_outcome(verb, code, out, err)
        if code == 2:
            assert not (folder / "out").exists()


FUZZ = settings(deadline=timedelta(seconds=10), derandomize=True, database=None,
                phases=[Phase.explicit, Phase.generate, Phase.shrink], print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.filter_too_much])


@settings(FUZZ, max_examples=CHECK_EXAMPLES)
@given(files=file_pair())
def test_fuzz_check(files: tuple[bytes, str, bytes]) -> None:
    """2,000 mutated problem/robot pairs through `gaitopt check`: exit 0 or 2 (one line)."""
    fuzz_one(files, "check")


@pytest.mark.slow
@settings(FUZZ, max_examples=12)
@given(run=st.sampled_from(RUNNING).flatmap(lambda entry: st.tuples(
    st.just(entry[0]), file_pair(bases=[entry[1]], cap_seconds=1.5))))
def test_fuzz_running_verbs(run: tuple[str, tuple[bytes, str, bytes]]) -> None:
    """A sample through `simulate` and `sweep` (one process) themselves, simulated time
    capped at 1.5 s per case (two cycles of the paper's gait): exit 1 allowed for a
    documented reason."""
    verb, files = run
    fuzz_one(files, verb)
