"""Periodic max-speed NLP: build and solve times against K, a plain Opti baseline and CMA-ES.

    python benchmarks/bench_optimize.py [--ks 20 40 80 160] [--cma-evals 1500]

All in one run, on problems/max_speed.yaml:

1. gaitopt's transcription (multiple shooting, lifted parameters, compiled per-interval
   derivatives) for each K: build time (warm compile cache; the one-off gcc time is printed
   separately), solve time, iterations, speed, under the problem's limit model (the servo
   envelope). For K = 40 also the refinement of the limits between the nodes
   (``gaitopt.optimize.driver.refine_limits``: the fine grid's check and the warm re-solves
   it asks for), timed apart and added to the K = 40 total. Also K = 40 with CasADi's
   automatic derivatives (no compiled code) to separate the levers.
2. Baseline: the same problem written plainly with ``casadi.Opti`` (one call of the same
   interval function per interval, global parameters, automatic derivatives), K = 40.
3. CMA-ES (the ``cma`` package) over the same parameter vector, each candidate simulated from
   rest by CVODES for 20 cycles, the NLP's limit model (the envelope) on the last 3 as
   penalties (a candidate counts as feasible within the verification's 1e-3); its best
   speed and time against the refined NLP's, at ``--cma-evals`` simulations (1500).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gaitopt.metrics import servo_usage  # noqa: E402
from gaitopt.model.dynamics import build_model  # noqa: E402
from gaitopt.model.parameters import Topology  # noqa: E402
from gaitopt.optimize.driver import build_nlp, initial_guess, refine_limits  # noqa: E402
from gaitopt.optimize.nlp import GaitNLP  # noqa: E402
from gaitopt.optimize.transcription import model_parameters  # noqa: E402
from gaitopt.problem import load_problem, problem_from_dict  # noqa: E402
from gaitopt.simulate import Simulator, initial_state, parameter_vector  # noqa: E402


def problem_with(K: int, derivatives: str = "compiled"):
    import yaml

    raw = yaml.safe_load((ROOT / "problems" / "max_speed.yaml").read_text())
    raw["optimize"]["transcription"]["intervals"] = K
    raw["optimize"]["solver"] = {"derivatives": derivatives}
    return problem_from_dict(raw, f"max_speed (K={K})", ROOT / "problems")


def solve_gaitopt(K: int, derivatives: str = "compiled"):
    c0 = time.process_time()
    nlp, x_rest = build_nlp(problem_with(K, derivatives))
    cpu_build = time.process_time() - c0
    w0 = initial_guess(nlp, x_rest, 20)
    c0 = time.process_time()
    sol = nlp.solve(w0)
    CPU[K, derivatives] = (cpu_build, time.process_time() - c0)
    return sol, nlp, w0, x_rest


# CPU time of this process [s] per (K, derivatives): (building the NLP, solving it). On a
# shared machine the wall times above it grow with the other processes' load, these do not.
CPU: dict[tuple[int, str], tuple[float, float]] = {}


def refinement(nlp: GaitNLP, sol, x_rest: np.ndarray):
    """The optimiser's refinement of the limits between the nodes after ``sol``: the refined
    solution, its steps, the wall time and the time in IPOPT of its re-solves."""
    names = tuple(load_problem(ROOT / "problems" / "max_speed.yaml").robot.joint_names())
    t0, c0 = time.perf_counter(), time.process_time()
    refined, steps, _ = refine_limits(nlp, sol, x_rest, names, lambda text: None)
    wall = time.perf_counter() - t0
    CPU["refinement"] = (0.0, time.process_time() - c0)
    return refined, steps, wall, sum(step["solve_time_s"] for step in steps)


def solve_opti(K: int, nlp: GaitNLP, w0: np.ndarray) -> tuple[float, float, int, float]:
    """The same NLP written plainly with Opti: global theta, no lifting, automatic AD."""
    t0 = time.perf_counter()
    opti = ca.Opti()
    nth, nx = nlp.tl.size, nlp.n_x
    theta = opti.variable(nth)
    X = opti.variable(nx, K + 1)
    lo, hi = nlp.bounds()
    th0, X0 = nlp.unpack(w0)
    opti.subject_to(opti.bounded(lo[:nth], theta, hi[:nth]))
    nj = nlp.model.topology.n_joints
    lim = nlp.limits
    substeps = nlp.interval.size2_out(3)
    for k in range(K):
        Y = nlp.node(ca.vertcat(X[:, k], theta), ca.DM([k / K, 1 / K]))
        opti.subject_to(Y[:nx] == X[:, k + 1])
        path = ca.reshape(Y[nx + 2:], -1, substeps)
        for q, limit in enumerate((lim.torque, lim.joint_speed, lim.joint_angle)):
            block = path[q * nj:(q + 1) * nj, :]
            opti.subject_to(opti.bounded(-limit, block, limit))
        if lim.model == "envelope":        # the servo's torque-speed line, as the NLP
            envelope = path[:nj, :] / lim.torque + path[nj:2 * nj, :] / lim.joint_speed
            opti.subject_to(opti.bounded(-1, envelope, 1))
    opti.subject_to(X[0:2, 0] == 0)
    opti.subject_to(X[[1, 3, 4, 5], K] == X[[1, 3, 4, 5], 0])
    speed = X[0, K] * theta[0]
    opti.minimize(-speed)
    opti.set_initial(theta, th0)
    opti.set_initial(X, X0)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-8})
    sol = opti.solve()
    total = time.perf_counter() - t0
    return total, float(sol.value(speed)), int(sol.stats()["iter_count"]), total


def cma_baseline(nlp: GaitNLP, x_rest: np.ndarray, evals: int, seed: int = 1):
    import cma

    model, p_ref = nlp.model, nlp.p_ref
    lo, hi = nlp.bounds()
    nth = nlp.tl.size
    free = [i for i in range(nth) if lo[i] < hi[i]]
    th0 = nlp.theta_from_p(p_ref)
    sim = Simulator(model, "cvodes", rtol=1e-6, atol=1e-8)
    lim = nlp.limits

    def evaluate(z):
        theta = th0.copy()
        theta[free] = z
        nu = theta[0]
        p = np.asarray(model_parameters(model, theta, p_ref)).ravel()
        n_per = 32
        cycles = 20
        try:
            traj = sim.run(x_rest, p, 1 / (nu * n_per), cycles * n_per, chunk=cycles * n_per)
        except Exception:
            return 1e3, 0.0
        from gaitopt.simulate import evaluate_outputs
        last = traj[:-2, -(3 * n_per + 1):]
        y = evaluate_outputs(model, last, p)
        speed = math.hypot(last[0, -1] - last[0, 0], last[1, -1] - last[1, 0]) * nu / 3
        excess = (max(0, servo_usage(y["tau"], y["dphi"], lim.torque, lim.joint_speed,
                                     lim.model) - 1)           # the NLP's limit model
                  + max(0, np.max(np.abs(y["phi"])) / lim.joint_angle - 1))
        return -speed + 10.0 * excess, speed if excess <= 1e-3 else 0.0

    t0 = time.perf_counter()
    es = cma.CMAEvolutionStrategy(np.clip(th0[free], lo[free], hi[free]), 0.2,
                                  {"bounds": [list(lo[free]), list(hi[free])], "seed": seed,
                                   "verbose": -9, "maxfevals": evals})
    best = 0.0
    n = 0
    while not es.stop():
        xs = es.ask()
        vals = []
        for z in xs:
            f, feasible_speed = evaluate(np.asarray(z))
            best = max(best, feasible_speed)
            vals.append(f)
            n += 1
        es.tell(xs, vals)
    return best, time.perf_counter() - t0, n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ks", type=int, nargs="+", default=[20, 40, 80, 160])
    parser.add_argument("--cma-evals", type=int, default=1500)
    args = parser.parse_args()

    print(f"load average at the start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores "
          "(wall times grow with it; the CPU times printed for K = 40 do not)")
    t0 = time.perf_counter()
    solve_gaitopt(20)                         # warms the compile cache (gcc, once)
    warm = time.perf_counter() - t0
    print(f"one-off: compiling the per-interval derivatives (or loading them from the cache) "
          f"and a first solve: {warm:.1f} s")
    print(f"{'transcription':44s} {'K':>4s} {'build [s]':>10s} {'solve [s]':>10s} "
          f"{'iter':>5s} {'speed [m/s]':>12s}")
    rows, solved = {}, {}
    for K in args.ks:
        sol, nlp, w0, x_rest = solve_gaitopt(K)
        rows[K], solved[K] = sol, (nlp, x_rest)
        print(f"{'gaitopt (lifted, compiled derivatives)':44s} {K:4d} {sol.build_time:10.2f} "
              f"{sol.solve_time:10.2f} {sol.iterations:5d} {sol.metrics['speed']:12.5f}")
    sol_auto, nlp40, w40, _ = solve_gaitopt(40, "automatic")
    print(f"{'gaitopt (lifted, CasADi automatic AD)':44s} {40:4d} {sol_auto.build_time:10.2f} "
          f"{sol_auto.solve_time:10.2f} {sol_auto.iterations:5d} "
          f"{sol_auto.metrics['speed']:12.5f}")
    total, speed_opti, it_opti, _ = solve_opti(40, nlp40, w40)
    print(f"{'plain casadi.Opti (same interval function)':44s} {40:4d} {'(total)':>10s} "
          f"{total:10.2f} {it_opti:5d} {speed_opti:12.5f}")
    if 40 in rows:
        nlp_40, x_rest_40 = solved[40]
        refined, steps, wall, resolve = refinement(nlp_40, rows[40], x_rest_40)
        ours = rows[40].build_time + rows[40].solve_time + resolve
        print(f"K = 40 refinement of the limits between the nodes: {len(steps)} re-solve(s) "
              f"{resolve:.2f} s in IPOPT, {wall - resolve:.2f} s checking the fine grid; "
              f"speed {rows[40].metrics['speed']:.5f} -> {refined.metrics['speed']:.5f} m/s")
        print(f"K = 40 built + solved, re-solves included: {ours:.2f} s (target <= 2 s); "
              f"Opti baseline {total:.2f} s: {total / ours:.1f}x faster")
        (cb, cs), (_, cr) = CPU[40, "compiled"], CPU["refinement"]
        print(f"K = 40 CPU time of this process: build {cb:.2f} s + solve {cs:.2f} s = "
              f"{cb + cs:.2f} s; the refinement (fine-grid checks and re-solves) {cr:.2f} s; "
              f"load average now {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    ks = sorted(rows)
    if len(ks) > 1:
        per = [(rows[k].build_time + rows[k].solve_time) / k for k in ks]
        print("cost per interval [ms]: " + ", ".join(f"K={k}: {1e3 * c:.1f}"
                                                    for k, c in zip(ks, per))
              + " (linear growth means a flat row)")

    problem = load_problem(ROOT / "problems" / "max_speed.yaml")
    model = build_model(Topology.of(problem.robot))
    x_rest = initial_state(problem, model, parameter_vector(problem, model))
    best, t_cma, n = cma_baseline(nlp40, x_rest, args.cma_evals)
    ref = refined if 40 in rows else sol_auto
    t_nlp = ours if 40 in rows else sol_auto.build_time + sol_auto.solve_time
    print(f"CMA-ES: best feasible speed {best:.5f} m/s after {n} simulations, {t_cma:.1f} s")
    print(f"NLP (K=40, refined): {ref.metrics['speed']:.5f} m/s in {t_nlp:.2f} s -> "
          f"{100 * (ref.metrics['speed'] / best - 1):+.2f} % vs CMA-ES in "
          f"{t_nlp / t_cma:.3f} of its time (target: >= -0.5 % in <= 0.1)")


if __name__ == "__main__":
    main()
