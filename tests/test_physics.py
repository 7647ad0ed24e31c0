"""Invariants of the mechanics and the hydrodynamics (MODEL.md section 7).

Tolerances. The adaptive runs use rtol = 1e-10, atol = 1e-12. A tolerance-controlled
integrator keeps the *local* error per step below rtol*|x| + atol; the global error after
N ~ 1e3-1e4 steps of a non-stiff problem is typically 10-1000 times that. We therefore accept
1e3 * rtol times the natural scale of the quantity (length 0.7 m, speed 0.5 m/s, energy of the
run) unless a test states otherwise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaitopt.model.dynamics import build_model
from gaitopt.model.parameters import Topology
from gaitopt.simulate import initial_state, parameter_vector, simulate

from .conftest import make_problem

RTOL, ATOL = 1e-10, 1e-12
FINE = {"rtol": RTOL, "atol": ATOL}
GLOBAL = 1e3 * RTOL          # global / local error allowance, see the module docstring
NO_DRAG = {"hydrodynamics": {"normal_coefficient": 0.0, "axial_coefficient": 0.0}}


def test_free_floating_chain_keeps_centre_of_mass_and_zero_angular_momentum():
    problem = make_problem(robot_overrides=NO_DRAG, simulation={"duration": 3.0, **FINE})
    result = simulate(problem)
    com = result.outputs["com"]
    drift = np.max(np.linalg.norm(com - com[:, :1], axis=0))
    L = result["angular_momentum"]
    # the joints really move: the test is not vacuous
    assert np.max(np.abs(result.outputs["phi"])) > 0.2
    assert np.max(np.abs(result["dX"])) > 1e-3
    length, momentum_scale = 0.7, 4.4 * 0.7 * 0.5          # m; kg m^2/s (m L v)
    assert drift < GLOBAL * length
    assert np.max(np.abs(L)) < GLOBAL * momentum_scale


def test_coasting_with_axial_drag_matches_the_analytic_solution():
    u0 = 0.5
    problem = make_problem(
        robot_overrides={"hydrodynamics": {"normal_coefficient": 0.0, "smoothing_speed": 1e-9}},
        gait={"drive": {"left": 0.5, "right": 0.5}},          # d < 1: the CPG rests
        simulation={"duration": 4.0, **FINE, "initial": {"velocity": [u0, 0.0, 0.0]}})
    robot = problem.robot
    result = simulate(problem)
    mass = robot.head.mass + sum(b.mass for b in robot.body) + robot.fins.count * robot.fins.mass
    k = 0.5 * robot.water_density * robot.hydrodynamics.axial_coefficient \
        * robot.head.cross_section * (1 + robot.hydrodynamics.friction_ratio)
    exact = u0 / (1 + k * u0 * result.time / mass)
    assert np.max(np.abs(result.outputs["phi"])) == 0.0
    assert exact[-1] < 0.8 * u0                     # drag acted noticeably
    # smoothing error (eps/v)^2 / 2 < 1e-17: the comparison is limited by the integrator
    assert np.max(np.abs(result["dX"] - exact)) < GLOBAL * u0
    assert np.max(np.abs(result["Z"])) < GLOBAL * 0.7


def test_energy_balance_joint_work_equals_kinetic_energy_plus_dissipation():
    problem = make_problem(simulation={"duration": 3.0, **FINE})
    result = simulate(problem)
    T, V = result["kinetic_energy"], result["potential_energy"]
    balance = result.work - (T - T[0]) - (V - V[0]) - result.dissipated
    scale = result.work[-1]
    assert scale > 0.01                            # the joints did real work
    assert result.dissipated[-1] > 0.5 * scale     # most of it went into the water
    assert np.max(np.abs(balance)) < GLOBAL * scale


def test_mirror_gait_mirrors_the_motion():
    base = make_problem(simulation={"duration": 3.0, **FINE})
    mirror = make_problem(gait={"initial_phase": math.pi}, simulation={"duration": 3.0, **FINE})
    a, b = simulate(base), simulate(mirror)
    assert np.max(np.abs(a.outputs["phi"] + b.outputs["phi"])) < GLOBAL
    assert np.max(np.abs(a["Z"])) > 1e-3           # there is vertical motion to mirror
    assert np.max(np.abs(a["X"] - b["X"])) < GLOBAL * 0.7
    assert np.max(np.abs(a["Z"] + b["Z"])) < GLOBAL * 0.7
    assert np.max(np.abs(a["Theta"] + b["Theta"])) < GLOBAL


def test_cpg_reaches_its_closed_form_limit_cycle():
    """phi_j -> 2 R_j cos(2 pi nu t + psi_j): frequency, amplitude and the set phase lags."""
    lags = [0.4, 0.7, 1.1]
    problem = make_problem(gait={"phase_lags": lags, "fin_phase": 0.3},
                           simulation={"duration": 3.0, **FINE})
    result = simulate(problem)
    nu = problem.cpg.frequency(5.0)
    R = np.array(problem.cpg.amplitude_scales) * problem.cpg.amplitude(5.0)
    psi = np.concatenate([[0.0], -np.cumsum(lags), [-0.3]])
    t = result.time
    steady = t >= 2.0
    expected = 2 * R[:, None] * np.cos(2 * np.pi * nu * t[None, :] + psi[:, None])
    # amplitude converges as (1 + a t / 2) exp(-a t / 2) with a = 20/s: < 5e-8 R after 2 s
    err = np.abs(result.outputs["phi"][:, steady] - expected[:, steady])
    assert np.max(err) < 1e-6
    assert result.frequency == pytest.approx(1.65)


def test_cpg_rests_below_drive_low():
    problem = make_problem(gait={"drive": {"left": 0.9, "right": 0.9}},
                           simulation={"duration": 2.0})
    result = simulate(problem)
    assert result.frequency == 0.0
    assert np.max(np.abs(result.outputs["phi"])) == 0.0
    assert np.max(np.abs(result["X"])) == 0.0


def test_unequal_drives_bias_the_joints():
    """d_l != d_r: phi oscillates about R_l - R_r, with amplitude R_l + R_r."""
    problem = make_problem(gait={"drive": {"left": 3.0, "right": 4.0}},
                           simulation={"duration": 3.0, **FINE})
    result = simulate(problem)
    c = problem.cpg
    scale = np.array(c.amplitude_scales)[:, None]
    steady = result.time >= 2.0
    # the mean over whole cycles of a cosine vanishes: what remains is the offset
    n = (np.count_nonzero(steady) - 1) // result.samples_per_cycle * result.samples_per_cycle
    mean = np.mean(result.outputs["phi"][:, steady][:, :n], axis=1, keepdims=True)
    assert np.allclose(mean, scale * (c.amplitude(3.0) - c.amplitude(4.0)), atol=1e-6)


def test_inverse_dynamics_agrees_with_the_full_forward_dynamics():
    """tau from the reduced model, fed to the full (3 + n_j)-DOF dynamics, gives ddphi back.

    Both solve linear systems in the mass matrix, so they agree to cond(M) * machine epsilon
    (times a factor 100 for the symbolic elimination); the small fin inertia makes M
    ill-conditioned (cond ~ 1e5-1e6), hence a tolerance computed from cond(M), not 1e-12.
    """
    import casadi as ca
    problem = make_problem()
    model = build_model(Topology.of(problem.robot))
    p = parameter_vector(problem, model)
    rng = np.random.default_rng(1)
    nj = model.topology.n_joints
    for _ in range(20):
        s = np.concatenate([rng.normal(0, 0.3, 3), rng.normal(0, 0.4, nj)])
        ds = rng.normal(0, 1.0, 3 + nj)
        ddphi = rng.normal(0, 20.0, nj)
        ddq, tau = (np.asarray(v).ravel() for v in model.inverse(s, ds, ddphi, p))
        dds = np.asarray(model.forward_full(s, ds, tau, p)).ravel()
        ds_sym = ca.SX.sym("ds", 3 + nj)
        T = model.energy(s, ds_sym, p)[0]
        M = np.array(ca.evalf(ca.substitute(ca.hessian(T, ds_sym)[0], ds_sym, ds)))
        tol = 100 * np.linalg.cond(M) * np.finfo(float).eps
        scale = np.max(np.abs(ddphi))
        assert np.max(np.abs(dds[3:] - ddphi)) < tol * scale
        assert np.max(np.abs(dds[:3] - ddq)) < tol * scale


@pytest.mark.slow
def test_torques_replayed_open_loop_reproduce_the_prescribed_joint_motion():
    """Independent path: integrate the full dynamics driven by the recorded torques.

    The torques of a reduced simulation are interpolated (cubic spline) and drive all 3 + n_j
    coordinates; the joints are free, so an error in tau shows as drift of phi. The residual
    is the interpolation of tau: measured max |dphi| over 1.5 s was 1.1e-3, 2.4e-5 and
    4.3e-6 rad at 128, 256 and 512 samples per cycle. At 512 we allow 2e-5 rad; a torque
    1 % off (e.g. a dropped Coriolis term) drifts by more than 1e-3 rad.
    """
    pytest.importorskip("scipy")
    from scipy.integrate import solve_ivp
    from scipy.interpolate import CubicSpline

    # the estimated robot: the measurements above were made with it
    problem = make_problem(simulation={"duration": 1.5, "samples_per_cycle": 512, **FINE},
                           robot="robots/ding2011_estimated.yaml")
    model = build_model(Topology.of(problem.robot))
    p = parameter_vector(problem, model)
    ref = simulate(problem)
    fins = problem.robot.fins.count
    tau_gen = ref.outputs["tau"].copy()
    tau_gen[-1] *= fins                          # per servo -> generalised (both fins)
    spline = CubicSpline(ref.time, tau_gen.T)
    nj = model.topology.n_joints

    def rhs(t, y):
        s, ds = y[: 3 + nj], y[3 + nj:]
        return np.concatenate([ds, np.asarray(model.forward_full(s, ds, spline(t), p)).ravel()])

    x0 = initial_state(problem, model, p)
    y0 = np.concatenate([x0[:3], np.zeros(nj), x0[3:6], np.zeros(nj)])
    sol = solve_ivp(rhs, (0, ref.time[-1]), y0, t_eval=ref.time, rtol=1e-10, atol=1e-12)
    assert sol.success
    phi = sol.y[3: 3 + nj]
    assert np.max(np.abs(ref.outputs["phi"])) > 0.1
    assert np.max(np.abs(phi - ref.outputs["phi"])) < 2e-5      # rad, vs amplitudes ~0.3 rad
    assert np.max(np.abs(sol.y[0] - ref["X"])) < 2e-5           # m
    # the check has teeth: torques 1 % too small drift visibly
    weak = CubicSpline(ref.time, 0.99 * tau_gen.T)
    off = solve_ivp(lambda t, y: np.concatenate([y[3 + nj:], np.asarray(model.forward_full(
        y[: 3 + nj], y[3 + nj:], weak(t), p)).ravel()]), (0, ref.time[-1]), y0,
        t_eval=ref.time, rtol=1e-8, atol=1e-10)
    assert np.max(np.abs(off.y[3: 3 + nj] - ref.outputs["phi"])) > 1e-3


def test_smoothing_epsilon_does_not_change_the_speed():
    speeds = []
    for eps in (1e-3, 1e-4):
        problem = make_problem(robot_overrides={"hydrodynamics": {"smoothing_speed": eps}},
                               simulation={"duration": 6.0})
        speeds.append(simulate(problem).average_speed(3)["forward"])
    assert speeds[0] > 0.01
    assert abs(speeds[0] - speeds[1]) < 1e-3 * abs(speeds[1])


def test_rk4_agrees_with_cvodes_at_the_documented_step():
    """The NLP's integrator at its default step (2.5 ms, ~240 steps per cycle) on the paper
    gait: average speed within 0.1 % and states within 1e-4 of CVODES at rtol 1e-8."""
    problem = make_problem(simulation={"duration": 6.0})
    a = simulate(problem, method="cvodes")
    b = simulate(problem, method="rk4")
    sa, sb = a.average_speed(3)["forward"], b.average_speed(3)["forward"]
    assert abs(sa - sb) < 1e-3 * abs(sa)
    assert np.max(np.abs(a.states[:6] - b.states[:6])) < 1e-4
