"""Quadratic hydrodynamic forces (MODEL.md section 3; Ding et al. 2011, section 3.2).

- normal pressure on every link at its area centroid: F = -1/2 rho C1 S v_perp |v_perp| n;
- approach-stream pressure on the head: F = -1/2 rho C2 S_delta v_par |v_par| e(theta_0);
- friction drag on the head: k_f times the approach-stream force.

|v| is smoothed as sqrt(v^2 + eps^2) so that the right-hand side is differentiable at v = 0.
"""

from __future__ import annotations

import casadi as ca

from .kinematics import Link, e, n


def smooth_abs(v: ca.SX, eps: ca.SX) -> ca.SX:
    return ca.sqrt(v * v + eps * eps)


def link_force(link: Link, velocity: ca.SX, P: dict) -> ca.SX:
    """Total hydrodynamic force on a link, applied at its centroid; velocity relative to water."""
    rho, eps = P["rho"], P["eps"]
    normal = n(link.angle)
    v_perp = ca.dot(velocity, normal)
    force = -0.5 * rho * P["C1"] * link.area * v_perp * smooth_abs(v_perp, eps) * normal
    if link.kind == "head":
        axis = e(link.angle)
        v_par = ca.dot(velocity, axis)
        approach = -0.5 * rho * P["C2"] * P["head_cross_section"] * v_par * smooth_abs(v_par, eps)
        force = force + (1 + P["kf"]) * approach * axis
    return force
