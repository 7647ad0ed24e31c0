"""Starts that swim tail first: found before the solve, their travelling wave mirrored.

A gait whose body wave travels towards the head (phase lags of the sign opposite to a
forward gait's) swims tail first. Its periodic guess (gaitopt.shooting.orbit_guess, level:
rotated to travel +X) is then an orbit turned by pi, which the NLP's heading row (mean pitch
within pi/2 of 0, or the pinned mean pitch) excludes. The only way from it to a feasible
orbit with the same wave passes through zero speed, and IPOPT stops there: at a periodic
orbit whose net displacement over the cycle D is zero, every level orbit is a stationary
point of the max-speed NLP. Why: near it D = U(theta) e(gamma) with U the speed and e a unit
vector fixed by the orbit's orientation gamma; the objective is -D_X / T and the level row
D_Z = 0. At U = 0 both change, to first order, only through U: dD = e(gamma) dU, so
d(D_X) = cos(gamma) dU and d(D_Z) = sin(gamma) dU, and unless gamma is a multiple of pi no
first-order step raises D_X while keeping D_Z = 0 (the KKT conditions hold with the level
row's multiplier cot(gamma)). Measured on problems/max_speed.yaml with the phase lags' bounds
widened to [-pi, pi] and the gait's lags -1.1 rad (tests/test_optimize.py): IPOPT returned
``Solve_Succeeded`` after 21 iterations at 1e-16 m/s, mean pitch -0.95 rad, amplitudes
0.06-0.19 rad, and the verification refused it (exit 1).

The remedy: a start whose guess swims tail first (:func:`tail_first`: its net displacement
over the cycle points against its mean heading e(Theta), MODEL.md section 1) is replaced by
its mirror, every phase of its wave negated (:func:`mirrored`: phi_j = 2 R_j cos(2 pi nu t +
psi_j) becomes 2 R_j cos(2 pi nu t - psi_j), the same joint motion run backwards in time, a
wave travelling the other way along the body), when that lies within the variables' bounds
(modulo 2 pi) and its own guess swims head first. Where it does not (the shipped lags'
bounds [0, pi] hold no negated lag; or the mirror swims tail first too), the wave is made
gentler instead: every phase lag halved, up to :data:`SHRINKS` times (:func:`shrunk`),
until the guess swims head first. A wave with large lags can swim tail first though each
lag has the forward sign (the shipped robot at lags 0.6, 1.7, 2.3 rad: -1.2 cm a cycle; at
half of them +35 cm): smaller lags make the body wave one long wave travelling towards the
tail. Halving stays within bounds that hold 0 and the lags. The solve and every check that
follows (the refinement, the start from rest, the verification) are those of any start.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..shooting import BODY
from .nlp import GaitNLP
from .transcription import model_parameters

# the wave's phases (theta entries) that a mirror negates
PHASES = ("phase_lags", "fin_phase")

# a guess swims tail first when its net forward distance over the cycle is below -this [m]:
# far above the orbit simulation's noise (CVODES at rtol 1e-8 on a cycle's distance of
# ~0.1-1 m, so ~1e-8 m), far below any swimming gait's distance per cycle (the slowest
# shipped guess: 0.16 m/s at 1.65 Hz, ~0.1 m)
STATIONARY = 1e-6

# how many times the lags of a start that cannot be mirrored are halved at most (1/8 of
# them: a nearly standing wave; smaller ones would start from a gait with hardly any wave)
SHRINKS = 3


def forward_distance(nlp: GaitNLP, w: np.ndarray) -> float:
    """The net displacement over the orbit's cycle along its mean heading e(mean Theta) [m]
    (e(Theta) = (cos Theta, sin Theta) points to the head, MODEL.md section 1): > 0 head
    first, < 0 tail first."""
    _, X = nlp.unpack(w)
    K = nlp.K
    heading = float(np.mean(X[BODY["Theta"], :K]))
    dx = X[BODY["X"], K] - X[BODY["X"], 0]
    dz = X[BODY["Z"], K] - X[BODY["Z"], 0]
    return float(dx * math.cos(heading) + dz * math.sin(heading))


def tail_first(nlp: GaitNLP, w: np.ndarray) -> bool:
    """Whether the periodic guess ``w`` swims tail first (:func:`forward_distance` below
    -:data:`STATIONARY`)."""
    return nlp.periodic and forward_distance(nlp, w) < -STATIONARY


def mirrored(nlp: GaitNLP, p: np.ndarray) -> np.ndarray | None:
    """The model parameters ``p`` with the travelling wave mirrored: the phase lags negated
    (and the fins' phase, if it can be), each shifted by a multiple of 2 pi into its
    bounds; None if a negated lag lies outside its bounds however shifted (a fixed lag
    other than 0 or pi, or bounds like [0, pi])."""
    lo, hi = (b[nlp.wl.slice("theta")] for b in nlp.bounds())
    theta = nlp.theta_from_p(p).copy()
    for name in PHASES:
        sl = nlp.tl.slice(name)
        flipped = [_into(-v, a, b) for v, a, b in zip(theta[sl], lo[sl], hi[sl])]
        if all(v is not None for v in flipped):
            theta[sl] = flipped
        elif name == "phase_lags":
            return None                       # (else the fins keep their phase)
    return np.asarray(model_parameters(nlp.model, theta, p)).ravel()


def _into(value: float, lo: float, hi: float) -> float | None:
    """``value`` + 2 pi k within [lo, hi] (the k nearest to 0), or None."""
    for k in sorted(range(-3, 4), key=abs):
        v = value + 2 * math.pi * k
        if lo - 1e-12 <= v <= hi + 1e-12:
            return v
    return None


def shrunk(nlp: GaitNLP, p: np.ndarray, factor: float) -> np.ndarray | None:
    """The model parameters ``p`` with every phase lag times ``factor`` (the fins' phase
    kept); None if a scaled lag lies outside its bounds."""
    lo, hi = (b[nlp.wl.slice("theta")] for b in nlp.bounds())
    theta = nlp.theta_from_p(p).copy()
    sl = nlp.tl.slice("phase_lags")
    theta[sl] *= factor
    if np.any(theta[sl] < lo[sl] - 1e-12) or np.any(theta[sl] > hi[sl] + 1e-12):
        return None
    return np.asarray(model_parameters(nlp.model, theta, p)).ravel()


def forward_start(nlp: GaitNLP, w: np.ndarray, p: np.ndarray,
                  guess: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, dict | None]:
    """The guess to solve from for a start of model parameters ``p`` whose guess is ``w``
    (``guess(p)`` builds one): ``w`` itself if it swims head first (note None); else the
    mirrored start's guess (:func:`mirrored`) if that swims head first, with a note saying
    so, or ``w`` with a note saying why not."""
    if not tail_first(nlp, w):
        return w, None
    theta = nlp.tl.unpack(nlp.theta_from_p(p))
    note = {"swims_tail_first": True, "forward_distance_m": forward_distance(nlp, w),
            "phase_lags": theta["phase_lags"].tolist(), "mirrored": False}
    p_m = mirrored(nlp, p)
    w_m = None if p_m is None else guess(p_m)
    if p_m is None or tail_first(nlp, w_m):
        note["why_not"] = ("its mirror's phase lags lie outside their bounds" if p_m is None
                           else "its mirror swims tail first too")
        for k in range(1, SHRINKS + 1):
            p_s = shrunk(nlp, p, 0.5 ** k)
            if p_s is None:
                break
            w_s = guess(p_s)
            if not tail_first(nlp, w_s):
                note.update(shrunk_by=0.5 ** k, shrunk_forward_distance_m=forward_distance(
                    nlp, w_s), shrunk_phase_lags=nlp.tl.unpack(nlp.theta_from_p(p_s))[
                        "phase_lags"].tolist())
                return w_s, note
        return w, note
    mirror = nlp.tl.unpack(nlp.theta_from_p(p_m))
    note.update(mirrored=True, mirrored_phase_lags=mirror["phase_lags"].tolist(),
                fin_phase_negated=bool(np.any(mirror["fin_phase"] != theta["fin_phase"])),
                mirrored_fin_phase=mirror["fin_phase"].tolist(),
                mirrored_forward_distance_m=forward_distance(nlp, w_m))
    return w_m, note


def notice(note: dict) -> str:
    """One line for a user: what was found and what was done."""
    lags = ", ".join(f"{v:.3g}" for v in note["phase_lags"])
    if note["mirrored"]:
        new = ", ".join(f"{v:.3g}" for v in note["mirrored_phase_lags"])
        return (f"the start swims tail first (phase lags [{lags}] rad): solved from its "
                f"mirrored travelling wave (phase lags [{new}] rad"
                + (", fin phase negated)" if note["fin_phase_negated"] else ")"))
    if "shrunk_by" in note:
        new = ", ".join(f"{v:.3g}" for v in note["shrunk_phase_lags"])
        return (f"the start swims tail first (phase lags [{lags}] rad; {note['why_not']}): "
                f"solved from its lags times {note['shrunk_by']:g} (phase lags [{new}] rad), "
                "which swim head first")
    return (f"the start swims tail first (phase lags [{lags}] rad) and is solved as given "
            f"({note['why_not']}, and its lags halved up to {SHRINKS} times swim tail first "
            "too); its solve may end at zero speed")
