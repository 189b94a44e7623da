id: DLS-TIM-001
title: Step overshoot
text: >-
  The peak overshoot of the closed-loop force step response shall be less than 1.5 % for every
  servo-valve condition in the uncertainty set.
source: Nam & Hong 2002, Sec. 3.1
rationale: >-
  The paper states the spec on the closed loop's step response without naming the reference.
  Overshoot is measured against the response's own final value (the classical definition, as
  python-control's step_info): the steady-state offset is bounded separately by DLS-FRQ-002, so
  measuring against the command would let a low DC gain hide overshoot (or a high one invent it).
  Together the two bound the peak to below (1 + 0.015)(1 + 0.01) of the command.
derived_from: [DLS-SYS-001]
verification:
  method: analysis
  check: overshoot
  of: closed_loop
  criterion: {op: "<", value: 1.5, unit: "%"}
  scope: {nominal: true, vertices: true, random: 300, seed: 1, worst_case_search: true}
  options: {reference: final_value}
