"""Path-limit back-offs: which of the NLP's scaled limit rows are tightened, and by how much.

A back-off b tightens a scaled path limit from |row| <= 1 to |row| <= 1 - b. The NLP's path
rows are named by the limit they bound (``tau_limit``, ``dphi_limit``, ``phi_limit``,
``envelope_limit``; gaitopt.optimize.nlp.LIMITED) and each belongs to one joint (its path
output's row: the joints in the model's order, gaitopt.shooting.Interval.path_rows). A
back-off is a flat mapping, JSON as it stands (``summary.json``'s refinement records):

- ``"tau_limit": b``: every joint's rows of that limit;
- ``"tau_limit[9]": b``: joint 9's rows only; for that joint it replaces the limit's own key
  (it holds that row's whole back-off, :func:`tightened`); a change to every joint's rows
  changes it too (:func:`added`, :func:`scaled`).

The refinement between the nodes backs a limit off for every joint (:func:`added`: the fine
grid's peak, taken over all joints); a start from rest's excess is taken out joint by joint
and limit by limit (gaitopt.optimize.startup.start_backoff): only
the rows the start exceeds are tightened, each by its own excess.
"""

from __future__ import annotations

import re
from typing import Mapping

_KEY = re.compile(r"^(?P<name>[a-z_]+)(?:\[(?P<joint>\d+)\])?$")

def key(name: str, joint: int | None = None) -> str:
    """The back-off's key of limit rows ``name`` (all joints) or of joint ``joint``'s."""
    return name if joint is None else f"{name}[{joint}]"


def parse(text: str) -> tuple[str, int | None]:
    """(row name, joint or None) of a back-off key; ValueError for another string."""
    found = _KEY.match(text)
    if found is None:
        raise ValueError(f"not a back-off key: {text!r} (NAME or NAME[JOINT])")
    joint = found.group("joint")
    return found.group("name"), None if joint is None else int(joint)


def keys_of(backoff: Mapping[str, float], name: str) -> list[str]:
    """The keys of limit ``name`` a change to every joint's rows touches: its own, and each
    joint's key of it in ``backoff``."""
    return [name] + [k for k in backoff if k != name and parse(k)[0] == name]


def of_row(backoff: Mapping[str, float], name: str, joint: int) -> float:
    """The back-off of joint ``joint``'s rows of limit ``name`` (0: not tightened)."""
    own = key(name, joint)
    return float(backoff[own] if own in backoff else backoff.get(name, 0.0))


def added(backoff: Mapping[str, float], name: str, over: float, most: float
          ) -> dict[str, float]:
    """``backoff`` with ``over`` added to every joint's rows of limit ``name`` (its own
    key and each joint's key of it), each capped at ``most``."""
    out = dict(backoff)
    for k in keys_of(out, name):
        out[k] = min(most, out.get(k, 0.0) + over)
    return out


def tightened(backoff: Mapping[str, float], name: str, joint: int, ratio: float,
              most: float) -> dict[str, float]:
    """``backoff`` with joint ``joint``'s rows of limit ``name`` tightened by a peak
    ``ratio`` > 1 to it: 1 - b' = (1 - b) / ratio from the row's back-off b, at most
    ``most`` (the row's peak, if it scales with the limit, then lands on the old limit)."""
    out = dict(backoff)
    out[key(name, joint)] = min(most, 1 - (1 - of_row(backoff, name, joint)) / ratio)
    return out


def scaled(backoff: Mapping[str, float], name: str, ratio: float, most: float
           ) -> dict[str, float]:
    """``backoff`` with every joint's rows of limit ``name`` tightened by a peak ``ratio``
    > 1: 1 - b' = (1 - b) / ratio for its own key and each joint's key of it (each from its
    own b), at most ``most``."""
    out = dict(backoff)
    for k in keys_of(out, name):
        out[k] = min(most, 1 - (1 - out.get(k, 0.0)) / ratio)
    return out
