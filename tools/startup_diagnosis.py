"""Why does an optimum's start from rest exceed the servo limits? Rise rates and partial amplitudes.

    python tools/startup_diagnosis.py [--links 16] [--rates 1 0.125 0.015625]
                                      [--fractions 1 0.9 0.8 0.7 0.6 0.5]

The robot of benchmarks/bench_coldstart.py with ``--links`` posterior links (4: the shipped
one) on problems/max_speed.yaml is solved and refined between the nodes as ``gaitopt
optimize`` does (the start-up and the verification left out), then:

1. its start from rest (the verification's run: CPG at the optimum's phase biases, until
   steady) at each rise rate ``--rates`` x the robot's a: the peak servo use (max of |tau| /
   tau_s, |dphi| / omega_0 and the envelope |tau / tau_s + dphi / omega_0|; 1 is the limit),
   the joint and the limit where it peaks, when (in cycles), and the peak of every cycle;
2. the steady cycle of the gait with every amplitude R_j scaled by each of ``--fractions``
   (what the CPG's rise passes through, r / R < 1), each run from rest until steady at the
   robot's a: its peak servo use per joint.

A start whose excess falls towards 0 as the rise slows is a transient the start-up's
bisection can remove; one whose partial-amplitude gaits exceed the limits on their own steady
cycles cannot be removed by any rate (gaitopt.optimize.startup), and the optimum must change.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_coldstart import problem_raw  # noqa: E402
from gaitopt.fromrest import perturbed_start, settle  # noqa: E402
from gaitopt.metrics import Samples  # noqa: E402
from gaitopt.optimize.driver import GUESS_CYCLES, build_nlp, initial_guess, refine_limits  # noqa: E402
from gaitopt.optimize.startup import with_rate  # noqa: E402
from gaitopt.optimize.verify import settle_rule  # noqa: E402
from gaitopt.problem import problem_from_dict  # noqa: E402

LIMITS = ("torque", "joint speed", "envelope")


def servo_use(run, limits) -> tuple[np.ndarray, np.ndarray]:
    """Per joint and sample: the servo use (n_joints, n_samples) and which limit gives it
    (0 torque, 1 joint speed, 2 envelope)."""
    s = Samples.of(run)
    u, v = s.outputs["tau"] / limits.torque, s.outputs["dphi"] / limits.joint_speed
    parts = np.stack([np.abs(u), np.abs(v), np.abs(u + v) if limits.model == "envelope"
                      else np.zeros_like(u)])
    return parts.max(axis=0), parts.argmax(axis=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--links", type=int, default=16)
    parser.add_argument("--rates", type=float, nargs="+", default=[1, 1 / 8, 1 / 64])
    parser.add_argument("--fractions", type=float, nargs="+",
                        default=[1, 0.9, 0.8, 0.7, 0.6, 0.5])
    args = parser.parse_args()
    links = None if args.links == 4 else args.links
    problem = problem_from_dict(problem_raw("max_speed.yaml", links),
                                f"max_speed ({args.links} links)", ROOT / "problems")
    t0 = time.perf_counter()
    nlp, x_rest = build_nlp(problem)
    sol = nlp.solve(initial_guess(nlp, x_rest, GUESS_CYCLES))
    sol, _, _ = refine_limits(nlp, sol, x_rest, tuple(problem.robot.joint_names()),
                           lambda text: None)
    print(f"{args.links} links: optimum {sol.metrics['speed']:.4f} m/s ({sol.status}), "
          f"back-off {sol.backoff}, {time.perf_counter() - t0:.0f} s")
    model, L, V = nlp.model, nlp.limits, nlp.spec.verification
    rule = settle_rule(V)
    a0 = float(model.layout.unpack(sol.p)["convergence_rate"][0])

    print("\n1. the start from rest by rise rate")
    for rel in args.rates:
        p = with_rate(nlp, sol.p, a0 * rel)
        run = settle(model, p, perturbed_start(x_rest, model, p, kick=0.0), rule,
                     rtol=V.rtol).result
        use, which = servo_use(run, L)
        spc = run.samples_per_cycle
        j, k = np.unravel_index(np.argmax(use), use.shape)
        cycles = (use.shape[1] - 1) // spc
        per_cycle = [use[:, c * spc:(c + 1) * spc + 1].max() for c in range(cycles)]
        print(f"a = {a0 * rel:.4g}/s ({rel:g} of the robot's): peak use {use.max():.4f} at "
              f"joint {j} ({LIMITS[which[j, k]]}), cycle {run.time[k] * run.frequency:.1f} "
              f"of {cycles}; last cycle {use[:, -spc - 1:].max():.4f}")
        print("   each cycle's peak:", " ".join(f"{x:.3f}" for x in per_cycle))

    print("\n2. the steady cycle with every amplitude scaled (at the robot's a)")
    for f in args.fractions:
        values = model.layout.unpack(sol.p)
        values["R_left"], values["R_right"] = values["R_left"] * f, values["R_right"] * f
        p = model.layout.pack(values)
        settled = settle(model, p, perturbed_start(x_rest, model, p, kick=0.0), rule,
                         rtol=V.rtol)
        run = settled.result
        use, _ = servo_use(run, L)
        last = use[:, -run.samples_per_cycle - 1:].max(axis=1)
        print(f"{f:.2f} of the amplitudes: peak use {last.max():.4f} (joint "
              f"{int(np.argmax(last))}), steady {settled.steady}; per joint "
              + " ".join(f"{x:.3f}" for x in last))


if __name__ == "__main__":
    main()
