# The amphibious robot of Ding et al. (IFAC 2011), parameters ESTIMATED.
#
# The paper does not list its robot's parameters ("collected from the prototype ... not listed
# here due to space limitation", section 3.2). Every value below is SI. Each says where it
# comes from: "paper" (stated in Ding et al. 2011), "standard" (a physical constant), or
# "estimate" with the reasoning. Estimates assume a robot of ~0.71 m and ~4.4 kg (MODEL.md
# section 6): a head of ~0.32 m carrying the swivel unit and electronics, four posterior links
# with standard-size servos, the last carrying the fluke.
name: ding2011_estimated
description: >-
  Estimated parameter set for the Ding et al. (2011) amphibious robot: head + 4 posterior body
  links (J1-J4) + a pair of pectoral fins (J5, J6). Estimates, not measurements.
water_density: {value: 1000, unit: kg/m^3, source: "paper, section 3.2"}
gravity: {value: 9.81, unit: m/s^2, source: standard}

head:
  length: {value: 0.32, unit: m, source: "estimate: ~45 % of a ~0.71 m robot, as in Fig. 1"}
  mass: {value: 2.4, unit: kg, source: "estimate: swivel servo, battery and electronics"}
  inertia: {value: 0.0205, unit: kg*m^2, source: "estimate: uniform rod, m l^2 / 12"}
  com_offset: {value: 0.14, unit: m, source: "estimate: centre of mass slightly behind mid-head (heavy swivel unit near J1)"}
  centroid_offset: {value: 0.16, unit: m, source: "estimate: mid-head"}
  normal_area: {value: 0.030, unit: m^2, source: "estimate: 0.32 m x 0.12 m planform, x0.8 for the rounded outline"}
  lateral_area: {value: 0.026, unit: m^2, source: "estimate: 0.32 m x 0.10 m side view, x0.8"}
  cross_section: {value: 0.0094, unit: m^2, source: "estimate: ellipse 0.12 m x 0.10 m"}
  span: {value: 0.12, unit: m, source: "estimate: head width"}

body:
  - length: {value: 0.08, unit: m, source: "estimate: one servo module"}
    mass: {value: 0.55, unit: kg, source: "estimate: servo (~0.06 kg) + shell + seal"}
    inertia: {value: 0.00029, unit: kg*m^2, source: "estimate: m l^2 / 12"}
    com_offset: {value: 0.04, unit: m, source: "estimate: mid-link"}
    centroid_offset: {value: 0.04, unit: m, source: "estimate: mid-link"}
    normal_area: {value: 0.0072, unit: m^2, source: "estimate: 0.08 m x 0.09 m"}
    span: {value: 0.09, unit: m, source: "estimate"}
  - length: {value: 0.08, unit: m, source: "estimate: one servo module"}
    mass: {value: 0.50, unit: kg, source: "estimate"}
    inertia: {value: 0.00027, unit: kg*m^2, source: "estimate: m l^2 / 12"}
    com_offset: {value: 0.04, unit: m, source: "estimate: mid-link"}
    centroid_offset: {value: 0.04, unit: m, source: "estimate: mid-link"}
    normal_area: {value: 0.0068, unit: m^2, source: "estimate: 0.08 m x 0.085 m"}
    span: {value: 0.085, unit: m, source: "estimate"}
  - length: {value: 0.08, unit: m, source: "estimate: one servo module"}
    mass: {value: 0.45, unit: kg, source: "estimate"}
    inertia: {value: 0.00024, unit: kg*m^2, source: "estimate: m l^2 / 12"}
    com_offset: {value: 0.04, unit: m, source: "estimate: mid-link"}
    centroid_offset: {value: 0.04, unit: m, source: "estimate: mid-link"}
    normal_area: {value: 0.0060, unit: m^2, source: "estimate: 0.08 m x 0.075 m"}
    span: {value: 0.075, unit: m, source: "estimate"}
  - length: {value: 0.15, unit: m, source: "estimate: last module with the fluke"}
    mass: {value: 0.30, unit: kg, source: "estimate: light fluke plate"}
    inertia: {value: 0.00056, unit: kg*m^2, source: "estimate: m l^2 / 12"}
    com_offset: {value: 0.06, unit: m, source: "estimate: servo end heavier than the fluke"}
    centroid_offset: {value: 0.10, unit: m, source: "estimate: area dominated by the fluke"}
    normal_area: {value: 0.018, unit: m^2, source: "estimate: fluke 0.20 m span x 0.08 m chord + stem"}
    span: {value: 0.20, unit: m, source: "estimate: fluke span"}

fins:
  count: 2
  hinge_offset: {value: 0.20, unit: m, source: "estimate: fins near the head's mid-length (Fig. 1)"}
  length: {value: 0.07, unit: m, source: "estimate: fin chord"}
  mass: {value: 0.06, unit: kg, source: "estimate: one fin"}
  inertia: {value: 0.0000245, unit: kg*m^2, source: "estimate: m l^2 / 12"}
  com_offset: {value: 0.035, unit: m, source: "estimate: mid-chord"}
  centroid_offset: {value: 0.035, unit: m, source: "estimate: mid-chord"}
  area: {value: 0.007, unit: m^2, source: "estimate: 0.07 m chord x 0.10 m span"}
  span: {value: 0.10, unit: m, source: "estimate"}

hydrodynamics:
  normal_coefficient: {value: 1.28, unit: "1", source: "paper, section 3.2 (flat plate, Benson 2004)"}
  axial_coefficient: {value: 0.295, unit: "1", source: "paper, section 3.2 (bullet, Benson 2004)"}
  friction_ratio: {value: 0.5, unit: "1", source: "paper, section 3.2 (50 % for the matte body)"}
  smoothing_speed: {value: 0.001, unit: m/s, source: "choice, MODEL.md section 3"}
  added_mass: false
  fin_moment_in_pitch: true

buoyancy:
  ratio: {value: 1.0, unit: "1", source: "paper, section 3.1 (neutral buoyancy)"}
  head_offset: {value: 0.0, unit: m, source: "paper, section 3.1 (buoyancy and gravity coincide)"}

servos:
  stall_torque: {value: 2.4, unit: N*m, source: "estimate: HSR-5995TG class at 6 V (~24 kg cm), MODEL.md section 6"}
  no_load_speed: {value: 7.5, unit: rad/s, source: "estimate: HSR-5995TG class (~0.12-0.15 s / 60 deg)"}
