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
from gaitopt.optimize import backoff as backoffs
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


def passing_below(nlp, threshold, monkeypatch) -> list[float]:
    """Replace the start's runs from rest by a fake that passes at rates up to ``threshold``
    and exceeds the limits above it; returns the list of the rates it is asked for."""
    tol = nlp.spec.verification.constraint
    simulated: list[float] = []

    def fake_run(nlp_, p, x_rest, exact=True):
        rate = float(nlp_.model.layout.unpack(p)["convergence_rate"][0])
        simulated.append(rate)
        return (0.0 if rate <= threshold else 0.1 + tol), ("run", rate)

    monkeypatch.setattr(startup, "start_run", fake_run)
    return simulated


@pytest.mark.parametrize("threshold", [15.0, 3.3, 1.0, 0.4, 0.1])
def test_the_bisection_chooses_what_a_plain_bisection_chooses(nlp, threshold, monkeypatch):
    """A start passes below a threshold rate (monotone, as the mechanism assumes): the
    chosen rate, whether it is within the limits, and which run is handed on to the
    verification (the one at the chosen rate) agree with the plain bisection; the slowest
    rise is simulated only when no rate inside passes (threshold below every midpoint)."""
    simulated = passing_below(nlp, threshold, monkeypatch)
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


@pytest.mark.parametrize("threshold", [15.0, 3.3, 0.4, 0.1])
def test_a_slowest_rise_already_run_is_not_run_again(nlp, threshold, monkeypatch):
    """start_within_limits given the slowest rise's run (``slowest``): the same outcome as
    without it (the rate, whether within, the run handed on), and the slowest rate is never
    simulated again, nor counted among its runs."""
    simulated = passing_below(nlp, threshold, monkeypatch)
    sol = Solution(nlp.p_ref)
    alone = startup.start_within_limits(nlp, sol, np.zeros(1))
    given = startup.slowest_start(nlp, sol, np.zeros(1))
    slowest_rate = simulated[-1]
    simulated.clear()
    new, chosen, run = startup.start_within_limits(nlp, sol, np.zeros(1), slowest=given)
    assert not any(math.isclose(a, slowest_rate, rel_tol=1e-12) for a in simulated)
    assert chosen.runs == len(simulated)
    assert chosen.within == alone[1].within
    assert chosen.convergence_rate == pytest.approx(alone[1].convergence_rate, rel=1e-12)
    assert run[1] == pytest.approx(alone[2][1], rel=1e-12)
    if not chosen.within or run is given[1]:
        # the handed-on run is the given one: the solution's rate is exactly its own
        np.testing.assert_array_equal(new.p, startup.with_rate(nlp, sol.p, slowest_rate))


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


def _ratios(nlp, over: dict[tuple[str, int], float], model: str = "envelope") -> dict:
    """Per-joint peak ratios (startup.per_joint_ratios' shape) of 0.9 on every joint and
    limit (0.5 of the joint angle) but those in ``over``: (quantity, joint) -> ratio."""
    n = nlp.model.topology.n_joints
    out = {q: np.full(n, 0.5 if q == "phi" else 0.9) for q in
           ("tau", "dphi", "phi") + (("envelope",) if model == "envelope" else ())}
    for (q, j), value in over.items():
        out[q][j] = value
    return out


def _rows(nlp, w, name: str, joint: int | None = None) -> float:
    """The largest |row| of the NLP's path limit ``name`` (of joint ``joint``) at w."""
    g = np.asarray(nlp.g_of(w, nlp.Y_fun(w))).ravel()
    rows = np.asarray(nlp.g_names) == name
    if joint is not None:
        rows &= nlp.g_joints == joint
    return float(np.max(np.abs(g[rows])))


def test_the_path_rows_joints_are_the_outputs_rows(nlp):
    """Every path-limit row carries its joint: joint j's rows of each limit are K
    samples (one substep) of output row j, each joint's the same count, and a per-joint
    back-off moves exactly those rows' bounds (the limit's own key every joint's; a
    joint's key replaces it for that joint); an unknown row name is refused."""
    n, K = nlp.model.topology.n_joints, nlp.K
    names = np.asarray(nlp.g_names)
    for name in ("tau_limit", "dphi_limit", "phi_limit", "envelope_limit"):
        rows = names == name
        assert sorted(nlp.g_joints[rows]) == sorted(list(range(n)) * K)
    assert np.all(nlp.g_joints[~np.isin(names, ["tau_limit", "dphi_limit", "phi_limit",
                                                "envelope_limit"])] == -1)
    lbg, ubg = nlp.g_bounds({"envelope_limit": 0.01, "envelope_limit[2]": 0.1,
                             "tau_limit[0]": 0.2})
    env, tau = names == "envelope_limit", names == "tau_limit"
    assert np.all(ubg[env & (nlp.g_joints == 2)] == 0.9)
    assert np.all(ubg[env & (nlp.g_joints != 2)] == 0.99)
    assert np.all(ubg[tau & (nlp.g_joints == 0)] == 0.8)
    assert np.all(-lbg[tau & (nlp.g_joints == 0)] == 0.8)
    changed = (ubg != nlp.ubg)
    assert np.array_equal(changed, env | (tau & (nlp.g_joints == 0)))
    with pytest.raises(ValueError, match="no such path limit"):
        nlp.g_bounds({"tau_limit[99]": 0.1})


def test_the_back_off_algebra():
    """A joint's key holds its rows' whole back-off: the refinement's increment adds to the
    limit's key and to each joint's key of it (capped), and so does the whole gait's
    scaling; a start's tightening starts from the row's own back-off (the joint's key,
    else the limit's)."""
    b = backoffs.added({"tau_limit": 0.01, "tau_limit[3]": 0.2, "dphi_limit": 0.02},
                       "tau_limit", 0.005, 0.5)
    assert b == pytest.approx({"tau_limit": 0.015, "tau_limit[3]": 0.205,
                               "dphi_limit": 0.02}, rel=1e-12)
    assert backoffs.added({"tau_limit[3]": 0.499}, "tau_limit", 0.01, 0.5) == {
        "tau_limit": 0.01, "tau_limit[3]": 0.5}
    t = backoffs.tightened({"tau_limit": 0.01}, "tau_limit", 4, 1.1, 0.5)
    assert t["tau_limit[4]"] == pytest.approx(1 - 0.99 / 1.1, rel=1e-12)
    assert backoffs.of_row(t, "tau_limit", 4) == t["tau_limit[4]"]
    assert backoffs.of_row(t, "tau_limit", 3) == 0.01
    assert backoffs.of_row(t, "phi_limit", 3) == 0.0
    s = backoffs.scaled({"tau_limit": 0.01, "tau_limit[3]": 0.2, "phi_limit": 0.1},
                        "tau_limit", 1.1, 0.5)
    assert s == pytest.approx({"tau_limit": 1 - 0.99 / 1.1, "tau_limit[3]": 1 - 0.8 / 1.1,
                               "phi_limit": 0.1}, rel=1e-12)
    assert backoffs.parse("envelope_limit[12]") == ("envelope_limit", 12)
    with pytest.raises(ValueError):
        backoffs.parse("tau_limit[x]")


@pytest.mark.parametrize("model", ["envelope", "box"])
def test_start_backoff_takes_the_starts_excess_out_joint_by_joint(nlp, model, monkeypatch):
    """A start exceeding joint 1's torque by 5 % and joint 2's envelope by 8 % (every other
    joint and limit within): only those rows are tightened, so that (1 - b') = (1 - b) / rho
    from the row's back-off (the solution's), the envelope only under the envelope model
    (the box has none); every other key stays as it was; capped at ``most``."""
    monkeypatch.setattr(startup, "per_joint_ratios", lambda run, limits: _ratios(
        nlp, {("tau", 1): 1.05, ("envelope", 2): 1.08}, limits.model)
        if limits.model == "envelope" else _ratios(nlp, {("tau", 1): 1.05}, "box"))
    limited = type(nlp.limits)(nlp.limits.torque, nlp.limits.joint_speed,
                               nlp.limits.joint_angle, model)
    monkeypatch.setattr(nlp, "limits", limited)
    run = type("Run", (), {"samples": lambda self: None})()
    out = startup.start_backoff(nlp, run, {"tau_limit": 0.01}, most=0.5)
    keys = {"tau_limit", "tau_limit[1]"} | ({"envelope_limit[2]"} if model == "envelope"
                                            else set())
    assert set(out) == keys
    assert out["tau_limit"] == 0.01
    assert out["tau_limit[1]"] == pytest.approx(1 - 0.99 / 1.05, rel=1e-12)
    if model == "envelope":
        assert out["envelope_limit[2]"] == pytest.approx(1 - 1 / 1.08, rel=1e-12)
    capped = startup.start_backoff(nlp, run, {"tau_limit": 0.49}, most=0.5)
    assert capped["tau_limit[1]"] == 0.5


@pytest.fixture(scope="module")
def first_solve():
    """The shipped max-speed NLP without settling or refinements, its start state and its
    first solve (the back-off tests' common start; they only read them)."""
    from gaitopt.optimize import driver

    problem = make_problem("max_speed.yaml", optimize={"verification": {
        "settle_cycles": 0, "max_refinements": 0}})
    nlp, x_rest = build_nlp(problem)
    return nlp, x_rest, nlp.solve(driver.initial_guess(nlp, x_rest, 30))


def test_a_start_no_rise_brings_within_limits_changes_the_optimum(first_solve, monkeypatch):
    """The shipped max-speed problem with a start-up that fails at every rate the first time
    (its start 6 % over joint 2's servo envelope and torque) and passes the second: the
    optimum is re-solved with joint 2's envelope and torque rows backed off by that excess,
    recorded as a step of reason 'start from rest'; the re-solved NLP's joint 2 rows stay
    within the tightened limits (IPOPT's tol 1e-8 on them), the other joints' within the
    untightened ones, and it is slower than the first (f = -speed)."""
    from gaitopt.optimize import driver

    nlp, x_rest, first = first_solve
    calls = []

    def fake_start(nlp_, sol, x_rest_, **kw):
        calls.append(sol)
        within = len(calls) > 1
        run = type("Run", (), {"samples": lambda self: None})()    # its ratios: per_joint_ratios below
        return sol, startup.Startup(1.0, 20.0, 0.0 if within else 0.06, within, 1), run

    monkeypatch.setattr(driver, "start_within_limits", fake_start)
    monkeypatch.setattr(driver, "slowest_start", lambda nlp_, sol_, x: (0.0, None))
    monkeypatch.setattr(startup, "per_joint_ratios", lambda run, limits: _ratios(
        nlp, {("tau", 2): 1.06, ("envelope", 2): 1.06}))
    sol, chosen, _, records = driver.start_within_limits_backed_off(
        nlp, first, x_rest, (), lambda text: None)
    assert chosen.within and len(calls) == 2 and calls[1] is sol
    (step,) = records
    # joint 2's bounds move by 1 - 1 / 1.06 = 5.7 % > FAR_BACKOFF: from the point alone
    assert step["reason"] == "start from rest" and step["success"]
    assert not step["warm_start"] and 1 - 1 / 1.06 > driver.FAR_BACKOFF
    assert step["per_joint"]
    b = 1 - 1 / 1.06
    assert sol.backoff == pytest.approx({"tau_limit[2]": b, "envelope_limit[2]": b},
                                        rel=1e-12)
    for name in ("tau_limit", "envelope_limit"):
        assert _rows(nlp, sol.w, name, 2) <= 1 - b + 1e-6
    assert driver.servo_use(nlp, sol.w) <= 1 + 1e-6
    assert _rows(nlp, first.w, "envelope_limit", 2) > 1 - b + 1e-3   # the first was not
    assert sol.objective > first.objective


def test_the_last_start_backoff_scales_the_whole_gait(first_solve, monkeypatch):
    """A start that no rise brings within limits before, between and after the back-offs
    (its slowest rise 6 % over joint 2's envelope every time): the first back-off is joint
    2's envelope alone; then the slowest rise alone is run (no bisection: it fails, so no
    rate would pass) and the last back-off tightens every joint's servo rows by 1.06^3
    (WHOLE_GAIT_EXPONENT) from their own back-offs (joint 2's envelope on top of its
    first); the result stays not within."""
    from gaitopt.optimize import driver

    nlp, x_rest, first = first_solve
    bisections, slowest = [], []
    run = type("Run", (), {"samples": lambda self: None})()

    def fake_start(nlp_, sol, x_rest_, **kw):
        bisections.append(sol)
        return sol, startup.Startup(0.3, 20.0, 0.06, False, 7), run

    def fake_slowest(nlp_, sol, x_rest_):
        slowest.append(sol)
        return 0.06, run

    monkeypatch.setattr(driver, "start_within_limits", fake_start)
    monkeypatch.setattr(driver, "slowest_start", fake_slowest)
    monkeypatch.setattr(startup, "per_joint_ratios", lambda run_, limits: _ratios(
        nlp, {("envelope", 2): 1.06}))
    sol, chosen, _, records = driver.start_within_limits_backed_off(
        nlp, first, x_rest, (), lambda text: None)
    assert startup.START_BACKOFFS == 2 and len(records) == 2
    assert len(bisections) == 2 and len(slowest) == 1 and not chosen.within
    assert [r["per_joint"] for r in records] == [True, False]
    b = 1 - 1 / 1.06
    assert records[0]["backoff"] == pytest.approx({"envelope_limit[2]": b}, rel=1e-12)
    whole = 1 - 1 / 1.06 ** startup.WHOLE_GAIT_EXPONENT
    assert records[1]["backoff"] == pytest.approx({
        "envelope_limit[2]": 1 - (1 - b) * (1 - whole), "envelope_limit": whole,
        "tau_limit": whole, "dphi_limit": whole}, rel=1e-12)
    assert sol.backoff == records[1]["backoff"]
    assert _rows(nlp, sol.w, "envelope_limit", 2) <= 1 - records[1]["backoff"][
        "envelope_limit[2]"] + 1e-6
    assert driver.servo_use(nlp, sol.w) <= 1 - whole + 1e-6


def test_the_whole_gaits_backoff_is_resolved_from_the_point_alone(first_solve, monkeypatch):
    """A start 1 % over joint 2's envelope at every rise, before and after each back-off:
    the first back-off (joint 2's envelope by 1 %, within FAR_BACKOFF) re-solves warm, from
    the optimum's multipliers; the whole gait's (every servo row by 1 - 1/1.01^3 = 2.9 %,
    within FAR_BACKOFF too) from the point alone (at nlp.RESTART_MU: see
    start_within_limits_backed_off), and reaches an optimum within its tightened limits."""
    from gaitopt.optimize import driver

    nlp, x_rest, first = first_solve
    run = type("Run", (), {"samples": lambda self: None})()
    monkeypatch.setattr(driver, "start_within_limits", lambda nlp_, sol, x_rest_, **kw: (
        sol, startup.Startup(0.3, 20.0, 0.01, False, 7), run))
    monkeypatch.setattr(driver, "slowest_start", lambda nlp_, sol, x_rest_: (0.01, run))
    monkeypatch.setattr(startup, "per_joint_ratios", lambda run_, limits: _ratios(
        nlp, {("envelope", 2): 1.01}))
    sol, _, _, records = driver.start_within_limits_backed_off(
        nlp, first, x_rest, (), lambda text: None)
    whole = 1 - 1 / 1.01 ** startup.WHOLE_GAIT_EXPONENT
    assert 0.01 < whole < driver.FAR_BACKOFF
    assert [r["per_joint"] for r in records] == [True, False]
    assert [r["warm_start"] for r in records] == [True, False]
    assert all(r["success"] for r in records)
    assert driver.servo_use(nlp, sol.w) <= 1 - whole + 1e-6


def test_a_start_that_failed_before_runs_its_slowest_rise_first(first_solve, monkeypatch):
    """start_within_limits_backed_off with ``slowest_first`` (the refinement took a start's
    excess out): its slowest rise 6 % over joint 2's envelope before the first back-off and
    within after it: no bisection before the back-off (the slowest run alone decides), one
    back-off joint by joint, then one bisection handed the passing slowest run (not run
    again), its runs counted with it."""
    from gaitopt.optimize import driver

    nlp, x_rest, first = first_solve
    bisections, slowest = [], []
    run = type("Run", (), {"samples": lambda self: None})()

    def fake_start(nlp_, sol, x_rest_, slowest=None):
        bisections.append(slowest)
        return sol, startup.Startup(0.3, 20.0, 0.0, True, 7), run

    def fake_slowest(nlp_, sol, x_rest_):
        slowest.append(sol)
        return (0.06 if len(slowest) == 1 else 0.0), run

    monkeypatch.setattr(driver, "start_within_limits", fake_start)
    monkeypatch.setattr(driver, "slowest_start", fake_slowest)
    monkeypatch.setattr(startup, "per_joint_ratios", lambda run_, limits: _ratios(
        nlp, {("envelope", 2): 1.06}))
    sol, chosen, _, records = driver.start_within_limits_backed_off(
        nlp, first, x_rest, (), lambda text: None, slowest_first=True)
    assert len(slowest) == 2 and slowest[0] is first and bisections == [(0.0, run)]
    assert [r["per_joint"] for r in records] == [True]
    assert records[0]["start_limit_violation_rel"] == 0.06
    assert chosen.within and chosen.runs == 7 + 1
    assert sol.backoff == pytest.approx({"envelope_limit[2]": 1 - 1 / 1.06}, rel=1e-12)


@pytest.mark.parametrize("violation", [0.06, 0.03, 0.002])
def test_the_refinement_takes_a_starts_excess_out_in_its_first_resolve(violation, monkeypatch):
    """refine_limits with ``start_check``: the shipped max-speed optimum (whose limits
    between the nodes are exceeded by ~0.5 %, so it re-solves) with its slowest start
    standing 6 % over joint 1's torque and envelope: the first re-solve backs joint 1's
    torque and envelope rows off by that excess, 1 - 1 / 1.06 (every other row by the
    nodes' excess), from the point alone, and records the start's violation; the re-solved
    NLP rows are within the tightened limits. A slowest start asking less than the nodes'
    back-off (0.2 %) changes nothing: the step is the refinement's own (warm). The re-solve
    starts warm when no bound moves by more than FAR_BACKOFF (a 3 % excess), else from
    the point alone (6 %)."""
    from gaitopt.optimize import driver

    problem = make_problem("max_speed.yaml", optimize={"verification": {"settle_cycles": 0}})
    nlp, x_rest = build_nlp(problem)
    first = nlp.solve(driver.initial_guess(nlp, x_rest, 30))
    run = type("Run", (), {"samples": lambda self: None})()
    monkeypatch.setattr(driver, "slowest_start", lambda nlp_, sol, x: (violation, run))
    monkeypatch.setattr(startup, "per_joint_ratios", lambda run_, limits: _ratios(
        nlp, {("tau", 1): 1 + violation, ("envelope", 1): 1 + violation}))
    sol, records, start_taken_out = driver.refine_limits(nlp, first, x_rest, (),
                                                         lambda text: None, start_check=True)
    step = records[0]
    nodes = max(step["excess"].values())
    assert start_taken_out == ("start_limit_violation_rel" in step) == (violation > nodes)
    assert step["success"] and 0 < nodes < 0.02
    assert step["backoff"]["tau_limit"] == pytest.approx(nodes, rel=1e-12)
    if violation > nodes:
        b = 1 - 1 / (1 + violation)
        assert step["start_limit_violation_rel"] == violation
        assert step["backoff"]["tau_limit[1]"] == pytest.approx(b, rel=1e-12)
        assert step["backoff"]["envelope_limit[1]"] == pytest.approx(b, rel=1e-12)
        assert step["iterations"] > 0
        assert step["warm_start"] == (b <= driver.FAR_BACKOFF)
        for name in ("tau_limit", "envelope_limit"):
            assert _rows(nlp, sol.w, name, 1) <= 1 - b + 1e-6
        assert driver.servo_use(nlp, sol.w) <= 1 - nodes + 1e-6
    else:
        assert "start_limit_violation_rel" not in step and step["warm_start"]
        assert not any("[" in k for k in step["backoff"])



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


def every_block_of(run):
    """A stand-in for settle that returns ``run`` after handing its ``refuse`` test every
    cycle of it, each block from the last one's last sample (settle's blocks), refused or
    not: the coarse pass then sees every sample of the run it returns, as it does of a run
    settle cuts at its refused block."""
    def fake(*args, refuse=None, **kwargs):
        spc, n = run.samples_per_cycle, run.trajectory.shape[1]
        for start in range(0, n - 1, spc) if refuse is not None else ():
            refuse(run.states[:, start:start + spc + 1], start)
        return run
    return fake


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
        monkeypatch.setattr(startup, "settle", every_block_of(fresh))
        v_fine = startup.start_excess(run.samples(), limits)
        v_coarse_only = startup.start_excess(run.samples(stride), limits)
        assert (v_fine > tol) == refused and (v_coarse_only > tol) == decided_coarse, limit
        v, returned = startup.start_run(nlp, nlp.p_ref, x_rest, exact=False)
        assert returned is fresh and (v > tol) == refused
        assert ("outputs" in fresh.memo) == (not decided_coarse)
        assert v == (v_coarse_only if decided_coarse else v_fine) <= v_fine
        assert startup.start_run(nlp, nlp.p_ref, x_rest)[0] == v_fine      # exact


def test_a_refused_run_stops_at_its_first_refused_block(reference_start, monkeypatch):
    """settle's ``refuse`` ends a run at the first block it refuses (within the first
    ``settle_cycles`` cycles about a cycle at a time, as the simulator's chunks end, then
    one cycle each), its samples the start of the full run's to the bit, the blocks
    covering every sample; start_run with ``exact`` False refuses so: a start whose coarse
    peak torque (mid-rise) exceeds the limit (box model, the joint speed out of reach)
    stops at the block that holds it, inside the first ``settle_cycles``, refused; with the
    limits out of reach it is the full run."""
    from gaitopt import fromrest

    nlp, x_rest, stride, runs = reference_start
    full = runs["tau"]
    spc, tol = full.samples_per_cycle, nlp.spec.verification.constraint
    first = nlp.spec.verification.settle_cycles
    assert full.cycles > first + 3
    x0 = fromrest.perturbed_start(x_rest, nlp.model, nlp.p_ref, kick=0.0)
    rule = startup.settle_rule(nlp.spec.verification)
    blocks = []

    def two_cycles_on(states: np.ndarray, start: int) -> bool:
        blocks.append((start, states.shape[1]))
        return start + states.shape[1] == (first + 2) * spc + 1

    cut = fromrest.settle(nlp.model, nlp.p_ref, x0, rule, samples_per_cycle=spc,
                          rtol=nlp.spec.verification.rtol, refuse=two_cycles_on)
    n = cut.trajectory.shape[1]
    assert n == (first + 2) * spc + 1 and cut.cycles == first + 2
    # each block starts on the last one's last sample; within the first cycles about a cycle
    assert [start for start, _ in blocks] == [0] + [a + m - 1 for a, m in blocks[:-1]]
    assert all(m - 1 >= spc for _, m in blocks[:-3]) and len(blocks) > 3
    assert blocks[-2:] == [(first * spc, spc + 1), ((first + 1) * spc, spc + 1)]
    np.testing.assert_array_equal(cut.trajectory, full.trajectory[:, :n])
    peak = float(np.max(np.abs(full.outputs["tau"][:, : first * spc + 1:stride])))
    at = int(np.argmax(np.max(np.abs(full.outputs["tau"][:, : first * spc + 1:stride]),
                              axis=0))) * stride
    monkeypatch.setattr(nlp, "limits", replace(nlp.limits, torque=peak / (1 + 2 * tol),
                                               joint_speed=1e9, model="box"))
    evaluated = count_evaluated_samples(monkeypatch)
    v, run = startup.start_run(nlp, nlp.p_ref, x_rest, exact=False)
    m = run.trajectory.shape[1]
    # (at the latest in the block after the one that holds the peak: a block is a cycle
    # and at most one of the simulator's chunks of 256 samples more)
    assert v > tol and m <= at + 2 * spc + 256 and run.cycles == (m - 1) // spc < first
    np.testing.assert_array_equal(run.trajectory, full.trajectory[:, :m])
    # its violation the coarse pass's over every coarse sample of the run, to the bit,
    # each evaluated once as its block was simulated (a block's first sample is the last
    # one's last: at most one sample more a block), none after the run
    coarse = len(range(0, m, stride))
    assert "outputs" not in run.memo and coarse <= sum(evaluated) <= coarse + m // spc + 1
    assert v == startup.start_excess(run.samples(stride), nlp.limits)
    monkeypatch.setattr(nlp, "limits", replace(nlp.limits, torque=10 * peak))
    evaluated.clear()
    v, run = startup.start_run(nlp, nlp.p_ref, x_rest, exact=False)
    assert v <= tol and run.cycles == full.cycles
    np.testing.assert_array_equal(run.trajectory, full.trajectory)
    # a run that passes: its coarse samples once, as it was simulated, then every sample
    n = full.trajectory.shape[1]
    coarse = len(range(0, n, stride))
    assert coarse + n <= sum(evaluated) <= coarse + n + n // spc + 1


def count_evaluated_samples(monkeypatch) -> list[int]:
    """The samples of each evaluation of the model's outputs from here on (the start-up's
    coarse pass and the runs' own, gaitopt.fromrest.Settled), in a list."""
    from gaitopt import fromrest

    evaluated: list[int] = []

    def counted(evaluate):
        def call(model, states, p):
            evaluated.append(states.shape[1])
            return evaluate(model, states, p)
        return call

    monkeypatch.setattr(startup, "evaluate_outputs", counted(startup.evaluate_outputs))
    monkeypatch.setattr(fromrest, "evaluate_outputs", counted(fromrest.evaluate_outputs))
    return evaluated
