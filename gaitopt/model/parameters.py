"""Named parameter vectors: the one place where flat vectors are packed and unpacked.

The symbolic model is built once per *topology* (number of body links, fins or not) with every
physical and gait parameter as a symbol, so that one compiled function serves any robot of that
shape, any gait, a sweep or a calibration without rebuilding.

Swimming modes (MODEL.md section 5) are a mapping to these parameters, not a second model.
``dolphin`` is the robot as built, swimming in the vertical plane (X, Z). ``fish`` is the same
robot with its posterior body swivelled by 90 deg, swimming in the horizontal plane; the
coordinates keep their names, Z then being the lateral coordinate and Theta the yaw. The model
sees the fish as:

- the head's ``lateral_area`` instead of its ``normal_area``: the head does not swivel, so
  motion normal to it in the horizontal plane meets its side;
- the posterior links' ``normal_area`` unchanged: they turn with the plane of oscillation, so
  the area facing their oscillation is the same planform (the fluke stands vertical, like a
  fish's tail fin);
- the pectoral fins edge-on: they stay horizontal and present no area (``fin_area`` and their
  strip-theory ``fin_span`` set to 0); their mass and inertia still count;
- the fins held (their joint not driven: both fin oscillators' amplitudes and the angle of
  attack set to 0). The fins' joint turns them about the robot's lateral axis, which in fish
  mode lies in the plane of motion: their flapping and alpha are out-of-plane motions the
  planar model cannot represent, and reproducing them in the plane would swing the fins about
  the vertical axis, which the real joint cannot do. Their servo then carries the torque
  that holds them against the body's motion;
- ``g`` set to 0: weight and buoyancy act normal to the plane of motion, so neither a
  non-neutral buoyancy ratio nor a buoyancy offset acts in it (their out-of-plane effects,
  sinking and roll, are not modelled);
- with strip-theory added mass, the head's span is its height, estimated as
  ``span * lateral_area / normal_area`` (the same outline seen from above and from the side);
- the generalised per-link coefficients (MODEL.md section 8) are those of the plane the robot
  swims in, taken as written, except the fins': edge-on, they keep only their drag along the
  chord (:data:`FISH_MODE_EDGE_ON` are set to 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import casadi as ca
import numpy as np

from ..spec import CPGConstants, Gait, Robot
from ..spec.robot import FISH_MODE_EDGE_ON
from .hydrodynamics import HYDRO_FIELDS


@dataclass(frozen=True)
class Layout:
    """An ordered set of named blocks of a flat vector.

    The one way into the model's parameter vector p, an NLP's decision parameters theta and
    its decision vector w: vectors are assembled (:meth:`assemble`, :meth:`pack`) and read
    (:meth:`split`, :meth:`unpack`) by name, numeric (ndarray, DM) or symbolic (SX, MX)
    alike. A matrix whose columns are vectors of the layout (one per shooting interval, say)
    is read and assembled by row blocks.
    """

    entries: tuple[tuple[str, int], ...]

    @property
    def size(self) -> int:
        return sum(n for _, n in self.entries)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.entries)

    def slice(self, name: str) -> slice:
        start = 0
        for entry, n in self.entries:
            if entry == name:
                return slice(start, start + n)
            start += n
        raise KeyError(f"no parameter '{name}' (known: {', '.join(self.names)})")

    def split(self, vec: ca.SX | ca.MX | ca.DM | np.ndarray) -> dict[str, object]:
        """Blocks of ``vec`` by name (symbolic or numeric; of a matrix: its row blocks)."""
        if isinstance(vec, (ca.SX, ca.MX, ca.DM)) and vec.size2() > 1:
            return {name: vec[self.slice(name), :] for name, _ in self.entries}
        return {name: vec[self.slice(name)] for name, _ in self.entries}

    def assemble(self, **parts: object) -> ca.SX | ca.MX | np.ndarray:
        """The vector (or matrix of column vectors) with every block given by name.

        Symbolic (``vertcat``) if any part is SX or MX, else an ndarray. Each part has the
        block's number of rows; a missing or unknown name, or a wrong size, is an error.
        """
        self._check_names(parts)
        blocks = [_block(name, n, parts[name]) for name, n in self.entries]
        if any(isinstance(b, (ca.SX, ca.MX)) for b in blocks):
            return ca.vertcat(*blocks)
        if any(b.ndim == 2 for b in blocks):
            return np.vstack([b if b.ndim == 2 else b[:, None] for b in blocks])
        return np.concatenate(blocks)

    def _check_names(self, parts: Mapping[str, object]) -> None:
        missing = set(self.names) - set(parts)
        if missing:
            raise KeyError(f"missing parameter(s): {sorted(missing)}")
        unknown = set(parts) - set(self.names)
        if unknown:
            raise KeyError(f"unknown parameter(s): {sorted(unknown)} (known: "
                           f"{', '.join(self.names)})")

    def pack(self, values: Mapping[str, object]) -> np.ndarray:
        """A numeric vector from values by name: every name of the layout, and no other (a
        misspelt name is an error, not a value dropped without a word)."""
        missing = set(self.names) - set(values)
        if missing:
            raise KeyError(f"missing parameter(s): {sorted(missing)}")
        unknown = set(values) - set(self.names)
        if unknown:
            raise KeyError(f"unknown parameter(s): {sorted(unknown)}")
        out = np.zeros(self.size)
        for name, n in self.entries:
            block = np.atleast_1d(np.asarray(values[name], dtype=float)).ravel()
            if block.size != n:
                raise ValueError(f"parameter '{name}' has {block.size} values, expected {n}")
            out[self.slice(name)] = block
        return out

    def unpack(self, vec: np.ndarray) -> dict[str, np.ndarray]:
        """Numeric blocks by name, as copies."""
        vec = np.asarray(vec, dtype=float).ravel()
        return {name: vec[self.slice(name)].copy() for name, _ in self.entries}


def _block(name: str, n: int, part: object) -> ca.SX | ca.MX | np.ndarray:
    """One block of :meth:`Layout.assemble`, its rows checked: symbolic as given, numeric as
    an ndarray (a scalar or a column becomes a 1-D block)."""
    if isinstance(part, (ca.SX, ca.MX)):
        rows = part.size1()
    else:
        part = np.asarray(part, dtype=float)
        if part.ndim == 2 and part.shape[1] == 1:
            part = part[:, 0]
        part = np.atleast_1d(part)
        rows = part.shape[0]
    if rows != n:
        raise ValueError(f"parameter '{name}' has {rows} values, expected {n}")
    return part


@dataclass(frozen=True)
class Topology:
    """What fixes the shape of the symbolic model.

    ``generalised_hydrodynamics`` adds the per-link terms of MODEL.md section 8 (linear and
    quadratic drag along and across every link, fluid moments, added inertia, the Morison
    form of the added mass, Lighthill's tail reaction) as parameters; without it the model
    is exactly the paper's (the same expressions, the same compiled functions).
    """

    n_body: int
    has_fins: bool
    generalised_hydrodynamics: bool = False

    @property
    def n_joints(self) -> int:
        return self.n_body + int(self.has_fins)

    @staticmethod
    def of(robot: Robot) -> "Topology":
        return Topology(n_body=robot.n_body, has_fins=robot.fins is not None,
                        generalised_hydrodynamics=robot.generalised_hydrodynamics)


def physical_layout(top: Topology) -> Layout:
    nb = top.n_body
    entries = [
        ("rho", 1), ("g", 1),
        ("head_length", 1), ("head_mass", 1), ("head_inertia", 1), ("head_com", 1),
        ("head_centroid", 1), ("head_area", 1), ("head_cross_section", 1), ("head_span", 1),
        ("body_length", nb), ("body_mass", nb), ("body_inertia", nb), ("body_com", nb),
        ("body_centroid", nb), ("body_area", nb), ("body_span", nb),
        ("C1", 1), ("C2", 1), ("kf", 1), ("eps", 1), ("current", 1),
        ("added_mass", 1), ("fin_moment", 1),
        ("buoyancy_ratio", 1), ("buoyancy_head_offset", 1),
    ]
    if top.has_fins:
        entries += [("fin_count", 1), ("fin_hinge", 1), ("fin_length", 1), ("fin_mass", 1),
                    ("fin_inertia", 1), ("fin_com", 1), ("fin_centroid", 1), ("fin_area", 1),
                    ("fin_span", 1)]
    if top.generalised_hydrodynamics:
        entries += [(f"head_{name}", 1) for name in HYDRO_FIELDS]
        entries += [(f"body_{name}", nb) for name in HYDRO_FIELDS]
        if top.has_fins:
            entries += [(f"fin_{name}", 1) for name in HYDRO_FIELDS]
        entries += [("morison_added_mass", 1), ("tail_reaction", 1)]
    return Layout(tuple(entries))


def generalised_values(robot: Robot, mode: str) -> dict[str, object]:
    """The generalised hydrodynamics' parameters of a robot (omitted fields are 0)."""
    def value(link, name: str) -> float:
        v = getattr(link, name)
        return 0.0 if v is None else v

    values: dict[str, object] = {}
    for name in HYDRO_FIELDS:
        values[f"head_{name}"] = value(robot.head, name)
        values[f"body_{name}"] = [value(b, name) for b in robot.body]
        if robot.fins is not None:
            edge_on = mode == "fish" and name in FISH_MODE_EDGE_ON
            values[f"fin_{name}"] = 0.0 if edge_on else value(robot.fins, name)
    hyd = robot.hydrodynamics
    values["morison_added_mass"] = float(hyd.added_mass_form == "morison")
    values["tail_reaction"] = float(hyd.tail_reaction)
    return values


def gait_layout(top: Topology) -> Layout:
    """CPG parameters as the model sees them (after the drive saturation)."""
    nj = top.n_joints
    return Layout((
        ("frequency", 1),       # nu [Hz]
        ("R_left", nj),         # target amplitude of the L oscillators [rad]
        ("R_right", nj),        # of the R oscillators [rad]
        ("phase_lags", max(top.n_body - 1, 0)),
        ("fin_phase", 1),
        ("angle_of_attack", 1),
        ("convergence_rate", 1),
        ("coupling_weight", 1),
    ))


def model_layout(top: Topology) -> Layout:
    """The full parameter vector p of the model: gait parameters, then physical ones."""
    return Layout(gait_layout(top).entries + physical_layout(top).entries)


MODES = ("dolphin", "fish")


def _check_mode_name(mode: str) -> None:
    if mode not in MODES:
        raise ValueError(f"unknown mode '{mode}' (valid: {', '.join(MODES)})")


def physical_values(robot: Robot, mode: str = "dolphin") -> dict[str, object]:
    """The model's physical parameters of a robot swimming in ``mode``.

    Parameters
    ----------
    robot : Robot
    mode : {'dolphin', 'fish'}
        Fish mode maps the robot to the horizontal plane (module docstring): the head's
        lateral area, edge-on fins, no gravity or buoyancy in the plane.

    Returns
    -------
    dict
        Values by the names of :func:`physical_layout`.
    """
    _check_mode_name(mode)
    h, hyd = robot.head, robot.hydrodynamics
    values: dict[str, object] = {
        "rho": robot.water_density, "g": robot.gravity,
        "head_length": h.length, "head_mass": h.mass, "head_inertia": h.inertia,
        "head_com": h.com_offset, "head_centroid": h.centroid_offset,
        "head_area": h.normal_area, "head_cross_section": h.cross_section,
        "head_span": h.span or 0.0,
        "body_length": [b.length for b in robot.body], "body_mass": [b.mass for b in robot.body],
        "body_inertia": [b.inertia for b in robot.body],
        "body_com": [b.com_offset for b in robot.body],
        "body_centroid": [b.centroid_offset for b in robot.body],
        "body_area": [b.normal_area for b in robot.body],
        "body_span": [b.span or 0.0 for b in robot.body],
        "C1": hyd.normal_coefficient, "C2": hyd.axial_coefficient, "kf": hyd.friction_ratio,
        "eps": hyd.smoothing_speed, "current": hyd.current,
        "added_mass": float(hyd.added_mass), "fin_moment": float(hyd.fin_moment_in_pitch),
        "buoyancy_ratio": robot.buoyancy.ratio,
        "buoyancy_head_offset": robot.buoyancy.head_offset,
    }
    if robot.fins is not None:
        f = robot.fins
        values.update({"fin_count": float(f.count), "fin_hinge": f.hinge_offset,
                       "fin_length": f.length, "fin_mass": f.mass, "fin_inertia": f.inertia,
                       "fin_com": f.com_offset, "fin_centroid": f.centroid_offset,
                       "fin_area": f.area, "fin_span": f.span or 0.0})
    if mode == "fish":
        if h.lateral_area is None:
            raise ValueError("fish mode needs head.lateral_area")
        values["head_area"] = h.lateral_area
        if h.span is not None and h.normal_area > 0:
            values["head_span"] = h.span * h.lateral_area / h.normal_area   # the head's height
        values["g"] = 0.0                       # weight and buoyancy act out of the plane
        if robot.fins is not None:              # horizontal fins: edge-on in this plane
            values["fin_area"] = 0.0
            values["fin_span"] = 0.0
    if robot.generalised_hydrodynamics:
        values.update(generalised_values(robot, mode))
    return values


def default_phase_lags(n_body: int) -> list[float]:
    """Ijspeert's phase bias: one wave along the body, 2*pi / n_body per joint."""
    return [2 * math.pi / n_body] * (n_body - 1)


def gait_values(gait: Gait, cpg: CPGConstants, robot: Robot,
                mode: str = "dolphin") -> dict[str, object]:
    """The model's CPG parameters from a gait: drive saturation, or amplitudes set directly.

    Parameters
    ----------
    gait : Gait
    cpg : CPGConstants
    robot : Robot
    mode : {'dolphin', 'fish'}
        In fish mode the fins are held (module docstring): their oscillators' amplitudes
        and the angle of attack are 0 whatever the gait says.

    Returns
    -------
    dict
        Values by the names of :func:`gait_layout`.
    """
    _check_mode_name(mode)
    nj = robot.n_joints
    scales = np.asarray(cpg.amplitude_scales or [1.0] * nj)
    mean_drive = 0.5 * (gait.drive.left + gait.drive.right)
    if gait.amplitudes is not None:
        R_left = R_right = np.asarray(gait.amplitudes)
    else:
        R_left = scales * cpg.amplitude(gait.drive.left)
        R_right = scales * cpg.amplitude(gait.drive.right)
    # One common frequency (MODEL.md section 4): from the mean drive, or set directly.
    frequency = gait.frequency if gait.frequency is not None else cpg.frequency(mean_drive)
    lags = gait.phase_lags if gait.phase_lags is not None else default_phase_lags(robot.n_body)
    alpha = gait.angle_of_attack
    if mode == "fish" and robot.fins is not None:     # the fins are held, level
        R_left, R_right = np.array(R_left, dtype=float), np.array(R_right, dtype=float)
        R_left[robot.n_body:] = R_right[robot.n_body:] = 0.0
        alpha = 0.0
    return {
        "frequency": frequency, "R_left": R_left, "R_right": R_right, "phase_lags": lags,
        "fin_phase": gait.fin_phase, "angle_of_attack": alpha,
        "convergence_rate": cpg.convergence_rate, "coupling_weight": cpg.coupling_weight,
    }
