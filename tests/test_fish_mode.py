"""Fish mode: the same model, mapped to the horizontal plane (gaitopt.model.parameters).

Tolerances follow tests/test_physics.py: adaptive runs at rtol = 1e-10 and an allowance of
1e3 * rtol times the natural scale of the quantity for the global error.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from gaitopt.cli import main
from gaitopt.model.dynamics import build_model
from gaitopt.model.parameters import Topology, gait_values, physical_values
from gaitopt.simulate import parameter_vector, simulate

from .conftest import PROBLEMS, make_problem

RTOL, ATOL = 1e-10, 1e-12
FINE = {"rtol": RTOL, "atol": ATOL}
GLOBAL = 1e3 * RTOL
# a heavy, nose-up-buoyant robot: in the vertical plane this sinks and pitches
OFF_NEUTRAL = {"buoyancy": {"ratio": 0.9, "head_offset": 0.01}}


def test_fish_mode_maps_only_the_documented_parameters():
    """Fish changes head area (and span), g, the fins' area, span and drive, and alpha."""
    dolphin = make_problem(gait={"angle_of_attack": 0.2})
    fish = make_problem(mode="fish", gait={"angle_of_attack": 0.2})
    model = build_model(Topology.of(fish.robot))
    a = model.layout.unpack(parameter_vector(dolphin, model))
    b = model.layout.unpack(parameter_vector(fish, model))
    changed = {name for name in a if not np.array_equal(a[name], b[name])}
    assert changed == {"head_area", "head_span", "g", "fin_area", "fin_span", "R_left",
                       "R_right", "angle_of_attack"}
    head = fish.robot.head
    assert b["head_area"][0] == head.lateral_area
    assert b["head_span"][0] == pytest.approx(head.span * head.lateral_area / head.normal_area)
    assert b["g"][0] == 0.0 and b["fin_area"][0] == 0.0 and b["angle_of_attack"][0] == 0.0
    nb = fish.robot.n_body
    np.testing.assert_array_equal(b["R_left"][:nb], a["R_left"][:nb])   # body joints as set
    assert np.all(b["R_left"][nb:] == 0) and np.all(b["R_right"][nb:] == 0)   # fins held
    np.testing.assert_array_equal(b["body_area"], a["body_area"])       # links turn with it
    np.testing.assert_array_equal(b["fin_mass"], a["fin_mass"])         # mass still counts


def test_unknown_mode_in_the_library_is_refused():
    problem = make_problem()
    with pytest.raises(ValueError, match="unknown mode 'bird'"):
        physical_values(problem.robot, "bird")
    with pytest.raises(ValueError, match="unknown mode 'bird'"):
        gait_values(problem.gait, problem.cpg, problem.robot, "bird")


def test_fish_mode_swims_with_the_fins_held():
    result = simulate(make_problem(mode="fish", simulation={"duration": 3.0}))
    phi = result.outputs["phi"]
    assert np.max(np.abs(phi[:-1])) > 0.1          # the body oscillates
    assert np.max(np.abs(phi[-1])) == 0.0          # the fins' oscillators rest exactly
    assert result.average_speed(3)["forward"] > 0.05
    assert result["potential_energy"].max() == result["potential_energy"].min() == 0.0


def test_fish_mode_rests_below_drive_low():
    result = simulate(make_problem(mode="fish", gait={"drive": {"left": 0.9, "right": 0.9}},
                                   simulation={"duration": 2.0}))
    assert result.frequency == 0.0
    assert np.max(np.abs(result.outputs["phi"])) == 0.0
    assert np.max(np.abs(result.states[:6])) == 0.0


def test_mode_changes_the_speed():
    """Edge-on fins and the head's side area change the speed of the estimated robot by ~3 %
    (> 100x the integration error at rtol 1e-8; measured 0.397 vs 0.411 m/s after 20 s; the
    calibrated robot's smaller fins leave ~1 %)."""
    speeds = {mode: simulate(make_problem(mode=mode, simulation={"duration": 6.0},
                                          robot="robots/ding2011_estimated.yaml"))
              .average_speed(3)["forward"] for mode in ("dolphin", "fish")}
    assert speeds["dolphin"] > 0.05 and speeds["fish"] > 0.05
    assert abs(speeds["dolphin"] / speeds["fish"] - 1) > 0.01


def test_energy_balance_in_fish_mode_with_off_neutral_buoyancy():
    """Joint work = dT + dissipated energy (V = 0: gravity and buoyancy are out of plane)."""
    problem = make_problem(mode="fish", robot_overrides=OFF_NEUTRAL,
                           simulation={"duration": 3.0, **FINE})
    result = simulate(problem)
    T = result["kinetic_energy"]
    assert np.all(result["potential_energy"] == 0.0)
    balance = result.work - (T - T[0]) - result.dissipated
    scale = result.work[-1]
    assert scale > 0.01
    assert result.dissipated[-1] > 0.5 * scale
    assert np.max(np.abs(balance)) < GLOBAL * scale


def test_buoyancy_acts_out_of_the_plane_in_fish_mode():
    """Off-neutral buoyancy changes nothing in fish mode, but does in dolphin mode."""
    settings = {"duration": 2.0, **FINE}
    neutral = simulate(make_problem(mode="fish", simulation=settings))
    heavy = simulate(make_problem(mode="fish", robot_overrides=OFF_NEUTRAL,
                                  simulation=settings))
    assert np.max(np.abs(neutral.states[:6] - heavy.states[:6])) < GLOBAL
    dolphin = simulate(make_problem(robot_overrides=OFF_NEUTRAL, simulation=settings))
    dolphin_neutral = simulate(make_problem(simulation=settings))
    assert np.max(np.abs(dolphin["Z"] - dolphin_neutral["Z"])) > 1e-2       # it sank


def test_mirror_symmetry_in_fish_mode_holds_even_with_alpha_and_buoyancy():
    """alpha and buoyancy act out of the plane in fish mode, so phi -> -phi mirrors the
    motion to (X, -Z, -Theta) even where dolphin mode would break the symmetry."""
    extra = {"mode": "fish", "robot_overrides": OFF_NEUTRAL,
             "simulation": {"duration": 2.0, **FINE}}
    a = simulate(make_problem(gait={"angle_of_attack": 0.3}, **extra))
    b = simulate(make_problem(gait={"angle_of_attack": 0.3, "initial_phase": math.pi}, **extra))
    assert np.max(np.abs(a["Z"])) > 1e-3
    assert np.max(np.abs(a["X"] - b["X"])) < GLOBAL * 0.7
    assert np.max(np.abs(a["Z"] + b["Z"])) < GLOBAL * 0.7
    assert np.max(np.abs(a["Theta"] + b["Theta"])) < GLOBAL


@pytest.mark.parametrize("how", ["robot_file", "override"])
def test_fish_mode_without_lateral_area_is_one_line_exit_2(how, tmp_path, capsys):
    problem = yaml.safe_load((PROBLEMS / "paper_fig5.yaml").read_text())
    robot = yaml.safe_load((PROBLEMS / problem["robot"]).read_text())
    problem["mode"] = "fish"
    if how == "robot_file":
        del robot["head"]["lateral_area"]
    else:
        problem["robot_overrides"] = {"head": {"lateral_area": None}}
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(robot))
    problem["robot"] = "robot.yaml"
    path = tmp_path / "fish.yaml"
    path.write_text(yaml.safe_dump(problem))
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert str(path) in err[0] and "mode" in err[0] and "head.lateral_area" in err[0]
    assert not out.exists()


def test_unknown_mode_in_a_problem_is_one_line_exit_2(tmp_path, capsys):
    problem = yaml.safe_load((PROBLEMS / "paper_fig5.yaml").read_text())
    problem["mode"] = "bird"
    problem["robot"] = str(PROBLEMS / problem["robot"])
    path = tmp_path / "bird.yaml"
    path.write_text(yaml.safe_dump(problem))
    assert main(["simulate", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "mode" in err[0] and "fish" in err[0]


def test_fish_mode_optimisation_holds_the_fins():
    """The optimiser swims the gait fish mode can: the fins held (amplitude 0, their phase
    and alpha at the gait's values), as ``gaitopt simulate`` holds them. Before, the NLP
    swung the fins in the plane (R = 0.299 rad at the max_speed optimum, 0.7965 m/s claimed,
    while simulate of the reported gait swam 0.7939 m/s). Here: the bounds, and the optimum
    of a coarse NLP (12 intervals, no runs from rest), whose model parameters must be those
    simulate builds from the reported gait, to the bit."""
    from gaitopt.optimize.driver import build_nlp, run
    from gaitopt.optimize.transcription import theta_layout

    raw = yaml.safe_load((PROBLEMS / "max_speed.yaml").read_text())
    raw["optimize"].update(transcription={"intervals": 12, "substeps": 1},
                           startup="free", verification={"settle_cycles": 0})
    raw["optimize"]["variables"]["angle_of_attack"] = {"min": -0.5, "max": 0.5}
    for mode, held in (("dolphin", False), ("fish", True)):
        problem = make_problem("max_speed.yaml", mode=mode, optimize=raw["optimize"],
                               gait={"fin_phase": 0.3})
        nlp, _ = build_nlp(problem)
        lo, hi = nlp.bounds()
        th = nlp.wl.slice("theta")
        layout = theta_layout(nlp.model)
        fin = th.start + layout.slice("amplitudes").start + problem.robot.n_body
        fixed = {"fin amplitude": fin, "fin_phase": th.start + layout.slice("fin_phase").start,
                 "angle_of_attack": th.start + layout.slice("angle_of_attack").start}
        assert {name: bool(lo[i] == hi[i]) for name, i in fixed.items()} == \
            dict.fromkeys(fixed, held)
    assert (lo[fin], lo[fixed["fin_phase"]], lo[fixed["angle_of_attack"]]) == (0.0, 0.3, 0.0)

    result = run(problem)
    T = result.solution.theta
    assert T["amplitudes"][-1] == 0.0 and T["fin_phase"][0] == 0.3
    reported = problem.replace(**{"gait.amplitudes": [float(a) for a in T["amplitudes"]],
                                  "gait.frequency": float(T["frequency"][0]),
                                  "gait.phase_lags": [float(x) for x in T["phase_lags"]]})
    np.testing.assert_array_equal(np.ravel(result.solution.p),
                                  parameter_vector(reported, nlp.model))
