# Ding et al. (2011), Fig. 7: speed against the pectoral fins' angle of attack alpha.
# Paper: with growing alpha the vertical speed rises quickly, the horizontal speed falls and
# the resultant falls slightly.
#
# Run with `gaitopt sweep problems/paper_fig7_speed_vs_alpha.yaml` (13 cases).
#
# Sign convention (MODEL.md section 1): the fins lie at beta = theta_0 + alpha, measured like
# Theta from +X towards +Z, Z up. alpha > 0 lifts the fins' leading edge: the robot pitches
# nose-up and climbs (vertical speed > 0). The paper's "descends" for large alpha with
# "vertical speed rises" reads as a Z axis pointing down; its alpha and ours move the robot
# the same way relative to its own Z axis.
#
# With neutral buoyancy nothing restores pitch (MODEL.md section 7): every alpha != 0 pitches
# the robot at a steady rate, so its path is an arc of a circle and the split of the speed
# into horizontal and vertical depends on when it is measured. The resultant speed settles
# with the forward speed (~10 s); the average is over the 3 whole cycles before t = 12 s.
name: paper_fig7_speed_vs_alpha
description: Speeds against the fins' angle of attack, dolphin mode, d = 5 (1.65 Hz).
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
  duration: 12.0
  integrator: cvodes
  average_cycles: 3
sweep:
  gait.angle_of_attack: [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6]
