"""From a validated problem to a verified optimum: guess, build, solve, verify, compare."""

from __future__ import annotations

import contextlib
import copy
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from .. import __version__
from ..metrics import (METRICS, Samples, evaluate, peak_servo_usage, plausibility_warnings,
                       stride_figures)
from ..model.dynamics import SwimmerModel, build_model
from ..model.parameters import Topology
from ..newest import Newest
from ..spec import Problem, ProblemError, start_problems
from ..shooting import orbit_guess, require_swimming
from ..fromrest import Settled
from ..simulate import (SimulationResult, initial_state, outputs_in_background,
                        parameter_vector, robot_mass, shared_simulator, simulate_parameters)
from . import backoff as backoffs
from .heading import forward_start, notice
from .nlp import GaitNLP, Limits, Multipliers, NLPSolution
from ..spec.optimize import SampledStarts
from .transcription import model_parameters
from .startup import (MAX_BACKOFF, SLOWEST, START_BACKOFFS, Startup, slowest_start,
                      start_backoff, start_within_limits, with_rate)
from .verify import Verification, verify
from .warm_start import WarmStart, nlp_shape, read_warm_start, warm_guess

# the comparison's figures of merit: key -> metric (gaitopt.metrics)
COMPARISON = {"forward_speed": "speed", "vertical_speed": "vertical_speed",
              "peak_abs_moment": "peak_moment", "rms_moment": "rms_moment",
              "peak_servo_torque": "peak_servo_torque", "peak_joint_speed": "peak_joint_speed",
              "energy_per_cycle": "energy_per_cycle", "cost_of_transport": "cost_of_transport",
              "frequency": "frequency"}


# cycles from rest of the initial guess's orbit and of the reference gait's baseline
GUESS_CYCLES = 30


@dataclass(frozen=True)
class OptimizationResult:
    problem: Problem
    solution: NLPSolution
    verification: Verification
    baseline: SimulationResult        # the problem's own gait, from rest, settled
    guess_metrics: dict[str, float]
    limits: Limits
    total_mass: float
    wall_time: float
    window_first: int                 # first node of the objective's window
    starts: tuple[dict, ...] = ()     # every start: its gait override and its solve's outcome
    startup: Startup | None = None    # startup: within_limits: the rise chosen
    limit_models: tuple[dict, ...] = ()   # compare_limits: the optimum under each setting
    compile_time: float = 0.0         # loading or compiling the stage derivatives [s]
    nlp_shape: dict[str, Any] = field(default_factory=dict)   # whose multipliers fit (warm_start)

    @property
    def solved(self) -> bool:
        return self.solution.success

    @property
    def verified(self) -> bool:
        return self.solution.success and self.verification.verified

    def solving(self) -> dict[str, float]:
        """IPOPT's work for this optimum: the chosen start's solve and the refinement's
        re-solves (``self.solution`` is the last of them, so its own iteration count and time
        are the last re-solve's alone)."""
        chosen = next((r for r in self.starts if r.get("chosen")), None)
        if chosen is None:
            return {"iterations": self.solution.iterations, "refine_iterations": 0,
                    "solve_time_s": self.solution.solve_time}
        steps = chosen.get("refinements", [])
        return {"iterations": chosen["iterations"],
                "refine_iterations": sum(r["iterations"] for r in steps),
                "solve_time_s": chosen["solve_time_s"] + sum(r["solve_time_s"] for r in steps)}

    def comparison(self) -> dict[str, dict[str, float]]:
        """The problem's own gait (its ``gait:``) against the optimum: steady-state figures of
        merit. The key ``paper_gait`` is kept for the result files Result.load reads; the
        gait is the paper's only where the problem sets the paper's values."""
        g, mass = self.problem.robot.gravity, self.total_mass
        orbit = self.verification.orbit
        if self.problem.spec.optimize.kind == "periodic":   # steady cycles against the orbit
            base = _figures(self.baseline, 3, mass, g)
            opt = _figures(orbit, 1, mass, g)
        else:                                             # both from rest, the same window
            first = self.solution_window_first()
            start, end = orbit.time[first], orbit.time[-1]
            t = self.baseline.time
            base = _figures(self.baseline, None, mass, g,
                            first=int(np.argmin(np.abs(t - start))),
                            last=int(np.argmin(np.abs(t - end))))
            opt = _figures(orbit, None, mass, g, first=first)
        return {"paper_gait": base, "optimised": opt}

    def plausibility(self) -> dict:
        """Body lengths per cycle, Strouhal number and cost of transport of the optimum (the
        verification's simulation over the objective's window), with warnings outside the
        ranges swimmers reach (gaitopt.metrics.PLAUSIBLE)."""
        orbit = self.verification.orbit
        w = slice(self.solution_window_first(), None)
        figures = stride_figures(orbit.points[:, :, w], orbit.time[w], orbit.frequency,
                                 len(self.problem.robot.body))
        figures["cost_of_transport"] = METRICS["cost_of_transport"].value(Samples.of(
            orbit, w, total_mass=self.total_mass, gravity=self.problem.robot.gravity))
        return {**figures, "warnings": plausibility_warnings(figures)}

    def solution_window_first(self) -> int:
        """First sample of the objective's window on the verification grid."""
        n = self.verification.orbit.time.size - 1
        return self.window_first * (n // self.problem.spec.optimize.transcription.intervals)

    def summary(self) -> dict:
        sol, ver = self.solution, self.verification
        return {
            "problem": self.problem.raw, "problem_file": self.problem.path,
            "gaitopt_version": __version__,
            "status": "verified" if self.verified else ("solved, not verified" if self.solved
                                                       else "solver failed"),
            "solver": {"return_status": sol.status, "success": sol.success,
                       **self.solving(),
                       "build_time_s": sol.build_time, "compile_time_s": self.compile_time,
                       "wall_time_s": self.wall_time},
            "objective": {"name": _objective_name(self.problem), "value": sol.objective},
            "parameters": {k: v.tolist() for k, v in sol.theta.items()},
            "parameter_units": {"frequency": "Hz", "amplitudes": "rad (R_j; joint amplitude "
                                "2 R_j)", "phase_lags": "rad", "fin_phase": "rad",
                                "angle_of_attack": "rad"},
            "nlp_metrics": sol.metrics, "initial_guess_metrics": self.guess_metrics,
            "active_constraints": sol.active,
            "limits": {"model": self.limits.model, "torque_N_m": self.limits.torque,
                       "joint_speed_rad_s": self.limits.joint_speed,
                       "joint_angle_rad": self.limits.joint_angle},
            "startup": {"setting": self.problem.spec.optimize.startup,
                        **(self.startup.to_dict() if self.startup else {})},
            "plausibility": self.plausibility(),
            "verification": ver.to_dict(),
            "comparison": self.comparison(),
            "starts": list(self.starts),
            **({"limit_models": list(self.limit_models)} if self.limit_models else {}),
        }

    def limit_model_row(self, label: str) -> dict:
        """This optimum's line of the limit settings' comparison: speed, what binds, the
        servo use on the orbit and on the start from rest (box: max(|tau|/tau_s,
        |dphi|/omega_0); envelope: the polygon, gaitopt.metrics.servo_usage)."""
        ver, L = self.verification, self.limits
        f = ver.figures

        def use(run, model):
            if run is None:
                return None
            return peak_servo_usage(Samples.of(run), L.torque, L.joint_speed, model)

        rate = (self.startup.convergence_rate if self.startup is not None
                else float(self.problem.cpg.convergence_rate))
        return {"setting": label, "limits_model": L.model,
                "startup": self.problem.spec.optimize.startup,
                "speed_m_s": f["simulated_speed"],
                "frequency_Hz": float(self.solution.theta["frequency"][0]),
                "binds": sorted(set(self.solution.active) - {"lifting", "continuity"}),
                "orbit_use_box": use(ver.orbit, "box"),
                "orbit_use_envelope": use(ver.orbit, "envelope"),
                "start_use_box": use(ver.settled, "box"),
                "start_use_envelope": use(ver.settled, "envelope"),
                "convergence_rate_1_s": rate,
                "body_lengths_per_cycle": self.plausibility()["body_lengths_per_cycle"],
                "verified": self.verified, "failures": list(ver.failures)}


def _objective_name(problem: Problem) -> str:
    obj = problem.spec.optimize.objective
    return obj if isinstance(obj, str) else "weighted: " + ", ".join(
        f"{w:g} x {n}" for n, w in obj.terms.items())


def _figures(res: SimulationResult, cycles: int | None, mass: float, g: float,
             first: int | None = None, last: int | None = None) -> dict[str, float]:
    """Figures of merit over the last ``cycles`` cycles, or over samples first..last."""
    if cycles is not None:
        n = res.time.size - 1
        span = min(cycles * res.samples_per_cycle, n) if res.samples_per_cycle else n
        w = slice(n - span, n + 1)
    else:
        w = slice(first, None if last is None else last + 1)
    return evaluate(COMPARISON, Samples.of(res, w, total_mass=mass, gravity=g))


def limits_for(problem: Problem) -> Limits:
    spec, servos = problem.spec.optimize.limits, problem.robot.servos
    return Limits(torque=spec.torque or servos.stall_torque,
                  joint_speed=spec.joint_speed or servos.no_load_speed,
                  joint_angle=spec.joint_angle, model=spec.model)


# the initial guess's servo rows: a periodic guess beyond them is slowed (feasible_frequency)
SERVO_ROWS = ("tau_limit", "dphi_limit", "envelope_limit")
FEASIBLE_TRIES = 4          # re-simulations of a guess slowed towards the servo limits
FEASIBLE_MARGIN = 0.95      # the slowed guess aims at this fraction of the limits


def initial_guess(nlp: GaitNLP, x_rest: np.ndarray, settle_cycles: int,
                  p: np.ndarray | None = None, feasible: bool = True) -> np.ndarray:
    """Node states from a simulation of a gait: the reference (the problem's own) unless the
    model parameters ``p`` of another start are given; its CPG parameters are clipped into
    the variables' bounds. A periodic guess whose gait exceeds the servo limits is slowed
    first (:func:`feasible_frequency`) unless ``feasible`` is False (the states of exactly
    that gait: a warm start's)."""
    model, K = nlp.model, nlp.K
    p = nlp.p_ref if p is None else p
    theta_bounds = nlp.wl.slice("theta")
    lo, hi = [b[theta_bounds] for b in nlp.bounds()]
    theta = np.clip(nlp.theta_from_p(p), lo, hi)

    def guess(theta: np.ndarray) -> np.ndarray:
        p_guess = np.asarray(model_parameters(model, theta, p)).ravel()
        if nlp.periodic:
            X = orbit_guess(model, p_guess, x_rest, K, max(settle_cycles, 5),
                            pitch=None if nlp.spec.level else nlp.spec.mean_pitch)
        else:
            sim = shared_simulator(model, "cvodes", rtol=1e-8, atol=1e-10)
            traj = sim.run(x_rest, p_guess, nlp.spec.horizon / K, K)
            X = traj[:model.n_states]
        return nlp.pack(theta, X[: nlp.n_x])

    w = guess(theta)
    return feasible_frequency(nlp, w, guess, lo, hi) if nlp.periodic and feasible else w


def servo_use(nlp: GaitNLP, w: np.ndarray) -> float:
    """The largest of the NLP's scaled servo rows (torque, joint speed, envelope; 1 is the
    limit) at w."""
    g = np.asarray(nlp.g_of(w, nlp.Y_fun(w))).ravel()
    rows = np.isin(np.asarray(nlp.g_names), SERVO_ROWS)
    return float(np.max(np.abs(g[rows]))) if rows.any() else 0.0


def feasible_frequency(nlp: GaitNLP, w: np.ndarray, guess: Callable[[np.ndarray], np.ndarray],
                       lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """A periodic guess w whose servo use u (:func:`servo_use`) exceeds 1, slowed: its
    frequency divided by sqrt(u / FEASIBLE_MARGIN) (within its bounds) and its orbit
    simulated again, at most FEASIBLE_TRIES times; w itself when within the limits.

    Why: the torques of inertia and of quadratic drag grow as the frequency squared at fixed
    amplitudes (joint speeds as the frequency), and the amplitudes cannot shrink below the
    relay bound. A robot of 16 posterior links at the shipped gait's 1.65 Hz uses 4.9 times
    its servos' torque; IPOPT started there spent 237 iterations under heavy Hessian
    regularisation (bench_coldstart), from the slowed guess (0.74 Hz, within 3 % of the
    limits) 140. Within the limits the guess is unchanged (the shipped problems')."""
    use = servo_use(nlp, w)
    for _ in range(FEASIBLE_TRIES):
        if use <= 1.0:
            break
        theta, _ = nlp.unpack(w)
        theta = theta.copy()
        k = nlp.tl.slice("frequency")
        slowed = float(np.clip(theta[k][0] / math.sqrt(use / FEASIBLE_MARGIN),
                               lo[k][0], hi[k][0]))
        if slowed >= theta[k][0]:
            break                                   # at its lower bound already
        theta[k] = slowed
        w = guess(theta)
        use = servo_use(nlp, w)
    return w


# The reference gait's run (the comparison's baseline, 30 cycles from rest), the newest few
# per process: a sweep's or a study's cases in one worker usually share the gait and differ in
# the optimisation's bounds or limits only (a copy each: the result's arrays are its own)
SHARED_BASELINES = 4
_BASELINES: Newest[SimulationResult] = Newest(SHARED_BASELINES)


def reference_run(model: SwimmerModel, p_ref: np.ndarray, x_rest: np.ndarray,
                  duration: float, names: tuple[str, ...]) -> SimulationResult:
    """The reference gait simulated for ``duration`` from ``x_rest`` (64 samples a cycle),
    computed once per process for the same robot, gait, start and duration."""
    key = (model.topology, np.asarray(p_ref, float).tobytes(),
           np.asarray(x_rest, float).tobytes(), float(duration), tuple(names))
    run = _BASELINES.get_or_make(key, lambda: simulate_parameters(
        model, p_ref, x_rest, duration, samples_per_cycle=64, joint_names=names))
    return copy.deepcopy(run)


def start_parameters(problem: Problem, model: SwimmerModel) -> list[tuple[dict, np.ndarray]]:
    """The model parameters of every start: the problem's gait, then each of
    ``optimize.starts`` merged into it, validated as a problem (ProblemError naming the start
    and the field)."""
    return [({}, parameter_vector(problem, model))] + [
        (override, parameter_vector(variant, model))
        for override, variant in start_problems(problem)]


def build_nlp(problem: Problem) -> tuple[GaitNLP, np.ndarray]:
    """The NLP of a problem with an ``optimize:`` section, and the robot's rest state."""
    spec = problem.spec.optimize
    if spec is None:
        raise ProblemError(f"{problem.path}: optimize: missing (the section that defines the "
                           "optimisation problem)")
    model: SwimmerModel = build_model(Topology.of(problem.robot))
    p_ref = parameter_vector(problem, model)
    x_rest = initial_state(problem, model, p_ref)
    held_fins = problem.spec.mode == "fish"          # held edge-on: see GaitNLP
    return GaitNLP(model, spec, p_ref, limits_for(problem), x_start=x_rest,
                   held_fins=held_fins), x_rest


def require_one_optimisation(problem: Problem) -> None:
    """Refuse a problem whose ``optimize:`` section asks for a study of many optimisations
    (sampled starts, ``optimize.starts: {sample: ...}``, or a Pareto front,
    ``optimize.pareto``): :func:`run` solves one problem from its gait and would ignore
    either. ProblemError naming the section and pointing at ``gaitopt optimize``
    (gaitopt.jobs.optimize_job, which runs studies through gaitopt.studies)."""
    opt = problem.spec.optimize
    if opt is None:
        return
    what = ("optimize.pareto" if opt.pareto is not None else
            "optimize.starts" if isinstance(opt.starts, SampledStarts) else None)
    if what is not None:
        raise ProblemError(f"{problem.path}: {what}: a study of many optimisations, not one "
                           "optimisation: run it with `gaitopt optimize` "
                           "(gaitopt.jobs.optimize_job)")


def run(problem: Problem, callback: Callable[[int, float, float], None] | None = None,
        stage: Callable[[str], None] | None = None,
        guess: WarmStart | None = None) -> OptimizationResult:
    """Optimise the problem's gait, verify the optimum, compare it with the problem's gait
    (and, with ``optimize.compare_limits``, solve it under each limit setting:
    :func:`compare_limit_settings`).

    ``guess``: an earlier optimum held in memory (a study's record) as the first start, in
    place of the problem's gait or ``optimize.initial_guess`` (the problem's gait stays the
    comparison's baseline).

    Raises
    ------
    ProblemError
        Bad input found before any solve: a study section (:func:`require_one_optimisation`),
        no ``optimize:`` section, an unreadable ``initial_guess``, a bad start.
    """
    require_one_optimisation(problem)
    t_start = time.perf_counter()
    say = stage or (lambda text: None)
    warm = guess if guess is not None else read_warm_start(problem)   # a bad folder:
                                                    # ProblemError, before any work
    say("building the NLP")
    nlp, x_rest = build_nlp(problem)
    spec, model, p_ref, limits = nlp.spec, nlp.model, nlp.p_ref, nlp.limits
    names = tuple(problem.robot.joint_names())
    nu_ref = require_swimming(model, p_ref, problem.path, "the reference gait",
                              "no initial guess to start the optimisation from")
    starts = start_parameters(problem, model)          # bad starts: ProblemError, early
    compiled = nlp.derivatives_mode() == "compiled"
    compiling = compiled and nlp.needs_compiling()
    new_shape = "compiling derivatives for this robot shape, first run only"
    # gcc works in other processes while this one makes the initial guess: the simulation's
    # right-hand side first (the guess's orbit needs it), then the stage derivatives
    with (nlp.derivatives_in_background() if compiled
          else contextlib.nullcontext(lambda: None)) as simulation_ready:
        say("simulating the initial guess" + (f" ({new_shape} meanwhile)" if compiling
                                               else ""))
        simulation_ready()
        settle = GUESS_CYCLES
        w0 = initial_guess(nlp, x_rest, settle)    # (a weighted objective's scale: kept)
        w_first, duals, note = w0, None, None
        if warm is not None:
            starts[0] = ({"initial_guess": warm.source or spec.initial_guess}, starts[0][1])
            first = warm_guess(nlp, warm, problem.path,
                               lambda p: nlp.unpack(initial_guess(nlp, x_rest, settle, p,
                                                                feasible=False))[1])
            w_first, duals, note = first.w, first.multipliers, first.note
        guess_metrics = nlp.metrics(w_first)
        if compiling:
            say(new_shape)
    solutions, records = [], []
    # the model's outputs compile on the core IPOPT leaves free; the first need of them is
    # the reference gait's run, after the solves
    with outputs_in_background(model) if compiled else contextlib.nullcontext():
        for i, (override, p0) in enumerate(starts):
            say("solving" if len(starts) == 1 else
                f"solving from start {i + 1}/{len(starts)} ({_describe(override)})")
            w = w_first if i == 0 else initial_guess(nlp, x_rest, settle, p0)
            tail = None
            if i > 0 or warm is None:           # (a warm start is an earlier optimum's orbit)
                w, tail = forward_start(nlp, w, p0,
                                        lambda p: initial_guess(nlp, x_rest, settle, p))
                if tail is not None:
                    say(notice(tail))
            attempts = solve_warm(nlp, w, duals if i == 0 else None, callback=callback,
                                  normalise_at=w0)
            solutions.append(attempts[-1])
            s = solutions[-1]
            records.append({"start": override, "return_status": s.status, "success": s.success,
                            # every attempt's work (a failed start from multipliers' too)
                            "iterations": sum(a.iterations for a in attempts),
                            "solve_time_s": sum(a.solve_time for a in attempts),
                            "objective": s.objective, "speed": s.metrics.get("speed"),
                            **({"tail_first": tail} if tail is not None else {}),
                            **({"warm_start": note + (
                                f"; from them IPOPT failed ({attempts[0].status} after "
                                f"{attempts[0].iterations} iterations), solved again from the "
                                "point alone" if len(attempts) > 1 else "")}
                               if i == 0 and note else {})})
    say("simulating the reference gait")
    baseline = reference_run(model, p_ref, x_rest, settle / nu_ref, names)
    ok = [i for i, s in enumerate(solutions) if s.success] or list(range(len(solutions)))
    best = min(ok, key=lambda i: solutions[i].objective)
    records[best]["chosen"] = True
    sol = solutions[best]
    within = (nlp.periodic and spec.startup == "within_limits"
              and spec.verification.settle_cycles > 0)
    early = within and nlp.tl.size > EARLY_START_CHECK_ABOVE
    sol, refinements, start_taken_out = refine_limits(nlp, sol, x_rest, names, say,
                                                      start_check=early)
    records[best]["refinements"] = refinements
    startup = start_run = None
    if within:
        say("slowing the CPG's rise until its start from rest is within limits")
        # a start's excess the refinement took out may be left: its slowest rise first
        sol, startup, start_run, more = start_within_limits_backed_off(
            nlp, sol, x_rest, names, say, slowest_first=start_taken_out)
        records[best]["refinements"] += more
    say("verifying by simulation")
    ver = verify(nlp, sol, x_rest, names, nominal=start_run)
    mass = robot_mass(problem.robot)
    result = OptimizationResult(problem=problem, solution=sol, verification=ver,
                                baseline=baseline, guess_metrics=guess_metrics, limits=limits,
                                total_mass=mass, wall_time=time.perf_counter() - t_start,
                                window_first=nlp.window_first, starts=tuple(records),
                                startup=startup,
                                compile_time=nlp.compile_time, nlp_shape=nlp_shape(nlp))
    if spec.compare_limits and nlp.periodic:
        result = replace(result, limit_models=compare_limit_settings(result, callback, stage))
    return result


# The refinement checks the start at the slowest rise before its first re-solve (refine_limits'
# start_check) only for NLPs of more CPG parameters than this. On small ones the run costs
# more than it could save (the shipped robot, 11 parameters: ~1.2 CPU s for the run against
# 0.17 s for the warm re-solve), and their starts pass at some rate (the 8-link robot's, 19,
# too); the 16-link robot (35), one run each at load 6-8: 135 + 111 iterations and 7 runs
# from rest with the check, 135 + 64 (the nodes) + 92 (the start) and 15 without.
EARLY_START_CHECK_ABOVE = 19


# the limit settings compare_limits tabulates: label -> (limits.model, startup)
LIMIT_SETTINGS = {"box": ("box", "free"), "envelope": ("envelope", "free"),
                  "envelope + start within limits": ("envelope", "within_limits")}


def compare_limit_settings(result: OptimizationResult,
                           callback: Callable[[int, float, float], None] | None = None,
                           stage: Callable[[str], None] | None = None) -> tuple[dict, ...]:
    """The result's problem solved under each of :data:`LIMIT_SETTINGS` (``optimize.
    compare_limits``), one :meth:`OptimizationResult.limit_model_row` each; the problem's own
    setting is the result itself, not solved twice."""
    problem = result.problem
    spec = problem.spec.optimize
    say = stage or (lambda text: None)
    own = (spec.limits.model, spec.startup)
    rows = []
    for label, (model, startup) in LIMIT_SETTINGS.items():
        if (model, startup) == own:
            rows.append(result.limit_model_row(label))
            continue
        say(f"comparing the limit settings: {label}")
        opt = spec.model_copy(update={"limits": spec.limits.model_copy(update={"model": model}),
                                      "startup": startup, "compare_limits": False})
        raw = copy.deepcopy(problem.raw)
        raw["optimize"]["limits"] = {**(raw["optimize"].get("limits") or {}), "model": model}
        raw["optimize"].update(startup=startup, compare_limits=False)
        variant = problem.model_copy(update={
            "spec": problem.spec.model_copy(update={"optimize": opt}), "raw": raw})
        rows.append(run(variant, callback, stage).limit_model_row(label))
    return tuple(rows)


# the fine grid's limit ratios (verification figures) and the NLP's path rows they bound
REFINED = {"peak_torque_over_limit": ("tau_limit",), "peak_joint_speed_over_limit":
           ("dphi_limit",), "peak_joint_angle_over_limit": ("phi_limit",),
           "peak_servo_usage": ("envelope_limit", "tau_limit", "dphi_limit")}


def refine_limits(nlp: GaitNLP, sol: NLPSolution, x_rest: np.ndarray,
                  names: tuple[str, ...], say: Callable[[str], None],
                  start_check: bool = False) -> tuple[NLPSolution, list[dict], bool]:
    """Limits between the nodes: while the fine grid finds a limit exceeded by more than the
    verification's ``constraint`` tolerance, tighten that limit's path rows by the excess
    found (back-off: the NLP's samples then sit that far inside, and the peak between them
    at the limit) and re-solve warm from the last solution (:func:`resolve_backed_off`), at
    most ``max_refinements`` times. The back-off adds to the one ``sol`` was solved with.
    Returns the last successful solution, a record of each step, and whether a re-solve took
    a start's excess out too (``start_check``, below: the start-up then runs its slowest
    rise first, :func:`start_up`).

    Measured on problems/max_speed.yaml (K = 40), a back-off of 0.2 % / 1 % / 5 % of the
    torque and speed limits re-solved from the optimum: 31 / 32 / 27 iterations from its
    point alone, 8 / 11 / 11 with its multipliers too; the optima agree to 3e-8 relative at
    0.2 % and 1 %, while at 5 % the warm start stops at a point 1.1e-4 worse (a nearby local
    optimum). The refinement's back-offs are the violations between the nodes, ~0.5 %.

    ``start_check`` (``startup: within_limits``): the first re-solve also takes out the
    excess of the start from rest at the slowest rise
    (:func:`gaitopt.optimize.startup.slowest_start`, :func:`~gaitopt.optimize.startup.
    start_backoff`) when even that start exceeds the limits (no rise rate would remove it)
    by more than the nodes' back-off: one re-solve for both instead of one each
    (:data:`EARLY_START_CHECK_ABOVE`)."""
    V = nlp.spec.verification
    records: list[dict] = []
    backoff: dict[str, float] = dict(sol.backoff)
    start_taken_out = False
    for _ in range(V.max_refinements):
        if not sol.success:
            break
        # (the fine grid's check, a stage of its own: it was counted in the one before)
        say("checking the limits between the nodes")
        fig = verify(nlp, sol, x_rest, names, from_rest=False).figures
        excess = {k: fig[k] - 1 for k in REFINED if k in fig and fig[k] - 1 > V.constraint}
        if not excess:
            break
        step: dict[str, float] = {}
        for key, over in excess.items():
            for row in REFINED[key]:
                if row != "envelope_limit" or nlp.limits.model == "envelope":
                    step[row] = max(step.get(row, 0.0), over)
        for row, over in step.items():       # every joint's rows (the peak is over all)
            backoff = backoffs.added(backoff, row, over, MAX_BACKOFF)
        say(f"refining the limits between the nodes ({len(records) + 1}/"
            f"{V.max_refinements})")
        start = {}
        if start_check and not records:     # the first re-solve takes out the start's
            v, run = slowest_start(nlp, sol, x_rest)    # excess too, if no rise would
            wanted = (start_backoff(nlp, run, sol.backoff, MAX_BACKOFF)
                      if v > V.constraint else {})
            now = {k: effective(backoff, k) for k in wanted}
            if any(b > now[k] for k, b in wanted.items()):
                start = {"start_limit_violation_rel": v}      # (the start's excess holds
                for k, b in wanted.items():                   # the nodes' one: max)
                    backoff[k] = max(now[k], b)
                start_taken_out = True
        # a start's back-off (~10 % for the 16-link robot) moves the bounds far: from the
        # point alone (FAR_BACKOFF)
        new, record = resolve_backed_off(nlp, sol, backoff,
                                         warm=warm_start_for(nlp, sol.backoff, backoff))
        records.append({"excess": excess, **start, **record})
        if not new.success:
            break
        sol = new
    return sol, records, start_taken_out


def effective(backoff: dict[str, float], key: str) -> float:
    """The back-off ``backoff`` gives the rows of ``key`` (a limit's, or one joint's of it:
    gaitopt.optimize.backoff)."""
    name, joint = backoffs.parse(key)
    return (backoffs.of_row(backoff, name, joint) if joint is not None
            else backoff.get(name, 0.0))


def solve_warm(nlp: GaitNLP, w: np.ndarray, multipliers: Multipliers | None,
               from_optimum: bool = False, **solve) -> list[NLPSolution]:
    """The NLP solved from ``w`` and IPOPT's ``multipliers`` (a primal-dual warm start), and
    again from ``w`` alone if that fails; from ``w`` alone without multipliers. Every
    attempt, in order (the last is the answer; their work is all counted).
    ``from_optimum``: ``w`` is an optimum of this NLP under other bounds, so that a start from
    it alone begins at a small barrier (gaitopt.optimize.nlp.RESTART_MU); if that fails too,
    once more at IPOPT's default barrier (the start from the point alone before RESTART_MU:
    measured faster, not shown to converge from every point)."""
    attempts = []
    if multipliers is not None:
        attempts.append(nlp.solve(w, multipliers=multipliers, **solve))
    if not attempts or not attempts[0].success:        # from the primal point
        attempts.append(nlp.solve(w, from_optimum=from_optimum, **solve))
        if from_optimum and not attempts[-1].success:
            attempts.append(nlp.solve(w, **solve))
    return attempts


# A back-off that moves no path row's bound by more than this (a fraction of the limit) is
# re-solved warm (gaitopt.optimize.nlp.WARM_START_OPTIONS: the last solution's multipliers,
# barrier 1e-6), a larger one from the point alone. Measured on the 16-link robot's start
# back-offs, re-solved from the same states (iterations): its first (joint 9's envelope by
# 9.6 %) does not converge warm in 150, nor from mu 1e-4; from mu 1e-3 and pushes 1e-6 in 69
# from one state and not in 100 from another (the first solve's multipliers re-read), so
# from the point alone (100); its second (joint 9's by 1.7 % more, joint 8's by 0.7 %) 18
# warm against 94, to a neighbouring optimum 2.3e-4 slower; its last (every servo row by
# 2.9 % more) 73 warm in one chain and not converged in 100 in another (then 96 from the
# point alone; that one is now always from the point alone: start_within_limits_backed_off).
# The refinement's back-offs between the nodes are ~0.5 %.
FAR_BACKOFF = 0.05


def warm_start_for(nlp: GaitNLP, old: dict[str, float], new: dict[str, float]) -> bool:
    """Whether a re-solve whose back-off moves from ``old`` to ``new`` starts warm: no path
    row's bound moves by more than :data:`FAR_BACKOFF`."""
    before, after = nlp.g_bounds(old)[1], nlp.g_bounds(new)[1]
    finite = np.isfinite(before) & np.isfinite(after)     # unbounded rows do not move
    moved = float(np.max(before[finite] - after[finite], initial=0.0))
    return moved <= FAR_BACKOFF


def resolve_backed_off(nlp: GaitNLP, sol: NLPSolution, backoff: dict[str, float],
                       warm: bool = True) -> tuple[NLPSolution, dict]:
    """``sol`` re-solved under the path limits tightened by ``backoff`` (the NLP is the
    same, only bounds move): ``warm``, from its point and IPOPT's multipliers (the slacks
    pushed inside the moved bounds, ``gaitopt.optimize.nlp.MOVED_BOUNDS_OPTIONS``), and from
    its point alone if that fails (``gaitopt.optimize.nlp.WARM_START_MAX_ITER``); from its
    point alone if not ``warm``. Returns the last attempt and a record of the work (every
    attempt's iterations and time summed).

    A warm start keeps to the optimum next to its point, where a start from the point alone
    may find a neighbouring one (the 16-link robot's second start back-off: 2.3e-4 slower
    warm than from the point alone at IPOPT's default barrier 0.1; :data:`FAR_BACKOFF`). The
    start from the point alone begins at the barrier RESTART_MU, a warm one whose bounds
    moved with its slacks pushed inside them (MOVED_BOUNDS_OPTIONS; gaitopt.optimize.nlp)."""
    attempts = solve_warm(nlp, sol.w, sol.multipliers if warm else None, from_optimum=True,
                          backoff=backoff, bounds_moved=backoff != sol.backoff)
    new = attempts[-1]
    return new, {"backoff": dict(backoff), "return_status": new.status,
                 "success": new.success,
                 "iterations": sum(a.iterations for a in attempts),
                 "solve_time_s": sum(a.solve_time for a in attempts),
                 "warm_start": warm, "warm_start_failed": warm and len(attempts) > 1,
                 "objective": new.objective}


def start_up(nlp: GaitNLP, sol: NLPSolution, x_rest: np.ndarray, slowest_first: bool
             ) -> tuple[NLPSolution, Startup, Settled]:
    """:func:`gaitopt.optimize.startup.start_within_limits`, or with ``slowest_first`` the
    start at the slowest rise run first (one run): if it fails, no rate passes (the
    bisection's monotonicity), and that is the outcome, without the bisection's runs, all of
    which would fail (the 16-link robot after its first back-off: 1 run instead of 8); if it
    passes, the bisection follows from a lower end known to pass. For a start expected to
    fail (one that failed before its last back-off); else the slowest rise, the longest run,
    is one run more than a bisection whose rates inside pass."""
    if not slowest_first:
        return start_within_limits(nlp, sol, x_rest)
    v, slow = slowest_start(nlp, sol, x_rest)
    a0 = float(nlp.model.layout.unpack(sol.p)["convergence_rate"][0])
    if v > nlp.spec.verification.constraint:
        return (replace(sol, p=with_rate(nlp, sol.p, a0 * SLOWEST)),
                Startup(a0 * SLOWEST, a0, v, False, 1), slow)
    new, chosen, run = start_within_limits(nlp, sol, x_rest, slowest=(v, slow))
    return new, replace(chosen, runs=chosen.runs + 1), run


def start_within_limits_backed_off(nlp: GaitNLP, sol: NLPSolution, x_rest: np.ndarray,
                                   names: tuple[str, ...], say: Callable[[str], None],
                                   slowest_first: bool = False
                                   ) -> tuple[NLPSolution, Startup, Settled, list[dict]]:
    """The start-up (:func:`gaitopt.optimize.startup.start_within_limits`), and when no rise
    rate brings the start from rest within the limits, the optimum changed: the limits the
    start at the slowest rise exceeds backed off by its excess, joint by joint and limit by
    limit (:func:`gaitopt.optimize.startup.start_backoff`), re-solved, refined between the
    nodes and started again, at most :data:`~gaitopt.optimize.startup.START_BACKOFFS` times,
    the last time for every joint (the whole gait scaled back by the start's largest servo
    use: a single joint's start peak follows its own limit only partly, so back-offs joint
    by joint shrink the excess by about half a round, measured on the 16-link robot, where
    the whole gait's took it out at once). Between two back-offs the start at the slowest
    rise is run first (one run): if it still fails, no rate would pass, and the next
    back-off follows without the bisection; so too before the first, with
    ``slowest_first`` (:func:`start_up`: the refinement already took a start's excess out,
    which may be left).

    Why a back-off and not a slower rise: the CPG's rise from rest passes through the gait
    with every amplitude scaled by r / R < 1, and such a gait's *steady* cycle can use more
    of a servo than the optimum's own (the 16-link max-speed optimum of bench_coldstart: at
    0.8 of its amplitudes joint 9's envelope use is 1.056 on its steady cycle, against 0.993
    at full amplitude), which no rate of the rise removes (its start was 1.092 at a/64:
    ``python tools/startup_diagnosis.py --links 16``).
    Returns the solution, its start-up, the start's run at the chosen rate and a record of
    each back-off's re-solves (``reason``: ``start from rest``)."""
    sol, chosen, run = start_up(nlp, sol, x_rest, slowest_first)
    records: list[dict] = []
    for i in range(START_BACKOFFS):
        if chosen.within or not sol.success:
            break
        last = i == START_BACKOFFS - 1     # the whole gait's back-off (start_backoff)
        backoff = start_backoff(nlp, run, sol.backoff, MAX_BACKOFF, per_joint=not last)
        say(f"backing the limits off by the start's excess ({i + 1}/{START_BACKOFFS}"
            + (", every joint" if last else ", the joints it exceeds") + ")")
        # The whole gait's back-off (the last) from the point alone, at the small barrier
        # gaitopt.optimize.nlp.RESTART_MU, never warm: it moves every servo row, active or
        # not, by the same few per cent, and the warm start from the earlier multipliers
        # converged in some chains of the 16-link robot and stalled at WARM_START_MAX_ITER
        # in others (73 and 58 iterations; 100 wasted, then 96 from the point at IPOPT's
        # default barrier, or 56 from RESTART_MU), while from the point alone at RESTART_MU
        # it took 56 where the warm start stalled and 44 where it converged in 58 (the same
        # optimum to 4e-14).
        warm = not last and warm_start_for(nlp, sol.backoff, backoff)
        new, record = resolve_backed_off(nlp, sol, backoff, warm=warm)
        records.append({"reason": "start from rest", "per_joint": not last,
                        "start_limit_violation_rel": chosen.start_violation_rel, **record})
        if not new.success:
            break
        new, more, _ = refine_limits(nlp, new, x_rest, names, say)
        records += more
        say("slowing the CPG's rise until its start from rest is within limits")
        # another back-off may follow: its slowest rise first (the bisection only if it
        # passes)
        sol, chosen, run = start_up(nlp, new, x_rest, slowest_first=not last)
    return sol, chosen, run, records


def _describe(override: dict) -> str:
    return ", ".join(f"{k} = {v}" for k, v in override.items()) or "the problem's gait"
