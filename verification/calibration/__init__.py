"""Calibration of the load-actuator parameters the paper does not give (``dlsq calibrate``).

``evidence``: the paper's claims about its own design as named, scaled residuals, evaluated for a
population of candidate parameter sets with the same metric kernel the checks qualify against
(``verification.metrics``); ``fit``: the seeded differential-evolution search over them.  It sits
in ``verification`` because it applies the metric kernel; ``models`` stays the physics alone.
"""
