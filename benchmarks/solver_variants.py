"""The CPU time of building the optimiser's four IPOPT solvers with automatic derivatives.

    python benchmarks/solver_variants.py [--links 4 8 16]

For problems/max_speed.yaml with ``solver.derivatives: automatic`` on the robot of
benchmarks/bench_coldstart.py with n posterior links (4: the shipped one), one fresh
GaitNLP per robot, then its solvers as a run may ask for them (GaitNLP._solver): cold,
warm, warm with moved bounds, from an optimum's point alone. The first builds CasADi's
derivatives of the NLP; the others take them (nlp.AUTOMATIC_DERIVATIVES), so each should
cost a small fraction of the first. Printed with the load average: the machine may be
shared.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT))

from bench_coldstart import problem_raw  # noqa: E402
from gaitopt.optimize.driver import build_nlp  # noqa: E402
from gaitopt.problem import problem_from_dict  # noqa: E402

VARIANTS = {"cold": (None, False), "warm": ("same", False), "warm, bounds moved": ("moved", False),
            "from an optimum": (None, True)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--links", type=int, nargs="+", default=[4, 8, 16])
    args = parser.parse_args()
    for n in args.links:
        raw = problem_raw("max_speed.yaml", None if n == 4 else n)
        raw["optimize"].setdefault("solver", {})["derivatives"] = "automatic"
        nlp, _ = build_nlp(problem_from_dict(raw, f"max_speed ({n} links)", ROOT / "problems"))
        w0 = np.zeros(nlp.w.numel())
        times = []
        for warm, from_optimum in VARIANTS.values():
            c0 = time.process_time()
            nlp._solver(w0, None, warm, from_optimum)
            times.append(time.process_time() - c0)
        print(f"{n} links, load average {os.getloadavg()[0]:.1f}: " + ", ".join(
            f"{name} {t:.3f} s" for name, t in zip(VARIANTS, times)) + " of CPU")


if __name__ == "__main__":
    main()
