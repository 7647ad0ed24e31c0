"""Where an optimisation's simulations go: every run of the simulator, by the stage that asked.

    python tools/runs_from_rest.py [PROBLEM ... | --links N ...] [--guess-from-baseline]

For each problem (default `problems/max_speed.yaml`; `--links N`: bench_coldstart's robot of N
posterior links), one warm `optimize.run` in this process with `gaitopt.simulate.Simulator.run`
wrapped (here, not in the library): per caller (the orbit guess, the reference gait's run, the
start-up's runs from rest, the verification) the runs, the samples simulated and their CPU
time, and each stage's CPU time (`time.process_time`; gcc's, in other processes, not counted), and a
digest of the results (:func:`results_digest`: equal in two trees, the same to the bit).

``--guess-from-baseline``: the experiment of making the guess's run and the reference gait's
run one (task h-rest). The periodic guess is the last of 30 cycles from rest at K samples a
cycle, the baseline the same 30 cycles at 64 a cycle: one gait, start, integrator and duration
on two output grids. CVODES takes other steps on another grid (its first step is sized by the
first output time, and it restarts at each 256-sample chunk), so neither run holds the other's
samples to the bit. The guess continued for its last cycle from the baseline's state at the
start of that cycle (one cycle simulated instead of 30) is printed against the guess itself
(the largest difference per state), and the NLP is solved from the points between them,
w(s) = w_guess + s (w_continued - w_guess): the objective for each s.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tools"))

import gaitopt.simulate as simulate  # noqa: E402
from gaitopt import fromrest  # noqa: E402
from gaitopt.model import cpg as cpg_mod  # noqa: E402
from gaitopt.optimize import driver, startup, verify  # noqa: E402
from gaitopt.problem import load_problem, problem_from_dict  # noqa: E402
from gaitopt.shooting import N_BODY_STATES, orbit_guess  # noqa: E402
from gaitopt.spec import sample_grid  # noqa: E402
from compare_results import TIMING  # noqa: E402

# the library functions whose runs are counted apart: a run is counted under the first of these
# (in this order) that is on its stack
# (a guess slowed into the servo limits: feasible_frequency's; a start-up run: start_run's;
# verify's runs: the optimum's orbit on the fine grid, and its runs from rest until steady)
CALLERS = ("feasible_frequency", "orbit_guess", "reference_run", "start_run", "verify",
           "initial_guess")


def problem_of(arg: str):
    if arg.startswith("links:"):
        from bench_coldstart import problem_raw
        n = int(arg.split(":")[1])
        return problem_from_dict(problem_raw("max_speed.yaml", n), f"max_speed ({n} links)",
                                 ROOT / "problems")
    return load_problem(arg)


@contextlib.contextmanager
def counted_runs():
    """Wrap Simulator.run and the runs until steady (gaitopt.fromrest.settle, continued a
    cycle at a time: one run however many calls of the simulator) for the block: yields
    caller -> [runs, samples, CPU s of the simulator]; the originals are put back after it
    (so a second problem's runs are not counted through two wrappers)."""
    calls: dict[str, list] = defaultdict(lambda: [0, 0, 0.0])
    run, settle = simulate.Simulator.run, fromrest.settle
    bound = {module: module.settle for module in (startup, verify)}
    inside = []                                  # a settle under way: its runs are one

    def caller() -> str:
        frame = sys._getframe(2)                 # the simulator's caller (no source lookup)
        innermost, names = frame.f_code.co_name, set()
        while frame is not None:
            names.add(frame.f_code.co_name)
            frame = frame.f_back
        return next((c for c in CALLERS if c in names), innermost)

    def wrapped(self, x0, p, dt, n, *args, **kwargs):
        t = time.process_time()
        out = run(self, x0, p, dt, n, *args, **kwargs)
        cpu = time.process_time() - t            # before the stack walk, which is not the run's
        entry = calls[caller()]
        entry[0] += 0 if inside else 1
        entry[1] += out.shape[1] - 1
        entry[2] += cpu
        return out

    def settled(*args, **kwargs):
        calls[caller()][0] += 1
        inside.append(True)
        try:
            return settle(*args, **kwargs)
        finally:
            inside.pop()

    simulate.Simulator.run = wrapped
    for module in bound:                         # (each imported settle by name)
        module.settle = settled
    try:
        yield calls
    finally:
        simulate.Simulator.run = run
        for module, original in bound.items():
            module.settle = original


def census(problem) -> None:
    marks: list[tuple[float, str]] = []
    with counted_runs() as calls:
        t0 = time.process_time()
        res = driver.run(problem, stage=lambda text: marks.append((time.process_time(),
                                                                   text.split(" (")[0])))
        t1 = time.process_time()
    spans: dict[str, float] = defaultdict(float)
    for (t, text), end in zip(marks, [m[0] for m in marks[1:]] + [t1]):
        spans[text] += end - t
    print(f"{problem.path}: objective {res.solution.objective!r}, verified {res.verified}, "
          f"CPU {t1 - t0:.2f} s, results {results_digest(res)}")
    for who, (n, samples, cpu) in calls.items():
        print(f"  {who}: {n} runs ({samples} samples simulated, {cpu:.3f} CPU s)")
    for text, cpu in spans.items():
        print(f"  stage '{text}': {cpu:.3f} CPU s")


def results_digest(res) -> str:
    """A SHA-256 (its first 16 hex digits) of everything the run computed: its summary
    without the keys that time it (as tools/compare_results.py counts them apart) and the
    problem's text; equal digests of two trees' runs are the same results to the bit
    (json writes floats by repr)."""
    def computed(value):
        if isinstance(value, dict):
            return {str(k): computed(v) for k, v in value.items()
                    if not any(t in str(k) for t in TIMING)}
        if isinstance(value, (list, tuple)):
            return [computed(v) for v in value]
        if isinstance(value, np.ndarray):
            return computed(value.tolist())
        return value.item() if isinstance(value, np.generic) else value

    summary = res.summary()
    for key in ("problem", "problem_file", "gaitopt_version"):
        summary.pop(key, None)
    text = json.dumps(computed(summary), sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def continued_guess(problem) -> None:
    nlp, x_rest = driver.build_nlp(problem)
    model, p, K = nlp.model, nlp.p_ref, nlp.K
    cycles = driver.GUESS_CYCLES
    nu = float(model.layout.unpack(p)["frequency"][0])
    sim = simulate.shared_simulator(model, "cvodes", rtol=1e-8, atol=1e-10)
    dt, n = sample_grid(nu, cycles / nu, 64)
    baseline = sim.run(x_rest, p, dt, n)                   # reference_run's grid
    dt_k, n_k = sample_grid(nu, cycles / nu, K)
    guess_run = sim.run(x_rest, p, dt_k, n_k)              # orbit_guess's grid
    at = np.abs(guess_run[:-2, (cycles - 1) * K] - baseline[:-2, (cycles - 1) * 64])
    print(f"state at the start of cycle {cycles}: the two grids' runs differ by up to "
          f"{at.max():.2e}")
    pitch = None if nlp.spec.level else nlp.spec.mean_pitch
    X_guess = orbit_guess(model, p, x_rest, K, cycles, pitch)
    X_cont = orbit_guess(model, p, baseline[:-2, (cycles - 1) * 64], K, 1, pitch)
    phases, _, _ = cpg_mod.state_slices(model.topology.n_joints, offset=N_BODY_STATES)
    X_cont[phases] -= 2 * math.pi * np.round((X_cont[phases, :1] - x_rest[phases, None])
                                             / (2 * math.pi))
    d = np.max(np.abs(X_cont - X_guess), axis=1)
    print("guess continued from the baseline against the guess, largest difference per "
          "body state:", " ".join(f"{v:.1e}" for v in d[:N_BODY_STATES]),
          f"(CPG states {d[N_BODY_STATES:].max():.1e})")
    theta = nlp.theta_from_p(p)
    w0 = nlp.pack(theta, X_guess[:nlp.n_x])
    w1 = nlp.pack(theta, X_cont[:nlp.n_x])
    for s in (0.0, 0.1, 0.3, 0.5, 0.6, 0.7, 0.8, 1.0):
        sol = nlp.solve(w0 + s * (w1 - w0), normalise_at=w0)
        print(f"  s = {s:.1f}: {sol.iterations} iterations, objective {sol.objective!r} "
              f"({sol.status})", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problems", nargs="*", help="problem files (default: "
                        "problems/max_speed.yaml unless --links is given)")
    parser.add_argument("--links", type=int, nargs="+", default=[])
    parser.add_argument("--guess-from-baseline", action="store_true")
    args = parser.parse_args()
    names = (args.problems or ([] if args.links else ["problems/max_speed.yaml"])) \
        + [f"links:{n}" for n in args.links]
    for name in names:
        problem = problem_of(name)
        continued_guess(problem) if args.guess_from_baseline else census(problem)


if __name__ == "__main__":
    main()
