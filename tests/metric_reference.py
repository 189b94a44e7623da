"""Independent high-precision references for the exact metrics (mpmath, 30 digits).

Frequency metrics: the polynomials in u = w^2 are formed in mpmath arithmetic from the (exactly
converted) float coefficients and solved with ``mpmath.polyroots``; values at the roots in
mpmath.  Step metrics: poles and residues in mpmath; the response sampled densely in float on
the union of per-mode uniform grids (20 points per time constant / radian of every mode, up to
where its bound is 1e-13 of |T(0)|), every candidate refined with ``mpmath.findroot`` (bisection
on a sign-changing bracket).  No code is shared with ``dlsq.verification.metrics``.
"""
from __future__ import annotations

import math

import mpmath as mp
import numpy as np

mp.mp.dps = 30


def _mp(c):
    c = [mp.mpf(float(x)) for x in np.asarray(c, dtype=float).ravel()]
    while len(c) > 1 and c[0] == 0:
        c = c[1:]
    return c


def _ev(c, s):
    out = mp.mpc(0)
    for a in c:
        out = out * s + a
    return out


def _add(a, b):
    k = max(len(a), len(b))
    a = [mp.mpf(0)] * (k - len(a)) + list(a)
    b = [mp.mpf(0)] * (k - len(b)) + list(b)
    return [x + y for x, y in zip(a, b)]


def _mul(a, b):
    out = [mp.mpf(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def _scale(a, k):
    return [k * x for x in a]


def _eo(c):
    """p(jw) = E(u) + j w O(u): E, O descending in u."""
    asc = list(reversed(c))
    e = [asc[i] * (-1) ** (i // 2) for i in range(0, len(asc), 2)]
    o = [asc[i] * (-1) ** ((i - 1) // 2) for i in range(1, len(asc), 2)] or [mp.mpf(0)]
    return list(reversed(e)), list(reversed(o))


def _abs2(c):
    e, o = _eo(c)
    return _add(_mul(e, e), _mul(o, o) + [mp.mpf(0)])


def _deriv(c):
    d = len(c) - 1
    return [c[i] * (d - i) for i in range(d)] or [mp.mpf(0)]


def _proots(c):
    c = list(c)
    while len(c) > 1 and c[0] == 0:
        c = c[1:]
    if len(c) < 2:
        return []
    try:                                  # mpmath >= 1.4 prefers ascending coefficients
        return mp.polyroots(c[::-1], maxsteps=200, extraprec=120, asc=True)
    except TypeError:
        return mp.polyroots(c, maxsteps=200, extraprec=120)


def _positive(c):
    """Real positive roots u of c (descending), as w = sqrt(u)."""
    out = []
    for r in _proots(c):
        r = mp.mpc(r)
        if r.real > 0 and abs(r.imag) <= mp.mpf(10) ** -25 * abs(r):
            out.append(mp.sqrt(r.real))
    return sorted(out)


def poles(num, den, pre_den=(1.0,)):
    n, d = _mp(num), _mp(den)
    return [mp.mpc(r) for r in _proots(_add(d, n))] + [mp.mpc(r) for r in _proots(_mp(pre_den))]


def stability(num, den, pre_den=(1.0,)):
    return float(max(p.real for p in poles(num, den, pre_den)))


def min_relative_damping(num, den, pre_den=(1.0,)):
    """min |Re p| / |p| over the closed-loop poles (distance from marginal)."""
    return float(min(abs(p.real) / abs(p) if abs(p) > 0 else 0 for p in poles(num, den, pre_den)))


def gain_margin(num, den):
    """(gain-increase margin dB, reduction margin dB) with w = 0 and w -> inf."""
    n, d = _mp(num), _mp(den)
    ks = []
    if d[-1] != 0 and n[-1] != 0 and n[-1] / d[-1] < 0:
        ks.append(-d[-1] / n[-1])
    if len(n) == len(d) and n[0] / d[0] < 0:
        ks.append(-d[0] / n[0])
    en, on = _eo(n)
    ed, od = _eo(d)
    g = _add(_mul(on, ed), _scale(_mul(en, od), -1))
    for w in _positive(g):
        lv = _ev(n, 1j * w) / _ev(d, 1j * w)
        if lv.real < 0:
            ks.append(1 / abs(lv))
    inc = [k for k in ks if k > 1]
    red = [k for k in ks if k < 1]
    gm = float(20 * mp.log10(min(inc))) if inc else math.inf
    rm = float(-20 * mp.log10(max(red))) if red else math.nan
    return gm, rm


def phase_margin(num, den):
    n, d = _mp(num), _mp(den)
    pm = []
    for w in _positive(_add(_abs2(n), _scale(_abs2(d), -1))):
        lv = _ev(n, 1j * w) / _ev(d, 1j * w)
        a = 180 + float(mp.degrees(mp.arg(lv)))
        pm.append(180.0 - ((180.0 - a) % 360.0))
    return min(pm) if pm else math.inf


def _max_ratio(a, b, upper=None):
    """max over 0 <= w (<= upper) of |a(jw)/b(jw)| (descending mp coefficient lists)."""
    aa, bb = _abs2(a), _abs2(b)
    poly = _add(_mul(_deriv(aa), bb), _scale(_mul(aa, _deriv(bb)), -1))
    cands = [mp.mpf(0)] + [w for w in _positive(poly) if upper is None or w <= upper]
    vals = [abs(_ev(a, 1j * w) / _ev(b, 1j * w)) for w in cands]
    if upper is not None:
        vals.append(abs(_ev(a, 1j * upper) / _ev(b, 1j * upper)))
    elif len(a) == len(b):
        vals.append(abs(a[0] / b[0]))
    return max(vals)


def m_circle_peak(num, den):
    n, d = _mp(num), _mp(den)
    return float(20 * mp.log10(_max_ratio(n, _add(n, d))))


def closed(num, den, pre=((1.0,), (1.0,))):
    n, d = _mp(num), _mp(den)
    return _mul(_mp(pre[0]), n), _mul(_mp(pre[1]), _add(n, d))


def bandwidth_hz(num, den, pre=((1.0,), (1.0,)), drop_db=3.0):
    tn, td = closed(num, den, pre)
    dc = tn[-1] / td[-1]
    c2 = dc * dc * mp.power(10, -mp.mpf(drop_db) / 10)
    poly = _add(_abs2(tn), _scale(_abs2(td), -c2))
    for w in _positive(poly):
        # the first root where |T| goes below (odd crossing): check just past it
        wp = w * (1 + mp.mpf(10) ** -12)
        if abs(_ev(tn, 1j * wp) / _ev(td, 1j * wp)) ** 2 < c2:
            return float(w / (2 * mp.pi))
    return math.inf


def envelope_db(num, den, pre, lower, upper, band_hz):
    tn, td = closed(num, den, pre)
    ln, ld = _mp(lower[0]), _mp(lower[1])
    un, ud = _mp(upper[0]), _mp(upper[1])
    wmax = 2 * mp.pi * band_hz
    e1 = _max_ratio(_mul(ln, td), _mul(ld, tn), wmax)
    e2 = _max_ratio(_mul(tn, ud), _mul(td, un), wmax)
    return float(20 * mp.log10(max(e1, e2)))


# ----------------------------------------------------------------------------------- step response
class Step:
    """y(t) of T = tn/td (mp coefficient lists, proper, distinct poles)."""

    def __init__(self, tn, td):
        tn = [mp.mpf(0)] * (len(td) - len(tn)) + list(tn)
        self.d = tn[0] / td[0] if len(tn) == len(td) else mp.mpf(0)
        rem = _add(tn, _scale(td, -self.d))[1:]
        self.final = tn[-1] / td[-1]
        self.p = [mp.mpc(r) for r in _proots(td)]
        dd = _deriv(td)
        self.c = [_ev(rem, p) / _ev(dd, p) / p for p in self.p]
        self.pf = np.array([complex(p) for p in self.p])
        self.cf = np.array([complex(c) for c in self.c])

    def y_mp(self, t):
        t = mp.mpf(t)
        if t == 0:
            return self.d
        return self.final + mp.re(mp.fsum(c * mp.exp(p * t) for c, p in zip(self.c, self.p)))

    def dy_mp(self, t):
        t = mp.mpf(t)
        return mp.re(mp.fsum(c * p * mp.exp(p * t) for c, p in zip(self.c, self.p)))

    def grid(self, eps=1e-13, per=20.0):
        fa = abs(float(self.final))
        ts = [np.array([0.0])]
        horizon = 0.0
        for p, c in zip(self.pf, self.cf):
            life = max(math.log(max(abs(c), 1e-300) * len(self.pf) / (eps * fa)), 0.0) / abs(p.real)
            horizon = max(horizon, life)
            ts.append(np.arange(0.0, life, 1.0 / (per * abs(p))))
        t = np.unique(np.concatenate(ts + [np.array([horizon])]))
        return t

    def y(self, t):
        return float(self.final) + (self.cf[None, :] * np.exp(np.outer(t, self.pf))).real.sum(axis=1)

    def dy(self, t):
        return (self.cf[None, :] * self.pf[None, :] * np.exp(np.outer(t, self.pf))).real.sum(axis=1)


def _root(f, a, b):
    return mp.findroot(f, (mp.mpf(a), mp.mpf(b)), solver="bisect", tol=mp.mpf(10) ** -30, maxsteps=200)


def overshoot(tn, td, top=4):
    """(overshoot %, peak time) vs the final value, sup over t >= 0 of sign(T(0)) y."""
    st = Step(tn, td)
    s = 1 if st.final > 0 else -1
    t = st.grid()
    y = s * st.y(t)
    y[0] = s * float(st.d)
    dz = s * st.dy(t)
    best, best_t = abs(st.final), math.nan
    if s * st.d > best:
        best, best_t = s * st.d, 0.0
    idx = np.flatnonzero((dz[:-1] > 0) & (dz[1:] <= 0))
    idx = idx[np.argsort(-np.maximum(y[idx], y[idx + 1]))][:top]
    for j in idx:
        tp = _root(lambda tt: s * st.dy_mp(tt), t[j], t[j + 1])
        v = s * st.y_mp(tp)
        if v > best:
            best, best_t = v, float(tp)
    return float(100 * (best - abs(st.final)) / abs(st.final)), best_t


def settling_time(tn, td, band=0.02):
    st = Step(tn, td)
    b = band * abs(st.final)
    t = st.grid(eps=1e-13)
    y = st.y(t)
    y[0] = float(st.d)
    g = np.abs(y - float(st.final)) - float(b)
    out = np.flatnonzero(g > 0)
    if out.size == 0:
        return 0.0
    j = int(out[-1])
    return float(_root(lambda tt: abs(st.y_mp(tt) - st.final) - b, t[j], t[j + 1]))
