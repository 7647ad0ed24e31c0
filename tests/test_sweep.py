"""`gaitopt sweep`: the grid, its validation, parallel cases, failures, the table, the plots."""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest
import yaml

from gaitopt import sweep as sweep_mod
from gaitopt.cli import main
from gaitopt.problem import ProblemError
from gaitopt.simulate import SimulationError, simulate
from gaitopt.dotted import set_path
from gaitopt.spec.sweep import parse_axes, sweep_from_dict
from gaitopt.spec.sweep import read_sweep as load_sweep
from gaitopt.sweep import METRICS, case_metrics, run_case, run_sweep

from .conftest import PROBLEMS, error_line

SWEEP_PROBLEMS = sorted(p for p in PROBLEMS.glob("*.yaml")
                        if "sweep" in (yaml.safe_load(p.read_text()) or {}))
SHORT = {"duration": 2.0, "average_cycles": 2}       # > 3 cycles at 1.65 Hz: 2 to average


def write_sweep(tmp_path: Path, grid, simulation: dict | None = None,
                name: str = "tiny") -> Path:
    """The shipped Fig. 5 problem, shortened, with a sweep section, written into tmp_path."""
    raw = yaml.safe_load((PROBLEMS / "paper_fig5.yaml").read_text())
    raw["name"] = name
    raw["robot"] = str(PROBLEMS / raw["robot"])
    raw["simulation"].update(SHORT, **(simulation or {}))
    raw["sweep"] = grid
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


# --------------------------------------------------------------------------- the grid
def test_grid_is_the_full_product_with_aliases_and_zip_groups():
    axes = parse_axes({"gait.drive.both": [1, 2, 3], "mode": ["dolphin", "fish"],
                       "fins": {"gait.fin_phase": [0.5, 1], "gait.angle_of_attack": [0, 0.1]}},
                      "x.yaml")
    assert [a.name for a in axes] == ["gait.drive.both", "mode", "fins"]
    assert axes[0].paths == ("gait.drive.left", "gait.drive.right")
    assert axes[0].values == ((1, 1), (2, 2), (3, 3))
    assert axes[0].merged and axes[0].numeric and axes[0].display(1) == 2
    assert axes[2].values == ((0.5, 0), (1, 0.1))
    assert not axes[2].merged and axes[2].display(1) == "fin_phase=1, angle_of_attack=0.1"
    assert math.prod(len(a.values) for a in axes) == 12


def test_set_path_creates_mappings_and_indexes_lists():
    raw = {"gait": {"drive": {"left": 5}}, "cpg": {"amplitude_scales": [1, 2, 3]}}
    set_path(raw, "gait.drive.left", 3, "x")
    set_path(raw, "robot_overrides.hydrodynamics.current", 0.1, "x")
    set_path(raw, "cpg.amplitude_scales.2", 9, "x")
    assert raw == {"gait": {"drive": {"left": 3}}, "cpg": {"amplitude_scales": [1, 2, 9]},
                   "robot_overrides": {"hydrodynamics": {"current": 0.1}}}
    with pytest.raises(ProblemError, match="cpg.amplitude_scales.3: no item 3"):
        set_path(raw, "cpg.amplitude_scales.3", 1, "x")
    with pytest.raises(ProblemError, match="gait.drive.left.x: gait.drive.left is 3"):
        set_path(raw, "gait.drive.left.x", 1, "x")


def test_cases_are_validated_problems_with_the_values_set(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path, {"gait.angle_of_attack": [0.0, 0.2],
                                              "gait.drive.both": [2, 4]}))
    assert len(sweep.cases) == 4
    last = sweep.cases[-1].problem
    assert last.gait.angle_of_attack == 0.2
    assert (last.gait.drive.left, last.gait.drive.right) == (4, 4)
    assert sweep.cases[1].label == "gait.angle_of_attack=0.0, gait.drive.both=4"
    assert "sweep" not in sweep.cases[0].raw


def test_drive_difference_sets_the_left_drive_from_the_right():
    """gait.drive.difference = d_l - d_r: d_l = d_r + value, d_r as the case sets it (here
    swept too, on a later axis: the derived value is applied after every plain one)."""
    raw = yaml.safe_load((PROBLEMS / "paper_fig5.yaml").read_text())
    raw["sweep"] = {"gait.drive.difference": [0, -1, -2.5], "gait.drive.right": [5, 4]}
    sweep = sweep_from_dict(raw, "x.yaml", PROBLEMS)
    drives = [(c.problem.gait.drive.left, c.problem.gait.drive.right) for c in sweep.cases]
    assert drives == [(5, 5), (4, 4), (4, 5), (3, 4), (2.5, 5), (1.5, 4)]
    assert sweep.cases[2].label == "gait.drive.difference=-1, gait.drive.right=5"


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("grid, expect", [
    ({"gait.angle_of_atack": [0.0, 0.1]}, "gait.angle_of_atack: unknown key"),
    ({"robot_overrides.head.mas": [1.0]}, "robot_overrides.head.mas: unknown key"),
    ({"gait.drive.both": [1, 6]}, "gait.drive.left: 6.0 is above cpg.drive_high"),
    ({"mode": ["fish", "bird"]}, "mode: Input should be 'dolphin' or 'fish'"),
    ({"cpg.amplitude_scales.5": [1.0]}, "cpg.amplitude_scales.5: no item 5"),
    ({"gait.angle_of_attack": 0.1}, "sweep.gait.angle_of_attack: expected a list"),
    ({"z": {"gait.drive.left": [1, 2], "gait.drive.right": [1]}}, "equal lengths"),
    ({"gait.drive.both": [1], "gait.drive.left": [2]}, "also swept by sweep.gait.drive.both"),
    ({"sweep.x": [1]}, "cannot set its own sweep section"),
    ({"gait.drive.difference": [-1], "gait.drive.left": [2]},
     "also swept by sweep.gait.drive.difference"),
    ({"gait.drive.difference": ["-1"]}, "gait.drive.difference: expected a number"),
    ({"gait.drive.difference": [-6]},
     "gait.drive.left: Input should be greater than or equal to 0"),
    # fish mode holds the fins edge-on: these axes ran and gave the same figures per value
    ({"mode": ["fish"], "gait.angle_of_attack": [0.0, 0.3]},
     "sweep.gait.angle_of_attack: has no effect in fish mode"),
    ({"mode": ["fish"], "robot_overrides.fins.area": [0.003, 0.02]},
     "sweep.robot_overrides.fins.area: has no effect in fish mode"),
    ({"mode": ["fish"], "robot_overrides.fins.added_inertia": [0.0, 1e-4]},
     "sweep.robot_overrides.fins.added_inertia: has no effect in fish mode"),
    ({"mode": ["fish"], "robot_overrides.fins.moment_quadratic": [0.0, 1e-3]},
     "sweep.robot_overrides.fins.moment_quadratic: has no effect in fish mode"),
], ids=["typo", "robot-typo", "bad-value-of-the-last-case", "bad-mode", "no-such-item",
        "not-a-list", "zip-lengths", "swept-twice", "self", "difference-and-left",
        "difference-not-a-number", "difference-below-the-drive", "fish-alpha", "fish-area",
        "fish-added-inertia", "fish-moment-quadratic"])
def test_bad_grid_is_one_line_exit_2_before_any_case_runs(grid, expect, tmp_path, capsys,
                                                          monkeypatch):
    def never(*args, **kwargs):
        raise AssertionError("a case ran before all were validated")

    monkeypatch.setattr(sweep_mod, "run_case", never)
    path = write_sweep(tmp_path, grid)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet", "--jobs", "1"]) == 2
    line = error_line(capsys)
    assert str(path) in line and expect in line
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]    # nothing written


def test_an_axis_of_the_fins_is_kept_where_a_case_swims_in_dolphin_mode(tmp_path):
    """The fins' angle of attack does something in dolphin mode: swept with the mode, the
    sweep is valid (only a sweep wholly in fish mode is refused)."""
    path = write_sweep(tmp_path, {"mode": ["dolphin", "fish"],
                                  "gait.angle_of_attack": [0.0, 0.3]})
    assert len(load_sweep(path).cases) == 4


@pytest.mark.parametrize("grid", [{}, None, {"gait.angle_of_attack": []},
                                  {"mode": ["fish"], "gait.drive.both": []}, {"z": {}}],
                         ids=["empty-mapping", "null", "empty-list", "one-empty-axis",
                              "empty-zip"])
def test_empty_grid_is_exit_2(grid, tmp_path, capsys):
    path = write_sweep(tmp_path, grid)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "empty" in error_line(capsys)
    assert not (tmp_path / "out").exists()


def test_no_sweep_section_is_exit_2_and_simulate_refuses_a_sweep(tmp_path, capsys):
    assert main(["sweep", str(PROBLEMS / "paper_fig5.yaml"), "--out", str(tmp_path / "a"),
                 "--quiet"]) == 2
    assert "sweep: missing" in error_line(capsys)
    path = write_sweep(tmp_path, {"mode": ["fish"]})
    assert main(["simulate", str(path), "--out", str(tmp_path / "b"), "--quiet"]) == 2
    assert "gaitopt sweep" in error_line(capsys)


# --------------------------------------------------------------------------- running
def test_tiny_sweep_in_two_processes_gives_the_right_table(tmp_path, capsys):
    """3 cases through the CLI on 2 worker processes: the table equals direct simulations
    of the same problems (same compiled rhs and settings: equal to rounding, 1e-12)."""
    path = write_sweep(tmp_path, {"gait.drive.both": [0.5, 3.0, 5.0]})
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet", "--jobs", "2"]) == 0
    assert "3 cases, 3 ok, 0 failed" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == [".gaitopt-result.json", "sweep.csv",
                                                     "sweep.json", "sweep.png",
                                                     "trajectories.png"]
    rows = read_csv(out / "sweep.csv")
    assert list(rows[0])[:3] == ["case", "gait.drive.both", "status"]
    assert "forward_speed [m/s]" in rows[0] and "pitch_rate [rad/s]" in rows[0]
    assert [float(r["gait.drive.both"]) for r in rows] == [0.5, 3.0, 5.0]
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows)
    data = json.loads((out / "sweep.json").read_text())
    assert data["n_cases"] == 3 and data["n_failed"] == 0 and data["jobs"] == 2
    sweep = load_sweep(path)
    for row, case, stored in zip(rows, sweep.cases, data["cases"]):
        expected = case_metrics(case.problem, simulate(case.problem))
        for metric in METRICS:
            value = float(row[f"{metric.name} [{metric.unit}]"])
            # 9 digits; NaN where undefined (the Strouhal number of a robot at rest)
            assert value == pytest.approx(expected[metric.name], rel=1e-8, abs=1e-12,
                                          nan_ok=True)
            if math.isnan(expected[metric.name]):          # JSON null
                assert stored[metric.name] is None
            else:
                assert stored[metric.name] == pytest.approx(expected[metric.name], rel=1e-12,
                                                            abs=1e-15)
    # d = 0.5 < 1: the robot rests; d = 5 swims faster than d = 3
    assert float(rows[0]["forward_speed [m/s]"]) == 0.0
    assert float(rows[0]["frequency [Hz]"]) == 0.0
    assert 0 < float(rows[1]["forward_speed [m/s]"]) < float(rows[2]["forward_speed [m/s]"])


def test_a_failing_case_is_recorded_and_the_others_succeed(tmp_path, capsys):
    """A drag coefficient of 1e6 makes RK4 (at 8 samples per cycle) blow up: a real
    integration failure in a worker process; exit 1 and the table is still written."""
    path = write_sweep(tmp_path, {"robot_overrides.hydrodynamics.normal_coefficient":
                                  [1.28, 1.0e6], "mode": ["dolphin", "fish"]},
                       simulation={"integrator": "rk4", "samples_per_cycle": 8})
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet", "--jobs", "2"]) == 1
    captured = capsys.readouterr()
    assert "4 cases, 2 ok, 2 failed" in captured.out
    errors = captured.err.strip().splitlines()
    assert len(errors) == 2 and all("non-finite state" in e and "sweep case" in e
                                    for e in errors)
    rows = read_csv(out / "sweep.csv")
    assert [r["status"] for r in rows] == ["ok", "ok", "failed", "failed"]
    assert all("SimulationError: non-finite state" in r["error"] for r in rows[2:])
    assert all(r["forward_speed [m/s]"] == "nan" for r in rows[2:])
    assert all(float(r["forward_speed [m/s]"]) > 0 for r in rows[:2])
    data = json.loads((out / "sweep.json").read_text())
    assert data["n_failed"] == 2 and data["cases"][2]["forward_speed"] is None
    assert (out / "sweep.png").stat().st_size > 0


def test_a_case_raising_in_process_is_recorded(tmp_path, monkeypatch):
    """jobs = 1 runs in this process, where a patched simulate fails the fish cases."""
    import gaitopt.simulate as sim

    real = sim.simulate

    def flaky(problem, **kwargs):
        if problem.spec.mode == "fish":
            raise SimulationError("integration failed after t = 0.500 s: too much work")
        return real(problem, **kwargs)

    monkeypatch.setattr(sim, "simulate", flaky)
    sweep = load_sweep(write_sweep(tmp_path, {"mode": ["dolphin", "fish"],
                                              "gait.drive.both": [4, 5]}))
    seen = []
    result = run_sweep(sweep, jobs=1, on_result=lambda res, done, total: seen.append(
        (res.index, done, total)))
    assert [r.status for r in result.results] == ["ok", "ok", "failed", "failed"]
    assert result.results[2].error == ("SimulationError: integration failed after "
                                       "t = 0.500 s: too much work")
    assert [(done, total) for _, done, total in seen] == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert sorted(index for index, _, _ in seen) == [0, 1, 2, 3]
    # the plot: a panel per metric, a line per value of the second axis, failed cases as gaps
    from gaitopt.report.sweep_figures import metrics_figure, trajectories_figure

    fig = metrics_figure(result)
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == len(METRICS)
    assert [line.get_label() for line in panels[0].lines] == ["gait.drive.both=4",
                                                              "gait.drive.both=5"]
    speeds = panels[0].lines[0].get_ydata()            # dolphin ok, fish failed
    assert speeds[0] > 0 and math.isnan(speeds[1])
    assert len(trajectories_figure(result).axes[0].get_legend().get_texts()) == 3  # 2 + start


def _simulators_in_this_process() -> int:
    return len(sweep_mod._SIMULATORS)


def test_each_process_builds_one_simulator_per_topology(tmp_path, monkeypatch):
    sweep = load_sweep(write_sweep(tmp_path, {"mode": ["dolphin", "fish"],
                                              "gait.drive.both": [3, 5]}))
    # in this process
    monkeypatch.setattr(sweep_mod, "_SIMULATORS", {})
    run_sweep(sweep, jobs=1)
    assert len(sweep_mod._SIMULATORS) == 1
    # in a worker process: four cases, then ask the same process
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
        done = [pool.submit(run_case, c.index, c.raw, c.where, str(sweep.base_dir)).result()
                for c in sweep.cases]
        count = pool.submit(_simulators_in_this_process).result()
    assert all(r.status == "ok" for r in done) and len({r.worker for r in done}) == 1
    assert count == 1


# --------------------------------------------------------------------------- shipped sweeps
@pytest.mark.parametrize("path", SWEEP_PROBLEMS, ids=lambda p: p.stem)
def test_shipped_sweep_validates_every_case(path):
    sweep = load_sweep(path)
    assert len(sweep.cases) == math.prod(len(a.values) for a in sweep.axes) >= 2
    assert len({case.label for case in sweep.cases}) == len(sweep.cases)


def test_shipped_paper_sweeps_cover_the_figures():
    fig7 = load_sweep(PROBLEMS / "paper_fig7_speed_vs_alpha.yaml")
    alphas = [c.problem.gait.angle_of_attack for c in fig7.cases]
    assert len(alphas) >= 7 and min(alphas) == 0 and max(alphas) >= 0.55
    assert {c.problem.spec.mode for c in fig7.cases} == {"dolphin"}
    fig8 = load_sweep(PROBLEMS / "paper_fig8_fish_vs_dolphin.yaml")
    drives = {c.problem.gait.drive.left for c in fig8.cases}
    assert len(drives) >= 10 and min(drives) == 0.5 and max(drives) == 5
    assert all(c.problem.gait.drive.left == c.problem.gait.drive.right for c in fig8.cases)
    assert {c.problem.spec.mode for c in fig8.cases} == {"dolphin", "fish"}
    fig6 = load_sweep(PROBLEMS / "paper_fig6_angle_of_attack.yaml")
    assert len(fig6.cases) <= sweep_mod.TRAJECTORY_PLOT_MAX
    assert any(c.problem.gait.drive.left < c.problem.gait.drive.right for c in fig6.cases)
    assert len({c.problem.gait.angle_of_attack for c in fig6.cases}) >= 3


@pytest.mark.slow
def test_fig8_sweep_end_to_end(tmp_path):
    """The shipped Fig. 8 sweep (20 cases of 120 s; ~15 s on 2 processes): the robot rests
    for d < 1, and swims faster with d in both modes. (The paper's dolphin/fish = 1.06 at
    d = 5 is the calibration's target, not asserted here.)"""
    out = tmp_path / "fig8"
    code = main(["sweep", str(PROBLEMS / "paper_fig8_fish_vs_dolphin.yaml"), "--out",
                 str(out), "--quiet", "--jobs", "2"])
    assert code == 0
    rows = read_csv(out / "sweep.csv")
    for mode in ("dolphin", "fish"):
        speeds = [(float(r["gait.drive.both"]), float(r["forward_speed [m/s]"]))
                  for r in rows if r["mode"] == mode]
        assert all(v == 0.0 for d, v in speeds if d < 1)
        moving = [v for d, v in speeds if d >= 1]
        assert moving[0] > 0.01
        assert all(b > a for a, b in zip(moving, moving[1:]))
