# As problems/bound_mode_ratio.yaml, with strip-theory added mass switched on (MODEL.md
# section 2, [beyond]: the paper has none). Added mass gives flapping plates a reactive force,
# so the fins can push. The head's areas are not free here: with added mass the head's
# height in fish mode is span * lateral_area / normal_area, which is not multi-affine in them.
#
# How fast can dolphin mode be made, relative to fish mode, by the parameters that tell the two
# modes apart? (The reproduction of Ding et al. 2011, Fig. 8: the paper reports +6 % at d = 5.)
#
# Under MODEL.md section 5's fish mode the two modes share the posterior body (it turns with
# the plane of oscillation, so its links present the same areas) and differ only in:
#   - the pectoral fins: in dolphin mode they flap in the plane (amplitude, phase, area); in
#     fish mode they are edge-on and held;
#   - the head's area normal to the motion: dorsoventral in dolphin mode, lateral in fish mode.
# This is a calibration problem whose only target is the ratio, set far above anything
# reachable (2.0), so that the least-squares fit MAXIMISES the ratio over these
# parameters within the bounds (wide on purpose: 0.14-4x the fins' estimated area, 0.5-2x the
# head's). regularization: 0, so nothing pulls towards the estimates. The fit is local: the
# report (`gaitopt report paper`) runs it from several starting fin phases and keeps the best.
#
# Run alone with `gaitopt calibrate problems/bound_mode_ratio.yaml` (exit code 1: the target is
# not met, by design).
name: bound_mode_ratio_added_mass
description: The largest dolphin/fish speed ratio at d = 5 over the fins' parameters, with added mass.
robot: robots/ding2011_calibrated.yaml
robot_overrides: {hydrodynamics: {added_mass: true}}
mode: dolphin
cpg:
  amplitude_scales: [0.25, 0.3, 0.35, 0.45, 0.3]   # as problems/paper_fig5.yaml
gait:
  drive: {left: 5, right: 5}
  angle_of_attack: 0.0
  phase_lags: [1.1, 1.1, 1.1]
  fin_phase: 0.0
simulation:                     # the verification by simulation from rest: as paper_fig5.yaml
  duration: 20.0
  integrator: cvodes
  average_cycles: 3
calibrate:
  parameters:
    robot_overrides.fins.area: {min: 0.001, max: 0.028}
    cpg.amplitude_scales.4: {min: 0.0, max: 0.6}
    gait.fin_phase: {min: -3.14159, max: 3.14159}
  targets:
    speed_ratio_dolphin_fish: {value: 2.0, weight: 1.0, tolerance: 0.019}
  regularization: 0.0
  transcription: {intervals: 40, substeps: 2}
