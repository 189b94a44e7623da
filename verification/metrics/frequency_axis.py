"""Extended-precision (mpmath) path of the frequency metrics for a feature within working precision
of the jw axis (a zero of T or L on the axis): the peak next to it and the phase crossing at it.
Split from :mod:`dlsq.verification.metrics.frequency`, which uses these functions.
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


#: |g(w_s)| <= TOUCH_DIGITS-digit relative zero at a stationary point w_s of g = |N|^2 - |D|^2 is a
#: double root of g (|L| touches 1 there); the float coefficients are exact, so a loop whose |L|
#: stays 1 ulp from 1 is not touching (g is then 1e-16 relative from 0, far above this)
TOUCH_DIGITS = 30


def _gain_gap(cn, cd, x):
    """(|cn(jx)|^2 - |cd(jx)|^2, |cn(jx)|^2 + |cd(jx)|^2) for mp coefficient lists, at the working
    precision: the sign of |L| - 1 and its scale."""
    jx = mp.mpc(0, x)
    a2, b2 = abs(_mp_ev(cn, jx)) ** 2, abs(_mp_ev(cd, jx)) ** 2
    return a2 - b2, a2 + b2


def _touch_point(num, den, row, w):
    """Decide, in AXIS_DIGITS digits, a stationary point of |L| = |num/den| found near ``w`` (rad/s)
    where |L| = 1 to float precision: the frequency of a double root of g(w) = |num(jw)|^2 -
    |den(jw)|^2 there (|L| touches 1), or of a crossing of a pair closer than the float scan can
    separate, or None (|L| stays on one side of 1: no gain crossing there).

    w is polished by Newton on g' (g'' from the same polynomial); then g(w_s) within TOUCH_DIGITS
    digits of 0 (relative to |num|^2 + |den|^2) is touching; otherwise a sign change of g within
    the distance sqrt(|2 g / g''|) (quadratic model, probed at 4x that, up to 1e-6 relative) is a
    pair of crossings, the nearer one bisected."""
    with mp.workdps(AXIS_DIGITS):
        cn, cd = _mp_row(num, row), _mp_row(den, row)
        parts = lambda x: _gain_gap(cn, cd, x)              # noqa: E731
        g = lambda x: parts(x)[0]                            # noqa: E731
        x = mp.mpf(w)
        for _ in range(60):
            d1, d2 = mp.diff(g, x, 1), mp.diff(g, x, 2)
            if d2 == 0:
                break
            step = d1 / d2
            if not abs(step) < 1e-3 * x:                      # Newton leaves the neighbourhood of w
                x = mp.mpf(w)
                break
            x -= step
            if abs(step) <= mp.mpf(10) ** (-AXIS_DIGITS + 5) * x:
                break
        gv, size = parts(x)
        if size == 0:
            return None
        if abs(gv) <= mp.mpf(10) ** -TOUCH_DIGITS * size:
            return float(x)
        d2 = mp.diff(g, x, 2)
        if d2 == 0 or (gv > 0) == (d2 > 0):                  # a minimum above 0 or a maximum below
            return None
        h = min(4 * mp.sqrt(abs(2 * gv / d2)), mp.mpf(1e-6) * x)
        for side in (-1, 1):
            far = x + side * h
            if (g(far) > 0) != (gv > 0):
                lo, hi = (x, far) if side > 0 else (far, x)
                glo = g(lo)
                for _ in range(4 * AXIS_DIGITS):
                    mid = (lo + hi) / 2
                    if (g(mid) > 0) == (glo > 0):
                        lo = mid
                    else:
                        hi = mid
                return float((lo + hi) / 2)
        return None


def _gain_changes_sign(num, den, row, a, b):
    """True if g(w) = |num(jw)|^2 - |den(jw)|^2 has opposite signs at w = a and w = b, decided in
    AXIS_DIGITS digits (for a gain crossing whose float samples are all within a few ulps of
    |L| = 1: a loop with |L| constant a few ulps from 1 has no crossing at all)."""
    with mp.workdps(AXIS_DIGITS):
        cn, cd = _mp_row(num, row), _mp_row(den, row)
        ga, gb = _gain_gap(cn, cd, a)[0], _gain_gap(cn, cd, b)[0]
        return ga != 0 and gb != 0 and (ga > 0) != (gb > 0)


def _exact_abs2_u(c):
    """|c(jw)|^2 as exact rational coefficients ascending in u = w^2 (c: descending floats)."""
    from fractions import Fraction
    a = [Fraction(float(x)) for x in reversed(c)]              # ascending in s
    even = [a[i] * (-1) ** (i // 2) for i in range(0, len(a), 2)]
    odd = [a[i] * (-1) ** (i // 2) for i in range(1, len(a), 2)]
    out = [Fraction(0)] * (len(a) + 1)
    for i, x in enumerate(even):
        for j, y in enumerate(even):
            out[i + j] += x * y
    for i, x in enumerate(odd):
        for j, y in enumerate(odd):
            out[i + j + 1] += x * y
    return out


def _exact_gain_crossings(num, den, row):
    """The gain crossings of a loop whose float |N|^2 - |D|^2 cancels to zero (|L| = 1 to working
    precision at every frequency), decided on the exact coefficients (floats are exact rationals):
    None if |L(jw)| = 1 identically; else the w > 0 where it equals 1 (real positive roots u of the
    exact polynomial, AXIS_DIGITS digits, a sign change of it across each)."""
    from fractions import Fraction
    gn = _exact_abs2_u(num[row] if num.shape[0] > 1 else num[0])
    gd = _exact_abs2_u(den[row] if den.shape[0] > 1 else den[0])
    k = max(len(gn), len(gd))
    g = [(gn[i] if i < len(gn) else Fraction(0)) - (gd[i] if i < len(gd) else Fraction(0)) for i in range(k)]
    while g and g[-1] == 0:
        g.pop()
    if not g:
        return None
    out = []
    with mp.workdps(AXIS_DIGITS):
        c = [mp.mpf(x.numerator) / x.denominator for x in g]       # ascending in u
        lo = next(i for i, x in enumerate(c) if x != 0)
        c = c[lo:]                                                  # u = 0 is not a crossing (w > 0)
        if len(c) < 2:
            return out
        top = max(abs(x) for x in c)
        c = [x / top for x in c]
        try:
            roots = mp.polyroots(c, maxsteps=400, extraprec=4 * AXIS_DIGITS, asc=True)
        except mp.libmp.libhyper.NoConvergence:
            m = len(c) - 1
            comp = mp.zeros(m, m)
            for j in range(m):
                comp[0, j] = -c[m - 1 - j] / c[m]
            for i in range(1, m):
                comp[i, i - 1] = 1
            roots = mp.eig(comp, left=False, right=False)

        def gv(u):
            s = mp.mpf(0)
            for x in reversed(c):
                s = s * u + x
            return s
        for r in roots:
            r = mp.mpc(r)
            if r.real > 0 and abs(r.imag) <= mp.mpf(10) ** (-AXIS_DIGITS // 2) * abs(r):
                u = r.real
                d = u * mp.mpf(10) ** (-AXIS_DIGITS // 4)
                if (gv(u - d) > 0) != (gv(u + d) > 0) or abs(gv(u)) == 0:
                    out.append(float(mp.sqrt(u)))
    return out
