"""Registered checks as thin adapters over ``verification.metrics.evaluate``: the rig's loop
coefficients in, a ``registry.Metric`` out (one implementation of every metric).

A check backed by a kernel metric is declared with :func:`metric_check`: its unit and the metric's
options (type, default, meaning, domain) come from the kernel's table (``metrics.UNITS``,
``metrics.OPTIONS``), never restated; the check adds only what is its own (targets, kind, options
the kernel does not take, certifier, figures)."""
from __future__ import annotations

import numpy as np

from dlsq.models.servo_valve import as_samples
from dlsq.verification.metrics import OPTIONS, UNITS, evaluate
from dlsq.verification.registry import Metric, register

__all__ = ["metric_check", "kernel_options", "rig_metric", "tf_pair", "DEPRECATED_GRID_NOTE"]

#: description of the grid / time-step options the exact metrics no longer use
DEPRECATED_GRID_NOTE = ("ignored (kept so existing requirement files stay valid): the metric is exact over the "
                        "whole axis")


def metric_check(name: str, *, targets: tuple, kind: str, options: dict | None = None, metric: str | None = None,
                 certifier: str | None = None, figures: tuple | dict = (), limit=None, limit_reason: str = ""):
    """``registry.register`` for a check backed by the kernel metric ``metric`` (default: ``name``):
    unit ``metrics.UNITS[metric]``, options ``metrics.OPTIONS[metric]`` plus the check's own
    ``options`` (which may not redeclare a kernel option)."""
    metric = metric or name
    if metric not in UNITS:
        raise ValueError(f"metric_check({name!r}): unknown metric {metric!r}; expected one of {', '.join(UNITS)}")
    own = dict(options or {})
    clash = sorted(set(own) & set(OPTIONS.get(metric, {})))
    if clash:
        raise ValueError(f"metric_check({name!r}): options {clash} are the metric's: declared in metrics.OPTIONS")
    return register(name, unit=UNITS[metric], targets=targets, kind=kind,
                    options={**OPTIONS.get(metric, {}), **own}, metric=metric, certifier=certifier, figures=figures,
                    limit=limit, limit_reason=limit_reason)


def kernel_options(metric: str, options: dict) -> dict:
    """The metric's own options (``metrics.OPTIONS[metric]``) out of a check's filled-in options."""
    return {k: options[k] for k in OPTIONS.get(metric, {}) if k in options}


def tf_pair(tf):
    """(num, den) arrays of a ``models.tf.RationalTF`` (None stays None)."""
    return None if tf is None else (tf.num_array, tf.den_array)


def rig_metric(name: str, rig, samples, *, frequency: bool = True, extra_at: str | None = None,
               **options) -> Metric:
    """``evaluate(name)`` on the rig's loops L = G P (Eqs. 7-10) with its pre-filter F (Eq. 11).

    ``frequency``: ``Result.at`` becomes ``Metric.at_rad_s``; otherwise it goes to extra ``extra_at``.
    """
    x = as_samples(samples) if np.asarray(samples).size else np.zeros((0, 3))
    if x.shape[0] == 0:
        return Metric(np.zeros(0), np.zeros(0, dtype=bool), (), None, {})
    lp = rig.loops(x)
    if name == "tracking_envelope":
        options = dict(options, lower=tf_pair(rig.lower_bound), upper=tf_pair(rig.upper_bound))
    r = evaluate(name, open_loop=(lp.open_num, lp.open_den), prefilter=tf_pair(rig.prefilter), **options)
    extra = dict(r.extra)
    if not frequency and extra_at:
        extra[extra_at] = r.at
    reasons = r.reason if any(v is not None for v in r.reason) else None
    return Metric(r.value, r.valid, reasons, r.at if frequency else None, extra)
