id: DLS-FRQ-002
title: Steady-state force error
text: >-
  The steady-state error of the closed-loop force response to a constant force command shall be
  less than 1 % of the command for every servo-valve condition in the uncertainty set.
source: Nam & Hong 2002, Sec. 3.1
rationale: >-
  The replicated hinge moment must settle on the demanded one; for a stable loop the error is
  |1 - T(0)| by the final-value theorem.
derived_from: [DLS-SYS-001]
verification:
  method: analysis
  check: steady_state_error
  of: closed_loop
  criterion: {op: "<", value: 1.0, unit: "%"}
  scope: {nominal: true, vertices: true, random: 2000, seed: 1, worst_case_search: true}
