"""The start-up's bisection (gaitopt.optimize.startup): the chosen convergence rate against a
plain bisection from a lower end simulated first, on synthetic start violations (a pure
function of the rate stands in for the run from rest)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pytest

from gaitopt.fromrest import N_BODY
from gaitopt.model import cpg as cpg_mod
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

    def fake_run(nlp_, p, x_rest, exact=True):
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



def _peaks(run, name: str, stride: int) -> tuple[float, float]:
    """max |output| over every sample of a run and over its coarse pass's samples."""
    y = np.max(np.abs(run.samples().outputs[name]), axis=0)
    return float(np.max(y)), float(np.max(y[::stride]))


@pytest.fixture(scope="module")
def reference_start():
    """The shipped max-speed NLP, its reference gait's run from rest (at the robot's rise
    rate) on the fine grid, and the runs of the two cases: ``tau``, the run itself (its
    torque peaks during the rise between two coarse samples, 0.1 % above their largest);
    ``phi``, the run with the CPG's amplitudes r 1 % up at one sample between two coarse
    samples next to its peak of |phi| (which falls on a coarse sample: over its ~26 cycles
    the coarse pass's 66.7 a cycle meet every fourth phase of the fine grid's 800)."""
    nlp, x_rest = build_nlp(make_problem("max_speed.yaml"))
    _, run = startup.start_run(nlp, nlp.p_ref, x_rest)
    stride = startup.coarse_stride(run.samples_per_cycle)
    at = int(np.argmax(np.max(np.abs(run.samples().outputs["phi"]), axis=0))) + stride // 2
    _, r, _ = cpg_mod.state_slices(nlp.model.topology.n_joints, offset=N_BODY)
    traj = run.trajectory.copy()
    traj[r, at] *= 1.01
    runs = {"tau": run, "phi": replace(run, trajectory=traj, memo={})}
    return nlp, x_rest, stride, runs


@pytest.mark.parametrize("name", ["tau", "phi"])
def test_the_coarse_pass_refuses_exactly_what_the_fine_grid_refuses(reference_start, name,
                                                                    monkeypatch):
    """start_run with ``exact`` False (the bisection's) against the fine grid's verdict, on
    limits set from a start's own peaks: its torque (under the box model, the joint speed
    out of reach) or its joint angle peaks at P on the fine grid and at P_c < P on the
    coarse pass's samples (:func:`reference_start`). A limit L with P_c / L <= 1 + tol <
    P / L is exceeded only between the coarse samples: refused all the same (the fine
    grid's violation P / L - 1, evaluated because the coarse pass passed). A limit with
    P_c / L > 1 + tol is refused by the coarse pass alone, with a violation at most the
    fine one and the fine grid never evaluated; a limit above the fine peak passes both,
    with the same violation. The comparisons are exact: the coarse samples are a subset of
    the fine ones, evaluated by the same compiled function."""
    nlp, x_rest, stride, runs = reference_start
    run = runs[name]
    tol = nlp.spec.verification.constraint
    fine, coarse = _peaks(run, name, stride)
    assert stride > 1 and coarse < fine / (1 + 1e-4)      # a peak between coarse samples
    between = 0.5 * (coarse + fine) / (1 + tol)
    for limit, refused, decided_coarse in ((between, True, False),
                                           (coarse / (1 + 2 * tol), True, True),
                                           (fine / (1 + 0.5 * tol), False, False)):
        if name == "phi":
            limits = replace(nlp.limits, joint_angle=limit)
        else:
            limits = replace(nlp.limits, torque=limit, joint_speed=1e9, model="box")
        monkeypatch.setattr(nlp, "limits", limits)
        fresh = replace(run, memo={})        # nothing evaluated yet
        monkeypatch.setattr(startup, "settle", lambda *a, **k: fresh)
        v_fine = startup.start_excess(run.samples(), limits)
        v_coarse_only = startup.start_excess(run.samples(stride), limits)
        assert (v_fine > tol) == refused and (v_coarse_only > tol) == decided_coarse, limit
        v, returned = startup.start_run(nlp, nlp.p_ref, x_rest, exact=False)
        assert returned is fresh and (v > tol) == refused
        assert ("outputs" in fresh.memo) == (not decided_coarse)
        assert v == (v_coarse_only if decided_coarse else v_fine) <= v_fine
        assert startup.start_run(nlp, nlp.p_ref, x_rest)[0] == v_fine      # exact
