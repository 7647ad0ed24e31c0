"""Planar kinematics of the chain (MODEL.md section 1), symbolic in CasADi.

s = (X, Z, Theta, phi_1..phi_nb[, phi_f]): (X, Z) is the hinge J1 between head and link 1,
Theta = theta_1 is link 1's angle to +X, phi the joint angles. Forward is +X: the head lies
ahead of J1, the posterior links behind it.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca


def e(theta: ca.SX) -> ca.SX:
    """Unit vector along a link, pointing towards the head."""
    return ca.vertcat(ca.cos(theta), ca.sin(theta))


def n(theta: ca.SX) -> ca.SX:
    """Unit normal of a link: the paper's v_perp = dx sin(theta) - dz cos(theta)."""
    return ca.vertcat(ca.sin(theta), -ca.cos(theta))


@dataclass(frozen=True)
class Link:
    """One rigid link, as symbolic expressions of s."""

    name: str
    angle: ca.SX          # theta_i [rad]
    com: ca.SX            # centre of mass, shape (2,)
    centroid: ca.SX       # area centroid, shape (2,)
    mass: ca.SX           # total mass of the link (both fins for the fin pair)
    inertia: ca.SX        # about its own centre of mass (both fins for the pair)
    area: ca.SX           # normal area facing the flow (both fins for the pair)
    span: ca.SX           # for strip-theory added mass
    length: ca.SX
    kind: str             # 'head', 'body' or 'fin'


def chain(s: ca.SX, P: dict, n_body: int, has_fins: bool, alpha: ca.SX) -> list[Link]:
    """The links of the robot with positions as functions of s.

    Returns head, body links 1..n_body and, if present, the fin pair (one link of twice the
    mass, inertia and area when fin_count = 2: both fins move identically).
    """
    X, Z, Theta = s[0], s[1], s[2]
    phi = s[3:]
    hinge = ca.vertcat(X, Z)

    theta0 = Theta - phi[0]
    links = [Link("head", theta0,
                  hinge + P["head_com"] * e(theta0), hinge + P["head_centroid"] * e(theta0),
                  P["head_mass"], P["head_inertia"], P["head_area"], P["head_span"],
                  P["head_length"], "head")]

    joint, theta = hinge, Theta
    for k in range(n_body):
        if k >= 1:
            theta = theta + phi[k]
        links.append(Link(f"link{k + 1}", theta,
                          joint - P["body_com"][k] * e(theta),
                          joint - P["body_centroid"][k] * e(theta),
                          P["body_mass"][k], P["body_inertia"][k], P["body_area"][k],
                          P["body_span"][k], P["body_length"][k], "body"))
        joint = joint - P["body_length"][k] * e(theta)

    if has_fins:
        beta = theta0 + alpha + phi[n_body]
        root = hinge + P["fin_hinge"] * e(theta0)
        count = P["fin_count"]
        links.append(Link("fins", beta, root - P["fin_com"] * e(beta),
                          root - P["fin_centroid"] * e(beta), count * P["fin_mass"],
                          count * P["fin_inertia"], count * P["fin_area"], P["fin_span"],
                          P["fin_length"], "fin"))
    return links
