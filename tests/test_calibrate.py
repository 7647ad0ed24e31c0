"""`gaitopt calibrate`: a known parameter is recovered through the NLP; bad input exits 2."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from gaitopt import dotted
from gaitopt.calibrate import (QUANTITIES, CalibrationNLP, calibration_from_dict,
                               load_calibration, run_calibration)
from gaitopt.cli import main
from gaitopt.problem import ProblemError, load_robot, problem_from_dict
from gaitopt.simulate import simulate

from .conftest import PROBLEMS

SHIPPED = PROBLEMS / "calibrate_paper.yaml"
FLUKE = "robot_overrides.body.3.normal_area"
TRUE_FLUKE = 0.024          # m^2; the problem's estimate is 0.018
# short runs: 15 s from rest settle the speed to ~0.05 % (the cycle-mean speed changes by
# < 1e-3 relative after 16 cycles); K = 16 x 2 RK4 steps per cycle (h = 19 ms)
SIMULATION = {"duration": 15.0, "integrator": "cvodes", "average_cycles": 3}
TINY = {"intervals": 16, "substeps": 2, "settle_cycles": 12}


def tiny_raw(**calibrate) -> dict:
    """The shipped calibration problem, shortened, robot path absolute."""
    raw = yaml.safe_load(SHIPPED.read_text())
    raw["robot"] = str(PROBLEMS / raw["robot"])
    raw["simulation"] = dict(SIMULATION)
    raw["calibrate"] = {"transcription": dict(TINY), **calibrate}
    return raw


def write(tmp_path: Path, raw: dict, name: str = "cal.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def fluke_body(area: float) -> list:
    """The robot's body links with the fluke's area set (an override replaces the list)."""
    robot = yaml.safe_load((PROBLEMS / "robots" / "ding2011_estimated.yaml").read_text())
    body = robot["body"]
    body[3]["normal_area"]["value"] = area
    return body


def truth_speed(area: float) -> float:
    """The forward speed of the Fig. 5 gait simulated from rest with a known fluke area."""
    raw = tiny_raw()
    del raw["calibrate"]
    raw["robot_overrides"] = {"body": fluke_body(area)}
    res = simulate(problem_from_dict(raw, "truth", PROBLEMS))
    return res.average_speed(3)["forward"]


def test_a_known_area_is_recovered_from_the_speed_it_gives():
    """Simulate from rest with fluke area 0.024 m^2, then fit the area back from the
    estimate 0.018 m^2 (33 % off) to that speed.

    Tolerance 1 %: the speed's normalised sensitivity to the fluke area is ~0.3 (measured by
    the fit itself, asserted > 0.1 below), so an area error e shows as a speed error of
    0.3 e; the NLP's orbit (RK4 at h = T/32) and the 15 s simulation from rest agree to
    ~1e-3 in speed (asserted: within the 1 % verification tolerance), which allows an area
    error of ~0.3 %: 1 % leaves a margin of 3."""
    target = truth_speed(TRUE_FLUKE)
    raw = tiny_raw(parameters={FLUKE: {"min": 0.01, "max": 0.04}},
                   targets={"speed": {"value": target, "tolerance": 0.005}},
                   regularization=0.0)
    cal = calibration_from_dict(raw, "tiny", PROBLEMS)
    assert cal.modes == ("dolphin",)
    result = run_calibration(cal)
    fit = result.fit
    assert fit.success, fit.status
    assert abs(fit.values[FLUKE] / TRUE_FLUKE - 1) < 0.01, fit.values
    assert abs(result.residuals["speed"]) < 1e-6          # one parameter, one target: exact
    assert result.verified and all(result.met.values())
    assert fit.sensitivities["speed"][FLUKE] > 0.1
    # the verification simulated the fitted value, not the estimate
    assert result.simulated["dolphin"]["forward_speed"] == pytest.approx(target, rel=2e-3)
    assert result.simulated_estimate["dolphin"]["forward_speed"] < 0.95 * target


def truth_figures(area: float, cross_section: float) -> tuple[float, float]:
    """Forward speed and steady peak |M_Theta| from rest with a known fluke and head."""
    raw = tiny_raw()
    del raw["calibrate"]
    raw["robot_overrides"] = {"body": fluke_body(area), "head": {"cross_section": cross_section}}
    s = simulate(problem_from_dict(raw, "truth", PROBLEMS)).summary(3)
    return s["average_speed"]["forward"], s["peak_abs_moment_steady"]


def test_two_parameters_are_recovered_from_speed_and_peak_moment():
    """Fluke area 0.024 and head cross-section 0.015 m^2 (estimates 0.018, 0.0094) back from
    the speed and steady peak moment they give. Tolerance 2 %: the peak is a maximum over
    samples, 48 per cycle in the NLP and 64 in the simulation, each low by up to
    1 - cos(pi / n) (0.2 %, 0.1 %) for a sinusoid; with normalised sensitivities of ~0.4
    (peak to fluke) that is up to ~0.5 % in the fluke area, and the cross-section follows
    through the speed (sensitivities ~-0.4 and ~0.3): ~1 %."""
    speed, peak = truth_figures(TRUE_FLUKE, 0.015)
    raw = tiny_raw(parameters={FLUKE: {"min": 0.01, "max": 0.04},
                               "robot_overrides.head.cross_section": {"min": 0.005,
                                                                      "max": 0.03}},
                   targets={"speed": {"value": speed}, "peak_moment": {"value": peak}},
                   regularization=0.0)
    raw["calibrate"]["transcription"].update(intervals=24)
    result = run_calibration(calibration_from_dict(raw, "tiny2", PROBLEMS))
    assert result.fit.success
    assert result.fit.values[FLUKE] == pytest.approx(TRUE_FLUKE, rel=0.02)
    assert result.fit.values["robot_overrides.head.cross_section"] == pytest.approx(
        0.015, rel=0.02)


def test_sensitivities_match_finite_differences_of_the_orbit():
    """The implicit-function sensitivities equal central differences of orbits solved at a
    fixed area (bounds pinching it: the orbit equations then determine the states), to 1e-4
    (central differences with a relative step of 1e-3: truncation ~1e-6; solver tol 1e-10)."""
    raw = tiny_raw(parameters={FLUKE: {"min": 0.01, "max": 0.04}},
                   targets={"speed": {"value": 0.35}, "peak_moment": {"value": 1.0}})
    cal = calibration_from_dict(raw, "tiny", PROBLEMS)
    nlp = CalibrationNLP(cal)
    fit = nlp.solve()
    h = 1e-3 * fit.values[FLUKE]
    values = {}
    for sign in (+1, -1):
        area = fit.values[FLUKE] + sign * h
        shifted = tiny_raw(parameters={FLUKE: {"min": area * (1 - 1e-9),
                                               "max": area * (1 + 1e-9)}},
                           targets={"speed": {"value": 0.35}, "peak_moment": {"value": 1.0}})
        shifted["robot_overrides"] = {"body": fluke_body(area)}
        fixed = calibration_from_dict(shifted, "fd", PROBLEMS)
        values[sign] = CalibrationNLP(fixed).solve().quantities
    for name in ("speed", "peak_moment"):
        fd = (values[1][name] - values[-1][name]) / (2 * h)
        assert fit.sensitivities_raw[name][FLUKE] == pytest.approx(fd, rel=1e-4, abs=1e-6)


# --------------------------------------------------------------------------- bad input
def base_section() -> dict:
    return {"parameters": {FLUKE: {"min": 0.01, "max": 0.04}},
            "targets": {"speed": {"value": 0.347}}}


BAD = [
    ("unknown_quantity", lambda c: c["targets"].update({"top_speed": {"value": 1.0}}),
     "calibrate.targets.top_speed: not a computed quantity"),
    ("unknown_path", lambda c: c["parameters"].update(
        {"robot_overrides.head.wingspan": {"min": 0, "max": 1}}), "no parameter 'wingspan'"),
    ("misspelt_cpg", lambda c: c["parameters"].update(
        {"cpg.amplitude_gian": {"min": 0, "max": 1}}), "no parameter 'amplitude_gian'"),
    ("no_such_link", lambda c: c["parameters"].update(
        {"robot_overrides.body.7.normal_area": {"min": 0, "max": 1}}), "no item 7"),
    ("not_a_parameter", lambda c: c["parameters"].update({"mode": {"min": 0, "max": 1}}),
     "not a model parameter"),
    ("boolean", lambda c: c["parameters"].update(
        {"robot_overrides.hydrodynamics.added_mass": {"min": 0, "max": 1}}),
     "not a real-valued parameter"),
    ("limit_cycle", lambda c: c["parameters"].update(
        {"cpg.coupling_weight": {"min": 5, "max": 20}}), "does not change the CPG's limit"),
    ("no_effect", lambda c: c["parameters"].update(
        {"robot_overrides.head.lateral_area": {"min": 0.01, "max": 0.05}}),
     "changes none of the model's parameters"),
    ("outside", lambda c: c["parameters"].update({FLUKE: {"min": 0.02, "max": 0.04}}),
     "the estimate 0.018 lies outside"),
    ("reversed", lambda c: c["parameters"].update({FLUKE: {"min": 0.04, "max": 0.01}}),
     "must be below max"),
    ("unphysical_bound", lambda c: c["parameters"].update({FLUKE: {"min": -0.01, "max": 0.04}}),
     "body.3.normal_area"),
    ("no_targets", lambda c: c.update({"targets": {}}), "calibrate.targets"),
    ("no_parameters", lambda c: c.update({"parameters": {}}), "calibrate.parameters"),
    ("zero_target", lambda c: c["targets"].update({"speed": {"value": 0.0}}), "non-zero"),
    ("unknown_key", lambda c: c.update({"tolerance": 1}), "calibrate.tolerance: unknown key"),
    ("negative_weight", lambda c: c["targets"]["speed"].update({"weight": -1}),
     "calibrate.targets.speed.weight"),
]


@pytest.mark.parametrize("edit,expected", [(e, x) for _, e, x in BAD],
                         ids=[name for name, _, _ in BAD])
def test_bad_calibration_input_is_one_line_exit_2(edit, expected, tmp_path, capsys):
    raw = tiny_raw(**base_section())
    edit(raw["calibrate"])
    path = write(tmp_path, raw)
    out = tmp_path / "out"
    assert main(["calibrate", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"gaitopt: error: {path}") and expected in err[0], err[0]
    assert not out.exists()


def test_write_robot_refuses_non_robot_parameters(tmp_path, capsys):
    raw = tiny_raw(parameters={"cpg.amplitude_gain": {"min": 0.03, "max": 0.1}},
                   targets={"speed": {"value": 0.347}})
    path = write(tmp_path, raw)
    code = main(["calibrate", str(path), "--out", str(tmp_path / "out"), "--quiet",
                 "--write-robot", str(tmp_path / "robot.yaml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "robot values only" in err[0]
    assert not (tmp_path / "out").exists() and not (tmp_path / "robot.yaml").exists()


def test_other_commands_refuse_a_calibration_problem(capsys):
    assert main(["simulate", str(SHIPPED), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "gaitopt calibrate" in err[0]
    with pytest.raises(ProblemError, match="calibrate: missing"):
        calibration_from_dict(yaml.safe_load((PROBLEMS / "paper_fig5.yaml").read_text()),
                              "paper_fig5.yaml", PROBLEMS)


def test_shipped_calibration_problem_validates():
    cal = load_calibration(SHIPPED)
    assert set(cal.spec.targets) == {"speed", "peak_moment", "speed_ratio_dolphin_fish"}
    assert cal.spec.targets["speed"].value == 0.347
    assert cal.modes == ("dolphin", "fish")
    assert all(p.robot_path for p in cal.parameters)
    assert set(cal.spec.targets) <= set(QUANTITIES)


# --------------------------------------------------------------------------- end to end
def test_cli_writes_the_results_and_a_robot_marked_fitted(tmp_path, capsys):
    """The CLI on the one-parameter case: its outputs, the robot file it writes (loadable,
    the value marked fitted with the estimate it replaces), exit 0."""
    raw = tiny_raw(parameters={FLUKE: {"min": 0.01, "max": 0.04}},
                   targets={"speed": {"value": truth_speed(TRUE_FLUKE), "tolerance": 0.005}},
                   regularization=0.0)
    path = write(tmp_path, raw)
    out, robot = tmp_path / "out", tmp_path / "robots" / "calibrated.yaml"
    assert main(["calibrate", str(path), "--out", str(out), "--quiet",
                 "--write-robot", str(robot)]) == 0
    data = json.loads((out / "calibration.json").read_text())
    assert data["status"] == "fitted, all targets met"
    (par,) = data["parameters"]
    assert par["path"] == FLUKE and par["estimate"] == 0.018
    assert math.isclose(par["fitted"], TRUE_FLUKE, rel_tol=0.01)
    assert set(data["targets"][0]) >= {"target", "achieved_nlp", "achieved_simulation",
                                       "residual_nlp", "residual_simulation", "met"}
    assert data["sensitivities"]["normalised"]["speed"][FLUKE] > 0.1
    for name in ("calibration.md", "calibration.png"):
        assert (out / name).stat().st_size > 0
    fitted, _ = load_robot(robot)
    assert math.isclose(fitted.body[3].normal_area, par["fitted"], rel_tol=1e-5)
    text = robot.read_text()
    assert f"fitted by gaitopt calibrate {path} (estimate was 0.018 m^2)" in text
    assert text.startswith("# GENERATED by")
    printed = capsys.readouterr().out
    assert "all targets met" in printed and "calibrated robot" in printed


# --------------------------------------------------------------------------- shipped robot
CALIBRATED = PROBLEMS / "robots" / "ding2011_calibrated.yaml"


def test_shipped_calibrated_robot_is_the_estimate_with_the_fitted_values_marked():
    """Every value of the calibrated robot equals the estimated robot's, except the fitted
    parameters of problems/calibrate_paper.yaml, whose source names the command and the
    estimate."""
    from gaitopt.problem import provenance

    cal = load_calibration(SHIPPED)
    estimated, est_raw = load_robot(PROBLEMS / "robots" / "ding2011_estimated.yaml")
    calibrated, cal_raw = load_robot(CALIBRATED)
    sources = provenance(cal_raw)
    fitted = {p.robot_path for p in cal.parameters}
    assert {k for k, v in sources.items() if v.startswith("fitted")} == fitted
    for par in cal.parameters:
        assert sources[par.robot_path].startswith(
            f"fitted by gaitopt calibrate problems/calibrate_paper.yaml (estimate was "
            f"{par.estimate:g} m^2")
    a = estimated.model_dump()
    b = calibrated.model_dump()
    for path in fitted:
        (na, last), (nb, _) = dotted.parent_of(a, path), dotted.parent_of(b, path)
        assert na[last] != nb[last]
        na[last] = nb[last]
    a.pop("name"), b.pop("name"), a.pop("description"), b.pop("description")
    assert a == b


def test_a_moved_peaks_multipliers_follow_their_rows():
    """The warm re-solve's constraint multipliers (gaitopt.calibrate.nlp.
    moved_peak_multipliers): the equalities' as they were; per mode, each row M_j^2 <=
    M_k*^2 keeps the multiplier of the same sample j, the row of the old peak (new to the
    re-solve) starts at 0, and the new peak's row (gone) is dropped; a mode whose peak did
    not move keeps its rows."""
    from gaitopt.calibrate.nlp import moved_peak_multipliers

    n_eq, n = 3, 5
    eq = [0.1, 0.2, 0.3]
    dolphin = {j: 10.0 + j for j in range(n) if j != 1}     # peak at sample 1
    fish = {j: 20.0 + j for j in range(n) if j != 4}        # peak at sample 4
    lam = np.array(eq + list(dolphin.values()) + list(fish.values()))
    out = moved_peak_multipliers(lam, n_eq, n, {"dolphin": 1, "fish": 4}, {"dolphin": 3})
    assert out.tolist() == eq + [10.0, 0.0, 12.0, 14.0] + list(fish.values())


@pytest.mark.slow
def test_shipped_calibration_reproduces_the_shipped_robot():
    """Re-running problems/calibrate_paper.yaml (~20 s) gives the values in the shipped
    calibrated robot (written with 6 significant digits) and meets the Fig. 5 targets."""
    result = run_calibration(load_calibration(SHIPPED))
    calibrated, _ = load_robot(CALIBRATED)
    values = {"robot_overrides.head.cross_section": calibrated.head.cross_section,
              "robot_overrides.body.3.normal_area": calibrated.body[3].normal_area}
    assert set(values) == set(result.fit.values)
    for path, value in values.items():
        assert result.fit.values[path] == pytest.approx(value, rel=1e-4), path
    assert result.fit.success and result.verified
    assert result.met["speed"] and result.met["peak_moment"]


@pytest.mark.parametrize("name", ["bound_mode_ratio.yaml", "bound_mode_ratio_added_mass.yaml"])
def test_shipped_bound_problems_maximise_the_ratio(name):
    """The bound problems (run by `gaitopt report paper`) are calibrations that can only
    maximise the ratio: its one target far above any ratio the model gives, no pull towards
    the estimates, and only parameters that differ between the modes (fins, head areas)."""
    cal = load_calibration(PROBLEMS / name)
    assert list(cal.spec.targets) == ["speed_ratio_dolphin_fish"]
    assert cal.spec.targets["speed_ratio_dolphin_fish"].value >= 1.5
    assert cal.spec.regularization == 0.0
    assert all(p.path.split(".")[1] in {"fins", "head", "amplitude_scales", "fin_phase"}
               for p in cal.parameters)
    assert any(p.path == "gait.fin_phase" for p in cal.parameters)   # the starts vary it
