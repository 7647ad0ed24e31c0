"""Running a calibration: the fit, its verification by simulation from rest, the result."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable


import numpy as np

from .. import __version__
from ..fromrest import (Criterion, SettleRule, failures, l_phases, perturbed_start,
                        phase_lock_error, settle)
from ..metrics import METRICS, Samples, peak_servo_usage
from ..model.dynamics import build_model
from ..model.parameters import Topology
from ..spec import Problem
from ..simulate import initial_state, parameter_vector
from .nlp import CalibrationNLP, Fit, quantity_value
from ..spec.calibrate import QUANTITIES
from .problem import Calibration


# --------------------------------------------------------------------------- run it
@dataclass
class CalibrationResult:
    calibration: Calibration
    fit: Fit
    simulated: dict[str, dict[str, float]]          # per mode, from rest, fitted values
    simulated_estimate: dict[str, dict[str, float]]  # per mode, from rest, the estimates
    simulated_quantities: dict[str, float]
    wall_time: float

    @property
    def residuals(self) -> dict[str, float]:
        return {name: (self.fit.quantities[name] - t.value) / t.value
                for name, t in self.calibration.spec.targets.items()}

    @property
    def residuals_simulated(self) -> dict[str, float]:
        return {name: (self.simulated_quantities[name] - t.value) / t.value
                for name, t in self.calibration.spec.targets.items()}

    @property
    def met(self) -> dict[str, bool]:
        """A target is met if both the NLP's and the simulation's residual are within its
        tolerance."""
        targets = self.calibration.spec.targets
        return {name: abs(self.residuals[name]) <= t.tolerance and
                abs(self.residuals_simulated[name]) <= t.tolerance
                for name, t in targets.items()}

    @property
    def agreement(self) -> dict[str, float]:
        """Relative difference simulation vs NLP, per target quantity."""
        return {name: (self.simulated_quantities[name] - v) / v
                for name, v in self.fit.quantities.items()}

    @property
    def criteria(self) -> list[Criterion]:
        """What ``verified`` requires: every target quantity's simulation agrees with the NLP,
        and every mode's run from rest (fitted values) is steady, swims forward and locks
        its phases from a kicked start (gaitopt.fromrest)."""
        V = self.calibration.spec.verification
        out = [Criterion(f"simulation_vs_nlp[{name}]", abs(d), V.agreement)
               for name, d in self.agreement.items()]
        for mode, fig in self.simulated.items():
            out += [Criterion(f"settled_steady[{mode}]", fig["settled_steady"], 0.5, "min"),
                    Criterion(f"settled_forward_speed[{mode}]", fig["forward_speed"], 0.0,
                              "min"),
                    Criterion(f"phase_lock_error_bound[{mode}]",
                              fig["phase_lock_error_bound"], V.phase_lock)]
        return out

    @property
    def failures(self) -> list[str]:
        return failures(self.criteria)

    @property
    def verified(self) -> bool:
        return not self.failures

    @property
    def status(self) -> str:
        if not self.fit.success:
            return "solver failed"
        if not self.verified:
            return "fitted, NOT verified by simulation"
        missed = [n for n, ok in self.met.items() if not ok]
        if missed:
            return "fitted, targets NOT met: " + ", ".join(missed)
        return "fitted, all targets met"

    def to_json(self) -> dict[str, Any]:
        cal, fit = self.calibration, self.fit
        targets = []
        for name, t in cal.spec.targets.items():
            q = QUANTITIES[name]
            targets.append({
                "name": name, "description": q.description, "unit": q.unit,
                "modes": list(cal.target_modes(name)),
                "target": t.value, "weight": t.weight, "tolerance": t.tolerance,
                "at_estimates_nlp": fit.initial_quantities[name],
                "achieved_nlp": fit.quantities[name],
                "achieved_simulation": self.simulated_quantities[name],
                "residual_nlp": self.residuals[name],
                "residual_simulation": self.residuals_simulated[name],
                "simulation_vs_nlp": self.agreement[name],
                "met": self.met[name]})
        params = []
        for p in cal.parameters:
            v = fit.values[p.path]
            params.append({"path": p.path, "unit": p.unit, "estimate": p.estimate,
                           "fitted": v, "min": p.min, "max": p.max,
                           "fitted_over_estimate": v / p.estimate if p.estimate else None,
                           "at_bound": next((b.rsplit(" ", 1)[-1] for b in fit.active_bounds
                                             if b.startswith(p.path + " ")), None)})
        return {
            "name": cal.name, "problem_file": cal.path, "gaitopt_version": __version__,
            "status": self.status,
            "parameters": params,
            "targets": targets,
            "objective": {"value": fit.objective, "form": "sum_i w_i ((y_i - y_i*) / y_i*)^2 "
                          "+ lambda sum_j ((theta_j - theta_j^est) / |theta_j^est|)^2",
                          "regularization": cal.spec.regularization},
            "sensitivities": {
                "definition": "(dy/y) / (dtheta/theta) at the fit, through the periodic "
                              "orbits (implicit-function theorem on the orbit equations)",
                "normalised": fit.sensitivities, "raw_SI": fit.sensitivities_raw},
            "solver": {"return_status": fit.status, "success": fit.success,
                       "iterations": fit.iterations, "solves": fit.solves,
                       "solve_time_s": fit.solve_time, "build_time_s": fit.build_time,
                       "wall_time_s": self.wall_time},
            "transcription": {"intervals": cal.spec.transcription.intervals,
                              "substeps": cal.spec.transcription.substeps,
                              "cpg": "closed-form limit cycle",
                              "peak_moment": "exact max over the K x substeps RK4 sample "
                                             "points (pinned arg-max with inequalities)",
                              "peak_sample": fit.peak_index,
                              "modes": list(cal.modes)},
            "verification": {
                "method": "forward simulation from rest (CVODES, CPG ODE) until steady, the "
                          "problem's tolerances; forward speed and peak |M_Theta| over the "
                          f"last {cal.problem.simulation.average_cycles} cycles; "
                          "peak_servo_envelope_usage: the servo envelope's largest use "
                          "(MODEL.md section 6), the whole run",
                "agreement_tolerance": cal.spec.verification.agreement,
                "from_rest": "until steady: the cycle-mean speed changes by < "
                             f"{cal.spec.verification.steady:g} per cycle over 3 cycles (cap "
                             f"{cal.spec.verification.max_settle_cycles} cycles, "
                             f"{cal.spec.verification.max_settle_seconds:g} s) and the creep "
                             "left (geometric bound from the cycle-to-cycle distances) below "
                             f"{cal.spec.verification.remainder:g} of the agreement and "
                             "phase-lock tolerances; phase lock from a start with every joint "
                             "pair but joint 1's kicked 0.5 rad, gated with its creep bound",
                "verified": self.verified, "failures": self.failures,
                "fitted": self.simulated, "estimates": self.simulated_estimate},
        }


# the figures of a simulation from rest: key -> (metric, window: "steady" the problem's
# averaging window, "all" the whole run)
SIM_FIGURES = {"forward_speed": ("speed", "steady"),
               "resultant_speed": ("resultant_speed", "steady"),
               "vertical_speed": ("vertical_speed", "steady"),
               "peak_abs_moment_steady": ("peak_moment", "steady"),
               "peak_abs_moment_all": ("peak_moment", "all"),
               "mean_pitch": ("mean_pitch", "steady")}
# the simulated value of each metric a target quantity names
SIM_QUANTITY = {"speed": "forward_speed", "peak_moment": "peak_abs_moment_steady"}


def from_rest_figures(problem: Problem, rule: SettleRule) -> dict[str, float]:
    """A gait from rest until steady (``rule``), its figures over the problem's averaging
    window, and the phase lock reached from a kicked start."""
    model = build_model(Topology.of(problem.robot))
    p = parameter_vector(problem, model)
    x0 = initial_state(problem, model, p)
    settings = problem.simulation
    run = settle(model, p, x0, rule, samples_per_cycle=settings.samples_per_cycle,
                 rtol=settings.rtol)
    kicked = settle(model, p, perturbed_start(x0, model, p), rule,
                    samples_per_cycle=settings.samples_per_cycle, rtol=settings.rtol)
    res = run.result
    w = res.window(settings.average_cycles)
    samples = {"steady": Samples.of(res, w), "all": Samples.of(res)}
    out = {key: METRICS[metric].value(samples[window])
           for key, (metric, window) in SIM_FIGURES.items()}
    nj = model.topology.n_joints
    servos = problem.robot.servos
    out["peak_servo_envelope_usage"] = peak_servo_usage(  # the whole run, start included
        samples["all"], servos.stall_torque, servos.no_load_speed, "envelope")
    out.update(window_start_s=float(res.time[w][0]), duration_s=float(res.time[-1]),
               settled_steady=float(run.steady and kicked.steady), settled_cycles=run.cycles,
               settled_last_change_per_cycle=float(np.max(run.last_changes(3))),
               settled_creep_bound=run.creep * rule.orbit_tolerance, kicked_cycles=kicked.cycles,
               phase_lock_error=phase_lock_error(l_phases(kicked.states[:, -1:], nj)[:, 0],
                                                 l_phases(x0[:, None], nj)[:, 0]),
               phase_lock_creep_bound=kicked.creep * rule.phase_tolerance)
    out["phase_lock_error_bound"] = out["phase_lock_error"] + out["phase_lock_creep_bound"]
    return out


def simulated_quantity(name: str, own: str, sims: dict[str, dict[str, float]]) -> float:
    """A target quantity from simulations from rest (forward speed, steady peak |M|)."""
    per_mode = {m: {metric: figures[key] for metric, key in SIM_QUANTITY.items()}
                for m, figures in sims.items()}
    return quantity_value(name, own, per_mode)


def calibration_settle_rule(V) -> SettleRule:
    """The steadiness rule of a calibration's check from rest, the optimiser's
    (:func:`gaitopt.optimize.verify.settle_rule`) with the calibration's tolerances: the
    creep of the motion measured in units of the agreement (the |v| row over its mean speed,
    speed_share 1: the agreement is relative to the speed), of the phases in units of
    ``phase_lock``; settled until it is below ``remainder`` of them."""
    return SettleRule(tolerance=V.steady, max_cycles=V.max_settle_cycles,
                      max_seconds=V.max_settle_seconds, remainder=V.remainder,
                      orbit_tolerance=V.agreement, phase_tolerance=V.phase_lock,
                      speed_share=1.0)


def run_calibration(cal: Calibration,
                    stage: Callable[[str], None] | None = None) -> CalibrationResult:
    """Fit, then verify by simulation from rest (fitted values and estimates)."""
    start = time.perf_counter()
    say = stage or (lambda text: None)
    say("building the NLP")
    nlp = CalibrationNLP(cal)
    fit = nlp.solve(say)
    say("verifying by simulation from rest")
    V = cal.spec.verification
    rule = calibration_settle_rule(V)
    sims = {m: from_rest_figures(cal.variant(fit.values, m), rule) for m in cal.modes}
    est = {m: from_rest_figures(cal.variant({}, m), rule) for m in cal.modes}
    own = cal.problem.spec.mode
    simq = {name: simulated_quantity(name, own, sims) for name in cal.spec.targets}
    return CalibrationResult(cal, fit, sims, est, simq, time.perf_counter() - start)
