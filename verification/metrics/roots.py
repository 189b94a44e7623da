"""Polynomial roots of batches of rows, and real positive crossings bracketed and refined.

Conditioning.  Loop polynomials have degree 8-10 with coefficients spanning ~20 decades, the
polynomials in u = w^2 built from them twice that.  Before forming a companion matrix every row is
rescaled by its own reference frequency ``w0 = |a_j / a_0|^(1/(d-j))`` (a_j the lowest nonzero
coefficient: the geometric mean of the nonzero root magnitudes): with ``s = w0 x`` the scaled
polynomial has leading and lowest coefficients of modulus 1, and LAPACK's balanced ``geev``
(``np.linalg.eigvals``) sees entries of order one.  Rows of one batch may have different degrees
(leading zeros): rows are grouped by degree, one batched ``eigvals`` call per group.

Crossings (:func:`positive_crossings`).  The eigenvalues only *locate* the real positive roots of
a polynomial in u; each candidate is bracketed between its neighbours (geometric midpoints) and the
sign change is refined by bisection on a separate, well-conditioned evaluation of a function with
the same sign (e.g. log|N(jw)| - log|D(jw)| from Horner's rule instead of the expanded |N|^2 - |D|^2).
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from dlsq.verification.metrics.polynomials import as_rows, degrees

__all__ = ["reference_frequency", "scaled_roots", "roots_rows", "rightmost", "pole_text", "bisect_bracket",
           "Peak", "golden_max", "Crossings", "positive_crossings", "TIGHT_BRACKET"]


def _trim_leading(poly: np.ndarray) -> np.ndarray:
    """Drop leading columns that are zero in every row (a batch shares one degree)."""
    k = 0
    while k < poly.shape[1] - 1 and np.all(poly[:, k] == 0.0):
        k += 1
    return poly[:, k:]


def reference_frequency(poly) -> np.ndarray:
    """Per-row ``w0 = |a_j / a_0|^(1/(d-j))`` (a_j the lowest nonzero coefficient): the geometric mean
    of the nonzero root magnitudes.  1 rad/s for a row with a single nonzero coefficient."""
    p = _trim_leading(as_rows(poly))
    d = p.shape[1] - 1
    if d == 0:
        return np.ones(p.shape[0])
    nz = p != 0.0
    last = d - np.argmax(nz[:, ::-1], axis=1)           # index of the lowest nonzero coefficient
    span = last.astype(float)                            # d - j in descending-power terms: last - 0
    lowest = np.abs(p[np.arange(p.shape[0]), last])
    with np.errstate(divide="ignore", invalid="ignore"):
        w0 = np.where(span > 0, (lowest / np.abs(p[:, 0])) ** (1.0 / np.maximum(span, 1.0)), 1.0)
    return np.where(np.isfinite(w0) & (w0 > 0), w0, 1.0)


def _scaled(poly: np.ndarray, w0: np.ndarray) -> np.ndarray:
    """Monic coefficients of q(x) = p(w0 x) / (a_0 w0^d), rows (n, d+1)."""
    d = poly.shape[1] - 1
    q = poly * w0[:, None] ** np.arange(d, -1, -1)[None, :]
    return q / q[:, :1]


def scaled_roots(poly) -> np.ndarray:
    """Roots of every row of ``poly`` (n, d+1), descending powers of s, all of one degree d (the
    leading coefficient nonzero): array (n, d) complex.  Companion matrix of the monic polynomial in
    x = s / w0 (module docstring), one ``np.linalg.eigvals`` call for the stack, then s = w0 x."""
    p = _trim_leading(as_rows(poly))
    n, k = p.shape
    d = k - 1
    if d == 0:
        return np.zeros((n, 0), dtype=complex)
    w0 = reference_frequency(p)
    q = _scaled(p, w0)
    comp = np.zeros((n, d, d))
    comp[:, 0, :] = -q[:, 1:]
    if d > 1:
        idx = np.arange(d - 1)
        comp[:, idx + 1, idx] = 1.0
    return np.linalg.eigvals(comp) * w0[:, None]


def roots_rows(poly) -> np.ndarray:
    """Roots of every row (rows may differ in degree: leading zeros), (n, dmax) complex, NaN-padded."""
    p = as_rows(poly)
    n, k = p.shape
    deg = degrees(p)
    out = np.full((n, max(int(deg.max(initial=0)), 0)), np.nan + 0j)
    for d in np.unique(deg):
        if d < 1:
            continue
        rows = np.flatnonzero(deg == d)
        out[rows, :d] = scaled_roots(p[rows, k - 1 - d:])
    return out


def rightmost(roots) -> np.ndarray:
    """The root with the largest real part in every row, (n,) complex (ties: larger imaginary part);
    NaN padding ignored; NaN for a row without roots."""
    r = np.asarray(roots)
    if r.shape[1] == 0:
        return np.full(r.shape[0], np.nan + 0j)
    key = np.where(np.isnan(r.real), -np.inf, r.real + 1e-12 * np.abs(r) * np.sign(r.imag))
    pick = r[np.arange(r.shape[0]), np.argmax(key, axis=1)]
    return np.where(np.isinf(key.max(axis=1)), np.nan + 0j, pick)


def pole_text(p: complex) -> str:
    """``+70.3`` or ``+70.3 ± 512j`` (rad/s) for report messages."""
    if abs(p.imag) < 1e-9 * max(abs(p), 1.0):
        return f"{p.real:+.4g} rad/s"
    return f"{p.real:+.4g} ± {abs(p.imag):.4g}j rad/s"


def bisect_bracket(func, lo, hi, *, steps: int = 32, log: bool = True) -> np.ndarray:
    """Vectorised bisection: for every k, a root of ``func`` in [lo_k, hi_k].

    ``func(x (k,)) -> (k,)`` real; the caller guarantees a sign change over each bracket.  On a
    log-spaced bracket (``log=True``) the midpoint is geometric.  32 steps shrink a bracket by 2^-32.
    """
    lo = np.asarray(lo, dtype=float).copy()
    hi = np.asarray(hi, dtype=float).copy()
    flo = func(lo)
    for _ in range(steps):
        mid = np.sqrt(lo * hi) if log else 0.5 * (lo + hi)
        fm = func(mid)
        keep_hi = np.sign(fm) == np.sign(flo)
        lo = np.where(keep_hi, mid, lo)
        flo = np.where(keep_hi, fm, flo)
        hi = np.where(keep_hi, hi, mid)
    return np.sqrt(lo * hi) if log else 0.5 * (lo + hi)


_GOLD = (np.sqrt(5.0) - 1.0) / 2.0


class Peak(NamedTuple):
    """Result of :func:`golden_max` (unpacks as ``at, value``)."""

    at: np.ndarray       # argmax per bracket
    value: np.ndarray    # the maximum there


def golden_max(func, lo, hi, *, steps: int = 40, log: bool = True) -> Peak:
    """Vectorised golden-section search for a maximum of a unimodal ``func`` on every [lo_k, hi_k]."""
    tr = np.exp if log else (lambda v: v)
    a = np.log(lo) if log else np.asarray(lo, dtype=float)
    b = np.log(hi) if log else np.asarray(hi, dtype=float)
    c = b - _GOLD * (b - a)
    d = a + _GOLD * (b - a)
    fc, fd = func(tr(c)), func(tr(d))
    for _ in range(steps):
        left = fc >= fd
        a, b = np.where(left, a, c), np.where(left, d, b)
        c_new = np.where(left, b - _GOLD * (b - a), d)
        d_new = np.where(left, c, a + _GOLD * (b - a))
        f_new = func(tr(np.where(left, c_new, d_new)))
        fc, fd = np.where(left, f_new, fd), np.where(left, fc, f_new)
        c, d = c_new, d_new
    best = fc >= fd
    return Peak(tr(np.where(best, c, d)), np.where(best, fc, fd))


class Crossings(NamedTuple):
    """Real positive roots found by :func:`positive_crossings` (flat over all rows)."""

    rows: np.ndarray       # (m,) row index
    w: np.ndarray          # (m,) rad/s
    rising: np.ndarray     # (m,) bool: the sign function goes from negative to positive


#: relative half-width of the first, tight bracket tried around an eigenvalue candidate
TIGHT_BRACKET = 1e-7
#: Illinois iterations on a bracket in log w (superlinear: from a factor-1e3 bracket of a simple
#: root to machine precision in ~12; a bisection step is taken wherever the secant leaves the bracket)
ILLINOIS_STEPS = 18


def _illinois(func, rows, a, b, fa, fb, steps: int = ILLINOIS_STEPS):
    """Vectorised Illinois regula falsi for a root of func(rows, x) in [a, b] (fa, fb of opposite
    sign); brackets stay valid; returns the end with the smaller |f| (or the midpoint if equal)."""
    side = np.zeros(a.shape, dtype=int)
    for _ in range(steps):
        with np.errstate(divide="ignore", invalid="ignore"):
            x = b - fb * (b - a) / (fb - fa)
        x = np.where(np.isfinite(x) & (x > a) & (x < b), x, 0.5 * (a + b))
        fx = func(rows, x)
        left = np.sign(fx) == np.sign(fa)              # root in [x, b]
        a, fa = np.where(left, x, a), np.where(left, fx, fa)
        b, fb = np.where(left, b, x), np.where(left, fb, fx)
        fb = np.where(left & (side == 1), 0.5 * fb, fb)
        fa = np.where(~left & (side == -1), 0.5 * fa, fa)
        side = np.where(left, 1, -1)
    return np.where(np.abs(fa) < np.abs(fb), a, np.where(np.abs(fb) < np.abs(fa), b, 0.5 * (a + b)))


def positive_crossings(poly_u, sign_fn: Callable[[np.ndarray, np.ndarray], np.ndarray], *,
                       upper=None) -> Crossings:
    """Every sign change of ``sign_fn`` at a real positive root of the polynomial rows ``poly_u``.

    ``poly_u`` (n, k): ascending coefficients of a polynomial in u = w^2 whose positive roots are the
    crossings; ``sign_fn(rows (m,), w (m,)) -> (m,)`` a well-conditioned real function of w with the
    same sign as the polynomial (NaN where undefined); ``upper`` (n,) optional: only roots with
    w < upper.  Each candidate sqrt(Re u_c) (roots with Re u_c > 0 within 30 deg of the real axis) is
    bracketed by its neighbours' geometric midpoints (first/last: a factor 1e3 out); a bracket
    whose ends differ in sign is refined on ``sign_fn`` by Illinois regula falsi in log w (first on the
    tight bracket c (1 -/+ 1e-7) when that already changes sign), superlinear to machine precision.
    """
    u = as_rows(poly_u)
    r = roots_rows(u[:, ::-1])
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r.real > 0) & (np.abs(r.imag) <= 0.58 * r.real)
        if upper is not None:
            ok &= np.sqrt(np.abs(r.real)) < np.asarray(upper, dtype=float)[:, None]
    rows, cols = np.nonzero(ok)
    if rows.size == 0:
        return Crossings(np.zeros(0, dtype=int), np.zeros(0), np.zeros(0, dtype=bool))
    c = np.sqrt(r.real[rows, cols])
    order = np.lexsort((c, rows))
    rows, c = rows[order], c[order]
    keep = np.ones(c.size, dtype=bool)                      # drop duplicates (double candidates)
    keep[1:] = ~((rows[1:] == rows[:-1]) & (c[1:] <= c[:-1] * (1.0 + 1e-12)))
    rows, c = rows[keep], c[keep]
    first = np.ones(c.size, dtype=bool)
    first[1:] = rows[1:] != rows[:-1]
    last = np.ones(c.size, dtype=bool)
    last[:-1] = rows[1:] != rows[:-1]
    lo = np.where(first, c * 1e-3, np.sqrt(np.roll(c, 1) * c))
    hi = np.where(last, c * 1e3, np.sqrt(np.roll(c, -1) * c))
    if upper is not None:
        hi = np.minimum(hi, np.asarray(upper, dtype=float)[rows])
    tlo, thi = c * (1.0 - TIGHT_BRACKET), np.minimum(c * (1.0 + TIGHT_BRACKET), hi)
    f = sign_fn(np.concatenate([rows] * 4), np.concatenate([lo, hi, tlo, thi]))
    flo, fhi, ftlo, fthi = np.split(f, 4)
    tight = (np.sign(ftlo) * np.sign(fthi) < 0) & (tlo > lo)
    outer = np.sign(flo) * np.sign(fhi) < 0
    use = tight | outer
    rows, c = rows[use], c[use]
    lo = np.where(tight, tlo, lo)[use]
    hi = np.where(tight, thi, hi)[use]
    flo = np.where(tight, ftlo, flo)[use]
    rising = np.where(tight, fthi, fhi)[use] > 0
    if rows.size:
        fhi = np.where(tight, fthi, fhi)[use]
        x = _illinois(lambda r, xx: sign_fn(r, np.exp(xx)), rows, np.log(lo), np.log(hi), flo, fhi)
        return Crossings(rows, np.exp(x), rising)
    return Crossings(rows, np.sqrt(lo * hi), rising)
