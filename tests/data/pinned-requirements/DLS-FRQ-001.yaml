id: DLS-FRQ-001
title: Force-loop bandwidth
text: >-
  The closed-loop force control system shall have a -3 dB bandwidth of at least 35 Hz
  for every servo-valve condition in the uncertainty set.
source: Nam & Hong 2002, Sec. 2.1 and 3.1
rationale: >-
  Load replication about ten times faster than the 4-5 Hz bandwidth of the hinge-moment dynamics.
derived_from: [DLS-SYS-001]
verification:
  method: analysis
  check: bandwidth
  of: closed_loop
  criterion: {op: ">=", value: 35, unit: Hz}
  scope: {nominal: true, vertices: true, random: 2000, seed: 1, worst_case_search: true}
  options: {drop_db: 3.0}
