"""Independent high-precision references for the exact metrics (mpmath, ``DPS`` = 60 digits).

Frequency metrics: the polynomials in u = w^2 are formed in mpmath arithmetic from the (exactly
converted) float coefficients and solved with ``mpmath.polyroots``; values at the roots in
mpmath.  Step metrics: poles and residues in mpmath; the response sampled densely in float on
the union of per-mode uniform grids (20 points per time constant / radian of every mode, up to
where its bound is 1e-13 of |T(0)|), every candidate refined with ``mpmath.findroot`` (bisection
on a sign-changing bracket).  No code is shared with ``dlsq.verification.metrics``.
"""
from __future__ import annotations

import math
from fractions import Fraction

import mpmath as mp
import numpy as np

DPS = 60
mp.mp.dps = DPS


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


def _fr_trim(a):
    while len(a) > 1 and a[0] == 0:
        a = a[1:]
    return a


def _fr_rem(a, b):
    """Remainder of a / b (descending Fraction lists)."""
    a = list(a)
    while len(a) >= len(b) and any(a):
        q = a[0] / b[0]
        for i in range(len(b)):
            a[i] -= q * b[i]
        a = a[1:]
    return _fr_trim(a) if a else [Fraction(0)]


def _fr_div(a, b):
    """Exact quotient of a / b (descending Fraction lists, b divides a)."""
    a, out = list(a), []
    while len(a) >= len(b):
        q = a[0] / b[0]
        out.append(q)
        for i in range(len(b)):
            a[i] -= q * b[i]
        a = a[1:]
    return out or [Fraction(0)]


def _fr_gcd(a, b):
    while len(b) > 1 or b[0] != 0:
        a, b = b, _fr_rem(a, b)
    return [x / a[0] for x in a]


def _fr(x):
    """An mpf as the exact Fraction it is."""
    sign, man, exp, _ = mp.mpf(x)._mpf_               # (man_exp drops the sign)
    return (-1) ** sign * Fraction(int(man)) * Fraction(2) ** exp


def _squarefree(c):
    """Yun's square-free factorisation of c (exact: the float coefficients as Fractions):
    [(factor, multiplicity)]."""
    f = _fr_trim([_fr(x) for x in c])
    d = len(f) - 1
    df = [f[i] * (d - i) for i in range(d)]
    g = _fr_gcd(f, df)
    out, k = [], 1
    b = _fr_div(f, g)
    cc = _fr_div(df, g)
    while len(b) > 1:
        db = [b[i] * (len(b) - 1 - i) for i in range(len(b) - 1)] or [Fraction(0)]
        dd = [x - y for x, y in zip([Fraction(0)] * (max(len(cc), len(db)) - len(cc)) + cc,
                                    [Fraction(0)] * (max(len(cc), len(db)) - len(db)) + db)]
        dd = _fr_trim(dd)
        a = _fr_gcd(b, dd) if any(dd) else b
        if len(a) > 1:
            out.append((a, k))
        b = _fr_div(b, a)
        cc = _fr_div(dd, a) if any(dd) else [Fraction(0)]
        k += 1
    return out


def _proots(c):
    """Roots of c (descending) to DPS digits; if Durand-Kerner does not converge (it converges only
    linearly to an exactly repeated root), via the exact square-free factorisation."""
    c = list(c)
    while len(c) > 1 and c[0] == 0:
        c = c[1:]
    if len(c) < 2:
        return []
    try:
        return _proots_simple(c)
    except mp.libmp.libhyper.NoConvergence:
        parts = _squarefree(c)
        if sum((len(f) - 1) * k for f, k in parts) != len(c) - 1 or not any(k > 1 for _, k in parts):
            return _proots_eig(c)          # square-free but a tight cluster: Durand-Kerner too slow
    out = []
    for f, k in parts:
        out += _proots_simple([mp.mpf(x.numerator) / x.denominator for x in f]) * k
    return out


def _proots_eig(c):
    """Roots of c (descending, square-free) as the eigenvalues of its companion matrix in 2 DPS
    digits (an m-fold cluster keeps ~2 DPS / m of them), polished by Durand-Kerner from there."""
    with mp.workdps(2 * DPS):
        top = c[0]
        m = len(c) - 1
        comp = mp.zeros(m, m)
        for j in range(m):
            comp[0, j] = -c[j + 1] / top
        for i in range(1, m):
            comp[i, i - 1] = 1
        ev = mp.eig(comp, left=False, right=False)
        try:
            return mp.polyroots([x / top for x in c][::-1], maxsteps=400, extraprec=4 * DPS, asc=True,
                                roots_init=list(ev))
        except mp.libmp.libhyper.NoConvergence:
            return [+z for z in ev]


def _proots_simple(c):
    top = max(abs(x) for x in c)
    c = [x / top for x in c]
    try:                                  # mpmath >= 1.4 prefers ascending coefficients
        return mp.polyroots(c[::-1], maxsteps=2000, extraprec=4 * DPS, asc=True)
    except TypeError:
        return mp.polyroots(c, maxsteps=2000, extraprec=4 * DPS)


def _positive(c):
    """Real positive roots u of c (descending), as w = sqrt(u)."""
    out = []
    for r in _proots(c):
        r = mp.mpc(r)
        if r.real > 0 and abs(r.imag) <= mp.mpf(10) ** -(DPS // 3) * abs(r):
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
        nv = _ev(n, 1j * w)
        if abs(nv) <= mp.mpf(10) ** -(DPS // 2) * sum(abs(x) * w ** i for i, x in enumerate(reversed(n))):
            continue                      # a zero of L on the axis: no crossing at a finite gain
        lv = nv / _ev(d, 1j * w)
        if lv.real < 0:
            ks.append(1 / abs(lv))
    inc = [k for k in ks if k > 1]
    red = [k for k in ks if k < 1]
    gm = float(20 * mp.log10(min(inc))) if inc else math.inf
    rm = float(-20 * mp.log10(max(red))) if red else math.nan
    return gm, rm


def gain_identically_one(num, den):
    """|L(jw)| = 1 at every frequency (|num|^2 - |den|^2 is the zero polynomial): no phase margin."""
    n, d = _mp(num), _mp(den)
    return all(x == 0 for x in _add(_abs2(n), _scale(_abs2(d), -1)))


def phase_margin(num, den):
    n, d = _mp(num), _mp(den)
    pm = []
    for w in _positive(_add(_abs2(n), _scale(_abs2(d), -1))):
        lv = _ev(n, 1j * w) / _ev(d, 1j * w)
        arg = mp.arg(lv)
        # an angle below the resolution of the DPS-digit root (~1e-60 off) is 0: L = +1 exactly at a
        # rational root u (e.g. L(j) = +1 in the float coefficients), so 180 -- not +-1e-50, either side
        # of the branch cut by the rounding of the root (the kernel decides it to 128 bits in Arb)
        if abs(arg) <= mp.mpf(10) ** -(2 * DPS // 3):
            arg = mp.mpf(0)
        a = 180 + mp.degrees(arg)                    # wrapped in mp: 180 + 1e-30 is -180 + 1e-30
        pm.append(float(180 - mp.fmod(180 - a + 360, 360)) if a <= 180 else float(a - 360))
    return min(pm) if pm else math.inf


def _axis_roots(c):
    """w > 0 with c(jw) = 0 exactly (to DPS/2 digits): roots of c on the imaginary axis."""
    out = []
    for r in _proots(c):
        r = mp.mpc(r)
        if abs(r.imag) > 0 and abs(r.real) <= mp.mpf(10) ** -(DPS // 2) * abs(r):
            out.append(abs(r.imag))
    return out


def _ratio(a, b, w):
    num, den = abs(_ev(a, 1j * w)), abs(_ev(b, 1j * w))
    if den == 0 or den <= mp.mpf(10) ** -(DPS // 2) * sum(abs(x) * w ** i for i, x in enumerate(reversed(b))):
        return mp.inf if num != 0 else mp.mpf(0)
    return num / den


def _max_ratio(a, b, upper=None):
    """max over 0 <= w (<= upper) of |a(jw)/b(jw)| (descending mp coefficient lists)."""
    aa, bb = _abs2(a), _abs2(b)
    poly = _add(_mul(_deriv(aa), bb), _scale(_mul(aa, _deriv(bb)), -1))
    cands = [mp.mpf(0)] + [w for w in _positive(poly) + _axis_roots(b) if upper is None or w <= upper]
    vals = [_ratio(a, b, w) for w in cands]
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
    """y(t) of T = tn/td (mp coefficient lists, proper).  Modal form with repeated poles: roots of td
    within 1e-12 relative (DPS/5 digits) are one pole p of multiplicity m at their centroid, and
    y(t) = T(0) + Re sum_p e^(pt) sum_j h_j t^j with the confluent residues of Y(s) = T(s)/s from the
    Taylor coefficients of H(s) = (s - p)^m R(s) / (s td(s)) at p (R the strictly proper remainder)."""

    def __init__(self, tn, td):
        tn = [mp.mpf(0)] * (len(td) - len(tn)) + list(tn)
        self.d = tn[0] / td[0] if len(tn) == len(td) else mp.mpf(0)
        rem = _add(tn, _scale(td, -self.d))[1:]
        self.final = tn[-1] / td[-1]
        roots = [mp.mpc(r) for r in _proots(td)]
        clusters = []
        for r in roots:
            for c in clusters:
                if abs(r - c[0] / len(c[1])) <= mp.mpf(10) ** -(DPS // 5) * max(abs(r), 1e-300):
                    c[0] += r
                    c[1].append(r)
                    break
            else:
                clusters.append([r, [r]])
        self.modes = []               # (p, [h_0 .. h_{m-1}]): y contains e^(pt) sum_j h_j t^j
        lead = td[0]
        for c in clusters:
            p, m = c[0] / len(c[1]), len(c[1])
            others = [q for k in clusters if k is not c for q in [k[0] / len(k[1])] * len(k[1])]

            def big_h(s, others=others):
                out = _ev(rem, s) / (s * lead)
                for q in others:
                    out /= (s - q)
                return out

            tay = mp.taylor(big_h, p, m - 1) if m > 1 else [big_h(p)]
            # residue of e^(st) H(s)/(s-p)^m at p: sum_k tay_k t^(m-1-k)/(m-1-k)!
            h = [mp.mpc(0)] * m
            for k in range(m):
                j = m - 1 - k
                h[j] = tay[k] / mp.factorial(j)
            self.modes.append((p, h))
        self.p = [p for p, _ in self.modes]
        self.pf = np.array([complex(p) for p in self.p])
        self.hf = [np.array([complex(x) for x in h]) for _, h in self.modes]
        self.cf = np.array([complex(h[0]) for _, h in self.modes])

    def y_mp(self, t):
        t = mp.mpf(t)
        if t == 0:
            return self.d
        return self.final + mp.re(mp.fsum(mp.exp(p * t) * mp.fsum(hj * t ** j for j, hj in enumerate(h))
                                          for p, h in self.modes))

    def dy_mp(self, t):
        t = mp.mpf(t)
        tot = mp.mpc(0)
        for p, h in self.modes:
            poly = mp.fsum(hj * t ** j for j, hj in enumerate(h))
            dpoly = mp.fsum(j * hj * t ** (j - 1) for j, hj in enumerate(h) if j > 0)
            tot += mp.exp(p * t) * (p * poly + dpoly)
        return mp.re(tot)

    def lives(self, eps=1e-13):
        """Per mode: the time after which its bound is below eps |T(0)| / (number of modes)."""
        fa = abs(float(self.final))
        out = []
        for p, h in zip(self.pf, self.hf):
            amp = max(float(np.abs(h).max()), 1e-300)
            out.append(max(math.log(amp * len(self.pf) / (eps * fa)), 0.0) / abs(p.real))
        return out

    def points(self, per=20.0):
        """How many points :meth:`grid` would have."""
        return sum(life * per * abs(p) for life, p in zip(self.lives(), self.pf))

    def grid(self, eps=1e-13, per=20.0, t_max=None):
        if self.ill:                              # mpmath-valued grids: ~31 points a period suffice
            per = 5.0
        if t_max is not None:                     # a window [0, t_max] only
            ts = [np.array([0.0, t_max])]
            for p, life in zip(self.pf, self.lives(eps)):
                ts.append(np.arange(0.0, min(life, t_max), 1.0 / (per * abs(p))))
            return np.unique(np.concatenate(ts))
        fa = abs(float(self.final))
        ts = [np.array([0.0])]
        horizon = 0.0
        for p, h in zip(self.pf, self.hf):
            amp = max(float(np.abs(h).max()), 1e-300)
            life = max(math.log(amp * len(self.pf) / (eps * fa)), 0.0) / abs(p.real)
            if h.size > 1:                        # t^j growth: iterate life = ln(amp life^j ...)/|Re p|
                for _ in range(5):
                    life = max(math.log(amp * max(life, 1.0) ** (h.size - 1) * len(self.pf) * h.size
                                        / (eps * fa)), 0.0) / abs(p.real)
            horizon = max(horizon, life)
            ts.append(np.arange(0.0, life, 1.0 / (per * abs(p))))
        t = np.unique(np.concatenate(ts + [np.array([horizon])]))
        return t

    @property
    def ill(self):
        """Amplitudes far above the response (a cluster of poles): float sums of the modes cancel, so
        the grid values come from mpmath too."""
        scale = max(abs(float(self.final)), abs(float(self.d)), 1e-300)
        return max(float(np.abs(h).max()) for h in self.hf) > 1e6 * scale

    def y(self, t):
        if self.ill:
            return np.array([float(self.y_mp(x)) if x > 0 else float(self.d) for x in np.atleast_1d(t)])
        out = np.full(np.shape(t), float(self.final))
        for p, h in zip(self.pf, self.hf):
            out += (np.exp(p * t) * np.polyval(h[::-1], t)).real
        return out

    def dy(self, t):
        if self.ill:
            return np.array([float(self.dy_mp(x)) for x in np.atleast_1d(t)])
        out = np.zeros(np.shape(t))
        for p, h in zip(self.pf, self.hf):
            dh = np.polyder(h[::-1]) if h.size > 1 else np.zeros(1)
            out += (np.exp(p * t) * (p * np.polyval(h[::-1], t) + np.polyval(dh, t))).real
        return out


def _root(f, a, b):
    """Plain bisection of a sign change of f on [a, b] in mpmath (120 halvings: ~1e-36 of the bracket)."""
    a, b = mp.mpf(a), mp.mpf(b)
    fa = f(a)
    for _ in range(120):
        m = (a + b) / 2
        fm = f(m)
        if fm == 0:
            return m
        if (fm > 0) == (fa > 0):
            a, fa = m, fm
        else:
            b = m
    return (a + b) / 2


def overshoot(tn, td, top=4, reference="final_value"):
    """(overshoot %, peak time) vs the final value, sup over t >= 0 of sign(T(0)) y;
    ``reference="command"``: 100 (sup_t y - 1) (sup over t >= 0 of y, the limit T(0) included)."""
    st = Step(tn, td)
    s = 1 if (st.final > 0 or reference == "command") else -1
    if st.points() > LONG_GRID:
        # one slow mode outlives the others: after they die (T_f) its excursions only decrease, so
        # the supremum lies before T_f + 3 half-periods of it
        lives = st.lives()
        k = int(np.argmax(lives))
        slow = st.pf[k]
        t_f = max([x for i, x in enumerate(lives) if abs(st.pf[i] - slow) > 0 and abs(st.pf[i] - slow.conjugate()) > 0]
                  or [0.0])
        t = st.grid(t_max=t_f + (3 * math.pi / abs(slow.imag) if slow.imag != 0 else 0.0) + 1e-300)
    else:
        t = st.grid()
    y = s * st.y(t)
    y[0] = s * float(st.d)
    dz = s * st.dy(t)
    best, best_t = s * st.final, math.nan
    if s * st.d > best:
        best, best_t = s * st.d, 0.0
    idx = np.flatnonzero((dz[:-1] > 0) & (dz[1:] <= 0))
    idx = idx[np.argsort(-np.maximum(y[idx], y[idx + 1]))][:top]
    for j in idx:
        tp = _root(lambda tt: s * st.dy_mp(tt), t[j], t[j + 1])
        v = s * st.y_mp(tp)
        if v > best:
            best, best_t = v, float(tp)
    if reference == "command":
        return float(100 * (best - 1)), best_t
    return float(100 * (best - abs(st.final)) / abs(st.final)), best_t


#: a dense reference grid longer than this is replaced by a window (overshoot, settling time)
LONG_GRID = 3e6


def _bound_time(st, b):
    """The time T_b after which sum_k |c_k| e^(Re p_k t) < b (mp bisection; distinct poles)."""
    def f(t):
        return mp.fsum(abs(h[0]) * mp.exp(mp.re(p) * t) for p, h in st.modes) - b
    hi = mp.mpf(1)
    while f(hi) > 0:
        hi *= 2
    return _root(f, 0, hi)


def settling_time(tn, td, band=0.02):
    st = Step(tn, td)
    b = band * abs(st.final)
    if st.points() > LONG_GRID:
        # the last exit lies before T_b (the modal bound falls below the band there) and, for a slow
        # lightly damped pair, within its last few periods: a dense window before T_b
        t_b = float(_bound_time(st, b))
        slow = st.pf[int(np.argmin(np.abs(st.pf.real)))]
        width = 6 * math.pi / abs(slow.imag) if slow.imag != 0 else t_b
        t = np.linspace(max(0.0, t_b - width), t_b, 20001)
        y = st.y(t)
        g = np.abs(y - float(st.final)) - float(b)
        out = np.flatnonzero(g > 0)
        if out.size == 0 or out[-1] == t.size - 1:
            raise ValueError("reference: no exit in the window before T_b")
        j = int(out[-1])
        return float(_root(lambda tt: abs(st.y_mp(tt) - st.final) - b, t[j], t[j + 1]))
    t = st.grid(eps=1e-13)
    y = st.y(t)
    y[0] = float(st.d)
    g = np.abs(y - float(st.final)) - float(b)
    out = np.flatnonzero(g > 0)
    if out.size == 0:
        return 0.0
    j = int(out[-1])
    last = float(_root(lambda tt: abs(st.y_mp(tt) - st.final) - b, t[j], t[j + 1]))
    # a late excursion of a lightly damped pair can be narrower than the grid's spacing: the last few
    # periods before T_b again on a dense window (20001 points per 3 periods)
    t_b = float(_bound_time(st, b))
    slow = st.pf[int(np.argmin(np.abs(st.pf.real)))]
    if abs(slow.imag) > abs(slow.real) and t_b > last:        # lightly damped (zeta < 0.71): excursions
        tw = np.linspace(max(last, t_b - 6 * math.pi / abs(slow.imag)), t_b, 20001)
        gw = np.abs(st.y(tw) - float(st.final)) - float(b)
        ow = np.flatnonzero((gw[:-1] > 0) & (gw[1:] <= 0) & (tw[:-1] > last * (1 + 1e-9)))   # exits after it
        if ow.size:
            k = int(ow[-1])
            last = max(last, float(_root(lambda tt: abs(st.y_mp(tt) - st.final) - b, tw[k], tw[k + 1])))
    return last
