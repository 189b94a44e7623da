# The paper's own accepted deviation from the 2 dB M-circle requirement (DLS-FRQ-005).
# This is the AUTHORS' design acceptance as published, not an independent approval: a
# qualification that relies on it must say so (the report lists it under "Deviations").
# Optional: pass it with `dlsq qualify --waivers waivers/nam-hong-2002-authors-mcircle.yaml`.
requirement: DLS-FRQ-005
scope:
  description: >-
    the 904 rad/s template slightly penetrating the 2 dB M-circle (Nam & Hong 2002, Sec. 3.2, Fig. 6);
    band = between the neighbouring template frequencies; assumption: "slightly" read as at most
    0.5 dB beyond the circle (a larger miss is not what the authors accepted)
  frequency_rad_s: [514.8, 1198]
  max_exceedance: 0.5
justification: >-
  The authors state that the 904 rad/s template slightly penetrates the 2 dB M-circle and accept
  it as having "no significant impact on gain or phase margin" (Sec. 3.2). The margins themselves
  are verified separately by DLS-FRQ-003 (gain margin >= 5 dB) and DLS-FRQ-004 (phase margin >= 45 deg).
approved_by: "Nam & Hong (2002), authors' design acceptance — not an independent approval"
date: 2002-05-01
expires: 2027-12-31
source: "Y. Nam, S. K. Hong, Control Engineering Practice 10 (2002) 549-558, Sec. 3.2; date: issue 10(5), May 2002; expiry: suite choice (review at the next qualification campaign)"
