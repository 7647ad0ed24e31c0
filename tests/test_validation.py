"""The external validation cases (issue 13): their inputs, their computations, their criteria.

The full report (`gaitopt report validation`, ~2 minutes) is not rerun here; the shipped
problems, the pieces of the computation and the verdict logic are, and one reduced report.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaitopt.cli import main
from gaitopt.problem import load_problem, load_robot
from gaitopt.report.validation import write_report
from gaitopt.simulate import simulate
from gaitopt.validation.checks import (STRIP_ZERO, documented_run_check, first_order_error,
                                       kelasidi_checks, lighthill_checks)
from gaitopt.validation.kelasidi import (K16_FIGURE_15, MAMBA, WAVEFORMS, fluid_coefficients,
                                         mamba_coefficients, serpenoid_amplitudes)
from gaitopt.validation.lighthill import (ConvergenceRow, TowedWave, lighthill_thrust,
                                          mean_fluid_force, morison_thrust)
from gaitopt.validation.mamba import (Gait, gait_of, matching_value, steady_speed,
                                      with_gait, with_skin_friction)
from gaitopt.validation.run import ValidationConfig, run

from .conftest import ROOT, error_line

VALIDATION = ROOT / "problems" / "validation"
MAMBA_ROBOT = ROOT / "problems" / "robots" / "mamba_kelasidi2015.yaml"


# --------------------------------------------------------------------------- Kelasidi
def test_coefficient_formulas_reproduce_the_papers_printed_set():
    """K15 prints c_t = 0.2639, c_n = 4.2, mu_n = 0.3957, lambda_1 = 2.2988e-7,
    lambda_2 = 4.3103e-4 for its generic simulation; K14's formulas give them from
    a = 0.03 m, b = 0.05 m, 2l = 0.14 m, C_f = 0.03, C_D = C_A = C_M = 1, each to the printed
    digits (mu_n: K14's formula gives 0.39584, printed 0.3957, within 4e-4)."""
    c = fluid_coefficients(0.07, 0.03, 0.05, 0.03, 1.0, 1.0, 1.0)
    assert round(c.c_t, 4) == 0.2639
    assert round(c.c_n, 4) == 4.2
    assert c.mu_n == pytest.approx(0.3957, rel=4e-4)
    assert round(c.lambda_1, 11) == 2.2988e-7
    assert round(c.lambda_2, 8) == 4.3103e-4


def test_mamba_robot_file_holds_the_formulas_values():
    robot, raw = load_robot(MAMBA_ROBOT)
    c = mamba_coefficients()
    expected = {"linear_drag_axial": c.c_t, "linear_drag_normal": c.c_n,
                "quadratic_drag_axial": c.c_t, "quadratic_drag_normal": c.c_n,
                "added_inertia": c.lambda_1, "moment_linear": c.lambda_2,
                "moment_quadratic": c.lambda_3}
    links = [robot.head, *robot.body]
    assert len(links) == MAMBA["links"]
    for link in links:
        assert link.length == 2 * MAMBA["half_length"] and link.mass == MAMBA["mass"]
        assert link.inertia == pytest.approx(MAMBA["mass"] * MAMBA["half_length"] ** 2 / 3)
        for name, value in expected.items():
            assert getattr(link, name) == pytest.approx(value, rel=1e-5), name
        # strip-theory added mass rho pi (span/2)^2 2l is K15's mu_n with C_A = 1
        strip = robot.water_density * math.pi * (link.span / 2) ** 2 * link.length
        assert strip == pytest.approx(c.mu_n, rel=1e-12)
    assert raw["head"]["linear_drag_normal"]["source"]        # every value cites its source


def test_serpenoid_amplitudes_follow_the_papers_numbering():
    alpha = 0.5
    assert serpenoid_amplitudes(alpha, 9, "lateral_undulation") == [alpha] * 8
    eel = serpenoid_amplitudes(alpha, 9, "eel_like")
    # K15's joint i = n - j: g = (n - i)/(n + 1) = j / 10, largest at the tail
    assert eel == pytest.approx([alpha * j / 10 for j in range(1, 9)])
    with pytest.raises(ValueError, match="lateral_undulation"):
        serpenoid_amplitudes(alpha, 9, "sidewinding")


@pytest.mark.parametrize("name, waveform", [("mamba_lateral_undulation.yaml", "lateral_undulation"),
                                            ("mamba_eel_like.yaml", "eel_like")])
def test_the_cpg_realises_the_serpenoid_gait(name, waveform):
    """On the CPG's limit cycle each joint swings with amplitude alpha g(i, n) and lags its
    headward neighbour by delta: the shipped problems are the gaits they state."""
    problem = load_problem(VALIDATION / name)
    gait = gait_of(problem, waveform)
    assert gait.degrees() == pytest.approx((30.0, 120.0, 40.0))
    result = simulate(problem)
    w = result.window(2)
    phi = result.outputs["phi"][:, w][:, :-1]           # two whole cycles
    spectrum = np.fft.rfft(phi, axis=1)[:, 2] * 2 / phi.shape[1]
    amplitude = np.abs(spectrum)
    lag = -np.diff(np.unwrap(np.angle(spectrum)))
    target = serpenoid_amplitudes(gait.alpha, 9, waveform)
    assert amplitude == pytest.approx(target, rel=1e-6)
    assert lag == pytest.approx([gait.delta] * 7, abs=1e-6)
    assert steady_speed(result, 4) > 0.05


def test_a_changed_gait_keeps_the_number_of_cycles():
    problem = load_problem(VALIDATION / "mamba_lateral_undulation.yaml")
    slow = with_gait(problem, Gait("lateral_undulation", 0.3, math.radians(60), 0.5))
    assert slow.simulation.duration == pytest.approx(2 * problem.simulation.duration)
    assert gait_of(slow, "lateral_undulation").alpha == pytest.approx(0.3)
    with pytest.raises(ValueError, match="eel_like"):
        gait_of(problem, "eel_like")


def test_matching_value_interpolates_the_first_crossing():
    rows = [(10.0, 0.1), (20.0, 0.3), (30.0, 0.2)]
    assert matching_value(rows, 0.2) == pytest.approx(15.0)
    assert matching_value(rows, 0.5) is None


def test_kelasidi_checks_apply_the_five_percent_criterion():
    inside = kelasidi_checks("lateral_undulation", 0.1275 * 1.049)
    outside = kelasidi_checks("lateral_undulation", 0.1275 * 1.051)
    assert inside[0].passed is True and outside[0].passed is False
    assert inside[1].passed is None                         # the experiment: information


def test_documented_run_check_is_the_bound_of_their_plot():
    bound = K16_FIGURE_15.speed_bound
    assert documented_run_check(K16_FIGURE_15, 0.99 * bound).passed is True
    assert documented_run_check(K16_FIGURE_15, 1.01 * bound).passed is False
    assert "1.01 x the bound" in documented_run_check(K16_FIGURE_15, 1.01 * bound).value
    # a model whose robot stands still or swims backwards at that gait is no agreement
    assert documented_run_check(K16_FIGURE_15, 0.0).passed is False
    assert documented_run_check(K16_FIGURE_15, -0.05).passed is False


def test_k16_figure_15_gait_is_a_serpenoid_gait_of_the_case():
    """K16 p. 58, Fig. 15: eel-like, 40 deg, 120 deg/s, 40 deg; the bound is its axis top."""
    run = K16_FIGURE_15
    assert run.waveform in WAVEFORMS
    assert (run.alpha_deg, run.omega_deg, run.delta_deg, run.speed_bound) == \
        (40.0, 120.0, 40.0, 0.16)


def test_skin_friction_changes_only_the_c_f_terms():
    problem = load_problem(VALIDATION / "mamba_eel_like.yaml")
    fields = ("linear_drag_axial", "quadratic_drag_axial", "moment_linear", "moment_quadratic")
    same = with_skin_friction(problem, MAMBA["C_f"]).robot     # K15's C_f: the robot file's
    for link, ref in zip([same.head, *same.body], [problem.robot.head, *problem.robot.body]):
        for name in fields:                                  # the file rounds to 6 digits
            assert getattr(link, name) == pytest.approx(getattr(ref, name), rel=1e-5)
    tenfold = with_skin_friction(problem, 10 * MAMBA["C_f"]).robot
    for link, ref in zip([tenfold.head, *tenfold.body], [same.head, *same.body]):
        for name in fields:                                  # c_t, lambda_2, lambda_3 ~ C_f
            assert getattr(link, name) == pytest.approx(10 * getattr(ref, name), rel=1e-12)
        for name in ("linear_drag_normal", "quadratic_drag_normal", "added_inertia", "span"):
            assert getattr(link, name) == getattr(ref, name)


# --------------------------------------------------------------------------- Lighthill
def test_lighthill_thrust_is_the_mean_at_the_trailing_edge():
    """The closed form against the mean of 1/2 m_a (h_t^2 - U^2 h_x^2) sampled at x = L."""
    case = TowedWave()
    t = np.linspace(0, 1 / case.frequency, 400, endpoint=False)
    L, k, w = case.length, case.k, case.omega
    slope = (case.amplitude_tail - case.amplitude_head) / L
    h_t = -case.amplitude_tail * w * np.cos(k * L - w * t)
    h_x = slope * np.sin(k * L - w * t) + case.amplitude_tail * k * np.cos(k * L - w * t)
    direct = 0.5 * case.added_mass_per_length * np.mean(h_t ** 2 - case.speed ** 2 * h_x ** 2)
    assert lighthill_thrust(case) == pytest.approx(direct, rel=1e-12)
    assert lighthill_thrust(case) > 0                        # the wave outruns the body


def test_the_towed_chain_converges_to_lighthill_and_the_other_forms_to_theirs():
    case = TowedWave()
    T = lighthill_thrust(case)
    errors = []
    for n in (4, 8, 16):
        errors.append(mean_fluid_force(case, n, "lighthill") / T - 1)
        assert abs(mean_fluid_force(case, n, "strip")) <= STRIP_ZERO * T
        assert mean_fluid_force(case, n, "morison") == pytest.approx(morison_thrust(case),
                                                                    rel=1e-3)
    # first order: each halving of the links halves the error, near the leading estimate
    assert errors[0] > errors[1] > errors[2] > 0
    assert errors[1] / errors[2] == pytest.approx(2.0, rel=0.25)
    assert errors[2] == pytest.approx(first_order_error(case, 16), rel=0.3)


def test_a_wave_slower_than_the_body_gives_drag():
    case = TowedWave(speed=0.8)                              # wave speed 0.5 m/s < U
    assert lighthill_thrust(case) < 0
    assert mean_fluid_force(case, 8, "lighthill") < 0


def test_lighthill_checks_on_synthetic_numbers():
    case = TowedWave()
    T = lighthill_thrust(case)

    def rows(errors, strip=0.0, morison=1.0):
        return [ConvergenceRow(n, 0.0, {"lighthill": T * (1 + e), "strip": strip,
                                        "morison": morison * morison_thrust(case)})
                for n, e in zip((8, 16, 32), errors)]

    good = lighthill_checks(case, rows([0.06, 0.03, 0.015]))
    assert all(c.passed for c in good)
    bad = lighthill_checks(case, rows([0.06, 0.07, 0.05], strip=1e-3 * T, morison=1.01))
    assert [c.passed for c in bad] == [False] * 5


# --------------------------------------------------------------------------- the report
@pytest.mark.slow
def test_a_reduced_report_is_written_with_its_verdicts(tmp_path):
    config = ValidationConfig.shipped(ROOT / "problems")
    config = ValidationConfig(config.problems, link_counts=(4, 8), sensitivity=False)
    result = run(config)
    files = write_report(result, tmp_path)
    assert all(f.is_file() for f in files)
    text = (tmp_path / "REPORT.md").read_text()
    assert "0.1275" in text and "Lighthill" in text
    assert len(result.checks) == 4 + 1 + 5                 # two gaits, K16 Fig. 15, Lighthill
    # K16 Fig. 15's eel-like gait has alpha 40 deg against the estimate's 30, omega and delta
    # the same: a larger tail amplitude, a faster swimmer
    assert result.data["mamba_documented"]["speed"] > result.data["mamba"]["eel_like"]["speed"]
    assert "K16 Fig. 15" in text
    speeds = {c: e["speed"] for c, e in result.data["mamba"].items()}
    assert 0 < speeds["eel_like"] < speeds["lateral_undulation"]


def test_report_names_its_reports(capsys):
    assert main(["report", "nonsense", "--quiet"]) == 2
    assert "known: paper, validation" in error_line(capsys)


def test_report_validation_needs_the_shipped_problems(tmp_path, capsys):
    assert main(["report", "validation", "--problems", str(tmp_path), "--out",
                 str(tmp_path / "out"), "--quiet"]) == 2
    assert "mamba_lateral_undulation.yaml: file not found" in error_line(capsys)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("path", sorted(VALIDATION.glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_validation_problem_simulates(path, tmp_path):
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 0
    assert (out / "summary.json").stat().st_size > 0
