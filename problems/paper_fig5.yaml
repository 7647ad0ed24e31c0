# Ding et al. (2011), Fig. 5: dolphin mode, 1.65 Hz, angle of attack 0, from rest.
# Paper: average forward speed 34.7 cm/s, peak moment about (X, Z) ~ 1 N*m.
name: paper_fig5
description: Dolphin-like forward swimming at d = 5 (1.65 Hz), alpha = 0, from rest.
# The robot: the estimated set with the two values fitted by
# `gaitopt calibrate problems/calibrate_paper.yaml` (head cross-section, fluke area;
# see results/paper/REPORT.md). The estimated set is robots/ding2011_estimated.yaml.
robot: robots/ding2011_calibrated.yaml
mode: dolphin
cpg:
  # Per-joint factors on R(d) (J1..J4, fins): ESTIMATES, the paper gives no amplitudes.
  # Chosen so the fluke joint swings ~ +-0.47 rad at d = 5 and joint speeds stay within the
  # servos' ~7.5 rad/s. Not fitted (the calibration fits robot values instead).
  amplitude_scales: [0.25, 0.3, 0.35, 0.45, 0.3]
gait:
  drive: {left: 5, right: 5}
  angle_of_attack: 0.0
  # ESTIMATE: lag between neighbouring joints [rad], i.e. about half a wavelength along the
  # body, dolphin-like. Hand-chosen after a coarse look at the resulting speed (lags of
  # 1.0-1.3 rad give 0.26-0.46 m/s with this robot); not a fit. Ijspeert's default,
  # 2 pi / 4 = 1.57 rad, gives a full wave and only ~0.11 m/s here.
  phase_lags: [1.1, 1.1, 1.1]
simulation:
  # the forward speed settles with a time constant of a few seconds (quadratic drag on a
  # 4.4 kg body): 20 s covers ~33 cycles, the average is over the last 3
  duration: 20.0
  integrator: cvodes
  average_cycles: 3
