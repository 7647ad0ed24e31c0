"""Exact NLP derivatives assembled from compiled derivatives of one RK4 stage.

**The NLP.** The constraints g(w, Y) of :class:`~gaitopt.optimize.nlp.GaitNLP` are linear in the
interval outputs Y_k = G(z_k), z_k = P_k w, and the objective f(w) does not involve them.
Hence

    dg/dw     = g_w + g_Y blkdiag(dG/dz_k) P
    Hess L    = Hess_w (sigma f + lambda' g)  +  P' blkdiag(Hess_z (mu_k' G)(z_k)) P,
    mu        = g_Y' lambda   (per interval)

**One interval.** G is m = 4 S calls of one stage integrand, k_i = F(u_i), glued together by
the RK4 formulas (:func:`gaitopt.shooting.rk4_substeps`): the stage inputs
u_i = U_i(z, k_1..k_{i-1}) and the outputs Y = Phi(z, k_1..k_m) are cheap expressions (sums,
products with the step h(z)). With D_i = dk_i/dz and the total derivatives
dU_i = dU_i/dz + sum_{j<i} dU_i/dk_j D_j (forward), the adjoints
lambda_i = (dPhi/dk_i)' mu + sum_{j>i} (dU_j/dk_i)' ubar_j and ubar_i = J_F(u_i)' lambda_i
(reverse), the second-order chain rule reads

    dY/dz          = dPhi/dz + sum_i dPhi/dk_i D_i,        D_i = J_F(u_i) dU_i
    Hess_z(mu' G)  = W' Hess_(z,k)(mu' Phi + ubar' U) W  +  sum_i dU_i' H_F(u_i, lambda_i) dU_i

with W = (I; D_1; ..; D_m), H_F(u, lambda) = Hess_u(lambda' F)(u). Only J_F and H_F are compiled
to C (:mod:`gaitopt.codegen`): the stage is 4 S times smaller than the interval, its code does not
depend on the substeps, K or any value (the robot's parameters are inputs), so one compile
serves every problem of a robot *shape*. The glue's derivatives are small SX functions and the
assembly a small MX graph, both evaluated by CasADi's virtual machine.

**The stage Hessian.** H_F is most of the compile and of each IPOPT iteration, so it is built
from F's structure (:func:`stage_hessian`); it stays exact, only the order of operations
changes. Two steps, measured on the 8-link robot of ``benchmarks/bench_coldstart.py``
(CasADi's Hessian of F: 108.8k operations; this: 63.8k; 16 links 339.7k against 211.2k):

1. *The quadratures apart.* F's quadrature rows Q(Y) are functions of its path rows
   Y = (tau, dphi, M_Theta) (:func:`gaitopt.shooting.quadrature_integrands`, the joint power
   being the servos' count times tau times dphi). With F_0 = F without them,

       Hess_u(lambda' F) = Hess_u(lambda_0' F_0)  +  dY/du' Hess_Y(lambda_Q' Q) dY/du,
       lambda_0 = lambda's F_0 rows + dQ/dY' lambda_Q on the rows of Y,

   and dY/du are rows of J_F, which the assembly has: only H_F0 is compiled
   (:func:`quadrature_curvature` gives the rest). Inside the compiled Hessian the power
   tau_j dphi_j couples every dphi_j to every ddphi_k and leaves no structural zero, so that
   CasADi's colouring could not compress it (107k operations with them against 55.7k).
2. *Through the joint motion.* For the closed-form CPG, F_0(u) = B(v(u)) with B the body's
   integrand under a given joint motion, v = (the entries of u that B reads directly, phi,
   dphi, ddphi), and the motion v_J = C(u, psi) with psi_j each joint's phase, linear in u
   (psi = psi(u): the lags' cumulative sums and the fins' phase). With w = (u, psi) = L u,

       Hess_u(lambda' F_0) = L' (J_C' H_B J_C + Hess_w(g_B' C)) L,
       H_B = Hess_v(lambda' B),  g_B = grad_v(lambda' B),

   where H_B has structural zeros that CasADi's star colouring uses (B is linear in ddphi,
   and ddphi's coefficients depend on the positions only: no ddphi-ddphi and no
   velocity-ddphi block), and J_C is sparse (each joint's motion reads its own amplitude and
   phase, nu and t). For the integrated CPG, H_F0 is CasADi's Hessian of F_0.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..codegen import Request, missing
from ..model import cpg as cpg_mod
from ..model.dynamics import servos_per_joint
from ..shooting import (ClosedFormCPG, JointMotion, node_times, quadrature_integrands,
                        rk4_substeps, stage_integrand)
from .transcription import model_parameters, theta_layout

# Model entries that are switches (booleans of the robot file) rather than values: folded into
# the compiled stage functions (and so into their cache key), which removes the terms they
# switch off (strip-theory added mass off roughly halves the stage Hessian).
SWITCHES = ("added_mass", "fin_moment", "morison_added_mass", "tail_reaction")


STAGE_FLAGS = "-Og"

# How the stage Hessian is built from the stage function (:func:`stage_hessian`): part of its
# cache key, with the stage function's serialisation. Change it whenever that construction
# changes (the code changes with it while the stage function stays the same).
HESSIAN_FORM = "hessian: F without quadratures, through the closed-form joint motion (1)"


def staged_motion(nlp, q: ca.SX) -> tuple[JointMotion, ca.SX | None]:
    """The NLP's joint motion reading the robot's values from q = (p, eps) (only the
    :data:`SWITCHES` folded in, from the NLP's reference p), and the power smoothing eps
    (None without the quadratures)."""
    model = nlp.model
    fixed = ca.SX(q[:-1])
    for switch in SWITCHES:
        if switch in model.layout.names:
            sl = model.layout.slice(switch)
            fixed[sl] = ca.DM(nlp.p_ref[sl])
    staged = nlp.motion.with_parameters(lambda theta: model_parameters(model, theta, fixed))
    return staged, (q[-1] if nlp.spec.power_smoothing is not None else None)


def stage_symbols(nlp) -> tuple[ca.SX, ca.SX]:
    """The symbols u = (x, theta, t) and q = (p, eps) of the stage functions."""
    nu = nlp.motion.n_x + theta_layout(nlp.model).size + 1
    return ca.SX.sym("u", nu), ca.SX.sym("q", nlp.model.layout.size + 1)


def stage_function(nlp, name: str) -> ca.Function:
    """``F(u, q) -> (k, path)`` stacked in one output: one RK4 stage's integrand
    (:func:`gaitopt.shooting.stage_integrand`) at u = (x, theta, t), with q = (p, eps) the
    model parameter vector and the power smoothing as inputs, so that its compiled code serves
    every robot of this shape and motion (the cache key holds no values); only the
    :data:`SWITCHES` are folded in, from the NLP's reference p."""
    nx, nth = nlp.motion.n_x, theta_layout(nlp.model).size
    u, q = stage_symbols(nlp)
    staged, eps = staged_motion(nlp, q)
    k, path = stage_integrand(staged, u[:nx], u[nx:nx + nth], u[nx + nth],
                              nlp.shooting.path.names, eps)
    return ca.Function(name, [u, q], [ca.vertcat(k, path)], ["u", "q"], ["out"],
                       {"cse": True})


def stage_hessian(nlp, name: str) -> ca.Function:
    """``hess(u, q, lam) -> triu(Hess_u(lam' F_0(u, q)))``: F_0 is the stage function of
    :func:`stage_function` without the quadratures' rows (:func:`quadrature_curvature` adds
    their second-order part), through the closed-form joint motion by the chain rule (module
    docstring, "The stage Hessian"); for the integrated CPG, CasADi's Hessian of F_0 itself."""
    model, motion = nlp.model, nlp.motion
    top, layout = model.topology, theta_layout(model)
    nx, nth, nj = motion.n_x, layout.size, top.n_joints
    u, q = stage_symbols(nlp)
    nu = u.numel()
    x, theta, t = u[:nx], u[nx:nx + nth], u[nx + nth]
    staged, _ = staged_motion(nlp, q)
    names = nlp.shooting.path.names
    if not isinstance(motion, ClosedFormCPG):
        F0 = ca.Function("F0", [u, q], [ca.vertcat(*stage_integrand(staged, x, theta, t, names))],
                         {"cse": True})
        lam = ca.SX.sym("lam", F0.size1_out(0))
        return ca.Function(name, [u, q, lam],
                           [ca.triu(ca.hessian(ca.dot(lam, F0(u, q)), u)[0])])
    p = staged.parameters(theta)

    # B(u, v_J): F_0 with the joint motion v_J = (phi, dphi, ddphi) as symbols
    joints = [ca.SX.sym(kind, nj) for kind in ("phi", "dphi", "ddphi")]
    body = ca.Function("body", [u, q, *joints],
                       [ca.vertcat(*stage_integrand(staged.with_joint_motion(*joints), x, theta,
                                                    t, names))], {"cse": True})
    B = body(u, q, *joints)
    lam = ca.SX.sym("lam", B.numel())
    direct = [i for i in range(nu) if ca.depends_on(B, u[i])]
    v = ca.vertcat(u[direct], *joints)
    H_B, g_B = ca.hessian(ca.dot(lam, B), v)
    H_B = ca.triu2symm(ca.triu(H_B))      # (its lower triangle anew would double the cost)

    # C(u, psi) -> v: the joint motion with each joint's phase psi_j a coordinate of its own,
    # so that its Jacobian is sparse; the phases are linear in u: psi = psi(u), w = L u
    P = model.layout.split(p)
    psi_of_u = ca.vertcat(*cpg_mod.joint_phases(P["phase_lags"], P["fin_phase"], top.n_body,
                                                top.has_fins))
    psi = ca.SX.sym("psi", nj)
    C = ca.vertcat(u[direct], *staged.joint_motion(p, t, phases=psi))
    w = ca.vertcat(u, psi)
    phase_rows = [nx + i for name in ("phase_lags", "fin_phase")
                  for i in range(layout.slice(name).start, layout.slice(name).stop)]
    if any(ca.depends_on(C, u[i]) or i in direct for i in phase_rows):
        raise RuntimeError("internal: the stage reads the phase parameters beyond the phases")
    g_C = ca.SX.sym("g_C", C.numel())
    at_u = ca.Function("at_u", [u, q, psi, g_C], [C, ca.jacobian(C, w),
                                                    ca.hessian(ca.dot(g_C, C), w)[0]])
    H_v, g_v = ca.Function("body_hess", [u, q, lam, *joints], [H_B, g_B])(
        u, q, lam, *ca.vertsplit(at_u(u, q, psi_of_u, 0)[0][len(direct):], nj))
    _, J_C, H_C = at_u(u, q, psi_of_u, g_v)
    L = ca.DM(ca.evalf(ca.jacobian(ca.vertcat(u, psi_of_u), u)))
    H_u = ca.mtimes([L.T, ca.mtimes([J_C.T, H_v, J_C]) + H_C, L])
    return ca.Function(name, [u, q, lam], [ca.triu(H_u)])


def quadrature_rows(nlp) -> tuple[slice, list[int]]:
    """Where the stage function's output holds the quadratures' integrands, and the rows of
    what they are computed from: Y = (tau, dphi, M_Theta) of its path sample."""
    nx = nlp.motion.n_x
    path, start = nlp.shooting.path, nx + 2
    rows = [start + i for name in ("tau", "dphi", "M_Theta")
            for i in range(path.slice(name).start, path.slice(name).stop)]
    return slice(nx, nx + 2), rows


def quadrature_curvature(nlp) -> ca.Function:
    """``quad(Y, lam_Q, q) -> (dQ/dY' lam_Q, Hess_Y(lam_Q' Q), Q)``: the quadratures'
    integrands Q(Y) (:func:`gaitopt.shooting.quadrature_integrands`) as functions of the
    path's Y = (tau, dphi, M_Theta), the joint power being the servos' count times tau times
    dphi."""
    model = nlp.model
    nj = model.topology.n_joints
    Y, lam_Q = ca.SX.sym("Y", 2 * nj + 1), ca.SX.sym("lam_Q", 2)
    q = ca.SX.sym("q", model.layout.size + 1)
    servos = servos_per_joint(model.topology, model.layout.split(q[:-1]))
    Q = quadrature_integrands(servos * Y[:nj] * Y[nj:2 * nj], Y[2 * nj], q[-1])
    return ca.Function("quadrature_curvature", [Y, lam_Q, q],
                       [ca.gradient(ca.dot(lam_Q, Q), Y), ca.hessian(ca.dot(lam_Q, Q), Y)[0],
                        Q])


def stage_parameters(nlp) -> np.ndarray:
    """The q input of :func:`stage_function`: the NLP's reference p and its power smoothing."""
    eps = nlp.spec.power_smoothing
    return np.concatenate([nlp.p_ref, [0.0 if eps is None else eps]])


def stage_requests(nlp) -> list[Request]:
    """The compile requests of a GaitNLP's stage derivatives: ``jac(u, q) -> (F, dF/du)`` and
    ``hess(u, q, lam) -> triu(Hess_u(lam' F_0))`` (:func:`stage_hessian`), keyed by the
    serialised stage function (and the Hessian's by :data:`HESSIAN_FORM` too)."""
    F = stage_function(nlp, "gaitopt_stage")
    nu, nq, nk = F.size1_in(0), F.size1_in(1), F.size1_out(0)
    nk0 = nk - (2 if nlp.spec.power_smoothing is not None else 0)
    key = F.serialize()

    def make_jac() -> ca.Function:
        u, q = ca.SX.sym("u", nu), ca.SX.sym("q", nq)
        out = F(u, q)
        return ca.Function("gaitopt_stage_jac", [u, q], [out, ca.jacobian(out, u)])

    # No CasADi CSE on these two (the stage function itself is CSE'd): on the 8-link robot it
    # took 1.2 s (CasADi's Hessian of F, the form before HESSIAN_FORM 1) and 0.4 s (Jacobian)
    # against 0.02-0.03 s without (load 7.5), before gcc could start, to remove 6.7 % and
    # 2.7 % of their operations, which gcc removes as well
    # (split -Og build of the Hessian: 8.4-8.6 s of gcc without, 8.0-8.5 s with; 111 against
    # 111-118 us an evaluation; load 7-8). Only the uncompiled fallback runs the few more.
    # -Og: on the split stage Hessian (4 links) a quarter less gcc time than -O1, and code as
    # fast (measured 5.1-5.6 s against 7.2 s of gcc, 28-32 us against 32-35 us an evaluation)
    return [Request("gaitopt_stage_jac", key, make_jac,
                    (((nu, 1), (nq, 1)), ((nk, 1), (nk, nu))), flags=STAGE_FLAGS),
            Request("gaitopt_stage_hess", key + "\0" + HESSIAN_FORM,
                    lambda: stage_hessian(nlp, "gaitopt_stage_hess"),
                    (((nu, 1), (nq, 1), (nk0, 1)), ((nu, nu),)), flags=STAGE_FLAGS)]


def needs_compiling(nlp) -> bool:
    """Whether the stage derivatives of this NLP's robot shape still have to be compiled."""
    return bool(missing(stage_requests(nlp)))


def interval_derivatives(nlp, jac_F: ca.Function, hess_F: ca.Function
                         ) -> tuple[ca.Function, ca.Function]:
    """``jac(z, c) -> (Y, dY/dz)`` and ``hess(z, c, mu) -> Hess_z(mu' Y)`` of one interval,
    assembled from the stage derivatives of :func:`stage_requests` (module docstring: hess_F
    is H_F0, the quadratures' part is added here from the rows of D_i = J_F dU_i)."""
    q = ca.DM(stage_parameters(nlp))
    nx, nz = nlp.n_x, nlp.Z.size1()
    substeps = nlp.shooting.substeps
    quadratures = nlp.spec.power_smoothing is not None
    nk = jac_F.size1_out(0)
    nu = jac_F.size1_in(0)
    n_state = nx + 2 * quadratures                 # dx/dt (and the two quadratures)

    # ---- the glue, in SX, with every stage's output a free symbol
    zs, cs = ca.SX.sym("z", nz), ca.SX.sym("c", 2)
    ks = [ca.SX.sym(f"k{i}", nk) for i in range(4 * substeps)]
    inputs = []

    def symbolic_stage(x, theta, t):
        k = ks[len(inputs)]
        inputs.append(ca.vertcat(x, theta, t))
        return k[:n_state], k[n_state:]

    Zs = nlp.shooting.inputs.split(zs)
    t0, dt = node_times(nlp.motion, Zs["theta"], cs, nlp.periodic)
    outs = rk4_substeps(symbolic_stage, Zs["x"], Zs["theta"], t0, dt, substeps, quadratures)
    Ys = ca.vertcat(*[ca.vec(o) for o in outs])
    K = ca.vertcat(*ks)
    m, ny = len(ks), Ys.numel()
    U = ca.vertcat(*inputs)
    u_of = [ca.Function(f"u{i}", [zs, cs, K], [inputs[i]]) for i in range(m)]
    Y_of = ca.Function("Y", [zs, cs, K], [Ys])
    zk = ca.vertcat(zs, K)
    glue_jac = ca.Function("glue_jac", [zs, cs, K], [ca.jacobian(ca.vertcat(U, Ys), zk)],
                           {"cse": True})
    mu_s, ubar_s = ca.SX.sym("mu", ny), ca.SX.sym("ubar", U.numel())
    glue_hess = ca.Function("glue_hess", [zs, cs, K, mu_s, ubar_s],
                            [ca.hessian(ca.dot(mu_s, Ys) + ca.dot(ubar_s, U), zk)[0]],
                            {"cse": True})

    # ---- the values and the forward sweep, in MX through the compiled stage
    z, c, mu = ca.MX.sym("z", nz), ca.MX.sym("c", 2), ca.MX.sym("mu", ny)
    k_val, J = [], []
    zero_k = ca.MX.zeros(nk)
    for i in range(m):
        K_now = ca.vertcat(*k_val, *[zero_k] * (m - i))    # u_i reads only k_1..k_{i-1}
        out, J_i = jac_F(u_of[i](z, c, K_now), q)
        k_val.append(out)
        J.append(J_i)
    Kv = ca.vertcat(*k_val)
    Y = Y_of(z, c, Kv)
    GJ = glue_jac(z, c, Kv)
    rows_u = [slice(i * nu, (i + 1) * nu) for i in range(m)]
    rows_y = slice(m * nu, m * nu + ny)
    cols_z = slice(0, nz)
    cols_k = [slice(nz + j * nk, nz + (j + 1) * nk) for j in range(m)]
    dU, D = [], []
    for i in range(m):
        total = GJ[rows_u[i], cols_z]
        for j in range(i):
            total = total + ca.mtimes(GJ[rows_u[i], cols_k[j]], D[j])
        dU.append(total)
        D.append(ca.mtimes(J[i], total))
    dY = GJ[rows_y, cols_z]
    for j in range(m):
        dY = dY + ca.mtimes(GJ[rows_y, cols_k[j]], D[j])
    jac = ca.Function("interval_jac", [z, c], [Y, dY], ["z", "c"], ["Y", "dY_dz"])

    # ---- the reverse sweep and the second-order terms
    lam, ubar = [None] * m, [None] * m
    for i in reversed(range(m)):
        adj = ca.mtimes(GJ[rows_y, cols_k[i]].T, mu)
        for j in range(i + 1, m):
            adj = adj + ca.mtimes(GJ[rows_u[j], cols_k[i]].T, ubar[j])
        lam[i] = adj
        ubar[i] = ca.mtimes(J[i].T, adj)
    W = ca.vertcat(ca.DM.eye(nz), *D)
    H = ca.mtimes([W.T, glue_hess(z, c, Kv, mu, ca.vertcat(*ubar)), W])
    if quadratures:
        quad = quadrature_curvature(nlp)
        rows_q, rows_Y = quadrature_rows(nlp)
        others = [r for r in range(nk) if not rows_q.start <= r < rows_q.stop]
        # ybar into F_0's multipliers: F_0's rows are F's rows `others`
        scatter = ca.DM(ca.Sparsity.triplet(len(others), len(rows_Y),
                                            [others.index(r) for r in rows_Y],
                                            list(range(len(rows_Y)))), 1.0)
        # the invariant this rests on: F's quadrature rows are Q of its path rows Y (to
        # rounding: the per-servo torque times the servos' count is the joint's torque)
        probe = jac_F(np.random.default_rng(0).uniform(0.1, 1.0, nu), q)[0]
        Q_of_path = np.asarray(quad(probe[rows_Y], ca.DM.zeros(2), q)[2]).ravel()
        if not np.allclose(Q_of_path, np.asarray(probe[rows_q]).ravel(), rtol=1e-12, atol=0):
            raise RuntimeError("internal: the quadratures are not the functions of the path's "
                               "tau, dphi and M_Theta that the stage Hessian assumes")
    for i in range(m):
        lam_0 = lam[i]
        if quadratures:
            ybar, hess_Q, _ = quad(k_val[i][rows_Y], lam[i][rows_q], q)
            lam_0 = lam[i][others] + ca.mtimes(scatter, ybar)
            D_Y = D[i][rows_Y, :]
            H = H + ca.mtimes([D_Y.T, hess_Q, D_Y])
        upper = hess_F(u_of[i](z, c, Kv), q, lam_0)
        full = upper + upper.T - ca.diag(ca.diag(upper))
        H = H + ca.mtimes([dU[i].T, full, dU[i]])
    hess = ca.Function("interval_hess", [z, c, mu], [H], ["z", "c", "mu"], ["H"])
    return jac, hess


def nlp_derivatives(nlp, f: ca.MX) -> dict[str, ca.Function]:
    """The ``jac_g`` and ``hess_lag`` options of ``nlpsol`` for a GaitNLP and objective f."""
    K, w, Y = nlp.K, nlp.w, nlp.Y
    nz, ny = nlp.Z.size1(), nlp.n_y
    g = nlp.g_of(w, Y)
    g_Y = ca.jacobian(g, ca.vec(Y))
    if ca.depends_on(g_Y, ca.vertcat(w, ca.vec(Y))):
        raise RuntimeError("internal: the constraints are not linear in the interval outputs")
    if ca.depends_on(f, ca.vec(Y)):
        raise RuntimeError("internal: the objective depends on the interval outputs")
    g_Y = ca.DM(ca.evalf(g_Y))
    P = ca.DM(ca.evalf(ca.jacobian(ca.vec(nlp.Z), w)))          # selection: z = P w
    g_w = ca.jacobian(g, w)

    jac_f, hess_f = nlp.interval_derivatives()
    Yv, J_all = jac_f.map(K)(nlp.Z, nlp.C)
    blocks = ca.diagcat(*[J_all[:, k * nz:(k + 1) * nz] for k in range(K)])
    g_val = nlp.g_of(w, Yv)
    jac = ca.substitute(g_w, ca.vec(Y), ca.vec(Yv)) + ca.mtimes([g_Y, blocks, P])
    jac_g = ca.Function("jac_g", [w, ca.MX.sym("p", 0)], [g_val, jac], ["x", "p"],
                        ["g", "jac_g_x"])

    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    mu = ca.reshape(ca.mtimes(g_Y.T, lam_g), ny, K)
    H_all = hess_f.map(K)(nlp.Z, nlp.C, mu)
    h_blocks = ca.diagcat(*[H_all[:, k * nz:(k + 1) * nz] for k in range(K)])
    rest = ca.hessian(lam_f * f + ca.dot(lam_g, g), w)[0]       # Y enters linearly: no Y here
    if ca.depends_on(rest, ca.vec(Y)):
        raise RuntimeError("internal: second derivatives in the interval outputs")
    H = rest + ca.mtimes([P.T, h_blocks, P])
    hess_lag = ca.Function("hess_lag", [w, ca.MX.sym("p", 0), lam_f, lam_g], [ca.triu(H)],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return {"jac_g": jac_g, "hess_lag": hess_lag}
