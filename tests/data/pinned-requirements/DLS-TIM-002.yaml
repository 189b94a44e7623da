id: DLS-TIM-002
title: Step settling time (2 %), informative
text: >-
  The settling time to within 2 % of the final value of the closed-loop force step response shall
  be measured and reported for every servo-valve condition in the uncertainty set, and the
  response shall settle.
source: Nam & Hong 2002, Sec. 4.1 and Fig. 8 (settling time compared between QFT and lead designs)
rationale: >-
  The paper compares settling times of the QFT and lead designs (Fig. 8) but states no settling-time
  specification, so no limit is invented here: the value is informative for the report, and the
  requirement fails only where the loop is unstable or the response does not settle within the
  check's horizon (its duration_s option).
derived_from: [DLS-SYS-001]
verification:
  method: inspection
  check: settling_time
  of: closed_loop
  scope: {nominal: true, vertices: true, random: 300, seed: 1, worst_case_search: false}
  options: {band_percent: 2.0}
