"""The gait NLP: build once, solve with IPOPT, return a result with named parts."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from ..model.dynamics import SwimmerModel
from ..model.parameters import Layout
from .spec import OptimizeSpec, Weighted
from .transcription import (MOTIONS, PATH_QUANTITIES, build_interval, cpg_start,
                            model_parameters, theta_layout)


class OptimizationError(RuntimeError):
    """The NLP could not be built or solved."""


IterationCallback = Callable[[int, float, float], None]   # (iteration, objective, inf_pr)


@dataclass(frozen=True)
class Limits:
    torque: float
    joint_speed: float
    joint_angle: float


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


class GaitNLP:
    """Multiple-shooting NLP of a periodic or transient gait problem.

    Parameters
    ----------
    model : SwimmerModel
    spec : OptimizeSpec
    p_ref : ndarray
        Model parameter vector of the reference gait (the fixed entries are taken from it).
    limits : Limits
    """

    def __init__(self, model: SwimmerModel, spec: OptimizeSpec, p_ref: np.ndarray,
                 limits: Limits, x_start: np.ndarray | None = None, cpg: str | None = None):
        t0 = time.perf_counter()
        self.model, self.spec, self.p_ref, self.limits = model, spec, p_ref, limits
        self.K = K = spec.transcription.intervals
        self.periodic = spec.kind == "periodic"
        cpg = cpg or spec.transcription.cpg or ("closed_form" if self.periodic else "integrated")
        if cpg == "closed_form" and not self.periodic:
            raise ValueError("a transient problem starts from rest: the closed-form CPG "
                             "(limit cycle) does not apply; use cpg: integrated")
        self.motion = MOTIONS[cpg](model, p_ref)
        self.tl: Layout = theta_layout(model)
        nx = self.motion.n_x
        self.interval = build_interval(self.motion, spec.transcription.substeps,
                                       spec.power_smoothing)

        theta = ca.MX.sym("theta", self.tl.size)
        X = ca.MX.sym("X", nx, K + 1)
        peak = ca.MX.sym("peak") if self._needs_peak() else None
        T = self.tl.split(theta)
        nu = T["frequency"]
        horizon = 1 / nu if self.periodic else spec.horizon
        # Lifting: each interval gets its own copy of theta, tied by linear equalities, so
        # that the Lagrangian's Hessian is block-diagonal over the intervals (global
        # parameters otherwise couple every block; casiopeia issue 8, PERFORMANCE.md).
        lifted = ca.MX.sym("theta_k", self.tl.size, K)
        fraction = ca.DM(np.arange(K)[None, :] / K)
        if self.periodic:
            t_nodes = fraction / lifted[0, :]
            dts = 1 / (K * lifted[0, :])
        else:
            t_nodes = fraction * spec.horizon
            dts = ca.DM.ones(1, K) * spec.horizon / K

        step = self.interval.map(K, "serial")
        x_next, e_abs, m_sq, path = step(X[:, :K], lifted, t_nodes, dts)

        g, lbg, ubg, names = [], [], [], []

        def add(expr, lo, hi, name):
            expr = ca.vec(expr)
            g.append(expr)
            lbg.append(np.full(expr.numel(), lo))
            ubg.append(np.full(expr.numel(), hi))
            names.extend([name] * expr.numel())

        add(lifted - ca.repmat(theta, 1, K), 0, 0, "lifting")
        add(x_next - X[:, 1:], 0, 0, "continuity")
        nj = model.topology.n_joints
        scale = {"tau": limits.torque, "dphi": limits.joint_speed, "phi": limits.joint_angle}
        for i, qty in enumerate(PATH_QUANTITIES):
            add(path[i * nj: (i + 1) * nj, :] / scale[qty], -1, 1, f"{qty}_limit")
        moment = path[len(PATH_QUANTITIES) * nj, :]

        if self.periodic:
            # pin the translations (X, Z) and, with neutral buoyancy, the free mean pitch
            add(X[0:2, 0], 0, 0, "start_position")
            if nx > 6:
                add(X[6:, 0] - cpg_start(model, theta, on_limit_cycle=True), 0, 0,
                    "cpg_on_limit_cycle")
            # Velocities repeat in the world frame, which also forbids a net turn per cycle;
            # Theta(T) = Theta(0) is not imposed on top: for mirror-symmetric gaits it holds
            # identically and the duplicate would break the constraint qualification.
            repeat = [3, 4, 5] + ([1] if spec.level else [])
            add(X[repeat, K] - X[repeat, 0], 0, 0, "periodicity")
            if spec.mean_pitch is not None:
                add(ca.sum2(X[2, :K]) / K, spec.mean_pitch, spec.mean_pitch, "mean_pitch")
            first, window = 0, horizon
        else:
            if x_start is None:
                raise ValueError("a transient problem needs its start state")
            add(X[:6, 0] - x_start[:6], 0, 0, "start_body")
            add(X[6:, 0] - cpg_start(model, theta, on_limit_cycle=False), 0, 0,
                "cpg_from_rest")
            window = spec.final_window or spec.horizon
            first = K - int(round(window / spec.horizon * K))
        self.window_first = first
        distance = X[0, K] - X[0, first]
        speed = distance / window
        window_energy = ca.sum2(e_abs[first:])
        window_msq = ca.sum2(m_sq[first:]) / window
        if spec.min_speed is not None:
            add(speed, spec.min_speed, math.inf, "min_speed")
        if peak is not None:
            add(moment[first:] - peak, -math.inf, 0, "peak_moment_epigraph")
            add(moment[first:] + peak, 0, math.inf, "peak_moment_epigraph")

        metrics = {"speed": speed, "rms_moment": ca.sqrt(window_msq),
                   "energy_per_distance": window_energy / distance,
                   "energy_per_cycle": window_energy / window / nu,
                   "peak_moment": ca.mmax(ca.fabs(moment[first:]))}
        w = ca.vertcat(theta, ca.vec(X), *([peak] if peak is not None else []),
                       ca.vec(lifted))
        self.metrics_fun = ca.Function("metrics", [w], [ca.vertcat(*metrics.values())])
        self.metric_names = list(metrics)
        self.objective_terms = {"max_speed": -speed,
                                "min_peak_moment": peak if peak is not None else None,
                                "min_rms_moment": ca.sqrt(window_msq),
                                "min_energy_per_distance": metrics["energy_per_distance"]}
        self.w, self.g = w, ca.vertcat(*g)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.g_names = names
        self.has_peak = peak is not None
        self.n_x = nx
        self.build_time = time.perf_counter() - t0

    def _needs_peak(self) -> bool:
        obj = self.spec.objective
        if isinstance(obj, Weighted):
            return "min_peak_moment" in obj.terms
        return obj == "min_peak_moment"

    # ------------------------------------------------------------------ bounds and guess
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        V = self.spec.variables
        lo = np.full(self.w.numel(), -np.inf)
        hi = np.full(self.w.numel(), np.inf)
        ref = self.theta_from_p(self.p_ref)
        for name, _ in self.tl.entries:
            b = getattr(V, name)
            sl = self.tl.slice(name)
            if b.fixed:
                lo[sl] = hi[sl] = ref[sl]
                continue
            if b.min is not None:
                lo[sl] = b.min
            if b.max is not None:
                hi[sl] = b.max
        if self.has_peak:   # the lifted copies follow: free, tied to theta by equalities
            lo[self.w.numel() - self.tl.size * self.K - 1] = 0.0
        return lo, hi

    def theta_from_p(self, p: np.ndarray) -> np.ndarray:
        G = self.model.layout.unpack(p)
        return self.tl.pack({"frequency": G["frequency"], "amplitudes": G["R_left"],
                             "phase_lags": G["phase_lags"], "fin_phase": G["fin_phase"],
                             "angle_of_attack": G["angle_of_attack"]})

    def pack(self, theta: np.ndarray, states: np.ndarray, peak: float | None = None) -> np.ndarray:
        parts = [theta, states.ravel(order="F")]
        if self.has_peak:
            parts.append([peak if peak is not None else 1.0])
        parts.append(np.tile(theta, self.K))
        return np.concatenate(parts)

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.tl.size
        nx, K = self.n_x, self.K
        states = w[n: n + nx * (K + 1)].reshape((nx, K + 1), order="F")
        return w[:n], states

    def metrics(self, w: np.ndarray) -> dict[str, float]:
        values = np.asarray(self.metrics_fun(w)).ravel()
        return dict(zip(self.metric_names, map(float, values)))

    # ------------------------------------------------------------------ solve
    def objective(self, w0: np.ndarray) -> ca.MX:
        obj = self.spec.objective
        if isinstance(obj, Weighted):
            ref = self.metrics(w0)
            norm = {"max_speed": abs(ref["speed"]), "min_peak_moment": ref["peak_moment"],
                    "min_rms_moment": ref["rms_moment"],
                    "min_energy_per_distance": abs(ref["energy_per_distance"])}
            return sum(weight * self.objective_terms[name] / max(norm[name], 1e-9)
                       for name, weight in obj.terms.items())
        return self.objective_terms[obj]

    def solve(self, w0: np.ndarray, callback: IterationCallback | None = None) -> NLPSolution:
        t0 = time.perf_counter()
        sv = self.spec.solver
        opts = {"ipopt.max_iter": sv.max_iter, "ipopt.tol": sv.tol,
                "ipopt.print_level": sv.print_level, "print_time": False,
                "ipopt.hessian_approximation": sv.hessian,
                "ipopt.sb": "yes"}
        if callback is not None:
            cb = _Progress(self.w.numel(), self.g.numel(), self.lbg, self.ubg, callback)
            opts["iteration_callback"] = cb
        nlp = {"x": self.w, "f": self.objective(w0), "g": self.g}
        solver = ca.nlpsol("gait", "ipopt", nlp, opts)
        build = self.build_time + time.perf_counter() - t0
        lo, hi = self.bounds()
        w0 = np.clip(w0, lo, hi)
        t1 = time.perf_counter()
        sol = solver(x0=w0, lbx=lo, ubx=hi, lbg=self.lbg, ubg=self.ubg)
        solve_time = time.perf_counter() - t1
        stats = solver.stats()
        self.last_stats = stats
        w = np.asarray(sol["x"]).ravel()
        theta, states = self.unpack(w)
        p = np.asarray(model_parameters(self.model, theta, self.p_ref)).ravel()
        g = np.asarray(sol["g"]).ravel()
        horizon = 1 / theta[0] if self.periodic else self.spec.horizon
        return NLPSolution(
            theta=self.tl.unpack(theta), theta_vector=theta, p=p, states=states,
            time=np.linspace(0, horizon, self.K + 1), objective=float(sol["f"]),
            metrics=self.metrics(w), status=str(stats.get("return_status")),
            success=bool(stats.get("success")), iterations=int(stats.get("iter_count", -1)),
            solve_time=solve_time, build_time=build,
            active=self._active(w, g, lo, hi))

    def _active(self, w, g, lo, hi, tol: float = 1e-6) -> list[str]:
        found = set()
        for name, value, a, b in zip(self.g_names, g, self.lbg, self.ubg):
            if a != b and (abs(value - a) < tol * max(1, abs(a)) or
                           abs(value - b) < tol * max(1, abs(b))):
                found.add(name)
        for name, _ in self.tl.entries:
            sl = self.tl.slice(name)
            for k, (v, a, b) in enumerate(zip(w[sl], lo[sl], hi[sl])):
                if a != b and (abs(v - a) < 1e-5 * max(1, abs(a)) or
                               abs(v - b) < 1e-5 * max(1, abs(b))):
                    found.add(f"{name}[{k}] bound")
        return sorted(found)


class _Progress(ca.Callback):
    """IPOPT iteration callback: reports (iteration, objective, primal infeasibility)."""

    def __init__(self, nx: int, ng: int, lbg, ubg, report: IterationCallback):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.report = nx, ng, report
        self.lbg, self.ubg = np.asarray(lbg), np.asarray(ubg)
        self.it = 0
        self.construct("progress", {})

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
        if name in ("f",):
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        g = np.asarray(arg[ca.nlpsol_out().index("g")]).ravel()
        f = float(arg[ca.nlpsol_out().index("f")])
        inf = float(np.max(np.concatenate([[0], self.lbg - g, g - self.ubg])))
        self.report(self.it, f, inf)
        self.it += 1
        return [0]
