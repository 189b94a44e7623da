id: DLS-SIM-002
title: Peak hinge-moment replication error in the 1 g pull-up
text: >-
  During a 1 g normal-load-factor step command with the aircraft dynamics in the loop, the
  replicated hinge moment shall differ from the demanded one by at most 10 % of the peak demanded
  hinge moment at any time, for every servo-valve condition in the uncertainty set.
source: Nam & Hong 2002, Sec. 4.2 (Fig. 9)
rationale: >-
  The purpose of the rig is to put the flight hinge moment on the actuator under test. The paper
  shows a visible mismatch (Fig. 9) caused by the load actuator not quite following the DDV travel
  and gives no number; the 10 % peak limit is OUR engineering judgement (a dynamic load error that
  does not change the DDV's loaded behaviour materially), set before any simulation was run.
  Nonlinear variant: square-root valve flow at 3000 psi and the spool-travel limit.
derived_from: [DLS-SYS-001]
verification:
  method: simulation
  check: hinge_moment_peak_error
  of: integrated_simulation
  criterion: {op: "<=", value: 10, unit: "%"}
  scope: {nominal: true, vertices: true, random: 16, seed: 7, worst_case_search: false}
  options: {variant: nonlinear, command_g: 1.0, duration_s: 3.0}
