id: DLS-SIM-005
title: Load-actuator travel follows the DDV travel
text: >-
  During a 1 g normal-load-factor step command with the aircraft dynamics in the loop, the load
  actuator's travel at the surface horn shall follow the DDV actuator's ram travel within 10 % of
  the peak DDV travel, for every servo-valve condition in the uncertainty set.
source: Nam & Hong 2002, Sec. 4.2 (Fig. 9, second plot; Fig. 4B sign convention)
rationale: >-
  The paper: the DDV (Y_P) and the load actuator ((x_A)_L) move almost the same distance, as they
  should; the difference is the DDV rod's compression under the load. "Almost the same" is
  quantified by OUR engineering judgement as 10 % of the peak travel, set before any simulation
  was run. Linear variant.
derived_from: [DLS-SYS-001]
verification:
  method: simulation
  check: travel_following_error
  of: integrated_simulation
  criterion: {op: "<=", value: 10, unit: "%"}
  scope: {nominal: true, vertices: true, random: 16, seed: 7, worst_case_search: false}
  options: {variant: linear, command_g: 1.0, duration_s: 3.0}
