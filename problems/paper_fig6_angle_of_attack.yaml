# Ding et al. (2011), Fig. 6: trajectories for several angles of attack alpha, and with
# d_l < d_r. Paper: a large alpha makes the robot descend and, large enough, swim a
# near-circular path in the vertical plane; d_l != d_r pitches more strongly than alpha.
#
# Run with `gaitopt sweep problems/paper_fig6_angle_of_attack.yaml`: 10 cases, whose paths
# are overlaid in trajectories.png; sweep.csv gives each case's pitch rate.
#
# The paper gives neither its alpha values nor its d_l, d_r. The cases span both controls'
# ranges: alpha from 0 past the angle of the fins' strongest pitch (the pitch rate peaks
# between 0.8 and 1.2 rad: beyond, the fins brake more than they lift), and d_l from 4 down to
# 1 (d_low: below it the left oscillators stop) with d_r = 5.
#
# Sign convention: see problems/paper_fig7_speed_vs_alpha.yaml (alpha > 0 and d_l < d_r
# both turn the robot towards +Z, up). With neutral buoyancy the pitch rate is steady, so the
# path is a circle of radius speed / pitch rate; 120 s closes it for pitch rates above
# ~2 pi / 115 s = 0.055 rad/s (the first ~5 s build up the speed).
name: paper_fig6_angle_of_attack
description: Paths for alpha = 0 ... 1.2 rad (d = 5) and for d_l = 4 ... 1 < d_r = 5.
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
  # a zip group: its lists are read together, case by case (10 cases, not 10 x 10)
  case:
    gait.angle_of_attack: [0.0, 0.2, 0.4, 0.8, 1.2, 0.0, 0.0, 0.0, 0.0, 0.0]
    gait.drive.left:      [5,   5,   5,   5,   5,   4,   3,   2,   1.5, 1]
