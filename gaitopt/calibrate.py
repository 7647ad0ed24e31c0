"""Calibration: fit uncertain parameters to target figures, through the simulated dynamics.

A calibration problem is a problem file with a ``calibrate:`` section::

    calibrate:
      parameters:                                   # dotted paths into the problem, bounded
        robot_overrides.head.cross_section: {min: 0.005, max: 0.03}
        robot_overrides.body.3.normal_area: {min: 0.009, max: 0.054}
        cpg.amplitude_gain: {min: 0.03, max: 0.1}
      targets:                                      # computed quantities (QUANTITIES)
        speed: {value: 0.347, weight: 1, tolerance: 0.02}
        peak_moment: {value: 1.0}
        speed_ratio_dolphin_fish: {value: 1.06}

The estimate of each parameter (its value in the problem, the robot file or the defaults) is
the initial value of the fit; the bounds must bracket it. The rest of the file is the problem
whose gait the targets refer to (the paper's Fig. 5 gait for the shipped fit).

The fit is one NLP solved by IPOPT (:class:`CalibrationNLP`): for every swimming mode a target
needs, a periodic orbit of the body by direct multiple shooting (K nodes, RK4), driven by the
CPG's exact closed-form limit cycle phi_j(t) = (R_L - R_R) + (R_L + R_R) cos(2 pi nu t + psi_j)
(MODEL.md section 4); velocities repeat in the world frame and the orbit swims level (no net Z
per cycle), exactly as the periodic gait NLP (gaitopt/optimize/nlp.py) pins it; X(0) = Z(0) = 0.
The fitted parameters enter the model's parameter vector p symbolically, so the orbits move
with them and the objective

    sum_i  w_i ((y_i - y_i*) / y_i*)^2  +  lambda sum_j ((theta_j - theta_j^est) / s_j)^2

(relative residuals of the targets, plus a small pull towards the estimates that makes an
under-determined fit unique; s_j = |theta_j^est|) is minimised over the parameters and the
orbits' node states together.

Parameters to p: any number of paths, through the library's own validation. The map from the
fitted values to p is multi-affine for every parameter gaitopt has (p copies robot values;
R_j = scale_j (c_R1 d + c_R0); nu = c_nu1 d + c_nu0), so it is interpolated *exactly* from
the 2^n corners of the bounds' box (each corner validated as a problem: non-physical bounds
are input errors), and the interpolation is checked at interior points; a parameter that
enters non-multi-affinely (e.g. a drive across its saturation) is refused.

Peak moment: the largest |M_Theta| over the orbit's RK4 sample points (K x substeps per
cycle) is written exactly, not smoothed: peak = |M_k*| at the sample k* that is largest at the
initial guess, with M_j^2 <= M_k*^2 at every other sample. A smooth max (p-norm, log-sum-exp)
would be biased by several per cent at any sharpness that keeps the NLP well conditioned, and a
plain epigraph (peak >= |M_j|) lets the fit inflate the peak above the true maximum whenever
the target lies above it (the shipped case). If one of those inequalities is active at the
solution the maximum has moved to that sample: the NLP is solved again from there with k*
moved (at most ``solver.max_resolves`` times).

The fitted values are then checked by forward simulation from rest (:func:`gaitopt.simulate`,
CVODES, the CPG's ODE, the problem's own simulation settings), and the normalised
sensitivities (dy/y)/(dtheta/theta) of every target to every parameter are computed at the fit
by the implicit-function theorem on the orbit equations (CasADi Jacobians).

Errors in the file are :class:`~gaitopt.problem.ProblemError` with one line naming the field.
"""

from __future__ import annotations

import copy
import itertools
import math
import time
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import casadi as ca
import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from . import __version__
from .model import cpg as cpg_mod
from .model.dynamics import SwimmerModel, build_model
from .model.parameters import Topology
from .problem import Problem, ProblemError, _format, _read_yaml, load_robot, problem_from_dict

CALIBRATE_KEY = "calibrate"
MAX_PARAMETERS = 8


# --------------------------------------------------------------------------- quantities
@dataclass(frozen=True)
class Quantity:
    """A computed quantity a target may name."""

    name: str
    unit: str
    modes: tuple[str, ...]      # () = the problem's own mode
    description: str


QUANTITIES: dict[str, Quantity] = {q.name: q for q in (
    Quantity("speed", "m/s", (), "average forward speed of the problem's gait (its mode), "
             "periodic level orbit"),
    Quantity("peak_moment", "N*m", (), "peak |M_Theta| over that orbit"),
    Quantity("dolphin_speed", "m/s", ("dolphin",), "average forward speed, dolphin mode"),
    Quantity("fish_speed", "m/s", ("fish",), "average forward speed, fish mode"),
    Quantity("dolphin_peak_moment", "N*m", ("dolphin",), "peak |M_Theta|, dolphin mode"),
    Quantity("fish_peak_moment", "N*m", ("fish",), "peak |M_Theta|, fish mode"),
    Quantity("speed_ratio_dolphin_fish", "1", ("dolphin", "fish"),
             "dolphin speed / fish speed at the problem's gait"),
)}

# paths that cannot be fitted on a periodic orbit, with the reason
_NOT_FITTABLE = {
    "cpg.drive_low": "a saturation threshold (the drive's range), not a smooth parameter",
    "cpg.drive_high": "a saturation threshold (the drive's range), not a smooth parameter",
    "cpg.convergence_rate": "it does not change the CPG's limit cycle, which the fit swims",
    "cpg.coupling_weight": "it does not change the CPG's limit cycle, which the fit swims",
    "gait.initial_phase": "it only shifts the start: the periodic orbit does not change",
}


# --------------------------------------------------------------------------- the section
class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ParameterBounds(_Frozen):
    min: float = Field(description="lower bound, in the parameter's SI unit")
    max: float = Field(description="upper bound")

    @model_validator(mode="after")
    def _ordered(self) -> "ParameterBounds":
        if not (math.isfinite(self.min) and math.isfinite(self.max)):
            raise ValueError("bounds must be finite")
        if self.min >= self.max:
            raise ValueError(f"min {self.min} must be below max {self.max}")
        return self


class TargetSpec(_Frozen):
    value: float = Field(description="the target value, in the quantity's unit")
    weight: float = Field(1.0, gt=0, description="weight of its squared relative residual")
    tolerance: float = Field(0.01, gt=0, description="met if |relative residual| <= this")

    @model_validator(mode="after")
    def _nonzero(self) -> "TargetSpec":
        if self.value == 0 or not math.isfinite(self.value):
            raise ValueError("the target value must be finite and non-zero (residuals are "
                             "relative)")
        return self


class CalTranscription(_Frozen):
    intervals: int = Field(40, ge=8, le=400, description="shooting intervals K per cycle")
    substeps: int = Field(2, ge=1, le=20, description="RK4 steps per interval; M_Theta is "
                          "sampled at every substep start")
    settle_cycles: int = Field(30, ge=3, le=1000, description="cycles simulated from rest "
                               "for the initial guess of the orbits")


class CalSolver(_Frozen):
    max_iter: int = Field(300, ge=1)
    tol: float = Field(1e-10, gt=0)
    print_level: int = Field(0, ge=0, le=12)
    max_resolves: int = Field(4, ge=0, le=20, description="re-solves when the peak moves")


class CalVerification(_Frozen):
    agreement: float = Field(0.01, gt=0, description="relative difference allowed between "
                             "the NLP's orbit and the simulation from rest")


class CalibrateSpec(_Frozen):
    parameters: dict[str, ParameterBounds] = Field(min_length=1)
    targets: dict[str, TargetSpec] = Field(min_length=1)
    regularization: float = Field(1e-4, ge=0, description="lambda: weight of the squared "
                                  "relative deviations from the estimates")
    transcription: CalTranscription = CalTranscription()
    solver: CalSolver = CalSolver()
    verification: CalVerification = CalVerification()


# --------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class Parameter:
    """One fitted parameter: its path, estimate (the initial value), bounds and unit."""

    path: str
    estimate: float
    min: float
    max: float
    unit: str

    @property
    def robot_path(self) -> str | None:
        """The path inside the robot file, for a robot parameter."""
        head, _, rest = self.path.partition(".")
        return rest if head == "robot_overrides" else None

    @property
    def scale(self) -> float:
        return abs(self.estimate) if self.estimate != 0 else self.max - self.min


@dataclass(frozen=True)
class Calibration:
    """A validated calibration problem."""

    name: str
    path: str
    base_dir: Path
    raw: dict[str, Any] = field(repr=False)        # the problem without its calibrate section
    robot_raw: dict[str, Any] = field(repr=False)  # the robot file merged with the overrides
    problem: Problem = field(repr=False)           # the problem at the estimates
    spec: CalibrateSpec = field(repr=False)
    parameters: tuple[Parameter, ...]
    modes: tuple[str, ...]                         # the orbits the targets need
    maps: dict[str, "ParameterMap"] = field(repr=False)

    def target_modes(self, name: str) -> tuple[str, ...]:
        q = QUANTITIES[name]
        return q.modes or (self.problem.spec.mode,)

    def variant_raw(self, values: dict[str, float], mode: str | None = None) -> dict[str, Any]:
        """The problem mapping with parameter values set (and the mode, if given)."""
        raw = copy.deepcopy(self.raw)
        for par in self.parameters:
            if par.path in values:
                _set_value(raw, self.robot_raw, par, float(values[par.path]))
        if mode is not None:
            raw["mode"] = mode
        return raw

    def variant(self, values: dict[str, float], mode: str | None = None,
                where: str | None = None) -> Problem:
        """The problem with parameter values set, validated."""
        raw = self.variant_raw(values, mode)
        return problem_from_dict(raw, where or self.path, self.base_dir)

    @property
    def estimates(self) -> dict[str, float]:
        return {p.path: p.estimate for p in self.parameters}


def _set_value(raw: dict, robot_raw: dict, par: Parameter, value: float) -> None:
    """Set a parameter in a problem mapping. A robot value goes into ``robot_overrides``,
    carrying its whole top-level entry from the merged robot (lists replace, not merge)."""
    from .sweep import set_path

    if par.robot_path is None:
        set_path(raw, par.path, value, "calibrate")
        return
    parts = par.robot_path.split(".")
    overrides = raw.setdefault("robot_overrides", {})
    top = parts[0]
    if top not in overrides or not isinstance(overrides[top], type(robot_raw.get(top))):
        overrides[top] = copy.deepcopy(robot_raw.get(top, {}))
    node: Any = overrides
    for i, part in enumerate(parts):
        key: Any = int(part) if isinstance(node, list) else part
        last = i == len(parts) - 1
        if last:
            if isinstance(node[key] if _has(node, key) else None, dict) and "value" in node[key]:
                node[key]["value"] = value
            else:
                node[key] = value
        else:
            if not _has(node, key) or node[key] is None:
                node[key] = {}
            node = node[key]


def _has(node: Any, key: Any) -> bool:
    if isinstance(node, list):
        return isinstance(key, int) and 0 <= key < len(node)
    return key in node


def _field_unit(model: type[BaseModel], name: str) -> str:
    info = model.model_fields[name]
    extra = info.json_schema_extra
    if isinstance(extra, dict) and "unit" in extra:
        return str(extra["unit"])
    stack = [info.annotation]
    while stack:                      # list[Annotated[float, ..., FieldInfo(unit)]] | None
        tp = stack.pop()
        for meta in getattr(tp, "__metadata__", ()):
            found = getattr(meta, "json_schema_extra", None)
            if isinstance(found, dict) and "unit" in found:
                return str(found["unit"])
        stack.extend(typing.get_args(tp))
    return ""


def _resolve(problem: Problem, path: str, where: str) -> tuple[float, str]:
    """The current value and unit of a parameter path; ProblemError if it is no parameter."""
    entry = f"{where}: {CALIBRATE_KEY}.parameters.{path}"
    parts = path.split(".")
    if any(not part for part in parts):
        raise ProblemError(f"{entry}: expected a dotted path (e.g. cpg.amplitude_gain)")
    if path in _NOT_FITTABLE:
        raise ProblemError(f"{entry}: cannot be fitted: {_NOT_FITTABLE[path]}")
    roots = {"robot_overrides": problem.robot, "cpg": problem.spec.cpg,
             "gait": problem.spec.gait}
    if parts[0] not in roots or len(parts) < 2:
        raise ProblemError(f"{entry}: not a model parameter (a path starts with "
                           "robot_overrides., cpg. or gait.)")
    node: Any = roots[parts[0]]
    unit, owner, name = "", None, ""
    for depth, part in enumerate(parts[1:], start=1):
        here = ".".join(parts[: depth + 1])
        if isinstance(node, BaseModel):
            if part not in type(node).model_fields:
                known = ", ".join(type(node).model_fields)
                raise ProblemError(f"{entry}: no parameter '{part}' at {here} (known: {known})")
            owner, name = type(node), part
            node = getattr(node, part)
        elif isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ProblemError(f"{entry}: no item {part} at {here} (a list of "
                                   f"{len(node)} values)")
            node = node[int(part)]
        elif node is None:
            raise ProblemError(f"{entry}: {'.'.join(parts[:depth])} is not set")
        else:
            raise ProblemError(f"{entry}: {'.'.join(parts[:depth])} is a number, not a "
                               "mapping or list")
    if node is None:
        raise ProblemError(f"{entry}: not set in the problem (it takes its value from "
                           "elsewhere, e.g. the drive): set it to fit it")
    if isinstance(node, bool) or not isinstance(node, float):
        kind = type(node).__name__ if not isinstance(node, BaseModel) else "a mapping"
        raise ProblemError(f"{entry}: not a real-valued parameter ({kind})")
    if owner is not None:
        unit = _field_unit(owner, name)
    return float(node), unit


def calibration_from_dict(raw: dict[str, Any], where: str, base_dir: Path) -> Calibration:
    """Validate a calibration problem mapping: the problem, the section, every parameter and
    target, and the parameters' map to the model at the corners of their bounds.

    Raises
    ------
    ProblemError
        One line naming the field.
    """
    if CALIBRATE_KEY not in raw:
        raise ProblemError(f"{where}: {CALIBRATE_KEY}: missing: a calibration problem needs a "
                           "calibrate section (parameters and targets)")
    section = raw[CALIBRATE_KEY]
    if not isinstance(section, dict):
        raise ProblemError(f"{where}: {CALIBRATE_KEY}: expected a mapping with parameters "
                           f"and targets, got {section!r}")
    for key in ("sweep", "optimize"):
        if key in raw:
            raise ProblemError(f"{where}: {key}: a calibration problem cannot also be a "
                               f"{'sweep' if key == 'sweep' else 'gait optimisation'}")
    try:
        spec = CalibrateSpec.model_validate(section)
    except ValidationError as err:
        raise ProblemError(_format(err, where, prefix=f"{CALIBRATE_KEY}.")) from None
    base = {k: copy.deepcopy(v) for k, v in raw.items() if k != CALIBRATE_KEY}
    problem = problem_from_dict(base, where, base_dir)
    for name in spec.targets:
        if name not in QUANTITIES:
            raise ProblemError(f"{where}: {CALIBRATE_KEY}.targets.{name}: not a computed "
                               f"quantity (computed: {', '.join(QUANTITIES)})")
    if len(spec.parameters) > MAX_PARAMETERS:
        raise ProblemError(f"{where}: {CALIBRATE_KEY}.parameters: {len(spec.parameters)} "
                           f"parameters, at most {MAX_PARAMETERS}")
    params = []
    for path, bounds in spec.parameters.items():
        estimate, unit = _resolve(problem, path, where)
        if not bounds.min <= estimate <= bounds.max:
            raise ProblemError(f"{where}: {CALIBRATE_KEY}.parameters.{path}: the estimate "
                               f"{estimate:g} lies outside the bounds [{bounds.min:g}, "
                               f"{bounds.max:g}] (it is the fit's initial value)")
        params.append(Parameter(path, estimate, bounds.min, bounds.max, unit))
    modes = []
    for name in spec.targets:
        q = QUANTITIES[name]
        for m in q.modes or (problem.spec.mode,):
            if m not in modes:
                modes.append(m)
    robot_path = (base_dir / problem.spec.robot).resolve()
    _, robot_raw = load_robot(robot_path, problem.spec.robot_overrides, where)
    name = raw.get("name") if isinstance(raw.get("name"), str) else Path(where).stem
    cal = Calibration(name=name, path=where, base_dir=base_dir, raw=base, robot_raw=robot_raw,
                      problem=problem, spec=spec, parameters=tuple(params),
                      modes=tuple(modes), maps={})
    for mode in modes:
        cal.maps[mode] = ParameterMap.build(cal, mode)
    for par in cal.parameters:
        if all(not cal.maps[m].moves(par.path) for m in modes):
            raise ProblemError(f"{where}: {CALIBRATE_KEY}.parameters.{par.path}: changes "
                               f"none of the model's parameters in the mode(s) the targets "
                               f"need ({', '.join(modes)}): it cannot be fitted")
    return cal


def load_calibration(path: str | Path) -> Calibration:
    """Read and validate a calibration problem file (:func:`calibration_from_dict`)."""
    path = Path(path)
    return calibration_from_dict(_read_yaml(path), str(path), path.parent)


# --------------------------------------------------------------------------- the map to p
@dataclass
class ParameterMap:
    """The model's parameter vector p as an exact multi-affine function of the fitted values.

    With u_j = (theta_j - min_j) / (max_j - min_j) in [0, 1],
    p(u) = sum_S a_S prod_{j in S} u_j over subsets S of the parameters; the coefficients a_S
    come from p at the 2^n corners of the bounds (Moebius transform), each corner validated
    as a problem. Exact for every multi-affine dependence; checked at interior points.
    """

    mode: str
    model: SwimmerModel
    parameters: tuple[Parameter, ...]
    terms: list[tuple[tuple[int, ...], np.ndarray]]      # (subset S, a_S)
    p_estimate: np.ndarray
    initial_phase: float

    CHECK_POINTS = 3
    TOL = 1e-9

    @classmethod
    def build(cls, cal: Calibration, mode: str) -> "ParameterMap":
        from .simulate import parameter_vector

        params = cal.parameters
        n = len(params)
        model = build_model(Topology.of(cal.problem.robot))

        def p_at(u: np.ndarray, label: str) -> np.ndarray:
            values = {par.path: par.min + ui * (par.max - par.min) for par, ui in zip(params, u)}
            where = f"{cal.path}: {CALIBRATE_KEY}.parameters ({label}, {mode} mode)"
            return parameter_vector(cal.variant(values, mode, where), model)

        corners = {}
        for bits in itertools.product((0, 1), repeat=n):
            label = ", ".join(f"{par.path}={'max' if b else 'min'}" for par, b in
                              zip(params, bits))
            corners[bits] = p_at(np.array(bits, dtype=float), f"at the bounds {label}")
        terms = []
        scale = max(1.0, max(float(np.max(np.abs(v))) for v in corners.values()))
        for subset_bits in itertools.product((0, 1), repeat=n):   # Moebius transform
            coef = np.zeros_like(next(iter(corners.values())))
            for bits in itertools.product((0, 1), repeat=n):
                if any(b > s for b, s in zip(bits, subset_bits)):
                    continue
                sign = (-1) ** (sum(subset_bits) - sum(bits))
                coef = coef + sign * corners[bits]
            if np.max(np.abs(coef)) > 1e-14 * scale or not any(subset_bits):
                terms.append((tuple(j for j, s in enumerate(subset_bits) if s), coef))
        est_u = np.array([(par.estimate - par.min) / (par.max - par.min) for par in params])
        out = cls(mode, model, params, terms, p_at(est_u, "at the estimates"),
                  float(cal.problem.gait.initial_phase))
        rng = np.random.default_rng(12345)
        checks = [est_u] + [rng.uniform(0.1, 0.9, n) for _ in range(cls.CHECK_POINTS)]
        inert = out._inert()
        for u in checks:
            want = p_at(u, "inside the bounds")
            got = out.numeric(u)
            err = np.abs(got - want)[~inert]
            if np.max(err) > cls.TOL * (1 + np.max(np.abs(want))):
                names = model.layout.names
                bad = [nm for nm in names
                       if np.max(np.abs((got - want)[model.layout.slice(nm)])) > cls.TOL]
                raise ProblemError(f"{cal.path}: {CALIBRATE_KEY}.parameters: the model's "
                                   f"{', '.join(bad)} do not depend multi-affinely on the "
                                   f"fitted parameters in {mode} mode (e.g. a drive across "
                                   "its saturation): fit other parameters")
        return out

    def _inert(self) -> np.ndarray:
        """Entries of p without effect: strip-theory spans when added mass is off."""
        lay = self.model.layout
        mask = np.zeros(lay.size, dtype=bool)
        if self.p_estimate[lay.slice("added_mass")][0] == 0:
            for name in ("head_span", "body_span", "fin_span"):
                if name in lay.names:
                    mask[lay.slice(name)] = True
        return mask

    def numeric(self, u: np.ndarray) -> np.ndarray:
        out = np.zeros(self.model.layout.size)
        for subset, coef in self.terms:
            out = out + coef * float(np.prod([u[j] for j in subset]))
        return out

    def symbolic(self, u: ca.SX) -> ca.SX:
        out = ca.SX.zeros(self.model.layout.size)
        for subset, coef in self.terms:
            w = ca.SX(1)
            for j in subset:
                w = w * u[j]
            out = out + ca.DM(coef) * w
        return out

    def moves(self, path: str) -> bool:
        """Whether the parameter changes p (outside the inert entries)."""
        j = [par.path for par in self.parameters].index(path)
        inert = self._inert()
        return any(j in subset and np.max(np.abs(coef[~inert])) > 0
                   for subset, coef in self.terms)


# --------------------------------------------------------------------------- one orbit
def joint_motion(model: SwimmerModel, p: ca.SX, t: ca.SX, initial_phase: float):
    """The CPG's closed-form limit cycle (MODEL.md section 4) from the model's p:
    phi_j = (R_L - R_R) + (R_L + R_R) cos(2 pi nu t + psi_j), and its two derivatives."""
    top = model.topology
    P = model.layout.split(p)
    psi = cpg_mod.joint_phases(P["phase_lags"], P["fin_phase"], top.n_body, top.has_fins)
    w = 2 * math.pi * P["frequency"]
    arg = w * t + ca.vertcat(*psi) + initial_phase
    offset = P["R_left"] - P["R_right"]
    amp = P["R_left"] + P["R_right"]
    return (offset + amp * ca.cos(arg), -amp * w * ca.sin(arg), -amp * w * w * ca.cos(arg))


def orbit_interval(pmap: ParameterMap, substeps: int) -> ca.Function:
    """``(x, u, c) -> (x_next, M)``: one shooting interval of the orbit, t0 = c0 / nu,
    dt = c1 / nu; M = M_Theta at the start of every RK4 substep, shape (substeps, 1)."""
    model = pmap.model
    x = ca.SX.sym("x", 6)
    u = ca.SX.sym("u", len(pmap.parameters))
    c = ca.SX.sym("c", 2)
    t = ca.SX.sym("t")
    p = pmap.symbolic(u)
    nu = model.layout.split(p)["frequency"]
    phi, dphi, ddphi = joint_motion(model, p, t, pmap.initial_phase)
    args = (x[:3], x[3:], phi, dphi, ddphi, p)
    sl = model.output_slices()["M_Theta"]
    f = ca.Function("f", [x, u, t], [model.driven_rhs(*args), model.driven_outputs(*args)[sl]],
                    {"cse": True})
    t0, dt = c[0] / nu, c[1] / nu
    h = dt / substeps
    z, moments = x, []
    for i in range(substeps):
        ti = t0 + i * h
        k1, m = f(z, u, ti)
        moments.append(m)
        k2 = f(z + h / 2 * k1, u, ti + h / 2)[0]
        k3 = f(z + h / 2 * k2, u, ti + h / 2)[0]
        k4 = f(z + h * k3, u, ti + h)[0]
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("orbit_interval", [x, u, c], [z, ca.vertcat(*moments)],
                       ["x", "u", "c"], ["x_next", "M"], {"cse": True})


def orbit_guess(pmap: ParameterMap, problem: Problem, K: int, cycles: int) -> np.ndarray:
    """Node states of one cycle: the last cycle of a simulation from rest (CPG ODE, CVODES),
    on the CPG's clock, rotated to level and shifted to X(0) = Z(0) = 0. Shape (6, K + 1)."""
    from .simulate import initial_state, rotate_states, simulate_parameters

    model, p = pmap.model, pmap.p_estimate
    nu = float(model.layout.unpack(p)["frequency"][0])
    if nu <= 0:
        raise ProblemError(f"{problem.path}: gait.drive: the gait rests (drive below "
                           "cpg.drive_low): there is no orbit to calibrate on")
    res = simulate_parameters(model, p, initial_state(problem, model, p), cycles / nu,
                              samples_per_cycle=K)
    X = res.states[:6, -(K + 1):].copy()
    X[0] -= X[0, 0]
    X[1] -= X[1, 0]
    X = rotate_states(X, -math.atan2(X[1, -1] - X[1, 0], X[0, -1] - X[0, 0]))
    X[0] -= X[0, 0]
    X[1] -= X[1, 0]
    return X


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
        self.u = ca.MX.sym("u", n)
        self.X = {m: ca.MX.sym(f"X_{m}", 6, K + 1) for m in cal.modes}
        self.C = ca.DM(np.vstack([np.arange(K) / K, np.full(K, 1 / K)]))
        self.intervals = {m: orbit_interval(cal.maps[m], S) for m in cal.modes}
        self.speed, self.M, eq = {}, {}, []
        for m in cal.modes:
            X = self.X[m]
            x_next, Ms = self.intervals[m].map(K)(X[:, :K], ca.repmat(self.u, 1, K), self.C)
            self.M[m] = ca.vec(Ms)                        # sample s of interval k: k * S + s
            eq += [ca.vec(x_next - X[:, 1:]),             # continuity
                   X[0:2, 0],                             # X(0) = Z(0) = 0
                   X[[1, 3, 4, 5], K] - X[[1, 3, 4, 5], 0]]   # level; velocities repeat
            self.speed[m] = (X[0, K] - X[0, 0]) * self._frequency(m)
        self.g_eq = ca.vertcat(*eq)
        self.w_states = ca.vertcat(*[ca.vec(self.X[m]) for m in cal.modes])
        self.build_time = time.perf_counter() - t0

    def _frequency(self, mode: str) -> ca.MX:
        pmap = self.cal.maps[mode]
        u = ca.SX.sym("u", len(pmap.parameters))
        nu = pmap.model.layout.split(pmap.symbolic(u))["frequency"]
        return ca.Function("nu", [u], [nu])(self.u)

    def _peak(self, mode: str, k: int) -> ca.MX:
        return ca.fabs(self.M[mode][k])

    def quantities(self, peak_index: dict[str, int]) -> dict[str, ca.MX]:
        own = self.cal.problem.spec.mode
        out = {}
        for name in self.cal.spec.targets:
            if name == "speed":
                out[name] = self.speed[own]
            elif name == "peak_moment":
                out[name] = self._peak(own, peak_index[own])
            elif name == "dolphin_speed":
                out[name] = self.speed["dolphin"]
            elif name == "fish_speed":
                out[name] = self.speed["fish"]
            elif name == "dolphin_peak_moment":
                out[name] = self._peak("dolphin", peak_index["dolphin"])
            elif name == "fish_peak_moment":
                out[name] = self._peak("fish", peak_index["fish"])
            elif name == "speed_ratio_dolphin_fish":
                out[name] = self.speed["dolphin"] / self.speed["fish"]
        return out

    def peak_modes(self) -> list[str]:
        own = self.cal.problem.spec.mode
        modes = []
        for name in self.cal.spec.targets:
            if name == "peak_moment":
                modes.append(own)
            elif name.endswith("_peak_moment"):
                modes.append(name.split("_")[0])
        return sorted(set(modes))

    def theta(self, u: np.ndarray) -> np.ndarray:
        return np.array([p.min + ui * (p.max - p.min) for p, ui in zip(self.cal.parameters, u)])

    def solve(self, callback: Callable[[str], None] | None = None) -> Fit:
        cal, K = self.cal, self.K
        say = callback or (lambda text: None)
        pars = cal.parameters
        u0 = np.array([(p.estimate - p.min) / (p.max - p.min) for p in pars])
        say("simulating the estimates from rest (initial guess)")
        guess = {m: orbit_guess(cal.maps[m], cal.variant({}, m), K,
                                cal.spec.transcription.settle_cycles) for m in cal.modes}
        w0 = np.concatenate([u0] + [guess[m].ravel(order="F") for m in cal.modes])
        w = ca.vertcat(self.u, self.w_states)
        M_fun = ca.Function("M", [w], [ca.vertcat(*[self.M[m] for m in cal.modes])])
        n_s = K * self.S

        def peaks_at(wv) -> dict[str, int]:
            Mv = np.asarray(M_fun(wv)).ravel()
            return {m: int(np.argmax(np.abs(Mv[i * n_s:(i + 1) * n_s])))
                    for i, m in enumerate(cal.modes) if m in self.peak_modes()}

        peak_index = peaks_at(w0)
        initial = self._evaluate(w, w0, peak_index)
        theta_sym = ca.vertcat(*[p.min + self.u[j] * (p.max - p.min) for j, p in
                                 enumerate(pars)])
        reg = sum(((theta_sym[j] - p.estimate) / p.scale) ** 2 for j, p in enumerate(pars))
        sv = cal.spec.solver
        opts = {"ipopt.max_iter": sv.max_iter, "ipopt.tol": sv.tol,
                "ipopt.print_level": sv.print_level, "print_time": False, "ipopt.sb": "yes"}
        lbx = np.concatenate([np.zeros(len(pars)), np.full(self.w_states.numel(), -np.inf)])
        ubx = np.concatenate([np.ones(len(pars)), np.full(self.w_states.numel(), np.inf)])
        t_solve, iterations, solves = 0.0, 0, 0
        wk, f_prev = w0, math.inf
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
            solver = ca.nlpsol("calibrate", "ipopt", {"x": w, "f": f, "g": g}, opts)
            say(f"solving (solve {solves})")
            t1 = time.perf_counter()
            sol = solver(x0=wk, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            t_solve += time.perf_counter() - t1
            stats = solver.stats()
            iterations += int(stats.get("iter_count", 0))
            wk = np.asarray(sol["x"]).ravel()
            moved = {m: k2 for m, k2 in peaks_at(wk).items() if k2 != peak_index[m]}
            Mv = np.asarray(M_fun(wk)).ravel()
            tied = {}
            for i, m in enumerate(cal.modes):
                if m in peak_index:
                    seg = np.abs(Mv[i * n_s:(i + 1) * n_s])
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
            peak_index.update(change)
        u = wk[: len(pars)]
        theta = self.theta(u)
        values = {p.path: float(v) for p, v in zip(pars, theta)}
        orbits, moments, offset = {}, {}, len(pars)
        for i, m in enumerate(cal.modes):
            orbits[m] = wk[offset: offset + 6 * (K + 1)].reshape((6, K + 1), order="F")
            offset += 6 * (K + 1)
            moments[m] = Mv[i * n_s:(i + 1) * n_s]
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
    def verified(self) -> bool:
        tol = self.calibration.spec.verification.agreement
        return all(abs(d) <= tol for d in self.agreement.values())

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
                "method": "forward simulation from rest (CVODES, CPG ODE), the problem's "
                          "simulation settings; forward speed and peak |M_Theta| over the "
                          f"last {cal.problem.simulation.average_cycles} cycles",
                "agreement_tolerance": cal.spec.verification.agreement,
                "verified": self.verified,
                "fitted": self.simulated, "estimates": self.simulated_estimate},
        }


def _sim_figures(problem: Problem) -> dict[str, float]:
    from .simulate import simulate

    res = simulate(problem)
    cycles = problem.simulation.average_cycles
    s = res.summary(cycles)
    w = res.window(cycles)
    return {"forward_speed": s["average_speed"]["forward"],
            "resultant_speed": s["average_speed"]["resultant"],
            "vertical_speed": s["average_speed"]["vertical"],
            "peak_abs_moment_steady": s["peak_abs_moment_steady"],
            "peak_abs_moment_all": s["peak_abs_moment"],
            "mean_pitch": s["mean_pitch"],
            "window_start_s": float(res.time[w][0]), "duration_s": float(res.time[-1])}


def simulated_quantity(name: str, own: str, sims: dict[str, dict[str, float]]) -> float:
    """A target quantity from simulations from rest (forward speed, steady peak |M|)."""
    q = QUANTITIES[name]
    mode = q.modes[0] if q.modes else own
    if name == "speed_ratio_dolphin_fish":
        return sims["dolphin"]["forward_speed"] / sims["fish"]["forward_speed"]
    if name.endswith("speed"):
        return sims[mode]["forward_speed"]
    return sims[mode]["peak_abs_moment_steady"]


def run_calibration(cal: Calibration,
                    stage: Callable[[str], None] | None = None) -> CalibrationResult:
    """Fit, then verify by simulation from rest (fitted values and estimates)."""
    start = time.perf_counter()
    say = stage or (lambda text: None)
    say("building the NLP")
    nlp = CalibrationNLP(cal)
    fit = nlp.solve(say)
    say("verifying by simulation from rest")
    sims = {m: _sim_figures(cal.variant(fit.values, m)) for m in cal.modes}
    est = {m: _sim_figures(cal.variant({}, m)) for m in cal.modes}
    own = cal.problem.spec.mode
    simq = {name: simulated_quantity(name, own, sims) for name in cal.spec.targets}
    return CalibrationResult(cal, fit, sims, est, simq, time.perf_counter() - start)


# --------------------------------------------------------------------------- outputs
def _g(value: float) -> str:
    return f"{value:.4g}"


def report_markdown(result: CalibrationResult) -> str:
    """``calibration.md``: parameters, targets with residuals, sensitivities, verification."""
    data = result.to_json()
    cal = result.calibration
    lines = [f"# Calibration: {cal.name}", "",
             f"Problem: `{cal.path}`. Status: **{data['status']}**.", "",
             "Fit: least squares on the targets' relative residuals, through periodic orbits "
             f"of the body (multiple shooting, K = {cal.spec.transcription.intervals}, "
             f"{cal.spec.transcription.substeps} RK4 substeps, the CPG's closed-form limit "
             f"cycle; modes: {', '.join(cal.modes)}), solved by IPOPT "
             f"({data['solver']['return_status']}, {data['solver']['iterations']} iterations, "
             f"{data['solver']['solves']} solve(s), {data['solver']['solve_time_s']:.1f} s). "
             "Verified by simulating the fitted values from rest.", "",
             "## Parameters", "",
             "| parameter | unit | estimate | fitted | fitted / estimate | bounds | at bound |",
             "|---|---|---|---|---|---|---|"]
    for p in data["parameters"]:
        ratio = "—" if p["fitted_over_estimate"] is None else f"{p['fitted_over_estimate']:.3f}"
        lines.append(f"| `{p['path']}` | {p['unit']} | {_g(p['estimate'])} | {_g(p['fitted'])} "
                     f"| {ratio} | [{_g(p['min'])}, {_g(p['max'])}] | {p['at_bound'] or 'no'} |")
    lines += ["", "## Targets", "",
              "| quantity | target | at estimates (NLP) | fitted (NLP) | fitted (simulation) "
              "| residual NLP | residual simulation | tolerance | met |",
              "|---|---|---|---|---|---|---|---|---|"]
    for t in data["targets"]:
        lines.append(f"| {t['name']} [{t['unit']}] | {_g(t['target'])} | "
                     f"{_g(t['at_estimates_nlp'])} | {_g(t['achieved_nlp'])} | "
                     f"{_g(t['achieved_simulation'])} | {t['residual_nlp']:+.2%} | "
                     f"{t['residual_simulation']:+.2%} | ±{t['tolerance']:.0%} | "
                     f"{'yes' if t['met'] else '**NO**'} |")
    names = [p.path for p in cal.parameters]
    lines += ["", "## Sensitivities at the fit", "",
              "Normalised, (dy/y) / (dθ/θ), through the orbits:", "",
              "| quantity | " + " | ".join(f"`{n}`" for n in names) + " |",
              "|---|" + "---|" * len(names)]
    for q, row in data["sensitivities"]["normalised"].items():
        lines.append(f"| {q} | " + " | ".join(f"{row[n]:+.3f}" for n in names) + " |")
    v = data["verification"]
    lines += ["", "## Verification by simulation from rest", "",
              f"{v['method']}. Agreement tolerance ±{v['agreement_tolerance']:.1%}: "
              f"{'verified' if v['verified'] else '**not verified**'}.", "",
              "| mode | values | forward speed [m/s] | peak \\|M_Θ\\| steady [N·m] | "
              "peak \\|M_Θ\\| whole run [N·m] | mean pitch [rad] |", "|---|---|---|---|---|---|"]
    for label, block in (("fitted", v["fitted"]), ("estimates", v["estimates"])):
        for m, s in block.items():
            lines.append(f"| {m} | {label} | {s['forward_speed']:.4f} | "
                         f"{s['peak_abs_moment_steady']:.4f} | {s['peak_abs_moment_all']:.4f} | "
                         f"{s['mean_pitch']:+.4f} |")
    unmet = [t for t in data["targets"] if not t["met"]]
    if unmet:
        lines += ["", "The fit does **not** meet every target: "
                  + "; ".join(f"{t['name']} reaches {_g(t['achieved_simulation'])} against "
                              f"{_g(t['target'])} ({t['residual_simulation']:+.1%})"
                              for t in unmet) + ". It is reported as it is, not forced."]
    at_bound = [p for p in data["parameters"] if p["at_bound"]]
    if at_bound:
        lines += ["", "At a bound: " + ", ".join(f"`{p['path']}` ({p['at_bound']})"
                                                  for p in at_bound)
                  + ": the fit would move it further if allowed."]
    return "\n".join(lines) + "\n"


def robot_file_text(result: CalibrationResult, command: str) -> str:
    """The robot file with the fitted values, each marked as fitted (for ``--write-robot``).

    The robot file's own leading comment is kept, after a header saying how it was made."""
    cal, fit = result.calibration, result.fit
    robot_path = (cal.base_dir / cal.problem.spec.robot).resolve()
    raw = copy.deepcopy(cal.robot_raw)
    for par in cal.parameters:
        parts = par.robot_path.split(".")
        node: Any = raw
        for part in parts[:-1]:
            node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
        key: Any = int(parts[-1]) if isinstance(node, list) else parts[-1]
        old = node[key] if _has(node, key) else None
        entry = dict(old) if isinstance(old, dict) else {}
        unit = entry.get("unit", par.unit or None)
        source = entry.get("source")
        new = {"value": float(f"{fit.values[par.path]:.6g}")}
        if unit:
            new["unit"] = unit
        est = f"{par.estimate:g}" + (f" {unit}" if unit else "")
        bound = next((b.rsplit(" ", 1)[-1] for b in fit.active_bounds
                      if b.startswith(par.path + " ")), None)
        at = f"; at the fit's {'lower' if bound == 'min' else 'upper'} bound" if bound else ""
        new["source"] = f"fitted by {command} (estimate was {est}{at})"
        if source:
            new["note"] = f"the estimate's source: {source}"
        node[key] = new
    raw["name"] = f"{raw.get('name', 'robot')}_calibrated".replace("_estimated_calibrated",
                                                                   "_calibrated")
    raw["description"] = (f"{str(raw.get('description', '')).strip()} Calibrated: "
                          + ", ".join(p.robot_path for p in cal.parameters)
                          + f" fitted by {command}.").strip()
    header = [f"# GENERATED by `{command}` (gaitopt {__version__}):",
              f"# {robot_path.name} with the fitted values marked 'fitted' in their source.",
              "# Do not edit by hand: re-run the calibration.",
              f"# Fit status: {result.status}."]
    if fit.active_bounds:
        header.append("# At a bound of the fit (not determined by the targets): "
                      + ", ".join(b.removeprefix("robot_overrides.") for b in fit.active_bounds)
                      + ".")
    header.append("#")
    original = []
    for line in robot_path.read_text().splitlines():
        if line.startswith("#"):
            original.append(line)
        elif line.strip():
            break
    return "\n".join(header + original) + "\n" + _dump_robot(raw)


class _Flow(dict):
    """A quantity ``{value, unit, source}``: written on one line, as in the robot files."""


class _RobotDumper(yaml.SafeDumper):
    pass


_RobotDumper.add_representer(
    _Flow, lambda dumper, data: dumper.represent_mapping("tag:yaml.org,2002:map", data,
                                                         flow_style=True))


def _dump_robot(raw: Any) -> str:
    def mark(node: Any) -> Any:
        if isinstance(node, dict):
            if "value" in node:
                return _Flow(node)
            return {k: mark(v) for k, v in node.items()}
        if isinstance(node, list):
            return [mark(v) for v in node]
        return node

    return yaml.dump(mark(raw), Dumper=_RobotDumper, sort_keys=False, width=1000,
                     allow_unicode=True, default_flow_style=False)


def check_robot_output(cal: Calibration) -> None:
    """``--write-robot`` needs every fitted parameter to be a robot parameter."""
    others = [p.path for p in cal.parameters if p.robot_path is None]
    if others:
        raise ProblemError(f"{cal.path}: {CALIBRATE_KEY}.parameters: --write-robot writes "
                           f"robot values only, and {', '.join(others)} "
                           f"{'is' if len(others) == 1 else 'are'} not one")
