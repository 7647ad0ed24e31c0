"""Bad input: every malformed or non-physical problem gives one clear line and exit code 2.

Each case is a small edit of the shipped problem (problems/paper_fig5.yaml) and robot file
(problems/robots/ding2011_estimated.yaml), written into ``tmp_path`` with the robot path
relative to the problem file, then run through ``gaitopt simulate``.
"""

from __future__ import annotations

import copy
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import pytest
import yaml

from gaitopt import dotted
from gaitopt.cli import main
from gaitopt.problem import load_problem, load_robot

from .conftest import error_line

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = ROOT / "problems" / "paper_fig5.yaml"
ROBOT = ROOT / "problems" / "robots" / "ding2011_estimated.yaml"
ROBOT_REL = "robots/ding2011_estimated.yaml"
PROBLEM_NAME = "problem.yaml"

Edit = Callable[[dict], Any]


# --------------------------------------------------------------------------- edits
def set_(path: str, value: Any) -> Edit:
    """Set the value at a dotted path (list indices as numbers)."""

    def edit(data: dict) -> None:
        dotted.set_path(data, path, value, PROBLEM_NAME)

    return edit


def del_(path: str) -> Edit:
    def edit(data: dict) -> None:
        parent, last = dotted.parent_of(data, path)
        del parent[last]

    return edit


def both(*edits: Edit) -> Edit:
    def edit(data: dict) -> None:
        for one in edits:
            one(data)

    return edit


@dataclass
class Case:
    id: str
    expect: tuple[str, ...]  # substrings of the message: the file, the field path, the problem
    problem: Edit | None = None  # edits of the problem mapping
    robot: Edit | None = None  # edits of the robot mapping
    problem_text: str | bytes | None = None  # raw problem file instead
    robot_text: str | None = None  # raw robot file instead
    run_path: str = PROBLEM_NAME  # what to pass to `gaitopt simulate`, relative to tmp_path
    command: str = "simulate"  # the verb that reads it (every case also goes through check)
    absent: tuple[str, ...] = ()  # substrings the message must not hold (echoed content)


P, R = PROBLEM_NAME, "ding2011_estimated.yaml"  # the file each message must name


def problem_yaml(extra: str = "", replace: tuple[str, str] | None = None) -> str:
    """The shipped problem as YAML text (robot path relative to tmp_path), edited as text:
    for what a mapping cannot hold (a key given twice, aliases, deep nesting)."""
    problem = yaml.safe_load(PROBLEM.read_text())
    problem["robot"] = ROBOT_REL
    text = yaml.safe_dump(problem, sort_keys=False)
    if replace is not None:
        assert replace[0] in text, replace[0]
        text = text.replace(replace[0], replace[1], 1)
    return text + extra


def laughs(key: str = "lols") -> str:
    """The "billion laughs": 9 levels of 9 aliases, under 1 kB, 9^9 values when expanded."""
    rows = [f"  l0: &l0 [{', '.join(['lol'] * 9)}]"]
    rows += [f"  l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, 9)]
    return f"{key}:\n" + "\n".join(rows) + "\n"


DEEP = "[" * 5000 + "]" * 5000          # 5000 levels: PyYAML's composer recursed per level
SECRET = "TOPSECRET-" + "x" * 200        # a value of an unrelated file, never to be echoed
ONE_400_ZEROS = 10 ** 400                # beyond any float: OverflowError on float()


def _optimize(**changes: Any) -> dict[str, Any]:
    """The shipped periodic max-speed section with changes (a valid section otherwise)."""
    section = yaml.safe_load((ROOT / "problems" / "max_speed.yaml").read_text())["optimize"]
    for path, value in changes.items():
        node = section
        *parents, last = path.split("__")
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = value
    return section

CASES = [
    # ---- files and YAML
    Case("problem-not-found", ("missing.yaml", "file not found"), run_path="missing.yaml"),
    Case("problem-is-a-folder", ("robots", "file not found"), run_path="robots"),
    Case("malformed-yaml-unclosed-bracket", (P, "malformed YAML", "started at line 2"),
         problem_text="name: x\ngait: {drive: [1, 2\n"),
    Case("malformed-yaml-mapping-in-scalar", (P, "malformed YAML", "line 1"),
         problem_text="gait: drive: 5\n"),
    Case("malformed-robot-yaml", (R, "malformed YAML"), robot_text="head: [\n"),
    Case("malformed-yaml-control-character", (P, "malformed YAML", "special characters"),
         problem_text="name: \"x\x07\"\n"),
    Case("not-utf8", (P, "UTF-8"), problem_text=b"name: \xff\xfe caf\xe9\n"),
    Case("top-level-list", (P, "expected a mapping at the top level"),
         problem_text="- robot\n- gait\n"),
    Case("top-level-scalar", (P, "expected a mapping at the top level"),
         problem_text="just a string\n"),
    Case("empty-file", (P, "expected a mapping at the top level"), problem_text=""),
    Case("robot-top-level-list", (R, "expected a mapping at the top level"),
         robot_text="- head\n- body\n"),
    Case("robot-file-missing", (P, "robot:", "nope.yaml", "not found"),
         problem=set_("robot", "robots/nope.yaml")),
    Case("robot-file-is-a-folder", (P, "robot:", "is a folder, not a file"),
         problem=set_("robot", "robots")),
    # ---- unknown keys
    Case("unknown-top-level-key", (P, "gaits: unknown key"), problem=set_("gaits", {})),
    Case("unknown-nested-key", (P, "gait.drve: unknown key"), problem=set_("gait.drve", 5)),
    Case("unknown-nested-key-deep", (P, "simulation.initial.speed: unknown key"),
         problem=set_("simulation.initial", {"speed": [0, 0, 0]})),
    Case("unknown-robot-key", (R, "head.mas: unknown key"), robot=set_("head.mas", 2.4)),
    Case("unknown-robot-key-in-list", (R, "body.2.lenght: unknown key"),
         robot=set_("body.2.lenght", 0.08)),
    Case("unknown-quantity-key", (R, "head.mass", "unknown key", "unti"),
         robot=set_("head.mass", {"value": 2.4, "unti": "kg"})),
    Case("quantity-without-value", (R, "head.mass", "needs 'value'"),
         robot=set_("head.mass", {"unit": "kg", "source": "guess"})),
    # ---- missing fields
    Case("missing-gait", (P, "gait: missing required field"), problem=del_("gait")),
    Case("missing-robot-path", (P, "robot: missing required field"), problem=del_("robot")),
    Case("missing-drive-left", (P, "gait.drive.left: missing required field"),
         problem=del_("gait.drive.left")),
    Case("missing-robot-field", (R, "head.mass: missing required field"),
         robot=del_("head.mass")),
    Case("missing-body-link-field", (R, "body.3.inertia: missing required field"),
         robot=del_("body.3.inertia")),
    # ---- wrong types
    Case("string-for-number", (P, "gait.drive.left", "expected a number", "'fast'"),
         problem=set_("gait.drive.left", "fast")),
    Case("string-for-number-robot", (R, "body.0.mass", "expected a number in kg", "'heavy'"),
         robot=set_("body.0.mass", {"value": "heavy", "unit": "kg"})),
    Case("bool-for-number", (P, "simulation.duration", "expected a number in s", "True"),
         problem=set_("simulation.duration", True)),
    Case("yaml-1.1-exponent-is-a-string", (R, "hydrodynamics.smoothing_speed", "decimal point"),
         robot_text=ROBOT.read_text().replace("{value: 0.001, unit: m/s", "{value: 1e-3, unit: m/s")),
    Case("nan-for-number", (P, "gait.drive.left", "finite"),
         problem=set_("gait.drive.left", float("nan"))),
    Case("string-for-integer", (P, "simulation.samples_per_cycle", "valid integer", "'many'"),
         problem=set_("simulation.samples_per_cycle", "many")),
    Case("string-for-list", (P, "gait.phase_lags", "valid list", "'0.5, 0.5, 0.5'"),
         problem=set_("gait.phase_lags", "0.5, 0.5, 0.5")),
    Case("list-of-wrong-type", (P, "gait.phase_lags.1", "expected a number in rad", "'x'"),
         problem=set_("gait.phase_lags", [0.5, "x", 0.5])),
    Case("number-for-list", (R, "body", "valid list"), robot=set_("body", 4)),
    Case("number-for-mapping", (P, "gait", "valid dictionary", "(got 5)"),
         problem=set_("gait", 5)),
    Case("list-for-mapping", (P, "gait.drive", "valid dictionary"),
         problem=set_("gait.drive", [5, 5])),
    Case("number-for-path", (P, "robot", "valid string"), problem=set_("robot", 5)),
    Case("tuple-of-wrong-length", (P, "simulation.initial.position", "missing"),
         problem=set_("simulation.initial", {"position": [0.0, 0.0]})),
    # ---- non-physical values
    Case("negative-mass", (R, "head.mass", "greater than 0", "-2.4"),
         robot=set_("head.mass", -2.4)),
    Case("negative-mass-as-quantity", (R, "head.mass", "greater than 0", "-2.4"),
         robot=set_("head.mass.value", -2.4)),
    Case("zero-length", (R, "body.1.length", "greater than 0", "got 0"),
         robot=set_("body.1.length.value", 0)),
    Case("negative-area", (R, "body.2.normal_area", "greater than or equal to 0", "-0.006"),
         robot=set_("body.2.normal_area.value", -0.006)),
    Case("negative-inertia", (R, "fins.inertia", "greater than 0"),
         robot=set_("fins.inertia", -1e-5)),
    Case("com-offset-beyond-link", (R, "body.3.com_offset", "beyond", "0.15"),
         robot=set_("body.3.com_offset.value", 0.2)),
    Case("centroid-offset-beyond-head", (R, "head.centroid_offset", "beyond", "0.32"),
         robot=set_("head.centroid_offset.value", 0.5)),
    Case("fin-hinge-beyond-head", (R, "fins.hinge_offset", "beyond", "0.32"),
         robot=set_("fins.hinge_offset.value", 0.4)),
    Case("friction-ratio-above-one", (R, "hydrodynamics.friction_ratio", "less than or equal to 1"),
         robot=set_("hydrodynamics.friction_ratio.value", 1.5)),
    Case("empty-body", (R, "body", "at least 1"), robot=set_("body", [])),
    Case("added-mass-without-span", (R, "hydrodynamics.added_mass", "span"),
         robot=both(set_("hydrodynamics.added_mass", True), del_("body.1.span"))),
    Case("fin-count-three", (R, "fins.count", "1 or 2", "got 3"), robot=set_("fins.count", 3)),
    # ---- units
    Case("wrong-unit-cm", (R, "head.length", "unit 'cm'", "expected 'm'"),
         robot=set_("head.length", {"value": 30, "unit": "cm"})),
    Case("wrong-unit-in-problem", (P, "simulation.duration", "unit 'ms'", "expected 's'"),
         problem=set_("simulation.duration", {"value": 10000, "unit": "ms"})),
    # ---- the gait against the CPG and the robot
    Case("negative-drive", (P, "gait.drive.left", "greater than or equal to 0", "-1"),
         problem=set_("gait.drive.left", -1)),
    Case("drive-above-drive-high", (P, "gait.drive.right", "above cpg.drive_high", "6"),
         problem=set_("gait.drive.right", 6)),
    Case("drive-low-equals-drive-high", (P, "cpg.drive_low", "below drive_high"),
         problem=set_("cpg.drive_low", 5)),
    Case("drive-low-above-drive-high", (P, "cpg.drive_low", "below drive_high"),
         problem=both(set_("cpg.drive_low", 4), set_("cpg.drive_high", 2))),
    Case("too-few-phase-lags", (P, "gait.phase_lags", "2 values", "3 body joint pairs"),
         problem=set_("gait.phase_lags", [0.5, 0.5])),
    Case("too-many-phase-lags", (P, "gait.phase_lags", "5 values"),
         problem=set_("gait.phase_lags", [0.5] * 5)),
    Case("wrong-number-of-amplitudes", (P, "gait.amplitudes", "3 values", "5 joints"),
         problem=set_("gait.amplitudes", [0.2, 0.2, 0.2])),
    Case("negative-amplitude", (P, "gait.amplitudes.4", "greater than or equal to 0"),
         problem=set_("gait.amplitudes", [0.2, 0.2, 0.2, 0.2, -0.2])),
    Case("negative-amplitude-scale", (P, "cpg.amplitude_scales.0", "greater than or equal to 0"),
         problem=set_("cpg.amplitude_scales", [-0.25, 0.3, 0.35, 0.45, 0.3])),
    Case("wrong-number-of-amplitude-scales", (P, "cpg.amplitude_scales", "4 values", "5 joints"),
         problem=set_("cpg.amplitude_scales", [1, 1, 1, 1])),
    Case("angle-of-attack-without-fins", (P, "gait.angle_of_attack", "no fins"),
         problem=both(set_("gait.angle_of_attack", 0.1),
                      set_("cpg.amplitude_scales", [0.25, 0.3, 0.35, 0.45])),
         robot=del_("fins")),
    # the fins' gait and variables on a robot without fins were taken silently (the report
    # then listed fin_phase 0 rad among the optimum's parameters)
    Case("fin-phase-without-fins", (P, "gait.fin_phase", "no fins"),
         problem=both(set_("gait.fin_phase", 0.5),
                      set_("cpg.amplitude_scales", [0.25, 0.3, 0.35, 0.45])),
         robot=del_("fins")),
    Case("fin-variable-without-fins", (P, "optimize.variables.fin_phase", "no fins"),
         command="optimize", problem=both(set_("optimize", _optimize()),
                                          set_("cpg.amplitude_scales", [0.25, 0.3, 0.35, 0.45])),
         robot=del_("fins")),
    # bounds below the relay floor (0.05 rad): IPOPT raised a traceback (LBX > UBX)
    Case("amplitudes-below-the-relay-bound", (P, "optimize.variables.amplitudes.max",
                                              "-0.5", "0.05 rad", "relay_rate"),
         command="optimize", problem=set_("optimize", _optimize(
             variables__amplitudes={"min": -1.0, "max": -0.5}))),
    Case("zero-frequency", (P, "gait.frequency", "greater than 0"),
         problem=set_("gait.frequency", 0)),
    # ---- unknown names (the message lists the valid ones)
    Case("unknown-integrator", (P, "simulation.integrator", "'cvodes'", "'rk4'", "'euler'"),
         problem=set_("simulation.integrator", "euler")),
    Case("unknown-mode", (P, "mode", "'dolphin'", "'fish'"), problem=set_("mode", "bird")),
    # ---- robot_overrides: blamed on the problem file when the override is the bad value
    Case("override-negative-mass", (P, "robot_overrides.head.mass", "greater than 0", "-1"),
         problem=set_("robot_overrides", {"head": {"mass": -1}})),
    Case("override-negative-mass-in-list", (P, "robot_overrides.body.0.mass", "greater than 0"),
         problem=set_("robot_overrides",
                      {"body": [{**yaml.safe_load(ROBOT.read_text())["body"][0], "mass": -1}]})),
    Case("override-unknown-key", (P, "robot_overrides.head.mas: unknown key"),
         problem=set_("robot_overrides", {"head": {"mas": 1}})),
    Case("override-wrong-type", (P, "robot_overrides.body", "valid list"),
         problem=set_("robot_overrides", {"body": {"mass": 1}})),
    Case("override-not-a-mapping", (P, "robot_overrides", "valid dictionary"),
         problem=set_("robot_overrides", [1, 2])),
    Case("override-breaks-robot-file-value",
         (R, "head.com_offset", "beyond", "0.1", "after robot_overrides"),
         problem=set_("robot_overrides", {"head": {"length": 0.1}})),
    # ---- hostile YAML (issue 8): bounded before anything is built from it
    Case("billion-laughs", (P, "lols.l5", "200,000 values", "alias expansion"),
         problem_text=problem_yaml(laughs())),
    Case("billion-laughs-in-robot", (R, "lols.l5", "alias expansion"),
         robot_text=ROBOT.read_text() + laughs()),
    Case("billion-laughs-in-sweep", (P, "lols.l5", "alias expansion"), command="sweep",
         problem_text=problem_yaml(laughs() + "sweep:\n  gait.angle_of_attack: [*l8]\n")),
    Case("recursive-alias", (P, "gait.loop", "recursive"),
         problem_text=problem_yaml(replace=("gait:\n", "gait: &g\n  loop: *g\n"))),
    Case("deep-nesting", (P, "gait.drive.left", "nested deeper than 32 levels"),
         problem_text=problem_yaml(replace=("    left: 5\n", f"    left: {DEEP}\n"))),
    Case("deep-nesting-in-robot", (R, "nested deeper"),
         robot_text=ROBOT.read_text() + f"deep: {DEEP}\n"),
    Case("duplicate-key", (P, "gait.drive.left", "given twice", "lines 14 and 15"),
         problem_text=problem_yaml(replace=("    left: 5\n", "    left: 5\n    left: 4\n"))),
    Case("duplicate-top-level-key", (P, "simulation", "given twice"),
         problem_text=problem_yaml("simulation: {duration: 5.0}\n")),
    Case("duplicate-key-in-robot", (R, "name", "given twice"),
         robot_text=ROBOT.read_text() + "name: another_robot\n"),
    Case("duplicate-sweep-axis", (P, "sweep.gait.angle_of_attack", "given twice"),
         command="sweep", problem_text=problem_yaml(
             "sweep:\n  gait.angle_of_attack: [0.0, 0.1]\n  gait.angle_of_attack: [0.2]\n")),
    Case("file-too-large", (P, "larger than 500,000 bytes"),
         problem_text=problem_yaml("# " + "x" * 1_000_000 + "\n")),
    Case("yaml-integer-of-5000-digits", (P, "simulation.duration", "too large"),
         problem_text=problem_yaml(replace=("duration: 20.0", "duration: 1" + "0" * 5000))),
    Case("yaml-timestamp", (P, "description", "a date"),
         problem_text=problem_yaml(replace=("description: Dolphin", "description: 2011-08-28"
                                            "\nx: Dolphin"))),
    Case("yaml-key-not-text", (P, "True", "not text"), problem_text=problem_yaml("yes: 1\n")),
    # ---- absurd values: one line naming the field, whatever the magnitude
    Case("duration-1-and-400-zeros", (P, "simulation.duration", "magnitude at most 1e9"),
         problem=set_("simulation.duration", ONE_400_ZEROS)),
    Case("mass-1-and-400-zeros", (R, "head.mass.value", "magnitude at most 1e9"),
         robot=set_("head.mass.value", ONE_400_ZEROS)),
    Case("duration-1e308", (P, "simulation.duration", "1e+308", "magnitude at most 1e9"),
         problem=set_("simulation.duration", 1.0e308)),
    Case("mass-1e308", (R, "body.2.mass.value", "1e+308", "magnitude"),
         robot=set_("body.2.mass.value", 1.0e308)),
    Case("nan-in-initial-position", (P, "simulation.initial.position.1", "nan", "finite"),
         problem=set_("simulation.initial", {"position": [0.0, float("nan"), 0.0]})),
    Case("inf-in-initial-velocity", (P, "simulation.initial.velocity.0", "inf", "finite"),
         problem=set_("simulation.initial", {"velocity": [float("inf"), 0.0, 0.0]})),
    Case("nan-optimize-bound", (P, "optimize.variables.frequency.min", "nan", "finite"),
         command="optimize", problem=set_("optimize", _optimize(
             variables__frequency={"min": float("nan"), "max": 2.5}))),
    # ---- YAML's true/false where a number is expected (pydantic's lax mode reads 1 and 0)
    Case("boolean-substeps", (P, "optimize.transcription.substeps", "expected a number",
                              "True"),
         command="optimize", problem=set_("optimize", _optimize(
             transcription={"intervals": 40, "substeps": True}))),
    Case("boolean-bound", (P, "optimize.variables.frequency.max", "expected a number"),
         command="optimize", problem=set_("optimize", _optimize(
             variables__frequency={"min": 0.5, "max": True}))),
    Case("boolean-torque-limit", (P, "optimize.limits.torque", "expected a number", "False"),
         command="optimize", problem=set_("optimize", _optimize(limits__torque=False))),
    Case("boolean-objective-weight", (P, "optimize.objective.terms", "expected a number"),
         command="optimize", problem=set_("optimize", _optimize(
             objective={"terms": {"max_speed": True}}))),
    # ---- a misspelt choice in a tagged union: the field, not the union's member, named
    Case("misspelt-objective", (P, "optimize.objective: Input should be", "'max_sped'"),
         command="optimize", absent=("literal[",),
         problem=set_("optimize", _optimize(objective="max_sped"))),
    Case("misspelt-weighted-objective", (P, "optimize.objective.terms.max_sped: Input"),
         command="optimize", absent=("[key]",), problem=set_("optimize", _optimize(
             objective={"terms": {"max_sped": 1.0}}))),
    Case("duration-shorter-than-one-cycle",
         (P, "simulation.duration", "shorter than one cycle", "1.65 Hz"),
         problem=set_("simulation.duration", 1.0e-9)),
    Case("duration-just-under-one-cycle", (P, "simulation.duration", "shorter than one cycle"),
         problem=set_("simulation.duration", 0.6)),
    # ---- work beyond the stated limits (gaitopt.limits): the amount and the limit named
    Case("too-many-cycles", (P, "simulation.duration", "165,000 cycles", "limit of 100,000"),
         problem=set_("simulation.duration", 100000.0)),
    Case("frequency-makes-too-many-cycles", (P, "simulation.duration", "cycles", "100,000"),
         problem=set_("gait.frequency", 1.0e6)),
    Case("too-many-samples",
         (P, "simulation.duration", "33,792,001 output samples", "limit of 1,000,000"),
         problem=both(set_("simulation.duration", 5000.0),
                      set_("simulation.samples_per_cycle", 4096))),
    Case("too-many-rk4-steps", (P, "simulation.rk4_step", "RK4 steps", "limit of 10,000,000"),
         problem=both(set_("simulation.integrator", "rk4"), set_("simulation.rk4_step", 1e-7))),
    Case("rest-too-many-samples", (P, "simulation.duration", "output samples", "1,000,000"),
         problem=both(set_("gait.drive", {"left": 0.5, "right": 0.5}),
                      set_("simulation.duration", 20000.0))),
    Case("nlp-too-large", (P, "optimize.transcription", "200,000 RK4 steps", "20,000"),
         command="optimize", problem=set_("optimize", _optimize(
             transcription={"intervals": 2000, "substeps": 100}))),
    Case("too-many-starts", (P, "optimize.starts", "at most 20"), command="optimize",
         problem=set_("optimize", _optimize(starts=[{"frequency": 2.0}] * 21))),
    Case("settle-cycles-too-many", (P, "optimize.verification.settle_cycles", "1000"),
         command="optimize", problem=set_("optimize", _optimize(
             verification={"settle_cycles": 100000}))),
    Case("verification-grid-too-fine",
         (P, "optimize", "verification.grid_per_interval", "limit of 1,000,000"),
         command="optimize", problem=set_("optimize", _optimize(
             verification={"grid_per_interval": 100000}))),
    Case("transient-horizon-too-long", (P, "optimize.horizon", "cycles", "100,000"),
         command="optimize", problem=set_("optimize", {
             **_optimize(kind="transient", horizon=1.0e6, final_window=1.0, level=False)})),
    Case("bad-optimize-start", (P, "optimize.starts.0", "gait.frequency", "greater than 0"),
         problem=set_("optimize", _optimize(starts=[{"frequency": -1.0}]))),
    Case("optimize-from-a-resting-gait", (P, "gait.drive", "rests", "no initial guess"),
         command="optimize", problem=both(set_("optimize", _optimize()),
                                          set_("gait.drive", {"left": 0.5, "right": 0.5}))),
    Case("calibrate-a-resting-gait", (P, "gait.drive", "rests", "no orbit to calibrate"),
         command="calibrate", problem=both(
             set_("calibrate", yaml.safe_load((ROOT / "problems" / "calibrate_paper.yaml")
                                             .read_text())["calibrate"]),
             set_("gait.drive", {"left": 0.5, "right": 0.5}))),
    # ---- messages quote values short: a path at an unrelated file must not echo it
    Case("robot-is-an-unrelated-yaml", (R, "head.length", "TOPSECRET-xxx", "..."),
         robot_text=f"name: secrets\nhead:\n  length: '{SECRET}'\n", absent=(SECRET[:45],)),
    Case("robot-unrelated-yaml-quantity", (R, "head.length", "unit", "..."),
         robot_text=f"name: s\nhead:\n  length: {{value: 1, unit: '{SECRET}'}}\n",
         absent=(SECRET[:45],)),
    Case("robot-path-is-long-text", (P, "robot", "not found", "..."),
         problem=set_("robot", SECRET), absent=(SECRET[:45],)),
    Case("long-unknown-key", (P, "unknown key", "..."), problem=set_(SECRET, 1),
         absent=(SECRET[:45],)),
    Case("long-wrong-type", (P, "gait.angle_of_attack", "..."),
         problem=set_("gait.angle_of_attack", SECRET), absent=(SECRET[:45],)),
    Case("sweep-axis-with-a-carriage-return", (P, "sweep case 1/2", "'\\r'", "unknown key"),
         command="sweep", problem=set_("sweep", {"\r": [0.0, 0.1]})),   # found by test_fuzz
]


# --------------------------------------------------------------------------- helpers
def write_files(tmp_path: Path, case: Case | None = None) -> Path:
    """The shipped problem and robot, edited by ``case``, in tmp_path; the problem's path."""
    robots = tmp_path / "robots"
    robots.mkdir()
    robot_file = robots / ROBOT.name
    if case is not None and case.robot_text is not None:
        robot_file.write_text(case.robot_text)
    elif case is not None and case.robot is not None:
        robot = yaml.safe_load(ROBOT.read_text())
        case.robot(robot)
        robot_file.write_text(yaml.safe_dump(robot, sort_keys=False))
    else:
        shutil.copy(ROBOT, robot_file)

    problem_file = tmp_path / PROBLEM_NAME
    text = case.problem_text if case is not None else None
    if isinstance(text, bytes):
        problem_file.write_bytes(text)
    elif text is not None:
        problem_file.write_text(text)
    else:
        problem = yaml.safe_load(PROBLEM.read_text())
        problem["robot"] = ROBOT_REL
        if case is not None and case.problem is not None:
            problem = copy.deepcopy(problem)
            case.problem(problem)
        problem_file.write_text(yaml.safe_dump(problem, sort_keys=False))
    return problem_file


def _must_not_run(*args: Any, **kwargs: Any) -> None:
    raise AssertionError("bad input reached the simulation or the figures")


@pytest.fixture
def no_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail loudly if bad input gets past validation (and keep the figure code out of it)."""
    for target in ("gaitopt.simulate.simulate", "gaitopt.report.figures.simulation_figures",
                   "gaitopt.report.sweep_figures.sweep_figures"):
        monkeypatch.setattr(target, _must_not_run)


# --------------------------------------------------------------------------- tests
def test_valid_problem_loads_and_unwraps_quantities(tmp_path: Path) -> None:
    problem = load_problem(write_files(tmp_path))  # the untouched copy: every case's baseline
    assert problem.name == "paper_fig5"
    robot = problem.robot
    assert robot.head.mass == 2.4 and isinstance(robot.head.mass, float)
    assert robot.head.length == 0.32
    assert robot.water_density == 1000.0
    assert [link.length for link in robot.body] == [0.08, 0.08, 0.08, 0.15]
    assert robot.fins is not None and robot.fins.count == 2 and robot.fins.area == 0.007
    assert robot.servos.stall_torque == 2.4
    assert problem.gait.drive.left == problem.gait.drive.right == 5.0
    assert problem.cpg.amplitude_scales == [0.25, 0.3, 0.35, 0.45, 0.3]
    assert problem.simulation.integrator == "cvodes"
    shipped = load_problem(PROBLEM)          # the shipped files themselves (its robot: the
    assert shipped.spec == problem.spec.model_copy(update={"robot": shipped.spec.robot})
    assert load_robot(ROBOT)[0] == robot     # calibrated one, checked in test_calibrate.py)


@pytest.mark.parametrize("verb", ["run", "check"])
@pytest.mark.parametrize("case", CASES, ids=[case.id for case in CASES])
def test_bad_input_is_one_clear_line(case: Case, verb: str, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str],
                                     no_simulation: None) -> None:
    """Through the verb that reads the file (``run``: ``case.command``) and through ``gaitopt
    check``, which validates every section and must find the same error."""
    write_files(tmp_path, case)
    before = sorted(p.name for p in tmp_path.iterdir())
    out_dir = tmp_path / "out"
    path = str(tmp_path / case.run_path)
    args = ([case.command, path, "--out", str(out_dir), "--quiet"] if verb == "run"
            else ["check", path])

    code = main(args)

    captured = capsys.readouterr()
    err = captured.err
    assert code == 2, err
    assert captured.out == ""
    assert "Traceback" not in err
    assert err.endswith("\n") and err.count("\n") == 1, f"not one line: {err!r}"
    line = err.rstrip("\n")
    assert line.strip() == line and line, f"empty or padded: {err!r}"
    assert line.startswith("gaitopt: error: "), line
    for part in case.expect:
        assert part in line, f"{part!r} not in {line!r}"
    for part in case.absent:
        assert part not in line, f"{part!r} echoed in {line!r}"
    assert not out_dir.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no staged folder left behind


def test_cases_are_bad_only_because_of_their_edit(tmp_path: Path) -> None:
    """Sanity: each edit's parent path exists in the shipped files (a typo raises here)."""
    problem = yaml.safe_load(PROBLEM.read_text())
    robot = yaml.safe_load(ROBOT.read_text())
    for case in CASES:
        if case.problem is not None:
            case.problem(copy.deepcopy(problem))
        if case.robot is not None:
            case.robot(copy.deepcopy(robot))


@pytest.mark.parametrize("which", ["problem", "robot"])
def test_unreadable_file_is_one_line(which: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                     capsys: pytest.CaptureFixture[str],
                                     no_simulation: None) -> None:
    """A file without read permission: one line naming it, exit 2 (was a PermissionError
    traceback). Mode 000 does not stop root, so opening it is also made to fail as it would."""
    problem_file = write_files(tmp_path)
    target = problem_file if which == "problem" else tmp_path / "robots" / ROBOT.name
    target.chmod(0)
    real_open = Path.open

    def refuse(self: Path, *args: Any, **kwargs: Any) -> Any:
        if self.resolve() == target.resolve():
            raise PermissionError(13, "Permission denied", str(self))
        return real_open(self, *args, **kwargs)

    monkeypatch.setattr(Path, "open", refuse)
    for args in (["simulate", str(problem_file), "--quiet", "--out", str(tmp_path / "out")],
                 ["check", str(problem_file)]):
        assert main(args) == 2
        line = error_line(capsys)
        assert target.name in line and "cannot read: Permission denied" in line, line
    assert not (tmp_path / "out").exists()


def test_sweep_validation_is_linear(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                    capsys: pytest.CaptureFixture[str],
                                    no_simulation: None) -> None:
    """A 2,000-case sweep whose last case is invalid is refused, naming that case, before
    any case runs, and its validation does a fixed amount of work per case: the robot file
    is read once (it was read once per case) and each axis compares its values once (it
    compared all of them once per case: quadratic, 300 s for 10,000 cases). This counts
    operations; the rate (cases per second) is measured by benchmarks/bench_validate.py."""
    import gaitopt.spec.load
    import gaitopt.spec.sweep

    n = 2000
    problem_file = write_files(tmp_path, Case("sweep", (), problem=set_(
        "sweep", {"gait.angle_of_attack": [0.0001 * i for i in range(n - 1)] + ["steep"]})))
    counts = {"read_input": 0, "_key": 0}

    def counting(module: Any, name: str) -> None:
        real = getattr(module, name)

        def wrapper(*args: Any, **kwargs: Any) -> Any:
            counts[name] += 1
            return real(*args, **kwargs)

        monkeypatch.setattr(module, name, wrapper)

    counting(gaitopt.spec.load, "read_input")
    counting(gaitopt.spec.sweep, "_key")
    assert main(["sweep", str(problem_file), "--quiet", "--out", str(tmp_path / "out")]) == 2
    line = error_line(capsys)
    assert f"sweep case {n}/{n}" in line and "gait.angle_of_attack" in line, line
    assert counts["read_input"] == 1                 # the robot file, once for every case
    assert counts["_key"] <= 2 * n                   # Axis.merged: once per value
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("path", sorted((ROOT / "problems").glob("*.yaml")),
                         ids=lambda p: p.name)
def test_check_accepts_the_shipped_problems(path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """`gaitopt check` validates every shipped problem (each by its sections) and prints one
    line of the work it asks for; nothing on stderr."""
    assert main(["check", str(path)]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    lines = captured.out.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{path}: valid: "), lines
    assert "output samples" in lines[0]
