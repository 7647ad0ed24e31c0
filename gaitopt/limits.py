"""Stated limits on what an input file may be and on the work a problem may ask for.

Every limit is checked at validation, before any work starts; a file or problem over one
fails with a one-line error naming the field, the amount asked for and the limit. Each is
chosen generous for real use (the shipped problems stay at least 10x below all of them) and
tight enough that no file can make gaitopt run for hours or exhaust memory before it says
why. The README lists them.

Input files (every YAML file gaitopt reads: problems, robots, sweeps, calibrations):

- ``MAX_FILE_BYTES``: the shipped files are 1-5 kB; a 10,000-case sweep grid written out
  is about 100 kB.
- ``MAX_YAML_NODES``: values after YAML alias expansion. A "billion laughs" file of 1 kB
  expands to 10^9 values; the shipped files hold at most a few hundred.
- ``MAX_YAML_DEPTH``: nesting levels. The schema nests at most 6 levels deep (a quantity
  in a body link in a robot override of a sweep case); deeper YAML is no gaitopt file, and
  the YAML composer recurses once per level.
- ``MAX_MAGNITUDE``: every number in a file is finite and at most this in magnitude. No
  quantity of a swimming robot in SI units comes near it (the largest shipped value is the
  water density, 1000 kg/m^3); a larger value is a typo or an attempt to overflow the
  model's arithmetic (a mass of 1e308 kg turns the dynamics into inf - inf).

Work:

- ``MAX_SAMPLES``: output samples of one simulation (duration x frequency x
  samples_per_cycle, or duration / 10 ms at rest), and of the optimiser's verification
  grids. A 600 s simulation at a 1 kHz output rate (600,000 samples) passes. A simulation
  peaks at about 1.1 kB per sample (190 MB measured for 100,000 samples of the paper's
  robot), so about 1.1 GB at the limit.
- ``MAX_CYCLES``: CPG cycles of one simulation (duration x frequency), or of a transient
  optimisation's horizon at its largest frequency. CVODES takes about 1 ms per cycle of the
  paper's gait (20 s at 1.65 Hz in 0.03 s): 100,000 cycles, some 17 h of swimming at
  1.65 Hz, are about 2 minutes.
- ``MAX_STEPS_PER_SAMPLE``: CVODES steps between two output samples. The paper's gait
  takes at most 21 (64 samples per cycle), 60 on the coarsest output grid (8 per cycle) and
  142 there at rtol 1e-12 (measured, each interval integrated alone); fish mode, added mass,
  5 Hz or the pitching drives no more. A stiff problem needs far more (a water density of
  1e8 kg/m^3: 3,650 per sample, 12 s for one cycle) and now fails within a few thousand
  steps, as a failed integration (exit 1), instead of running for minutes.
- ``MAX_RK4_STEPS``: RK4 steps of a fixed-step simulation (``integrator: rk4``): 600 s at
  the documented 2.5 ms step is 240,000; the limit allows 600 s at 60 us.
- ``MAX_NLP_STEPS``: shooting intervals x RK4 substeps of an optimisation (its NLP grows
  linearly with them). The shipped problems use 40-240; 20,000 is K = 2000 intervals of
  10 substeps, the largest each field allows alone.
- ``MAX_STARTS``: further initial guesses of an optimisation (each is one NLP solve).
- ``MAX_SETTLE_CYCLES``: cycles an optimisation's or calibration's check simulates from
  rest (``settle_cycles`` before the steadiness test, ``max_settle_cycles`` its cap; the
  defaults are 10 and 300).
- ``MAX_CASES``: cases of a sweep.
"""

from __future__ import annotations

MAX_FILE_BYTES = 500_000
MAX_YAML_NODES = 200_000
MAX_YAML_DEPTH = 32
MAX_MAGNITUDE = 1e9

MAX_SAMPLES = 1_000_000
MAX_CYCLES = 100_000
MAX_STEPS_PER_SAMPLE = 2000
MAX_RK4_STEPS = 10_000_000
MAX_NLP_STEPS = 20_000
MAX_INTERVALS = 2000           # shooting intervals of an optimisation
MAX_STARTS = 20
MAX_SETTLE_CYCLES = 1000
MAX_CASES = 10_000

REST_SAMPLE_INTERVAL = 0.01     # s: the output grid of a gait at rest (no cycle to divide)
