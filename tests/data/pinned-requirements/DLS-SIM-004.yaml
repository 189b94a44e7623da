id: DLS-SIM-004
title: Spread of the replicated hinge moment over the valve conditions
text: >-
  During a 1 g normal-load-factor step command with the aircraft dynamics in the loop, the
  replicated hinge moment of every servo-valve condition in the uncertainty set shall stay within
  3 % of the peak demanded hinge moment of the replicated moment obtained with the nominal valve.
source: Nam & Hong 2002, Sec. 4.2 (Fig. 9)
rationale: >-
  The paper's claim for its QFT design: only a relatively small variation of the replicated hinge
  moment results even for the extreme changes of the servo-valve dynamics. "Small" is quantified
  by OUR engineering judgement as 3 % of the peak demand (so any two valve conditions differ by at
  most 6 %), set before any simulation was run. Nonlinear variant.
derived_from: [DLS-SYS-001]
verification:
  method: simulation
  check: hinge_moment_spread
  of: integrated_simulation
  criterion: {op: "<=", value: 3, unit: "%"}
  scope: {nominal: true, vertices: true, random: 16, seed: 7, worst_case_search: false}
  options: {variant: nonlinear, command_g: 1.0, duration_s: 3.0}
