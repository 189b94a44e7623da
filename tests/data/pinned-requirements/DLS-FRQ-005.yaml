id: DLS-FRQ-005
title: 2 dB M-circle
text: >-
  Every loop gain of the uncertainty set shall lie outside the 2 dB M-circle on the Nichols chart,
  i.e. the peak of |L/(1+L)| over frequency shall not exceed 2 dB.
source: Nam & Hong 2002, Sec. 3.1 and 3.2 (Fig. 6)
rationale: >-
  The paper takes the 2 dB M-circle as its sufficient condition for the 5 dB gain and 45 degree
  phase margins; it reports that the 904 rad/s template slightly penetrates the circle, so this
  requirement is expected to be tight.
derived_from: [DLS-SYS-001, DLS-FRQ-003, DLS-FRQ-004]
verification:
  method: analysis
  check: m_circle_peak
  of: complementary
  criterion: {op: "<=", value: 2, unit: dB}
  scope: {nominal: true, vertices: true, random: 2000, seed: 1, worst_case_search: true}
