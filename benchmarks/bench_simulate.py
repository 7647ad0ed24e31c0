"""Real-time factor of the forward simulation, against a plain baseline, in one run.

    python benchmarks/bench_simulate.py [--duration 20] [--repeat 5]

gaitopt: CVODES (Adams, functional iteration) through CasADi on the right-hand side compiled
to C (cached), rtol 1e-8. Baseline: scipy's solve_ivp (RK45, rtol 1e-8) calling the same
CasADi right-hand side from Python. Also shown: CVODES on CasADi's virtual machine (no C
compiler), to separate the two levers. Each time is the best of --repeat runs (the machine is
shared: the minimum is the least disturbed measurement); the ratios are what matter.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gaitopt.model.dynamics import build_model  # noqa: E402
from gaitopt.model.parameters import Topology  # noqa: E402
from gaitopt.problem import load_problem  # noqa: E402
from gaitopt.simulate import Simulator, initial_state, parameter_vector, sample_grid  # noqa: E402

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "paper_fig5.yaml"


def best_of(repeat: int, fn) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    problem = load_problem(PROBLEM)
    model = build_model(Topology.of(problem.robot))
    p = parameter_vector(problem, model)
    x0 = initial_state(problem, model, p)
    dt, n = sample_grid(1.65, args.duration, 64)

    t0 = time.perf_counter()
    compiled = Simulator(model, "cvodes", rtol=1e-8, atol=1e-10, compile=True)
    build_compiled = time.perf_counter() - t0
    vm = Simulator(model, "cvodes", rtol=1e-8, atol=1e-10, compile=False)
    t_c, traj_c = best_of(args.repeat, lambda: compiled.run(x0, p, dt, n, chunk=n))
    t_v, traj_v = best_of(args.repeat, lambda: vm.run(x0, p, dt, n, chunk=n))

    from scipy.integrate import solve_ivp

    f = model.rhs
    calls = [0]

    def rhs(t, x):
        calls[0] += 1
        return np.asarray(f(x, p)).ravel()

    t_eval = np.arange(n + 1) * dt

    def baseline():
        calls[0] = 0
        return solve_ivp(rhs, (0, t_eval[-1]), x0, t_eval=t_eval, rtol=1e-8, atol=1e-10)

    t_b, sol = best_of(max(1, args.repeat // 2), baseline)
    speed = lambda X: (X[0, -1] - X[0, -1 - 3 * 64]) / (3 * 64 * dt)

    print(f"paper gait (problems/paper_fig5.yaml), {t_eval[-1]:.1f} s simulated, rtol 1e-8, "
          f"{os.cpu_count()} cores here, one used")
    print(f"{'method':48s} {'wall [s]':>9s} {'x real time':>12s} {'vs baseline':>12s}")
    rows = [("scipy solve_ivp RK45 -> CasADi rhs from Python (baseline)", t_b),
            ("CVODES on CasADi VM (no compiler)", t_v),
            ("CVODES on compiled rhs (gaitopt default)", t_c)]
    for name, t in rows:
        print(f"{name:48s} {t:9.3f} {t_eval[-1] / t:12.0f} {t_b / t:11.1f}x")
    print(f"baseline rhs calls: {calls[0]}; first compile + build of the simulator: "
          f"{build_compiled:.2f} s (cached on disk afterwards)")
    print(f"average forward speed, last 3 cycles: gaitopt {speed(traj_c) * 100:.4f} cm/s, "
          f"VM {speed(traj_v) * 100:.4f} cm/s, baseline {speed(sol.y) * 100:.4f} cm/s")
    target = 300
    verdict = "meets" if t_eval[-1] / t_c >= target else "MISSES"
    print(f"target >= {target}x real time: {verdict} ({t_eval[-1] / t_c:.0f}x)")


if __name__ == "__main__":
    main()
