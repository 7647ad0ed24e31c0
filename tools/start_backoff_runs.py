"""The start within limits of a long robot's max-speed optimum: back-off rounds, iterations, speed.

    python tools/start_backoff_runs.py [--links 16] [--first FILE.npz]

The robot of benchmarks/bench_coldstart.py with ``--links`` posterior links on
problems/max_speed.yaml: its first solve (saved to ``--first``, or read from it if it exists:
the 16-link solve takes minutes, and every scheme compared starts from the same one), then
what ``gaitopt optimize`` does after it: the refinement between the nodes (with the early
start check above EARLY_START_CHECK_ABOVE CPG parameters), the start within limits with its
back-offs (gaitopt.optimize.driver.start_within_limits_backed_off) and the verification.
Prints one JSON object: every re-solve's back-off and iterations, the runs from rest, the
speed, the start's peak servo use and whether it is verified (the README's table of the
16-link back-offs).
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
from gaitopt.optimize import driver, startup  # noqa: E402
from gaitopt.optimize.nlp import Multipliers  # noqa: E402
from gaitopt.optimize.verify import verify  # noqa: E402
from gaitopt.problem import problem_from_dict  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--links", type=int, default=16)
    parser.add_argument("--first", type=Path, default=None,
                        help="the first solve's npz (written if missing)")
    args = parser.parse_args()
    problem = problem_from_dict(problem_raw("max_speed.yaml", args.links),
                                f"max_speed ({args.links} links)", ROOT / "problems")
    nlp, x_rest = driver.build_nlp(problem)
    if args.first is not None and args.first.exists():
        d = np.load(args.first)
        sol = nlp.solve(d["w"], multipliers=Multipliers(d["lam_g"], d["lam_x"]))
        first_iterations = int(d["iterations"])
    else:
        sol = nlp.solve(driver.initial_guess(nlp, x_rest, driver.GUESS_CYCLES))
        first_iterations = sol.iterations
        if args.first is not None:
            np.savez(args.first, w=sol.w, lam_g=sol.multipliers.lam_g,
                     lam_x=sol.multipliers.lam_x, iterations=sol.iterations)
    names = tuple(problem.robot.joint_names())
    runs = {"n": 0}
    start_run = startup.start_run

    def counted(*a, **k):
        runs["n"] += 1
        return start_run(*a, **k)

    startup.start_run = counted         # every run from rest of the start-up goes through it
    t0 = time.perf_counter()

    def say(text: str) -> None:
        print(f"  [{time.perf_counter() - t0:.0f} s] {text}", file=sys.stderr, flush=True)

    early = nlp.tl.size > driver.EARLY_START_CHECK_ABOVE
    sol2, steps, over = driver.refine_limits(nlp, sol, x_rest, names, say, start_check=early)
    sol3, chosen, run, more = driver.start_within_limits_backed_off(nlp, sol2, x_rest, names,
                                                                    say, slowest_first=over)
    ver = verify(nlp, sol3, x_rest, names, nominal=run)
    steps += more
    print(json.dumps({
        "links": args.links, "first_speed": sol.metrics["speed"],
        "first_iterations": first_iterations,
        "steps": [{k: s.get(k) for k in ("reason", "per_joint", "backoff", "iterations",
                                         "objective", "start_limit_violation_rel")}
                  for s in steps],
        "speed": sol3.metrics["speed"], "verified": ver.verified,
        "failures": list(ver.failures), "startup": chosen.to_dict(),
        "start_runs": runs["n"], "wall_s": time.perf_counter() - t0,
        "start_peak_servo_usage": ver.figures.get("start_peak_servo_usage")},
        indent=1, default=float))


if __name__ == "__main__":
    main()
