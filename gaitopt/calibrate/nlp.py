"""The calibration NLP: the fitted parameters' map to the model, the periodic orbits by
multiple shooting, and the least-squares fit solved by IPOPT."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Callable

import casadi as ca
import numpy as np

from .. import interrupt
from ..metrics import METRICS, NLPWindow
from ..model.parameters import Layout
from ..optimize.nlp import WARM_START_OPTIONS, SolverMonitor
from ..spec import Problem
from ..shooting import (BODY, N_BODY_STATES, ClosedFormCPG, build_interval, interval_grid,
                        orbit_guess, periodicity, require_swimming, start_position)
from ..simulate import initial_state
from .parameter_map import ParameterMap
from ..spec.calibrate import QUANTITIES
from .problem import Calibration

# the metric behind each target quantity (gaitopt.metrics); a quantity of two modes is the
# ratio of the metric in the first to the metric in the second (QUANTITIES[name].modes)
QUANTITY_METRIC = {"speed": "speed", "peak_moment": "peak_moment",
                   "dolphin_speed": "speed", "fish_speed": "speed",
                   "dolphin_peak_moment": "peak_moment", "fish_peak_moment": "peak_moment",
                   "speed_ratio_dolphin_fish": "speed"}


def quantity_value(name: str, own_mode: str, per_mode: dict[str, dict[str, object]]):
    """A target quantity from its metric's values per mode (symbolic or numeric)."""
    metric = QUANTITY_METRIC[name]
    modes = QUANTITIES[name].modes or (own_mode,)
    if len(modes) == 2:
        return per_mode[modes[0]][metric] / per_mode[modes[1]][metric]
    return per_mode[modes[0]][metric]


def moved_peak_multipliers(lam_g: np.ndarray, n_eq: int, n_samples: int,
                           before: dict[str, int], moved: dict[str, int]) -> np.ndarray:
    """IPOPT's constraint multipliers ``lam_g`` of a solve with the peak samples ``before``
    (mode -> k*), laid out for the re-solve in which the modes of ``moved`` have their peak
    at the sample it gives (mode -> new k*; the other modes keep theirs): the equalities' first
    ``n_eq`` as they are, then per mode (in ``before``'s order, the NLP's) the rows
    M_j^2 - M_k*^2 <= 0 of every sample j != k*. A row of both NLPs keeps its multiplier;
    the row new to the re-solve (j = the old k*) starts at 0: it is the old tie row turned
    round (M_k^2 <= M_k'^2 for M_k'^2 <= M_k^2), whose multiplier at the new optimum follows
    from the objective's slope there, not from the old one's."""
    out = [lam_g[:n_eq]]
    at = n_eq
    for mode, k in before.items():
        rows = dict(zip((j for j in range(n_samples) if j != k), lam_g[at:at + n_samples - 1]))
        at += n_samples - 1
        rows[k] = 0.0
        k_new = moved.get(mode, k)
        out.append(np.array([rows[j] for j in range(n_samples) if j != k_new]))
    return np.concatenate(out)


# --------------------------------------------------------------------------- one orbit
def orbit_motion(pmap: ParameterMap) -> ClosedFormCPG:
    """The CPG's closed-form limit cycle driven by the fitted values u (p = pmap(u))."""
    return ClosedFormCPG(pmap.model, pmap.symbolic, len(pmap.parameters),
                         initial_phase=pmap.initial_phase)


def estimate_orbit(pmap: ParameterMap, problem: Problem, K: int, cycles: int) -> np.ndarray:
    """Node states of one cycle at the estimates: the last cycle of a simulation from rest
    (CPG ODE, CVODES), level, X(0) = Z(0) = 0 (:func:`gaitopt.shooting.orbit_guess`).
    Shape (6, K + 1)."""
    model, p = pmap.model, pmap.p_estimate
    require_swimming(model, p, problem.path, "the gait", "there is no orbit to calibrate on")
    X = orbit_guess(model, p, initial_state(problem, model, p), K, cycles)
    return X[:orbit_motion(pmap).n_x]


# --------------------------------------------------------------------------- the NLP
@dataclass
class Fit:
    """The outcome of the NLP."""

    values: dict[str, float]               # fitted parameter values by path
    u: np.ndarray
    orbits: dict[str, np.ndarray]          # node states per mode, (6, K + 1)
    moments: dict[str, np.ndarray]         # M_Theta samples per mode, (K * substeps,)
    quantities: dict[str, float]           # every target quantity at the fit
    objective: float
    status: str
    success: bool
    iterations: int
    solves: int
    solve_time: float
    build_time: float
    peak_index: dict[str, int]
    active_bounds: list[str]
    sensitivities: dict[str, dict[str, float]]          # normalised, target -> parameter
    sensitivities_raw: dict[str, dict[str, float]]      # dy/dtheta in SI
    initial_quantities: dict[str, float]                # at the estimates (initial guess)


class CalibrationNLP:
    """The least-squares fit: parameters u in [0, 1]^n and one periodic orbit per mode."""

    def __init__(self, cal: Calibration):
        t0 = time.perf_counter()
        self.cal = cal
        tr = cal.spec.transcription
        self.K, self.S = K, S = tr.intervals, tr.substeps
        n = len(cal.parameters)
        motions = {m: orbit_motion(cal.maps[m]) for m in cal.modes}
        nx = N_BODY_STATES
        # w = (u, the node states of each mode's orbit); the M_Theta samples of each orbit
        self.wl = Layout((("u", n),) + tuple((m, nx * (K + 1)) for m in cal.modes))
        self.ml = Layout(tuple((m, K * S) for m in cal.modes))
        self.u = ca.MX.sym("u", n)
        self.X = {m: ca.MX.sym(f"X_{m}", nx, K + 1) for m in cal.modes}
        self.C = interval_grid(K, periodic=True)
        self.intervals = {}
        self.window, self.M, eq = {}, {}, []
        for m, motion in motions.items():
            X = self.X[m]
            shooting = build_interval(motion, S, periodic=True, path=("M_Theta",))
            self.intervals[m] = shooting
            Z = shooting.inputs.assemble(x=X[:, :K], theta=ca.repmat(self.u, 1, K))
            Y = shooting.outputs.split(shooting.node.map(K)(Z, self.C))
            self.M[m] = ca.vec(Y["path"])                 # sample s of interval k: k * S + s
            eq += [ca.vec(Y["x_next"] - X[:, 1:]),        # continuity
                   start_position(X), periodicity(X, level=True)]
            nu = self._frequency(motion)
            self.window[m] = NLPWindow(distance=X[BODY["X"], K] - X[BODY["X"], 0],
                                       duration=1 / nu, frequency=nu)
        self.g_eq = ca.vertcat(*eq)
        self.w_states = ca.vertcat(*[ca.vec(self.X[m]) for m in cal.modes])
        self.build_time = time.perf_counter() - t0

    def _frequency(self, motion: ClosedFormCPG) -> ca.MX:
        u = ca.SX.sym("u", motion.n_theta)
        return ca.Function("nu", [u], [motion.frequency(u)])(self.u)

    def quantities(self, peak_index: dict[str, int]) -> dict[str, ca.MX]:
        """The targets' quantities from their metrics' NLP terms per mode; the peak moment's
        stand-in is the pinned sample k* (the module docstring of :mod:`gaitopt.calibrate`)."""
        cal = self.cal
        per_mode: dict[str, dict[str, ca.MX]] = {m: {} for m in cal.modes}
        for name in cal.spec.targets:
            metric = QUANTITY_METRIC[name]
            for m in cal.target_modes(name):
                window = self.window[m]
                if m in peak_index:
                    window = replace(window, peak=ca.fabs(self.M[m][peak_index[m]]))
                per_mode[m][metric] = METRICS[metric].nlp_term(window)
        return {name: quantity_value(name, cal.problem.spec.mode, per_mode)
                for name in cal.spec.targets}

    def peak_modes(self) -> list[str]:
        """The modes whose peak moment a target names."""
        return sorted({m for name in self.cal.spec.targets
                       if QUANTITY_METRIC[name] == "peak_moment"
                       for m in self.cal.target_modes(name)})

    def theta(self, u: np.ndarray) -> np.ndarray:
        return np.array([p.min + ui * (p.max - p.min) for p, ui in zip(self.cal.parameters, u)])

    def solve(self, callback: Callable[[str], None] | None = None) -> Fit:
        cal, K = self.cal, self.K
        say = callback or (lambda text: None)
        pars = cal.parameters
        u0 = np.array([(p.estimate - p.min) / (p.max - p.min) for p in pars])
        say("simulating the estimates from rest (initial guess)")
        guess = {m: estimate_orbit(cal.maps[m], cal.variant({}, m), K,
                                   cal.spec.transcription.settle_cycles) for m in cal.modes}
        w0 = self.wl.pack({"u": u0, **{m: guess[m].ravel(order="F") for m in cal.modes}})
        w = ca.vertcat(self.u, self.w_states)
        M_fun = ca.Function("M", [w], [ca.vertcat(*[self.M[m] for m in cal.modes])])
        n_s = K * self.S

        def moments_at(wv) -> dict[str, np.ndarray]:
            return self.ml.unpack(M_fun(wv))

        def peaks_at(wv) -> dict[str, int]:
            Mv = moments_at(wv)
            return {m: int(np.argmax(np.abs(Mv[m]))) for m in cal.modes
                    if m in self.peak_modes()}

        peak_index = peaks_at(w0)
        initial = self._evaluate(w, w0, peak_index)
        theta_sym = ca.vertcat(*[p.min + self.u[j] * (p.max - p.min) for j, p in
                                 enumerate(pars)])
        reg = sum(((theta_sym[j] - p.estimate) / p.scale) ** 2 for j, p in enumerate(pars))
        sv = cal.spec.solver
        opts = {"ipopt.max_iter": sv.max_iter, "ipopt.tol": sv.tol,
                "ipopt.print_level": sv.print_level, "print_time": False, "ipopt.sb": "yes"}
        free = {m: np.full(self.X[m].numel(), np.inf) for m in cal.modes}
        lbx = self.wl.pack({"u": np.zeros(len(pars)), **{m: -v for m, v in free.items()}})
        ubx = self.wl.pack({"u": np.ones(len(pars)), **free})
        # a re-solve (the peak moved) starts from the last solution's multipliers too, the
        # barrier at 100 tol (the optimiser's warm start at its tol of 1e-8 starts at 1e-6):
        # the shipped fit's 4 re-solves took 10 + 10 + 8 + 4 iterations instead of 17 + 17 +
        # 18 + 15 (about 0.2 CPU s each: the Hessian in CasADi's virtual machine), to the
        # same fit to 1e-14; from the point alone if that fails
        warm = {**WARM_START_OPTIONS, "ipopt.mu_init": 100 * sv.tol}
        t_solve, iterations, solves = 0.0, 0, 0
        monitor = SolverMonitor()
        wk, f_prev, duals = w0, math.inf, {}
        while True:
            solves += 1
            qs = self.quantities(peak_index)
            f = sum(t.weight * ((qs[name] - t.value) / t.value) ** 2
                    for name, t in cal.spec.targets.items())
            f = f + cal.spec.regularization * reg
            g_in = []
            for m, k in peak_index.items():
                Mm = self.M[m]
                others = [j for j in range(n_s) if j != k]
                g_in.append((Mm[others] ** 2 - Mm[k] ** 2))
            g = ca.vertcat(self.g_eq, *g_in)
            n_in = g.numel() - self.g_eq.numel()
            lbg = np.concatenate([np.zeros(self.g_eq.numel()), np.full(n_in, -np.inf)])
            ubg = np.zeros(g.numel())
            problem = {"x": w, "f": f, "g": g}
            say(f"solving (solve {solves})")
            for start in ([duals, {}] if duals else [{}]):
                solver = ca.nlpsol("calibrate", "ipopt", problem,
                                   {**opts, **(warm if start else {}),
                                    "iteration_callback": monitor})
                t1 = time.perf_counter()
                with interrupt.deferred():       # the monitor stops IPOPT on a signal
                    sol = solver(x0=wk, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, **start)
                t_solve += time.perf_counter() - t1
                stats = solver.stats()
                iterations += int(stats.get("iter_count", 0))
                if stats.get("success"):
                    break
            wk = np.asarray(sol["x"]).ravel()
            moved = {m: k2 for m, k2 in peaks_at(wk).items() if k2 != peak_index[m]}
            Mv = moments_at(wk)
            tied = {}
            for m in cal.modes:
                if m in peak_index:
                    seg = np.abs(Mv[m])
                    top = seg[peak_index[m]]
                    near = [j for j in np.flatnonzero(seg >= top * (1 - 1e-7))
                            if j != peak_index[m]]
                    if near:
                        tied[m] = int(near[0])
            change = {**tied, **moved}
            f_now = float(sol["f"])
            stalled = f_prev - f_now <= 1e-9 * max(f_prev, 1e-12) if f_prev < math.inf else False
            if (not change or stalled or solves > sv.max_resolves
                    or not stats.get("success")):
                break
            f_prev = f_now
            duals = {"lam_g0": moved_peak_multipliers(np.asarray(sol["lam_g"]).ravel(),
                                                      self.g_eq.numel(), n_s, peak_index,
                                                      change),
                     "lam_x0": np.asarray(sol["lam_x"]).ravel()}
            peak_index.update(change)
        W = self.wl.unpack(wk)
        u = W["u"]
        theta = self.theta(u)
        values = {p.path: float(v) for p, v in zip(pars, theta)}
        orbits = {m: W[m].reshape((-1, K + 1), order="F") for m in cal.modes}
        moments = Mv
        quantities = self._evaluate(w, wk, peak_index)
        sens, sens_raw = self._sensitivities(w, wk, peak_index, quantities, theta)
        active = [p.path + (" at min" if ui < 1e-6 else " at max")
                  for p, ui in zip(pars, u) if ui < 1e-6 or ui > 1 - 1e-6]
        return Fit(values=values, u=u, orbits=orbits, moments=moments, quantities=quantities,
                   objective=float(sol["f"]), status=str(stats.get("return_status")),
                   success=bool(stats.get("success")), iterations=iterations, solves=solves,
                   solve_time=t_solve, build_time=self.build_time, peak_index=peak_index,
                   active_bounds=active, sensitivities=sens, sensitivities_raw=sens_raw,
                   initial_quantities=initial)

    def _evaluate(self, w: ca.MX, wv: np.ndarray, peak_index: dict[str, int]) -> dict:
        qs = self.quantities(peak_index)
        fun = ca.Function("q", [w], list(qs.values()))
        return {name: float(v) for name, v in zip(qs, fun(wv) if len(qs) > 1 else [fun(wv)])}

    def _sensitivities(self, w, wv, peak_index, quantities, theta):
        """dy/dtheta through the orbits: the orbit equations G(x, u) = 0 are square in the node
        states x, so dx/du = -G_x^-1 G_u (implicit-function theorem) and
        dy/du = y_u + y_x dx/du; normalised (dy/y) / (dtheta/theta)."""
        pars = self.cal.parameters
        qs = self.quantities(peak_index)
        y = ca.vertcat(*qs.values())
        xs = self.w_states
        G = self.g_eq
        fun = ca.Function("sens", [w], [ca.jacobian(G, xs), ca.jacobian(G, self.u),
                                        ca.jacobian(y, xs), ca.jacobian(y, self.u)])
        Gx, Gu, yx, yu = (np.asarray(a) for a in fun(wv))
        dx = -np.linalg.solve(Gx, Gu)
        dy_du = yu + yx @ dx
        span = np.array([p.max - p.min for p in pars])
        dy_dtheta = dy_du / span[None, :]
        raw, norm = {}, {}
        for i, name in enumerate(qs):
            raw[name] = {p.path: float(dy_dtheta[i, j]) for j, p in enumerate(pars)}
            norm[name] = {p.path: float(dy_dtheta[i, j] * theta[j] / quantities[name])
                          for j, p in enumerate(pars)}
        return norm, raw
