id: DLS-SIM-003
title: RMS hinge-moment replication error in the 1 g pull-up
text: >-
  During a 1 g normal-load-factor step command with the aircraft dynamics in the loop, the RMS
  difference between replicated and demanded hinge moment over the 3 s manoeuvre shall not exceed
  5 % of the peak demanded hinge moment, for every servo-valve condition in the uncertainty set.
source: Nam & Hong 2002, Sec. 4.2 (Fig. 9)
rationale: >-
  Complements the peak limit of DLS-SIM-002: a short error spike is tolerable, a persistent one is
  not. The 5 % RMS limit is OUR engineering judgement, set before any simulation was run; the
  paper states no number. Nonlinear variant.
derived_from: [DLS-SYS-001]
verification:
  method: simulation
  check: hinge_moment_rms_error
  of: integrated_simulation
  criterion: {op: "<=", value: 5, unit: "%"}
  scope: {nominal: true, vertices: true, random: 16, seed: 7, worst_case_search: false}
  options: {variant: nonlinear, command_g: 1.0, duration_s: 3.0}
