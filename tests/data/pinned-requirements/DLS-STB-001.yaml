id: DLS-STB-001
title: Closed-loop stability
text: >-
  The closed-loop force control system shall be asymptotically stable (every pole of the feedback
  loop in the open left half-plane) for every servo-valve condition in the uncertainty set.
source: Nam & Hong 2002, Sec. 3.2 (QFT design over the plant family of Eq. 7)
rationale: >-
  Every other specification presupposes a stable loop; the pre-filter F(s) is fixed and stable,
  so stability is decided by the roots of the characteristic polynomial den(L) + num(L).
derived_from: [DLS-SYS-001]
verification:
  method: analysis
  check: stability
  of: closed_loop
  criterion: {op: "<", value: 0, unit: rad/s}
  scope: {nominal: true, vertices: true, random: 2000, seed: 1, worst_case_search: true}
