# Comparison rig: Nam & Hong (2002) load simulator with the phase-lead force controller K(s) of Eq. 12.
# Same plant as nam-hong-2002.yaml; the load_actuator section must stay identical to that file's
# (`dlsq calibrate --write-rigs` writes both; tests/test_rig_files.py checks it).  No pre-filter.
rig: nam-hong-2002-lead
title: "Nam & Hong (2002) DLS force loop, phase-lead controller K(s) (comparison design)"
description: >-
  Load actuator of the dynamic load simulator, MOOG D761-type servo valve with the uncertainty
  of Eq. 7, phase-lead controller of Eq. 12 (designed on the mid-value plant, no pre-filter),
  tracking bounds of Eq. 9.
nominal: mid          # Sec. 4.1: the lead design was made on the plant with mid values of K_qi, omega_n, zeta
requirements: shipped  # the rig's requirement set: the shipped Nam & Hong (2002) set (dlsq.paper_requirements)

# Where the report's figures and cited equations are numbered in the paper (models/references.py):
# the report cites them only for a rig that declares them.
references:
  source: "Nam & Hong 2002"
  figures: {bode: "Fig. 7", nichols: "Fig. 6", step: "Fig. 8", integrated_simulation: "Fig. 9", qft: "Sec. 3.2"}
  equations: {uncertainty_box: "Eq. 7", tracking_bounds: "Eq. 9", templates: "Sec. 3.2"}

servo_valve:
  flow_gain: {range: [1.8308, 2.2376], unit: in^3/s/mA, source: "Nam & Hong 2002, Eq. 7 (MOOG D761 catalogue spread)"}
  natural_frequency: {range: [40, 75], unit: Hz, source: "Nam & Hong 2002, Eq. 7"}
  damping: {range: [0.5, 1.0], unit: "1", source: "Nam & Hong 2002, Eq. 7"}

load_actuator:
  piston_area: {value: 3.5, unit: in^2, source: "assumption: 3.5 in^2 x 3000 psi = 10,500 lbf stall force covers the 10,000 lbf peak hinge load (Sec. 2.1)"}
  total_volume: {value: 12.7923, unit: in^3, source: "calibrated: dlsq calibrate (priority headline, seed 1; docs/calibration.md), bounds [10, 40] in^3: both chambers of a 3.5 in^2 actuator with a +/-1.25 in to +/-5 in stroke, plus 1-5 in^3 of manifold between valve and ports"}
  bulk_modulus: {value: 200000, unit: psi, source: "assumption: MIL-PRF-5606 at 3000 psi and 40 C (isothermal secant ~2.2e5 psi), derated 10 % for steel tubing and manifold; no hoses on the load actuator"}
  internal_leakage: {value: 1.0e-06, unit: in^3/s/psi, source: "assumption: cross-port leakage of low-friction piston seals, 0.18 in^3/min at 3000 psi"}
  external_leakage: {value: 0.0, unit: in^3/s/psi, source: "assumption: no external leakage (sealed rod)"}
  flow_pressure_coefficient: {value: 0.000211779, unit: in^3/s/psi, source: "calibrated: dlsq calibrate (priority headline, seed 1; docs/calibration.md), bounds [5e-05, 0.001] in^3/s/psi: valve null K_c = K_qi/K_p: K_p from the catalogue minimum null pressure gain (30 % of P_S per 1 % rated current, 2250 psi/mA) to 20x it"}
  surface_mass: {value: 0.0307765, unit: lbf*s^2/in, source: "calibrated: dlsq calibrate (priority headline, seed 1; docs/calibration.md), bounds [0.03, 5] lbf*s^2/in: moving mass at the actuator junction: from the load actuator's own piston, rod, load cell and rod end (about 12 lb = 0.03 lbf s^2/in) to a fighter taileron's inertia J ~ 10 slug ft^2 at R_H = 5 in (J/R_H^2 ~ 5 lbf s^2/in)"}
  surface_damping: {value: 52.3384, unit: lbf*s/in, source: "calibrated: dlsq calibrate (priority headline, seed 1; docs/calibration.md), bounds [10, 2000] lbf*s/in: B_L of Eq. 6: bearing and seal friction (tens of lbf s/in) up to the viscous damping of the held DDV actuator"}
  backup_stiffness: {value: 139605, unit: lbf/in, source: "calibrated: dlsq calibrate (priority headline, seed 1; docs/calibration.md), bounds [20000, 2e+06] lbf/in: backup structure K_B emulating the airframe attachment: from a soft fitting to a steel backup stiffer than the DDV's oil (Eq. 4, 8)"}
  chamber_stiffness_1: {value: 300000, unit: lbf/in, source: "assumption: DDV trapped-oil stiffness, hydraulic system 1 (K_ACT1)"}
  chamber_stiffness_2: {value: 300000, unit: lbf/in, source: "assumption: DDV trapped-oil stiffness, hydraulic system 2 (K_ACT2)"}
  ddv_rod_stiffness: {value: 1000000, unit: lbf/in, source: "assumption: DDV piston-rod stiffness K_RD"}
  rod_stiffness: {value: 100000, unit: lbf/in, source: "Nam & Hong 2002, Sec. 4.2: K_RL = 100,000 lbf/in"}
  amplifier_gain: {value: 4.28271, unit: mA/V, source: "calibrated: dlsq calibrate (priority headline, seed 1; docs/calibration.md), bounds [2, 16] mA/V: servo-amplifier transconductance: the valve's 40 mA rated current is reached with 2.5-20 V of controller output (a +/-10 V output stage reaches it at >= 4 mA/V)"}
  supply_pressure: {value: 3000, unit: psi, source: "Nam & Hong 2002, Sec. 2.2: 3000 psi"}
  rated_current: {value: 40.0, unit: mA, source: "assumption: D761 rated current, the spool-travel limit"}

controller:
  name: "Phase-lead force controller K(s)"
  source: "Nam & Hong 2002, Eq. 12"
  unit: V/lbf
  frequency_unit: rad/s
  gain: 0.000846
  zeros: [{corner: 66.4}]
  poles: [{corner: 664.1}]

tracking_bounds:
  lower:
    name: "Lower tracking bound T_L(s)"
    source: "Nam & Hong 2002, Eq. 9"
    unit: "1"
    frequency_unit: rad/s
    gain: 0.99
    zeros: []
    poles: [{corner: 220}, {corner: 280}, {corner: 2200}]
  upper:
    name: "Upper tracking bound T_U(s)"
    source: "Nam & Hong 2002, Eq. 9"
    unit: "1"
    frequency_unit: rad/s
    gain: 1.01
    zeros: [{corner: 242}, {corner: 528}]
    poles: [{wn: 220, zeta: 0.8}, {corner: 990}, {corner: 2200}]

# Aircraft-integrated simulation of Sec. 4.2 (models/integrated.py, docs/integrated-simulation.md).
aircraft:
  description: >-
    Statically unstable fighter, short-period model of Eq. 13 at Mach 0.9 / sea level, n_z command
    law of Fig. 1 with our gains, DDV taileron actuator of Eqs. 2-6 with our loop gains.
  flight_condition:
    mach: {value: 0.9, unit: "1", source: "Nam & Hong 2002, Sec. 4.2: Mach 0.9"}
    altitude: {value: 0, unit: m, source: "Nam & Hong 2002, Sec. 4.2: sea level (ISA; speed and dynamic pressure computed, not typed)"}
  short_period:
    z_w: {value: -2.9367, unit: "1/s", source: "Nam & Hong 2002, Eq. 13, 1/s; sign read negative (docs/paper-readings.md)"}
    m_alpha: {value: 27.7276, unit: "1/s^2", source: "Nam & Hong 2002, Eq. 13, 1/s^2; positive: statically unstable as the paper states"}
    m_q: {value: -0.5582, unit: "1/s", source: "Nam & Hong 2002, Eq. 13, 1/s; sign read negative (docs/paper-readings.md)"}
    z_delta_over_v: {value: -0.0087, unit: "(rad/s)/deg", source: "Nam & Hong 2002, Eq. 13, (rad/s)/deg; sign read negative (docs/paper-readings.md)"}
    m_delta: {value: -1.5682, unit: "(rad/s^2)/deg", source: "Nam & Hong 2002, Eq. 13, (rad/s^2)/deg; sign read negative: trailing-edge-down deflection pitches nose down (docs/paper-readings.md)"}
  hinge_moment:
    wing_area: {value: 43200, unit: in^2, source: "assumption: F-16-class main wing, 300 ft^2 (Eq. 1 normalises by the main wing's S)"}
    mean_chord: {value: 135.84, unit: in, source: "assumption: F-16-class mean aerodynamic chord, 11.32 ft"}
    ch_alpha: {value: 0.0093, unit: "1", source: "assumption: per rad, referred to the wing's S c_bar; 0.6 x ch_delta (tail downwash factor 1 - d epsilon/d alpha = 0.6); positive opposes positive travel (Eq. 6 sign)"}
    ch_delta: {value: 0.0155, unit: "1", source: "assumption: per rad, referred to the wing's S c_bar: taileron C_h_delta = 0.15/rad on its own 54 ft^2 x 6.5 ft, scaled by (54 x 6.5)/(300 x 11.32); puts the 1 g hinge moment near 7,000 lbf in, inside the paper's 100-10,000 range (Sec. 2.1), read as lbf in (DLS-SYS-001 reads lbf; docs/integrated-simulation.md)"}
    horn_radius: {value: 5.0, unit: in, source: "assumption: taileron actuator horn radius R_H (Eq. 6), both actuators act at R_H"}
  pitch_law:
    g_nz: {value: 0.9, unit: "1", source: "design: deg per g; models.pitch_design.design_pitch_law on the calibrated rig (LQR Q = diag(100, 1, 10), R = 1, input scaled by the surface's static gain k_s = 0.802 under the hinge moment), rounded to 2 significant figures (docs/integrated-simulation.md)"}
    g_q: {value: 11, unit: "1", source: "design: deg per rad/s; models.pitch_design.design_pitch_law on the calibrated rig (LQR Q = diag(100, 1, 10), R = 1, input scaled by the surface's static gain k_s = 0.802 under the hinge moment), rounded to 2 significant figures (docs/integrated-simulation.md)"}
    g_i: {value: 3.2, unit: "1", source: "design: deg per (g s); models.pitch_design.design_pitch_law on the calibrated rig (LQR Q = diag(100, 1, 10), R = 1, input scaled by the surface's static gain k_s = 0.802 under the hinge moment), rounded to 2 significant figures (docs/integrated-simulation.md)"}
    paf_zero: {value: 30, unit: rad/s, source: "design: phase-advance filter zero; models.pitch_design.design_pitch_law picks it from w_z in {10, 20, 30}, w_p in {40, 60, 100} rad/s (largest smaller gain margin with >= 6 dB / 45 deg, docs/integrated-simulation.md)"}
    paf_pole: {value: 60, unit: rad/s, source: "design: phase-advance filter pole; models.pitch_design.design_pitch_law picks it from w_z in {10, 20, 30}, w_p in {40, 60, 100} rad/s (largest smaller gain margin with >= 6 dB / 45 deg, docs/integrated-simulation.md)"}
  ddv:
    piston_area: {value: 2.0, unit: in^2, source: "assumption: tandem DDV, 2 in^2 per hydraulic system (2 x 2 x 3000 psi = 12,000 lbf stall); with K_ACT1 = 300,000 lbf/in it implies V_t/(4 beta) = A^2/K_ACT1 = 1.3e-5 in^3/psi"}
    flow_gain: {value: 1.0, unit: in^3/s/mA, source: "assumption: DDV flow gain per system, spool opening expressed in equivalent mA"}
    spool_frequency: {value: 80, unit: Hz, source: "assumption: closed spool-position (inner) loop of a DDV, Eq. 2 with K_fv feedback"}
    spool_damping: {value: 0.7, unit: "1", source: "assumption: inner-loop damping"}
    outer_loop_gain: {value: 126, unit: "1", source: "design: mA per in of ram (LVDT) error (G_OUT) = round(2 pi 10 Hz A / K_qD), models.pitch_design.ddv_outer_loop_gain; velocity constant 63 1/s: the ram loop has a 12.6 Hz bandwidth on the calibrated mechanics, the surface 11.3 Hz (docs/integrated-simulation.md)"}
