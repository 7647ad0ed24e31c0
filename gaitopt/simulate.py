"""Forward simulation of a problem: the body and its CPG from one symbolic right-hand side.

Two integrators over the same ``rhs(x, p)``:

- ``cvodes``: CVODES (through CasADi) with error control (rtol, atol);
- ``rk4``: classical fixed-step Runge-Kutta, the integrator the NLP transcription uses.

Joint work and dissipated drag energy are integrated alongside as two extra states (under the
same error control), so the energy balance can be checked to integration accuracy rather than
to the sampling of the output grid.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from typing import Callable, Iterator

import casadi as ca
import numpy as np

from . import __version__, interrupt
from .codegen import Batch, Request, compiled, compiled_all, request_for
from .integrators import rk4_interval
from .limits import MAX_STEPS_PER_SAMPLE
from .metrics import (METRICS, Samples, evaluate, peak_abs, peak_servo_usage,
                      plausibility_warnings, stride_figures)
from .model import cpg as cpg_mod
from .model.dynamics import SwimmerModel, build_model
from .model.parameters import Topology, gait_values, physical_values
from .spec import Problem, sample_grid


# the summary's figures (gaitopt.metrics): key -> metric, each key the metric's own name, so
# that "energy_per_cycle" means the servos' energy here as in an optimisation's figures
AVERAGE_SPEED = {"forward": "speed", "vertical": "vertical_speed",
                 "resultant": "resultant_speed"}
SUMMARY_STEADY = {name: name for name in (
    "mean_joint_power", "net_work_per_cycle", "net_work_per_distance", "energy_per_cycle",
    "energy_per_distance", "mean_pitch")}
PER_JOINT_PEAKS = {"peak_abs_joint_torque": "tau", "peak_abs_joint_speed": "dphi"}


# integrators kept per simulator, one per output grid (dt, samples per chunk): a job's
# simulator (shared_simulator) meets a few grids per gait; every new frequency is a new grid
CHUNK_FUNCTIONS = 32


class SimulationError(RuntimeError):
    """The integrator failed (e.g. too many steps, a non-finite state)."""


ProgressCallback = Callable[[float, float], None]   # (time reached, total time)


@dataclass(frozen=True)
class SimulationResult:
    """Time histories of one simulation.

    Attributes
    ----------
    time : ndarray, shape (n_samples,)
    states : ndarray, shape (n_states, n_samples)
        x = (X, Z, Theta, dX, dZ, dTheta, x_cpg).
    outputs : dict of ndarray, each shape (size, n_samples)
        The model's named outputs (see :attr:`units`).
    work : ndarray, shape (n_samples,)
        Cumulative joint work, int sum_j tau_j dphi_j dt [J].
    dissipated : ndarray, shape (n_samples,)
        Cumulative energy dissipated by drag [J].
    """

    time: np.ndarray
    states: np.ndarray
    outputs: dict[str, np.ndarray]
    units: dict[str, str]
    labels: dict[str, str]
    work: np.ndarray
    dissipated: np.ndarray
    frequency: float
    joint_names: tuple[str, ...]
    parameters: np.ndarray
    integrator: str
    samples_per_cycle: int
    points: np.ndarray = field(repr=False)   # shape (2, n_points, n_samples), for drawing

    def __getitem__(self, name: str) -> np.ndarray:
        value = self.outputs[name]
        return value[0] if value.shape[0] == 1 else value

    def window(self, cycles: int) -> slice:
        """Samples spanning the last ``cycles`` whole cycles (or the last half at rest)."""
        n = self.time.size - 1
        if self.frequency <= 0:
            return slice(n // 2, n + 1)
        span = min(cycles, n // self.samples_per_cycle) * self.samples_per_cycle
        if span == 0:
            raise ValueError("the simulation is shorter than one cycle: no whole cycle to "
                             "average over")
        return slice(n - span, n + 1)

    def average_speed(self, cycles: int) -> dict[str, float]:
        """Average forward, vertical and resultant speed [m/s] over the last whole cycles.

        forward = dX / dt, vertical = dZ / dt over the window, resultant = the norm of both.
        """
        return evaluate(AVERAGE_SPEED, Samples.of(self, self.window(cycles)))

    def summary(self, cycles: int) -> dict[str, object]:
        w = self.window(cycles)
        steady, whole = Samples.of(self, w), Samples.of(self)
        duration = self.time[w][-1] - self.time[w][0]
        per_joint = {key: dict(zip(self.joint_names, map(float, peak_abs(whole, output))))
                     for key, output in PER_JOINT_PEAKS.items()}
        window = {key: METRICS[name].value(steady) for key, name in SUMMARY_STEADY.items()}
        return {
            "average_speed": evaluate(AVERAGE_SPEED, steady),
            "average_window": {"start": float(self.time[w][0]), "end": float(self.time[w][-1]),
                               "cycles": int(round(duration * self.frequency))
                               if self.frequency > 0 else 0},
            "peak_abs_moment": METRICS["peak_moment"].value(whole),
            "peak_abs_moment_steady": METRICS["peak_moment"].value(steady),
            **per_joint,
            "frequency": self.frequency,
            # JSON null where undefined (per distance when the robot swims nowhere)
            **{key: value if math.isfinite(value) else None for key, value in window.items()},
            "integrator": self.integrator,
            "duration": float(self.time[-1]),
            "units": {"average_speed": METRICS["speed"].unit,
                      "peak_abs_moment": METRICS["peak_moment"].unit,
                      "peak_abs_joint_torque": METRICS["peak_servo_torque"].unit,
                      "peak_abs_joint_speed": METRICS["peak_joint_speed"].unit,
                      "frequency": "Hz", **{key: METRICS[name].unit
                                            for key, name in SUMMARY_STEADY.items()}},
        }

    def columns(self) -> dict[str, np.ndarray]:
        """Flat named columns with units, for CSV."""
        cols = {"t [s]": self.time}
        for name, value in self.outputs.items():
            unit = self.units[name]
            if value.shape[0] == 1:
                cols[f"{name} [{unit}]"] = value[0]
            else:
                names = (self.joint_names if value.shape[0] == len(self.joint_names)
                         else ("x", "z"))
                for row, sub in zip(value, names):
                    cols[f"{name}_{sub} [{unit}]"] = row
        cols["joint_work [J]"] = self.work
        cols["dissipated_energy [J]"] = self.dissipated
        return cols

    def save_csv(self, path) -> None:
        cols = self.columns()
        header = ",".join(cols)
        data = np.column_stack(list(cols.values()))
        np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.9g")


# --------------------------------------------------------------------------- setup
def parameter_vector(problem: Problem, model: SwimmerModel | None = None) -> np.ndarray:
    model = model or build_model(Topology.of(problem.robot))
    mode = problem.spec.mode
    values = gait_values(problem.gait, problem.cpg, problem.robot, mode)
    values.update(physical_values(problem.robot, mode))
    return model.layout.pack(values)


def initial_state(problem: Problem, model: SwimmerModel, p: np.ndarray) -> np.ndarray:
    """Body at the given pose and velocity; CPG at rest with phases at their biases."""
    G = model.layout.unpack(p)
    top = model.topology
    x_cpg = cpg_mod.initial_state(G["phase_lags"], float(G["fin_phase"][0]), top.n_body,
                                  top.has_fins, problem.gait.initial_phase)
    init = problem.simulation.initial
    return np.concatenate([init.position, init.velocity, x_cpg])


class Simulator:
    """Integrates a model on a uniform output grid, in chunks (for progress reporting)."""

    def __init__(self, model: SwimmerModel, method: str = "cvodes", rtol: float = 1e-8,
                 atol: float = 1e-10, rk4_step: float = 2.5e-3, compile: bool = True):
        if method not in ("cvodes", "rk4"):
            raise ValueError(f"unknown integrator '{method}' (valid: cvodes, rk4)")
        self.model, self.method = model, method
        self.rtol, self.atol, self.rk4_step = rtol, atol, rk4_step
        aug = known_rhs(model) if compile else None
        if aug is None:
            aug = augmented_rhs(model)
            if compile:
                # the model's outputs too (every run's samples go through them), in the same
                # batch of compiles: gcc builds the two side by side
                requests = [request_for(aug, RHS_FLAGS)]
                if _known_outputs(model) is None:
                    requests.append(outputs_request(model))
                adopt_compiled(model, *compiled_all(requests))
                aug = known_rhs(model)
        xm, pm = ca.MX.sym("x", model.n_states + 2), ca.MX.sym("p", model.layout.size)
        self._dae = {"x": xm, "p": pm, "ode": aug(xm, pm)}
        self._aug_rhs = aug
        self._cache: dict[tuple, ca.Function] = {}

    def _chunk_function(self, dt: float, m: int) -> ca.Function:
        key = (dt, m)
        if key not in self._cache:
            if len(self._cache) >= CHUNK_FUNCTIONS:     # a shared simulator meets many
                del self._cache[next(iter(self._cache))]    # grids: the oldest goes
            if self.method == "cvodes":
                opts = {"reltol": self.rtol, "abstol": self.atol,
                        "max_num_steps": MAX_STEPS_PER_SAMPLE,      # per output interval
                        "disable_internal_warnings": True,
                        "linear_multistep_method": "adams",
                        "nonlinear_solver_iteration": "functional"}
                grid = [dt * (k + 1) for k in range(m)]
                self._cache[key] = ca.integrator("sim", "cvodes", self._dae, 0.0, grid, opts)
            else:
                n_x = self.model.n_states + 2
                substeps = max(1, math.ceil(dt / self.rk4_step - 1e-9))
                step = rk4_interval(self._aug_rhs, n_x, self.model.layout.size, substeps)
                self._cache[key] = step.mapaccum(m)
        return self._cache[key]

    def run(self, x0: np.ndarray, p: np.ndarray, dt: float, n_samples: int,
            chunk: int = 256, progress: ProgressCallback | None = None,
            until: Callable[[np.ndarray], bool] | None = None) -> np.ndarray:
        """States (and the two energy integrals) at t = 0, dt, ..., n_samples * dt.

        ``until``: called after each chunk with the samples so far (shape (n_states + 2,
        m + 1)); True ends the run there, its later chunks not simulated (the samples
        returned are those so far). The chunks are the same either way, so a run that goes
        on is the run without ``until``, to the bit.

        Returns
        -------
        ndarray, shape (n_states + 2, n_samples + 1), or (n_states + 2, m + 1) if ``until``
        ended it after m samples
        """
        out = np.zeros((self.model.n_states + 2, n_samples + 1))
        out[:-2, 0] = x0
        done = 0
        while done < n_samples:
            m = min(chunk, n_samples - done)
            F = self._chunk_function(dt, m)
            xk = out[:, done]                  # body, CPG and the two energy integrals
            try:
                # a signal is only recorded while CVODES runs (raised inside its poll it would
                # come back as CV_RHSFUNC_FAIL), and raised as Interrupted after the chunk
                with interrupt.deferred():
                    if self.method == "cvodes":
                        block = call_buffered(F, {"x0": xk, "p": p}, "xf")
                    else:
                        block = np.asarray(F(xk, p, dt))
            except RuntimeError as exc:
                why = str(exc).splitlines()[-1]
                if "TOO_MUCH_WORK" in str(exc):
                    why = (f"more than {MAX_STEPS_PER_SAMPLE:,} steps between two output "
                           "samples: a stiff problem (an extreme parameter value?)")
                raise SimulationError(f"integration failed after t = {done * dt:.3f} s: "
                                      f"{why}") from None
            if not np.all(np.isfinite(block)):
                raise SimulationError(f"non-finite state after t = {done * dt:.3f} s")
            out[:, done + 1: done + 1 + m] = block
            done += m
            if progress is not None:
                progress(done * dt, n_samples * dt)
            if until is not None and done < n_samples and until(out[:, :done + 1]):
                return out[:, :done + 1]
        return out


# this process's simulators: (model, method, rtol, atol, rk4_step) -> Simulator
_SHARED: dict[tuple, "Simulator"] = {}


def shared_simulator(model: SwimmerModel, method: str = "cvodes", rtol: float = 1e-8,
                     atol: float = 1e-10, rk4_step: float = 2.5e-3) -> Simulator:
    """This process's :class:`Simulator` of ``model`` with these settings, built on first use.

    Building one serialises the right-hand side to find its compiled library (generating its
    C source for that took about 0.08 s for the shipped robot) and each new output grid
    builds a CVODES integrator; the optimiser's start-up bisection and verification run a
    dozen simulations of one model, so they share one. Models are built once per topology (:func:`build_model`), so the
    model's identity is the key (the entry holds the model: its id is not reused)."""
    key = (id(model), method, float(rtol), float(atol), float(rk4_step))
    sim = _SHARED.get(key)
    if sim is None or sim.model is not model:
        sim = _SHARED[key] = Simulator(model, method, rtol, atol, rk4_step)
    return sim


def rotate_states(states: np.ndarray, angle: float) -> np.ndarray:
    """Rotate positions and velocities about the origin and shift Theta, shape (n, m) states.

    A symmetry of the model with neutral, coincident buoyancy and still water: a motion
    rotated in the plane is again a motion (used to pin the pitch of initial guesses).
    """
    out = states.copy()
    c, s = math.cos(angle), math.sin(angle)
    for a, b in ((0, 1), (3, 4)):
        out[a], out[b] = c * states[a] - s * states[b], s * states[a] + c * states[b]
    out[2] += angle
    return out


MAP_CHUNK = 4096   # samples per call of a mapped function: one call over all of a long run's
                   # samples took about 6 kB per sample at its peak (0.67 GB for 100,000),
                   # chunks about 1 kB: the results' own size
MAP_SMALLEST = 64  # the smallest mapped size: a run's last chunk is padded up to a power of
                   # two from here to MAP_CHUNK, so a function is mapped at most 7 times


# this process's mapped functions: (id(fun), n) -> (fun, its map over n samples); the entry
# holds fun, so its id is not reused. Building a map took 0.02-0.1 s (the shipped robot's
# outputs at 4096), and every run has its own number of samples: built anew for each run,
# the maps took 0.8 s of the shipped robot's warm optimisation (task T's profile)
_MAPPED: dict[tuple[int, int], tuple[ca.Function, ca.Function]] = {}


def mapped(fun: ca.Function, n: int) -> ca.Function:
    """``fun(x, p)`` mapped over n samples of x, p the same for all (not repeated: a map's
    unmapped input), built once per process for each function and size."""
    entry = _MAPPED.get((id(fun), n))
    if entry is None or entry[0] is not fun:
        entry = _MAPPED[(id(fun), n)] = (fun, fun.map(f"{fun.name()}_map{n}", "serial", n,
                                                       [1], []))
    return entry[1]


def map_size(m: int) -> int:
    """The mapped size that evaluates a chunk of m <= MAP_CHUNK samples: the next power of
    two, at least MAP_SMALLEST, at most MAP_CHUNK."""
    return min(MAP_CHUNK, max(MAP_SMALLEST, 1 << max(0, m - 1).bit_length()))


def call_buffered(fun: ca.Function, inputs: dict[str, np.ndarray], output: str) -> np.ndarray:
    """One output of ``fun`` at numeric inputs (by name; the others zero), evaluated through
    CasADi's function buffer: the arrays are read and written in place, in column-major
    order, with none of the conversions to and from CasADi's DM of an ordinary call.

    Why: those conversions cost about 0.1 us per number each way, more than the evaluation
    itself (task T, the shipped robot: its outputs at 4096 samples 32 ms called, 9.6 ms
    buffered; a CVODES chunk of 256 samples 2.5 ms against 0.9 ms; the same numbers to the
    bit). A function with a structural zero in these inputs or this output is called as
    usual; a failed evaluation raises CasADi's RuntimeError as a call does.

    Returns
    -------
    ndarray, shape fun.size_out(output)
    """
    i_out = fun.index_out(output)
    shape = fun.size_out(i_out)
    if not (fun.sparsity_out(i_out).is_dense()
            and all(fun.sparsity_in(name).is_dense() for name in inputs)):
        return np.asarray(fun(**inputs)[output])   # a structural zero: an ordinary call
    buffer, evaluate = fun.buffer()
    keep = []                      # the arrays the buffer points into, alive until evaluated
    for name, value in inputs.items():
        i = fun.index_in(name)
        flat = np.asfortranarray(value, dtype=float).ravel(order="F")
        if flat.size != fun.nnz_in(i):
            raise ValueError(f"{fun.name()}: input {name} needs {fun.nnz_in(i)} values, "
                             f"got {flat.size}")
        keep.append(flat)
        buffer.set_arg(i, memoryview(flat))
    out = np.empty(shape[0] * shape[1])
    buffer.set_res(i_out, memoryview(out))
    evaluate()
    return out.reshape(shape, order="F")


def map_samples(fun: ca.Function, states: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``fun(x, p)`` at every column of ``states``, in chunks of MAP_CHUNK samples, laid out
    as ``fun.map(n_samples)`` lays them out (each sample's output matrix side by side).

    The maps are this process's (:func:`mapped`), evaluated through their buffers
    (:func:`call_buffered`); a chunk shorter than its map is padded with copies of its last
    sample, whose outputs are dropped. ``p`` is passed once, not repeated per sample
    (repeated and converted, it cost about as much as the evaluation).

    Returns
    -------
    ndarray, shape (rows, columns * n_samples)
        ``rows`` x ``columns``: the shape of fun's output for one sample.
    """
    n, cols = states.shape[1], fun.size2_out(0)
    out = np.empty((fun.size1_out(0), cols * n))
    pc = np.asarray(p, dtype=float).reshape(-1, 1)
    for start in range(0, n, MAP_CHUNK):
        block = states[:, start: start + MAP_CHUNK]
        m = block.shape[1]
        size = map_size(m)
        if size > m:
            block = np.hstack([block, np.repeat(block[:, -1:], size - m, axis=1)])
        F = mapped(fun, size)
        y = call_buffered(F, {F.name_in(0): block, F.name_in(1): pc}, F.name_out(0))
        out[:, start * cols: (start + m) * cols] = y[:, : m * cols]
    return out


# this process's compiled model outputs and right-hand sides: id(model) -> (model, compiled
# function); the entry holds the model, so its id is not reused (models are built once per
# topology)
_OUTPUTS: dict[int, tuple[SwimmerModel, ca.Function]] = {}
_RHS: dict[int, tuple[SwimmerModel, ca.Function]] = {}


def augmented_rhs(model: SwimmerModel) -> ca.Function:
    """``gaitopt_ode(xa, p)``: the right-hand side with the energy integrals (joint work,
    dissipated energy) as two more states (uncompiled). One call gives both: as CVODES
    quadratures they cost a second evaluation of the whole function, measured 0.058 s against
    0.035 s for 20 s."""
    x = ca.SX.sym("x", model.n_states)
    p = ca.SX.sym("p", model.layout.size)
    y = model.outputs(x, p)
    sl = model.output_slices()
    quad = ca.vertcat(ca.sum1(y[sl["joint_power"]]), y[sl["drag_power"]])
    xa = ca.SX.sym("xa", model.n_states + 2)
    return ca.Function("gaitopt_ode", [xa, p], [ca.vertcat(model.rhs(xa[:-2], p),
                                                          ca.substitute(quad, x, xa[:-2]))])


# -O1: CVODES calls the right-hand side at every step, and -Og made it about a third slower
# (8 links: 152 against 112 us a call, for 1.4 against 2.0 s of gcc; load 8)
RHS_FLAGS = "-O1"


def rhs_request(model: SwimmerModel) -> Request:
    """The compile request of :func:`augmented_rhs`."""
    return request_for(augmented_rhs(model), RHS_FLAGS)


def outputs_request(model: SwimmerModel) -> Request:
    """The compile request of :func:`outputs_function`."""
    return request_for(outputs_function(model), "-O1")


def adopt_compiled(model: SwimmerModel, rhs: ca.Function | None = None,
                   outputs: ca.Function | None = None) -> None:
    """Use these compiled functions of ``model`` (from a batch of compiles the caller ran:
    gaitopt.optimize's, which compiles the right-hand side first and the outputs while it
    solves) in every simulator and output evaluation of this process."""
    if rhs is not None:
        _RHS[id(model)] = (model, rhs)
    if outputs is not None:
        _OUTPUTS[id(model)] = (model, outputs)


@contextlib.contextmanager
def outputs_in_background(model: SwimmerModel) -> Iterator[None]:
    """Compile the model's outputs (:func:`compiled_outputs`) while the block runs, if this
    process has not got them; they are ready when it ends (an exception in the block stops
    the compiler). gaitopt.optimize wraps its first solve in it: IPOPT works on one core, gcc
    on the other, and nothing before the solve needs the outputs (its guess is states only,
    the reference gait's run follows the solve)."""
    if _known_outputs(model) is not None:
        yield
        return
    with Batch([outputs_request(model)]) as batch:
        yield
        adopt_compiled(model, outputs=batch.result()[0])


def known_rhs(model: SwimmerModel) -> ca.Function | None:
    """This process's compiled right-hand side of ``model``, if made (None: not yet)."""
    entry = _RHS.get(id(model))
    return entry[1] if entry is not None and entry[0] is model else None


def outputs_function(model: SwimmerModel) -> ca.Function:
    """``model.outputs`` as a CasADi function ``gaitopt_outputs(x, p) -> y`` (uncompiled)."""
    x = ca.SX.sym("x", model.n_states)
    p = ca.SX.sym("p", model.layout.size)
    return ca.Function("gaitopt_outputs", [x, p], [model.outputs(x, p)], ["x", "p"], ["y"])


def _known_outputs(model: SwimmerModel) -> ca.Function | None:
    """This process's compiled outputs of ``model``, if made (None: not yet)."""
    entry = _OUTPUTS.get(id(model))
    return entry[1] if entry is not None and entry[0] is model else None


def compiled_outputs(model: SwimmerModel) -> ca.Function:
    """``model.outputs`` compiled to C (cached on disk like the right-hand side; its first
    :class:`Simulator` compiles both together), or uncompiled where compiling is impossible.

    Why: every simulated run's samples pass through the outputs (torques, powers, energies);
    in CasADi's virtual machine they took 1.4 s of an 8-link robot's 9.5 s warm optimisation
    (startup bisection, refinement and verification: 12 runs), about 50 us a sample."""
    fun = _known_outputs(model)
    if fun is None:
        fun = compiled(outputs_function(model), flags="-O1")
        _OUTPUTS[id(model)] = (model, fun)
    return fun


def evaluate_outputs(model: SwimmerModel, states: np.ndarray, p: np.ndarray) -> dict:
    """The model's outputs at every column of ``states``, by name (:func:`compiled_outputs`)."""
    y = map_samples(compiled_outputs(model), states, p)
    return {name: y[s] for name, s in model.output_slices().items()}


def simulate_parameters(model: SwimmerModel, p: np.ndarray, x0: np.ndarray, duration: float,
                        *, method: str = "cvodes", rtol: float = 1e-8, atol: float = 1e-10,
                        rk4_step: float = 2.5e-3, samples_per_cycle: int = 64,
                        joint_names: tuple[str, ...] = (),
                        progress: ProgressCallback | None = None,
                        simulator: Simulator | None = None) -> SimulationResult:
    """Simulate the model with parameter vector p from state x0 (the library's core call)."""
    frequency = float(model.layout.unpack(p)["frequency"][0])
    dt, n = sample_grid(frequency, duration, samples_per_cycle)
    sim = simulator or shared_simulator(model, method, rtol, atol, rk4_step)
    traj = sim.run(x0, p, dt, n, progress=progress)
    states = traj[:-2]
    outputs = evaluate_outputs(model, states, p)
    pts = map_samples(model.geometry, states, p).reshape(2, -1, n + 1, order="F")
    return SimulationResult(
        time=np.arange(n + 1) * dt, states=states, outputs=outputs,
        units={o.name: o.unit for o in model.output_info},
        labels={o.name: o.label for o in model.output_info},
        work=traj[-2], dissipated=traj[-1], frequency=frequency,
        joint_names=tuple(joint_names), parameters=p, integrator=sim.method,
        samples_per_cycle=samples_per_cycle if frequency > 0 else 0, points=pts)


def simulate(problem: Problem, progress: ProgressCallback | None = None,
             method: str | None = None,
             simulator: Simulator | None = None) -> SimulationResult:
    """Simulate a validated problem with its own settings.

    Parameters
    ----------
    problem : Problem
    progress : callable, optional
        Called as ``progress(time reached, total time)`` after each chunk.
    method : {'cvodes', 'rk4'}, optional
        Overrides the problem's integrator.
    simulator : Simulator, optional
        A simulator of this problem's topology and integrator settings to reuse (it compiles
        its right-hand side once; a sweep keeps one per process). Built if None.

    Returns
    -------
    SimulationResult
    """
    model = build_model(Topology.of(problem.robot))
    if simulator is not None and simulator.model is not model:
        raise ValueError("the simulator was built for another topology")
    p = parameter_vector(problem, model)
    settings = problem.simulation
    x0 = initial_state(problem, model, p)
    return simulate_parameters(
        model, p, x0, settings.duration, method=method or settings.integrator,
        rtol=settings.rtol, atol=settings.atol, rk4_step=settings.rk4_step,
        samples_per_cycle=settings.samples_per_cycle,
        joint_names=tuple(problem.robot.joint_names()), progress=progress,
        simulator=simulator)


def robot_mass(robot) -> float:
    """Total mass of the robot's links and fins [kg]."""
    mass = robot.head.mass + sum(b.mass for b in robot.body)
    if robot.fins is not None:
        mass += robot.fins.count * robot.fins.mass
    return mass


def servo_and_plausibility(problem: Problem, result: SimulationResult) -> dict[str, object]:
    """The servo limits' use over the whole run (both models; the envelope is the default
    limit model, MODEL.md section 6) and the plausibility figures over the averaging window
    (gaitopt.metrics.stride_figures), with warnings outside the ranges swimmers reach."""
    servos = problem.robot.servos
    whole = Samples.of(result)
    w = result.window(problem.simulation.average_cycles)
    figures = stride_figures(result.points[:, :, w], result.time[w], result.frequency,
                             len(problem.robot.body))
    figures["cost_of_transport"] = METRICS["cost_of_transport"].value(Samples.of(
        result, w, total_mass=robot_mass(problem.robot), gravity=problem.robot.gravity))
    return {
        "servo_limits": {"model": "envelope", "stall_torque_N_m": servos.stall_torque,
                         "no_load_speed_rad_s": servos.no_load_speed,
                         "peak_usage": peak_servo_usage(whole, servos.stall_torque,
                                                        servos.no_load_speed, "envelope"),
                         "peak_usage_box": peak_servo_usage(whole, servos.stall_torque,
                                                            servos.no_load_speed, "box")},
        "plausibility": {**figures, "warnings": plausibility_warnings(figures)}}


def summary(problem: Problem, result: SimulationResult) -> dict[str, object]:
    out = result.summary(problem.simulation.average_cycles)
    out.update(servo_and_plausibility(problem, result))
    out["problem"] = problem.raw
    out["problem_file"] = problem.path
    out["robot"] = problem.robot.model_dump(mode="json")
    out["gaitopt_version"] = __version__
    return out

