"""IPOPT options measured on the periodic max-speed NLP of a robot of n posterior links.

    python benchmarks/ipopt_options.py 16 '{}' '{"bound_push": 1e-2, "bound_frac": 1e-2}' \
        '{"mu_strategy": "adaptive"}' '{"nlp_scaling_method": "none"}'

Each JSON argument is a set of IPOPT options added to (or replacing) gaitopt's own
(gaitopt.optimize.nlp.GaitNLP's solver); each is solved once, in this process, from the
same initial guess as ``gaitopt optimize`` (gaitopt.optimize.driver.initial_guess), on the
robot of benchmarks/bench_coldstart.py (n = 4: the shipped one) with problems/max_speed.yaml.
Printed per set: IPOPT's status, iterations, the solve's wall and CPU time, the optimum's
speed and objective, CasADi's CPU time per NLP function (``t_proc_nlp_hess_l`` the exact
Hessian, ``t_proc_nlp_jac_g`` the constraint Jacobian; the rest of the CPU time is IPOPT's
own work and MUMPS's), and the iterations that needed an inertia correction (IPOPT's
Hessian regularisation > 0) with the largest one.

The options are injected by wrapping ``casadi.nlpsol`` as gaitopt.optimize.nlp calls it (a
measurement only; gaitopt takes no free-form IPOPT options).
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from pathlib import Path
from typing import Iterator

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_coldstart import problem_raw  # noqa: E402
from gaitopt.optimize import nlp as nlp_module  # noqa: E402
from gaitopt.optimize.driver import GUESS_CYCLES, build_nlp, initial_guess  # noqa: E402
from gaitopt.problem import problem_from_dict  # noqa: E402


@contextlib.contextmanager
def added_options(extra: dict) -> Iterator[None]:
    """Within the block, every solver gaitopt.optimize.nlp builds has the IPOPT options
    ``extra`` added to (or replacing) its own: ``casadi.nlpsol`` wrapped as that module
    calls it, and restored after (a measurement only: gaitopt takes no free-form IPOPT
    options). A solver built before the block keeps its options."""
    plain = nlp_module.ca.nlpsol

    def nlpsol(name, plugin, prob, opts):
        return plain(name, plugin, prob, {**opts, **{f"ipopt.{k}": v for k, v in extra.items()}})

    nlp_module.ca.nlpsol = nlpsol
    try:
        yield
    finally:
        nlp_module.ca.nlpsol = plain


def solve_with(links: int, extra: dict) -> dict:
    problem = problem_from_dict(problem_raw("max_speed.yaml", None if links == 4 else links),
                                f"max_speed ({links} links)", ROOT / "problems")
    nlp, x_rest = build_nlp(problem)
    w0 = initial_guess(nlp, x_rest, GUESS_CYCLES)
    nlp.interval_derivatives()                     # compiled (or loaded) before the timing
    with added_options(extra):
        cpu = time.process_time()
        sol = nlp.solve(w0)
        cpu = time.process_time() - cpu
    stats = nlp.last_stats
    reg = np.asarray(stats.get("iterations", {}).get("regularization_size", []))
    return {"options": extra, "status": sol.status, "iterations": sol.iterations,
            "wall_s": round(sol.solve_time, 2), "cpu_s": round(cpu, 2),
            "speed": sol.metrics["speed"], "objective": sol.objective,
            "cpu_by_function_s": {k[7:]: round(v, 2) for k, v in stats.items()
                                  if k.startswith("t_proc_nlp")},
            "regularised_iterations": int(np.sum(reg > 0)),
            "largest_regularisation": float(reg.max()) if reg.size else None}


def main() -> None:
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    links = int(sys.argv[1])
    for spec in sys.argv[2:] or ["{}"]:
        print(json.dumps(solve_with(links, json.loads(spec))), flush=True)


if __name__ == "__main__":
    main()
