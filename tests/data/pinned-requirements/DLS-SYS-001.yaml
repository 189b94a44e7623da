id: DLS-SYS-001
title: Hinge-moment replication on the ground
text: >-
  The dynamic load simulator shall replicate on the ground the aerodynamic hinge moment acting on
  the control surface, from 100 lbf to 10,000 lbf, with a demanded hinge-moment spectrum flat up to
  4-5 Hz, for every servo-valve condition in the uncertainty set of Eq. 7.
source: Nam & Hong 2002, Sec. 1 and 2.1
rationale: >-
  The purpose of the rig: the aircraft's actuator is tested under the load it will see in flight.
  The paper turns this into closed-loop force-loop specifications (stability, bandwidth, overshoot,
  steady-state error, stability margins and tracking bounds); this requirement is met when all of
  them are, so its verdict is the worst of its children's verdicts. Unit reading: the paper's
  "100-10,000 lbf in" is read here as a load of 100-10,000 lbf at the actuator (the rig's
  10,500 lbf stall force is sized for it, models/rigs/nam-hong-2002.yaml); the integrated
  simulation reads the same range as a hinge moment in lbf*in (docs/integrated-simulation.md),
  under which the 1 g load is about 1,600 lbf. Both readings are within the rig's capacity.
verification:
  method: decomposition
