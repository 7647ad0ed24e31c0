"""Independent check of an optimum: the adaptive integrator on the full model (CPG ODE included).

The NLP integrates with fixed-step RK4 and (for periodic gaits) the CPG's closed form; the
check integrates the CPG's ODE with the body by CVODES at a tight tolerance from the optimised
initial state, on a grid ``grid_per_interval`` times finer than the shooting grid, and reports:

- the largest deviation of the simulated states from the NLP's nodes, each state scaled by its
  range over the motion (so angles, positions and rates compare alike);
- the objective and average speed recomputed from the simulation, with relative errors;
- the largest violation of the torque, joint-speed and joint-angle limits on the fine grid,
  relative to the limit (so violations between the nodes are caught), under the limits'
  model (``envelope``: the servo's torque-speed line too, reported as ``peak_servo_usage``);
- for periodic gaits, the orbit's heading (its mean pitch within pi/2 of the target: a
  pi-turned orbit swims tail first), and two runs from rest, each until steady (the cycle-mean
  speed changes by < ``steady`` per cycle over 3 cycles, and the creep left, bounded
  geometrically from the cycle-to-cycle distances, is below ``remainder`` of the tolerances:
  :func:`gaitopt.fromrest.creep_bound`; capped at ``max_settle_cycles`` and
  ``max_settle_seconds``): one with the CPG at the optimum's phase biases (the robot's start:
  its settled forward speed must be > 0, its speed the claimed one, its last cycle the orbit's
  after phase alignment on joint 1's oscillator, and its peaks within the limits if
  ``startup: within_limits``), and one with every joint pair but joint 1's kicked 0.5 rad off
  its bias: the settled phase differences must be the optimised ones (a joint with amplitude
  ~0 relays no coupling, and the joints behind it keep their kick). The distance to the orbit
  and the phase lock are gated as bounds on the *limit* the run approaches: the last cycle's
  figure plus the creep bound (``settled_orbit_deviation_bound``, ``phase_lock_error_bound``),
  so that a run stopped while still creeping neither fails a reachable orbit nor passes an
  unreachable one.

Every gate is a :class:`gaitopt.fromrest.Criterion` from :func:`gating_criteria` (a pure
function of the figures), and every failed one is named in ``failures``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..limits import MAX_INTERVALS, MAX_NLP_STEPS
from ..metrics import OBJECTIVES, Samples, evaluate, peak_servo_usage
from ..fromrest import (Criterion, SettleRule, Settled, aligned_orbit_difference, failures,
                        heading_error, l_phases, motion_rows, perturbed_start, phase_lock_error,
                        row_scales, settle)
from ..shooting import BODY, N_BODY_STATES
from ..simulate import SimulationResult, evaluate_outputs, map_samples, shared_simulator
from .nlp import GaitNLP, Limits, NLPSolution

# the figures recomputed from the simulation: the NLP's metric of the same name
# the orbit's mean pitch may differ from its target by less than a quarter turn: a pi-turned
# orbit swims tail first (MODEL.md section 7)
HEADING = math.pi / 2
RECOMPUTED = {name: name for name in ("speed", "peak_moment", "rms_moment",
                                      "energy_per_distance")}
# what a periodic optimum's verification leaves out with settle_cycles: 0. Said in the
# summary and the report beside "verified": the orbit was checked, not that the robot reaches
# it (MODEL.md section 7). Measured: max_speed.yaml with a free angle of attack is refused by
# the runs from rest (settled speed 6.9 % off the claimed one), and with settle_cycles: 0 the
# same optimum read "Verified: True" with no word of what was not checked.
NOT_FROM_REST = ("runs from rest (optimize.verification.settle_cycles is 0): the orbit is "
                 "checked, not that the robot reaches it from rest (heading, settled speed, "
                 "phase lock)")
START_FREE = ("the start's limits (optimize.startup: free): the run from rest exceeds them "
              "by {:.1%} before it settles on the orbit (startup: within_limits makes them a "
              "condition of verified)")
# (max_speed_from_rest.yaml's optimum run on to 30 s uses 1.007 of its servo envelope, a
# reactive 3-link robot's fastest 3 s start 1.057: the robot keeps accelerating)
BEYOND_HORIZON = ("the gait past the horizon (the CPG runs it on): the limits are checked "
                  "over optimize.horizon only, and the robot, still accelerating, may exceed "
                  "them after it")


def not_checked(periodic: bool, settle_cycles: int, startup: str, start_excess: float,
                tolerance: float) -> tuple[str, ...]:
    """The checks a problem leaves out, each with what it leaves unknown (said beside
    ``verified``): a periodic orbit not run from rest; a transient gait past its horizon
    (the claim is the horizon's; a gait kept on after it was verified as within limits); and
    a free start (``startup: free``) whose run from rest exceeds the limits by more than
    ``tolerance`` (``start_excess``, relative): max_speed_reactive.yaml's start uses 1.30 of
    its servo envelope, a reactive robot's in fish mode 1.19, beside "Verified: True" alone."""
    if not periodic:
        return (BEYOND_HORIZON,)
    if settle_cycles == 0:
        return (NOT_FROM_REST,)
    if startup == "free" and start_excess > tolerance:
        return (START_FREE.format(start_excess),)
    return ()


@dataclass(frozen=True)
class Verification:
    verified: bool
    figures: dict[str, float]
    tolerances: dict[str, float]
    failures: list[str] = field(default_factory=list)
    orbit: SimulationResult | None = None        # the fine-grid simulation of the optimum
    settled: SimulationResult | None = None      # periodic: from rest until steady
    kicked: Settled | None = None                # periodic: from rest, phases kicked (its
                                                 # outputs evaluated only if asked for)
    criteria: tuple[Criterion, ...] = ()
    skipped: tuple[str, ...] = ()                # checks the problem turned off, and why
                                                 # that matters (said beside ``verified``)
    hint: str = ""                               # what to change if a grid criterion
                                                 # failed (:func:`grid_hint`)

    def to_dict(self) -> dict:
        return {"verified": self.verified, "figures": self.figures,
                "tolerances": self.tolerances, "failures": self.failures,
                "skipped": list(self.skipped), "hint": self.hint,
                "criteria": [{"name": c.name, "value": c.value, "bound": c.bound,
                              "needs": "<=" if c.sense == "max" else ">",
                              "passed": c.passed} for c in self.criteria]}


def objective_value(spec_objective, metrics: dict[str, float]) -> dict[str, float]:
    """The values of the objective's metrics (each term of a weighted objective)."""
    names = (spec_objective.terms if not isinstance(spec_objective, str)
             else {spec_objective: 1.0})
    return {OBJECTIVES[n].metric: metrics[OBJECTIVES[n].metric] for n in names}


def verify(nlp: GaitNLP, sol: NLPSolution, x_rest: np.ndarray,
           joint_names: tuple[str, ...], from_rest: bool = True,
           nominal: Settled | None = None) -> Verification:
    """Check the optimum (module docstring); ``from_rest`` False skips the runs from rest
    (the refinement's quick look at the limits between the nodes). ``nominal``: the run from
    rest at the optimum's phase biases already simulated (by the start-up's bisection,
    :func:`gaitopt.optimize.startup.start_within_limits`, with this verification's settle
    rule and rtol), used instead of simulating it again; it must be of ``sol.p``."""
    spec, model = nlp.spec, nlp.model
    V = spec.verification
    K, g = nlp.K, V.grid_per_interval
    horizon = float(sol.time[-1])
    x0 = nlp.motion.full_state(sol.states[:, :1], sol.p, np.zeros(1))[:, 0]
    nodes_full = nlp.motion.full_state(sol.states, sol.p, sol.time)
    sim = shared_simulator(model, "cvodes", rtol=V.rtol, atol=V.rtol * 1e-2)
    dt, n = horizon / (K * g), K * g
    traj = sim.run(x0, sol.p, dt, n)
    res = _result_on_grid(model, sol.p, traj, dt, joint_names,
                          samples_per_cycle=K * g if nlp.periodic else 0)

    sim_nodes = res.states[:, ::g][:, : K + 1]
    compare = slice(0, nodes_full.shape[0])
    span = np.ptp(res.states[compare], axis=1)
    scale = np.maximum(span, 1e-6 + 1e-3 * np.max(span[:N_BODY_STATES]))
    dev = np.abs(sim_nodes[compare] - nodes_full[compare]) / scale[:, None]
    node_dev = float(np.max(dev))

    first = nlp.window_first * g
    recomputed = evaluate(RECOMPUTED, Samples.of(res, slice(first, n + 1),
                                                 power_smoothing=spec.power_smoothing))
    claimed = sol.metrics
    obj_sim = objective_value(spec.objective, recomputed)
    obj_err = max(abs(obj_sim[k] - claimed[k]) / max(abs(claimed[k]), 1e-9) for k in obj_sim)
    speed_err = abs(recomputed["speed"] - claimed["speed"]) / max(abs(claimed["speed"]), 1e-9)

    ratios = limit_ratios(res, nlp.limits)
    violation = max(0.0, max(ratios.values()) - 1.0)
    speed_target = spec.min_speed
    speed_short = 0.0 if speed_target is None else max(0.0, 1 - recomputed["speed"] / speed_target)

    figures = {"max_node_deviation_scaled": node_dev, "objective_rel_error": obj_err,
               "speed_rel_error": speed_err, "max_limit_violation_rel": violation,
               "min_speed_shortfall_rel": speed_short,
               "simulated_speed": recomputed["speed"],
               "simulated_peak_moment": recomputed["peak_moment"],
               "peak_torque_over_limit": float(ratios["tau"]),
               "peak_joint_speed_over_limit": float(ratios["dphi"]),
               "peak_joint_angle_over_limit": float(ratios["phi"]),
               "peak_servo_usage": ratios["servo"]}
    settled = kicked = None
    if nlp.periodic:
        pitch_target = spec.mean_pitch if spec.mean_pitch is not None else 0.0
        orbit_pitch = float(np.mean(res.states[BODY["Theta"], :-1]))
        figures.update(orbit_mean_pitch=orbit_pitch,
                       orbit_heading_error=heading_error(orbit_pitch, pitch_target))
    if nlp.periodic and V.settle_cycles > 0 and from_rest:
        settled, kicked, more = _from_rest(nlp, sol, res, x_rest, joint_names, claimed,
                                           nominal)
        figures.update(more)
    criteria = gating_criteria(figures, V, spec.startup)
    failed = failures(criteria)
    skipped = not_checked(nlp.periodic, V.settle_cycles, spec.startup,
                          figures.get("start_limit_violation_rel", 0.0), V.constraint)
    return Verification(verified=not failed, figures=figures,
                        tolerances={c.name: c.bound for c in criteria}, failures=failed,
                        orbit=res, settled=settled, kicked=kicked, criteria=tuple(criteria),
                        skipped=skipped, hint=grid_hint(criteria, spec.transcription))


# The criteria that compare the NLP's fixed grid with CVODES on a finer one: with the same
# model on both sides, what they measure is the transcription's discretisation error (RK4's
# step, a peak or a limit reached between the nodes), which a finer grid shrinks. The runs
# from rest are not among them: they test the gait, not the grid.
# Each with the field of the verification spec that is its tolerance.
GRID_TOLERANCES = (("max_node_deviation_scaled", "node_state"),
                   ("objective_rel_error", "objective"), ("speed_rel_error", "objective"),
                   ("max_limit_violation_rel", "constraint"),
                   ("min_speed_shortfall_rel", "constraint"))
GRID_CRITERIA = frozenset(name for name, _ in GRID_TOLERANCES)


def grid_hint(criteria: list[Criterion], transcription) -> str:
    """What to change when a grid criterion (:data:`GRID_CRITERIA`) failed: the shooting
    grid, named with its size and a doubled one; "" when none failed. (min_peak_moment at 40
    intervals: objective_rel_error 1.2 %, limit 0.5 %; at 80 verified.)"""
    failed = [c.name for c in criteria if not c.passed and c.name in GRID_CRITERIA]
    if not failed:
        return ""
    K, S = transcription.intervals, transcription.substeps
    if 2 * K * S > MAX_NLP_STEPS:
        more = f"the grid is near its limit of {MAX_NLP_STEPS:,} RK4 steps"
    elif 2 * K <= MAX_INTERVALS:
        more = f"more optimize.transcription.intervals (e.g. {2 * K}) or substeps shrink it"
    else:
        more = f"more optimize.transcription.substeps (e.g. {2 * S}) shrink it"
    verb = "compares" if len(failed) == 1 else "compare"
    return (f"{', '.join(failed)} {verb} the NLP's grid ({K} intervals x {S} RK4 substeps) "
            f"with CVODES on a finer one: a discretisation error; {more}")


def gating_criteria(figures: dict[str, float], V, startup: str = "free") -> list[Criterion]:
    """The criteria ``verified`` requires, from the verification's figures (a pure function:
    the from-rest criteria apply when the figures hold a run from rest).

    Parameters
    ----------
    figures : dict
        The figures :func:`verify` computes.
    V : gaitopt.spec.optimize.Verification
        The tolerances.
    startup : {'free', 'within_limits'}
        'within_limits': the start's limits gate too.
    """
    out = [Criterion(name, figures[name], getattr(V, tolerance))
           for name, tolerance in GRID_TOLERANCES]
    if "orbit_heading_error" in figures:
        out.append(Criterion("orbit_heading_error", figures["orbit_heading_error"], HEADING))
    if "settled_steady" in figures:
        out += [Criterion("settled_steady", figures["settled_steady"], 0.5, "min"),
                Criterion("settled_forward_speed", figures["settled_forward_speed"], 0.0,
                          "min"),
                Criterion("settled_speed_rel_difference",
                          figures["settled_speed_rel_difference"], V.settled_speed),
                Criterion("settled_orbit_deviation_bound",
                          figures["settled_orbit_deviation_bound"], V.orbit),
                Criterion("phase_lock_error_bound", figures["phase_lock_error_bound"],
                          V.phase_lock)]
        if startup == "within_limits":
            out.append(Criterion("start_limit_violation_rel",
                                 figures["start_limit_violation_rel"], V.constraint))
    return out


def settle_rule(V) -> SettleRule:
    """The steadiness rule of a verification spec: the creep measured in units of the orbit's
    and the phase lock's tolerances, the |v| row scaled by at least ``settled_speed / orbit``
    of the mean speed (:func:`gaitopt.fromrest.row_scales`: a speed offset the settled-speed
    criterion accepts, the orbit criterion accepts too)."""
    return SettleRule(tolerance=V.steady, cycles=3, max_cycles=V.max_settle_cycles,
                      max_seconds=V.max_settle_seconds, min_cycles=V.settle_cycles,
                      remainder=V.remainder, orbit_tolerance=V.orbit,
                      phase_tolerance=V.phase_lock, speed_share=V.settled_speed / V.orbit)


def _from_rest(nlp: GaitNLP, sol: NLPSolution, orbit: SimulationResult, x_rest: np.ndarray,
               joint_names: tuple[str, ...], claimed: dict[str, float],
               nominal: Settled | None = None):
    """The optimum from rest, twice: the CPG at the optimum's phase biases (the robot's
    start: settled speed, heading, distance to the orbit, the start's limits) and with each
    joint pair kicked off its bias (:func:`gaitopt.fromrest.perturbed_start`: the coupling
    must restore the lock). Both run until steady."""
    model, spec = nlp.model, nlp.spec
    V = spec.verification
    rule = settle_rule(V)
    spc = from_rest_samples(nlp)
    if nominal is None:
        nominal = settle(model, sol.p, perturbed_start(x_rest, model, sol.p, kick=0.0), rule,
                         samples_per_cycle=spc, joint_names=joint_names, rtol=V.rtol)
    elif (not np.array_equal(nominal.parameters, sol.p)
          or nominal.samples_per_cycle != spc):
        raise ValueError("the run from rest given to the verification is not of this "
                         "solution's gait or grid")
    else:
        nominal = replace(nominal, joint_names=tuple(joint_names))   # its outputs shared
    kicked = settle(model, sol.p, perturbed_start(x_rest, model, sol.p), rule,
                    samples_per_cycle=spc, joint_names=joint_names, rtol=V.rtol)
    run = nominal.result
    nu = run.frequency
    nj = model.topology.n_joints
    avg = run.average_speed(3)
    last = slice(run.time.size - spc - 1, run.time.size)
    # the orbit's reference phase: joint 1's L oscillator
    orbit_phase = l_phases(orbit.states, nj)
    rows_orbit = motion_rows(orbit.states)
    diff = aligned_orbit_difference(orbit.time, rows_orbit, float(orbit_phase[0, 0]), nu,
                                    motion_rows(run.states[:, last]), run.time[last],
                                    float(l_phases(run.states[:, -1:], nj)[0, 0]))
    scale = row_scales(rows_orbit, rule.speed_share)
    deviation = float(np.max(diff / scale))
    lock = phase_lock_error(l_phases(kicked.states[:, -1:], nj)[:, 0],
                            orbit_phase[:, 0])
    # the creep bounds in the figures' units (settle measures them in tolerances)
    orbit_creep, lock_creep = nominal.creep * V.orbit, kicked.creep * V.phase_lock
    start = limit_ratios(run, nlp.limits)
    figures = {
        "settled_steady": float(nominal.steady and kicked.steady),
        "settled_cycles": float(nominal.cycles), "settled_duration_s": float(run.time[-1]),
        "settled_last_change_per_cycle": float(np.max(nominal.last_changes(3))),
        "settled_forward_speed": avg["forward"], "settled_resultant_speed": avg["resultant"],
        "settled_mean_pitch": float(np.mean(run.states[BODY["Theta"], last][:-1])),
        "settled_speed_rel_difference": abs(avg["resultant"] - claimed["speed"])
        / max(abs(claimed["speed"]), 1e-9),
        "settled_orbit_max_speed_difference": float(diff[0]),
        "settled_orbit_max_pitch_rate_difference": float(diff[1]),
        "settled_orbit_speed_scale": float(scale[0]),
        "settled_orbit_deviation_scaled": deviation,
        "settled_orbit_creep_bound": orbit_creep,
        "settled_orbit_deviation_bound": deviation + orbit_creep,
        "kicked_cycles": float(kicked.cycles), "kicked_duration_s": float(kicked.time[-1]),
        "phase_lock_error": lock,
        "phase_lock_creep_bound": lock_creep,
        "phase_lock_error_bound": lock + lock_creep,
        "start_peak_torque_over_limit": float(start["tau"]),
        "start_peak_joint_speed_over_limit": float(start["dphi"]),
        "start_peak_joint_angle_over_limit": float(start["phi"]),
        "start_peak_servo_usage": start["servo"],
        "start_limit_violation_rel": max(0.0, max(start.values()) - 1.0)}
    return run, kicked, figures


def _result_on_grid(model, p, traj, dt, joint_names, samples_per_cycle) -> SimulationResult:
    states = traj[:-2]
    n = states.shape[1]
    pts = map_samples(model.geometry, states, p)
    return SimulationResult(
        time=np.arange(n) * dt, states=states, outputs=evaluate_outputs(model, states, p),
        units={o.name: o.unit for o in model.output_info},
        labels={o.name: o.label for o in model.output_info},
        work=traj[-2], dissipated=traj[-1],
        frequency=float(model.layout.unpack(p)["frequency"][0]), joint_names=joint_names,
        parameters=p, integrator="cvodes", samples_per_cycle=samples_per_cycle,
        points=pts.reshape(2, -1, n, order="F"))


def from_rest_samples(nlp: GaitNLP) -> int:
    """Samples per cycle of the runs from rest (the start-up's and the verification's): the
    fine grid's, K x ``grid_per_interval``, so that a start's peaks are found as finely as
    the steady cycle's. At 64 a cycle, an unshipped robot's verified start (its CPG's rise)
    peaked at 1.00059 of its servo envelope where 512 a cycle found 1.00154: a coarse grid
    misses a peak between its samples by more than the constraint tolerance (1e-3). The
    start-up's bisection refuses a rate on a coarse pass over these samples first
    (:func:`gaitopt.optimize.startup.start_run`): a subset's peaks are at most the fine
    grid's, so what it refuses the fine grid refuses too; what it passes is checked on every
    sample."""
    return max(64, nlp.K * nlp.spec.verification.grid_per_interval)


def limit_ratios(run: SimulationResult, L: Limits) -> dict[str, float]:
    """A run's peaks over its limits (:func:`sample_ratios` of all its samples)."""
    return sample_ratios(Samples.of(run), L)


def sample_ratios(samples: Samples, L: Limits) -> dict[str, float]:
    """The samples' peaks over the limits: torque, joint speed and angle (each over its box
    limit) and the use of the limit model (:func:`gaitopt.metrics.peak_servo_usage`); 1 is
    on it."""
    peaks = evaluate({"tau": "peak_servo_torque", "dphi": "peak_joint_speed",
                      "phi": "peak_joint_angle"}, samples)
    return {"tau": peaks["tau"] / L.torque, "dphi": peaks["dphi"] / L.joint_speed,
            "phi": peaks["phi"] / L.joint_angle,
            "servo": peak_servo_usage(samples, L.torque, L.joint_speed, L.model)}
