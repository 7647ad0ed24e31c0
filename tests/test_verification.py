"""The verification cannot be fooled: each gating criterion refuses a result just past its
tolerance and names it; the two cases that were verified but wrong (a joint that does not
relay the CPG's coupling, an orbit turned by pi that swims tail first) are refused; and the
case that was refused but right (the CI smoke optimum at K = 20, still creeping when its
speed was steady) is judged on the limit its run from rest approaches (task L).

The criteria are tested as pure functions on synthetic numbers (fast); the two cases run the
optimiser on the shipped robot with every CPG parameter fixed, so the NLP only solves for the
periodic orbit of the given gait (the shipped robot's compiled interval, warm in the cache).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from gaitopt.calibrate.run import (CalibrationResult, calibration_settle_rule,
                                  from_rest_figures)
from gaitopt.spec.calibrate import CalVerification
from gaitopt.fromrest import (PHASE_KICK, Criterion, SettleRule, aligned_orbit_difference,
                              creep_bound, cycle_distance, cycle_speeds, failures,
                              heading_error, is_steady, phase_lock_error, relative_changes,
                              row_scales)
from gaitopt.model.cpg import n_states, state_slices
from gaitopt.metrics import plausibility_warnings, servo_usage, stride_figures
from gaitopt.optimize.driver import build_nlp, run
from gaitopt.spec.optimize import Verification
from gaitopt.optimize.verify import HEADING, gating_criteria, verify
from gaitopt.shooting import BODY

from .conftest import make_problem

# The documented tolerances (spec.py): a default loosened in the code fails here first.
DOCUMENTED = {"node_state": 1e-3, "objective": 5e-3, "constraint": 1e-3, "steady": 1e-3,
              "settled_speed": 5e-3, "orbit": 2e-2, "phase_lock": 0.05, "remainder": 0.1}

# a result that passes every criterion with margin (values well inside the tolerances)
PASSING = {"max_node_deviation_scaled": 1e-5, "objective_rel_error": 1e-6,
           "speed_rel_error": 1e-6, "max_limit_violation_rel": 0.0,
           "min_speed_shortfall_rel": 0.0, "orbit_heading_error": 1e-4,
           "settled_steady": 1.0, "settled_forward_speed": 0.5,
           "settled_speed_rel_difference": 1e-4, "settled_orbit_deviation_bound": 1e-3,
           "phase_lock_error_bound": 1e-3, "start_limit_violation_rel": 0.0}

# each criterion: the figure, its bound, and a value just past it
MAX_BOUNDS = {"max_node_deviation_scaled": DOCUMENTED["node_state"],
              "objective_rel_error": DOCUMENTED["objective"],
              "speed_rel_error": DOCUMENTED["objective"],
              "max_limit_violation_rel": DOCUMENTED["constraint"],
              "min_speed_shortfall_rel": DOCUMENTED["constraint"],
              "orbit_heading_error": math.pi / 2,
              "settled_speed_rel_difference": DOCUMENTED["settled_speed"],
              "settled_orbit_deviation_bound": DOCUMENTED["orbit"],
              "phase_lock_error_bound": DOCUMENTED["phase_lock"],
              "start_limit_violation_rel": DOCUMENTED["constraint"]}


def test_documented_tolerances_are_the_defaults():
    V = Verification()
    assert {k: getattr(V, k) for k in DOCUMENTED} == DOCUMENTED
    assert HEADING == pytest.approx(math.pi / 2)


def test_a_passing_result_passes_every_criterion():
    crit = gating_criteria(PASSING, Verification(), "within_limits")
    assert {c.name for c in crit} == set(PASSING)
    assert failures(crit) == []


@pytest.mark.parametrize("name", sorted(MAX_BOUNDS))
def test_each_upper_bounded_criterion_refuses_a_value_just_past_its_tolerance(name):
    bound = MAX_BOUNDS[name]
    inside = dict(PASSING, **{name: bound * (1 - 1e-6)})
    assert failures(gating_criteria(inside, Verification(), "within_limits")) == []
    past = dict(PASSING, **{name: bound * (1 + 1e-6)})
    failed = failures(gating_criteria(past, Verification(), "within_limits"))
    assert len(failed) == 1 and failed[0].startswith(name + " = "), failed


@pytest.mark.parametrize("name, value", [("settled_forward_speed", -1e-6),
                                         ("settled_forward_speed", 0.0),
                                         ("settled_steady", 0.0),
                                         ("phase_lock_error_bound", math.nan)])
def test_heading_steadiness_and_nan_are_refused(name, value):
    failed = failures(gating_criteria(dict(PASSING, **{name: value}), Verification()))
    assert len(failed) == 1 and failed[0].startswith(name + " = "), failed


def test_start_limits_gate_only_with_startup_within_limits():
    over = dict(PASSING, start_limit_violation_rel=0.1)
    assert failures(gating_criteria(over, Verification(), "free")) == []
    assert failures(gating_criteria(over, Verification(), "within_limits"))[0].startswith(
        "start_limit_violation_rel")


def test_without_a_run_from_rest_only_the_orbit_criteria_apply():
    orbit_only = {k: PASSING[k] for k in ("max_node_deviation_scaled", "objective_rel_error",
                                          "speed_rel_error", "max_limit_violation_rel",
                                          "min_speed_shortfall_rel")}
    assert len(gating_criteria(orbit_only, Verification())) == 5


def test_criterion_senses():
    assert Criterion("a", 1.0, 1.0).passed and not Criterion("a", 1.0, 1.0, "min").passed
    assert not Criterion("a", math.nan, 1.0).passed
    assert not Criterion("a", math.nan, 1.0, "min").passed


# --------------------------------------------------------------------------- pure helpers
def test_steadiness_needs_three_cycles_below_the_tolerance():
    # a speed approaching 1 m/s geometrically, halving its gap every cycle
    speeds = 1 - 0.5 ** np.arange(1, 20)
    changes = relative_changes(speeds)
    first = int(np.argmax(changes < 1e-3))          # first cycle below 0.1 %
    assert not is_steady(speeds[: first + 3], 1e-3, 3)   # two such cycles only
    assert is_steady(speeds[: first + 4], 1e-3, 3)
    assert not is_steady(speeds[:3], 1e-3, 3)


def test_cycle_speeds_of_a_steady_drift():
    t = np.linspace(0, 4, 4 * 16 + 1)
    X, Z = 0.3 * t + 0.01 * np.sin(2 * math.pi * t), 0.4 * t
    assert cycle_speeds(X, Z, 16, 1.0) == pytest.approx(np.full(4, 0.5))


def test_heading_error_of_a_pi_turned_orbit_is_pi():
    assert heading_error(math.pi, 0.0) == pytest.approx(math.pi)
    assert heading_error(-3.0, 0.0) == pytest.approx(3.0)
    assert heading_error(0.1 + 2 * math.pi, 0.0) == pytest.approx(0.1)
    assert heading_error(math.pi / 2 + 1e-3, 0.0) > HEADING


def test_phase_lock_compares_differences_not_absolute_phases():
    ref = np.array([0.0, -1.1, -2.2, -3.3])
    assert phase_lock_error(ref + 7.0, ref) == pytest.approx(0.0, abs=1e-12)
    assert phase_lock_error(ref + 2 * math.pi * np.array([0, 1, -2, 3]), ref) \
        == pytest.approx(0.0, abs=1e-9)
    kicked = ref + np.array([0, 0, PHASE_KICK, PHASE_KICK])
    assert phase_lock_error(kicked, ref) == pytest.approx(PHASE_KICK)


def test_phase_alignment_removes_a_phase_shift():
    nu = 2.0
    t_orbit = np.linspace(0, 1 / nu, 401)
    orbit = np.sin(2 * math.pi * nu * t_orbit)
    # a run 29/400 of a cycle ahead of the orbit's clock, and its phase says so
    shift = 29 / 400 / nu
    t_run = np.linspace(3.0, 3.5, 101)
    run_values = np.sin(2 * math.pi * nu * (t_run + shift))
    phase_end = 0.3 + 2 * math.pi * nu * (t_run[-1] + shift)
    aligned = aligned_orbit_difference(t_orbit, orbit, 0.3, nu, run_values, t_run, phase_end)
    assert aligned[0] < 1e-4                        # interpolation error only
    unaligned = np.max(np.abs(run_values - np.sin(2 * math.pi * nu * t_run)))
    assert unaligned > 0.4


# --------------------------------------------------------------------------- the creep bound
def test_creep_bound_of_a_geometric_approach_bounds_the_distance_to_the_limit():
    """x_c = L + A q^c: the step d_c = A q^(c-1) (1 - q), the last cycle's distance to the
    limit A q^c = d_c q / (1 - q) exactly. Two modes (q = 0.3 and the smoke optimum's 0.72):
    while the fast one still decays the ratio of the steps underestimates the slow factor,
    but after the first test (settle's min_cycles = 10) the bound is within 1 % (fast mode
    of the same sign: from below) to 8 % (opposite sign: from above) of the true distance."""
    q, A = 0.72, 0.5
    x = 3.0 + A * q ** np.arange(30)
    d = np.abs(np.diff(x))
    assert creep_bound(d, 3, 300) == pytest.approx(abs(x[-1] - 3.0), rel=1e-9)
    c = np.arange(11)
    for sign, low, high in ((1, 0.99, 1.0), (-1, 1.0, 1.08)):
        x = 3.0 + 0.5 * 0.3 ** c + sign * 0.2 * 0.72 ** c
        ratio = creep_bound(np.abs(np.diff(x)), 3, 300) / abs(x[-1] - 3.0)
        assert low <= ratio <= high, (sign, ratio)


def test_creep_bound_without_convergence_is_the_linear_drift_over_the_cap():
    drifting = np.full(10, 1e-3)                 # q = 1: a steady drift of 1e-3 per cycle
    assert creep_bound(drifting, 3, 300) == pytest.approx(0.3)
    growing = 1e-3 * 1.1 ** np.arange(10)
    assert creep_bound(growing, 3, 300) == pytest.approx(growing[-1] * 300)
    assert creep_bound(np.zeros(5), 3, 300) == 0.0           # exactly periodic
    assert creep_bound(np.array([0.1, 0.05, 0.02]), 3, 300) == math.inf   # too few cycles
    assert creep_bound(np.array([0.1, 0.05, math.nan, 0.01]), 3, 300) == math.inf


def test_the_speed_row_is_scaled_by_at_least_a_share_of_the_mean_speed():
    """|v| = 0.64 +- 0.02 m/s (span 0.04, the CI smoke optimum's), dTheta +-3.77 rad/s: the
    speed's scale is 0.25 x 0.64 = 0.16 m/s, the pitch rate's its span; a fast-varying |v|
    keeps its span."""
    t = np.linspace(0, 1, 65)
    rows = np.vstack([0.64 + 0.02 * np.sin(2 * math.pi * t), 3.77 * np.cos(2 * math.pi * t)])
    assert row_scales(rows, 0.25) == pytest.approx([0.16, 7.54], rel=1e-3)
    rows[0] = 0.3 + 0.2 * np.sin(2 * math.pi * t)
    assert row_scales(rows, 0.25)[0] == pytest.approx(0.4, rel=1e-3)


def _cycle(speed: float, pitch_rate: float, lags: np.ndarray, n: int = 65) -> np.ndarray:
    """Synthetic states of one cycle (n samples): dX = |v|, dZ = 0, dTheta a sine, the L
    phases of each joint at (its lag) + 2 pi t, R at + pi."""
    nj = lags.size
    phases, _, _ = state_slices(nj, offset=6)
    t = np.linspace(0, 1, n)
    states = np.zeros((6 + n_states(nj), n))
    states[3] = speed * (1 + 0.03 * np.sin(2 * math.pi * t))
    states[5] = pitch_rate * np.cos(2 * math.pi * t)
    th = (lags[:, None] + 2 * math.pi * t[None, :])
    states[phases] = np.repeat(th, 2, axis=0) + np.tile([[0.0], [math.pi]], (nj, 1))
    return states


def test_cycle_distance_is_in_units_of_the_tolerances():
    """|v| 0.1 % higher from one cycle to the next: 0.1 % x 0.64 / 0.16 = 0.004 of the scale,
    0.2 orbit tolerances; a joint's phase difference moved by 0.01 rad: 0.2 phase tolerances;
    the larger counts."""
    rule = SettleRule()                         # orbit 0.02, phase 0.05, speed share 0.25
    lags = np.array([0.0, -1.1, -2.2])
    a = _cycle(0.64, 3.77, lags)
    assert cycle_distance(a, a, 3, rule) == 0.0
    b = _cycle(0.64 * 1.001, 3.77, lags)
    assert cycle_distance(a, b, 3, rule) == pytest.approx(0.001 * 0.64 / 0.16 / 0.02, rel=0.05)
    c = _cycle(0.64, 3.77, lags + np.array([0.0, 0.0, 0.015]))
    assert cycle_distance(a, c, 3, rule) == pytest.approx(0.015 / 0.05, rel=1e-6)


def test_a_run_stopped_while_creeping_is_judged_on_its_limit():
    """The CI smoke optimum's numbers (task L): settled by the speed rule alone, its last
    cycle sat 0.0217 (old |v| span scale) from the orbit and still moved by 2e-3 of it per
    cycle at q = 0.72: the gate's value 0.0217 + 2e-3 x 0.72 / 0.28 is refused, not passed;
    run longer, its last cycle 0.0024 away and moving 1.2e-4 per cycle, the bound passes.
    A genuine miss (a kicked joint that never relocks: phase error 0.5 rad, not moving) is
    refused whatever the settling."""
    V = Verification()
    early = 0.0217 + creep_bound(np.array([2e-3 / 0.72 ** 3, 2e-3 / 0.72 ** 2, 2e-3 / 0.72,
                                           2e-3]), 3, 300)
    late = 0.0024 + creep_bound(1.2e-4 * 0.72 ** -np.arange(4)[::-1], 3, 300)
    stuck = 0.5 + creep_bound(np.full(4, 1e-9), 3, 300) * V.phase_lock
    for value, ok in ((early, False), (late, True)):
        crit = gating_criteria(dict(PASSING, settled_orbit_deviation_bound=value), V)
        assert (failures(crit) == []) is ok, (value, failures(crit))
    crit = gating_criteria(dict(PASSING, phase_lock_error_bound=stuck), V)
    assert failures(crit)[0].startswith("phase_lock_error_bound")


# --------------------------------------------------------------------------- the two cases
FIXED = {"frequency": {"fixed": True}, "amplitudes": {"fixed": True},
         "phase_lags": {"fixed": True}, "fin_phase": {"fixed": True}}


def _orbit_of(gait: dict, **optimize):
    """The 'optimum' of a problem whose CPG parameters are all fixed: the gait's orbit."""
    problem = make_problem("max_speed.yaml", gait=gait,
                           optimize={"variables": FIXED, "limits": {"joint_angle": 1.5},
                                     "solver": {"max_iter": 200}, **optimize})
    return run(problem)


def test_a_joint_that_does_not_relay_the_coupling_is_refused():
    """R_2 = 0: joint 2 sends no coupling (it scales with the sender's amplitude), so joints 3
    and 4 never lock to joint 1 from a perturbed start. The orbit itself is exact (node
    deviations tiny), so only the check from rest can refuse it."""
    result = _orbit_of({"frequency": 1.5, "amplitudes": [0.3, 0.0, 0.3, 0.3, 0.2]})
    assert result.solved
    ver = result.verification
    assert ver.figures["max_node_deviation_scaled"] < 1e-3
    assert not result.verified
    assert any(f.startswith("phase_lock_error") for f in ver.failures), ver.failures
    # joints 3 and 4 keep their kick of 0.5 rad; joint 1 is pulled 0.2 rad towards the kicked
    # fins (their mutual coupling, r_1 = 0.3 against r_f = 0.2): 0.3 rad, 6 tolerances
    assert ver.figures["phase_lock_error"] > 0.25
    # a genuine miss, not creep: the kicked run settled (its creep bound below a tenth of the
    # tolerance) with the lock 5 tolerances off
    assert ver.figures["phase_lock_creep_bound"] < 0.1 * DOCUMENTED["phase_lock"]


BACKWARDS = {"frequency": 1.5, "phase_lags": [-1.1, -1.1, -1.1]}   # a head-ward wave


def test_an_orbit_that_swims_tail_first_is_refused():
    """Lags reversed swim backwards. Pinned at mean pitch pi (head towards -X), the orbit
    travels +X tail first: its claimed speed is positive, but started from rest (head
    towards +X) the gait swims to -X. Only the run from rest can refuse it (the orbit meets
    its pinned pitch)."""
    result = _orbit_of(BACKWARDS, level=False, mean_pitch=math.pi)
    assert result.solved
    ver = result.verification
    assert result.solution.metrics["speed"] > 0.1
    assert not result.verified
    assert any(f.startswith("settled_forward_speed") for f in ver.failures), ver.failures
    assert ver.figures["settled_forward_speed"] < -0.1


def test_a_level_orbit_turned_by_pi_is_prevented_by_the_heading_constraint():
    """Level swimming: the backward gait's only level orbit is turned by pi (mean pitch ~pi,
    as the guess from rest rotated to travel +X); the NLP's heading constraint (mean pitch
    within pi/2 of 0) excludes it, and the result is not verified (the solver fails, or the
    orbit's heading is refused)."""
    result = _orbit_of(BACKWARDS)
    assert not result.verified
    assert not result.solved or any(f.startswith("orbit_heading_error")
                                    for f in result.verification.failures)


def test_an_optimum_still_creeping_when_its_speed_is_steady_is_judged_on_its_limit():
    """The CI smoke optimisation at K = 20 (.ci/optimize_smoke.yaml's: only the frequency
    free, from 0.5 to 2.5 Hz; it ends on the 2.5 Hz bound). Its run from rest converges at
    q = 0.72 per cycle: stopped by the speed rule alone (23 cycles), its last cycle was 0.0217
    from the orbit (|v| over its 4 cm/s span) and it failed; run 4 times as long it settles
    0.0019 from the orbit (task L's diagnosis). Now the run lasts until the creep left is
    below a tenth of the tolerances, and the gates judge the last cycle plus that bound."""
    V = Verification()
    problem = make_problem("max_speed.yaml", optimize={
        "variables": {"amplitudes": {"fixed": True}, "phase_lags": {"fixed": True},
                      "fin_phase": {"fixed": True}},
        "startup": "free", "transcription": {"intervals": 20, "substeps": 1},
        "verification": {"settle_cycles": 5}})
    result = run(problem)
    assert result.solved
    f = result.verification.figures
    assert result.verified, result.verification.failures
    assert f["settled_orbit_creep_bound"] < V.remainder * V.orbit
    assert f["phase_lock_creep_bound"] < V.remainder * V.phase_lock
    assert 0 < f["settled_orbit_creep_bound"] and 0 < f["phase_lock_creep_bound"]
    assert f["settled_orbit_deviation_bound"] == pytest.approx(
        f["settled_orbit_deviation_scaled"] + f["settled_orbit_creep_bound"], rel=1e-12)
    assert f["phase_lock_error_bound"] == pytest.approx(
        f["phase_lock_error"] + f["phase_lock_creep_bound"], rel=1e-12)
    assert f["settled_orbit_deviation_bound"] < 0.5 * V.orbit

# --------------------------------------------------------------------------- calibrate
def _calibration_result(mode_figures: dict, agreement: float):
    """A CalibrationResult of one target (speed) and one mode from synthetic numbers."""
    cal = SimpleNamespace(spec=SimpleNamespace(verification=CalVerification(), targets={}))
    fit = SimpleNamespace(quantities={"speed": 0.35})
    return CalibrationResult(cal, fit, {"dolphin": mode_figures}, {},
                             {"speed": 0.35 * (1 + agreement)}, 0.0)


CAL_PASSING = {"settled_steady": 1.0, "forward_speed": 0.35, "phase_lock_error_bound": 1e-3}


def test_calibration_documented_tolerances():
    V = CalVerification()
    assert (V.agreement, V.steady, V.phase_lock, V.remainder) == (0.01, 1e-3, 0.05, 0.1)


@pytest.mark.parametrize("figure, value, agreement, failed", [
    (None, None, 0.0, None),
    (None, None, 0.01 * (1 + 1e-4), "simulation_vs_nlp[speed]"),
    ("phase_lock_error_bound", 0.05 * (1 + 1e-6), 0.0, "phase_lock_error_bound[dolphin]"),
    ("forward_speed", -0.2, 0.0, "settled_forward_speed[dolphin]"),
    ("settled_steady", 0.0, 0.0, "settled_steady[dolphin]")])
def test_calibration_verification_refuses_each_criterion_past_its_tolerance(
        figure, value, agreement, failed):
    figures = dict(CAL_PASSING, **({figure: value} if figure else {}))
    result = _calibration_result(figures, agreement)
    if failed is None:
        assert result.verified and result.failures == []
    else:
        assert not result.verified
        assert len(result.failures) == 1 and result.failures[0].startswith(failed + " = ")


def test_calibrations_check_from_rest_gates_the_phase_lock_with_its_creep_bound():
    """The paper's gait from rest under the calibration's rule: run until the creep left is
    below a tenth of the tolerances (agreement for the motion, phase lock for the phases),
    the phase lock reported with its bound, and both well inside the tolerance."""
    V = CalVerification()
    fig = from_rest_figures(make_problem("paper_fig5.yaml"), calibration_settle_rule(V))
    assert fig["settled_steady"] == 1.0
    assert 0 < fig["phase_lock_creep_bound"] < V.remainder * V.phase_lock
    assert 0 <= fig["settled_creep_bound"] < V.remainder * V.agreement
    assert fig["phase_lock_error_bound"] == pytest.approx(
        fig["phase_lock_error"] + fig["phase_lock_creep_bound"], rel=1e-12)
    assert fig["phase_lock_error_bound"] < V.phase_lock

# --------------------------------------------------------------------------- refinement
@pytest.mark.parametrize("optimize", [
    {}, {"kind": "transient", "horizon": 1.0, "level": True,
         "transcription": {"intervals": 8, "substeps": 1}}])
def test_backoff_tightens_exactly_the_named_path_limits(optimize):
    """The refinement's back-off: the named rows go from +-1 to +-(1 - b), nothing else moves
    (a transient NLP's bounds are all integers: the tightened ones must not round to 0)."""
    nlp, _ = build_nlp(make_problem("max_speed.yaml", optimize=optimize))
    lbg, ubg = nlp.g_bounds({"tau_limit": 0.004, "envelope_limit": 0.002})
    names = np.array(nlp.g_names)
    for name, b in (("tau_limit", 0.004), ("envelope_limit", 0.002)):
        rows = names == name
        assert rows.sum() > 0
        assert np.all(lbg[rows] == -(1 - b)) and np.all(ubg[rows] == 1 - b)
    other = ~np.isin(names, ["tau_limit", "envelope_limit"])
    assert np.array_equal(lbg[other], nlp.lbg[other])
    assert np.array_equal(ubg[other], nlp.ubg[other])


# --------------------------------------------------------------------------- envelope
def test_servo_envelope_is_the_dc_servos_polygon():
    """tau_s = 2, omega_0 = 4. Driving at half speed allows half the stall torque; braking
    allows the stall torque at any speed; the box allows both at once."""
    def use(tau, dphi, model="envelope"):
        return servo_usage(np.array([tau]), np.array([dphi]), 2.0, 4.0, model)

    assert use(1.0, 2.0) == pytest.approx(1.0)             # on the torque-speed line
    assert use(-1.0, -2.0) == pytest.approx(1.0)
    assert use(1.2, 2.0) == pytest.approx(1.1)             # past it: (1.2/2 + 2/4)
    assert use(2.0, -3.0) == pytest.approx(1.0)            # braking: stall torque allowed
    assert use(0.0, 4.0) == pytest.approx(1.0) and use(2.0, 0.0) == pytest.approx(1.0)
    assert use(2.0, 4.0) == pytest.approx(2.0)             # stall torque at no-load speed
    assert use(2.0, 4.0, "box") == pytest.approx(1.0)
    with pytest.raises(ValueError):
        use(1.0, 1.0, "triangle")


def test_stride_figures_of_a_synthetic_swimmer():
    """A straight 3-point chain of length 0.7 m moving at 0.35 m/s along +X at 1 Hz, its tail
    heaving +-0.05 m: 0.5 body lengths per cycle, A = 0.1 m, St = 1 x 0.1 / 0.35."""
    t = np.linspace(0, 2, 129)
    x = 0.35 * t
    points = np.zeros((2, 3, t.size))
    points[0, 0], points[0, 1], points[0, 2] = x + 0.3, x, x - 0.4
    points[1, 2] = 0.05 * np.sin(2 * math.pi * t)
    points[1, 2, 0] = 0.0
    fig = stride_figures(points, t, 1.0, n_body=1)
    assert fig["body_length"] == pytest.approx(0.7)
    assert fig["body_lengths_per_cycle"] == pytest.approx(0.5)
    assert fig["tail_excursion"] == pytest.approx(0.1, rel=1e-3)
    assert fig["strouhal"] == pytest.approx(0.1 / 0.35, rel=1e-3)
    assert plausibility_warnings(fig) == []
    fast = dict(fig, body_lengths_per_cycle=0.64, strouhal=0.45)
    warned = plausibility_warnings(fast)
    assert len(warned) == 2 and "Taylor" in warned[1] and "0.26-0.5" in warned[0]


# --------------------------------------------------------------------------- verify()'s figures
# The gates above are tested on synthetic figures; these test that verify() computes each
# figure from the simulation and not from the claim it checks (a figure compared with itself
# passes every synthetic test). One real orbit (the paper gait at 1.5 Hz, every CPG
# parameter fixed) is re-verified with its claim, its nodes or its limits moved just past
# one tolerance; the orbit criteria need no run from rest (from_rest=False, a second each).
@pytest.fixture(scope="module")
def paper_orbit():
    result = _orbit_of({"frequency": 1.5})
    assert result.verified, result.verification.failures
    nlp, x_rest = build_nlp(result.problem)
    return result, nlp, x_rest


def _reverify(paper_orbit, nlp=None, from_rest=False, **changes):
    result, own_nlp, x_rest = paper_orbit
    sol = dataclasses.replace(result.solution, **changes)
    return verify(nlp or own_nlp, sol, x_rest, tuple(result.problem.robot.joint_names()),
                  from_rest=from_rest)


def _failed(ver) -> set[str]:
    return {f.split(" = ")[0] for f in ver.failures}


def test_the_unperturbed_orbit_passes_the_orbit_criteria(paper_orbit):
    ver = _reverify(paper_orbit)
    assert ver.verified, ver.failures
    # the margins the perturbations below rely on: each figure well inside its tolerance
    assert ver.figures["speed_rel_error"] < 0.1 * DOCUMENTED["objective"]
    assert ver.figures["max_node_deviation_scaled"] < 0.3 * DOCUMENTED["node_state"]


def test_a_periodic_optimum_not_run_from_rest_says_so_beside_verified(paper_orbit):
    """settle_cycles: 0 turns the runs from rest off: the summary and report then name
    what was not checked beside "verified" (MODEL.md section 7: an orbit the robot does not
    reach is no optimum). Before, max_speed.yaml with a free angle of attack, refused by
    those runs (settled speed 6.9 % off), read "Verified: True" with no word of them."""
    from gaitopt.optimize.verify import NOT_FROM_REST
    from gaitopt.report.optimization import report_markdown

    result, nlp, x_rest = paper_orbit
    assert nlp.spec.verification.settle_cycles > 0
    checked = _reverify(paper_orbit)            # the refinement's look: a run follows
    assert checked.skipped == () and checked.to_dict()["skipped"] == []
    off = copy.copy(nlp)
    off.spec = nlp.spec.model_copy(update={"verification": nlp.spec.verification.model_copy(
        update={"settle_cycles": 0})})
    ver = _reverify(paper_orbit, nlp=off)
    assert ver.verified and ver.skipped == (NOT_FROM_REST,)
    summary = {**result.summary(), "verification": ver.to_dict()}
    report = report_markdown(summary, "orbit", race=False)
    assert "Verified: **True**." in report and f"**Not checked:** {NOT_FROM_REST}." in report


def test_a_transient_optimum_says_its_limits_hold_over_the_horizon_only():
    """A transient optimum is verified over its horizon; the CPG runs its gait on, and the
    robot, still accelerating, exceeded its servo envelope after it (max_speed_from_rest run
    on to 30 s: 1.007 of it; a reactive 3-link robot's fastest 3 s start: 1.057; both
    'verified' with no word of it). It is now said beside verified, as a periodic orbit not
    run from rest is: verify() of a transient result (its CPG fixed, a 1 s horizon of 16
    intervals: a cheap NLP) names BEYOND_HORIZON among the checks not made."""
    from gaitopt.optimize.verify import BEYOND_HORIZON, NOT_FROM_REST, not_checked
    result = _orbit_of({"frequency": 1.5}, kind="transient", horizon=1.0, final_window=0.5,
                       transcription={"intervals": 16, "substeps": 2})
    assert result.solved
    assert result.verification.skipped == (BEYOND_HORIZON,)
    assert result.verification.to_dict()["skipped"] == [BEYOND_HORIZON]
    # whatever the from-rest settings, since a transient starts from rest
    assert not_checked(False, 10, "free", 0.3, 0.01) == (BEYOND_HORIZON,)
    assert not_checked(True, 0, "within_limits", 0.0, 0.01) == (NOT_FROM_REST,)
    assert not_checked(True, 10, "within_limits", 0.0, 0.01) == ()


def test_a_free_start_over_the_limits_is_said_beside_verified():
    """startup: free reports the start's peaks without gating them: max_speed_reactive.yaml's
    run from rest used 1.30 of its servo envelope (fish mode, a reactive robot: 1.19) and the
    report read "Verified: True" with the figure in a row of the table only. Beyond the
    constraint tolerance it is named among the checks not made; within_limits gates it."""
    from gaitopt.optimize.verify import not_checked
    said = not_checked(True, 10, "free", 0.303, 0.01)
    assert len(said) == 1 and "exceeds them by 30.3%" in said[0] and "startup: free" in said[0]
    assert not_checked(True, 10, "free", 0.005, 0.01) == ()        # within the tolerance
    assert not_checked(True, 10, "within_limits", 0.303, 0.01) == ()   # gated instead


def test_a_grid_criterion_that_fails_says_to_refine_the_grid():
    """min_peak_moment at 40 intervals was refused (objective_rel_error 1.2 %, bound 0.5 %)
    with no word that it is the grid's error: at 80 intervals it is verified (gaitopt
    optimize, the shipped problem with intervals 40 / 80). A failed grid criterion now names
    the grid and a doubled one; a run from rest that fails does not (more intervals do not
    change the gait's settling), nor does a grid already at the limit suggest doubling it."""
    from gaitopt.limits import MAX_NLP_STEPS
    from gaitopt.optimize.verify import GRID_CRITERIA, grid_hint
    from gaitopt.spec.optimize import Transcription
    grid = Transcription(intervals=40, substeps=1)
    off = Criterion("objective_rel_error", 0.0122, 0.005)
    hint = grid_hint([off, Criterion("speed_rel_error", 0.001, 0.005)], grid)
    assert "objective_rel_error" in hint and "speed_rel_error" not in hint
    assert "40 intervals x 1 RK4 substeps" in hint and "intervals (e.g. 80)" in hint
    assert grid_hint([Criterion("objective_rel_error", 0.004, 0.005)], grid) == ""
    from_rest = Criterion("settled_speed_rel_difference", 0.07, 0.005)
    assert from_rest.name not in GRID_CRITERIA and grid_hint([from_rest], grid) == ""
    full = Transcription(intervals=2000, substeps=MAX_NLP_STEPS // 2000)
    assert f"near its limit of {MAX_NLP_STEPS:,}" in grid_hint([off], full)
    assert "substeps (e.g. 4)" in grid_hint([off], Transcription(intervals=1500, substeps=2))


def test_a_claimed_speed_off_by_more_than_the_tolerance_is_refused(paper_orbit):
    """The claim 2 tolerances above the NLP's: the speed recomputed on the orbit and the
    speed settled from rest differ from it by more than their 5e-3 (max_speed: the
    objective is the speed; the settled speed is 1.6e-3 off the NLP's, so 2 tolerances)."""
    result = paper_orbit[0]
    claimed = dict(result.solution.metrics)
    claimed["speed"] *= 1 + 2 * DOCUMENTED["objective"]
    ver = _reverify(paper_orbit, metrics=claimed, from_rest=True)
    assert _failed(ver) == {"speed_rel_error", "objective_rel_error",
                            "settled_speed_rel_difference"}, ver.failures


def test_a_node_off_its_simulated_state_is_refused(paper_orbit):
    """One node's pitch rate moved by 2 tolerances of its scale (the pitch rate's range over
    the orbit): the simulated trajectory does not pass through it."""
    result = paper_orbit[0]
    states = result.solution.states.copy()
    row = BODY["dTheta"]
    span = np.ptp(result.verification.orbit.states[row])
    states[row, states.shape[1] // 2] += 2 * DOCUMENTED["node_state"] * span
    ver = _reverify(paper_orbit, states=states)
    assert _failed(ver) == {"max_node_deviation_scaled"}, ver.failures


def test_an_orbit_turned_by_pi_is_refused_by_its_heading(paper_orbit):
    """The whole orbit rotated by pi about the origin (Theta + pi, X, Z and their rates
    negated): a consistent orbit of the same gait, swimming tail first towards -X."""
    states = paper_orbit[0].solution.states.copy()
    states[BODY["Theta"]] += math.pi
    for name in ("X", "Z", "dX", "dZ"):
        states[BODY[name]] *= -1
    ver = _reverify(paper_orbit, states=states)
    assert "orbit_heading_error" in _failed(ver), ver.failures
    assert ver.figures["orbit_heading_error"] == pytest.approx(math.pi, abs=0.05)


def _limits_scaled(paper_orbit, factor: float):
    """The orbit's NLP with tau_s and omega_0 at k times the orbit's peak |tau| and |dphi|,
    k chosen so that its peak use of the envelope is ``factor``: with T, W those peaks,
    c = max |tau / T + dphi / W| over the orbit (1 <= c <= 2) and the use is c / k."""
    result, nlp, _ = paper_orbit
    out = result.verification.orbit.outputs
    T, W = np.max(np.abs(out["tau"])), np.max(np.abs(out["dphi"]))
    c = np.max(np.abs(out["tau"] / T + out["dphi"] / W))
    k = c / factor
    scaled = copy.copy(nlp)
    scaled.limits = dataclasses.replace(nlp.limits, torque=k * T, joint_speed=k * W)
    return scaled, c


def test_the_servo_envelope_exceeded_between_the_nodes_is_refused(paper_orbit):
    """Limits set so that the orbit uses 1 + 3 tolerances of the envelope on its
    torque-speed line, torque and speed each below their box limit (the paper gait drives
    with torque and speed of one sign for part of the cycle: c > 1.1), so a verification
    that checked the box alone would pass it."""
    over = 1 + 3 * DOCUMENTED["constraint"]
    scaled, c = _limits_scaled(paper_orbit, over)
    assert c > 1.1
    ver = _reverify(paper_orbit, nlp=scaled)
    assert _failed(ver) == {"max_limit_violation_rel"}, ver.failures
    assert ver.figures["max_limit_violation_rel"] == pytest.approx(3e-3, rel=1e-6)
    assert ver.figures["peak_torque_over_limit"] < 1
    assert ver.figures["peak_joint_speed_over_limit"] < 1
    inside = _reverify(paper_orbit, nlp=_limits_scaled(paper_orbit, 1 + 0.5e-3)[0])
    assert inside.verified, inside.failures
