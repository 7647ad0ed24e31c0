"""The figures of merit, each defined once: its unit, its value on a simulated run over a
window, its term in an NLP where it has one; and the gait optimisation's objectives.

A run's window is a :class:`Samples` (the time, the model's named outputs and the joint work
over it); an NLP's window is an :class:`NLPWindow` (its symbolic distance, duration, energy,
moment integrals and moment samples). Over a window of duration D (sums over the joints j):

=====================  ======  ==================================================  ============
metric                 unit    on a run                                            in an NLP
=====================  ======  ==================================================  ============
speed                  m/s     (X_end - X_start) / D, forward                      distance / D
vertical_speed         m/s     (Z_end - Z_start) / D
resultant_speed        m/s     the norm of both
pitch_rate             rad/s   (Theta_end - Theta_start) / D
mean_pitch             rad     mean of Theta over the samples
peak_moment            N*m     max |M_Theta| over the samples                      max over the
                                                                                   samples (*)
rms_moment             N*m     sqrt(int M_Theta^2 dt / D)                          sqrt(S / D)
peak_servo_torque      N*m     max |tau_j|, every servo
peak_joint_speed       rad/s   max |dphi_j|, every joint
peak_joint_angle       rad     max |phi_j|, every joint
energy_per_distance    J/m     E / distance                                        E / distance
energy_per_cycle       J       E / (D nu)                                          E / (D nu)
cost_of_transport      1       E / (m g distance)
mean_joint_power       W       W / D
net_work_per_cycle     J       W / (D nu)
net_work_per_distance  J/m     W / distance
frequency              Hz      nu
=====================  ======  ==================================================  ============

E = int sum_j sqrt((tau_j dphi_j)^2 + eps^2) dt is the servos' energy (|joint power|,
smoothed by the NLP's ``power_smoothing`` eps; eps = 0 on a run unless a comparison with an
NLP asks for it), by the trapezoidal rule on a run's samples and by RK4 along an NLP's
intervals. W = int sum_j tau_j dphi_j dt is the net (signed) joint work, the simulator's own
quadrature. S = int M_Theta^2 dt. (*) A maximum is not smooth: an NLP optimises a stand-in
that it keeps equal to the maximum (``NLPWindow.peak``: an epigraph variable bounded by
every sample, or the largest sample pinned).

Output files keep their own keys (e.g. a sweep's ``forward_speed``, the simulation summary's
``energy_per_cycle``, which is the net work); each output names the metric behind each key
in one table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Protocol

import casadi as ca
import numpy as np


class Run(Protocol):
    """What a simulated run offers (:class:`gaitopt.simulate.SimulationResult`)."""

    time: np.ndarray
    outputs: Mapping[str, np.ndarray]
    work: np.ndarray
    frequency: float


@dataclass(frozen=True)
class Samples:
    """A run's samples over a window.

    Attributes
    ----------
    time : ndarray, shape (n,)
    outputs : dict of ndarray, each shape (rows, n)
        The model's named outputs over the window.
    work : ndarray, shape (n,)
        Cumulative net joint work [J].
    frequency : float
        The gait's frequency nu [Hz] (0 at rest).
    power_smoothing : float
        eps [W] of the servos' energy E (0: plain |tau dphi|).
    total_mass, gravity : float
        m [kg] and g [m/s^2] of the cost of transport (NaN: not asked for).
    """

    time: np.ndarray
    outputs: Mapping[str, np.ndarray]
    work: np.ndarray
    frequency: float
    power_smoothing: float = 0.0
    total_mass: float = math.nan
    gravity: float = math.nan

    @staticmethod
    def of(run: Run, window: slice = slice(None), *, power_smoothing: float = 0.0,
           total_mass: float = math.nan, gravity: float = math.nan) -> "Samples":
        """The samples of ``run`` in ``window`` (a slice of its samples; default: all)."""
        return Samples(time=run.time[window],
                       outputs={k: v[:, window] for k, v in run.outputs.items()},
                       work=run.work[window], frequency=run.frequency,
                       power_smoothing=power_smoothing, total_mass=total_mass,
                       gravity=gravity)

    def __getitem__(self, name: str) -> np.ndarray:
        """An output over the window; a single-row output as a 1-D array."""
        value = self.outputs[name]
        return value[0] if value.shape[0] == 1 else value

    @property
    def duration(self) -> float:
        return self.time[-1] - self.time[0]

    def change(self, name: str) -> float:
        """End minus start of a single-row output (e.g. the distance swum in X)."""
        value = self[name]
        return value[-1] - value[0]


def peak_abs(samples: Samples, name: str) -> np.ndarray:
    """max |y| over the window, per row of the output ``name`` (e.g. per servo)."""
    return np.max(np.abs(samples.outputs[name]), axis=1)


def servo_usage(tau: np.ndarray, dphi: np.ndarray, torque: float, joint_speed: float,
                model: str = "envelope") -> float:
    """The largest use of the servo limits over the samples (1: on a limit).

    With u = tau / tau_s and v = dphi / omega_0 per joint and sample, the ``box`` model is
    |u| <= 1 and |v| <= 1; the ``envelope`` (MODEL.md section 6: the linear torque-speed
    line of a DC servo when driving, the stall torque when braking) adds |u + v| <= 1,
    which is |tau| <= tau_s (1 - |dphi| / omega_0) when tau dphi > 0 and implied otherwise.

    Parameters
    ----------
    tau, dphi : ndarray, same shape
        Servo torques [N*m] and joint speeds [rad/s].
    torque, joint_speed : float
        tau_s [N*m] and omega_0 [rad/s].
    model : {'envelope', 'box'}
    """
    u, v = np.abs(np.asarray(tau) / torque), np.asarray(dphi) / joint_speed
    usage = np.maximum(u, np.abs(v))
    if model == "envelope":
        usage = np.maximum(usage, np.abs(np.asarray(tau) / torque + v))
    elif model != "box":
        raise ValueError(f"unknown limit model {model!r} (envelope or box)")
    return float(np.max(usage))


def peak_servo_usage(samples: Samples, torque: float, joint_speed: float,
                     model: str = "envelope") -> float:
    """:func:`servo_usage` over a window's samples."""
    return servo_usage(samples.outputs["tau"], samples.outputs["dphi"], torque, joint_speed,
                       model)


# Ranges real swimmers reach: outside them a result is flagged (a warning, not a failure:
# resistive-only drag lets an optimiser exceed them, MODEL.md section 7).
PLAUSIBLE = {
    "body_lengths_per_cycle": (0.26, 0.5, "stride length of undulatory swimmers in "
                               "Navier-Stokes studies (MODEL.md section 7)"),
    "strouhal": (0.2, 0.4, "cruising swimmers and flyers, Triantafyllou et al. 1993 (J. Fluids "
                 "Struct. 7:205) and Taylor, Nudds & Thomas 2003 (Nature 425:707)"),
}


def stride_figures(points: np.ndarray, time: np.ndarray, frequency: float,
                   n_body: int) -> dict[str, float]:
    """Plausibility figures of a run's window: body length L [m] (head tip to tail tip along
    the chain), average resultant speed U [m/s], body lengths per cycle U / (L nu), the tail
    tip's peak-to-peak excursion A [m] normal to the direction of travel, and the Strouhal
    number nu A / U.

    Parameters
    ----------
    points : ndarray, shape (2, n_points, n)
        The model's drawing points over the window (head tip, joints, tail tip, ...).
    time : ndarray, shape (n,)
    frequency : float
        nu [Hz].
    n_body : int
        Body links (the tail tip is point n_body + 1).
    """
    tail = n_body + 1
    chain = points[:, : tail + 1, 0]
    length = float(np.sum(np.linalg.norm(np.diff(chain, axis=1), axis=0)))
    head = points[:, 1, :]                       # the head's joint: the body's reference
    travel = head[:, -1] - head[:, 0]
    distance = float(np.linalg.norm(travel))
    U = distance / (time[-1] - time[0])
    if distance <= 0 or frequency <= 0:
        return {"body_length": length, "resultant_speed": U, "body_lengths_per_cycle": 0.0,
                "tail_excursion": math.nan, "strouhal": math.nan}
    normal = np.array([-travel[1], travel[0]]) / distance
    A = float(np.ptp(normal @ points[:, tail, :]))
    return {"body_length": length, "resultant_speed": U,
            "body_lengths_per_cycle": U / (length * frequency), "tail_excursion": A,
            "strouhal": frequency * A / U}


def plausibility_warnings(figures: Mapping[str, float]) -> list[str]:
    """A warning for each figure of :data:`PLAUSIBLE` outside its range (or undefined)."""
    out = []
    for name, (lo, hi, source) in PLAUSIBLE.items():
        value = figures.get(name, math.nan)
        if not lo <= value <= hi:
            out.append(f"{name} = {value:.3g} outside {lo:g}-{hi:g} ({source})")
    return out


def servo_energy(samples: Samples) -> float:
    """E = int sum_j sqrt((tau_j dphi_j)^2 + eps^2) dt, trapezoidal on the samples [J]."""
    P = samples.outputs["joint_power"]
    return np.trapezoid(np.sum(np.sqrt(P * P + samples.power_smoothing ** 2), axis=0),
                        samples.time)


def _net_work(samples: Samples) -> float:
    return samples.work[-1] - samples.work[0]


def _speed(s: Samples) -> float:
    return s.change("X") / s.duration


def _vertical_speed(s: Samples) -> float:
    return s.change("Z") / s.duration


def _energy_per_distance(s: Samples) -> float:
    distance = s.change("X")
    return servo_energy(s) / distance if distance != 0 else math.inf


def _energy_per_cycle(s: Samples) -> float:
    return servo_energy(s) / s.duration / s.frequency if s.frequency > 0 else math.nan


def _cost_of_transport(s: Samples) -> float:
    """E / (m g d); undefined (NaN) without distance or without weight (a robot file may
    set gravity 0: a division by it warned on the command line's stderr)."""
    weight_distance = s.total_mass * s.gravity * s.change("X")
    return servo_energy(s) / weight_distance if weight_distance > 0 else math.nan


def _net_work_per_cycle(s: Samples) -> float:
    # a resting gait does no work: 0 rather than undefined
    return _net_work(s) / s.duration / s.frequency if s.frequency > 0 else 0.0


def _net_work_per_distance(s: Samples) -> float:
    distance = s.change("X")
    return _net_work(s) / distance if distance > 0 else math.nan


@dataclass(frozen=True)
class NLPWindow:
    """An NLP's quantities over the window of its objective (symbolic; MX).

    Attributes
    ----------
    distance : MX
        X(end) - X(start) [m].
    duration : MX or float
        D [s] (1 / nu for a periodic orbit of one cycle).
    frequency : MX
        nu [Hz].
    energy, moment_sq : MX or None
        E [J] and S = int M_Theta^2 dt [N^2 m^2 s] over the window, if the NLP integrates them.
    moment : MX or None
        M_Theta at the NLP's sample points in the window [N*m].
    peak : MX or None
        The NLP's smooth stand-in for max |M_Theta| (see the module docstring).
    """

    distance: Any
    duration: Any
    frequency: Any
    energy: Any = None
    moment_sq: Any = None
    moment: Any = None
    peak: Any = None


@dataclass(frozen=True)
class Metric:
    """A figure of merit (module docstring).

    Attributes
    ----------
    name, unit, description : str
    of_run : callable
        Its value on a run's :class:`Samples`.
    nlp : callable or None
        Its value in an NLP from the NLP's :class:`NLPWindow` (None: no NLP term).
    needs_peak : bool
        Not smooth: an NLP optimises ``NLPWindow.peak`` in its place.
    """

    name: str
    unit: str
    description: str
    of_run: Callable[[Samples], float]
    nlp: Callable[[NLPWindow], Any] | None = None
    needs_peak: bool = False

    def value(self, samples: Samples) -> float:
        return float(self.of_run(samples))

    def nlp_term(self, window: NLPWindow) -> Any:
        """The term an NLP optimises or targets: its value, or the peak's stand-in."""
        if self.needs_peak:
            if window.peak is None:
                raise ValueError(f"the NLP offers no smooth stand-in for {self.name}")
            return window.peak
        if self.nlp is None:
            raise ValueError(f"{self.name} has no NLP term")
        return self.nlp(window)


METRICS: dict[str, Metric] = {m.name: m for m in (
    Metric("speed", "m/s", "average forward speed", _speed,
           lambda w: w.distance / w.duration),
    Metric("vertical_speed", "m/s", "average vertical speed", _vertical_speed),
    Metric("resultant_speed", "m/s", "average resultant speed",
           lambda s: math.hypot(_speed(s), _vertical_speed(s))),
    Metric("pitch_rate", "rad/s", "average pitch rate dTheta/dt",
           lambda s: s.change("Theta") / s.duration),
    Metric("mean_pitch", "rad", "mean pitch Theta", lambda s: np.mean(s["Theta"])),
    Metric("peak_moment", "N*m", "peak |M_Theta| about (X, Z)",
           lambda s: np.max(np.abs(s["M_Theta"])),
           lambda w: ca.mmax(ca.fabs(w.moment)), needs_peak=True),
    Metric("rms_moment", "N*m", "root mean square of M_Theta",
           lambda s: math.sqrt(np.trapezoid(s["M_Theta"] ** 2, s.time) / s.duration),
           lambda w: ca.sqrt(w.moment_sq / w.duration)),
    Metric("peak_servo_torque", "N*m", "peak |tau| of any servo",
           lambda s: np.max(peak_abs(s, "tau"))),
    Metric("peak_joint_speed", "rad/s", "peak |dphi| of any joint",
           lambda s: np.max(peak_abs(s, "dphi"))),
    Metric("peak_joint_angle", "rad", "peak |phi| of any joint",
           lambda s: np.max(peak_abs(s, "phi"))),
    Metric("energy_per_distance", "J/m", "servo energy per distance swum",
           _energy_per_distance, lambda w: w.energy / w.distance),
    Metric("energy_per_cycle", "J", "servo energy per cycle", _energy_per_cycle,
           lambda w: w.energy / w.duration / w.frequency),
    Metric("cost_of_transport", "1", "servo energy / (m g distance)", _cost_of_transport),
    Metric("mean_joint_power", "W", "mean net joint power", lambda s: _net_work(s) / s.duration),
    Metric("net_work_per_cycle", "J", "net joint work per cycle", _net_work_per_cycle),
    Metric("net_work_per_distance", "J/m", "net joint work per distance swum",
           _net_work_per_distance),
    Metric("frequency", "Hz", "gait frequency", lambda s: s.frequency),
)}


def evaluate(names: Mapping[str, str], samples: Samples) -> dict[str, float]:
    """Values by output key of the metrics a table names (key -> metric name)."""
    return {key: METRICS[name].value(samples) for key, name in names.items()}


@dataclass(frozen=True)
class Objective:
    """A gait optimisation's objective: a metric to maximise or minimise.

    In a weighted sum each objective is divided by its normaliser: the magnitude of its
    metric at a reference point (the problem's gait), floored at 1e-9.
    """

    name: str
    metric: str
    maximise: bool

    def term(self, window: NLPWindow) -> Any:
        """The NLP's objective: minus the metric's term when maximising."""
        value = METRICS[self.metric].nlp_term(window)
        return -value if self.maximise else value

    def normaliser(self, reference: Mapping[str, float]) -> float:
        return max(abs(reference[self.metric]), 1e-9)


OBJECTIVES: dict[str, Objective] = {o.name: o for o in (
    Objective("max_speed", "speed", maximise=True),
    Objective("min_peak_moment", "peak_moment", maximise=False),
    Objective("min_rms_moment", "rms_moment", maximise=False),
    Objective("min_energy_per_distance", "energy_per_distance", maximise=False),
)}
