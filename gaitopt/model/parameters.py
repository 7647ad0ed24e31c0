"""Named parameter vectors: the one place where flat vectors are packed and unpacked.

The symbolic model is built once per *topology* (number of body links, fins or not) with every
physical and gait parameter as a symbol, so that one compiled function serves any robot of that
shape, any gait, a sweep or a calibration without rebuilding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import casadi as ca
import numpy as np

from ..problem import CPGConstants, Gait, Robot


@dataclass(frozen=True)
class Layout:
    """An ordered set of named blocks of a flat vector."""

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

    def split(self, vec: ca.SX | ca.MX | np.ndarray) -> dict[str, object]:
        """Blocks of ``vec`` by name (symbolic or numeric)."""
        return {name: vec[self.slice(name)] for name, _ in self.entries}

    def pack(self, values: Mapping[str, object]) -> np.ndarray:
        missing = set(self.names) - set(values)
        if missing:
            raise KeyError(f"missing parameter(s): {sorted(missing)}")
        out = np.zeros(self.size)
        for name, n in self.entries:
            block = np.atleast_1d(np.asarray(values[name], dtype=float)).ravel()
            if block.size != n:
                raise ValueError(f"parameter '{name}' has {block.size} values, expected {n}")
            out[self.slice(name)] = block
        return out

    def unpack(self, vec: np.ndarray) -> dict[str, np.ndarray]:
        vec = np.asarray(vec, dtype=float).ravel()
        return {name: vec[self.slice(name)].copy() for name, _ in self.entries}


@dataclass(frozen=True)
class Topology:
    """What fixes the shape of the symbolic model."""

    n_body: int
    has_fins: bool

    @property
    def n_joints(self) -> int:
        return self.n_body + int(self.has_fins)

    @staticmethod
    def of(robot: Robot) -> "Topology":
        return Topology(n_body=robot.n_body, has_fins=robot.fins is not None)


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
    return Layout(tuple(entries))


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


def physical_values(robot: Robot) -> dict[str, object]:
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
    return values


def default_phase_lags(n_body: int) -> list[float]:
    """Ijspeert's phase bias: one wave along the body, 2*pi / n_body per joint."""
    return [2 * math.pi / n_body] * (n_body - 1)


def gait_values(gait: Gait, cpg: CPGConstants, robot: Robot) -> dict[str, object]:
    """The model's CPG parameters from a gait: drive saturation, or amplitudes set directly."""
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
    return {
        "frequency": frequency, "R_left": R_left, "R_right": R_right, "phase_lags": lags,
        "fin_phase": gait.fin_phase, "angle_of_attack": gait.angle_of_attack,
        "convergence_rate": cpg.convergence_rate, "coupling_weight": cpg.coupling_weight,
    }
