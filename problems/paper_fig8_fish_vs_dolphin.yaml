# Ding et al. (2011), Fig. 8: speed against the drive d = d_l = d_r, fish vs dolphin mode.
# Paper: frequency and amplitude rise linearly with d; the robot rests for d < 1; dolphin mode
# is 6 % faster than fish mode at d = 5.
#
# Run with `gaitopt sweep problems/paper_fig8_fish_vs_dolphin.yaml` (20 cases; the
# benchmark benchmarks/bench_sweep.py times it on 1 and 2 processes).
#
# Duration: quadratic drag settles a slow robot slowly (time constant ~ M / (k u)): at d = 1
# (0.57 Hz, ~6 cm/s) the average speed still changes by 3 % between 60 and 100 s and by
# 0.2 % between 100 and 150 s; at d = 5 it is settled after ~15 s. 120 s settles every drive
# to within ~0.2 %.
name: paper_fig8_fish_vs_dolphin
description: Speed against d = d_l = d_r from 0.5 to 5, dolphin and fish mode, alpha = 0.
# The robot: the estimated set with the two values fitted by
# `gaitopt calibrate problems/calibrate_paper.yaml` (head cross-section, fluke area;
# see results/paper/REPORT.md). The estimated set is robots/ding2011_estimated.yaml.
robot: robots/ding2011_calibrated.yaml
mode: dolphin
cpg:
  # as problems/paper_fig5.yaml (estimates, see there)
  amplitude_scales: [0.25, 0.3, 0.35, 0.45, 0.3]
gait:
  drive: {left: 5, right: 5}
  angle_of_attack: 0.0
  phase_lags: [1.1, 1.1, 1.1]
simulation:
  duration: 120.0
  integrator: cvodes
  average_cycles: 3
sweep:
  gait.drive.both: [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0]   # d_l = d_r = d
  mode: [dolphin, fish]
