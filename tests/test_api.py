"""The public Python API (gaitopt.load, Problem.replace, the verbs, Result.save/load), the
one JSON serialiser, the verbs' refusal of sections they would ignore, and the warm start
from an earlier optimize result (``optimize.initial_guess``)."""

from __future__ import annotations

import json
import math
import os
import pydoc
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

import gaitopt
from gaitopt.cli import main
from gaitopt.output import MANIFEST
from gaitopt.serialize import dumps

from .conftest import PROBLEMS, ROOT, error_line, short_problem

# trajectory.csv and sweep.csv hold 9 significant digits (fmt %.9g): a value read back
# differs from the one in memory by at most half a unit in the 9th digit
CSV_RTOL = 5e-9


# --------------------------------------------------------------------------- serialiser
def test_one_serialiser_writes_nan_as_null_and_numpy_as_numbers():
    text = dumps({"a": float("nan"), "b": np.float64(1.5), "c": np.arange(2), "d": (np.inf,),
                  "e": {"f": np.float32("nan")}, "g": np.int64(3)})
    assert json.loads(text) == {"a": None, "b": 1.5, "c": [0, 1], "d": [None],
                                "e": {"f": None}, "g": 3}
    assert "NaN" not in text and "Infinity" not in text


# --------------------------------------------------------------------------- package
def test_help_lists_the_api_and_the_verbs_are_callable():
    text = pydoc.render_doc(gaitopt, renderer=pydoc.plaintext)
    for name in ("load", "replace", "simulate", "optimize", "sweep", "calibrate",
                 "Result.load"):
        assert name in text
    assert set(gaitopt.__all__) >= {"load", "simulate", "optimize", "sweep", "calibrate",
                                    "Result", "ProblemError"}
    for verb in ("simulate", "optimize", "sweep", "calibrate"):
        assert callable(getattr(gaitopt, verb))
    from gaitopt.simulate import SimulationResult            # the modules stay modules
    assert gaitopt.simulate.SimulationResult is SimulationResult


# --------------------------------------------------------------------------- replace
def test_replace_revalidates_and_leaves_the_original_alone():
    problem = gaitopt.load(PROBLEMS / "paper_fig5.yaml")
    faster = problem.replace(**{"gait.frequency": 2.0, "cpg.amplitude_scales.4": 0.2})
    assert faster.spec.frequency == 2.0 and faster.cpg.amplitude_scales[4] == 0.2
    assert problem.spec.gait.frequency is None and problem.cpg.amplitude_scales[4] == 0.3
    where = str(PROBLEMS / "paper_fig5.yaml")
    for change, field, problem_text in (
            ({"gait.frequency": -1.0}, "gait.frequency", "greater than 0"),
            ({"gait.frequncy": 2.0}, "gait.frequncy", "unknown key"),
            ({"cpg.amplitude_scales.9": 1.0}, "cpg.amplitude_scales.9", "no item 9"),
            ({"robot_overrides.head.mass": "heavy"}, "robot_overrides.head.mass", "kg")):
        with pytest.raises(gaitopt.ProblemError) as err:
            problem.replace(**change)
        message = str(err.value)
        assert message.startswith(f"{where}: {field}: ") and problem_text in message
        assert "\n" not in message


def test_replace_holds_values_to_the_file_readers_rules():
    """A value given through replace is held to what a file may give (reader's rules: no
    number above 1e9 in magnitude, none that is not finite), and NumPy numbers are numbers:
    before, replace bypassed the reader, so a head of 1e300 kg (refused in a file) reached
    CVODES and failed there, while np.int64(2), from np.arange, was refused as no number."""
    problem = gaitopt.load(PROBLEMS / "paper_fig5.yaml")
    sweep = gaitopt.load(PROBLEMS / "paper_fig8_fish_vs_dolphin.yaml")
    calibration = gaitopt.load(PROBLEMS / "calibrate_paper.yaml")
    for loaded in (problem, sweep, calibration):
        for change, field in (({"robot_overrides.head.mass": 1e300}, "robot_overrides.head.mass"),
                              ({"gait.phase_lags": (1.0, 1.0, math.nan)}, "gait.phase_lags.2")):
            with pytest.raises(gaitopt.ProblemError) as err:
                loaded.replace(**change)
            assert str(err.value).startswith(f"{loaded.path}: {field}: ")
            assert "at most 1e9" in str(err.value) and "\n" not in str(err.value)
    faster = problem.replace(**{"gait.frequency": np.int64(2), "cpg.amplitude_scales.4":
                                np.float32(0.25), "gait.phase_lags": np.array([1.0, 1.2, 1.4])})
    assert faster.spec.frequency == 2.0 and faster.cpg.amplitude_scales[4] == 0.25
    assert faster.gait.phase_lags == [1.0, 1.2, 1.4]
    assert type(faster.raw["gait"]["frequency"]) is int            # stored as the file would
    grid = sweep.replace(sweep={"gait.drive.both": np.arange(2, 5)})
    assert [c.problem.gait.drive.left for c in grid.cases] == [2.0, 3.0, 4.0]


def test_a_path_into_the_robots_list_of_links_sets_that_link_only():
    """``robot_overrides.body.3.normal_area`` (the fluke's area, a path the shipped
    calibration fits) sets that one field of that one link, in replace and as a sweep axis.
    Before, the mapping the path created replaced the robot's list of links, and every such
    path failed with "robot_overrides.body: Input should be a valid list"."""
    problem = gaitopt.load(PROBLEMS / "paper_fig5.yaml")
    robot = problem.robot
    changed = problem.replace(**{"robot_overrides.body.3.normal_area": 0.02,
                                 "robot_overrides.body.0.mass": 0.7})
    assert changed.robot.body[3].normal_area == 0.02 and changed.robot.body[0].mass == 0.7
    assert changed.robot.body[1:3] == robot.body[1:3] and changed.robot.head == robot.head
    assert changed.robot.body[3].model_copy(update={"normal_area": robot.body[3].normal_area}) \
        == robot.body[3]
    with pytest.raises(gaitopt.ProblemError) as err:
        problem.replace(**{"robot_overrides.body.4.mass": 0.7})
    assert str(err.value) == (f"{problem.path}: robot_overrides.body.4: no item 4 in a list "
                              "of 4 values")
    sweep = gaitopt.load(PROBLEMS / "paper_fig8_fish_vs_dolphin.yaml").replace(
        sweep={"robot_overrides.body.3.normal_area": [0.015, 0.02]})
    assert [c.problem.robot.body[3].normal_area for c in sweep.cases] == [0.015, 0.02]


def test_sweep_and_calibration_replace_as_a_problem_does():
    """Sweep.replace changes the base problem of every case (the grid as a whole section),
    Calibration.replace any path: each validated again, the original unchanged, a bad value
    one line naming the field."""
    sweep = gaitopt.load(PROBLEMS / "paper_fig8_fish_vs_dolphin.yaml")
    shorter = sweep.replace(**{"simulation.duration": 30.0})
    assert {c.problem.simulation.duration for c in shorter.cases} == {30.0}
    assert {c.problem.simulation.duration for c in sweep.cases} == {120.0}
    assert len(shorter.cases) == len(sweep.cases) == 20
    grid = sweep.replace(sweep={"gait.drive.both": [2.0, 4.0]})
    assert [c.problem.gait.drive.left for c in grid.cases] == [2.0, 4.0]
    where = str(PROBLEMS / "paper_fig8_fish_vs_dolphin.yaml")
    with pytest.raises(gaitopt.ProblemError) as err:
        sweep.replace(**{"gait.drive.left.x": 1.0})
    assert str(err.value).startswith(f"{where}: gait.drive.left.x: ")
    with pytest.raises(gaitopt.ProblemError) as err:
        sweep.replace(**{"simulation.duration": -1.0})
    assert "simulation.duration" in str(err.value) and "\n" not in str(err.value)

    calibration = gaitopt.load(PROBLEMS / "calibrate_paper.yaml")
    looser = calibration.replace(**{"calibrate.targets.speed.tolerance": 0.05,
                                    "gait.angle_of_attack": 0.1})
    assert looser.spec.targets["speed"].tolerance == 0.05
    assert looser.problem.spec.gait.angle_of_attack == 0.1
    assert calibration.spec.targets["speed"].tolerance == 0.02
    where = str(PROBLEMS / "calibrate_paper.yaml")
    with pytest.raises(gaitopt.ProblemError) as err:
        calibration.replace(**{"calibrate.targets.speed.value": "fast"})
    message = str(err.value)
    assert message.startswith(f"{where}: calibrate.targets.speed.value: ")
    assert "\n" not in message


def test_load_returns_what_the_sections_make():
    from gaitopt.calibrate import Calibration
    from gaitopt.problem import Problem
    from gaitopt.sweep import Sweep

    assert isinstance(gaitopt.load(PROBLEMS / "max_speed.yaml"), Problem)
    assert isinstance(gaitopt.load(PROBLEMS / "paper_fig6_angle_of_attack.yaml"), Sweep)
    assert isinstance(gaitopt.load(PROBLEMS / "calibrate_paper.yaml"), Calibration)


# --------------------------------------------------------------------------- results
def test_simulation_result_saves_as_the_cli_does_and_loads_back(tmp_path):
    problem = gaitopt.load(short_problem(tmp_path, "short.yaml", name="short"))
    run = gaitopt.simulate(problem)
    assert run.units["t"] == "s" and run.units["F_X"] == "N" and run.units["M_Theta"] == "N*m"
    assert run.arrays["t"].shape == run.arrays["X"].shape == (run.arrays["t"].size,)
    run.save(tmp_path / "api")
    assert main(["simulate", problem.path, "--out", str(tmp_path / "cli"), "--quiet"]) == 0
    api_files = sorted(p.name for p in (tmp_path / "api").iterdir())
    assert api_files == sorted(p.name for p in (tmp_path / "cli").iterdir())
    for name in ("summary.json", "trajectory.csv"):         # same content (deterministic)
        assert (tmp_path / "api" / name).read_text() == (tmp_path / "cli" / name).read_text()

    again = gaitopt.Result.load(tmp_path / "api")
    assert type(again) is gaitopt.SimulationRun and again.details is None
    assert again.summary == run.summary and again.units == run.units
    for key, value in run.arrays.items():
        np.testing.assert_allclose(again.arrays[key], value, rtol=CSV_RTOL, atol=1e-300)
    with pytest.raises(ValueError, match="saved already"):
        again.save(tmp_path / "elsewhere")


def test_save_refuses_what_the_cli_refuses(tmp_path):
    run = gaitopt.simulate(gaitopt.load(short_problem(tmp_path, "short.yaml", name="short")))
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    with pytest.raises(gaitopt.OutputError, match="not a gaitopt result folder"):
        run.save(mine)
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]


def test_sweep_result_loads_back(tmp_path):
    path = short_problem(tmp_path, "grid.yaml", name="grid",
                         sweep={"gait.angle_of_attack": [0.0, 0.2]})
    grid = gaitopt.load(path)
    table = gaitopt.sweep(grid, jobs=1)
    assert table.units["forward_speed"] == "m/s"
    np.testing.assert_array_equal(table.arrays["gait.angle_of_attack"], [0.0, 0.2])
    table.save(tmp_path / "out")
    again = gaitopt.Result.load(tmp_path / "out")
    assert type(again) is gaitopt.SweepRun and again.n_failed == 0
    assert again.summary == table.summary
    np.testing.assert_allclose(again.arrays["forward_speed"], table.arrays["forward_speed"],
                               rtol=CSV_RTOL)
    assert list(again.arrays["status"]) == ["ok", "ok"]


def test_sweep_takes_jobs_as_the_command_line_does(tmp_path):
    """jobs: None (the CPUs) or a whole number >= 1, as ``--jobs``; checked before any case
    runs. Before, 0 was taken as the default, 2.5 ran, and "2" raised a TypeError from a
    comparison inside."""
    grid = gaitopt.load(short_problem(tmp_path, "grid.yaml", name="grid",
                                      sweep={"gait.angle_of_attack": [0.0]}))
    for bad, kind in ((0, ValueError), (-1, ValueError), (2.5, TypeError), ("2", TypeError),
                      (True, TypeError)):
        with pytest.raises(kind, match="jobs must be"):
            gaitopt.sweep(grid, jobs=bad)
    assert gaitopt.sweep(grid, jobs=np.int64(1)).n_failed == 0


def test_result_load_refuses_other_folders(tmp_path):
    with pytest.raises(gaitopt.ProblemError, match="no such folder"):
        gaitopt.Result.load(tmp_path / "missing")
    (tmp_path / "plain").mkdir()
    with pytest.raises(gaitopt.ProblemError, match="not a gaitopt result folder"):
        gaitopt.Result.load(tmp_path / "plain")


def test_a_pareto_front_loads_back():
    """A Pareto front's folder (pareto.json, pareto.csv: no summary.json) loads as a
    ParetoRun, its points as arrays; before, Result.load said "summary.json: missing from
    the result folder", as of a damaged optimize result."""
    folder = ROOT / "results" / "pareto_speed_energy"
    front = gaitopt.Result.load(folder)
    assert type(front) is gaitopt.ParetoRun and front.details is None
    table = (folder / "pareto.csv").read_text().splitlines()
    assert front.arrays["point"].size == len(table) - 1 >= 2
    assert front.units["forward_speed"] == "m/s" and front.units["energy_per_distance"] == "J/m"
    assert front.summary == json.loads((folder / "pareto.json").read_text())
    assert set(front.arrays["status"]) <= {"verified", "solved, not verified", "solver failed",
                                           "failed"}


def test_result_load_refuses_a_file_cut_short(tmp_path):
    """A result folder whose table was cut short (an interrupted copy) is refused, not read
    as a shorter result: before, half of trajectory.csv loaded as half the run with no
    word. The manifest's recorded sizes catch a cut at any byte, also at a line's end; a
    folder written before sizes were recorded still refuses a row cut mid-line."""
    run = gaitopt.simulate(gaitopt.load(short_problem(tmp_path, "short.yaml", name="short")))
    run.save(tmp_path / "whole")
    assert gaitopt.Result.load(tmp_path / "whole").arrays["t"].size == run.arrays["t"].size
    table = (tmp_path / "whole" / "trajectory.csv").read_text()
    lines = table.splitlines(keepends=True)
    half = "".join(lines[: len(lines) // 2])
    row = lines[len(lines) // 2]
    for name, text in (("at a line's end", half),
                       ("mid-line", half + row[: row.index(",") + 1])):   # a row of 2 cells
        cut = tmp_path / name
        shutil.copytree(tmp_path / "whole", cut)
        (cut / "trajectory.csv").write_text(text)
        with pytest.raises(gaitopt.ProblemError, match="trajectory.csv: .* but gaitopt wrote"):
            gaitopt.Result.load(cut)
    manifest = json.loads((tmp_path / "mid-line" / MANIFEST).read_text())
    del manifest["sizes"]                                 # as gaitopt wrote before sizes
    (tmp_path / "mid-line" / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(gaitopt.ProblemError, match=r"trajectory.csv: line \d+ has \d+ cells"):
        gaitopt.Result.load(tmp_path / "mid-line")

def test_api_tour_example_runs(tmp_path):
    """examples/api_tour.py, as a user runs it (its own process, a folder of its own)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, str(ROOT / "examples" / "api_tour.py"),
                           str(tmp_path / "tour")], capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "refused: " in done.stdout and "gait.frequency" in done.stdout
    assert "reloaded SimulationRun" in done.stdout
    assert (tmp_path / "tour" / "sweep_alpha" / "sweep.csv").is_file()


# --------------------------------------------------------------------------- ignored sections
def test_verbs_refuse_a_section_they_would_ignore(tmp_path, capsys):
    """simulate on a problem with optimize:, the API's (simulating) sweep on a grid with
    optimize:: one line naming the section, exit 2, nothing written."""
    raw = yaml.safe_load((PROBLEMS / "max_speed.yaml").read_text())
    raw["robot"] = str(PROBLEMS / raw["robot"])
    opt = tmp_path / "opt.yaml"
    opt.write_text(yaml.safe_dump(raw))
    assert main(["simulate", str(opt), "--out", str(tmp_path / "o1"), "--quiet"]) == 2
    line = error_line(capsys)
    assert line.startswith(f"gaitopt: error: {opt}: optimize: ") and "gaitopt optimize" in line
    with pytest.raises(gaitopt.ProblemError, match=": optimize: "):
        gaitopt.simulate(gaitopt.load(opt))

    raw["sweep"] = {"gait.angle_of_attack": [0.0, 0.1]}
    swp = tmp_path / "swp.yaml"
    swp.write_text(yaml.safe_dump(raw))
    # `gaitopt sweep` optimises each case of such a grid (gaitopt.study_jobs); the API's
    # sweep() only simulates, so it refuses the section and names the job that uses it
    with pytest.raises(gaitopt.ProblemError, match=": optimize: .*gaitopt sweep"):
        gaitopt.sweep(gaitopt.load(swp))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["opt.yaml", "swp.yaml"]
    # optimize() is one optimisation: sampled starts are run by `gaitopt optimize`
    sampled = gaitopt.load(opt).replace(**{"optimize.starts": {
        "sample": "sobol", "count": 2, "over": ["gait.frequency"]}})
    with pytest.raises(gaitopt.ProblemError, match=": optimize.starts: .*`gaitopt optimize`"):
        gaitopt.optimize(sampled)


# --------------------------------------------------------------------------- warm start
def warm_problem(folder: Path, guess: str | None, **optimize) -> Path:
    """problems/max_speed.yaml with optimize.initial_guess (and more optimize keys) set."""
    raw = yaml.safe_load((PROBLEMS / "max_speed.yaml").read_text())
    raw["robot"] = str(PROBLEMS / raw["robot"])
    raw["optimize"].update(optimize)
    if guess is not None:
        raw["optimize"]["initial_guess"] = guess
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "warm.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_warm_start_starts_at_the_earlier_optimum(tmp_path):
    """The NLP's start from results/max_speed (the committed optimum of the same problem)
    has that optimum's NLP speed. Its node states come from the verified orbit, a
    simulation that matches the NLP's nodes to ``verification.node_state`` = 1e-3 of each
    state's span; the speed, (X_K - X_0) nu, inherits that relative error: 1e-2 bounds it."""
    from gaitopt.optimize.driver import build_nlp
    from gaitopt.optimize.warm_start import read_warm_start, warm_guess

    # a folder written before solution.npz existed: the committed result without that file
    earlier = tmp_path / "max_speed"
    shutil.copytree(ROOT / "results" / "max_speed", earlier,
                    ignore=shutil.ignore_patterns("solution.npz"))
    problem = gaitopt.load(warm_problem(tmp_path, os.path.relpath(earlier, tmp_path)))
    warm = read_warm_start(problem)
    summary = json.loads((earlier / "summary.json").read_text())
    assert warm.body_nodes.shape == (6, problem.spec.optimize.transcription.intervals + 1)
    nlp, _ = build_nlp(problem)
    guess = warm_guess(nlp, warm, problem.path, states_of=lambda p: pytest.fail("closed form"))
    # an older folder still loads, as a primal start, and says so
    assert warm.solution is None and guess.multipliers is None
    assert "no solution.npz" in guess.note
    theta, _ = nlp.unpack(guess.w)
    np.testing.assert_allclose(theta, nlp.tl.pack(summary["parameters"]), rtol=0, atol=0)
    speed = nlp.metrics(guess.w)["speed"]
    assert math.isclose(speed, summary["nlp_metrics"]["speed"], rel_tol=1e-2)


def test_a_saved_optimum_keeps_its_multipliers_for_a_warm_start(tmp_path):
    """An optimize result folder holds the NLP's solution and IPOPT's multipliers
    (solution.npz): read back they are the arrays solved, bit for bit (npz stores float64);
    an NLP of the same shape starts from them and needs fewer iterations than from the
    point alone (measured on this problem: 7 against 33); one of another shape (a
    ``min_speed`` constraint added) falls back to the primal start and says so in the
    summary; a damaged file is no multipliers, not an error.

    (The multipliers are those of the refined solution, solved with its limits backed off
    by ~0.5 %: the re-solve of the unrefined NLP moves that far, hence 7 iterations, not 1.)"""
    from gaitopt.optimize.driver import build_nlp
    from gaitopt.optimize.warm_start import (SOLUTION_FILE, load_solution, read_warm_start,
                                             warm_guess)

    run = gaitopt.optimize(gaitopt.load(warm_problem(tmp_path / "p", None)))
    run.save(tmp_path / "first")
    sol = run.details.solution
    guess_path = os.path.relpath(tmp_path / "first", tmp_path / "w")
    problem = gaitopt.load(warm_problem(tmp_path / "w", guess_path))
    warm = read_warm_start(problem)
    assert warm.solution is not None and warm.missing == ""
    for saved, solved in ((warm.solution.w, sol.w),
                          (warm.solution.multipliers.lam_g, sol.multipliers.lam_g),
                          (warm.solution.multipliers.lam_x, sol.multipliers.lam_x)):
        np.testing.assert_array_equal(saved, solved)
    nlp, _ = build_nlp(problem)
    guess = warm_guess(nlp, warm, problem.path, states_of=lambda p: pytest.fail("closed form"))
    assert guess.multipliers is warm.solution.multipliers
    assert "multipliers" in guess.note and "alone" not in guess.note
    primal = warm_guess(nlp, replace(warm, solution=None), problem.path,
                        states_of=lambda p: pytest.fail("closed form"))
    with_duals = nlp.solve(guess.w, multipliers=guess.multipliers)
    alone = nlp.solve(primal.w)
    assert with_duals.success and alone.success
    assert with_duals.iterations < alone.iterations
    # from its multipliers the re-solve returns to the first solve's optimum (IPOPT's tol
    # 1e-8, scaled: measured 2.6e-8 apart; 1e-6 relative bounds it). (From the orbit's
    # point alone it stopped at a nearby optimum 1e-5 slower: not compared.)
    assert with_duals.objective == pytest.approx(run.summary["starts"][0]["objective"],
                                                 rel=1e-6)

    other = gaitopt.load(warm_problem(tmp_path / "m", os.path.relpath(
        tmp_path / "first", tmp_path / "m"), min_speed=0.3))
    other_nlp, _ = build_nlp(other)
    fallback = warm_guess(other_nlp, read_warm_start(other), other.path,
                          states_of=lambda p: pytest.fail("closed form"))
    assert fallback.multipliers is None
    assert "multipliers not used" in fallback.note and "min_speed" in fallback.note
    resolved = gaitopt.optimize(other)
    first_start = resolved.summary["starts"][0]
    assert first_start["start"] == {"initial_guess": os.path.relpath(tmp_path / "first",
                                                                     tmp_path / "m")}
    assert "multipliers not used" in first_start["warm_start"]
    assert resolved.verified

    damaged = tmp_path / "first" / SOLUTION_FILE
    damaged.write_bytes(damaged.read_bytes()[:100])
    with pytest.raises(ValueError, match="not a readable solution file"):
        load_solution(damaged)
    warm = read_warm_start(problem)
    assert warm.solution is None and "unreadable" in warm.missing


def test_a_warm_start_that_fails_from_its_multipliers_is_solved_from_its_point(tmp_path):
    """When IPOPT fails from the multipliers of ``solution.npz`` the first start is solved
    again from the saved point alone, the summary says so (with IPOPT's status), both
    attempts' iterations are counted, and the answer is the cold solve's from that point.

    The failing case: the committed optimum's solution.npz with lam_g replaced by NaN, the
    right shape (so the multipliers are used) and a file a torn or buggy writer could leave.
    The Hessian of the Lagrangian is then NaN at the first iterate and IPOPT stops at once
    (Invalid_Number_Detected, 0 iterations; measured here). Scaled (1e6, 1e12, 1e20),
    negated and random multipliers of that shape did not make it fail: it recovered in
    11-35 iterations.

    The retry is ``nlp.solve(w)`` from the same clipped point in the same process, so the
    first start's objective equals the cold solve's to round-off (IPOPT is deterministic:
    1e-12 relative allows for nothing but the last bits). The run then goes on as any
    (refinement, start-up, verification) and ends verified at the committed optimum
    (results/max_speed, solved cold from the problem's own gait): both are solves of one NLP
    to IPOPT's tol of 1e-8 (scaled), measured 3.2e-12 apart; 1e-6 relative, as in the test
    above, bounds what that tol allows."""
    from gaitopt.optimize.driver import build_nlp
    from gaitopt.optimize.warm_start import SOLUTION_FILE, read_warm_start, warm_guess

    earlier = tmp_path / "max_speed"
    shutil.copytree(ROOT / "results" / "max_speed", earlier)
    with np.load(earlier / SOLUTION_FILE, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["lam_g"] = np.full_like(arrays["lam_g"], np.nan)
    with (earlier / SOLUTION_FILE).open("wb") as fh:
        np.savez(fh, **arrays)
    problem = gaitopt.load(warm_problem(tmp_path / "w", os.path.relpath(earlier,
                                                                         tmp_path / "w")))
    warm = read_warm_start(problem)
    nlp, _ = build_nlp(problem)
    guess = warm_guess(nlp, warm, problem.path, states_of=lambda p: pytest.fail("closed form"))
    assert guess.multipliers is not None             # the shape fits: they are used
    failed = nlp.solve(guess.w, multipliers=guess.multipliers)
    cold = nlp.solve(guess.w)
    assert not failed.success and cold.success

    run = gaitopt.optimize(problem)
    run.save(tmp_path / "out")
    first = json.loads((tmp_path / "out" / "summary.json").read_text())["starts"][0]
    assert first["warm_start"].startswith("the earlier solution and its multipliers; ")
    assert f"IPOPT failed ({failed.status}" in first["warm_start"]
    assert "solved again from the point alone" in first["warm_start"]
    assert first["iterations"] == failed.iterations + cold.iterations
    assert first["objective"] == pytest.approx(cold.objective, rel=1e-12)
    assert run.verified
    intact = json.loads((ROOT / "results" / "max_speed" / "summary.json").read_text())
    assert run.summary["objective"]["value"] == pytest.approx(intact["objective"]["value"],
                                                              rel=1e-6)


@pytest.mark.parametrize("case", ["missing", "simulate result", "other intervals",
                                  "other kind", "other robot", "not a result", "a front",
                                  "text parameter", "null parameter", "nan node"])
def test_warm_start_refuses_a_folder_that_does_not_fit(case, tmp_path, capsys):
    earlier = ROOT / "results" / "max_speed"
    guess, optimize = os.path.relpath(earlier, tmp_path), {}
    expect = {"missing": "is not a folder", "simulate result": "not one of `gaitopt optimize`",
              "other intervals": "shooting intervals", "other kind": "periodic optimum",
              "other robot": "joints", "not a result": "not a gaitopt result folder",
              "a front": "is a Pareto front", "text parameter": "are not numbers",
              "null parameter": "not a finite number (frequency)",
              "nan node": "orbit is not finite"}[case]
    if case == "missing":
        guess = "no_such_result"
    elif case == "simulate result":
        guess = os.path.relpath(ROOT / "results" / "paper_fig5", tmp_path)
    elif case == "other intervals":
        optimize = {"transcription": {"intervals": 20, "substeps": 1}}
    elif case == "other kind":
        optimize = {"kind": "transient", "horizon": 2.0, "final_window": 1.0}
    elif case == "not a result":
        (tmp_path / "plain").mkdir()
        guess = "plain"
    elif case == "a front":
        guess = os.path.relpath(ROOT / "results" / "pareto_speed_energy", tmp_path)
    elif case in ("text parameter", "null parameter", "nan node"):
        # edited: a traceback (float('x')) or a start of NaN (null) before. The copy's
        # manifest has no sizes, as the shipped results' (the size check is another test's)
        copy = tmp_path / "copy"
        shutil.copytree(earlier, copy)
        manifest = json.loads((copy / MANIFEST).read_text())
        manifest.pop("sizes", None)
        (copy / MANIFEST).write_text(json.dumps(manifest))
        if case == "nan node":
            path_csv = copy / "trajectory.csv"
            lines = path_csv.read_text().splitlines(keepends=True)
            cells = lines[1].split(",")
            cells[1] = "nan"                                    # X at the first node
            lines[1] = ",".join(cells)
            path_csv.write_text("".join(lines))
        else:
            summary = json.loads((copy / "summary.json").read_text())
            summary["parameters"]["frequency"] = ["x"] if case == "text parameter" else [None]
            (copy / "summary.json").write_text(json.dumps(summary))
        guess = "copy"
    elif case == "other robot":
        copy = tmp_path / "copy"
        shutil.copytree(earlier, copy)
        csv_path = copy / "trajectory.csv"
        csv_path.write_text(csv_path.read_text().replace("phi_J4", "phi_J9", 1))
        guess = "copy"
    path = warm_problem(tmp_path, guess, **optimize)
    for argv in (["check", str(path)], ["optimize", str(path), "--quiet", "--out",
                                        str(tmp_path / "out")]):
        assert main(argv) == 2
        line = error_line(capsys)
        assert line.startswith(f"gaitopt: error: {path}: optimize.initial_guess: ")
        assert expect in line
    assert not (tmp_path / "out").exists()
