"""A gait from rest: run it until steady, and the gating criteria of a verification.

A periodic optimum (or a calibrated gait) is real only if the CPG's own ODE, started from
rest, reaches it (MODEL.md section 7): the same heading, phase lock at the optimised lags, and
the settled speed of the orbit. This module holds

- :func:`settle`: a simulation from rest that lasts until it is steady (:class:`SettleRule`):
  the cycle-mean speed changes by less than ``tolerance`` per cycle over ``cycles``
  consecutive cycles, *and* the creep the run has left, bounded geometrically from its
  cycle-to-cycle distances (:func:`creep_bound`), is below a fraction ``remainder`` of the
  gates' tolerances; with caps in cycles and in simulated seconds;
- :func:`perturbed_start`: the CPG's start from rest at a gait's phase biases, each joint pair
  displaced by a stated phase kick, so that the check asks the coupling to *restore* the lock
  (a joint whose amplitude is ~0 relays nothing, and the joints behind it then keep their
  kick: MODEL.md section 4);
- the criteria as pure functions of numbers (:func:`heading_error`, :func:`phase_lock_error`,
  :func:`aligned_orbit_difference`, :func:`row_scales`, :func:`cycle_distance`,
  :func:`creep_bound`, :class:`Criterion`, :func:`failures`), so that each can be tested on
  synthetic values.

Why the creep bound. A stable limit cycle is approached geometrically: the state one cycle
later differs from its limit by a factor q < 1 less (the largest Floquet multiplier's modulus),
so the run's last cycle is at most ``d q / (1 - q)`` away from the limit it approaches, d the
distance between its last two cycles (the geometric series of the remaining cycle-to-cycle
steps, each at most q times the one before). A figure measured on the last cycle (its
distance to the NLP's orbit, its phase lock) is then within that bound of the figure of the
limit itself: a gate on ``figure + bound`` is a gate on the limit, whatever the settling
time. Measured (PR of task L): the speed-steadiness rule alone (1e-3 per cycle) stopped the
CI smoke optimum (q = 0.72 per cycle) 0.19 % below its settled speed, which its speed row's
small span (4 cm/s of 64 cm/s) turned into an orbit distance of 0.0217 > 0.02; run 4 times as
long the same optimum settles at 0.0019 (the NLP's discretisation error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

import numpy as np

from .model import cpg as cpg_mod
from .model.dynamics import BODY_STATES, SwimmerModel
from .metrics import Samples
from .simulate import (SimulationResult, Simulator, evaluate_outputs, map_samples,
                       shared_simulator)

N_BODY = len(BODY_STATES)
_X, _Z, _THETA, _DX, _DZ, _DTHETA = range(6)

# The phase kick [rad] of the from-rest check: every joint pair but joint 1's (the
# reference) starts KICK ahead of its bias, all alike, so that the joints behind one that
# does not relay keep the kick together (alternating kicks could cancel in their mean). 0.5
# rad is 10 times the default phase-lock tolerance (a chain that does not restore the lock
# fails by a wide margin) and well inside the coupling's basin (sin grows up to pi / 2).
PHASE_KICK = 0.5
# Below this cycle-mean speed [m/s] the relative change per cycle is taken against it (a
# robot that hardly moves is steady when its speed changes by < tolerance x 1 mm/s).
SPEED_FLOOR = 1e-3
# The smallest scale [m/s, rad/s] of a row of the motion (a robot at rest has no span).
ROW_FLOOR = 1e-9


@dataclass(frozen=True)
class SettleRule:
    """When a run from rest is steady, and how long it may take.

    tolerance : relative change of the cycle-mean speed per cycle
    cycles : consecutive cycles that must meet it (and the cycles whose distances estimate
        the convergence factor q of :func:`creep_bound`)
    max_cycles, max_seconds : caps (whichever comes first) [cycles], [s simulated]
    min_cycles : cycles simulated before the first test
    remainder : the creep left, :func:`creep_bound` of the cycle-to-cycle distances
        (:func:`cycle_distance`, in units of the gates' tolerances), must be below this.
        0.1: a figure of the last cycle is within a tenth of its tolerance of the limit's,
        so a gate on figure + bound refuses a limit that passes by at most that much.
    orbit_tolerance : the tolerance of the motion's rows (|v| and dTheta, each over its
        :func:`row_scales`): the unit of their cycle-to-cycle distance
    phase_tolerance : the tolerance [rad] of the phase lock: the unit of the phase
        differences' change per cycle
    speed_share : the |v| row's scale is at least this share of the cycle-mean speed
        (:func:`row_scales`)
    """

    tolerance: float = 1e-3
    cycles: int = 3
    max_cycles: int = 300
    max_seconds: float = 240.0
    min_cycles: int = 10
    remainder: float = 0.1
    orbit_tolerance: float = 0.02
    phase_tolerance: float = 0.05
    speed_share: float = 0.25


@dataclass(frozen=True, eq=False)
class Settled:
    """A run from rest until steady: its samples, its cycle-mean speeds, its cycle-to-cycle
    distances and the creep they bound, and whether it settled.

    The model's outputs over the run (:attr:`outputs`) and the whole
    :class:`~gaitopt.simulate.SimulationResult` (outputs and drawing points, :attr:`result`)
    are evaluated on first use: at the fine grid's 800 samples a cycle they cost about as
    much as the integration (task T, 20 cycles of the shipped robot: outputs 0.05 CPU s,
    drawing points 0.01 s, CVODES 0.05-0.08 s; 0.40 and 0.32 s before the evaluation was
    buffered, gaitopt.simulate.call_buffered), and a run the start-up's bisection discards
    needs only its limits, often on a subset of its samples (:meth:`samples`), the kicked
    run of a verification only its states. The outputs are kept in ``memo``, which a copy made by
    ``dataclasses.replace`` shares (they do not depend on the joints' names)."""

    trajectory: np.ndarray = field(repr=False)
    # shape (n_states + 2, n_samples): the states, then the cumulative joint work and
    # dissipated energy [J], at t = 0, dt, ...
    dt: float                         # the sampling step [s]
    model: SwimmerModel = field(repr=False)
    parameters: np.ndarray = field(repr=False)
    samples_per_cycle: int
    joint_names: tuple[str, ...]
    cycle_speeds: np.ndarray          # cycle-mean resultant speed of every whole cycle [m/s]
    steady: bool
    cycles: int
    distances: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # cycle_distance of each cycle after the first [tolerances]
    creep: float = math.inf           # creep_bound of the distances [tolerances]
    memo: dict = field(default_factory=dict, repr=False)   # "outputs" once evaluated

    def last_changes(self, n: int) -> np.ndarray:
        return relative_changes(self.cycle_speeds)[-n:]

    @property
    def states(self) -> np.ndarray:
        """shape (n_states, n_samples)"""
        return self.trajectory[:-2]

    @property
    def time(self) -> np.ndarray:
        return np.arange(self.trajectory.shape[1]) * self.dt

    @property
    def frequency(self) -> float:
        return float(self.model.layout.unpack(self.parameters)["frequency"][0])

    @property
    def outputs(self) -> dict[str, np.ndarray]:
        """The model's outputs at every sample, by name (evaluated once)."""
        if "outputs" not in self.memo:
            self.memo["outputs"] = evaluate_outputs(self.model, self.states, self.parameters)
        return self.memo["outputs"]

    def samples(self, stride: int = 1) -> Samples:
        """The run's samples 0, stride, 2 stride, ... (every one: :attr:`outputs`; a coarser
        subset is evaluated on its own, not kept)."""
        if stride == 1 or "outputs" in self.memo:
            outputs = {k: v[:, ::stride] for k, v in self.outputs.items()}
        else:
            outputs = evaluate_outputs(self.model, self.states[:, ::stride], self.parameters)
        return Samples(time=self.time[::stride], outputs=outputs,
                       work=self.trajectory[-2, ::stride], frequency=self.frequency)

    @cached_property
    def result(self) -> SimulationResult:
        """The whole run as a simulation result (outputs and drawing points; built once)."""
        model, p, states = self.model, self.parameters, self.states
        n = states.shape[1]
        return SimulationResult(
            time=self.time, states=states, outputs=self.outputs,
            units={o.name: o.unit for o in model.output_info},
            labels={o.name: o.label for o in model.output_info},
            work=self.trajectory[-2], dissipated=self.trajectory[-1],
            frequency=self.frequency, joint_names=tuple(self.joint_names), parameters=p,
            integrator="cvodes", samples_per_cycle=self.samples_per_cycle,
            points=map_samples(model.geometry, states, p).reshape(2, -1, n, order="F"))


# --------------------------------------------------------------------------- pure criteria
def cycle_speeds(X: np.ndarray, Z: np.ndarray, samples_per_cycle: int,
                 frequency: float) -> np.ndarray:
    """Cycle-mean resultant speed of each whole cycle: |net displacement| / period."""
    n = (X.size - 1) // samples_per_cycle
    ends = np.arange(n + 1) * samples_per_cycle
    return np.hypot(np.diff(X[ends]), np.diff(Z[ends])) * frequency


def relative_changes(speeds: np.ndarray) -> np.ndarray:
    """|s_c - s_(c-1)| / max(|s_c|, SPEED_FLOOR) for each cycle after the first."""
    s = np.asarray(speeds, dtype=float)
    return np.abs(np.diff(s)) / np.maximum(np.abs(s[1:]), SPEED_FLOOR)


def is_steady(speeds: np.ndarray, tolerance: float, cycles: int) -> bool:
    """True if each of the last ``cycles`` cycle-to-cycle changes is below ``tolerance``."""
    changes = relative_changes(speeds)
    return changes.size >= cycles and bool(np.all(changes[-cycles:] < tolerance))


def motion_rows(states: np.ndarray) -> np.ndarray:
    """The rows the orbit is compared on: resultant speed |v| [m/s] and pitch rate dTheta
    [rad/s], shape (2, n) from body states (rows X, Z, Theta, dX, dZ, dTheta first)."""
    return np.vstack([np.hypot(states[_DX], states[_DZ]), states[_DTHETA]])


def row_scales(rows: np.ndarray, speed_share: float) -> np.ndarray:
    """The scale of each row of :func:`motion_rows` over one cycle: the pitch rate's span, and
    for |v| the larger of its span and ``speed_share`` times its mean.

    A smooth swimmer's |v| hardly varies over a cycle (the CI smoke optimum: 4 cm/s of 64
    cm/s), and scaled by that span alone a uniform offset of the speed by the settled-speed
    tolerance would fail the orbit's by a factor 4. With ``speed_share`` = settled-speed
    tolerance / orbit tolerance (5e-3 / 0.02 = 0.25 by default), an offset of |v| the speed
    criterion accepts is one the orbit criterion accepts too, and a change of the shape of
    |v| of a share ``orbit tolerance`` of its span is still refused when the span is larger
    than a quarter of the mean.
    """
    r = np.atleast_2d(rows)
    span = np.ptp(r, axis=1)
    scale = span.copy()
    scale[0] = max(span[0], speed_share * float(np.mean(np.abs(r[0, :-1]))))
    return np.maximum(scale, ROW_FLOOR)


def cycle_distance(previous: np.ndarray, last: np.ndarray, n_joints: int,
                   rule: SettleRule) -> float:
    """How far a run moved from one cycle to the next, in units of the gates' tolerances.

    previous, last : ndarray, shape (n_states, m + 1)
        Two consecutive whole cycles of a run (samples at the same phases of the CPG's
        clock: its period is exactly 1 / nu once locked, and a phase still drifting is
        part of the creep measured).

    The largest of: each row of :func:`motion_rows` sample by sample over its
    :func:`row_scales` (of ``last``) and ``rule.orbit_tolerance``; the change of the joints'
    phase differences (each joint's L oscillator against joint 1's, wrapped) between the
    cycles' ends over ``rule.phase_tolerance``.
    """
    rows_p, rows_l = motion_rows(previous), motion_rows(last)
    scale = row_scales(rows_l, rule.speed_share)
    motion = float(np.max(np.abs(rows_l - rows_p) / scale[:, None])) / rule.orbit_tolerance
    ph_p = l_phases(previous[:, -1:], n_joints)[:, 0]
    ph_l = l_phases(last[:, -1:], n_joints)[:, 0]
    phase = phase_lock_error(ph_l, ph_p) / rule.phase_tolerance
    return max(motion, phase)


def creep_bound(distances: np.ndarray, cycles: int, max_cycles: int) -> float:
    """A bound of the distance from a run's last cycle to the limit it approaches, in the
    units of ``distances`` (the cycle-to-cycle distances, :func:`cycle_distance`).

    Geometric convergence d_(c+1) <= q d_c gives the remaining path sum_(k>c) d_k <=
    d_c q / (1 - q). q is estimated as the largest ratio d_k / d_(k-1) over the last
    ``cycles`` cycles (the slowest of them). This bounds the creep once the slowest mode
    (the dominant Floquet multiplier) dominates, the ratios then constant; while faster modes
    still decay the ratios underestimate it (two modes at 0.3 and 0.72: the bound is 1 % low
    after 10 cycles, 5 % low after 8), a shortfall the gate's margin (``remainder`` = 0.1 of
    the tolerance) absorbs. Measured in task L's long runs: the ratios of the speed's
    changes constant to 2 digits from cycle 20 on (0.72 per cycle for the CI smoke optimum,
    0.94 for the 8-link optimum's kicked phases). A run whose distances do not
    (yet) shrink (q >= 1) has no geometric bound; its creep is then bounded only linearly over
    the longest run allowed, d_c ``max_cycles``: what a drift at its present rate could add
    within the cap (small only when d_c is at the integrator's noise). The smaller of both
    bounds is returned; inf with fewer than ``cycles`` + 1 distances.
    """
    d = np.asarray(distances, dtype=float)
    if d.size < cycles + 1 or not np.all(np.isfinite(d[-cycles - 1:])):
        return math.inf
    last = float(d[-1])
    linear = last * max_cycles
    prev = d[-cycles - 1:-1]
    if np.any(prev <= 0):
        return linear if last > 0 else 0.0
    q = float(np.max(d[-cycles:] / prev))
    return min(last * q / (1 - q), linear) if q < 1 else linear


def wrap(angle):
    """Angle(s) wrapped into [-pi, pi)."""
    return (np.asarray(angle, dtype=float) + math.pi) % (2 * math.pi) - math.pi


def heading_error(mean_pitch: float, target: float) -> float:
    """|mean pitch - target| wrapped to [0, pi]: a pi-turned orbit (tail first) gives pi."""
    return float(abs(wrap(mean_pitch - target)))


def phase_lock_error(phases: np.ndarray, reference: np.ndarray) -> float:
    """Largest wrapped difference between the joints' phase differences (each joint's L
    oscillator against joint 1's) in ``phases`` and in ``reference`` [rad].

    phases, reference : shape (n_joints,), the L oscillators' phases.
    """
    d = np.asarray(phases, dtype=float) - phases[0]
    d_ref = np.asarray(reference, dtype=float) - reference[0]
    return float(np.max(np.abs(wrap(d - d_ref)))) if d.size > 1 else 0.0


def aligned_orbit_difference(orbit_time: np.ndarray, orbit_values: np.ndarray,
                             orbit_phase0: float, frequency: float, values: np.ndarray,
                             time: np.ndarray, phase_end: float) -> np.ndarray:
    """Largest |values - orbit| per row after phase alignment.

    The orbit (one cycle, ``orbit_values`` of shape (rows, n) at ``orbit_time`` from 0 to
    its period, reference phase ``orbit_phase0`` at t = 0) is read at the orbit time whose
    reference phase equals the run's: the run's last sample has phase ``phase_end``, so the
    run's sample at ``time`` (shape (m,), ending at the last sample) sits at orbit time
    tau_end - (time[-1] - time), tau_end = wrap_2pi(phase_end - orbit_phase0) / (2 pi nu).
    """
    period = 1.0 / frequency
    tau_end = ((phase_end - orbit_phase0) % (2 * math.pi)) / (2 * math.pi * frequency)
    tau = (tau_end - (time[-1] - time)) % period
    ov = np.atleast_2d(orbit_values)
    rows = [np.interp(tau, orbit_time, row, period=period) for row in ov]
    return np.max(np.abs(np.atleast_2d(values) - np.vstack(rows)), axis=1)


@dataclass(frozen=True)
class Criterion:
    """One gating criterion: ``value`` must be ``<= bound`` (sense "max") or ``> bound``
    (sense "min")."""

    name: str
    value: float
    bound: float
    sense: str = "max"

    @property
    def passed(self) -> bool:
        if self.sense == "max":
            return bool(self.value <= self.bound)       # NaN fails
        return bool(self.value > self.bound)

    def describe(self) -> str:
        need = "<=" if self.sense == "max" else ">"
        return f"{self.name} = {self.value:.4g}, needs {need} {self.bound:.4g}"


def failures(criteria: list[Criterion]) -> list[str]:
    """The failed criteria, each named with its value and bound."""
    return [c.describe() for c in criteria if not c.passed]


# --------------------------------------------------------------------------- simulation
def perturbed_start(x_rest: np.ndarray, model: SwimmerModel, p: np.ndarray,
                    kick: float = PHASE_KICK) -> np.ndarray:
    """The rest state ``x_rest``'s body with the CPG at rest (r = dr = 0), its phases at the
    gait ``p``'s biases and every joint pair but joint 1's displaced by ``kick`` [rad] (both of its
    oscillators alike: the L-R bias pi stays exact)."""
    top = model.topology
    P = model.layout.unpack(p)
    cpg = cpg_mod.initial_state(P["phase_lags"], float(P["fin_phase"][0]), top.n_body,
                                top.has_fins)
    phases, _, _ = cpg_mod.state_slices(top.n_joints)
    th = cpg[phases].reshape(top.n_joints, 2)
    th[1:] += kick
    cpg[phases] = th.ravel()
    x = np.array(x_rest, dtype=float).copy()
    x[N_BODY:] = cpg
    return x


def l_phases(states: np.ndarray, n_joints: int) -> np.ndarray:
    """The L oscillators' phases (rows), shape (n_joints, n_samples)."""
    phases, _, _ = cpg_mod.state_slices(n_joints, offset=N_BODY)
    return states[phases][0::2]


def settle(model: SwimmerModel, p: np.ndarray, x0: np.ndarray, rule: SettleRule,
           samples_per_cycle: int = 64, joint_names: tuple[str, ...] = (),
           rtol: float = 1e-8, simulator: Simulator | None = None,
           refuse: Callable[[np.ndarray, int], bool] | None = None) -> Settled:
    """Simulate from ``x0`` (CVODES, the CPG's ODE) until steady (:class:`SettleRule`: the
    cycle-mean speed steady and the creep left, :func:`creep_bound` of the cycle-to-cycle
    distances, below ``rule.remainder``) or a cap is reached; the run is continued a cycle at
    a time.

    ``refuse``: a test of each newly simulated block of samples (within the first
    ``min_cycles`` cycles every cycle or so, as the simulator's chunks end, then each
    further cycle; its states, shape (n_states, n), and the index of its first sample in
    the run) that ends the run there when it returns True: a run whose verdict is already
    known (the start-up's refusal of a rate whose start exceeds the limits,
    gaitopt.optimize.startup.start_run) is not simulated to its steady end (its samples
    end at the refused block, possibly inside the first ``min_cycles``: the bisection's
    refused rates exceed their limits mid-rise, 1-7 cycles in). The blocks tested cover
    every sample; a run not refused is simulated in the same chunks as without ``refuse``,
    the same to the bit."""
    nu = float(model.layout.unpack(p)["frequency"][0])
    if nu <= 0:
        raise ValueError("the gait rests (frequency 0): nothing to settle")
    sim = simulator or shared_simulator(model, "cvodes", rtol=rtol, atol=rtol * 1e-2)
    cap = int(min(rule.max_cycles, math.floor(rule.max_seconds * nu)))
    cap = max(cap, rule.cycles + 1)
    spc = samples_per_cycle
    nj = model.topology.n_joints
    dt = 1.0 / (nu * spc)
    cycles = min(rule.min_cycles, cap)
    tested = 0                      # the first block's samples tested by refuse up to here

    def refused_so_far(so_far: np.ndarray) -> bool:
        nonlocal tested
        if so_far.shape[1] - 1 - tested < spc:           # about a cycle at a time
            return False
        block, start, tested = so_far[:-2, tested:], tested, so_far.shape[1] - 1
        return refuse(block, start)

    def settled(traj: np.ndarray, cycle_v: np.ndarray, reached: bool, n_cycles: int,
                d: np.ndarray) -> Settled:
        return Settled(trajectory=traj, dt=dt, model=model, parameters=p,
                       samples_per_cycle=spc, joint_names=tuple(joint_names),
                       cycle_speeds=cycle_v, steady=reached, cycles=n_cycles, distances=d,
                       creep=creep_bound(d, rule.cycles, rule.max_cycles))

    first = sim.run(x0, p, dt, cycles * spc, until=refused_so_far if refuse else None)
    # every whole cycle's samples (n_states + 2, spc + 1), the first block split
    whole = (first.shape[1] - 1) // spc
    per_cycle = [first[:, c * spc:(c + 1) * spc + 1] for c in range(whole)]
    distances = [cycle_distance(a[:-2], b[:-2], nj, rule)
                 for a, b in zip(per_cycle[:-1], per_cycle[1:])]
    # refused within the first block: not steady (its rule tests from min_cycles on)
    if whole < cycles:
        return settled(first, cycle_speeds(first[_X], first[_Z], spc, nu), False, whole,
                       np.array(distances))

    def speeds():
        X = np.concatenate([per_cycle[0][_X]] + [b[_X, 1:] for b in per_cycle[1:]])
        Z = np.concatenate([per_cycle[0][_Z]] + [b[_Z, 1:] for b in per_cycle[1:]])
        return cycle_speeds(X, Z, spc, nu)

    def steady() -> bool:
        return (is_steady(speeds(), rule.tolerance, rule.cycles)
                and creep_bound(np.array(distances), rule.cycles, rule.max_cycles)
                < rule.remainder)

    refused = refuse is not None and refuse(first[:-2, tested:], tested)
    while not refused and not steady() and cycles < cap:
        last = per_cycle[-1]
        nxt = sim.run(last[:-2, -1], p, dt, spc)
        nxt[-2:] += last[-2:, -1:]            # the energy integrals continue
        per_cycle.append(nxt)
        distances.append(cycle_distance(last[:-2], nxt[:-2], nj, rule))
        cycles += 1
        refused = refuse is not None and refuse(nxt[:-2], (cycles - 1) * spc)
    traj = np.hstack([per_cycle[0]] + [b[:, 1:] for b in per_cycle[1:]])
    return settled(traj, speeds(), steady(), cycles, np.array(distances))
