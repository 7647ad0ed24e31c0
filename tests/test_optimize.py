"""Gait optimisation: agreement with brute force, verification with teeth, shipped problems.

Tolerances. The NLP integrates with RK4 on the shooting grid and checks the path constraints
at the substep starts; the verification re-simulates with CVODES (rtol 1e-9). With 80
intervals of 1 substep (h ~ 6 ms at 2 Hz) RK4's error in the average speed is ~1e-5
relative, and a torque peak between two check points can exceed the sampled one by ~(pi h nu)^2
/ 2 ~ 0.1 %. Agreement with a brute-force scan is asked to 1 %, which also covers the scan's
own interpolation. All problems here use one RK4 step per interval, so they share one
compiled interval (a cold CI run compiles it once, ~1 min of gcc).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from gaitopt.cli import main
from gaitopt.optimize.driver import LIMIT_SETTINGS, build_nlp, initial_guess, run
from gaitopt.optimize.nlp import Multipliers
from gaitopt.problem import ProblemError, problem_from_dict
from gaitopt.report.optimization import report_markdown

from .conftest import PROBLEMS, make_problem

FIXED_SHAPE = {"amplitudes": {"fixed": True}, "phase_lags": {"fixed": True},
               "fin_phase": {"fixed": True}}


def _bisect_frequency(torque_limit: float, lo: float, hi: float) -> tuple[float, float]:
    """Brute force by forward simulation: the highest frequency whose settled gait keeps
    |tau| <= limit (torque grows with frequency), and its speed."""
    from gaitopt.simulate import simulate

    def settled(nu):
        problem = make_problem("max_speed.yaml", gait={"frequency": nu},
                               simulation={"duration": 40.0 / nu})   # 40 cycles: settled
        res = simulate(problem)
        w = res.window(3)
        return float(np.max(np.abs(res.outputs["tau"][:, w]))), res.average_speed(3)["forward"]

    # 11 halvings of [1, 3] Hz leave 1e-3 Hz, a twentieth of the test's 1 % of ~2 Hz (14
    # did: three more 40-cycle simulations for digits the comparison cannot see)
    speed = None
    for _ in range(11):
        mid = 0.5 * (lo + hi)
        peak, mid_speed = settled(mid)
        if peak <= torque_limit:
            lo, speed = mid, mid_speed
        else:
            hi = mid
    return lo, settled(lo)[1] if speed is None else speed


@pytest.mark.slow
def test_nlp_optimum_agrees_with_a_brute_force_scan():
    """Max speed over the frequency alone, with a binding torque limit."""
    limit = 0.6
    problem = make_problem("max_speed.yaml", optimize={
        "variables": {**FIXED_SHAPE, "frequency": {"min": 0.5, "max": 3.0}},
        "limits": {"torque": limit, "model": "box"},   # the scan bounds |tau| only
        "transcription": {"intervals": 80, "substeps": 1},
        "verification": {"settle_cycles": 0}})
    result = run(problem)
    assert result.verified, result.verification.failures
    nu_nlp = float(result.solution.theta["frequency"][0])
    speed_nlp = result.solution.metrics["speed"]
    assert "tau_limit" in result.solution.active
    nu_scan, speed_scan = _bisect_frequency(limit, 1.0, 3.0)
    assert nu_nlp == pytest.approx(nu_scan, rel=1e-2)
    assert speed_nlp == pytest.approx(speed_scan, rel=1e-2)


def test_verification_flags_a_too_coarse_integrator():
    """4 intervals of one RK4 step per cycle (h = T/4): the NLP's dynamics are wrong and the
    independent simulation must say so."""
    problem = make_problem("max_speed.yaml", optimize={
        "transcription": {"intervals": 4, "substeps": 1},
        "solver": {"max_iter": 300}, "verification": {"settle_cycles": 0}})
    result = run(problem)
    assert result.solved
    assert not result.verification.verified
    assert any("node_deviation" in f or "objective" in f for f in result.verification.failures)


def optimize_shipped(name: str, out, *flags: str) -> tuple[int, dict]:
    """Run `gaitopt optimize` on a shipped problem: exit code and summary.json."""
    code = main(["optimize", str(PROBLEMS / name), "--out", str(out), "--quiet", *flags])
    return code, json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def max_speed(tmp_path_factory):
    out = tmp_path_factory.mktemp("max_speed")
    code, summary = optimize_shipped("max_speed.yaml", out)
    return code, out, summary


def test_max_speed_is_verified_faster_than_the_paper_gait_and_within_limits(max_speed):
    code, out, summary = max_speed
    assert code == 0
    assert summary["status"] == "verified"
    comp = summary["comparison"]
    assert comp["optimised"]["forward_speed"] >= comp["paper_gait"]["forward_speed"]
    fig = summary["verification"]["figures"]
    tol = summary["verification"]["tolerances"]["max_limit_violation_rel"]
    for key in ("peak_torque_over_limit", "peak_joint_speed_over_limit",
                "peak_joint_angle_over_limit"):
        assert fig[key] <= 1 + tol
    # started from rest, the optimised CPG settles onto the optimised orbit
    assert fig["settled_speed_rel_difference"] < 1e-2
    for name in ("report.md", "overlay.png", "body_wave.png", "trajectory.csv",
                 "animation.npz", "race.gif"):
        assert (out / name).stat().st_size > 0
    report = (out / "report.md").read_text()
    assert "| forward speed |" in report and "Verified: **True**" in report
    assert "![race](race.gif)" in report


@pytest.mark.slow
def test_min_peak_moment_meets_the_speed_with_a_lower_peak(tmp_path):
    """(race.gif not drawn: the max_speed fixture's test checks it is made.)"""
    code, summary = optimize_shipped("min_peak_moment.yaml", tmp_path / "out",
                                     "--no-animation")
    assert code == 0, summary["verification"]["failures"]
    comp = summary["comparison"]
    target = yaml.safe_load((PROBLEMS / "min_peak_moment.yaml").read_text())["optimize"][
        "min_speed"]
    assert comp["optimised"]["forward_speed"] >= target * (1 - 1e-3)
    assert comp["optimised"]["peak_abs_moment"] < comp["paper_gait"]["peak_abs_moment"]


def test_unreachable_speed_fails_cleanly_with_exit_1(tmp_path, capsys):
    """The solver's failure path, not its search: IPOPT ends at max_iter (measured: at 150
    iterations as at 40, Maximum_Iterations_Exceeded; 40 cost 1.4 s of CPU, 150 7.5 s)."""
    raw = yaml.safe_load((PROBLEMS / "min_peak_moment.yaml").read_text())
    raw["optimize"]["min_speed"] = 5.0                  # m/s: far beyond the servos
    raw["optimize"]["transcription"] = {"intervals": 12, "substeps": 1}
    raw["optimize"]["solver"] = {"max_iter": 40}
    raw["robot"] = str((PROBLEMS / raw["robot"]).resolve())
    path = tmp_path / "fast.yaml"
    path.write_text(yaml.safe_dump(raw))
    out = tmp_path / "out"
    code = main(["optimize", str(path), "--out", str(out), "--quiet", "--no-animation"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1 and "Traceback" not in err[0]
    assert "solver failed" in err[0] or "NOT verified" in err[0]
    summary = json.loads((out / "summary.json").read_text())   # diagnostics still written
    assert summary["status"] != "verified"


@pytest.mark.parametrize("change, words", [
    ({"variables": {"frequency": {"min": 2.0, "max": 1.0}}}, ["optimize.variables.frequency",
                                                              "greater than max"]),
    ({"kind": "transient"}, ["horizon"]),
    ({"objective": "min_energy_per_distance"}, ["min_speed"]),
    # a weighted sum of minimisations needs the floor as one does (it ran to 12 cm/s); a
    # weight of 0 does nothing, a negative one maximises (500 iterations, no convergence)
    ({"objective": {"terms": {"min_energy_per_distance": 1.0}}},
     ["weighted objective min_energy_per_distance needs 'min_speed'"]),
    ({"objective": {"terms": {"max_speed": 1.0, "min_peak_moment": -1.0}}},
     ["optimize.objective.terms.min_peak_moment", "greater than 0"]),
    ({"objective": {"terms": {"max_speed": 1.0, "min_peak_moment": 0.0}}},
     ["optimize.objective.terms.min_peak_moment", "greater than 0"]),
    ({"objective": "max_sped"}, ["optimize.objective"]),
    ({"mean_pitch": 0.1}, ["exactly one"]),
    ({"level_window": True}, ["level_window is for transient problems"]),
    # a transient problem took mean_pitch and ignored it (no row pins a transient's pitch)
    ({"kind": "transient", "horizon": 3.0, "mean_pitch": 0.1},
     ["mean_pitch is for periodic problems"]),
    ({"starts": [{"frequncy": 2.0}]}, ["optimize.starts.0", "gait.frequncy: unknown key"]),
    ({"starts": [{"frequency": -1.0}]}, ["optimize.starts.0", "gait.frequency"]),
    ({"starts": [2.0]}, ["optimize.starts.0"]),
    ({"transcription": {"intervals": 2}}, ["optimize.transcription.intervals"]),
])
def test_contradictory_or_bad_optimize_input_exits_2(tmp_path, capsys, change, words):
    raw = yaml.safe_load((PROBLEMS / "max_speed.yaml").read_text())
    raw["optimize"].update(change)
    raw["robot"] = str((PROBLEMS / raw["robot"]).resolve())
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    code = main(["optimize", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("gaitopt: error: ")
    for word in words:
        assert word in err[0]
    assert not (tmp_path / "out").exists()


STUDIES = {
    "optimize.starts": {"starts": {"sample": "sobol", "count": 4, "over": ["gait.frequency"]}},
    "optimize.pareto": {"objective": None, "min_speed": 0.3,
                        "pareto": {"objectives": ["max_speed", "min_energy_per_distance"],
                                   "points": 3}},
}


@pytest.mark.parametrize("section", STUDIES)
def test_the_driver_refuses_a_study_it_would_ignore(section, monkeypatch):
    """run() solves one problem from its gait: sampled starts or a Pareto front would be
    ignored, so it raises ProblemError naming the section and the command that runs it,
    before any work (the NLP is never built)."""
    raw = yaml.safe_load((PROBLEMS / "max_speed.yaml").read_text())
    raw["optimize"].update(STUDIES[section])
    raw["optimize"] = {k: v for k, v in raw["optimize"].items() if v is not None}
    problem = problem_from_dict(raw, "study.yaml", PROBLEMS)

    def no_build(*args, **kwargs):
        raise AssertionError("the NLP was built")

    monkeypatch.setattr("gaitopt.optimize.driver.build_nlp", no_build)
    with pytest.raises(ProblemError, match=rf"^study.yaml: {section}: .*`gaitopt optimize`"):
        run(problem)


@pytest.mark.slow
def test_closed_form_and_integrated_cpg_transcriptions_agree():
    """Two transcriptions of the same periodic problem: the CPG's closed-form limit cycle
    against its ODE integrated at the nodes. Same RK4 grid, so the optima agree to the
    solver tolerance plus RK4's error on the oscillators' phases (~1e-5 at h = T/20).
    NLP against NLP: no refinement (a re-solve of each under limits backed off by its own
    violations between the nodes would compare two back-offs, and doubled the integrated
    transcription's uncompiled solve: 30 s of CPU against 15 s); measured agreement 1e-15.
    20 intervals, not the shipped 40: the agreement is of two transcriptions on one grid,
    whatever its size (4e-12 at 40), and the integrated one's uncompiled solve costs in
    proportion (11 s of CPU against 24 s at 40, load 8); the closed form's phases 5 % off still
    fail it (speeds 4e-2 apart)."""
    # the wave's shape fixed: with free lags the NLP has several local optima within 0.1 %
    opt = {"transcription": {"intervals": 20, "substeps": 1},
           "variables": {"phase_lags": {"fixed": True}, "fin_phase": {"fixed": True}},
           "verification": {"settle_cycles": 0, "max_refinements": 0}}
    a = run(make_problem("max_speed.yaml", optimize={**opt, "transcription": {
        **opt["transcription"], "cpg": "closed_form"}}))
    b = run(make_problem("max_speed.yaml", optimize={**opt, "transcription": {
        **opt["transcription"], "cpg": "integrated"}}))
    assert a.solved and b.solved
    assert a.solution.metrics["speed"] == pytest.approx(b.solution.metrics["speed"], rel=1e-4)
    assert math.isclose(a.solution.theta["frequency"][0], b.solution.theta["frequency"][0],
                        rel_tol=1e-3)


def test_transient_objective_window_matches_the_simulated_window():
    """The transient NLP's speed over its final window, evaluated at its initial guess (a
    CVODES simulation from rest sampled at the nodes), equals the simulation's own average
    over the same window: the window must span exactly the intervals it divides by."""
    from gaitopt.optimize.driver import build_nlp, initial_guess

    nlp, x_rest = build_nlp(make_problem("max_speed_from_rest.yaml", optimize={
        "horizon": 2.0, "final_window": 0.7, "transcription": {"intervals": 16, "substeps": 2}}))
    w0 = initial_guess(nlp, x_rest, 20)
    _, X = nlp.unpack(w0)
    first = nlp.window_first
    h = 2.0 / 16
    assert first == 16 - round(0.7 / h)                 # 6 whole intervals: 0.75 s
    expected = (X[0, -1] - X[0, first]) / ((16 - first) * h)
    assert expected > 0.05
    assert nlp.metrics(w0)["speed"] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("base, substeps", [("min_energy.yaml", 1), ("min_peak_moment.yaml", 2),
                                            ("max_speed_from_rest.yaml", 2)])
def test_compiled_derivatives_equal_casadis_automatic_ones(base, substeps):
    """The assembled Jacobian and Lagrangian Hessian (compiled derivatives of one RK4 stage,
    chained over the stages and intervals) against CasADi's AD of the whole NLP, at the
    initial guess with random multipliers, periodic and from rest, one and two substeps:
    equal to rounding (both are exact; measured ~5e-16 relative)."""
    import casadi as ca

    from gaitopt.optimize.derivatives import nlp_derivatives
    from gaitopt.optimize.driver import build_nlp, initial_guess

    nlp, x_rest = build_nlp(make_problem(base, optimize={
        "transcription": {"intervals": 10, "substeps": substeps}, "starts": []}))
    w0 = initial_guess(nlp, x_rest, 20)
    f = nlp.objective(w0)
    custom = nlp_derivatives(nlp, f)
    lam = np.random.default_rng(0).normal(size=nlp.g.numel())
    lagrangian = f + ca.dot(ca.DM(lam), nlp.g)
    H_auto = ca.Function("h", [nlp.w], [ca.triu(ca.hessian(lagrangian, nlp.w)[0])])(w0)
    J_auto = ca.Function("j", [nlp.w], [ca.jacobian(nlp.g, nlp.w)])(w0)
    H = custom["hess_lag"](w0, [], 1.0, lam)
    J = custom["jac_g"](w0, [])[1]
    dense = lambda M: np.asarray(ca.densify(M))
    assert np.max(np.abs(dense(H_auto))) > 1.0
    assert np.max(np.abs(dense(H) - dense(H_auto))) < 1e-10 * np.max(np.abs(dense(H_auto)))
    assert np.max(np.abs(dense(J) - dense(J_auto))) < 1e-10 * np.max(np.abs(dense(J_auto)))


@pytest.mark.parametrize("base", ["max_speed.yaml", "max_speed_from_rest.yaml"])
def test_stage_hessian_by_the_chain_rule_equals_casadis(base):
    """The stage Hessian built through the closed-form joint motion, the quadratures apart
    (gaitopt.optimize.derivatives, "The stage Hessian"), against CasADi's Hessian of the stage
    function without the quadrature rows, at random points, on the limit cycle and rising
    from rest: equal to rounding (both exact, the sums in another order: measured ~1e-15 of
    the largest entry), and fewer operations (23.6k against 42.2k on the shipped robot)."""
    import casadi as ca

    from gaitopt.optimize.derivatives import (quadrature_rows, stage_function, stage_hessian,
                                              stage_parameters)
    from gaitopt.optimize.driver import build_nlp

    nlp, _ = build_nlp(make_problem(base))
    F = stage_function(nlp, "F")
    rows_q, _ = quadrature_rows(nlp)
    others = [r for r in range(F.size1_out(0)) if not rows_q.start <= r < rows_q.stop]
    u, q = ca.SX.sym("u", F.size1_in(0)), ca.SX.sym("q", F.size1_in(1))
    lam = ca.SX.sym("lam", len(others))
    direct = ca.Function("direct", [u, q, lam],
                         [ca.triu(ca.hessian(ca.dot(lam, F(u, q)[others]), u)[0])])
    chained = stage_hessian(nlp, "chained")
    assert chained.n_instructions() < 0.7 * direct.n_instructions()
    rng = np.random.default_rng(3)
    qv = stage_parameters(nlp)
    for _ in range(3):
        uv = rng.normal(scale=0.5, size=u.numel())
        uv[-1] = rng.uniform(0.0, 2.0)                      # t [s]: into the rise from rest
        lv = rng.normal(size=len(others))
        A = np.asarray(ca.densify(direct(uv, qv, lv)))
        B = np.asarray(ca.densify(chained(uv, qv, lv)))
        assert np.max(np.abs(A)) > 1.0
        assert np.max(np.abs(A - B)) < 1e-12 * np.max(np.abs(A))


@pytest.mark.slow
def test_transient_closed_form_rise_and_integrated_oscillators_agree():
    """From rest, the CPG's closed-form rise against its ODE integrated at the nodes, on the
    same RK4 grid: the optima agree to RK4's error on the oscillators (~1e-5 here)."""
    # one start, no level constraint: the comparison is of the two transcriptions (the shipped
    # problem's extra starts and level window would triple the slow integrated solve, and
    # let the two land on different local optima)
    opt = {"horizon": 1.5, "final_window": 0.5, "level_window": False, "starts": [],
           "transcription": {"intervals": 48, "substeps": 1},
           "variables": {"phase_lags": {"fixed": True}, "fin_phase": {"fixed": True}},
           "solver": {"max_iter": 200},
           # NLP against NLP: no refinement (at h = 31 ms the fine grid finds the limits
           # exceeded between the nodes, and each transcription would be backed off alike
           # but re-solved to its own local optimum)
           "verification": {"max_refinements": 0}}
    a = run(make_problem("max_speed_from_rest.yaml", optimize={
        **opt, "transcription": {**opt["transcription"], "cpg": "closed_form"}}))
    b = run(make_problem("max_speed_from_rest.yaml", optimize={
        **opt, "transcription": {**opt["transcription"], "cpg": "integrated"}}))
    assert a.solved and b.solved        # (h = 31 ms: too coarse to pass the verification)
    assert a.solution.metrics["speed"] == pytest.approx(b.solution.metrics["speed"], rel=1e-3)


@pytest.mark.slow
def test_shipped_transient_problem_is_verified(tmp_path):
    """Run with --no-animation, which leaves race.gif out (a transient optimum always has
    one otherwise: its orbit starts from rest) and the report without it."""
    out = tmp_path / "out"
    code, summary = optimize_shipped("max_speed_from_rest.yaml", out, "--no-animation")
    assert code == 0, summary["verification"]["failures"]
    assert not (out / "race.gif").exists() and (out / "overlay.png").stat().st_size > 0
    assert "race.gif" not in (out / "report.md").read_text()
    comp = summary["comparison"]
    assert comp["optimised"]["forward_speed"] > comp["paper_gait"]["forward_speed"]
    # level_window: Z(end) = Z(window start) holds at the NLP's nodes; the CVODES re-simulation
    # (whose window figures these are) agrees with the nodes to the verified deviation, at most
    # 1e-3 of each state's range (Z spans < 0.1 m here): |net vertical speed| over the 1 s
    # window < 2 * 1e-3 * 0.1 m / 1 s. Without the constraint it climbs at 0.128 m/s.
    assert abs(comp["optimised"]["vertical_speed"]) < 2e-4
    # every start solved, and the one reported is the best of the successful ones
    starts = summary["starts"]
    assert len(starts) == 3 and sum(bool(s.get("chosen")) for s in starts) == 1
    chosen = next(s for s in starts if s.get("chosen"))
    assert chosen["objective"] == min(s["objective"] for s in starts if s["success"])
    # the reported objective: the chosen start's, or its last successful refinement's (the
    # limits between the nodes backed off and re-solved)
    refined = [r for r in chosen.get("refinements", []) if r["success"]]
    final = refined[-1]["objective"] if refined else chosen["objective"]
    assert final == summary["objective"]["value"]


def test_periodic_max_speed_does_not_depend_on_its_start():
    """Solved from the gait (1.65 Hz) and from 0.6 Hz, the periodic max-speed NLP reaches the
    same optimum. Tolerance 2e-3 relative: the spread of local optima measured between
    transcriptions of the same problem (0.15 %); a different basin would differ by far more
    (the transient problem's starts differ by 27 %)."""
    result = run(make_problem("max_speed.yaml", optimize={"starts": [{"frequency": 0.6}]}))
    starts = result.starts
    assert [s["start"] for s in starts] == [{}, {"frequency": 0.6}]
    assert all(s["success"] for s in starts)
    assert starts[1]["objective"] == pytest.approx(starts[0]["objective"], rel=2e-3)
    assert result.verified


def test_compare_limits_solves_the_problem_under_each_limit_setting():
    """optimize.compare_limits on a problem whose CPG parameters are all fixed, so that its
    optimum is the gait's orbit under every setting: one row per setting in order, the
    problem's own setting (envelope, start within limits) the result itself, each row under
    the limit model it names, the same orbit's speed in all three (IPOPT's tol 1e-8 on the
    same periodicity equations: 1e-6 relative), the box's use at most the envelope's, and
    the report's table."""
    fixed = {name: {"fixed": True} for name in ("frequency", "amplitudes", "phase_lags",
                                                "fin_phase")}
    problem = make_problem("max_speed_limit_settings.yaml", gait={"frequency": 1.5},
                           optimize={"variables": fixed, "limits": {"joint_angle": 1.5}})
    result = run(problem)
    rows = result.summary()["limit_models"]
    assert [r["setting"] for r in rows] == list(LIMIT_SETTINGS)
    assert [(r["limits_model"], r["startup"]) for r in rows] == list(LIMIT_SETTINGS.values())
    assert rows[2] == result.limit_model_row("envelope + start within limits")
    for r in rows:
        assert r["speed_m_s"] == pytest.approx(rows[2]["speed_m_s"], rel=1e-6)
        assert r["orbit_use_box"] <= r["orbit_use_envelope"]
    text = report_markdown(result.summary(), problem.name)
    table = text.split("## Limit settings")[1].split("## Figures")[0]
    assert sum(line.startswith("| box |") or line.startswith("| envelope")
               for line in table.splitlines()) == 3


def test_multipliers_warm_start_a_resolve_of_the_same_nlp():
    """A re-solve with the torque and speed limits backed off by 1 % (what the refinement
    does, gaitopt.optimize.driver.refine_limits), from the optimum's point: with IPOPT's
    multipliers too it reaches an optimum of the backed-off NLP next to the one from the
    point alone (to 1e-4 relative, a tenth of the ~1e-3 a 1 % tighter limit moves the
    objective by: measured 3e-8 apart under IPOPT's default initial push off the bounds,
    1e-2, and 2.1e-5 under gaitopt's 1e-6, nlp.BOUND_PUSH, whose solve from the point finds
    a neighbouring local optimum that is that much faster) in fewer iterations (measured
    11 against 32 and 27); multipliers of another shape are refused."""
    problem = make_problem("max_speed.yaml", optimize={"verification": {"settle_cycles": 0}})
    nlp, x_rest = build_nlp(problem)
    sol = nlp.solve(initial_guess(nlp, x_rest, 30))
    assert sol.success and sol.multipliers is not None
    assert sol.multipliers.lam_g.shape == (nlp.g.numel(),)
    backoff = {"tau_limit": 0.01, "dphi_limit": 0.01}
    cold = nlp.solve(sol.w, backoff=backoff)
    warm = nlp.solve(sol.w, backoff=backoff, multipliers=sol.multipliers)
    assert cold.success and warm.success
    assert warm.objective == pytest.approx(cold.objective, rel=1e-4)
    assert warm.objective > sol.objective            # tighter limits: slower (f = -speed)
    assert warm.iterations < cold.iterations
    # the slacks pushed inside their moved bounds (nlp.MOVED_BOUNDS_OPTIONS): the same
    # optimum (to 1e-8, IPOPT's tol; measured 5e-12) in fewer iterations (measured: 10
    # against 11 for the back-off above, 9 against 21 for 1 % of all three servo rows, the
    # refinement's kind)
    servo = {"tau_limit": 0.01, "dphi_limit": 0.01, "envelope_limit": 0.01}
    same = nlp.solve(sol.w, backoff=servo, multipliers=sol.multipliers)
    moved = nlp.solve(sol.w, backoff=servo, multipliers=sol.multipliers, bounds_moved=True)
    assert same.success and moved.success
    assert moved.objective == pytest.approx(same.objective, rel=1e-8)
    assert moved.iterations < same.iterations
    with pytest.raises(ValueError, match="multipliers of another NLP"):
        nlp.solve(sol.w, multipliers=Multipliers(sol.multipliers.lam_g[:-1],
                                                 sol.multipliers.lam_x))


def test_a_resolve_from_an_optimum_alone_starts_at_a_small_barrier():
    """A re-solve from an optimum's point alone under a 1 % back-off (the refinement's when a
    warm start is not used: gaitopt.optimize.driver.resolve_backed_off): from nlp.RESTART_MU
    it keeps to the optimum next to the point, the one the warm start with IPOPT's
    multipliers reaches, to 1e-6 relative (a twentieth of the 2.1e-5 to the neighbouring
    optimum the default barrier 0.1 finds from the point: the test above; IPOPT's tol is
    1e-8), in fewer iterations than from 0.1, where the barrier summed over the path rows
    first pulls the point back towards a slower gait. A start from an optimum takes no
    multipliers (ValueError)."""
    problem = make_problem("max_speed.yaml", optimize={"verification": {"settle_cycles": 0}})
    nlp, x_rest = build_nlp(problem)
    sol = nlp.solve(initial_guess(nlp, x_rest, 30))
    backoff = {"tau_limit": 0.01, "dphi_limit": 0.01}
    cold = nlp.solve(sol.w, backoff=backoff)
    warm = nlp.solve(sol.w, backoff=backoff, multipliers=sol.multipliers)
    near = nlp.solve(sol.w, backoff=backoff, from_optimum=True)
    assert cold.success and warm.success and near.success
    assert near.objective == pytest.approx(warm.objective, rel=1e-6)
    assert near.iterations < cold.iterations
    with pytest.raises(ValueError, match="without multipliers"):
        nlp.solve(sol.w, multipliers=sol.multipliers, from_optimum=True)


def test_a_guess_beyond_the_servo_limits_is_slowed_within_them():
    """The shipped max-speed gait (1.65 Hz, peak torque ~0.37 N*m) under servos of 0.15 N*m
    exceeds them about 2.5 times over; the periodic guess is slowed
    until the NLP's own servo rows at the guess are within the limits, its frequency lower,
    and a guess already within them is left as it was (the same w bit for bit)."""
    from gaitopt.optimize.driver import (FEASIBLE_MARGIN, build_nlp, initial_guess,
                                         servo_use)

    weak, _ = build_nlp(make_problem("max_speed.yaml", optimize={"limits": {"torque": 0.15}}))
    nlp, x_rest = build_nlp(make_problem("max_speed.yaml"))
    w_ok = initial_guess(nlp, x_rest, 20)
    nu_ref = nlp.unpack(w_ok)[0][nlp.tl.slice("frequency")][0]
    assert servo_use(nlp, w_ok) < 1
    assert servo_use(weak, w_ok) > 2                   # the same gait, weaker servos
    w = initial_guess(weak, x_rest, 20)
    nu = weak.unpack(w)[0][weak.tl.slice("frequency")][0]
    assert servo_use(weak, w) <= 1
    assert nu < nu_ref * math.sqrt(FEASIBLE_MARGIN / 2)  # slowed by at least sqrt(use)
    np.testing.assert_array_equal(initial_guess(nlp, x_rest, 20), w_ok)


# a gait whose body wave runs towards the head: it swims tail first (tests/test_verification.py)
TAIL_FIRST = {"gait": {"phase_lags": [-1.1, -1.1, -1.1]},
              "optimize": {"variables": {"phase_lags": {"min": -3.1416, "max": 3.1416}}}}


def test_a_start_swimming_tail_first_ends_at_zero_speed_unless_mirrored():
    """Why a tail-first start fails (gaitopt.optimize.heading): its level guess is the orbit
    turned by pi, which the heading row excludes, and IPOPT stops where the orbit's net
    displacement is zero, at a mean pitch that is not a multiple of pi: there a speed change
    moves the displacement along its own direction, which the level row forbids (a KKT point
    of the max-speed NLP). IPOPT reports success there; its speed is zero to IPOPT's tol 1e-8
    (1e-16 measured). The mirrored start (the driver's remedy) swims head first."""
    from gaitopt.optimize import heading
    from gaitopt.shooting import BODY

    nlp, x_rest = build_nlp(make_problem("max_speed.yaml", **TAIL_FIRST))
    w = initial_guess(nlp, x_rest, 30)
    assert heading.tail_first(nlp, w) and heading.forward_distance(nlp, w) < -0.05
    sol = nlp.solve(w)
    assert sol.success and abs(sol.metrics["speed"]) < 1e-6
    pitch = float(np.mean(sol.states[BODY["Theta"], :-1]))
    assert abs(math.sin(pitch)) > 0.1            # not level-and-moving: stationary
    p = heading.mirrored(nlp, nlp.p_ref)
    assert nlp.tl.unpack(nlp.theta_from_p(p))["phase_lags"] == pytest.approx([1.1] * 3)
    mirror = initial_guess(nlp, x_rest, 30, p)
    assert not heading.tail_first(nlp, mirror) and heading.forward_distance(nlp, mirror) > 0.05


def test_the_mirror_stays_within_the_phase_bounds():
    """Negated lags shifted by 2 pi into their bounds, or no mirror at all when they cannot
    be (the shipped bounds [0, pi]); the fins' phase negated when its bounds allow, kept
    when it is fixed; a head-first guess is solved as it is (no note)."""
    from gaitopt.optimize import heading

    wide = build_nlp(make_problem("max_speed.yaml", gait={"phase_lags": [-1.1, 2.0, -3.0]},
                                  optimize={"variables": {"phase_lags": {"min": -1.5,
                                                                         "max": 4.5}}}))[0]
    p = heading.mirrored(wide, wide.p_ref)
    theta = wide.tl.unpack(wide.theta_from_p(p))
    assert theta["phase_lags"] == pytest.approx([1.1, -2.0 + 2 * math.pi, 3.0])
    fixed = build_nlp(make_problem("max_speed.yaml", gait={"phase_lags": [-1.1] * 3},
                                   optimize={"variables": {
                                       "phase_lags": {"min": -3.1416, "max": 3.1416},
                                       "fin_phase": {"fixed": True}}}))[0]
    ref = fixed.tl.unpack(fixed.theta_from_p(fixed.p_ref))
    theta = fixed.tl.unpack(fixed.theta_from_p(heading.mirrored(fixed, fixed.p_ref)))
    assert theta["phase_lags"] == pytest.approx([1.1] * 3)
    assert theta["fin_phase"] == ref["fin_phase"]
    shipped, x_rest = build_nlp(make_problem("max_speed.yaml", gait={"phase_lags": [0.5] * 3}))
    assert heading.mirrored(shipped, shipped.p_ref) is None
    w = initial_guess(shipped, x_rest, 30)
    assert heading.forward_start(shipped, w, shipped.p_ref, lambda p: 1 / 0) == (w, None)


def optimize_cli(raw: dict, tmp_path, capsys) -> tuple[int, list[str], dict]:
    """`gaitopt optimize` of the problem ``raw`` (written to tmp_path): its exit code, its
    notice lines and its summary.json."""
    path = tmp_path / "problem.yaml"
    path.write_text(yaml.safe_dump(raw))
    code = main(["optimize", str(path), "--out", str(tmp_path / "out"), "--quiet",
                 "--no-animation"])
    notices = [line for line in capsys.readouterr().out.splitlines() if "notice" in line]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    return code, notices, summary


def test_a_tail_first_start_that_cannot_be_mirrored_starts_from_gentler_lags(tmp_path,
                                                                           capsys):
    """Lags of the forward sign that still swim tail first (0.6, 1.7, 2.3 rad on the
    shipped robot: -1.2 cm a cycle), under the shipped bounds [0, pi] that hold no mirror:
    solved from the lags halved (they swim head first), with a notice saying so, and the
    optimum verified and swimming forward (it was the zero-speed KKT point, not verified)."""
    from gaitopt.optimize import heading

    nlp, x_rest = build_nlp(make_problem("max_speed.yaml", gait={"phase_lags": [0.6, 1.7, 2.3]}))
    w = initial_guess(nlp, x_rest, 30)
    assert heading.tail_first(nlp, w) and heading.mirrored(nlp, nlp.p_ref) is None
    start, note = heading.forward_start(nlp, w, nlp.p_ref,
                                        lambda p: initial_guess(nlp, x_rest, 30, p))
    assert note["shrunk_by"] == 0.5 and not heading.tail_first(nlp, start)
    assert note["shrunk_phase_lags"] == pytest.approx([0.3, 0.85, 1.15])
    raw = yaml.safe_load((PROBLEMS / "max_speed.yaml").read_text())
    raw["robot"] = str((PROBLEMS / raw["robot"]).resolve())
    raw["gait"]["phase_lags"] = [0.6, 1.7, 2.3]
    code, notices, summary = optimize_cli(raw, tmp_path, capsys)
    assert code == 0
    assert len(notices) == 1 and "times 0.5" in notices[0]
    assert summary["status"] == "verified"
    assert summary["verification"]["figures"]["settled_forward_speed"] > 0.3


def test_a_tail_first_start_is_mirrored_with_a_notice_and_verified(tmp_path, capsys, max_speed):
    """`gaitopt optimize` from the gait of reversed lags (bounds widened to [-pi, pi]): one
    notice line says the start swims tail first and was mirrored, the optimum is verified by
    the same checks (from rest head first, settled speed, limits) and is the shipped
    problem's (its gait is the mirror; 2e-3 relative, the spread between local solves of one
    optimum: test_periodic_max_speed_does_not_depend_on_its_start)."""
    raw = yaml.safe_load((PROBLEMS / "max_speed.yaml").read_text())
    raw["robot"] = str((PROBLEMS / raw["robot"]).resolve())
    raw["gait"].update(TAIL_FIRST["gait"])
    raw["optimize"]["variables"].update(TAIL_FIRST["optimize"]["variables"])
    code, notices, summary = optimize_cli(raw, tmp_path, capsys)
    assert code == 0
    assert len(notices) == 1 and "swims tail first" in notices[0] and "mirrored" in notices[0]
    assert summary["status"] == "verified"
    note = summary["starts"][0]["tail_first"]
    assert note["mirrored"] and note["mirrored_phase_lags"] == pytest.approx([1.1] * 3)
    assert summary["verification"]["figures"]["settled_forward_speed"] > 0
    shipped = max_speed[2]["comparison"]["optimised"]["forward_speed"]
    assert summary["comparison"]["optimised"]["forward_speed"] == pytest.approx(shipped,
                                                                                rel=2e-3)


def test_a_failed_restart_from_an_optimum_is_tried_once_more_at_the_default_barrier():
    """solve_warm: a warm start that fails, then its start from the point alone at the small
    barrier (RESTART_MU) that fails too, gets one last start at IPOPT's default barrier; a
    start that succeeds is not repeated (stubbed solves: the order and options of each)."""
    from types import SimpleNamespace

    from gaitopt.optimize.driver import solve_warm

    class FakeNLP:
        def __init__(self, succeed_at):
            self.calls, self.succeed_at = [], succeed_at

        def solve(self, w, multipliers=None, from_optimum=False, **options):
            self.calls.append(("warm" if multipliers is not None else
                               "restart" if from_optimum else "default"))
            return SimpleNamespace(success=self.calls[-1] == self.succeed_at)

    nlp = FakeNLP("default")
    attempts = solve_warm(nlp, np.zeros(3), multipliers=object(), from_optimum=True)
    assert nlp.calls == ["warm", "restart", "default"] and attempts[-1].success
    nlp = FakeNLP("restart")
    assert solve_warm(nlp, np.zeros(3), None, from_optimum=True)[-1].success
    assert nlp.calls == ["restart"]
    nlp = FakeNLP("nothing")                      # not from an optimum: no third attempt
    solve_warm(nlp, np.zeros(3), object())
    assert nlp.calls == ["warm", "default"]
