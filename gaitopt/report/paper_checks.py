"""The reproduction report's criteria: the paper's statements and PASS/FAIL checks.

Pure functions of computed numbers (no simulation, no files), so that their logic can be
tested on synthetic numbers; :mod:`gaitopt.report.paper` runs the problems and calls them.
The only numbers here are the paper's (quoted from MODEL.md section 5) and the acceptance
criteria of the reproduction issue.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

# --------------------------------------------------------------------------- the paper
# MODEL.md section 5, "What the paper reports (the targets to reproduce)", quoted.
PAPER: dict[str, tuple[str, str]] = {
    "fig5": ("dolphin mode, 1.65 Hz, α = 0, from rest",
             "steady oscillation reached quickly; average forward speed **34.7 cm/s**; peak "
             "moment about (X, Z) **≈ 1 N·m**; small initial shock in F_X, F_Z"),
    "fig6": ("pectoral α varied; d_l < d_r",
             "large α: the robot descends; large α: near-circular path in the vertical plane; "
             "d_l ≠ d_r pitches more strongly than α"),
    "fig7": ("speed vs α",
             "vertical speed rises quickly with α, horizontal falls, resultant falls slightly"),
    "fig8": ("speed vs d = d_l = d_r (1..5), fish vs dolphin",
             "frequency and amplitude rise linearly with d; rest for d < 1; dolphin mode "
             "**6 % faster** than fish mode at d = 5; experiment agrees with simulation"),
}

# Acceptance criteria (the reproduction issue)
FIG5_SPEED = 0.347                 # m/s
FIG5_SPEED_TOLERANCE = 0.02        # relative
FIG5_MOMENT_RANGE = (0.8, 1.2)     # N*m
STEADY_BAND = 0.05                 # a cycle is steady within 5 % of the last cycle
STEADY_OSCILLATION_CYCLES = 5      # "a few cycles": the moment's oscillation
STEADY_SPEED_CYCLES = 10           # the cycle-mean speed (quadratic drag: slower)
FIG8_RATIO_RANGE = (1.04, 1.08)
REST_SPEED = 1e-6                  # m/s: "rests"
RESULTANT_SLIGHT = 0.5             # resultant's relative drop < this x the horizontal's
MONOTONE_SLACK = 1e-4              # relative: "non-increasing" allows this much noise
STRAIGHT_PITCH_RATE = 1e-4         # rad/s: below it the path is called straight (no radius)
# The Fig. 8 bound fits are local NLPs: each runs from these starting fin phases [rad], the
# best is kept and the spread of the starts' results is reported.
BOUND_STARTS = (-2.0, 0.0, 2.0)


@dataclass(frozen=True)
class Check:
    """One criterion: what is checked, our number(s), and the verdict (None: information)."""

    figure: str
    criterion: str
    value: str
    passed: bool | None

    def __post_init__(self) -> None:        # numpy booleans are not `True`
        if self.passed is not None:
            object.__setattr__(self, "passed", bool(self.passed))

    @property
    def verdict(self) -> str:
        return "—" if self.passed is None else ("PASS" if self.passed else "FAIL")


def settle_cycle(per_cycle: Sequence[float], band: float = STEADY_BAND) -> int:
    """The first cycle (1-based) from which every cycle's value stays within ``band`` of the
    last cycle's (relative)."""
    values = np.asarray(per_cycle, dtype=float)
    final = values[-1]
    inside = np.abs(values - final) <= band * abs(final)
    first = len(values)
    for i in range(len(values) - 1, -1, -1):
        if not inside[i]:
            break
        first = i
    return first + 1


def _strictly(values: Sequence[float], increasing: bool) -> bool:
    """Strictly monotone; False for fewer than two values (no step to rise or fall: one
    moving drive or one alpha read PASS for "rises with d" / "grows with alpha")."""
    d = np.diff(np.asarray(values, dtype=float))
    return bool(d.size > 0 and (np.all(d > 0) if increasing else np.all(d < 0)))


def _nonincreasing(values: Sequence[float], slack: float = MONOTONE_SLACK) -> bool:
    v = np.asarray(values, dtype=float)
    return bool(np.all(np.diff(v) <= slack * np.abs(v[:-1])))


# --------------------------------------------------------------------------- the checks
def fig5_checks(speed: float, peak_moment: float, moment_per_cycle: Sequence[float],
                speed_per_cycle: Sequence[float]) -> list[Check]:
    """Fig. 5: forward speed, peak |M_Theta| over the run, and how fast it becomes steady."""
    rel = speed / FIG5_SPEED - 1
    lo, hi = FIG5_MOMENT_RANGE
    n_osc = settle_cycle(moment_per_cycle)
    n_speed = settle_cycle(speed_per_cycle)
    return [
        Check("Fig. 5", f"average forward speed 34.7 cm/s ± {FIG5_SPEED_TOLERANCE:.0%}",
              f"{speed * 100:.2f} cm/s ({rel:+.2%})", abs(rel) <= FIG5_SPEED_TOLERANCE),
        Check("Fig. 5", f"peak \\|M_Θ\\| in {lo}–{hi} N·m (whole run, start included)",
              f"{peak_moment:.3f} N·m", lo <= peak_moment <= hi),
        Check("Fig. 5", f"steady oscillation within a few cycles: each cycle's peak \\|M_Θ\\| "
                        f"within {STEADY_BAND:.0%} of the last one's from cycle ≤ "
                        f"{STEADY_OSCILLATION_CYCLES}, and the cycle-mean speed from cycle ≤ "
                        f"{STEADY_SPEED_CYCLES}",
              f"moment from cycle {n_osc}, speed from cycle {n_speed}",
              n_osc <= STEADY_OSCILLATION_CYCLES and n_speed <= STEADY_SPEED_CYCLES),
    ]


def fig6_checks(cases: Sequence[dict[str, float]]) -> list[Check]:
    """Fig. 6 from its cases: ``alpha``, ``d_left``, ``d_right``, ``pitch_rate`` [rad/s]
    (mean dTheta/dt at the end), ``speed`` [m/s] (resultant) and ``turned`` [rad] (Theta at
    the end: the angle the robot has turned through, Theta being continuous).

    "Large alpha" is the alpha case that pitches fastest. The paper gives neither its alphas
    nor its drives, so "d_l < d_r pitches more strongly than alpha" compares the strongest case
    of each control, in two readings: the pitch rate (per second) and the path's curvature
    (pitch rate / speed, per metre: how tightly the path bends, which is what Fig. 6 plots;
    the lower drive also swims slower)."""
    sym = sorted((c for c in cases if c["d_left"] == c["d_right"]), key=lambda c: c["alpha"])
    asym = sorted((c for c in cases if c["d_left"] < c["d_right"]),
                  key=lambda c: c["d_left"], reverse=True)
    rates = [abs(c["pitch_rate"]) for c in sym]
    top = int(np.argmax(rates))
    largest = sym[top]
    rising = _strictly(rates[: top + 1], increasing=True)
    # inside at the top end (at the bottom end rates[:1] is no rise: _strictly); an alpha
    # without effect, every rate equal, has its argmax at the smallest alpha
    bracketed = top < len(sym) - 1
    out = [
        Check("Fig. 6", "the pitch rate grows with α up to the strongest α, which lies inside "
                        "the sampled range (beyond it the fins brake more than they lift)",
              ", ".join(f"α = {c['alpha']:g}: {c['pitch_rate']:+.4f} rad/s" for c in sym)
              + f"; strongest α = {largest['alpha']:g} rad",
              rising and bracketed),
        Check("Fig. 6", "large α: the robot descends — as stated, our Z pointing up",
              f"α = {largest['alpha']:g} turns the nose {'up' if largest['pitch_rate'] > 0 else 'down'}"
              f" (pitch rate {largest['pitch_rate']:+.4f} rad/s): it "
              f"{'climbs' if largest['pitch_rate'] > 0 else 'descends'}",
              largest["pitch_rate"] < 0),
        Check("Fig. 6", "large α: the robot descends — read with the paper's Z pointing down "
                        "(our +Z is its −Z)",
              f"it {'descends' if largest['pitch_rate'] > 0 else 'climbs'} in that reading",
              largest["pitch_rate"] > 0),
        Check("Fig. 6", "large α: near-circular path (neutral buoyancy: steady pitch rate, "
                        "so a circle; closed within the run: turned ≥ 2π)",
              f"α = {largest['alpha']:g}: turned {largest['turned']:.2f} rad "
              f"({largest['turned'] / (2 * math.pi):.2f} turns)",
              abs(largest["turned"]) >= 2 * math.pi),
    ]
    if not asym:
        return out

    def curvature(c: dict[str, float]) -> float:
        return abs(c["pitch_rate"]) / c["speed"] if c["speed"] > 0 else 0.0

    for name, key, unit in (("pitch rate", lambda c: abs(c["pitch_rate"]), "rad/s"),
                            ("path curvature (pitch rate / speed)", curvature, "1/m")):
        best_a = max(sym, key=key)
        best_d = max(asym, key=key)
        out.append(Check(
            "Fig. 6", f"d_l < d_r pitches more strongly than α — by {name}: the strongest "
                      f"unequal drive (d_l = {asym[0]['d_left']:g} … "
                      f"{asym[-1]['d_left']:g}, d_r = {asym[0]['d_right']:g}) against the "
                      "strongest α",
            ", ".join(f"d_l = {c['d_left']:g}: {key(c):.4f}" for c in asym)
            + f" {unit}; strongest α ({best_a['alpha']:g} rad): {key(best_a):.4f} {unit}",
            key(best_d) > key(best_a)))
    return out


def fig7_checks(alpha: Sequence[float], forward: Sequence[float], vertical: Sequence[float],
                resultant: Sequence[float]) -> list[Check]:
    """Fig. 7: speeds [m/s] against alpha [rad] (ascending)."""
    a = np.asarray(alpha, dtype=float)
    order = np.argsort(np.abs(a))
    f, v, r = (np.asarray(x, dtype=float)[order] for x in (forward, vertical, resultant))
    span = f"\\|α\\| {abs(a[order][0]):g} → {abs(a[order][-1]):g} rad"
    drop_f = 1 - f[-1] / f[0]
    drop_r = 1 - r[-1] / r[0]
    return [
        Check("Fig. 7", "vertical speed grows with \\|α\\|",
              f"{span}: \\|vertical\\| {abs(v[0]) * 100:.2f} → {abs(v[-1]) * 100:.2f} cm/s",
              _strictly(np.abs(v), increasing=True)),
        Check("Fig. 7", "horizontal speed falls with \\|α\\|",
              f"{f[0] * 100:.2f} → {f[-1] * 100:.2f} cm/s ({-drop_f:+.1%})",
              _strictly(f, increasing=False)),
        Check("Fig. 7", f"resultant falls slightly: never rises, and drops by less than "
                        f"{RESULTANT_SLIGHT:g} × the horizontal's drop",
              f"{r[0] * 100:.2f} → {r[-1] * 100:.2f} cm/s ({-drop_r:+.1%})",
              _nonincreasing(r) and r[-1] < r[0] and drop_r < RESULTANT_SLIGHT * drop_f),
    ]


def fig8_checks(drive: Sequence[float], dolphin: Sequence[float], fish: Sequence[float],
                frequency: Sequence[float], d_low: float = 1.0) -> list[Check]:
    """Fig. 8: forward speeds [m/s] of both modes and the CPG frequency against the drive
    (the same ascending drives for both modes)."""
    d = np.asarray(drive, dtype=float)
    sd, sf, nu = (np.asarray(x, dtype=float) for x in (dolphin, fish, frequency))
    rest = d < d_low
    moving = ~rest
    i5 = int(np.argmax(d))
    ratio = sd[i5] / sf[i5]
    lo, hi = FIG8_RATIO_RANGE
    dm, num = d[moving], nu[moving]
    linear = np.polyfit(dm, num, 1) if dm.size >= 2 else np.array([0.0, 0.0])
    residual = float(np.max(np.abs(np.polyval(linear, dm) - num))) if dm.size >= 2 else 0.0
    return [
        Check("Fig. 8", f"rests for d < {d_low:g} (both modes: \\|speed\\| < {REST_SPEED:g} m/s)",
              ", ".join(f"d = {x:g}: {a:.1e} / {b:.1e} m/s" for x, a, b in
                        zip(d[rest], sd[rest], sf[rest])) or "no case below d_low",
              bool(rest.any()) and bool(np.all(np.abs(sd[rest]) < REST_SPEED))
              and bool(np.all(np.abs(sf[rest]) < REST_SPEED))),
        Check("Fig. 8", f"speed rises with d over {dm.min():g}..{dm.max():g}, both modes",
              f"dolphin {sd[moving][0] * 100:.1f} → {sd[moving][-1] * 100:.1f} cm/s, fish "
              f"{sf[moving][0] * 100:.1f} → {sf[moving][-1] * 100:.1f} cm/s",
              _strictly(sd[moving], True) and _strictly(sf[moving], True)),
        Check("Fig. 8", "the frequency rises linearly with d",
              f"ν = {linear[0]:.4f} d + {linear[1]:.4f} Hz (largest deviation "
              f"{residual:.1e} Hz)", residual < 1e-9 and linear[0] > 0),
        Check("Fig. 8", f"dolphin / fish speed at d = {d[i5]:g} in {lo}–{hi} (paper: 1.06)",
              f"{ratio:.4f} ({sd[i5] * 100:.2f} / {sf[i5] * 100:.2f} cm/s)", lo <= ratio <= hi),
    ]



def bound_checks(bounds: Sequence[dict[str, Any]]) -> list[Check]:
    """Information rows (no verdict): the largest ratio each bound problem reaches."""
    out = []
    lo, hi = FIG8_RATIO_RANGE
    for b in bounds:
        best = b["best"]
        at = [f"{p['path'].removeprefix('robot_overrides.')} at {p['at_bound']}"
              for p in best["parameters"] if p["at_bound"]]
        model = ("with added mass" if (b["robot_overrides"].get("hydrodynamics") or {})
                 .get("added_mass") else "the paper's model")
        out.append(Check(
            "Fig. 8", f"the largest dolphin/fish ratio the parameters that tell the modes apart "
                      f"can give, {model} (`{Path(b['problem_file']).name}`)",
            f"{best['ratio_simulation']:.4f} ("
            f"{'reaches' if best['ratio_simulation'] >= lo else 'short of'} {lo:g}–{hi:g}); "
            + (", ".join(at) + " of the wide bounds" if at else "no bound active"),
            None))
    return out
