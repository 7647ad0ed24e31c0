"""The work a problem asks for, checked against :mod:`gaitopt.limits` at validation."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..limits import MAX_CYCLES, MAX_RK4_STEPS, MAX_SAMPLES, REST_SAMPLE_INTERVAL
from ..reader import ProblemError
from .optimize import relay_amplitude
from .problem import ProblemSpec


def sample_grid(frequency: float, duration: float, samples_per_cycle: int) -> tuple[float, int]:
    """The output grid of a simulation: a whole number of samples per cycle, 10 ms at rest.

    Returns
    -------
    dt : float
        Sample interval [s].
    n : int
        Number of intervals (n + 1 samples from t = 0).
    """
    dt = (1.0 / (frequency * samples_per_cycle) if frequency > 0
          else REST_SAMPLE_INTERVAL)
    return dt, int(math.floor(duration / dt + 1e-9))


@dataclass(frozen=True)
class SimulationWork:
    """What a problem's simulation asks for (checked against :mod:`gaitopt.limits`).

    Attributes
    ----------
    frequency : float
        The gait's frequency [Hz]; 0 at rest.
    cycles : float
        duration x frequency.
    samples : int
        Output samples, t = 0 included.
    rk4_steps : int or None
        Fixed steps of ``integrator: rk4``; None for CVODES (adaptive).
    """

    frequency: float
    cycles: float
    samples: int
    rk4_steps: int | None

    @staticmethod
    def of(spec: ProblemSpec) -> "SimulationWork":
        sim, frequency = spec.simulation, spec.frequency
        dt, n = sample_grid(frequency, sim.duration, sim.samples_per_cycle)
        steps = None
        if sim.integrator == "rk4":         # as Simulator: ceil(dt / rk4_step) per sample
            steps = n * max(1, math.ceil(dt / sim.rk4_step - 1e-9))
        return SimulationWork(frequency, sim.duration * frequency, n + 1, steps)


def check_work(spec: ProblemSpec, where: str) -> None:
    """The simulation at least one cycle long and within the limits on work."""
    sim, work = spec.simulation, SimulationWork.of(spec)
    field = f"{where}: simulation.duration"
    if work.frequency > 0 and work.samples <= sim.samples_per_cycle:   # no whole cycle
        raise ProblemError(f"{field}: {sim.duration:g} s is shorter than one cycle "
                           f"({1 / work.frequency:.4g} s at {work.frequency:.4g} Hz): no "
                           "whole cycle to average over")
    if work.cycles > MAX_CYCLES:
        raise ProblemError(f"{field}: {sim.duration:g} s at {work.frequency:.4g} Hz is "
                           f"{work.cycles:,.0f} cycles, more than the limit of "
                           f"{MAX_CYCLES:,}")
    if work.samples > MAX_SAMPLES:
        raise ProblemError(f"{field}: {sim.duration:g} s at {work.samples / sim.duration:.4g} "
                           f"samples/s is {work.samples:,} output samples, more than the "
                           f"limit of {MAX_SAMPLES:,} (fewer simulation.samples_per_cycle or "
                           "a shorter duration)")
    if work.rk4_steps is not None and work.rk4_steps > MAX_RK4_STEPS:
        raise ProblemError(f"{where}: simulation.rk4_step: {sim.rk4_step:g} s over "
                           f"{sim.duration:g} s is {work.rk4_steps:,} RK4 steps, more than "
                           f"the limit of {MAX_RK4_STEPS:,}")


def check_optimize(spec: ProblemSpec, where: str) -> None:
    """An optimisation starts from a swimming gait; its amplitudes' upper bound leaves room
    for the least amplitude that relays the phase coupling; a transient one's horizon within
    the limit on cycles (at the largest frequency its bounds allow)."""
    opt = spec.optimize
    if opt is None:
        return
    if spec.frequency <= 0:
        raise ProblemError(f"{where}: gait.drive: the reference gait rests (drive below "
                           "cpg.drive_low): no initial guess to start the optimisation from")
    amplitudes = opt.variables.amplitudes
    if not amplitudes.fixed and amplitudes.max is not None:
        floor = relay_amplitude(opt.relay_rate, spec.cpg.coupling_weight)
        if amplitudes.max < floor:       # (IPOPT raised on lower > upper bounds: a traceback)
            raise ProblemError(f"{where}: optimize.variables.amplitudes.max: {amplitudes.max} "
                               f"rad is below the least amplitude {floor:g} rad every joint "
                               "keeps to relay the phase coupling (optimize.relay_rate / "
                               "cpg.coupling_weight): raise it or lower relay_rate")
    if opt.kind == "transient" and opt.horizon is not None:
        top = opt.variables.frequency.max
        fastest = max(spec.frequency, top if top is not None else 0.0)
        if opt.horizon * fastest > MAX_CYCLES:
            raise ProblemError(f"{where}: optimize.horizon: {opt.horizon:g} s at up to "
                               f"{fastest:.4g} Hz is {opt.horizon * fastest:,.0f} cycles, "
                               f"more than the limit of {MAX_CYCLES:,}")
