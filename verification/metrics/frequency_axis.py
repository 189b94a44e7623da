"""Extended-precision (mpmath) path of the frequency metrics for a feature within working precision
of the jw axis (a zero of T or L on the axis): the peak next to it and the phase crossing at it.
Split from :mod:`dlsq.verification.metrics.frequency`, which uses these functions.  (Gain crossings
that floats cannot decide -- |L| touching or flat at 1 -- are decided exactly instead:
:mod:`~dlsq.verification.metrics.frequency_gain`, :mod:`~dlsq.verification.metrics.gain_exact`.)
"""
from __future__ import annotations

from dlsq.verification.metrics.extended import mp
import numpy as np

__all__ = ["AXIS_DIGITS"]


#: digits of the extended-precision path for a feature within working precision of the axis
AXIS_DIGITS = 40


def _mp_row(p, row):
    c = [mp.mpf(float(x)) for x in (p[row] if p.shape[0] > 1 else p[0])]
    while len(c) > 1 and c[0] == 0:
        c = c[1:]
    return c


def _mp_ev(c, s):
    out = mp.mpc(0)
    for a in c:
        out = out * s + a
    return out


def _mp_axis_root(c, w):
    """The root z of the polynomial c (mp, descending) nearest j w, by Newton in AXIS_DIGITS digits
    (None if Newton does not converge)."""
    dc = [a * (len(c) - 1 - i) for i, a in enumerate(c[:-1])]
    z = mp.mpc(0, w)
    for _ in range(200):
        f, df = _mp_ev(c, z), _mp_ev(dc, z)
        if f == 0:
            return z
        if df == 0:
            return None
        step = f / df
        z -= step
        if abs(step) <= mp.mpf(10) ** (-AXIS_DIGITS + 3) * abs(z):
            return z
    return None


def _near_axis_peak(a_factors, b_factors, row, w):
    """(value, at) of the peak of |a(jw)/b(jw)| (a, b given as lists of factor rows) at a zero
    z = -sigma + j omega of b within working precision of the axis (found near w), in
    AXIS_DIGITS-digit arithmetic: +inf if z is on the axis (sigma = 0 to those digits), else |a/b|
    at omega (the stationary point is omega + O(sigma^2)).  Factor-wise, so a zero of one factor
    that is exactly on the axis stays there (a float product would move it off by rounding)."""
    with mp.workdps(AXIS_DIGITS):
        best = None
        for f in b_factors:
            c = _mp_row(f, row)
            if len(c) < 2:
                continue
            z = _mp_axis_root(c, w)
            if z is not None and (best is None or abs(z - mp.mpc(0, w)) < abs(best - mp.mpc(0, w))):
                best = z
        if best is None:
            return np.inf, w
        om = abs(best.imag)
        if abs(best.real) <= mp.mpf(10) ** (-AXIS_DIGITS + 5) * abs(best):
            return np.inf, float(om)
        jw = mp.mpc(0, om)
        num, den = mp.mpf(1), mp.mpf(1)
        for f in a_factors:
            num *= abs(_mp_ev(_mp_row(f, row), jw))
        for f in b_factors:
            den *= abs(_mp_ev(_mp_row(f, row), jw))
        return (float(num / den) if den != 0 else np.inf), float(om)


def _near_axis_phase_crossing(num, den, row, w):
    """The phase crossing of L = num/den at a zero of num within working precision of the axis
    (found near w), in AXIS_DIGITS digits: L(j w_c) (complex) and w_c, or None if the zero is on the
    axis (L = 0 there: no crossing at a finite gain) or no crossing is bracketed beside it."""
    with mp.workdps(AXIS_DIGITS):
        cn, cd = _mp_row(num, row), _mp_row(den, row)
        z = _mp_axis_root(cn, w)
        if z is None or abs(z.real) <= mp.mpf(10) ** (-AXIS_DIGITS + 5) * abs(z):
            return None
        om, sg = abs(z.imag), abs(z.real)

        def f(x):
            jx = mp.mpc(0, x)
            return mp.im(_mp_ev(cn, jx) * mp.conj(_mp_ev(cd, jx)))

        lo, hi = om - 1e6 * sg, om + 1e6 * sg
        flo, fhi = f(lo), f(hi)
        if flo == 0 or fhi == 0 or (flo > 0) == (fhi > 0):
            return None
        for _ in range(4 * AXIS_DIGITS):
            mid = (lo + hi) / 2
            fm = f(mid)
            if fm == 0:
                lo = hi = mid
                break
            if (fm > 0) == (flo > 0):
                lo, flo = mid, fm
            else:
                hi = mid
        wc = (lo + hi) / 2
        jx = mp.mpc(0, wc)
        lv = _mp_ev(cn, jx) / _mp_ev(cd, jx)
        return complex(lv), float(wc)
