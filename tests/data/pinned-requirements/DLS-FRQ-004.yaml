id: DLS-FRQ-004
title: Phase margin
text: >-
  The force loop L = G P shall have a phase margin of at least 45 degrees for every servo-valve
  condition in the uncertainty set.
source: Nam & Hong 2002, Sec. 3.1
rationale: Robustness to unmodelled delay and phase lag of the hydraulics and electronics.
derived_from: [DLS-SYS-001]
verification:
  method: analysis
  check: phase_margin
  of: open_loop
  criterion: {op: ">=", value: 45, unit: deg}
  scope: {nominal: true, vertices: true, random: 2000, seed: 1, worst_case_search: true}
