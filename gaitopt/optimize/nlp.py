"""The gait NLP: build once, solve with IPOPT, return a result with named parts."""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import casadi as ca
import numpy as np

from .. import interrupt, simulate
from ..codegen import Batch, available, cache_dir
from ..metrics import METRICS, OBJECTIVES, NLPWindow
from ..model import cpg as cpg_mod
from ..model.dynamics import SwimmerModel
from ..model.parameters import Layout
from ..newest import Newest
from . import backoff as backoffs
from ..shooting import (BODY, N_BODY_STATES, build_interval, interval_grid, mean_pitch,
                        periodicity, start_position)
from .derivatives import interval_derivatives, needs_compiling, nlp_derivatives, stage_requests
from ..spec.optimize import OptimizeSpec, Weighted, relay_amplitude
from .transcription import joint_motion, model_parameters, theta_from_p, theta_layout

LIMITED = ("tau", "dphi", "phi")                   # the path quantities the servo limits bound
NLP_METRICS = ("speed", "rms_moment", "energy_per_distance", "energy_per_cycle", "peak_moment")


# MUMPS's fill-reducing ordering of IPOPT's KKT systems (ICNTL(7)): its automatic choice
# (7) for small per-interval blocks, METIS (5) from METIS_FROM_PARAMETERS lifted CPG
# parameters per interval on. Every path row depends on all of an interval's parameters, so
# a block holds (states + parameters) x (path rows + slacks) entries. Measured (warm, same
# iterates under both orderings, CPU s): 4 posterior links (11 parameters) 1.0 automatic /
# 1.2 METIS for the whole solve; 8 links (19) 4.2 / 4.1; 16 links (35) 14.8 / 3.0 for its
# first 8 iterations (the factor held 3.5 million doubles under the automatic choice).
MUMPS_AUTOMATIC, METIS = 7, 5
METIS_FROM_PARAMETERS = 19

# How far IPOPT pushes the initial point's variables into their bounds' interior (its
# bound_push and bound_frac, default 1e-2 each). The guess is an orbit simulated within the
# bounds; pushing it 1e-2 off them cost the long chains iterations under heavy Hessian
# regularisation. Measured from the same guesses (one run each, iterations, same optimum to
# 1e-15 in every case): 3 / 4 (shipped) / 8 / 16 posterior links 39 / 37 / 57 / 194 at
# 1e-2, 39 / 37 / 45 / 135 at 1e-6; 16 links 163 at 1e-4, 134 at 1e-8; the largest
# regularisation of the 16-link solve 455 at 1e-2, 2.4 at 1e-6. (Other levers measured on
# the 16-link solve: the slacks' push slack_bound_push 1e-6 alone 194, nlp_scaling_method
# none 194, mu_strategy adaptive 126 but to an optimum 1.7 % slower, mu_init 1e-3 221 to
# one 0.2 % slower, the limited-memory Hessian not converged in 500.)
BOUND_PUSH = 1e-6
class OptimizationError(RuntimeError):
    """The NLP could not be built or solved."""


IterationCallback = Callable[[int, float, float], None]   # (iteration, objective, inf_pr)


@dataclass(frozen=True)
class Limits:
    """tau_s [N*m], omega_0 [rad/s], |phi| max [rad] and the servo model ('envelope' adds
    |tau / tau_s + dphi / omega_0| <= 1 to the box: gaitopt.metrics.servo_usage)."""

    torque: float
    joint_speed: float
    joint_angle: float
    model: str = "envelope"


@dataclass
class NLPSolution:
    """What the solver returned, unpacked by name.

    states : ndarray, shape (n_states, K + 1); theta : dict of ndarray; time : shape (K + 1,)
    """

    theta: dict[str, np.ndarray]
    theta_vector: np.ndarray
    p: np.ndarray
    states: np.ndarray
    time: np.ndarray
    objective: float
    metrics: dict[str, float]
    status: str
    success: bool
    iterations: int
    solve_time: float
    build_time: float
    active: list[str] = field(default_factory=list)
    w: np.ndarray | None = None                  # the decision vector (a warm start)
    backoff: dict[str, float] = field(default_factory=dict)   # path limits tightened
    multipliers: "Multipliers | None" = None     # IPOPT's at the solution (a warm start)


# IPOPT's warm start from given multipliers (the installed IPOPT's option names, from its
# print_options_documentation): the initial point is kept, pushed into the bounds' interior
# by 1e-9 instead of the cold start's 1e-2 (bound_push, bound_frac, and the same for the
# slacks and the bound multipliers), and the barrier starts at mu = 1e-6, near where the
# solve that gave the multipliers ended (IPOPT's tol here is 1e-8: the default mu_init 0.1
# would first pull the iterate back to the central path, undoing the start).
WARM_START_OPTIONS = {"ipopt.warm_start_init_point": "yes",
                      "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_bound_frac": 1e-9,
                      "ipopt.warm_start_slack_bound_push": 1e-9,
                      "ipopt.warm_start_slack_bound_frac": 1e-9,
                      "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.mu_init": 1e-6}
# The iterations a warm start may take before it is given up (the caller then solves from the
# point alone, gaitopt.optimize.driver.refine_limits). Warm re-solves measured: 5-22
# iterations for 3-8 posterior links, 63 for the reactive robot's max speed (68 from the point
# alone); the 16-link robot's failed after 500 (218 s with the re-solve that followed). 100
# keeps every warm re-solve seen that succeeds and bounds the loss of one that does not.
WARM_START_MAX_ITER = 100
# A warm start whose path bounds moved (a back-off's re-solve: gaitopt.optimize.driver.
# resolve_backed_off) puts the inequalities' slacks this far inside their new bounds (IPOPT's
# warm_start_slack_bound_push and _frac; the scaled limits are 1 - b, so 1e-3 of the limit,
# the verification's constraint tolerance). The rows active at the old limit lie b outside
# the new one; projected 1e-9 inside it, each slack sits at its bound with a multiplier of
# order one, and the fraction-to-the-boundary rule cut IPOPT's first steps to ~1e-8 (the
# 8-link robot's refinement, a 1.2 % back-off: alpha_pr 3e-9, 3e-8, 1.6e-2, ... over its
# first 10 iterations, 31 in all; 9 with 1e-3, 10 with 1e-4 and 3e-3, to the same optimum
# within 5e-12). The shipped robot from its optimum, back-offs of 0.2 / 0.5 / 1 / 2 / 5 %:
# 5 / 7 / 9 / 8 / 9 iterations against 7 / 7 / 21 / 16 / 26, the same optima to 1e-11. The
# variables' own bounds and the bound multipliers keep WARM_START_OPTIONS' 1e-9: a warm
# start whose bounds did not move (an earlier optimum of the same NLP) keeps its slacks.
MOVED_BOUNDS_OPTIONS = {"ipopt.warm_start_slack_bound_push": 1e-3,
                        "ipopt.warm_start_slack_bound_frac": 1e-3}

# IPOPT's initial barrier parameter for a re-solve from an earlier optimum's point alone (no
# multipliers; the limits' refinement when a back-off moves bounds far or a warm start
# failed: gaitopt.optimize.driver.resolve_backed_off). From its default 0.1 the barrier term,
# summed over some thousand path rows, outweighs the objective: the first iterations pull the
# point back to the slow gait of the central path and the solve retraces the cold one. From
# 1e-4 it stays near the point it was given. Measured from the same first solves (iterations,
# the optimum the same to 1e-7 in speed): the 16-link robot's first re-solve (joint 9's
# envelope 9.6 %, the nodes' 1.3 %) 46 against 100 (1e-3 with multipliers z = mu / s: 118,
# 1e-5 so: 131); the 8-link refinement's 24 against 42 (1e-3: 35, 1e-5: 20). The first solve
# from a guess keeps 0.1: 1e-2 took 267 iterations, 1e-3 221, for 16 links.
RESTART_MU = 1e-4

# The derivatives CasADi builds for an nlpsol of automatic derivatives (its own name -> the
# option that hands it to another nlpsol): the solvers of one objective scale share them, as
# they share the compiled ones. Building them again cost 0.03 / 0.06 / 0.21 s of CPU per
# solver for 4 (the shipped robot) / 8 / 16 posterior links, against 0.4 / 0.8 / 2.8 s for
# the first; given, 0.002 s (benchmarks/solver_variants.py, load 9). The optimum is the same
# to the bit. A solver without one of them (no nlp_hess_l under a limited-memory Hessian)
# hands on the others.
AUTOMATIC_DERIVATIVES = {"nlp_grad_f": "grad_f", "nlp_jac_g": "jac_g",
                         "nlp_hess_l": "hess_lag"}


@dataclass(frozen=True)
class Multipliers:
    """IPOPT's Lagrange multipliers at a solution: of the constraints g (lam_g, shape (n_g,))
    and of the variables' bounds (lam_x, shape (n_w,)). A warm start for a solve of an NLP of
    the same shape (:meth:`GaitNLP.solve`)."""

    lam_g: np.ndarray
    lam_x: np.ndarray


# The pieces of a GaitNLP that depend only on the robot (its topology and the reference
# parameters folded in), the CPG transcription and one interval's integration (substeps, power
# smoothing), not on K, the bounds, the limits or the objective: the joint motion, the
# interval's functions and its derivatives assembled from the compiled stage. A sweep's or a
# study's cases in one worker process usually differ in those values only, and rebuilt the
# same pieces each time (on the 200-case test sweep, K = 10 x 2 substeps: about 45 % of a
# case's CPU time, with the reference simulation). Kept per process, the newest few: each
# holds CasADi functions of some MB at most (the oldest is dropped).
SHARED_PIECES = 4
_PIECES: Newest[tuple] = Newest(SHARED_PIECES)
_DERIVATIVES: Newest[tuple[ca.Function, ca.Function]] = Newest(SHARED_PIECES)


def pieces_key(model: SwimmerModel, p_ref: np.ndarray, cpg: str, periodic: bool,
               substeps: int, power_smoothing: float | None) -> tuple:
    """What the shared pieces of a GaitNLP are built from. Values included: p_ref's entries
    other than the decision parameters are folded into the interval's functions as numbers,
    so equal keys mean identical functions; the entries theta replaces
    (:func:`~gaitopt.optimize.transcription.model_parameters`: the gait a warm-started case
    takes from its predecessor's optimum) are left out, as the functions never read them."""
    fixed = np.array(p_ref, dtype=float)
    gait = model_parameters(model, np.full(theta_layout(model).size, np.nan),
                            np.zeros_like(fixed))
    fixed[np.isnan(np.asarray(gait, dtype=float).ravel())] = 0.0
    return (model.topology, fixed.shape, fixed.tobytes(), cpg, periodic, substeps,
            None if power_smoothing is None else float(power_smoothing))


def clear_shared_pieces() -> None:
    """Forget the per-process shared pieces (the next GaitNLP builds its own)."""
    _PIECES.clear()
    _DERIVATIVES.clear()


class GaitNLP:
    """Multiple-shooting NLP of a periodic or transient gait problem.

    Decision vector w (named blocks, see :attr:`wl`): theta (the CPG parameters), the node
    states X (n_x, K + 1), the window integrals E = int sum|tau dphi| and S = int M^2, the
    epigraph variable of a peak-moment objective, and per-interval copies of theta.

    Every constraint is *linear* in the interval outputs Y_k = G(z_k) (z_k = (x_k, theta_k)),
    and the objective does not involve them; so the Lagrangian's Hessian is the sum of the
    per-interval Hessians of mu_k' G(z_k) (mu_k the multipliers carried over to Y_k) and the
    small Hessian of the rest. With ``derivatives: compiled`` those per-interval derivatives
    are compiled to C once (cached) and assembled here (PERFORMANCE.md: compile small
    functions with their derivatives, never the whole NLP).

    Parameters
    ----------
    model : SwimmerModel
    spec : OptimizeSpec
    p_ref : ndarray
        Model parameter vector of the reference gait (the fixed entries are taken from it).
    limits : Limits
    x_start : ndarray, optional
        Start state of a transient problem (body; the CPG starts from rest).
    held_fins : bool
        Fish mode with fins: the fins are held (``gaitopt.model.parameters``: their joint
        turns them out of the swimming plane), so their amplitude is 0 and their phase and
        the angle of attack stay at the gait's values, whatever ``variables`` allow. Without
        this the NLP swung the fins in the plane, a motion ``gaitopt simulate`` of the same
        gait never makes, and reported fin amplitudes that fish mode cannot have.
    """

    def __init__(self, model: SwimmerModel, spec: OptimizeSpec, p_ref: np.ndarray,
                 limits: Limits, x_start: np.ndarray | None = None, cpg: str | None = None,
                 held_fins: bool = False):
        t0 = time.perf_counter()
        self.model, self.spec, self.p_ref, self.limits = model, spec, p_ref, limits
        self.held_fins = held_fins and model.topology.has_fins
        self.K = K = spec.transcription.intervals
        self.periodic = spec.kind == "periodic"
        cpg = cpg or spec.transcription.cpg or "closed_form"
        self.pieces_key = key = pieces_key(model, p_ref, cpg, self.periodic,
                                           spec.transcription.substeps, spec.power_smoothing)
        def make_pieces() -> tuple:
            motion = joint_motion(model, p_ref, cpg, self.periodic)
            return motion, build_interval(motion, spec.transcription.substeps, self.periodic,
                                          power_smoothing=spec.power_smoothing)

        self.motion, shooting = _PIECES.get_or_make(key, make_pieces)
        self.tl: Layout = theta_layout(model)
        nx, nth = self.motion.n_x, self.tl.size
        self.n_x = nx
        self.shooting = shooting
        self.interval, self.node = shooting.function, shooting.node
        self.has_peak = any(METRICS[OBJECTIVES[name].metric].needs_peak
                            for name in self._objective_names())
        self.wl = Layout((("theta", nth), ("X", nx * (K + 1)), ("E", 1), ("S", 1),
                          ("peak", int(self.has_peak)), ("lifted", nth * K)))
        w = ca.MX.sym("w", self.wl.size)
        W = self.wl.split(w)
        theta = W["theta"]
        X = ca.reshape(W["X"], nx, K + 1)
        lifted = ca.reshape(W["lifted"], nth, K)
        E, S = W["E"], W["S"]
        peak = W["peak"] if self.has_peak else None
        nu = self.tl.split(theta)["frequency"]

        # interval outputs, as a placeholder Y: every use below is linear in it
        self.n_y = shooting.outputs.size
        Y = ca.MX.sym("Y", self.n_y, K)
        out = shooting.outputs.split(Y)
        self.C = interval_grid(K, self.periodic, spec.horizon)
        self.Z = shooting.inputs.assemble(x=X[:, :K], theta=lifted)   # node inputs, (n_z, K)

        g, lbg, ubg, names, joints = [], [], [], [], []

        def add(expr, lo, hi, name, joint=-1):
            expr = ca.vec(expr)
            g.append(expr)
            lbg.append(np.full(expr.numel(), lo))
            ubg.append(np.full(expr.numel(), hi))
            names.extend([name] * expr.numel())
            joints.extend([joint] * expr.numel())

        # Lifting: each interval gets its own copy of theta, tied by linear equalities, so
        # the Hessian is block-diagonal over the intervals (casiopeia issue 8).
        add(lifted - ca.repmat(theta, 1, K), 0, 0, "lifting")
        add(out["x_next"] - X[:, 1:], 0, 0, "continuity")
        scale = {"tau": limits.torque, "dphi": limits.joint_speed, "phi": limits.joint_angle}
        for qty in LIMITED:                      # every substep start of every interval
            for j, row in enumerate(shooting.path_rows(out["path"], qty)):   # row j: joint j
                add(row / scale[qty], -1, 1, f"{qty}_limit", j)
        if limits.model == "envelope":           # the DC servo's torque-speed line
            for j, (tau, dphi) in enumerate(zip(shooting.path_rows(out["path"], "tau"),
                                                shooting.path_rows(out["path"], "dphi"))):
                add(tau / limits.torque + dphi / limits.joint_speed, -1, 1, "envelope_limit",
                    j)
        moment = shooting.path_rows(out["path"], "M_Theta")[0]   # (substeps, K)

        body = slice(0, N_BODY_STATES)
        oscillators = slice(N_BODY_STATES, nx)
        if self.periodic:
            # pin the translations (X, Z); level swimming or the mean pitch pins the rotation
            add(start_position(X), 0, 0, "start_position")
            if nx > N_BODY_STATES:
                add(X[oscillators, 0] - self._cpg_start(theta, on_limit_cycle=True), 0, 0,
                    "cpg_on_limit_cycle")
            add(periodicity(X, spec.level), 0, 0, "periodicity")
            if spec.mean_pitch is not None:
                add(mean_pitch(X), spec.mean_pitch, spec.mean_pitch, "mean_pitch")
            else:                # heading: head first, not an orbit turned by pi
                add(mean_pitch(X), -math.pi / 2, math.pi / 2, "heading")
            first, window = 0, 1 / nu
        else:
            if x_start is None:
                raise ValueError("a transient problem needs its start state")
            add(X[body, 0] - x_start[body], 0, 0, "start_body")
            if nx > N_BODY_STATES:
                add(X[oscillators, 0] - self._cpg_start(theta, on_limit_cycle=False), 0, 0,
                    "cpg_from_rest")
            # the window spans whole intervals: the nearest to final_window
            first = K - max(1, int(round((spec.final_window or spec.horizon) / spec.horizon
                                         * K)))
            window = (K - first) * spec.horizon / K
            if spec.level_window:
                add(X[BODY["Z"], K] - X[BODY["Z"], first], 0, 0, "level_window")
        self.window_first = first
        add(E - ca.sum2(out["energy_abs"][:, first:]), 0, 0, "energy_integral")
        add(S - ca.sum2(out["moment_sq"][:, first:]), 0, 0, "moment_integral")
        self.window = NLPWindow(distance=X[BODY["X"], K] - X[BODY["X"], first], duration=window,
                                frequency=nu, energy=E, moment_sq=S, moment=moment[:, first:],
                                peak=peak)
        if spec.min_speed is not None:
            add(METRICS["speed"].nlp(self.window), spec.min_speed, math.inf, "min_speed")
        if peak is not None:
            add(moment[:, first:] - peak, -math.inf, 0, "peak_moment_epigraph")
            add(moment[:, first:] + peak, 0, math.inf, "peak_moment_epigraph")

        metrics = [METRICS[name].nlp(self.window) for name in NLP_METRICS]
        self.w, self.Y = w, Y
        self.g_of = ca.Function("g_of", [w, Y], [ca.vertcat(*g)])
        self.Y_of = self.node.map(K)(self.Z, self.C)
        self.Y_fun = ca.Function("Y", [w], [self.Y_of])
        self.g = self.g_of(w, self.Y_of)
        self.metrics_fun = ca.Function("metrics", [w], [ca.Function(
            "m", [w, Y], [ca.vertcat(*metrics)])(w, self.Y_of)])
        self.metric_names = list(NLP_METRICS)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.g_names = names
        self.g_joints = np.array(joints)         # a path row's joint; -1: not a path row
        self._solvers: dict[tuple, tuple[ca.Function, SolverMonitor]] = {}
        # the objective and its derivatives' Functions per objective scale, shared by the
        # solvers of every start option set (cold, warm, moved bounds, from an optimum):
        # compiled ones (nlp_derivatives), or those CasADi built for the first solver
        self._objectives: dict[tuple, tuple[ca.MX, dict]] = {}
        # on the first need, or those of another NLP of the same pieces in this process
        self._interval_derivatives: tuple[ca.Function, ca.Function] | None = None
        self.build_time = time.perf_counter() - t0
        self.compile_time = 0.0

    def interval_derivatives(self) -> tuple[ca.Function, ca.Function]:
        """One interval's ``jac(z, c) -> (Y, dY/dz)`` and ``hess(z, c, mu)`` from the compiled
        stage derivatives: built (and compiled, if this robot shape is new) on the first call
        unless :meth:`derivatives_in_background` did; the wall time is
        :attr:`compile_time`."""
        if self._interval_derivatives is None:
            with self.derivatives_in_background():
                pass
        return self._interval_derivatives

    @contextlib.contextmanager
    def derivatives_in_background(self) -> Iterator[Callable[[], None]]:
        """Load or compile the stage derivatives while the block runs (gcc in other
        processes); they are ready when it ends. An exception in the block stops the
        compilers (see :class:`~gaitopt.codegen.Batch`).

        The simulation's right-hand side, when this process has not got it yet, is compiled
        in the same batch, first: the block's value is a function that waits for it alone
        and hands it to this process's simulators (:func:`gaitopt.simulate.adopt_compiled`),
        so that the block can simulate (the initial guess's orbit) while gcc compiles the
        stage derivatives. (Before, the simulator's own batch of the right-hand side and
        the model's outputs ran beside the stage's: four compilers on two cores, and the
        guess waited for both of the simulator's.)"""
        if self._interval_derivatives is None:
            self._interval_derivatives = _DERIVATIVES.get(self._derivatives_key())
        if self._interval_derivatives is not None:
            yield lambda: None
            return
        t0 = time.perf_counter()
        rhs = [] if simulate.known_rhs(self.model) is not None else [
            simulate.rhs_request(self.model)]
        with Batch(rhs + stage_requests(self)) as batch:
            def simulation_ready() -> None:
                if rhs:
                    simulate.adopt_compiled(self.model, rhs=batch.get(0))
            yield simulation_ready
            *got, jac_F, hess_F = batch.result()
        if rhs:
            simulate.adopt_compiled(self.model, rhs=got[0])
        self._interval_derivatives = _DERIVATIVES.put(self._derivatives_key(),
                                                      interval_derivatives(self, jac_F, hess_F))
        self.compile_time = time.perf_counter() - t0

    def _derivatives_key(self) -> tuple:
        """The shared pieces' key and the compile cache the stage derivatives come from (a
        process that changes GAITOPT_CACHE loads or compiles them from the new one)."""
        return (*self.pieces_key, str(cache_dir()))

    def needs_compiling(self) -> bool:
        """Whether the first solve will compile this robot shape's derivatives."""
        return (self.derivatives_mode() == "compiled" and self._interval_derivatives is None
                and self._derivatives_key() not in _DERIVATIVES and needs_compiling(self))

    def _objective_names(self) -> list[str]:
        obj = self.spec.objective
        return list(obj.terms) if isinstance(obj, Weighted) else [obj]

    def _cpg_start(self, theta, on_limit_cycle: bool):
        """The CPG's state at t = 0: phases at their biases; r = R (limit cycle) or 0 (rest)."""
        top, T = self.model.topology, self.tl.split(theta)
        amplitude = (T["amplitudes"], T["amplitudes"]) if on_limit_cycle else None
        return cpg_mod.initial_state(T["phase_lags"], T["fin_phase"], top.n_body,
                                     top.has_fins, amplitude=amplitude)

    # ------------------------------------------------------------------ bounds and guess
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        V = self.spec.variables
        lo = np.full(self.w.numel(), -np.inf)
        hi = np.full(self.w.numel(), np.inf)
        ref = self.theta_from_p(self.p_ref)
        th = self.wl.slice("theta")
        held = np.zeros(self.tl.size, dtype=bool)      # the entries kept at the gait's values
        for name, _ in self.tl.entries:
            b = getattr(V, name)
            own = self.tl.slice(name)
            sl = slice(th.start + own.start, th.start + own.stop)
            if b.fixed:
                held[own] = True
                continue
            if b.min is not None:
                lo[sl] = b.min
            if b.max is not None:
                hi[sl] = b.max
            if name == "amplitudes":             # every joint relays the coupling
                lo[sl] = np.maximum(lo[sl], self.relay_amplitude)
        if self.held_fins:      # fish mode: the fins' amplitude (0 in the gait's values:
            # joint 1 locks through joint 2, not them), phase and angle of attack held
            held[self.tl.slice("amplitudes").start + self.model.topology.n_body] = True
            for name in ("fin_phase", "angle_of_attack"):
                held[self.tl.slice(name)] = True
        lo[th][held] = hi[th][held] = ref[held]
        lo[self.wl.slice("peak")] = 0.0   # the lifted copies stay free: tied by equalities
        return lo, hi

    @property
    def relay_amplitude(self) -> float:
        """The least R_j [rad]: relay_rate / w. The phase coupling a joint sends its
        neighbours scales with its amplitude r_k (MODEL.md section 4: r_k w sin(...)), so a
        joint with R ~ 0 stops relaying and the joints behind it never lock; R_j w >=
        relay_rate keeps every link's locking rate at least relay_rate."""
        w = float(self.model.layout.unpack(self.p_ref)["coupling_weight"][0])
        return relay_amplitude(self.spec.relay_rate, w)

    def theta_from_p(self, p: np.ndarray) -> np.ndarray:
        return theta_from_p(self.model, p)

    def pack(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """w from theta and node states; the integrals and the epigraph from their values."""
        w = self.wl.pack({"theta": theta, "X": states.ravel(order="F"), "E": 0.0, "S": 0.0,
                          "peak": [1.0] * int(self.has_peak), "lifted": np.tile(theta, self.K)})
        Y = self.shooting.outputs.split(np.asarray(self.Y_fun(w)))
        first = self.window_first
        w[self.wl.slice("E")] = np.sum(Y["energy_abs"][0, first:])
        w[self.wl.slice("S")] = np.sum(Y["moment_sq"][0, first:])
        if self.has_peak:
            w[self.wl.slice("peak")] = self.metrics(w)["peak_moment"]
        return w

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        W = self.wl.unpack(w)
        return W["theta"], W["X"].reshape((self.n_x, self.K + 1), order="F")

    def metrics(self, w: np.ndarray) -> dict[str, float]:
        values = np.asarray(self.metrics_fun(w)).ravel()
        return dict(zip(self.metric_names, map(float, values)))

    # ------------------------------------------------------------------ solve
    def objective(self, w0: np.ndarray) -> ca.MX:
        """The objective's NLP term; a weighted sum's terms each divided by its normaliser,
        the metric's magnitude at w0."""
        obj = self.spec.objective
        if isinstance(obj, Weighted):
            ref = self.metrics(w0)
            return sum(weight * OBJECTIVES[name].term(self.window)
                       / OBJECTIVES[name].normaliser(ref) for name, weight in obj.terms.items())
        return OBJECTIVES[obj].term(self.window)

    def derivatives_mode(self) -> str:
        mode = self.spec.solver.derivatives
        if mode == "auto":
            small = self.motion.name == "closed_form"
            mode = "compiled" if small and available() else "automatic"
        return mode

    def g_bounds(self, backoff: dict[str, float] | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """The constraints' bounds, the scaled path limits named in ``backoff`` tightened
        from +-1 to +-(1 - b): a limit's rows for every joint (``{'tau_limit': 0.004}``) or
        for one joint (``{'envelope_limit[9]': 0.09}``, which replaces the limit's own key
        for that joint; gaitopt.optimize.backoff)."""
        lbg, ubg = self.lbg.astype(float), self.ubg.astype(float)   # copies
        names = np.array(self.g_names)
        for k, b in sorted((backoff or {}).items(),           # a limit's key, then its joints'
                           key=lambda item: backoffs.parse(item[0])[1] is not None):
            name, joint = backoffs.parse(k)
            rows = (names == name) & ((self.g_joints == joint) if joint is not None else True)
            if not rows.any():
                raise ValueError(f"back-off {k!r}: no such path limit rows in this NLP")
            lbg[rows], ubg[rows] = -(1 - b), 1 - b
        return lbg, ubg

    def solve(self, w0: np.ndarray, callback: IterationCallback | None = None,
              normalise_at: np.ndarray | None = None,
              backoff: dict[str, float] | None = None,
              multipliers: Multipliers | None = None,
              bounds_moved: bool = False, from_optimum: bool = False) -> NLPSolution:
        """Solve from w0. A weighted objective is normalised by its terms' values at
        ``normalise_at`` (default: w0), so that solves from several starts share one scale.
        ``backoff`` tightens path limits (:meth:`g_bounds`). ``multipliers`` (of an earlier
        solve of this NLP, or of one of its shape): IPOPT starts from them too, with
        :data:`WARM_START_OPTIONS`, and with :data:`MOVED_BOUNDS_OPTIONS` too if
        ``bounds_moved`` (the multipliers' solve had other path bounds: a back-off);
        multipliers of another shape are refused (ValueError). ``from_optimum``: w0 is an
        earlier optimum of this NLP (other bounds) and no multipliers are given: the barrier
        starts at :data:`RESTART_MU`."""
        warm = multipliers is not None
        if warm and from_optimum:
            raise ValueError("from_optimum is the start from a point alone, without "
                             "multipliers")
        if warm and (multipliers.lam_g.shape != (self.g.numel(),)
                     or multipliers.lam_x.shape != (self.w.numel(),)):
            raise ValueError(f"multipliers of another NLP: lam_g {multipliers.lam_g.shape}, "
                             f"lam_x {multipliers.lam_x.shape} for n_g = {self.g.numel()}, "
                             f"n_w = {self.w.numel()}")
        t0 = time.perf_counter()
        solver = self._solver(w0 if normalise_at is None else normalise_at, callback,
                              ("moved" if bounds_moved else "same") if warm else None,
                              from_optimum)
        build = self.build_time + time.perf_counter() - t0
        lo, hi = self.bounds()
        lbg, ubg = self.g_bounds(backoff)
        w0 = np.clip(w0, lo, hi)
        duals = {"lam_g0": multipliers.lam_g, "lam_x0": multipliers.lam_x} if warm else {}
        t1 = time.perf_counter()
        with interrupt.deferred():               # SolverMonitor stops IPOPT on a signal
            sol = solver(x0=w0, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg, **duals)
        solve_time = time.perf_counter() - t1
        stats = solver.stats()
        self.last_stats = stats
        w = np.asarray(sol["x"]).ravel()
        theta, states = self.unpack(w)
        p = np.asarray(model_parameters(self.model, theta, self.p_ref)).ravel()
        g = np.asarray(sol["g"]).ravel()
        parts = self.tl.unpack(theta)
        horizon = 1 / parts["frequency"][0] if self.periodic else self.spec.horizon
        return NLPSolution(
            theta=parts, theta_vector=theta, p=p, states=states,
            time=np.linspace(0, horizon, self.K + 1), objective=float(sol["f"]),
            metrics=self.metrics(w), status=str(stats.get("return_status")),
            success=bool(stats.get("success")), iterations=int(stats.get("iter_count", -1)),
            solve_time=solve_time, build_time=build,
            active=self._active(w, g, lo, hi, lbg, ubg), w=w, backoff=dict(backoff or {}),
            multipliers=Multipliers(np.asarray(sol["lam_g"]).ravel(),
                                    np.asarray(sol["lam_x"]).ravel()))

    def _solver(self, w_ref: np.ndarray, callback: IterationCallback | None,
                warm: str | None = None, from_optimum: bool = False) -> ca.Function:
        """The IPOPT solver, built once per objective scale (a weighted objective's terms at
        w_ref), callback and start (``warm``: None from the point alone; ``'same'``
        :data:`WARM_START_OPTIONS`; ``'moved'`` these and :data:`MOVED_BOUNDS_OPTIONS`;
        ``from_optimum``: :data:`RESTART_MU`), and reused by later solves (e.g. from further
        starts)."""
        weighted = isinstance(self.spec.objective, Weighted)
        scale = tuple(self.metrics(w_ref).values()) if weighted else ()
        key = (scale, callback, warm, from_optimum)
        if key in self._solvers:
            solver, progress = self._solvers[key]
            progress.it = 0
            return solver
        sv = self.spec.solver
        opts = {"ipopt.max_iter": sv.max_iter, "ipopt.tol": sv.tol,
                "ipopt.print_level": sv.print_level, "print_time": False,
                "ipopt.hessian_approximation": sv.hessian,
                "ipopt.mumps_pivot_order": (METIS if self.tl.size >= METIS_FROM_PARAMETERS
                                            else MUMPS_AUTOMATIC),
                "ipopt.bound_push": BOUND_PUSH, "ipopt.bound_frac": BOUND_PUSH,
                "ipopt.sb": "yes", **(WARM_START_OPTIONS if warm else {}),
                **(MOVED_BOUNDS_OPTIONS if warm == "moved" else {})}
        if warm:
            opts["ipopt.max_iter"] = min(sv.max_iter, WARM_START_MAX_ITER)
        if from_optimum:
            opts["ipopt.mu_init"] = RESTART_MU
        progress = SolverMonitor(self.w.numel(), self.g.numel(), self.lbg, self.ubg, callback)
        opts["iteration_callback"] = progress
        compiled = self.derivatives_mode() == "compiled"
        if (scale, compiled) not in self._objectives:
            f = self.objective(w_ref)
            self._objectives[scale, compiled] = (f, nlp_derivatives(self, f) if compiled
                                                 else {})
        f, derivatives = self._objectives[scale, compiled]
        opts.update(derivatives)
        solver = ca.nlpsol("gait", "ipopt", {"x": self.w, "f": f, "g": self.g}, opts)
        if not derivatives:                   # (automatic: the next solvers take these)
            self._objectives[scale, compiled] = (f, {
                option: solver.get_function(name)
                for name, option in AUTOMATIC_DERIVATIVES.items() if solver.has_function(name)})
        self._solvers[key] = (solver, progress)
        return solver

    def _active(self, w, g, lo, hi, lbg, ubg, tol: float = 1e-6) -> list[str]:
        found = set()
        for name, value, a, b in zip(self.g_names, g, lbg, ubg):
            if a != b and (abs(value - a) < tol * max(1, abs(a)) or
                           abs(value - b) < tol * max(1, abs(b))):
                found.add(name)
        start = self.wl.slice("theta").start
        for name, _ in self.tl.entries:
            sl = self.tl.slice(name)
            sl = slice(start + sl.start, start + sl.stop)
            for k, (v, a, b) in enumerate(zip(w[sl], lo[sl], hi[sl])):
                if a != b and (abs(v - a) < 1e-5 * max(1, abs(a)) or
                               abs(v - b) < 1e-5 * max(1, abs(b))):
                    found.add(f"{name}[{k}] bound")
        return sorted(found)


class SolverMonitor(ca.Callback):
    """IPOPT's iteration callback: stops the solver when the job is interrupted and, if given
    ``report``, reports (iteration, objective, primal infeasibility) to it.

    Stopping: the callback returns 1 once :func:`gaitopt.interrupt.requested`, and IPOPT ends
    with ``User_Requested_Stop`` at that iteration (the solve runs in
    :func:`gaitopt.interrupt.deferred`, which then raises Interrupted). Without ``report`` it
    takes no inputs (nothing is copied out per iteration)."""

    def __init__(self, nx: int = 0, ng: int = 0, lbg=(), ubg=(),
                 report: IterationCallback | None = None):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.report = nx, ng, report
        self.lbg, self.ubg = np.asarray(lbg), np.asarray(ubg)
        self.it = 0
        self.construct("monitor", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if self.report is None:
            return ca.Sparsity(0, 0)
        if name in ("f",):
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        if self.report is not None:
            g = np.asarray(arg[ca.nlpsol_out().index("g")]).ravel()
            f = float(arg[ca.nlpsol_out().index("f")])
            inf = float(np.max(np.concatenate([[0], self.lbg - g, g - self.ubg])))
            self.report(self.it, f, inf)
        self.it += 1
        return [1 if interrupt.requested() else 0]
