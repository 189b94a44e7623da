id: DLS-QFT-001
title: QFT nominal loop on its Nichols-chart bounds
text: >-
  The nominal loop L0 = G P0 (P0: minimum flow gain, natural frequency and damping of Eq. 7) shall
  lie on or above the tracking bound at every tracking-bound frequency omega_B and outside the
  2 dB M-circle stability bound at every template frequency omega_T of Sec. 3.2, with the
  templates taken over the whole servo-valve uncertainty set.
source: Nam & Hong 2002, Sec. 3.2 (Fig. 6)
rationale: >-
  This is the QFT loop-shaping condition the controller of Eq. 10 was designed to: with the
  nominal loop above the tracking bounds the spread of |L/(1+L)| over the plant family stays
  within the width of the Eq. 9 envelope at omega_B, and with it outside the stability bounds
  every plant of the family stays outside the 2 dB M-circle at omega_T. It is a design-evidence
  requirement on discrete frequencies only; the robust requirements it serves (DLS-FRQ-005,
  DLS-FRQ-006) are verified on the plant family directly. The paper itself reports that the
  904 rad/s template slightly penetrates the M-circle, so this requirement is expected to be tight.
derived_from: [DLS-FRQ-005, DLS-FRQ-006]
verification:
  method: analysis
  check: qft_nominal_design
  of: nominal_loop
  criterion: {op: ">=", value: 0, unit: dB}
  scope: {nominal: true, vertices: false, worst_case_search: false}
  options: {}
