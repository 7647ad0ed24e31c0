"""A saved optimum run far past its verification, from rest: does it hold?

``verified`` checks a periodic optimum's run from rest until it settles (and a transient one
over its horizon). This runs the optimum's gait from rest for as long as asked and prints
what a longer run could overturn: the limits' ratios over the whole run (servo envelope,
joint speed; 1 is the limit), the speed over 3 cycles at fractions of the run against the
speed the result claims, and the pitch (a level optimum that climbs or dives shows here)::

    python tools/long_run.py PROBLEM.yaml RESULT_FOLDER [--duration 120] [--samples 256]

RESULT_FOLDER is the problem's ``gaitopt optimize`` output (its ``summary.json``). The
start-up's convergence rate is the one the optimum chose (``startup: within_limits``), else
the robot's own.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gaitopt import load
from gaitopt.metrics import Samples, evaluate
from gaitopt.optimize.driver import build_nlp
from gaitopt.optimize.startup import with_rate
from gaitopt.optimize.transcription import model_parameters, theta_layout
from gaitopt.optimize.verify import BODY, limit_ratios
from gaitopt.simulate import AVERAGE_SPEED, initial_state, simulate_parameters


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problem", help="the problem file the optimum was solved from")
    parser.add_argument("result", type=Path, help="its gaitopt optimize output folder")
    parser.add_argument("--duration", type=float, default=120.0, help="seconds from rest")
    parser.add_argument("--samples", type=int, default=256, help="samples a cycle")
    args = parser.parse_args(argv)

    problem = load(args.problem)
    nlp, _ = build_nlp(problem)
    summary = json.loads((args.result / "summary.json").read_text())
    theta = theta_layout(nlp.model).pack(
        {k: np.asarray(v) for k, v in summary["parameters"].items()})
    p = np.asarray(model_parameters(nlp.model, theta, nlp.p_ref), float).ravel()
    rate = summary.get("startup", {}).get("convergence_rate_1_s")
    if rate is not None:                       # the start-up the optimum chose
        p = np.asarray(with_rate(nlp, p, rate), float).ravel()
    run = simulate_parameters(nlp.model, p, initial_state(problem, nlp.model, p),
                              args.duration, samples_per_cycle=args.samples)

    ratios = limit_ratios(run, nlp.limits)
    print(f"limit ratios over {args.duration:g} s at {args.samples} samples a cycle:",
          {k: round(v, 5) for k, v in ratios.items()})
    print("claimed speed", summary["verification"]["figures"]["simulated_speed"])
    span, n = 3 * args.samples, len(run.time)
    for fraction in (0.1, 0.25, 0.5, 0.75, 1.0):
        k = max(span, int(fraction * (n - 1)))
        speed = evaluate(AVERAGE_SPEED, Samples.of(run, slice(k - span, k + 1)))
        print(f"  3 cycles ending at {run.time[k]:.1f} s:",
              {name: round(float(v), 5) for name, v in speed.items()})
    pitch = run.states[BODY["Theta"]]
    print(f"pitch over the run: min {pitch.min():.4f}, max {pitch.max():.4f} rad; mean over "
          f"the last 3 cycles {pitch[-span:].mean():.4f} rad")


if __name__ == "__main__":
    main()
