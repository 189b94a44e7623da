"""Exact frequency-domain metrics over the whole axis 0 <= w < inf (no grid, no band).

Every crossing or extremum is a real positive root of a polynomial in u = w^2
(``verification.metrics.polynomials``, formed in units of a per-row reference frequency), found by
a sign-change scan of a well-conditioned function of the same sign seeded by its eigenvalues and
by the modal frequencies of the polynomials' roots, then refined to a checked 4e-16 bracket
(``verification.metrics.roots.positive_crossings``):

* gain crossings |L| = 1: |N|^2 - |D|^2 = 0, refined on log|N(jw)| - log|D(jw)|;
* phase crossings Im L = 0: O_N E_D - E_N O_D = 0, refined on Im(N conj D)/(|N| |D|);
* a level of |T|: |num|^2 - c^2 |den|^2 = 0, refined on log|num| - log|den| - log c;
* extrema of |a/b|: A'B - AB' = 0 (A = |a|^2, B = |b|^2), refined on
  d/dw log|a/b| = Re(j a'/a) - Re(j b'/b) at s = jw.

Values are then evaluated at the refined frequency with Horner's rule (complex), plus the limits
at w = 0 and w -> inf from the constant and leading coefficients.  A zero of a denominator on the
axis to working precision (an ideal notch of T) is resolved factor-wise in 40 digits (+inf when it
is exactly on the axis; docs/metrics.md).  Each function takes a
``models.loop.Loops`` batch and returns ``(value, at, ok, reason, extra)`` per row; the stability
gate (unstable or marginal closed loop: invalid) is applied by ``verification.metrics.evaluate``.
"""
from __future__ import annotations

import numpy as np

from dlsq.verification.metrics.frequency_axis import (AXIS_DIGITS, _near_axis_peak,  # noqa: F401
                                                      _near_axis_phase_crossing)
from dlsq.verification.metrics.frequency_parts import (MODAL_OFFSETS, _at_jw, _axis_zero,  # noqa: F401
                                                       _balanced, _first_per_row, _limit_inf, _logabs,
                                                       _logderiv, _modal_points, _none, _rows_of,
                                                       _scale_of, _stationary, dc_gain)
from dlsq.verification.metrics.frequency_gain import gain_crossings
from dlsq.verification.metrics.polynomials import abs2_u, cross_u, polyadd_rows, polymul_rows
from dlsq.verification.metrics.roots import positive_crossings

__all__ = ["bandwidth", "steady_state_error", "gain_margin", "phase_margin", "m_circle_peak",
           "tracking_envelope", "dc_gain", "TWO_PI"]

TWO_PI = 2.0 * np.pi


# ----------------------------------------------------------------------------------------------
def steady_state_error(lp):
    """100 |1 - T(0)| (%), T(0) = num_T(0) / den_T(0); at = 0."""
    dc = dc_gain(lp.closed_num, lp.closed_den)
    n = dc.size
    return 100.0 * np.abs(1.0 - dc), np.zeros(n), np.isfinite(dc), _none(n), {"dc_gain": dc}


def bandwidth(lp, *, drop_db: float = 3.0):
    """First w > 0 where |T(jw)| falls below |T(0)| 10^(-drop_db/20); value in Hz, +inf if never."""
    tn, td = lp.closed_num, lp.closed_den
    n = tn.shape[0]
    dc = dc_gain(tn, td)
    level = np.abs(dc) * 10.0 ** (-drop_db / 20.0)
    ok = np.isfinite(dc) & (dc != 0.0)
    lev = np.where(ok, level, 1.0)
    w0 = _scale_of(n, tn, td)
    qn, kn = _balanced(tn, w0)
    qd, kd = _balanced(td, w0)
    with np.errstate(over="ignore", under="ignore"):
        c2 = np.exp(2.0 * (np.log(lev) + kd - kn))
    poly = polyadd_rows(abs2_u(qn), -c2[:, None] * abs2_u(qd), ascending=True)
    loglev = np.log(lev)
    cr = positive_crossings(poly, lambda r, w, acc=False: _logabs(tn, r, w, acc) - _logabs(td, r, w, acc) - loglev[r],
                            scale=w0,
                            extra=_modal_points(n, tn, td))
    falling = ~cr.rising
    pick, has = _first_per_row(cr.rows[falling], cr.w[falling], n)
    w_bw = np.full(n, np.inf)
    w_bw[has] = cr.w[falling][pick[has]]
    reason = _none(n)
    for i in np.flatnonzero(~ok):
        reason[i] = "T(0) = 0: no DC level to drop from" if np.isfinite(dc[i]) else "T(0) undefined"
    note = np.full(n, None, dtype=object)
    note[ok & ~has] = f"|T| never drops {drop_db:g} dB below |T(0)| (0 <= w < inf): bandwidth unbounded"
    at = np.where(has, w_bw, np.nan)
    return w_bw / TWO_PI, at, ok, reason, {"dc_gain": dc, "note": note}


def gain_margin(lp):
    """Smallest gain INCREASE k > 1 (dB) putting a closed-loop pole on the jw axis (+inf if none).

    k at a phase crossing L(jw) = -1/k (w = 0 and w -> inf included); k < 1 gives the reduction
    margin -20 log10 k (extra ``gain_reduction_margin_db``, smallest; NaN if none).
    """
    num, den = lp.open_num, lp.open_den
    n = num.shape[0]
    rows_l, k_l, w_l = [], [], []
    l0 = dc_gain(num, den)                                    # w = 0
    m0 = np.isfinite(l0) & (l0 < 0)
    rows_l.append(np.flatnonzero(m0))
    k_l.append(-1.0 / l0[m0])
    w_l.append(np.zeros(int(m0.sum())))
    linf = _limit_inf(num, den)                               # w -> inf (biproper L)
    mi = np.isfinite(linf) & (linf < 0)
    rows_l.append(np.flatnonzero(mi))
    k_l.append(-1.0 / linf[mi])
    w_l.append(np.full(int(mi.sum()), np.inf))

    def sin_phase(r, w, acc=False):
        a, b = _at_jw(num, r, w, acc), _at_jw(den, r, w, acc)
        with np.errstate(divide="ignore", invalid="ignore"):
            return (a * np.conj(b)).imag / (np.abs(a) * np.abs(b))

    w0 = _scale_of(n, num, den)
    qn, _ = _balanced(_rows_of(num, n), w0)
    qd, _ = _balanced(_rows_of(den, n), w0)
    cr = positive_crossings(cross_u(qn, qd), sin_phase, scale=w0, extra=_modal_points(n, num, den))
    with np.errstate(divide="ignore", invalid="ignore"):
        lc = _at_jw(num, cr.rows, cr.w, True) / _at_jw(den, cr.rows, cr.w, True)
    # a zero of L on the axis flips the phase without a crossing at a finite gain; one within
    # working precision of it has its crossing beside it, resolved in extended precision
    wc = cr.w.copy()
    flat = _axis_zero(num, cr.rows, cr.w) | _axis_zero(den, cr.rows, cr.w)
    for i in np.flatnonzero(_axis_zero(num, cr.rows, cr.w) & ~_axis_zero(den, cr.rows, cr.w)):
        got = _near_axis_phase_crossing(num, den, int(cr.rows[i]), float(cr.w[i]))
        if got is not None:
            lc[i], wc[i] = got
            flat[i] = False
    cr = cr._replace(w=wc)
    neg = np.isfinite(lc) & (lc.real < 0) & (lc != 0) & ~flat
    rows_l.append(cr.rows[neg])
    k_l.append(1.0 / np.abs(lc[neg]))
    w_l.append(cr.w[neg])
    rows, k, wk = np.concatenate(rows_l), np.concatenate(k_l), np.concatenate(w_l)
    inc = k > 1.0
    pick, has = _first_per_row(rows[inc], k[inc], n)
    value = np.full(n, np.inf)
    at = np.full(n, np.nan)
    value[has] = 20.0 * np.log10(k[inc][pick[has]])
    at[has] = wk[inc][pick[has]]
    dec = k < 1.0                                             # k = 1: the loop itself is marginal there
    rpick, rhas = _first_per_row(rows[dec], -k[dec], n)
    reduction = np.full(n, np.nan)
    reduction[rhas] = -20.0 * np.log10(k[dec][rpick[rhas]])
    crossings = np.bincount(rows, minlength=n)
    return value, at, np.ones(n, dtype=bool), _none(n), {
        "gain_reduction_margin_db": reduction, "phase_crossings": crossings}


def _wrap_deg(a):
    return 180.0 - np.mod(180.0 - a, 360.0)


def phase_margin(lp):
    """min over all gain crossings |L(jw)| = 1 of 180 + angle L (deg, wrapped into (-180, 180]);
    +inf if there is no gain crossing.  The crossings: ``frequency_gain.gain_crossings`` (the float
    scan, or exactly where floats cannot decide them: |L| flat at 1, touching 1, ...)."""
    num, den = lp.open_num, lp.open_den
    n = num.shape[0]
    w0 = _scale_of(n, num, den)
    qn, kn = _balanced(_rows_of(num, n), w0)
    qd, kd = _balanced(_rows_of(den, n), w0)
    with np.errstate(over="ignore", under="ignore"):
        c2 = np.exp(2.0 * (kd - kn))
    poly = polyadd_rows(abs2_u(qn), -c2[:, None] * abs2_u(qd), ascending=True)
    modal = _modal_points(n, num, den)
    cr = positive_crossings(poly, lambda r, w, acc=False: _logabs(num, r, w, acc) - _logabs(den, r, w, acc), scale=w0,
                            extra=modal)
    rows, w, lc, ident = gain_crossings(num, den, n, cr, modal, poly)
    pm = _wrap_deg(180.0 + np.degrees(np.angle(lc)))
    pick, has = _first_per_row(rows, pm, n)
    value = np.full(n, np.inf)
    at = np.full(n, np.nan)
    value[has] = pm[pick[has]]
    at[has] = w[pick[has]]
    reason = _none(n)
    for i in np.flatnonzero(ident):
        reason[i] = "|L(jw)| = 1 at every frequency: phase margin undefined"
    return value, at, ~ident, reason, {"gain_crossings": np.bincount(rows, minlength=n)}


def _max_abs_ratio(a, b, rows_n, upper=None, factors=None, modal=None):
    """max over 0 <= w (< upper) of |a(jw)/b(jw)|: (value, at) from the stationary points and the ends.
    ``factors`` (a factors, b factors): the factor rows whose products are a and b (default (a,), (b,)),
    used where b vanishes on the axis to working precision."""
    af, bf = factors if factors is not None else ((a,), (b,))
    n = rows_n
    cr = _stationary(a, b, n, upper, modal)
    with np.errstate(divide="ignore", invalid="ignore"):
        vals = np.abs(_at_jw(a, cr.rows, cr.w, True) / _at_jw(b, cr.rows, cr.w, True))
        v0 = np.abs(dc_gain(a, b))
    # a zero of b on the axis or within working precision of it (an ideal notch of T, ...): the
    # peak is resolved in extended precision (+inf exactly on the axis)
    cw = cr.w.copy()
    for i in np.flatnonzero(_axis_zero(b, cr.rows, cr.w) & ~_axis_zero(a, cr.rows, cr.w)):
        vals[i], cw[i] = _near_axis_peak(af, bf, int(cr.rows[i]), float(cr.w[i]))
    cr = cr._replace(w=cw)
    best = np.where(np.isnan(v0), -np.inf, v0)
    at = np.zeros(n)
    if upper is None:
        vinf = np.abs(_limit_inf(a, b))
    else:
        up = np.asarray(upper, dtype=float)
        vinf = np.abs(_at_jw(a, np.arange(n), up, True) / _at_jw(b, np.arange(n), up, True))
    end = vinf > best
    best = np.where(end, vinf, best)
    at = np.where(end, np.inf if upper is None else np.asarray(upper, dtype=float), at)
    order = np.argsort(-vals, kind="stable")
    r, v, w = cr.rows[order], vals[order], cr.w[order]
    first = np.unique(r, return_index=True)[1]
    r, v, w = r[first], v[first], w[first]
    better = v > best[r]
    best[r[better]] = v[better]
    at[r[better]] = w[better]
    return best, at


def m_circle_peak(lp):
    """max over 0 <= w < inf of 20 log10 |L/(1+L)| (dB) = |num L / char|."""
    n = lp.open_num.shape[0]
    peak, at = _max_abs_ratio(lp.open_num, lp.char_poly, n)
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(peak), at, np.ones(n, dtype=bool), _none(n), {}


def tracking_envelope(lp, lower, upper, *, band_hz: float = 200.0, prefilter=None):
    """max over 0 <= w <= 2 pi band_hz of e(w) = max(20log|T_L/T|, 20log|T/T_U|) (dB).

    The maximum of the larger of two smooth branches lies at a stationary point of the branch
    that is larger there, or at an end of the band (where they cross, e has a local minimum).
    """
    (ln, ld), (un, ud) = lower, upper
    tn, td = lp.closed_num, lp.closed_den
    n = tn.shape[0]
    wmax = np.full(n, TWO_PI * float(band_hz))
    fn, fd = prefilter if prefilter is not None else (np.ones((1, 1)), np.ones((1, 1)))
    tnf, tdf = (fn, lp.open_num), (fd, lp.char_poly)                                # T's factors
    modal = _modal_points(n, ln, ld, un, ud, *tnf, *tdf)      # both branches: the same factors
    b1, a1 = _max_abs_ratio(polymul_rows(ln, td), polymul_rows(ld, tn), n, wmax,    # |T_L / T|
                            factors=((ln, *tdf), (ld, *tnf)), modal=modal)
    b2, a2 = _max_abs_ratio(polymul_rows(tn, ud), polymul_rows(td, un), n, wmax,    # |T / T_U|
                            factors=((*tnf, ud), (*tdf, un)), modal=modal)
    with np.errstate(divide="ignore"):
        e1, e2 = 20.0 * np.log10(b1), 20.0 * np.log10(b2)
    below = e1 >= e2
    side = np.where(below, "below T_L", "above T_U").astype(object)
    return np.where(below, e1, e2), np.where(below, a1, a2), np.ones(n, dtype=bool), _none(n), {"side": side}
