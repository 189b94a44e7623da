"""Exact, rig-independent loop metrics: ``evaluate(metric, open_loop=(num, den), ...)``.

Modules: ``polynomials`` (batched coefficient algebra, |p(jw)|^2 in w^2), ``roots`` (scaled
companion roots, bracketed real positive crossings), ``clusters`` (nearly repeated roots
re-solved), ``frequency`` (crossings and extrema over 0 <= w < inf), ``frequency_parts`` (its
building blocks), ``frequency_axis`` (the 40-digit paths: features on the axis), ``frequency_gain`` and
``gain_exact`` (gain crossings, decided exactly where floats cannot), ``screen`` (the loops refused:
non-finite, improper, ill-posed), ``step_response`` (exact modal step responses), ``step_grid`` and ``step_metrics``
(overshoot and settling time on mode-set grids), ``api`` (the stability gate and
:func:`evaluate`).
Definitions and tolerances: docs/metrics.md.
"""
from dlsq.verification.metrics.api import (CHUNK_ROWS, MARGINAL_TOLERANCE, METRICS, OPTIONS, UNITS, Result,
                                           closed_loop_poles, evaluate, stability_gate)

__all__ = ["evaluate", "Result", "METRICS", "UNITS", "OPTIONS", "MARGINAL_TOLERANCE", "CHUNK_ROWS", "closed_loop_poles",
           "stability_gate"]
