"""gaitopt/metrics.py: each figure of merit on a synthetic run with known values, its NLP term
against its value on a run, and the objectives and target quantities that name them.

The synthetic run is a trigonometric polynomial sampled uniformly over whole cycles, with
enough samples per cycle (n > 2 x its degree): the trapezoidal rule is then exact for it up
to rounding, and so are the window's end-point differences, so the expected values hold to
a relative 1e-12 (a few hundred roundings of ~1e-16).
"""

from __future__ import annotations

import math
import warnings
import typing

import casadi as ca
import numpy as np
import pytest

from gaitopt.calibrate import QUANTITIES
from gaitopt.calibrate.nlp import QUANTITY_METRIC, quantity_value
from gaitopt.metrics import METRICS, OBJECTIVES, NLPWindow, Samples, evaluate, servo_energy
from gaitopt.spec.optimize import Objective

NU, CYCLES, PER_CYCLE = 1.5, 3, 40          # Hz, whole cycles, samples per cycle
U, W, PITCH0, PITCH_RATE = 0.4, -0.05, 0.1, 0.02   # m/s, m/s, rad, rad/s
A_M, X_WOBBLE = 0.8, 0.01                   # N*m, m
TAU, OMEGA, ANGLE = np.array([0.3, 0.5]), np.array([4.0, 2.0]), np.array([0.2, 0.6])
NET_POWER = 0.25                            # W
MASS, G = 4.0, 9.81
REL = 1e-12


class _Run:
    """What a SimulationResult offers to the metrics: time, named outputs, work, frequency."""

    def __init__(self):
        n = CYCLES * PER_CYCLE
        self.time = np.arange(n + 1) / (NU * PER_CYCLE)
        t = self.time
        wave = np.cos(2 * math.pi * NU * t)
        self.frequency = NU
        self.work = NET_POWER * t
        self.outputs = {
            "X": (U * t + X_WOBBLE * np.sin(2 * math.pi * NU * t))[None, :],
            "Z": (W * t)[None, :],
            "Theta": (PITCH0 + PITCH_RATE * t)[None, :],
            "M_Theta": (A_M * np.sin(2 * math.pi * NU * t))[None, :],
            "tau": TAU[:, None] * wave, "dphi": OMEGA[:, None] * wave,
            "phi": ANGLE[:, None] * np.sin(2 * math.pi * NU * t),
            "joint_power": (TAU * OMEGA)[:, None] * wave ** 2,
        }


def _value(name: str, samples: Samples) -> float:
    return METRICS[name].value(samples)


def test_each_metric_has_its_value_on_a_synthetic_run():
    run = _Run()
    s = Samples.of(run, total_mass=MASS, gravity=G)
    T = CYCLES / NU
    # int sum_j tau_j omega_j cos^2 = sum_j tau_j omega_j T / 2 over whole cycles
    energy = float(np.sum(TAU * OMEGA)) * T / 2
    expected = {
        "speed": U, "vertical_speed": W, "resultant_speed": math.hypot(U, W),
        "pitch_rate": PITCH_RATE, "mean_pitch": PITCH0 + PITCH_RATE * T / 2,
        "peak_moment": A_M,                       # sampled at t = 1/(4 nu): 40 per cycle
        "rms_moment": A_M / math.sqrt(2),
        "peak_servo_torque": float(np.max(TAU)), "peak_joint_speed": float(np.max(OMEGA)),
        "peak_joint_angle": float(np.max(ANGLE)),
        "energy_per_distance": energy / (U * T), "energy_per_cycle": energy / CYCLES,
        "cost_of_transport": energy / (MASS * G * U * T),
        "mean_joint_power": NET_POWER, "net_work_per_cycle": NET_POWER / NU,
        "net_work_per_distance": NET_POWER / U, "frequency": NU,
    }
    assert set(expected) == set(METRICS)          # every metric is pinned here
    for name, value in expected.items():
        assert _value(name, s) == pytest.approx(value, rel=REL, abs=1e-14), name


def test_a_window_selects_its_samples():
    """Over the last cycle only: the speed is still U (whole cycle), the mean pitch moves to
    the last cycle's centre, the net work per cycle stays P / nu."""
    run = _Run()
    last = Samples.of(run, slice(-PER_CYCLE - 1, None))
    T = CYCLES / NU
    assert last.duration == pytest.approx(1 / NU, rel=REL)
    assert _value("speed", last) == pytest.approx(U, rel=REL)
    assert _value("mean_pitch", last) == pytest.approx(
        PITCH0 + PITCH_RATE * (T - 0.5 / NU), rel=REL)
    assert _value("net_work_per_cycle", last) == pytest.approx(NET_POWER / NU, rel=REL)


def test_power_smoothing_raises_the_energy_by_at_most_eps_per_joint():
    """sqrt(P^2 + eps^2) lies in [|P|, |P| + eps]: the smoothed energy exceeds the plain one
    by at most eps x joints x duration, and by more than nothing."""
    run = _Run()
    plain = servo_energy(Samples.of(run))
    eps = 1e-3
    smooth = servo_energy(Samples.of(run, power_smoothing=eps))
    T = CYCLES / NU
    assert 0 < smooth - plain <= eps * TAU.size * T * (1 + 1e-12)


def test_undefined_ratios_are_flagged_not_divided_by_zero():
    """A resting run (no distance, nu = 0): per-distance figures are inf or NaN, per-cycle
    servo energy NaN, the net work per cycle 0 (a resting gait does no work)."""
    run = _Run()
    run.frequency = 0.0
    run.outputs["X"] = np.zeros_like(run.outputs["X"])
    s = Samples.of(run, total_mass=MASS, gravity=G)
    assert _value("energy_per_distance", s) == math.inf
    assert math.isnan(_value("cost_of_transport", s))
    assert math.isnan(_value("energy_per_cycle", s))
    assert math.isnan(_value("net_work_per_distance", s))
    assert _value("net_work_per_cycle", s) == 0.0


def test_cost_of_transport_without_weight_is_undefined_without_a_warning():
    """A robot file may set gravity 0 (or a mode may carry no weight): E / (m g d) is then
    undefined, NaN, computed without dividing by zero (a RuntimeWarning, which the command
    line prints on stderr)."""
    s = Samples.of(_Run(), total_mass=MASS, gravity=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert math.isnan(_value("cost_of_transport", s))


def test_nlp_terms_equal_the_run_values_on_the_same_quantities():
    """The NLP's term of each metric, fed the run's own distance, duration, energy and moment
    integrals, gives the metric's value on the run (to the trapezoid-vs-exact rounding)."""
    run = _Run()
    s = Samples.of(run)
    M = s["M_Theta"]
    window = NLPWindow(distance=s.change("X"), duration=s.duration, frequency=NU,
                       energy=servo_energy(s), moment_sq=np.trapezoid(M * M, s.time),
                       moment=ca.DM(M))
    with_terms = [m for m in METRICS.values() if m.nlp is not None]
    assert {m.name for m in with_terms} == {"speed", "peak_moment", "rms_moment",
                                            "energy_per_distance", "energy_per_cycle"}
    for metric in with_terms:
        assert float(metric.nlp(window)) == pytest.approx(metric.value(s), rel=REL), metric.name


def test_a_peak_is_optimised_through_its_stand_in():
    window = NLPWindow(distance=1.0, duration=2.0, frequency=NU, peak=3.0)
    assert METRICS["peak_moment"].nlp_term(window) == 3.0
    assert METRICS["speed"].nlp_term(window) == 0.5
    with pytest.raises(ValueError, match="stand-in"):
        METRICS["peak_moment"].nlp_term(NLPWindow(distance=1.0, duration=2.0, frequency=NU))
    with pytest.raises(ValueError, match="no NLP term"):
        METRICS["mean_pitch"].nlp_term(window)


def test_objectives_are_the_problem_files_names_each_a_metric_with_a_sense():
    assert set(OBJECTIVES) == set(typing.get_args(Objective))
    window = NLPWindow(distance=1.0, duration=2.0, frequency=NU, energy=4.0, moment_sq=8.0,
                       peak=3.0)
    assert OBJECTIVES["max_speed"].term(window) == -0.5           # maximised: minus speed
    assert OBJECTIVES["min_peak_moment"].term(window) == 3.0
    assert float(OBJECTIVES["min_rms_moment"].term(window)) == pytest.approx(2.0, rel=REL)
    assert OBJECTIVES["min_energy_per_distance"].term(window) == 4.0
    ref = {"speed": -0.2, "peak_moment": 0.0}
    assert OBJECTIVES["max_speed"].normaliser(ref) == 0.2          # a magnitude
    assert OBJECTIVES["min_peak_moment"].normaliser(ref) == 1e-9   # floored


def test_evaluate_keeps_the_output_keys():
    s = Samples.of(_Run())
    out = evaluate({"forward_speed": "speed", "frequency": "frequency"}, s)
    assert list(out) == ["forward_speed", "frequency"]
    assert out["forward_speed"] == pytest.approx(U, rel=REL)


def test_calibration_targets_name_metrics_and_a_two_mode_target_is_a_ratio():
    assert set(QUANTITY_METRIC) == set(QUANTITIES)
    assert all(metric in METRICS for metric in QUANTITY_METRIC.values())
    per_mode = {"dolphin": {"speed": 0.36, "peak_moment": 1.1},
                "fish": {"speed": 0.3, "peak_moment": 0.9}}
    assert quantity_value("speed_ratio_dolphin_fish", "fish", per_mode) == 0.36 / 0.3
    assert quantity_value("speed", "fish", per_mode) == 0.3            # the problem's mode
    assert quantity_value("dolphin_peak_moment", "fish", per_mode) == 1.1
