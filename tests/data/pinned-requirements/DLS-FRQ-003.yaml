id: DLS-FRQ-003
title: Gain margin
text: >-
  The force loop L = G P shall have a gain margin of at least 5 dB for every servo-valve
  condition in the uncertainty set.
source: Nam & Hong 2002, Sec. 3.1
rationale: >-
  Robustness to loop-gain variation beyond the modelled flow-gain spread (supply pressure,
  amplifier drift); the 1700 rad/s controller pole is placed for it (Sec. 3.2).
derived_from: [DLS-SYS-001]
verification:
  method: analysis
  check: gain_margin
  of: open_loop
  criterion: {op: ">=", value: 5, unit: dB}
  scope: {nominal: true, vertices: true, random: 2000, seed: 1, worst_case_search: true}
