"""The ``optimize:`` section of a problem file (validated with the rest of the problem),
with the studies' schema (sampled starts, Pareto fronts; run by :mod:`gaitopt.studies`)."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Discriminator, Field, Tag, model_validator

from ..dotted import split
from ..limits import (MAX_INTERVALS, MAX_NLP_STEPS, MAX_SAMPLES, MAX_SETTLE_CYCLES,
                      MAX_STARTS)
from .base import Frozen
from .settle import FromRest


class Bounds(Frozen):
    """Bounds of one (vector) decision variable, in its SI unit; ``fixed`` keeps the guess."""

    min: float | None = None
    max: float | None = None
    fixed: bool = False

    @model_validator(mode="after")
    def _ordered(self) -> "Bounds":
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"min {self.min} is greater than max {self.max}")
        return self


def relay_amplitude(relay_rate: float, coupling_weight: float) -> float:
    """The least amplitude R_j [rad] an optimisation gives every joint: relay_rate / w (the
    phase coupling a joint sends scales with its amplitude: MODEL.md section 4); 0 without
    a rate or a coupling."""
    return relay_rate / coupling_weight if relay_rate > 0 and coupling_weight > 0 else 0.0


def _b(lo: float, hi: float, fixed: bool = False) -> Bounds:
    return Bounds(min=lo, max=hi, fixed=fixed)


class Variables(Frozen):
    """The CPG's parameters as decision variables (initial guess: the problem's gait)."""

    frequency: Bounds = Field(_b(0.3, 3.0), description="nu [Hz]")
    amplitudes: Bounds = Field(_b(0.0, 0.6), description="R_j per joint [rad]; joint "
                               "amplitude is 2 R_j")
    phase_lags: Bounds = Field(_b(-math.pi, math.pi), description="between body joints [rad]")
    fin_phase: Bounds = Field(_b(-math.pi, math.pi), description="psi_f [rad]")
    angle_of_attack: Bounds = Field(_b(0.0, 0.0, fixed=True), description="alpha [rad]")


class Limits(Frozen):
    """Servo and joint limits; None takes the robot file's servo data."""

    model: Literal["envelope", "box"] = Field(
        "envelope", description="envelope: the DC servo's torque-speed line, |tau| <= "
        "tau_s (1 - |dphi| / omega_0) when driving (tau dphi > 0), |tau| <= tau_s when "
        "braking, |dphi| <= omega_0 (MODEL.md section 6); box: |tau| <= tau_s and |dphi| <= "
        "omega_0 independently")
    torque: float | None = Field(None, gt=0, description="|tau_j| <= torque [N*m] per servo")
    joint_speed: float | None = Field(None, gt=0, description="|dphi_j| <= [rad/s]")
    joint_angle: float = Field(1.2, gt=0, description="|phi_j| <= [rad]")


Objective = Literal["max_speed", "min_peak_moment", "min_rms_moment", "min_energy_per_distance"]


class Weighted(Frozen):
    """A weighted sum of objectives, each normalised by its value for the initial guess.

    Each weight is positive: a negative one turns its minimisation into a maximisation
    (``min_peak_moment: -1`` asked for the largest moment, and IPOPT ran its 500 iterations
    without converging), and a zero weight a term that does nothing."""

    terms: dict[Objective, Annotated[float, Field(gt=0)]] = Field(min_length=1)


class Transcription(Frozen):
    method: Literal["multiple_shooting"] = "multiple_shooting"
    intervals: int = Field(40, ge=4, le=MAX_INTERVALS, description="shooting intervals K")
    substeps: int = Field(4, ge=1, le=100, description="RK4 steps per interval; the path "
                          "constraints are imposed at every substep start")
    cpg: Literal["closed_form", "integrated"] | None = Field(
        None, description="joint motion in the NLP: the CPG's exact closed-form solution "
                          "(limit cycle, or the rise from rest; the default) or its ODE "
                          "integrated with the body at the nodes")

    @model_validator(mode="after")
    def _bounded(self) -> "Transcription":
        steps = self.intervals * self.substeps
        if steps > MAX_NLP_STEPS:
            raise ValueError(f"{self.intervals} intervals x {self.substeps} substeps = "
                             f"{steps:,} RK4 steps, more than the limit of {MAX_NLP_STEPS:,}")
        return self


class Solver(Frozen):
    max_iter: int = Field(500, ge=1)
    tol: float = Field(1e-8, gt=0)
    hessian: Literal["exact", "limited-memory"] = "exact"
    print_level: int = Field(0, ge=0, le=12)
    derivatives: Literal["auto", "compiled", "automatic"] = Field(
        "auto", description="compiled: per-interval derivatives compiled to C (cached; the "
        "first build of a problem runs gcc for a few seconds to a minute); automatic: "
        "CasADi's AD on its virtual machine; auto: compiled for the closed-form CPG when a C "
        "compiler exists, else automatic")


class Verification(FromRest):
    """Tolerances of the independent check (adaptive integrator, fine grid); the run from
    rest's settings are :class:`~gaitopt.spec.settle.FromRest`'s."""

    rtol: float = Field(1e-9, gt=0, description="CVODES rtol of the check")
    node_state: float = Field(1e-3, gt=0, description="max |x_sim - x_node|, states scaled "
                              "by their range over the orbit")
    objective: float = Field(5e-3, gt=0, description="relative error of the objective")
    constraint: float = Field(1e-3, ge=0, description="relative violation of a limit on the "
                              "fine grid (between the nodes) and on the start from rest")
    max_refinements: int = Field(3, ge=0, le=20, description="re-solves (warm) with the path "
                                 "limits tightened by the violation found between the nodes, "
                                 "until within 'constraint'")
    grid_per_interval: int = Field(20, ge=2, description="fine-grid points per interval")
    settle_cycles: int = Field(10, ge=0, le=MAX_SETTLE_CYCLES,
                               description="periodic: cycles simulated from rest before the "
                               "steadiness test starts; 0: no check from rest")
    settled_speed: float = Field(5e-3, gt=0, description="relative difference of the settled "
                                 "speed (last 3 cycles from rest) and the claimed speed. With "
                                 "steadiness at 1e-3 per cycle and a speed converging "
                                 "geometrically by a factor q per cycle, the remaining gap is "
                                 "1e-3 q / (1 - q): 4e-3 at q = 0.8")
    orbit: float = Field(2e-2, gt=0, description="largest difference of the settled last "
                         "cycle (speed |v| and pitch rate) from the orbit after phase "
                         "alignment, each scaled by its range over the orbit (|v|: at least "
                         "settled_speed / orbit of its mean), plus the creep left (remainder)")


# --------------------------------------------------------------------------- studies (issue 12)
# Sampled multi-start and Pareto fronts, run by gaitopt.studies: one block, kept apart.
SAMPLED_PATHS = ("gait.frequency", "gait.amplitudes", "gait.phase_lags", "gait.fin_phase",
                 "gait.angle_of_attack")
MAX_SAMPLED_STARTS = 1024       # each is one NLP solve and its verification (~2 s at K = 40)
MAX_PARETO_POINTS = 200


class SampledStarts(Frozen):
    """Starts sampled over the variables' bounds (scipy.stats.qmc), solved in parallel.

    Each path of ``over`` is one dimension of the sample; a vector variable (amplitudes,
    phase lags) takes the sampled value for each of its entries (one dimension, not one per
    joint: a start is a guess, and fewer dimensions cover their range with fewer starts).
    """

    sample: Literal["latin_hypercube", "sobol"]
    count: int = Field(ge=1, le=MAX_SAMPLED_STARTS, description="starts (Sobol: a power "
                       "of 2 keeps the sequence balanced)")
    seed: int = Field(0, ge=0, description="the sampler's seed (the same starts on a rerun)")
    over: list[Literal[SAMPLED_PATHS]] = Field(min_length=1, description="gait paths sampled")

    @model_validator(mode="after")
    def _distinct(self) -> "SampledStarts":
        if len(set(self.over)) != len(self.over):
            raise ValueError("over: a path is given twice")
        return self


class Pareto(Frozen):
    """A front of two objectives by the epsilon-constraint method (gaitopt.studies)."""

    objectives: tuple[Objective, Objective]
    points: int = Field(ge=2, le=MAX_PARETO_POINTS, description="points of the front")

    @model_validator(mode="after")
    def _pair(self) -> "Pareto":
        a, b = self.objectives
        if a == b:
            raise ValueError(f"objectives: the same objective twice ({a})")
        if "max_speed" not in self.objectives:
            raise ValueError("objectives: one of the two must be max_speed (the front is "
                             "traced by the speed constraint, min_speed)")
        return self


def _starts_kind(value: Any) -> str:
    return "sampled" if isinstance(value, (dict, SampledStarts)) else "listed"


# a list of gait overrides, or a sample (a mapping); the tags are left out of error messages
STARTS_TAGS = ("listed", "sampled")
Starts = Annotated[
    Annotated[Annotated[list[dict[str, Any]], Field(max_length=MAX_STARTS)], Tag("listed")]
    | Annotated[SampledStarts, Tag("sampled")],
    Discriminator(_starts_kind)]


def _objective_kind(value: Any) -> str:
    return "weighted" if isinstance(value, (dict, Weighted)) else "single"


# one objective by name, or a weighted sum (a mapping); the tags are left out of messages
OBJECTIVE_TAGS = ("single", "weighted")
Objectives = Annotated[Annotated[Objective, Tag("single")]
                       | Annotated[Weighted, Tag("weighted")], Discriminator(_objective_kind)]

# the tags of a union field, by the field's name, for error messages (gaitopt.spec.errors)
UNION_TAGS = {"starts": STARTS_TAGS, "objective": OBJECTIVE_TAGS}


def is_study(spec: "OptimizeSpec | None") -> bool:
    """Whether an optimize section asks for sampled starts or a Pareto front."""
    return spec is not None and (spec.pareto is not None
                                 or isinstance(spec.starts, SampledStarts))


def check_studies(spec: "OptimizeSpec") -> None:
    """What sampled starts and a Pareto front need of the rest of the section."""
    sampled = isinstance(spec.starts, SampledStarts)
    if sampled and isinstance(spec.objective, Weighted):
        raise ValueError("starts: sampled starts need a single objective (a weighted one is "
                         "normalised at each start: their values would not compare)")
    if sampled:
        for path in spec.starts.over:
            variable = split(path)[1]
            if getattr(spec.variables, variable).fixed:
                raise ValueError(f"starts: over: {path} is a fixed variable (optimize."
                                 f"variables.{variable}.fixed): nothing to sample")
    if spec.pareto is None:
        return
    if sampled:
        raise ValueError("pareto: with sampled starts: one study at a time")
    if "objective" in spec.model_fields_set:
        raise ValueError("pareto: the front's objectives replace 'objective': remove it")
    if spec.min_speed is None:
        raise ValueError("pareto: needs min_speed, the slowest speed of the front (at no "
                         "speed the other objective's optimum is to stand still)")


class OptimizeSpec(Frozen):
    kind: Literal["periodic", "transient"] = "periodic"
    objective: Objectives = "max_speed"
    min_speed: float | None = Field(None, gt=0, description="average forward speed >= [m/s]")
    level: bool = Field(True, description="periodic: no net Z over a cycle (pins the pitch)")
    mean_pitch: float | None = Field(None, description="periodic: pin the mean pitch [rad] "
                                     "instead of level swimming")
    horizon: float | None = Field(None, gt=0, description="transient: horizon [s]")
    final_window: float | None = Field(None, gt=0, description="transient: objective window "
                                       "at the end of the horizon [s]")
    level_window: bool = Field(False, description="transient: no net Z over the objective "
                               "window (the robot may not climb or sink while it is measured)")
    starts: Starts = Field(
        default_factory=list,
        description="further initial guesses, each a mapping merged "
        "into the problem's gait (e.g. {frequency: 2.4}); the NLP is solved from the gait and "
        "from each of them, and the best successful solution is verified and reported; or a "
        "sample of starts (SampledStarts: gaitopt.studies)")
    pareto: Pareto | None = Field(None, description="trace a Pareto front (gaitopt.studies)")
    startup: Literal["free", "within_limits"] = Field(
        "free", description="periodic: 'within_limits' makes the limits on the start from rest "
        "(the verification's run from rest, CPG at the optimum's phases) a condition of "
        "'verified', and meets them by slowing the CPG's amplitude convergence rate a "
        "(gaitopt.optimize.startup: the orbit is unchanged); 'free' only reports the start's "
        "peaks. Needs verification.settle_cycles > 0 (the run from rest)")
    compare_limits: bool = Field(
        False, description="periodic: also solve the problem under box limits and under the "
        "envelope with a free start, and tabulate the optimum under each of the three limit "
        "settings (summary.limit_models, report.md): speed, what binds, the servo use on "
        "the orbit and from rest. Two more optimisations")
    relay_rate: float = Field(
        0.5, ge=0, description="[1/s] the least phase-locking rate R_j w every joint gives "
        "its neighbours (w: cpg.coupling_weight): the amplitudes are bounded below by "
        "relay_rate / w, 0.05 rad with w = 10/s. A joint with R ~ 0 relays no coupling "
        "(MODEL.md section 4) and the joints behind it never lock; at 0.5/s a phase error "
        "decays by e^-5 in 10 s. 0: no bound")
    initial_guess: str | None = Field(
        None, description="a result folder of `gaitopt optimize` (relative to the problem "
        "file) whose optimum starts the NLP: its parameters and its orbit's node states "
        "(same robot shape, kind and intervals; see gaitopt.optimize.warm_start)")
    variables: Variables = Variables()
    limits: Limits = Limits()
    transcription: Transcription = Transcription()
    solver: Solver = Solver()
    verification: Verification = Verification()
    power_smoothing: float = Field(
        1e-2, gt=0, description="eps [W] in |tau dphi| ~ sqrt((tau dphi)^2 + eps^2). 1e-2 W "
        "against joint powers of ~0.1-10 W: min_energy converged in 25 iterations with it, and "
        "hit 500 iterations with 1e-3 (curvature ~1/eps at the power's zero crossings). The "
        "reports' energies are unsmoothed, from the verification simulation")

    @model_validator(mode="after")
    def _bounded(self) -> "OptimizeSpec":
        """The verification's fine grid within the limit on samples (its runs from rest
        take 64 samples per cycle, at most MAX_SETTLE_CYCLES x 64 = 64,000)."""
        K, V = self.transcription.intervals, self.verification
        grids = {"verification.grid_per_interval": K * V.grid_per_interval}
        for name, samples in grids.items():
            if samples > MAX_SAMPLES:
                raise ValueError(f"{name} with {K} intervals asks for {samples:,} samples of "
                                 f"the verification, more than the limit of {MAX_SAMPLES:,}")
        return self

    @model_validator(mode="after")
    def _consistent(self) -> "OptimizeSpec":
        # With neutral buoyancy the orbit can be rotated freely: exactly one condition pins
        # it. Both at once are redundant for symmetric gaits (a mirror-symmetric orbit of zero
        # mean pitch is level), which breaks the constraint qualification of the NLP.
        if self.kind == "periodic" and self.level == (self.mean_pitch is not None):
            raise ValueError("pin the pitch of a periodic gait by exactly one of 'level: true' "
                             "and 'mean_pitch' (set level: false to pin the mean pitch)")
        if self.level_window and self.kind != "transient":
            raise ValueError("level_window is for transient problems (a periodic gait pins its "
                             "pitch by 'level' or 'mean_pitch')")
        if self.kind == "transient":
            if self.horizon is None:
                raise ValueError("a transient problem needs 'horizon' [s]")
            if self.mean_pitch is not None:       # (was taken and ignored: no pitch pinned)
                raise ValueError("mean_pitch is for periodic problems (a transient gait "
                                 "starts from rest at pitch 0; level_window forbids a net "
                                 "climb over its window)")
            window = self.final_window or self.horizon
            if window > self.horizon:
                raise ValueError(f"final_window {window} s is longer than horizon "
                                 f"{self.horizon} s")
        # a weighted sum without max_speed minimises only: it needs the speed floor too
        # ({terms: {min_energy_per_distance: 1}} ran to 12 cm/s, its frequency at its bound)
        weighted = isinstance(self.objective, Weighted)
        minimising = ("max_speed" not in self.objective.terms if weighted
                      else self.objective != "max_speed")
        if minimising and self.min_speed is None:
            named = ("weighted objective " + " + ".join(self.objective.terms) if weighted
                     else f"objective '{self.objective}'")
            raise ValueError(f"{named} needs 'min_speed' (otherwise the optimum is to stand "
                             "still)")
        check_studies(self)
        return self

