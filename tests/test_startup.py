"""The start-up's bisection (gaitopt.optimize.startup): the chosen convergence rate against a
plain bisection from a lower end simulated first, on synthetic start violations (a pure
function of the rate stands in for the run from rest)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from gaitopt.optimize import startup
from gaitopt.optimize.driver import build_nlp

from .conftest import make_problem


@dataclass(frozen=True)
class Solution:
    p: np.ndarray


def plain_bisection(a0: float, passes) -> float | None:
    """The mechanism as first written: the lower end simulated first, then BISECTIONS
    halvings on log a; None if the lower end fails."""
    lo, hi = math.log(a0 * startup.SLOWEST), math.log(a0)
    if not passes(math.exp(lo)):
        return None
    for _ in range(startup.BISECTIONS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if passes(math.exp(mid)) else (lo, mid)
    return math.exp(lo)


@pytest.fixture(scope="module")
def nlp():
    return build_nlp(make_problem("max_speed.yaml"))[0]


@pytest.mark.parametrize("threshold", [15.0, 3.3, 1.0, 0.4, 0.1])
def test_the_bisection_chooses_what_a_plain_bisection_chooses(nlp, threshold, monkeypatch):
    """A start passes below a threshold rate (monotone, as the mechanism assumes): the
    chosen rate, whether it is within the limits, and which run is handed on to the
    verification (the one at the chosen rate) agree with the plain bisection; the slowest
    rise is simulated only when no rate inside passes (threshold below every midpoint)."""
    tol = nlp.spec.verification.constraint
    simulated = []

    def fake_run(nlp_, p, x_rest):
        rate = float(nlp_.model.layout.unpack(p)["convergence_rate"][0])
        simulated.append(rate)
        return (0.0 if rate <= threshold else 0.1 + tol), ("run", rate)

    monkeypatch.setattr(startup, "start_run", fake_run)
    sol = Solution(nlp.p_ref)
    a0 = float(nlp.model.layout.unpack(nlp.p_ref)["convergence_rate"][0])
    new, chosen, run = startup.start_within_limits(nlp, sol, np.zeros(1))
    expected = plain_bisection(a0, lambda a: a <= threshold)
    rate = float(nlp.model.layout.unpack(new.p)["convergence_rate"][0])
    assert run == ("run", rate) and chosen.runs == len(simulated)
    slowest = a0 * startup.SLOWEST
    if expected is None:                                 # even the slowest rise fails
        assert not chosen.within and rate == pytest.approx(slowest)
    else:
        assert chosen.within and rate == pytest.approx(expected, rel=1e-12)
    inside_passed = any(a <= threshold for a in simulated if a > slowest * (1 + 1e-9))
    ran_slowest = any(math.isclose(a, slowest, rel_tol=1e-12) for a in simulated)
    assert ran_slowest == (not inside_passed)


def test_one_simulator_per_model_and_settings_with_a_bounded_cache(nlp):
    """shared_simulator returns the same simulator for the same model and settings (another
    for other settings), and it keeps at most CHUNK_FUNCTIONS integrators however many
    output grids it meets (every new frequency is one), the newest among them; the states
    after a grid's integrator was dropped are those of a fresh simulator (the same run)."""
    from gaitopt import simulate as sim

    a = sim.shared_simulator(nlp.model, "cvodes", rtol=1e-6, atol=1e-8)
    assert sim.shared_simulator(nlp.model, "cvodes", rtol=1e-6, atol=1e-8) is a
    assert sim.shared_simulator(nlp.model, "cvodes", rtol=1e-7, atol=1e-9) is not a
    x0 = np.zeros(nlp.model.n_states)
    grids = [1e-3 * (1 + k / 100) for k in range(sim.CHUNK_FUNCTIONS + 5)]
    for dt in grids:
        a.run(x0, nlp.p_ref, dt, 2)
    assert len(a._cache) == sim.CHUNK_FUNCTIONS
    assert (grids[-1], 2) in a._cache and (grids[0], 2) not in a._cache
    fresh = sim.Simulator(nlp.model, "cvodes", rtol=1e-6, atol=1e-8)
    np.testing.assert_array_equal(a.run(x0, nlp.p_ref, grids[0], 2),
                                  fresh.run(x0, nlp.p_ref, grids[0], 2))


@pytest.mark.parametrize("model", ["envelope", "box"])
def test_start_backoff_takes_the_starts_excess_out_of_the_limits(nlp, model, monkeypatch):
    """A start whose peaks exceed the servo limits by rho = 1.08 and stay within the joint
    angle: the servo rows (the envelope's too under the envelope model, not under the box)
    are tightened so that (1 - b') = (1 - b) / rho, from the back-off the solution already
    had, the joint-angle rows not at all; capped at ``most``."""
    monkeypatch.setattr(startup, "limit_ratios",
                        lambda run, limits: {"tau": 1.05, "dphi": 0.9, "phi": 0.7,
                                             "servo": 1.08})
    limited = type(nlp.limits)(nlp.limits.torque, nlp.limits.joint_speed,
                               nlp.limits.joint_angle, model)
    monkeypatch.setattr(nlp, "limits", limited)
    run = type("Run", (), {"result": None})()
    out = startup.start_backoff(nlp, run, {"tau_limit": 0.01}, most=0.5)
    rows = {"tau_limit", "dphi_limit"} | ({"envelope_limit"} if model == "envelope" else set())
    assert set(out) == rows
    assert out["tau_limit"] == pytest.approx(1 - 0.99 / 1.08, rel=1e-12)
    assert out["dphi_limit"] == pytest.approx(1 - 1 / 1.08, rel=1e-12)
    capped = startup.start_backoff(nlp, run, {"tau_limit": 0.49}, most=0.5)
    assert capped["tau_limit"] == 0.5


def test_a_start_no_rise_brings_within_limits_changes_the_optimum(monkeypatch):
    """The shipped max-speed problem with a start-up that fails at every rate the first time
    (its start 6 % over the servo limits) and passes the second: the optimum is re-solved
    with the servo rows backed off by that excess, recorded as a step of reason 'start from
    rest'; the re-solved optimum's NLP servo rows stay within the tightened limits (IPOPT's
    tol 1e-8 on them) and it is slower than the first (f = -speed; a 6 % tighter servo)."""
    from gaitopt.optimize import driver

    problem = make_problem("max_speed.yaml", optimize={"verification": {
        "settle_cycles": 0, "max_refinements": 0}})
    nlp, x_rest = build_nlp(problem)
    first = nlp.solve(driver.initial_guess(nlp, x_rest, 30))
    calls = []

    def fake_start(nlp_, sol, x_rest_):
        calls.append(sol)
        within = len(calls) > 1
        run = type("Run", (), {"result": None})()    # its ratios: limit_ratios below
        return sol, startup.Startup(1.0, 20.0, 0.0 if within else 0.06, within, 1), run

    monkeypatch.setattr(driver, "start_within_limits", fake_start)
    monkeypatch.setattr(startup, "limit_ratios",
                        lambda run, limits: {"tau": 1.06, "dphi": 0.9, "phi": 0.5,
                                             "servo": 1.06})
    sol, chosen, _, records = driver.start_within_limits_backed_off(
        nlp, first, x_rest, (), lambda text: None)
    assert chosen.within and len(calls) == 2 and calls[1] is sol
    (step,) = records
    assert step["reason"] == "start from rest" and step["success"] and not step["warm_start"]
    b = 1 - 1 / 1.06
    assert sol.backoff == pytest.approx({"tau_limit": b, "dphi_limit": b,
                                         "envelope_limit": b}, rel=1e-12)
    assert driver.servo_use(nlp, sol.w) <= 1 - b + 1e-6
    assert driver.servo_use(nlp, first.w) > 1 - b + 1e-3    # the first optimum was not
    assert sol.objective > first.objective


@pytest.mark.parametrize("violation", [0.06, 0.002])
def test_the_refinement_takes_a_starts_excess_out_in_its_first_resolve(violation, monkeypatch):
    """refine_limits with ``start_check``: the shipped max-speed optimum (whose limits
    between the nodes are exceeded by ~0.5 %, so it re-solves) with its slowest start
    standing 6 % over the servo limits: the first re-solve backs the servo rows off by that
    excess, 1 - 1 / 1.06, from the point alone, and records the start's violation; the
    re-solved NLP rows are within the tightened limits. A slowest start asking less than
    the nodes' back-off (0.2 %) changes nothing: the step is the refinement's own (warm)."""
    from gaitopt.optimize import driver

    problem = make_problem("max_speed.yaml", optimize={"verification": {"settle_cycles": 0}})
    nlp, x_rest = build_nlp(problem)
    first = nlp.solve(driver.initial_guess(nlp, x_rest, 30))
    run = type("Run", (), {"result": None})()
    monkeypatch.setattr(driver, "slowest_start", lambda nlp_, sol, x: (violation, run))
    monkeypatch.setattr(startup, "limit_ratios",
                        lambda run_, limits: {"tau": 1 + violation, "dphi": 0.9, "phi": 0.5,
                                              "servo": 1 + violation})
    sol, records = driver.refine_limits(nlp, first, x_rest, (), lambda text: None,
                                        start_check=True)
    step = records[0]
    nodes = max(step["excess"].values())
    assert step["success"] and 0 < nodes < 0.02
    if violation > nodes:
        b = 1 - 1 / (1 + violation)
        assert step["start_limit_violation_rel"] == violation
        assert step["backoff"]["tau_limit"] == pytest.approx(b, rel=1e-12)
        assert step["iterations"] > 0 and not step["warm_start"]
        assert driver.servo_use(nlp, sol.w) <= 1 - b + 1e-6
    else:
        assert "start_limit_violation_rel" not in step and step["warm_start"]
        assert step["backoff"]["tau_limit"] == pytest.approx(nodes, rel=1e-12)
