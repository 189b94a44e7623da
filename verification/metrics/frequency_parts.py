"""Building blocks of the frequency metrics (:mod:`dlsq.verification.metrics.frequency`): Horner
values on the axis (plain and compensated), log-magnitude and log-derivative sign functions, zeros
of a polynomial on the axis to working precision, per-row balancing and reference frequencies, the
modal sample points of the scan, the stationary points of |a/b|, and the limits at w = 0 and inf.
"""
from __future__ import annotations

import numpy as np

from dlsq.verification.metrics.polynomials import (abs2_u, degrees, deriv_s, deriv_u, leading, polyadd_rows,
                                                   polymul_rows, polyval_jw, polyval_jw_accurate)
from dlsq.verification.metrics.roots import batch_roots, positive_crossings, reference_frequency

__all__ = ["dc_gain", "AXIS_ZERO_ULPS", "MODAL_OFFSETS"]


def _at_jw(p, rows, w, acc=False):
    """p(jw) by Horner's rule; ``acc``: compensated (twice the working precision), for refined
    points and the values there (the scan only needs signs)."""
    if acc:
        return polyval_jw_accurate(p, rows, w)
    return polyval_jw(p, rows, w)


def _logabs(p, rows, w, acc=False):
    with np.errstate(divide="ignore"):
        return np.log(np.abs(_at_jw(p, rows, w, acc)))


def _logderiv(p, dp, rows, w, acc=False):
    """d/dw log|p(jw)| = Re(j p'(jw) / p(jw))."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return (1j * _at_jw(dp, rows, w, acc) / _at_jw(p, rows, w, acc)).real


#: |p(jw)| at most this many unit roundoffs times sum_k |p_k| w^k is a zero of p on the axis to
#: working precision (the Horner value cannot be told from 0)
AXIS_ZERO_ULPS = 64.0


def _axis_zero(p, rows, w):
    """True where p(jw) = 0 to working precision (see AXIS_ZERO_ULPS)."""
    w = np.asarray(w, dtype=float)
    c = p[rows] if p.shape[0] > 1 else np.broadcast_to(p, (w.shape[0], p.shape[1]))
    scale = np.zeros(w.shape)
    for j in range(c.shape[1]):
        scale = scale * w + np.abs(c[:, j])
    deg = np.maximum(degrees(c), 0) + 1
    return np.abs(_at_jw(p, rows, w)) <= AXIS_ZERO_ULPS * deg * np.finfo(float).eps * scale


def _balanced(p_desc, w0):
    """(q, log k) with p(w0 x) = k q(x), max_i |q_i| = 1 per row (descending in x): the polynomials in
    u = (w / w0)^2 built from q neither over- nor underflow (w0 ~ the row's root magnitudes)."""
    d = p_desc.shape[1] - 1
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        lg = np.log(np.abs(p_desc)) + np.log(w0)[:, None] * np.arange(d, -1, -1)[None, :]
        top = np.max(np.where(p_desc != 0, lg, -np.inf), axis=1, keepdims=True)
        top = np.where(np.isfinite(top), top, 0.0)
        q = np.where(p_desc != 0, np.sign(p_desc) * np.exp(lg - top), 0.0)
    return q, top[:, 0]


def _rows_of(p, n):
    return np.broadcast_to(p, (n, p.shape[1])) if p.shape[0] == 1 else p


def _scale_of(n, *polys):
    """A per-row reference frequency of a set of polynomials: that of their product."""
    prod = np.ones((n, 1))
    for p in polys:
        prod = polymul_rows(prod, _rows_of(p, n))
    return reference_frequency(prod)


#: sample offsets (in units of sigma) about omega of every lightly damped root -sigma + j omega
MODAL_OFFSETS = (0.0, -0.5, 0.5, -2.0, 2.0)


def _modal_points(n, *polys):
    """Sample frequencies around the axis features of the polynomials' roots z = -sigma + j omega:
    |z|, and omega + MODAL_OFFSETS sigma for lightly damped roots (sigma < omega), where a
    resonance or notch puts a narrow feature.  (rows, w)."""
    rows_l, w_l = [], []
    for p in polys:
        r = batch_roots(p)      # a single row once, for every row; a batch's rows once per run
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(r) & (r.imag >= 0)
        ri, ci = np.nonzero(ok)
        z = r[ri, ci]
        if p.shape[0] == 1 and n > 1:
            ri = np.repeat(np.arange(n), z.size)
            z = np.tile(z, n)
        om, sg = np.abs(z.imag), np.abs(z.real)
        rows_l.append(ri)
        w_l.append(np.abs(z))
        light = om > sg
        rl, oml, sgl = ri[light], om[light], sg[light]
        for f in MODAL_OFFSETS:
            rows_l.append(rl)
            w_l.append(oml + f * sgl)
    return np.concatenate(rows_l), np.concatenate(w_l)


def dc_gain(num, den) -> np.ndarray:
    """num(0)/den(0) per row (inf/NaN where den(0) = 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return num[:, -1] / den[:, -1]


def _limit_inf(num, den) -> np.ndarray:
    """lim_{s->inf} num/den per row: ratio of leading coefficients if the degrees agree, 0 if
    strictly proper, inf if improper."""
    dn, dd = degrees(num), degrees(den)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = leading(num) / leading(den)
    return np.where(dn == dd, ratio, np.where(dn < dd, 0.0, np.inf))


def _stationary(a, b, rows_n, upper=None, modal=None):
    """Real positive stationary points of |a(jw)/b(jw)| (crossings of d/dw log|a/b|); ``modal``: the
    sample points of :func:`_modal_points` if already known (else from a and b)."""
    n = rows_n
    a, b = _rows_of(a, n), _rows_of(b, n)
    w0 = _scale_of(n, a, b)
    qa, _ = _balanced(a, w0)
    qb, _ = _balanced(b, w0)
    aa, bb = abs2_u(qa), abs2_u(qb)
    poly = polyadd_rows(polymul_rows(deriv_u(aa), bb), -polymul_rows(aa, deriv_u(bb)), ascending=True)
    da, db = deriv_s(a), deriv_s(b)
    return positive_crossings(poly, lambda r, w, acc=False: _logderiv(a, da, r, w, acc) - _logderiv(b, db, r, w, acc),
                              upper=upper,
                              scale=w0, extra=_modal_points(n, a, b) if modal is None else modal)


def _first_per_row(rows, key, n):
    """Index (into rows/key) of the smallest key per row, and a has-mask (n,)."""
    order = np.lexsort((key, rows))
    rs = rows[order]
    first = np.ones(rs.size, dtype=bool)
    first[1:] = rs[1:] != rs[:-1]
    pick = np.full(n, -1)
    pick[rs[first]] = order[first]
    return pick, pick >= 0


def _none(n):
    return [None] * n
