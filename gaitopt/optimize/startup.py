"""A start within limits (``optimize.startup: within_limits``): slow the CPG's rise.

The periodic NLP optimises the limit cycle, which does not depend on the CPG's amplitude
convergence rate a (r -> R at rate a; MODEL.md section 4: on the limit cycle r = R exactly).
The start from rest does: at the robot's a (20/s) the joints reach their full amplitude in
~0.3 s while the body is still at rest, and the servos then need more than on the orbit (the
shipped max-speed optimum uses 1.073 of the envelope from rest at a = 20/s, against 0.9997 on
its orbit: results/max_speed_limit_settings). A slower rise lets the body gather speed with
the amplitudes, and the start's peak tends to the orbit's own as a decreases (measured on an
earlier max-speed optimum: 1.087 at a = 20/s, 1.019 at 5/s, 1.0045 at 3/s, the orbit
1.0048).

When no rate passes, the rise is not what is wrong: the start passes through the gait with
every amplitude scaled by r / R < 1, and that gait's own steady cycle can use more of a servo
than the optimum's (measured on the 16-link max-speed optimum of bench_coldstart, by
``python tools/startup_diagnosis.py --links 16``: 1.056 of joint 9's envelope at 0.8 of the
amplitudes, 0.993 at full amplitude; its start 2.09 at the robot's a, 1.49 at a/8, 1.092 at
a/64, peaking mid-rise, 36 cycles in). Then the optimum must change:
:func:`start_backoff` tightens the NLP's limits by the start's excess at the slowest rise,
joint by joint and limit by limit (only the rows the start exceeds, each by its own excess),
for a re-solve (gaitopt.optimize.driver.start_within_limits_backed_off).

The mechanism: the largest a <= the robot's whose start from rest (the verification's run,
CPG at the optimum's phases, until steady) stays within the limits' tolerance, found by
bisection on log a (assuming, as measured, that the start's peak falls as a does). It is a
CPG parameter (``cpg.convergence_rate``) that the result reports
and a user sets; the orbit, and so the optimum, are unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..fromrest import Settled, perturbed_start, settle
from ..metrics import Samples
from ..simulate import evaluate_outputs
from . import backoff as backoffs
from .nlp import GaitNLP, Limits, NLPSolution
from .verify import from_rest_samples, sample_ratios, settle_rule

BISECTIONS = 6           # a within a factor 64^(1/64) ~ 1.07 of the largest that passes
SLOWEST = 1 / 64         # the slowest rise tried, relative to the robot's rate
START_BACKOFFS = 2       # re-solves with the limits backed off by a start's excess
MAX_BACKOFF = 0.5        # the most a path limit is tightened (a fraction of the limit)
COARSE_SAMPLES = 64      # samples a cycle of the coarse pass over a run from rest
                         # (start_run): the runs' grid before they moved to the fine one


@dataclass(frozen=True)
class Startup:
    """The chosen convergence rate and the start's limit use at it."""

    convergence_rate: float
    robot_convergence_rate: float
    start_violation_rel: float
    within: bool
    runs: int

    def to_dict(self) -> dict:
        return {"mechanism": "the CPG's amplitude convergence rate a slowed (bisection on "
                             "log a) until the start from rest meets the limits",
                "convergence_rate_1_s": self.convergence_rate,
                "robot_convergence_rate_1_s": self.robot_convergence_rate,
                "start_limit_violation_rel": self.start_violation_rel,
                "within_limits": self.within, "simulations": self.runs}


def with_rate(nlp: GaitNLP, p: np.ndarray, rate: float) -> np.ndarray:
    """The model parameters p with the CPG's convergence rate a set to ``rate``."""
    values = nlp.model.layout.unpack(p)
    values["convergence_rate"] = np.array([rate])
    return nlp.model.layout.pack(values)


def start_violation(nlp: GaitNLP, p: np.ndarray, x_rest: np.ndarray) -> float:
    """Relative violation of the limits over the start from rest until steady (0: within)."""
    return start_run(nlp, p, x_rest)[0]


def start_excess(samples: Samples, limits: Limits) -> float:
    """Relative violation of the limits over a run's samples (0: within): the servo model's
    use and the joint angle (:func:`gaitopt.optimize.verify.sample_ratios`), each over its
    limit, minus 1."""
    ratios = sample_ratios(samples, limits)
    return max(0.0, ratios["servo"] - 1, ratios["phi"] - 1)


def coarse_stride(samples_per_cycle: int) -> int:
    """The stride of the coarse pass over a run's samples: about COARSE_SAMPLES a cycle."""
    return max(1, samples_per_cycle // COARSE_SAMPLES)


def start_run(nlp: GaitNLP, p: np.ndarray, x_rest: np.ndarray,
              exact: bool = True) -> tuple[float, Settled]:
    """:func:`start_violation` and the run it measured: the verification's run from rest
    (CPG at the gait's phase biases, until steady), which :func:`gaitopt.optimize.verify.
    verify` reuses for the chosen rate instead of simulating it again.

    ``exact`` False: a run refused on a coarse pass is not evaluated further, and its
    violation is the coarse pass's (a lower bound; the verdict is the fine grid's). The
    coarse pass evaluates the limits on every :func:`coarse_stride`-th sample of the fine
    grid, a subset of its samples: each sampled peak is a maximum over fewer samples, so the
    coarse violation is at most the fine one, and a run whose coarse violation exceeds the
    tolerance exceeds it on the fine grid too. A run that passes the coarse pass is
    evaluated on every sample, so what the fine check refuses is refused, and nothing else.
    The coarse pass runs as the run is simulated (:class:`CoarsePass`, block by block): a
    run is stopped at the first block (cycle) whose coarse samples exceed the limits, its
    verdict known (the rates the bisection refuses exceed mid-rise, long before steady),
    and its violation is that of the samples simulated, a lower bound still. The blocks
    cover every sample of the run, so the largest excess they found is the coarse pass's
    over the whole run: it is not evaluated again after the run.
    """
    V, L = nlp.spec.verification, nlp.limits
    spc = from_rest_samples(nlp)
    coarse = None if exact else CoarsePass(nlp, p, coarse_stride(spc))
    run = settle(nlp.model, p, perturbed_start(x_rest, nlp.model, p, kick=0.0),
                 settle_rule(V), samples_per_cycle=spc, rtol=V.rtol, refuse=coarse)
    if coarse is not None and coarse.excess > V.constraint:
        return coarse.excess, run
    return start_excess(run.samples(), L), run


class CoarsePass:
    """The coarse pass over a run from rest as it is simulated: ``settle``'s ``refuse``
    test of each block of the run's states (shape (n_states, n), its first sample the
    run's sample ``first``), which evaluates the limits (:func:`start_excess`) at the
    block's samples of the run's coarse grid (every ``stride``-th sample of the run) and
    refuses a block whose excess is over the verification's ``constraint`` tolerance.
    Those samples are samples of the run's fine grid, so a block it refuses, the fine check
    refuses.

    ``excess``: the largest excess of the blocks tested so far. settle's blocks cover every
    sample of the run (each starts on the last one's last sample), and a peak over blocks
    is the peak over their union (max is exact, and x - 1 rounds monotonically), so after
    the run it is the excess over every coarse sample of the run, to the bit
    (tests/test_startup.py), without a second evaluation of the outputs."""

    def __init__(self, nlp: GaitNLP, p: np.ndarray, stride: int) -> None:
        self.model, self.p, self.stride = nlp.model, p, stride
        self.tolerance, self.limits = nlp.spec.verification.constraint, nlp.limits
        self.frequency = float(nlp.model.layout.unpack(p)["frequency"][0])
        self.excess = 0.0

    def __call__(self, states: np.ndarray, first: int) -> bool:
        coarse = states[:, -first % self.stride::self.stride]
        if coarse.shape[1] == 0:                # a block between two coarse samples
            return False
        n = coarse.shape[1]
        samples = Samples(time=np.arange(n, dtype=float), outputs=evaluate_outputs(
            self.model, coarse, self.p), work=np.zeros(n), frequency=self.frequency)
        excess = start_excess(samples, self.limits)
        self.excess = max(self.excess, excess)
        return excess > self.tolerance


def slowest_start(nlp: GaitNLP, sol: NLPSolution, x_rest: np.ndarray
                  ) -> tuple[float, Settled]:
    """:func:`start_run` of the solution at the slowest rise the bisection tries (SLOWEST
    times the robot's rate): the least start violation any rate gives, under the
    monotonicity the mechanism assumes."""
    a0 = float(nlp.model.layout.unpack(sol.p)["convergence_rate"][0])
    return start_run(nlp, with_rate(nlp, sol.p, a0 * SLOWEST), x_rest)


def start_within_limits(nlp: GaitNLP, sol: NLPSolution, x_rest: np.ndarray,
                        slowest: tuple[float, Settled] | None = None
                        ) -> tuple[NLPSolution, Startup, Settled]:
    """The solution with the largest convergence rate whose start meets the limits (within
    the verification's ``constraint`` tolerance), how it was found, and the start's run at
    that rate.

    The bisection runs on log a between SLOWEST a0 and a0 (the robot's rate, which fails).
    Its lower end is simulated only if no rate inside passes: under the monotonicity the
    mechanism assumes (module docstring), a rate inside that passes means the lower end
    passes too, so the outcome is the bisection's from a lower end known to pass, one run
    (the slowest rise, the longest to settle: 83 cycles of the shipped optimum against ~20)
    fewer. ``slowest``: :func:`slowest_start` of ``sol`` already run (violation, run), used
    for the lower end instead of simulating it again (not counted in ``runs``)."""
    tol = nlp.spec.verification.constraint
    a0 = float(nlp.model.layout.unpack(sol.p)["convergence_rate"][0])
    runs = 1
    v0, run0 = start_run(nlp, sol.p, x_rest, exact=False)   # returned only if it passes
    if v0 <= tol:
        return sol, Startup(a0, a0, v0, True, runs), run0
    lo, hi = math.log(a0 * SLOWEST), math.log(a0)    # lo: not yet known to pass
    best = None
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        v, run = start_run(nlp, with_rate(nlp, sol.p, math.exp(mid)), x_rest, exact=False)
        runs += 1
        if v <= tol:
            lo, best = mid, (mid, v, run)
        else:
            hi = mid
    if best is None:                    # no rate inside passed: the slowest rise, if any
        if slowest is not None:         # (its run's own rate: slowest_start's)
            rate, (v_lo, run_lo) = a0 * SLOWEST, slowest
        else:
            rate = math.exp(lo)
            v_lo, run_lo = start_run(nlp, with_rate(nlp, sol.p, rate), x_rest)
            runs += 1
        return (replace(sol, p=with_rate(nlp, sol.p, rate)),
                Startup(rate, a0, v_lo, v_lo <= tol, runs), run_lo)
    rate = math.exp(best[0])
    return (replace(sol, p=with_rate(nlp, sol.p, rate)),
            Startup(rate, a0, best[1], True, runs), best[2])


def start_backoff(nlp: GaitNLP, run: Settled, backoff: dict[str, float],
                  most: float = MAX_BACKOFF, per_joint: bool = True) -> dict[str, float]:
    """The path-limit back-off that takes a start's excess out: ``backoff`` (the one the
    solution was solved with) with the rows the start ``run`` exceeds tightened by the
    start's peak ratio rho > 1 to them, 1 - b' = (1 - b) / rho from each row's own back-off
    (at most ``most``; gaitopt.optimize.backoff):

    - ``per_joint``: joint by joint and limit by limit: each joint's rows of each limit the
      start exceeds at that joint (:data:`START_LIMITS`: torque, joint speed, joint angle
      and, under the envelope model, the envelope), by its own ratio; every other row keeps
      its back-off;
    - else every joint's servo rows (torque, joint speed, the envelope under the envelope
      model) by the start's largest servo use, and every joint's joint-angle rows by its
      largest joint angle ratio: the whole gait scaled back.

    Assumes that the start's peak scales with the limit its orbit is held to; the caller
    checks the re-solved start. It does so for the whole gait (the 16-link robot's start
    10.7 % over its envelope; all servo rows backed off by that, its re-solved start
    0.34 % inside) and less for one joint: backing off only joint 9's envelope (the only
    row its start exceeded) by its 10.7 % left 1.85 %, as the joint's start peak followed
    its limit by ~0.8 of the change and its neighbour 8 took some up; a second round left
    0.90 %, a third 0.58 % (README "Performance"; why the driver's last round is the whole
    gait's, by rho^WHOLE_GAIT_EXPONENT). Joint by joint first all the same: the 16-link
    optimum verified at 1.169 m/s against 1.131 m/s when every joint's servo rows took the
    whole excess."""
    ratios = per_joint_ratios(run.samples(), nlp.limits)
    out = dict(backoff)
    if per_joint:
        for quantity, values in ratios.items():
            for joint, ratio in enumerate(values):
                if ratio > 1:
                    out = backoffs.tightened(out, START_LIMITS[quantity], joint,
                                             float(ratio), most)
        return out
    servo = max(float(np.max(ratios[q])) for q in ratios if q != "phi")
    rows = {"servo": (servo, ("tau_limit", "dphi_limit")
                      + (("envelope_limit",) if nlp.limits.model == "envelope" else ())),
            "phi": (float(np.max(ratios["phi"])), ("phi_limit",))}
    for ratio, names in rows.values():
        if ratio > 1:
            for name in names:
                out = backoffs.scaled(out, name, ratio ** WHOLE_GAIT_EXPONENT, most)
    return out


# The whole gait's back-off tightens by rho^this, not rho: after back-offs joint by joint the
# start's excess follows the limits weakly. Measured on the 16-link robot (one run, an
# estimate): its start 0.90 % over, every servo row backed off by that 0.90 % left it 0.55 %
# over, an elasticity ln(1.0090 / 1.0055) / ln(1.0090) = 0.39 of the start's peak to the
# limits; rho^(1 / 0.39) = rho^2.6 would take it out, 3 leaves a margin. (From the first
# optimum, where the start's 10.7 % excess is the partial-amplitude gait's, one back-off of
# 10.7 % took it out with 0.34 % to spare: an elasticity near 1 there.)
WHOLE_GAIT_EXPONENT = 3


# a start's peak over a limit, per joint (per_joint_ratios) -> the NLP's rows of that limit
START_LIMITS = {"tau": "tau_limit", "dphi": "dphi_limit", "phi": "phi_limit",
                "envelope": "envelope_limit"}


def per_joint_ratios(s: Samples, limits: Limits) -> dict[str, np.ndarray]:
    """The samples' peak over each limit, per joint (each shape (n_joints,); 1 is on the limit):
    ``tau`` max |tau_j| / tau_s, ``dphi`` max |dphi_j| / omega_0, ``phi`` max |phi_j| /
    phi_max and, under the envelope model, ``envelope`` max |tau_j / tau_s + dphi_j /
    omega_0| (the rows of gaitopt.metrics.servo_usage, joint by joint). Row j is joint j of
    the model's outputs, the joint of the NLP's path rows j (GaitNLP.g_joints)."""
    u, v = s.outputs["tau"] / limits.torque, s.outputs["dphi"] / limits.joint_speed
    out = {"tau": np.max(np.abs(u), axis=1), "dphi": np.max(np.abs(v), axis=1),
           "phi": np.max(np.abs(s.outputs["phi"]), axis=1) / limits.joint_angle}
    if limits.model == "envelope":
        out["envelope"] = np.max(np.abs(u + v), axis=1)
    return out
