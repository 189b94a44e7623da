id: DLS-SIM-001
title: Augmented aircraft reaches the 1 g command
text: >-
  With the load simulator in the loop, the pitch-augmented aircraft shall be stable and its normal
  load factor shall settle within 5 % of a 1 g step command no later than 2.0 s after the command,
  for every servo-valve condition in the uncertainty set.
source: Nam & Hong 2002, Sec. 4.2 (Eq. 13, Fig. 1, Fig. 9)
rationale: >-
  The Sec. 4.2 simulation is only meaningful if the integrated system (unstable airframe, pitch law,
  DDV actuator, load actuator and force loop) is stable and flies the manoeuvre. The paper gives no
  numbers for it: the 5 % band and the 2.0 s limit are OUR engineering judgement for a fighter's
  n_z step response (short-period settling of about 1-2 s), set before any simulation was run.
  Linear variant: stability is a property of the linearised coupled loop.
derived_from: [DLS-SYS-001]
verification:
  method: simulation
  check: nz_command_settling
  of: integrated_simulation
  criterion: {op: "<=", value: 2.0, unit: s}
  scope: {nominal: true, vertices: true, random: 16, seed: 7, worst_case_search: false}
  options: {variant: linear, band_pct: 5.0, command_g: 1.0, duration_s: 3.0}
