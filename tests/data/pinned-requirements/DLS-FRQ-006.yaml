id: DLS-FRQ-006
title: Tracking bounds to 200 Hz
text: >-
  The closed-loop magnitude |T(jw)| shall lie between the tracking bounds T_L and T_U of Eq. 9,
  T_L <= |T| <= T_U, at every frequency up to 200 Hz, for every servo-valve condition in the
  uncertainty set.
source: Nam & Hong 2002, Eq. 9, Sec. 3.1 and 4.1 (Fig. 7)
rationale: >-
  The bounds encode the bandwidth, overshoot and steady-state specifications in the frequency
  domain (Sec. 3.1). The paper reports that the eight extreme cases lie almost within the bounds
  up to 200 Hz and leave them slightly around 10 Hz, so this requirement is expected to be tight;
  above 200 Hz leaving the bounds is judged favourable and is not required.
derived_from: [DLS-SYS-001]
verification:
  method: analysis
  check: tracking_envelope
  of: closed_loop
  criterion: {op: "<=", value: 0, unit: dB}
  scope: {nominal: true, vertices: true, random: 2000, seed: 1, worst_case_search: true}
  options: {band_hz: 200}
