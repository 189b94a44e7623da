id: DLS-VAL-001
title: Load-actuator model against a PRBS test log (Fig. 5 path)
text: >-
  The magnitude of the load actuator's displacement per volt measured with a band-limited PRBS of
  1.8 V peak to peak shall lie within 0.5 dB of the model's envelope over the whole servo-valve
  uncertainty set, between 1 Hz and 100 Hz.
source: Nam & Hong 2002, Fig. 5 and Sec. 2.2 (model verified by experiment, agreement accepted 1-100 Hz)
rationale: >-
  A rig model is only as good as its agreement with the hardware. EXAMPLE ONLY: the log named here
  is SYNTHETIC, made by scripts/make_synthetic_prbs.py from the model itself at one interior valve
  point with sensor noise; it demonstrates the data path and is no evidence about any rig.
verification:
  method: test
  check: measured_frf
  of: displacement_per_volt
  data: {file: ../data/synthetic-prbs-displacement.csv, kind: time_series, input: command_v, output: displacement_in,
         synthetic: true}   # made from the model (scripts/make_synthetic_prbs.py): records say "synthetic"
  criterion: {op: "<=", value: 0.5, unit: dB}
  scope: {nominal: true, vertices: false}
  options: {band_hz: [1, 100], segment_s: 4}   # 4 s Welch segments: 0.25 Hz bins, 11 averages of the 24 s log
