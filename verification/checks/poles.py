"""Pole-based checks: closed-loop stability (an adapter over ``verification.metrics``)."""
from __future__ import annotations

import numpy as np

from dlsq.models.servo_valve import as_samples
from dlsq.verification.checks.adapter import metric_check, rig_metric, tf_pair
from dlsq.verification.metrics import closed_loop_poles as _poles
from dlsq.verification.metrics.roots import pole_text, rightmost
from dlsq.verification.registry import Domain, Metric

__all__ = ["closed_loop_poles", "rightmost_closed_loop_pole", "instability_reasons", "stability"]


def closed_loop_poles(rig, samples) -> np.ndarray:
    """Poles of T = F L/(1+L) for every sample, (n, d) complex, rad/s (NaN padding).

    The roots of the characteristic polynomial den(L) + num(L) (computed from the unreduced
    products, so an unstable pole-zero cancellation between G and P would still show), plus the
    fixed poles of the pre-filter F.
    """
    x = as_samples(samples)
    pre = tf_pair(rig.prefilter)
    return _poles(rig.loops(x), None if pre is None else pre[1])


def rightmost_closed_loop_pole(rig, samples) -> np.ndarray:
    """The closed-loop pole with the largest real part per sample, (n,) complex, rad/s."""
    return rightmost(closed_loop_poles(rig, samples))


def instability_reasons(pole: np.ndarray) -> tuple:
    """Per-sample reason text where Re(pole) >= 0, else None (the ``Metric.reasons`` convention)."""
    return tuple(f"closed loop unstable: rightmost pole {pole_text(p)}" if p.real >= 0 else None
                 for p in pole)


@metric_check("stability", targets=("closed_loop",), kind="poles", certifier="stability", figures=("nichols",),
              limit=Domain(le=0), limit_reason="a limit above 0 rad/s admits a closed-loop pole in the open right "
              "half-plane, which the check exists to exclude")
def stability(rig, samples, *, target, options) -> Metric:
    """Real part of the rightmost closed-loop pole (rad/s); the loop is stable if it is negative.

    Definition: the poles of T = F L/(1+L) are the roots of the characteristic polynomial
    den(L)(s) + num(L)(s) (L = G P, Fig. 3, Eqs. 7-10, from unreduced coefficient products) and the
    fixed poles of F (Eq. 11).  Roots are the eigenvalues of the companion matrix of the
    polynomial rescaled by s = w0 x, w0 = the geometric mean of the root magnitudes, for all
    samples in one batched ``numpy.linalg.eigvals`` call.  Metric: max Re(p).  A pole within
    1e-9 relative of the jw axis (|Re p| <= 1e-9 |p|, or |p| <= 1e-9 max|p_k|: a pole at the
    origin) is marginal: the sample is then invalid (not stable, fails), and every other check of
    it is invalid too.  Extra: ``rightmost_pole`` (complex, rad/s).
    """
    return rig_metric("stability", rig, samples, frequency=False)
