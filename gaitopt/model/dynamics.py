"""Lagrangian dynamics of the swimming chain with the CPG integrated (MODEL.md section 2).

With s = (q, phi), q = (X, Z, Theta), T(s, ds) the kinetic energy and V(s) the potential,
Lagrange's equations of the second kind read M(s) dds + b(s, ds) + dV/ds = Q(s, ds) + (0, tau).
The joint angles phi come from the CPG and are prescribed, so

    ddq = M_qq^-1 (Q_q - b_q - dV/dq - M_qphi ddphi)           (the swimming motion)
    tau = M_phiq ddq + M_phiphi ddphi + b_phi + dV/dphi - Q_phi (the joint torques imposing phi)

All of it is built symbolically by CasADi's AD, never hand-expanded, and assembled so that its
operation count grows linearly with the number of links: M dds + b is the Euler-Lagrange
operator d/dt dT/dds - dT/ds applied by one reverse and one forward sweep over T (forming
M = hessian(T, ds) first grows as n^3), every link velocity comes from one forward sweep over
the shared chain, and Q from the gradient of the virtual power sum_i F_i . v_i. The model state
is x = (q, dq, x_cpg); phi, dphi and ddphi are functions of x_cpg alone (the CPG is autonomous),
so the whole system is an autonomous ODE dx/dt = f(x, p).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca

from . import cpg as cpg_mod
from .hydrodynamics import (fluid_moment, generalised_link_force, link_coefficients, link_force,
                            tail_reaction)
from .kinematics import chain, e, n
from .parameters import Layout, Topology, gait_layout, model_layout

BODY_STATES = ("X", "Z", "Theta", "dX", "dZ", "dTheta")
BODY_UNITS = ("m", "m", "rad", "m/s", "m/s", "rad/s")


@dataclass(frozen=True)
class Output:
    """A named model output with its unit (read by reports and plots)."""

    name: str
    unit: str
    label: str
    size: int = 1


@dataclass
class SwimmerModel:
    """The symbolic model of one topology, with its CasADi functions.

    Attributes
    ----------
    rhs : casadi.Function
        ``rhs(x, p) -> dx``, x of shape (n_states,), p of shape (layout.size,).
    outputs : casadi.Function
        ``outputs(x, p) -> y``; rows named by :attr:`output_info`.
    driven_rhs, driven_outputs : casadi.Function
        The same for the body alone under a prescribed joint motion:
        ``(q, dq, phi, dphi, ddphi, p) -> dx_body`` (shape (6,)) and ``-> y``.
    inverse : casadi.Function
        ``inverse(s, ds, ddphi, p) -> (ddq, tau_generalised)`` for prescribed joints.
    forward_full : casadi.Function
        ``forward_full(s, ds, tau_generalised, p) -> dds``: all coordinates free, joints driven
        by torques (the independent path that checks the inverse dynamics).
    terms : casadi.Function
        ``terms(s, ds, p) -> (M, rest)``: the mass matrix (body and added) and
        rest = Q - b - dV/ds, so that M dds = rest + (0, tau). Along a prescribed motion,
        rest - M dds is the generalised force the fluid exerts beyond the body's own inertia
        (its mean over a period is the mean fluid force: a towed body, MODEL.md section 8).
    """

    topology: Topology
    layout: Layout = field(init=False)
    rhs: ca.Function = field(init=False)
    outputs: ca.Function = field(init=False)
    inverse: ca.Function = field(init=False)
    forward_full: ca.Function = field(init=False)
    energy: ca.Function = field(init=False)
    terms: ca.Function = field(init=False)
    driven_rhs: ca.Function = field(init=False)
    driven_outputs: ca.Function = field(init=False)
    geometry: ca.Function = field(init=False)
    output_info: tuple[Output, ...] = field(init=False)

    def __post_init__(self) -> None:
        top = self.topology
        nb, nj = top.n_body, top.n_joints
        self.layout = model_layout(top)
        p = ca.SX.sym("p", self.layout.size)
        P = self.layout.split(p)

        s = ca.SX.sym("s", 3 + nj)
        ds = ca.SX.sym("ds", 3 + nj)
        links = chain(s, P, nb, top.has_fins, P["angle_of_attack"])
        general = top.generalised_hydrodynamics
        coefficients = link_coefficients(P, nb, top.has_fins) if general else None

        # ---- kinetic and potential energy
        # Every link's velocities from one forward sweep over the shared chain: a jtimes per
        # link would traverse the chain up to that link again (O(n^2) operations).
        kinematics = ca.vertcat(*[ca.vertcat(link.com, link.angle, link.centroid)
                                  for link in links])
        rates = ca.jtimes(kinematics, s, ds)
        v_com = [rates[5 * i: 5 * i + 2] for i in range(len(links))]
        omega = [rates[5 * i + 2] for i in range(len(links))]
        v_centroid = [rates[5 * i + 3: 5 * i + 5] for i in range(len(links))]
        T = 0
        T_added, added_masses = 0, []     # strip-theory added mass (for its Morison form)
        for i, (link, v, w, v_c) in enumerate(zip(links, v_com, omega, v_centroid)):
            T += 0.5 * link.mass * ca.dot(v, v) + 0.5 * link.inertia * w * w
            strip = P["rho"] * math.pi * (link.span / 2) ** 2 * link.length
            if link.kind == "fin":
                strip = strip * P["fin_count"]
            v_n = ca.dot(v_c, n(link.angle))
            T += 0.5 * P["added_mass"] * strip * v_n * v_n
            if general:
                T += 0.5 * coefficients[i].added_inertia * w * w
                T_added += 0.5 * P["added_mass"] * strip * v_n * v_n
                added_masses.append(P["added_mass"] * strip)

        weight = sum(link.mass * link.com[1] for link in links)
        head = links[0]
        up = -n(head.angle)
        buoy = sum(link.mass * link.com[1] for link in links[1:])
        buoy += head.mass * (head.com[1] + P["buoyancy_head_offset"] * up[1])
        V = P["g"] * (weight - P["buoyancy_ratio"] * buoy)
        dV = ca.gradient(V, s)

        # ---- hydrodynamic forces, generalised by virtual work
        # Q = sum_i J_i' F_i with v_i = J_i ds is the gradient in ds of the virtual power
        # sum_i F_i . v_i with the forces held fixed: one reverse sweep, not a Jacobian per
        # link. The forces are held fixed as symbols and substituted afterwards.
        water = ca.vertcat(P["current"], 0)
        forces, held, power, fin_pitch = [], [], 0, 0
        for i, (link, v_c) in enumerate(zip(links, v_centroid)):
            velocity = v_c - water
            F = link_force(link, velocity, P)
            if general:
                F = F + generalised_link_force(link, velocity, coefficients[i], P["eps"])
            F_held = ca.SX.sym(f"F_{i}", 2)
            forces.append(F)
            held.append(F_held)
            power += ca.dot(F_held, v_c)
            if link.kind == "fin":   # eq. (5) leaves the fins' moment out of M_Theta
                fin_pitch += ca.dot(F_held, ca.jacobian(v_c, ds)[:, 2])
        Q_held = ca.gradient(power, ds)
        Q_held[2] = Q_held[2] - (1 - P["fin_moment"]) * fin_pitch
        Q = ca.substitute(Q_held, ca.vertcat(*held), ca.vertcat(*forces))
        F_total = sum(forces)
        drag_power = -sum(ca.dot(F, v_c - water) for F, v_c in zip(forces, v_centroid))
        if general:
            Q_general, F_tail = self._generalised_terms(s, ds, P, links, coefficients,
                                                        T_added, added_masses, water)
            Q += Q_general
            F_total = F_total + F_tail
            drag_power -= ca.dot(Q_general, ds)

        # ---- Lagrange's equations: M dds + b + dV/ds - Q = (0, tau)
        # The Euler-Lagrange operator d/dt dT/dds - dT/ds (= M dds + b, linear in dds) by one
        # reverse and one forward sweep over T; forming M = hessian(T, ds) and b from it costs
        # O(n^3) operations for n links, this O(n).
        dds = ca.SX.sym("dds", 3 + nj)
        lagrange = (ca.jtimes(ca.gradient(T, ds), ca.vertcat(s, ds), ca.vertcat(ds, dds))
                    - ca.gradient(T, s))
        residual = lagrange + dV - Q                          # = (0, tau) along a motion
        iq, ip = slice(0, 3), slice(3, 3 + nj)
        ddphi = ca.SX.sym("ddphi", nj)
        ddq_sym = ca.SX.sym("ddq", 3)
        res = ca.substitute(residual, dds, ca.vertcat(ddq_sym, ddphi))
        A = ca.jacobian(res, ddq_sym)                         # (M_qq; M_phiq): no ddq in it
        r0 = ca.substitute(res, ddq_sym, ca.DM.zeros(3))
        ddq = ca.solve(A[iq, :], -r0[iq])
        tau = r0[ip] + ca.mtimes(A[ip, :], ddq)
        self.inverse = ca.Function("inverse", [s, ds, ddphi, p], [ddq, tau],
                                   ["s", "ds", "ddphi", "p"], ["ddq", "tau"], {"cse": True})
        # Full dynamics: every coordinate free, joints driven by torques. The mass matrix is
        # factorised numerically (LAPACK QR with pivoting), not by symbolic elimination.
        M = ca.jacobian(residual, dds)
        rest = -ca.substitute(residual, dds, ca.DM.zeros(3 + nj))
        terms = ca.Function("terms", [s, ds, p], [M, rest], ["s", "ds", "p"], ["M", "rest"])
        self.terms = terms
        sm, dsm, pm = ca.MX.sym("s", 3 + nj), ca.MX.sym("ds", 3 + nj), ca.MX.sym("p", p.numel())
        tau_in = ca.MX.sym("tau", nj)
        M_m, rest_m = terms(sm, dsm, pm)
        dds_m = ca.solve(M_m, rest_m + ca.vertcat(ca.MX.zeros(3), tau_in), "lapackqr")
        self.forward_full = ca.Function("forward_full", [sm, dsm, tau_in, pm], [dds_m],
                                        ["s", "ds", "tau", "p"], ["dds"])

        com = sum(link.mass * link.com for link in links) / sum(link.mass for link in links)
        ang = 0
        for link, v, w in zip(links, v_com, omega):
            ang += link.mass * (link.com[0] * v[1] - link.com[1] * v[0])
            ang += link.inertia * w
        self.energy = ca.Function("energy", [s, ds, p], [T, V, drag_power, com, ang],
                                  ["s", "ds", "p"],
                                  ["kinetic", "potential", "drag_power", "com", "ang_mom"])

        # ---- compose with the CPG: x = (q, dq, x_cpg)
        n_cpg = cpg_mod.n_states(nj)
        x = ca.SX.sym("x", 6 + n_cpg)
        q, dq, xc = x[0:3], x[3:6], x[6:]
        G = gait_layout(top).split(p[: gait_layout(top).size])
        fc = cpg_mod.cpg_rhs(xc, G, nb, top.has_fins)
        phi = cpg_mod.joint_angles(xc, nj)
        dphi = ca.jtimes(phi, xc, fc)
        ddphi_x = ca.jtimes(dphi, xc, fc)
        sx = ca.vertcat(q, phi)

        # ---- the body driven by any prescribed joint motion (phi, dphi, ddphi)
        qj, dqj = ca.SX.sym("q", 3), ca.SX.sym("dq", 3)
        phj, dphj, ddphj = (ca.SX.sym(name, nj) for name in ("phi", "dphi", "ddphi"))
        sj, dsj = ca.vertcat(qj, phj), ca.vertcat(dqj, dphj)
        ddq_j, tau_j = self.inverse(sj, dsj, ddphj, p)
        driven_in = [qj, dqj, phj, dphj, ddphj, p]
        driven_names = ["q", "dq", "phi", "dphi", "ddphi", "p"]
        self.driven_rhs = ca.Function("driven_rhs", driven_in, [ca.vertcat(dqj, ddq_j)],
                                      driven_names, ["dx_body"])

        # Servo torque: the fins' generalised torque is shared by their servos.
        per_servo = tau_j / servos_per_joint(top, P)
        F_fun = ca.Function("F", [s, ds, p], [F_total, Q[2]])
        F_x, M_x = F_fun(sj, dsj, p)
        T_x, V_x, D_x, com_x, ang_x = self.energy(sj, dsj, p)
        joint_power = tau_j * dphj
        info = [Output("X", "m", "$X$"), Output("Z", "m", "$Z$"),
                Output("Theta", "rad", r"$\Theta$"), Output("dX", "m/s", r"$\dot X$"),
                Output("dZ", "m/s", r"$\dot Z$"), Output("dTheta", "rad/s", r"$\dot\Theta$"),
                Output("phi", "rad", r"$\varphi$", nj), Output("dphi", "rad/s", r"$\dot\varphi$", nj),
                Output("ddphi", "rad/s^2", r"$\ddot\varphi$", nj),
                Output("F_X", "N", "$F_X$"), Output("F_Z", "N", "$F_Z$"),
                Output("M_Theta", "N*m", r"$M_\Theta$"),
                Output("tau", "N*m", r"$\tau$ (per servo)", nj),
                Output("joint_power", "W", r"$\tau\dot\varphi$ (per joint)", nj),
                Output("drag_power", "W", "dissipated drag power"),
                Output("kinetic_energy", "J", "$T$"), Output("potential_energy", "J", "$V$"),
                Output("com", "m", "centre of mass", 2),
                Output("angular_momentum", "kg*m^2/s", "$L$")]
        values = [qj, dqj, phj, dphj, ddphj, F_x[0], F_x[1], M_x, per_servo, joint_power,
                  D_x, T_x, V_x, com_x, ang_x]
        self.output_info = tuple(info)
        self.driven_outputs = ca.Function("driven_outputs", driven_in, [ca.vertcat(*values)],
                                          driven_names, ["y"])

        # ---- the body driven by its CPG: x = (q, dq, x_cpg), an autonomous ODE
        joint_motion = [q, dq, phi, dphi, ddphi_x, p]
        self.rhs = ca.Function("rhs", [x, p], [ca.vertcat(self.driven_rhs(*joint_motion), fc)],
                               ["x", "p"], ["dx"])
        self.outputs = ca.Function("outputs", [x, p], [self.driven_outputs(*joint_motion)],
                                   ["x", "p"], ["y"])

        # ---- geometry for drawing: joints, fin root and tip, head tip
        pts = [ca.vertcat(s[0], s[1]) + P["head_length"] * e(links[0].angle)]
        joint, theta = ca.vertcat(s[0], s[1]), s[2]
        pts.append(joint)
        for k in range(nb):
            if k >= 1:
                theta = theta + s[3 + k]
            joint = joint - P["body_length"][k] * e(theta)
            pts.append(joint)
        if top.has_fins:
            beta = links[-1].angle
            root = ca.vertcat(s[0], s[1]) + P["fin_hinge"] * e(links[0].angle)
            pts += [root, root - P["fin_length"] * e(beta)]
        points = ca.substitute(ca.horzcat(*pts), s, sx)
        self.geometry = ca.Function("geometry", [x, p], [points], ["x", "p"], ["points"])

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _generalised_terms(s, ds, P, links, coefficients, T_added, added_masses, water):
        """The generalised forces of MODEL.md section 8 beyond the links' drag.

        - the fluid moment on every link, by virtual work through its angle;
        - Lighthill's reaction at the trailing edge of the last body link;
        - the Morison form of the added mass (Kelasidi et al. 2015, eq. (6)): the link force
          -m_a n (n . a - dtheta e . V_c). Its acceleration part is the strip-theory mass
          matrix already in M; replacing the Lagrangian velocity terms b_a of the added mass
          by the Morison ones adds Q = b_a - sum J^T m_a n (n . dJ ds - dtheta e . V_c).

        Returns
        -------
        (casadi.SX, casadi.SX)
            The generalised force, shape (3 + n_joints,), and the tail force, shape (2,).
        """
        Q = ca.SX.zeros(s.numel())
        for link, c in zip(links, coefficients):
            rate = ca.jtimes(link.angle, s, ds)
            Q_i = ca.gradient(link.angle, s) * fluid_moment(rate, c, P["eps"])
            if link.kind == "fin":   # eq. (5) leaves the fins' moment out of M_Theta
                Q_i[2] = P["fin_moment"] * Q_i[2]
            Q += Q_i
        # the trailing edge: the end of the last body link
        k = P["body_length"].numel() - 1         # the last body link is links[k + 1]
        last = links[k + 1]
        tip = last.centroid + (P["body_centroid"][k] - P["body_length"][k]) * e(last.angle)
        per_length = added_masses[k + 1] / P["body_length"][k]
        F_tail = P["tail_reaction"] * tail_reaction(ca.jtimes(tip, s, ds) - water, last.angle,
                                                    per_length)
        Q += ca.mtimes(ca.jacobian(tip, s).T, F_tail)
        # Morison form of the added mass
        b_added = ca.jtimes(ca.gradient(T_added, ds), s, ds) - ca.gradient(T_added, s)
        morison = 0
        for link, m_a in zip(links, added_masses):
            normal = n(link.angle)
            velocity = ca.jtimes(link.centroid, s, ds)
            centripetal = ca.jtimes(velocity, s, ds)       # the acceleration at dds = 0
            rate = ca.jtimes(link.angle, s, ds)
            along_current = ca.dot(e(link.angle), water)
            morison -= ca.mtimes(ca.jacobian(link.centroid, s).T, m_a * normal) * (
                ca.dot(normal, centripetal) - rate * along_current)
        Q += P["morison_added_mass"] * (b_added + morison)
        return Q, F_tail

    @property
    def n_states(self) -> int:
        return 6 + cpg_mod.n_states(self.topology.n_joints)

    def output_slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for item in self.output_info:
            out[item.name] = slice(start, start + item.size)
            start += item.size
        return out


def servos_per_joint(topology: Topology, P: dict):
    """How many servos share each joint's generalised torque, shape (n_joints,): one per body
    joint, the fins' ``fin_count`` (an entry of the split parameters P) for the fins' joint.
    The ``tau`` output (per servo) is the generalised torque divided by it."""
    ones = ca.DM.ones(topology.n_body)
    return ca.vertcat(ones, P["fin_count"]) if topology.has_fins else ones


@lru_cache(maxsize=8)
def build_model(topology: Topology) -> SwimmerModel:
    """The model of one topology, built once per process."""
    return SwimmerModel(topology)
