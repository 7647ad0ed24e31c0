"""IPOPT options measured on the limits' refinement's first re-solve from an optimum's point alone.

    python benchmarks/resolve_options.py 16 '{}' '{"mu_init": 1e-4}' \
        '{"mu_init": 1e-4, "bound_mult_init_method": "mu-based"}' --first first16.npz

On the robot of benchmarks/bench_coldstart.py with n posterior links (4: the shipped one; u:
the shipped one with servos of 1.3 N*m and 6.0 rad/s and a head of 2.9 kg) and
problems/max_speed.yaml: the first solve (saved to ``--first``, or re-read from it: IPOPT
re-converges there from its point and multipliers), the back-off the refinement's first
re-solve asks (gaitopt.optimize.driver.refine_limits, its start check included above
EARLY_START_CHECK_ABOVE CPG parameters), then that re-solve from the first optimum's point
alone (no multipliers) under each JSON set of IPOPT options, added to gaitopt's own as in
benchmarks/ipopt_options.py (``{}``: IPOPT's default barrier 0.1, what gaitopt used before
nlp.RESTART_MU). Printed per set: status, iterations, CPU seconds, the optimum's speed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_coldstart import problem_raw  # noqa: E402
from ipopt_options import added_options  # noqa: E402
from gaitopt.optimize import driver  # noqa: E402
from gaitopt.optimize.nlp import Multipliers  # noqa: E402
from gaitopt.problem import problem_from_dict  # noqa: E402

UNSHIPPED = {"servos": {"stall_torque": 1.3, "no_load_speed": 6.0}, "head": {"mass": 2.9}}


class Captured(Exception):
    """Raised in place of the refinement's first re-solve, with its back-off."""


def first_backoff(nlp, sol, x_rest, names) -> dict[str, float]:
    """The back-off of the refinement's first re-solve from ``sol`` (the re-solve not run)."""
    def capture(nlp_, sol_, backoff, warm=True):
        raise Captured(backoff)

    plain, driver.resolve_backed_off = driver.resolve_backed_off, capture
    try:
        driver.refine_limits(nlp, sol, x_rest, names, lambda text: None,
                             start_check=nlp.tl.size > driver.EARLY_START_CHECK_ABOVE)
    except Captured as got:
        return got.args[0]
    finally:
        driver.resolve_backed_off = plain
    return {}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("links", help="posterior links (4: the shipped robot), or u")
    parser.add_argument("options", nargs="*", default=["{}"])
    parser.add_argument("--first", type=Path, default=None,
                        help="the first solve's npz (written if missing)")
    args = parser.parse_args()
    raw = problem_raw("max_speed.yaml", None if args.links in ("4", "u") else int(args.links))
    if args.links == "u":
        raw["robot_overrides"] = UNSHIPPED
    problem = problem_from_dict(raw, f"max_speed ({args.links})", ROOT / "problems")
    nlp, x_rest = driver.build_nlp(problem)
    if args.first is not None and args.first.exists():
        d = np.load(args.first)
        sol = nlp.solve(d["w"], multipliers=Multipliers(d["lam_g"], d["lam_x"]))
    else:
        sol = nlp.solve(driver.initial_guess(nlp, x_rest, driver.GUESS_CYCLES))
        print(json.dumps({"first_solve_iterations": sol.iterations,
                          "speed": sol.metrics["speed"]}), flush=True)
        if args.first is not None:
            np.savez(args.first, w=sol.w, lam_g=sol.multipliers.lam_g,
                     lam_x=sol.multipliers.lam_x, iterations=sol.iterations)
    backoff = first_backoff(nlp, sol, x_rest, tuple(problem.robot.joint_names()))
    print(json.dumps({"backoff": backoff}), flush=True)
    for spec in args.options:
        extra = json.loads(spec)
        nlp._solvers.clear()                   # each set builds its own solver
        try:
            with added_options(extra):
                cpu = time.process_time()
                new = nlp.solve(sol.w, backoff=backoff)
                cpu = time.process_time() - cpu
        finally:
            nlp._solvers.clear()
        print(json.dumps({"options": extra, "status": new.status, "iterations": new.iterations,
                          "cpu_s": round(cpu, 2), "speed": new.metrics["speed"]}), flush=True)


if __name__ == "__main__":
    main()
