"""The gain crossings |L(jw)| = 1 of a batch (used by the phase margin): the float scan, and the rows
it cannot decide routed to the exact path (:mod:`~dlsq.verification.metrics.gain_exact`).

The float scan (``roots.positive_crossings`` on log|N(jw)| - log|D(jw)|, polished on the
compensated evaluation) returns a crossing w whose accurate sign function changes sign over
w (1 -/+ 1e-13).  That is the exact crossing to 1e-13 only if the accurate function itself is
right there: its error e (relative, of |N| and |D|; compensated Horner, Graillat-Langlois-Louvet:
e <= 2u + gamma_2k^2 sum|p_i| w^i / |p(jw)|) moves its root by e / |s|, s = d log|L| / d log w the
slope at the crossing.  Where |L| is flat at 1 (s ~ 1e-9) that is 1e-7 and more, and the scan
sees sign changes of the rounding noise (spurious crossings).  A row is therefore decided
exactly (all its crossings, from g = |N|^2 - |D|^2 on the exact rational coefficients) if

* a float crossing has e / |s| > CROSSING_ERROR, or no sign change of the accurate function over
  w (1 -/+ POLISHED) (the polish did not end on a root of it);
* a stationary point of |L| has |log |L|| <= FLAT_GAIN (|L| touches 1, or nearly: a double root or
  a close pair of crossings the scan may not separate);
* the number of float crossings has the wrong parity: the sign of |L| - 1 at w -> 0 and w -> inf is
  known exactly from the lowest and highest coefficients, and the number of sign changes between
  (odd-multiplicity roots of g) must agree with it; or |L(0)| or |L(inf)| is exactly 1;
* the float g cancels to the zero polynomial.

Each condition only routes a row to the exact answer: the thresholds trade time for nothing else.
CROSSING_ERROR = 1e-14 keeps a float crossing within 1e-13 + 1e-14 of the exact one; FLAT_GAIN =
1e-6 is far above the evaluation error (~1e-15) and far below any |L| peak a designed loop puts at
1 by accident.  Everything is vectorised over the batch but the exact path, one call per routed row.
"""
from __future__ import annotations

import numpy as np

from dlsq.verification.metrics.frequency_parts import _at_jw, _logabs, _logderiv, _rows_of, _stationary
from dlsq.verification.metrics.gain_exact import exact_gain_crossings
from dlsq.verification.metrics.polynomials import deriv_s

__all__ = ["gain_crossings", "CROSSING_ERROR", "FLAT_GAIN", "POLISHED"]

#: a float crossing whose estimated position error (relative) exceeds this routes its row to the exact path
CROSSING_ERROR = 1e-14
#: a stationary point of |L| with |log |L|| at most this routes its row to the exact path
FLAT_GAIN = 1e-6
#: relative half-width over which the accurate sign function must change sign at a kept float crossing
POLISHED = 1e-13

_U = np.finfo(float).eps / 2.0                 # unit roundoff


def _relative_error(p, rows, w):
    """Bound of the relative error of the compensated |p(jw)| (and its log), per point."""
    c = p[rows] if p.shape[0] > 1 else np.broadcast_to(p, (w.shape[0], p.shape[1]))
    scale = np.zeros(w.shape)
    for j in range(c.shape[1]):
        scale = scale * w + np.abs(c[:, j])
    k = c.shape[1]
    gamma = 2.0 * k * _U / (1.0 - 2.0 * k * _U)
    with np.errstate(divide="ignore", invalid="ignore"):
        return 4.0 * _U + gamma * gamma * scale / np.abs(_at_jw(p, rows, w, True))


def _end_term(p, low):
    """(power of s, |coefficient|) of the lowest (``low``) or highest nonzero coefficient per row
    (power -1 for a zero row)."""
    nz = p != 0.0
    k = p.shape[1]
    idx = (k - 1 - np.argmax(nz[:, ::-1], axis=1)) if low else np.argmax(nz, axis=1)
    return np.where(nz.any(axis=1), k - 1 - idx, -1), np.abs(p[np.arange(p.shape[0]), idx])


def _limit_side(num, den, n, low):
    """sign(|L| - 1) as w -> 0 (``low``) or w -> inf, exactly from the end coefficients of num and den:
    +1, -1, or 0 (|L| tends to exactly 1)."""
    pn, mn = _end_term(_rows_of(num, n), low)
    pd, md = _end_term(_rows_of(den, n), low)
    grows = (pn < pd) if low else (pn > pd)             # the num term dominates: |L| -> inf
    dies = (pn > pd) if low else (pn < pd)
    side = np.where(grows, 1.0, np.where(dies, -1.0, np.sign(mn - md)))
    return np.where(pn < 0, -1.0, side)


def _routed(num, den, n, cr, st, poly):
    """(n,) bool: the rows whose gain crossings are decided exactly (module docstring)."""
    exact = ~np.any(np.abs(poly) > 0, axis=1)                 # the float g cancelled to zero
    if cr.rows.size:
        r, w = cr.rows, cr.w
        sign_acc = lambda x: _logabs(num, r, x, True) - _logabs(den, r, x, True)      # noqa: E731
        lo, hi = sign_acc(w * (1.0 - POLISHED)), sign_acc(w * (1.0 + POLISHED))
        unpolished = ~(np.isfinite(lo) & np.isfinite(hi) & (np.sign(lo) * np.sign(hi) < 0))
        slope = w * (_logderiv(num, deriv_s(num), r, w, True) - _logderiv(den, deriv_s(den), r, w, True))
        with np.errstate(divide="ignore", invalid="ignore"):
            err = (_relative_error(num, r, w) + _relative_error(den, r, w)) / np.abs(slope)
        uncertain = unpolished | ~(err <= CROSSING_ERROR)
        exact[r[uncertain]] = True
    if st.rows.size:
        lv = _logabs(num, st.rows, st.w, True) - _logabs(den, st.rows, st.w, True)
        exact[st.rows[np.isfinite(lv) & (np.abs(lv) <= FLAT_GAIN)]] = True
    s0, s_inf = _limit_side(num, den, n, True), _limit_side(num, den, n, False)
    count = np.bincount(cr.rows, minlength=n)
    exact |= (s0 == 0) | (s_inf == 0) | ((count % 2 == 1) != (s0 != s_inf))
    return exact


def gain_crossings(num, den, n, cr, modal, poly):
    """(rows, w, L(jw), identically_one (n,) bool): every gain crossing w > 0 of the n loops, from the
    float crossings ``cr`` (``positive_crossings`` of ``poly`` = the scaled |N|^2 - |D|^2) where they
    are decided (L by compensated Horner), else exactly (module docstring; L in Arb at the exact
    root); ``identically_one``: |L(jw)| = 1 at every w."""
    st = _stationary(num, den, n, modal=modal)
    exact = _routed(num, den, n, cr, st, poly)
    keep = ~exact[cr.rows]
    rows, w = cr.rows[keep], cr.w[keep]
    rows_l, w_l, l_l = [rows], [w], [_at_jw(num, rows, w, True) / _at_jw(den, rows, w, True)]
    ident = np.zeros(n, dtype=bool)
    nn, dd = _rows_of(num, n), _rows_of(den, n)
    for i in np.flatnonzero(exact):
        got = exact_gain_crossings(nn[i], dd[i])
        if got is None:
            ident[i] = True
            continue
        rows_l.append(np.full(len(got), i, dtype=cr.rows.dtype))
        w_l.append(np.array([p[0] for p in got], dtype=float))
        l_l.append(np.array([p[1] for p in got], dtype=complex))
    return np.concatenate(rows_l), np.concatenate(w_l), np.concatenate(l_l), ident
