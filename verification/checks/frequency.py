"""Frequency-domain checks (Sec. 2.1/3.1 specifications): thin adapters over ``verification.metrics``.

Every metric is computed exactly over the whole axis 0 <= w < inf: crossings and extrema are the
real positive roots of polynomials in w^2, located by their eigenvalues and refined by bisection
on a well-conditioned evaluation (see ``verification.metrics.frequency`` and docs/metrics.md).
A frequency-domain metric of an unstable or marginal closed loop is meaningless, so such samples
are invalid (they fail) with the offending pole in the reason; their value is still computed
formally from the frequency response, for evidence only.
"""
from __future__ import annotations

from dlsq.verification.checks.adapter import DEPRECATED_GRID_NOTE, kernel_options, metric_check, rig_metric
from dlsq.verification.registry import Domain, Metric, Option

__all__ = ["bandwidth", "steady_state_error", "gain_margin", "phase_margin", "m_circle_peak", "tracking_envelope"]


def _grid_options(points: int = 2000) -> dict:
    return {
        "grid_points": Option(int, points, DEPRECATED_GRID_NOTE, domain=Domain(ge=2)),
        "grid_min_rad_s": Option(float, 0.1, DEPRECATED_GRID_NOTE, domain=Domain(gt=0)),
        "grid_max_rad_s": Option(float, 1.0e5, DEPRECATED_GRID_NOTE, domain=Domain(gt=0)),
    }


# ---------------------------------------------------------------------------------------------
@metric_check("bandwidth", targets=("closed_loop",), kind="frequency", options=_grid_options(), certifier="bandwidth",
              figures=("bode",))
def bandwidth(rig, samples, *, target, options) -> Metric:
    """Closed-loop bandwidth: first frequency where |T(jw)| has dropped drop_db below |T(0)| (Hz).

    Definition: T = F L/(1+L) (Eqs. 7-11), |T(0)| = |num_T(0)/den_T(0)| from the coefficients.
    w_b = the smallest w > 0 where |T(jw)| falls below |T(0)| 10^(-drop_db/20) (default 3 dB), so
    a dip below the level counts even if |T| recovers later, however narrow.  Computed exactly: the
    crossings are the real positive roots of |num_T(jw)|^2 - c^2 |den_T(jw)|^2, a polynomial in w^2,
    refined by bisection on log|T(jw)| - log c to 4e-16 relative.  Value w_b / 2 pi; +inf (valid,
    extra ``note``) if |T| never drops below the level.  at_rad_s = w_b.  Invalid: closed loop
    unstable or marginal; T(0) = 0.  Extra: ``dc_gain`` T(0).
    """
    return rig_metric("bandwidth", rig, samples, **kernel_options("bandwidth", options))


# ---------------------------------------------------------------------------------------------
@metric_check("steady_state_error", targets=("closed_loop",), kind="frequency", certifier="steady_state_error",
              figures=("bode", "step"))
def steady_state_error(rig, samples, *, target, options) -> Metric:
    """Steady-state error of the unit-step response: 100 |1 - T(0)| (%).

    Definition: T(0) = num_T[-1] / den_T[-1], the ratio of the constant coefficients of
    T = F L/(1+L) (exact DC gain).  Invalid if the closed loop is unstable or marginal (no steady
    state).  at_rad_s = 0.  Extra: ``dc_gain`` T(0).
    """
    return rig_metric("steady_state_error", rig, samples)


# ---------------------------------------------------------------------------------------------
@metric_check("gain_margin", targets=("open_loop",), kind="frequency", options=_grid_options(),
              certifier="gain_margin", figures=("nichols",))
def gain_margin(rig, samples, *, target, options) -> Metric:
    """Gain margin: smallest gain INCREASE (dB) that puts a closed-loop pole on the jw axis.

    Definition: with L = G P (Eqs. 7-10) scaled by k > 0, 1 + k L(jw) = 0 needs L(jw) = -1/k real
    negative: at a phase crossing (Im L = 0, Re L < 0), at w = 0 if L(0) < 0, or as w -> inf if a
    biproper L tends to a negative constant (a pole passes through infinity).  Phase crossings are
    the real positive roots of Im(num_L(jw) conj den_L(jw)) / w, a polynomial in w^2, refined by
    bisection on sin(angle L) to 4e-16 relative.  Gain margin = min over the crossings with k > 1
    of 20 log10 k = -20 log10|L|; +inf if there is none (no gain increase destabilises the loop);
    at_rad_s = that crossing (0, inf, or NaN if none).  Crossings with k < 1 give the gain-REDUCTION
    margin of a conditionally stable loop (it goes unstable if the gain falls by 20 log10|L| dB):
    extra ``gain_reduction_margin_db`` (the smallest; NaN if none).  Invalid: closed loop unstable
    or marginal.  Extra: ``phase_crossings`` (count, including w = 0 and inf).
    """
    return rig_metric("gain_margin", rig, samples)


# ---------------------------------------------------------------------------------------------
@metric_check("phase_margin", targets=("open_loop",), kind="frequency", options=_grid_options(),
              certifier="phase_margin", figures=("nichols",))
def phase_margin(rig, samples, *, target, options) -> Metric:
    """Phase margin: min over all gain crossings |L(jw)| = 1 of 180 deg + angle L (deg).

    Definition: L = G P (Eqs. 7-10).  Gain crossings are the real positive roots of
    |num_L(jw)|^2 - |den_L(jw)|^2, a polynomial in w^2, refined by bisection on log|L(jw)| to
    4e-16 relative, at any frequency.  At each crossing PM = 180 + angle L(jw) wrapped into
    (-180, 180]; the metric is the minimum over all crossings, at_rad_s its frequency.  No gain
    crossing: no phase lag can destabilise the loop, value +inf (valid), at_rad_s NaN.  Invalid:
    closed loop unstable or marginal; |L| = 1 at every frequency.  Extra: ``gain_crossings`` (count).
    """
    return rig_metric("phase_margin", rig, samples)


# ---------------------------------------------------------------------------------------------
@metric_check("m_circle_peak", targets=("complementary",), kind="frequency", options=_grid_options(),
              certifier="m_circle_peak", figures=("nichols",))
def m_circle_peak(rig, samples, *, target, options) -> Metric:
    """Peak of the M-circle quantity: max over w of 20 log10|L/(1+L)| (dB); spec <= 2 dB (Sec. 3.1).

    Definition: L = G P (Eqs. 7-10); the supremum over 0 <= w < inf of |L(jw)/(1+L(jw))| =
    |num_L / (den_L + num_L)|, taken over w = 0, w -> inf and every stationary point: the real
    positive roots of A'B - AB' (A = |num_L(jw)|^2, B = |den_L + num_L|^2, polynomials in w^2),
    refined by bisection on d/dw log|L/(1+L)|, so a narrow resonance beside a broader one is found.
    at_rad_s is the peak frequency (0 or inf at an end).  Invalid if the closed loop is unstable or
    marginal.
    """
    return rig_metric("m_circle_peak", rig, samples)


# ---------------------------------------------------------------------------------------------
@metric_check("tracking_envelope", targets=("closed_loop",), kind="frequency", certifier="tracking_envelope",
              figures=("bode",), options={
    "grid_points": Option(int, 2000, DEPRECATED_GRID_NOTE, domain=Domain(ge=2)),
    "grid_min_rad_s": Option(float, 0.1, DEPRECATED_GRID_NOTE, domain=Domain(gt=0)),
})
def tracking_envelope(rig, samples, *, target, options) -> Metric:
    """Worst excursion of |T| outside the tracking bounds T_L..T_U (Eq. 9) over the band (dB).

    Definition: e(w) = max(20 log10|T_L(jw)| - 20 log10|T(jw)|, 20 log10|T(jw)| - 20 log10|T_U(jw)|)
    with T = F L/(1+L) (Eqs. 7-11); e > 0 means outside the envelope by that many dB.  Metric: max
    of e over 0 <= w <= 2 pi band_hz (default 200 Hz).  The maximum of the larger of two smooth
    branches lies at an end of the band or at a stationary point of the branch that is larger
    there: every stationary point of |T_L/T| and |T/T_U| in the band (real positive roots of the
    derivative polynomials in w^2, refined by bisection) and both ends are evaluated.  at_rad_s is
    where; extra ``side``: "below T_L" or "above T_U" there.  Criterion: <= 0 dB.  Invalid if the
    closed loop is unstable or marginal.
    """
    return rig_metric("tracking_envelope", rig, samples, **kernel_options("tracking_envelope", options))
