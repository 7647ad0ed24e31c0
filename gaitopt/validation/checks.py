"""The validation report's criteria: pure functions of computed numbers (tested on synthetic
numbers); :mod:`gaitopt.validation.run` computes the numbers and calls them."""

from __future__ import annotations

from typing import Sequence

from ..report.paper_checks import Check
from .kelasidi import PUBLISHED, SPEED_TOLERANCE, DocumentedRun, relative_error
from .lighthill import ConvergenceRow, TowedWave, lighthill_thrust, morison_thrust

#: |mean force| of strip-theory added mass alone, relative to Lighthill's thrust: the mean of
#: d/dt (momentum) over a period on a uniform grid is exact up to round-off (~1e-16 here).
STRIP_ZERO = 1e-9
#: The Morison form against its leading-order value: the neglected terms are O((A k)^2)
#: relative (1.6e-4 for the default wave), the links' discretisation enters at O((k l)^2 A'/A).
MORISON_TOLERANCE = 1e-3
#: Lighthill's thrust at the finest chain: the chain's last link has the wave's slope at its
#: midpoint, l/2 before the trailing edge, a first-order error: its leading term
#: (l/2) A A' k^2 U^2 m_a / 2 is 1.3 % of the thrust at 32 links for the default wave; the
#: tolerance allows the higher orders on top.
LIGHTHILL_TOLERANCE = 0.02
#: Richardson's extrapolation of the two finest chains removes the O(l) term; what remains is
#: O((k l)^2) and O((A k)^2), both below 0.2 % at 16-32 links.
EXTRAPOLATED_TOLERANCE = 0.005


def first_order_error(case: TowedWave, n_links: int) -> float:
    """The leading discretisation error of the chain's Lighthill thrust, relative."""
    l = case.length / n_links
    slope = (case.amplitude_tail - case.amplitude_head) / case.length
    term = 0.5 * case.added_mass_per_length * case.speed ** 2 * (l / 2) * case.amplitude_tail \
        * slope * case.k ** 2
    return term / lighthill_thrust(case)


def kelasidi_checks(case: str, ours: float) -> list[Check]:
    """Ours against their simulation (the criterion) and their experiment (information)."""
    pub = PUBLISHED[case]
    err_sim = relative_error(ours, pub["simulated"])
    err_exp = relative_error(ours, pub["measured"])
    return [
        Check(case, f"within {SPEED_TOLERANCE:.0%} of their simulated {pub['simulated']} m/s",
              f"{ours:.4f} m/s ({err_sim:+.1%})", abs(err_sim) <= SPEED_TOLERANCE),
        Check(case, f"against their experiment, {pub['measured']} m/s",
              f"{err_exp:+.1%}", None),
    ]


def documented_run_check(run: DocumentedRun, ours: float) -> Check:
    """Ours at a gait their physical robot swam, against the bound on its speed."""
    gait = f"{run.alpha_deg:.0f}°, {run.omega_deg:.0f}°/s, {run.delta_deg:.0f}°"
    # forward too: their robot swam the path at that gait, so a model that stands still or
    # swims backwards there disagrees with it (below the bound alone, it read PASS)
    return Check(f"{run.waveform} at K16 Fig. 15's gait ({gait})",
                 f"forward and at most {run.speed_bound} m/s, the top of their plotted "
                 "forward velocity (physical robot; a bound read from the figure)",
                 f"{ours:.4f} m/s ({ours / run.speed_bound:.2f} x the bound)",
                 0 < ours <= run.speed_bound)


def lighthill_checks(case: TowedWave, rows: Sequence[ConvergenceRow]) -> list[Check]:
    """The three reactive models against their limits at the finest chains."""
    T = lighthill_thrust(case)
    finest, before = rows[-1], rows[-2]
    n = finest.n_links
    strip = max(abs(r.thrust["strip"]) for r in rows)
    morison = max(abs(r.thrust["morison"] / morison_thrust(case) - 1) for r in rows)
    err = finest.thrust["lighthill"] / T - 1
    ratio = before.n_links / n
    extrapolated = (finest.thrust["lighthill"] - ratio * before.thrust["lighthill"]) / (1 - ratio)
    errors = [abs(r.thrust["lighthill"] / T - 1) for r in rows]
    return [
        Check("lighthill", f"Lagrangian added mass + tail reaction at {n} links: within "
                           f"{LIGHTHILL_TOLERANCE:.0%} of Lighthill's {T:.4g} N",
              f"{finest.thrust['lighthill']:.4g} N ({err:+.2%}; first-order estimate "
              f"{first_order_error(case, n):+.2%})", abs(err) <= LIGHTHILL_TOLERANCE),
        Check("lighthill", "the error falls with every refinement",
              " > ".join(f"{e:.2%}" for e in errors),
              all(b < a for a, b in zip(errors, errors[1:]))),
        Check("lighthill", f"Richardson extrapolation of {before.n_links} and {n} links within "
                           f"{EXTRAPOLATED_TOLERANCE:.1%}",
              f"{extrapolated:.4g} N ({extrapolated / T - 1:+.2%})",
              abs(extrapolated / T - 1) <= EXTRAPOLATED_TOLERANCE),
        Check("lighthill", f"strip-theory added mass alone: no mean force (|T| <= "
                           f"{STRIP_ZERO:g} x Lighthill's)",
              f"max |T| = {strip:.2g} N", strip <= STRIP_ZERO * abs(T)),
        Check("lighthill", f"Morison form (Kelasidi eq. (6)) at its leading-order value "
                           f"{morison_thrust(case):.4g} N within {MORISON_TOLERANCE:.1%}",
              f"largest deviation {morison:.2e}", morison <= MORISON_TOLERANCE),
    ]
