# Calibration of the estimated robot to the figures Ding et al. (2011) report (MODEL.md
# sections 5 and 6; issue: reproduce the paper):
#   - average forward speed of the Fig. 5 gait (dolphin mode, d = 5, 1.65 Hz, alpha = 0):
#     34.7 cm/s;
#   - peak moment about (X, Z) in that gait: ~ 1 N*m;
#   - dolphin mode 6 % faster than fish mode at d = 5 (Fig. 8).
# The gait below is the Fig. 5 gait of problems/paper_fig5.yaml (its estimated CPG constants);
# the targets refer to it.
#
# Run with `gaitopt calibrate problems/calibrate_paper.yaml`; with
# `--write-robot problems/robots/ding2011_calibrated.yaml` it also writes the calibrated robot.
name: calibrate_paper
description: Fit uncertain robot parameters to the paper's Fig. 5 speed and moment and Fig. 8 ratio.
robot: robots/ding2011_estimated.yaml
mode: dolphin
cpg:
  amplitude_scales: [0.25, 0.3, 0.35, 0.45, 0.3]   # as problems/paper_fig5.yaml
gait:
  drive: {left: 5, right: 5}
  angle_of_attack: 0.0
  phase_lags: [1.1, 1.1, 1.1]
simulation:                     # the verification by simulation from rest: as paper_fig5.yaml
  duration: 20.0
  integrator: cvodes
  average_cycles: 3
# Fitted: the head's cross-section (axial drag) and the fluke's area (thrust), the two
# estimates the Fig. 5 speed and moment depend on most. The fins' area is NOT fitted: at
# alpha = 0 it moves the speed and the moment by well under 1 %, so the only target that would
# set it is the dolphin/fish ratio, which no parameter that tells the modes apart can reach
# (problems/bound_mode_ratio.yaml; results/paper/REPORT.md): fitted to it, the fins' area
# went to whatever lower bound it was given (0.5x), halving every alpha effect of Figs. 6-7
# for a 0.5 % gain in the ratio. It stays the estimate, 0.07 m x 0.10 m.
calibrate:
  parameters:
    robot_overrides.head.cross_section: {min: 0.0047, max: 0.0282}
    robot_overrides.body.3.normal_area: {min: 0.009, max: 0.054}
  targets:
    speed: {value: 0.347, weight: 1.0, tolerance: 0.02}
    peak_moment: {value: 1.0, weight: 1.0, tolerance: 0.2}
    speed_ratio_dolphin_fish: {value: 1.06, weight: 1.0, tolerance: 0.019}
  transcription: {intervals: 40, substeps: 2}
