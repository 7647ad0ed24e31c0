# Ding et al. (2011), Fig. 5: dolphin mode, 1.65 Hz, angle of attack 0, from rest.
# Paper: average forward speed 34.7 cm/s, peak moment about (X, Z) ~ 1 N*m.
name: paper_fig5
description: Dolphin-like forward swimming at d = 5 (1.65 Hz), alpha = 0, from rest.
robot: robots/ding2011_estimated.yaml
mode: dolphin
cpg:
  # Per-joint factors on R(d) (J1..J4, fins): ESTIMATES, the paper gives no amplitudes.
  # Chosen so the fluke joint swings ~ +-0.47 rad at d = 5 and joint speeds stay within the
  # servos' ~7.5 rad/s; calibrated against the paper's figures in the reproduction issue.
  amplitude_scales: [0.25, 0.3, 0.35, 0.45, 0.3]
gait:
  drive: {left: 5, right: 5}
  angle_of_attack: 0.0
simulation:
  duration: 10.0
  integrator: cvodes
  average_cycles: 3
