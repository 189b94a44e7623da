"""Polynomial roots of batches of rows, and real positive crossings bracketed and refined.

Conditioning.  Loop polynomials have degree 8-10 with coefficients spanning ~20 decades, the
polynomials in u = w^2 built from them twice that.  Before forming a companion matrix every row is
rescaled by its own reference frequency ``w0 = |a_j / a_0|^(1/(d-j))`` (a_j the lowest nonzero
coefficient: the geometric mean of the nonzero root magnitudes): with ``s = w0 x`` the scaled
polynomial has leading and lowest coefficients of modulus 1, and LAPACK's balanced ``geev``
(``np.linalg.eigvals``) sees entries of order one.  Rows of one batch may have different degrees
(leading zeros): rows are grouped by degree, one batched ``eigvals`` call per group.

Clusters (:func:`refine_clusters`, in :mod:`~dlsq.verification.metrics.clusters`, re-exported
here).  Nearly repeated roots have ill-conditioned companion eigenvalues (error ~eps^(1/m) for an
m-fold root); a row whose linked roots have a large first-order error bound is re-solved to 20
digits (mpmath, 200 guard bits), or its cluster replaced by the centroid where that fails.

Crossings (:func:`positive_crossings`).  The eigenvalues of a polynomial in u only *seed* a
sign-change scan of a separate, well-conditioned evaluation of a function with the same sign
(e.g. log|N(jw)| - log|D(jw)| from Horner's rule instead of the expanded |N|^2 - |D|^2): samples
at every candidate and a ladder around it, at caller-given modal frequencies, and on a log grid;
every sign change between consecutive samples is refined (Illinois, then bisection to a checked
4e-16 bracket).  A real root returned complex by an ill-conditioned polynomial is still bracketed.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from dlsq.verification.metrics.clusters import (BACKWARD_ERROR, CLUSTER_CONDITION,  # noqa: F401 (re-exported)
                                             CLUSTER_DIGITS, CLUSTER_EXTRA_BITS, CLUSTER_LINK, refine_clusters)
from dlsq.verification.cache import shared
from dlsq.verification.metrics.polynomials import as_rows, degrees

__all__ = ["reference_frequency", "scaled_roots", "roots_rows", "batch_roots", "refine_clusters", "rightmost",
           "pole_text", "Crossings", "positive_crossings", "LADDER",
           "SCAN_PER_DECADE", "CONVERGED"]


def _trim_leading(poly: np.ndarray) -> np.ndarray:
    """Drop leading columns that are zero in every row (a batch shares one degree)."""
    k = 0
    while k < poly.shape[1] - 1 and np.all(poly[:, k] == 0.0):
        k += 1
    return poly[:, k:]


def reference_frequency(poly) -> np.ndarray:
    """Per-row ``w0 = |a_j / a_0|^(1/(d-j))`` (a_j the lowest nonzero coefficient): the geometric mean
    of the nonzero root magnitudes.  1 rad/s for a row with a single nonzero coefficient.  Computed
    from logarithms, so coefficients near the ends of the float range neither over- nor underflow."""
    p = _trim_leading(as_rows(poly))
    d = p.shape[1] - 1
    if d == 0:
        return np.ones(p.shape[0])
    nz = p != 0.0
    lead_i = np.argmax(nz, axis=1)                       # index of the highest nonzero coefficient
    last = d - np.argmax(nz[:, ::-1], axis=1)           # index of the lowest nonzero coefficient
    span = (last - lead_i).astype(float)
    r = np.arange(p.shape[0])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        lw = (np.log(np.abs(p[r, last])) - np.log(np.abs(p[r, lead_i]))) / np.maximum(span, 1.0)
        w0 = np.where(span > 0, np.exp(lw), 1.0)
    return np.where(np.isfinite(w0) & (w0 > 0), w0, 1.0)


def _scaled(poly: np.ndarray, w0: np.ndarray) -> np.ndarray:
    """Monic coefficients of q(x) = p(w0 x) / (a_0 w0^d), rows (n, d+1)."""
    d = poly.shape[1] - 1
    with np.errstate(divide="ignore", over="ignore", under="ignore", invalid="ignore"):
        lg = np.log(np.abs(poly)) + np.log(w0)[:, None] * np.arange(d, -1, -1)[None, :]
        q = np.sign(poly) * np.sign(poly[:, :1]) * np.exp(lg - lg[:, :1])
    return np.where(poly == 0.0, 0.0, q)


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
    fin = np.all(np.isfinite(comp), axis=(1, 2))
    out = np.full((n, d), np.nan + 0j)
    if fin.any():       # a row whose scaled coefficients overflow has no float roots (NaN: the caller decides)
        out[fin] = np.linalg.eigvals(comp[fin]) * w0[fin, None]
    return out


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


def batch_roots(poly) -> np.ndarray:
    """:func:`roots_rows` of a batch's rows, computed once per run (``verification.cache.shared``,
    read-only): num L, den L and char serve several metrics and the closed-loop poles.  A single
    row (a bound, the pre-filter) is solved at each call."""
    p = as_rows(poly)
    return roots_rows(p) if p.shape[0] == 1 else shared("poly_roots", None, (p,), lambda: roots_rows(p))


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


class Crossings(NamedTuple):
    """Real positive roots found by :func:`positive_crossings` (flat over all rows)."""

    rows: np.ndarray       # (m,) row index
    w: np.ndarray          # (m,) rad/s
    rising: np.ndarray     # (m,) bool: the sign function goes from negative to positive


#: relative offsets of the sample ladder placed around every near-real eigenvalue candidate
LADDER = (1e-8, 1e-5, 1e-2)
#: log-spaced scan points per decade between the smallest and the largest candidate
SCAN_PER_DECADE = 4
#: Illinois iterations on a bracket in log w before the bisection that finishes every bracket
ILLINOIS_STEPS = 18
#: a refined bracket is accepted when (hi - lo) <= CONVERGED * hi (or no float lies in between)
CONVERGED = 4e-16
#: bisection steps after Illinois; enough to finish any bracket of positive floats (~2100 bits)
MAX_BISECTIONS = 1100


def _refine(func, rows, lo, hi, flo, fhi):
    """Root of ``func(rows, w)`` in every bracket [lo, hi] (flo, fhi of opposite sign): Illinois
    regula falsi in log w (superlinear for simple roots), then bisection in w until every bracket
    is CONVERGED (checked: the returned point lies in a sign-changing bracket that narrow).
    Returns (w, rising)."""
    lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
    fa, fb = np.array(flo, dtype=float), np.array(fhi, dtype=float)
    sa = np.sign(fa)
    side = np.zeros(lo.shape, dtype=int)
    for _ in range(ILLINOIS_STEPS):
        a, b = np.log(lo), np.log(hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = b - fb * (b - a) / (fb - fa)
        wx = np.exp(np.where(np.isfinite(x) & (x > a) & (x < b), x, 0.5 * (a + b)))
        inside = (wx > lo) & (wx < hi)
        fx = func(rows, np.where(inside, wx, lo))
        good = inside & np.isfinite(fx) & (fx != 0)
        left = np.sign(fx) == sa                       # root in [x, b]
        upd_lo, upd_hi = good & left, good & ~left
        lo, fa = np.where(upd_lo, wx, lo), np.where(upd_lo, fx, fa)
        hi, fb = np.where(upd_hi, wx, hi), np.where(upd_hi, fx, fb)
        fb = np.where(upd_lo & (side == 1), 0.5 * fb, fb)
        fa = np.where(upd_hi & (side == -1), 0.5 * fa, fa)
        side = np.where(upd_lo, 1, np.where(upd_hi, -1, side))
        if not good.any() or np.all(hi - lo <= CONVERGED * hi):
            break
    active = np.ones(lo.shape, dtype=bool)
    for _ in range(MAX_BISECTIONS):
        mid = 0.5 * (lo + hi)
        active &= ~((hi - lo <= CONVERGED * hi) | (mid <= lo) | (mid >= hi))
        if not active.any():
            break
        idx = np.flatnonzero(active)
        fm = func(rows[idx], mid[idx])
        zero = fm == 0
        go_lo = (np.sign(fm) == sa[idx]) | ~np.isfinite(fm)   # NaN: shrink from below (stays a bracket)
        lo[idx] = np.where(go_lo | zero, mid[idx], lo[idx])
        hi[idx] = np.where(~go_lo | zero, mid[idx], hi[idx])
    return 0.5 * (lo + hi), sa < 0


def _candidates(poly_u, scale):
    """Per-row candidate frequencies from the eigenvalues of the u-polynomials: (rows, w, near_real)."""
    u = as_rows(poly_u)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        top = np.max(np.abs(u), axis=1, keepdims=True)
        u = np.where(top > 0, u / np.where(top > 0, top, 1.0), 0.0)
    r = roots_rows(u[:, ::-1])
    with np.errstate(invalid="ignore"):
        fin = np.isfinite(r) & (np.abs(r) > 0)
        mod = np.sqrt(np.abs(r))
        near = fin & (r.real > 0) & (np.abs(r.imag) <= 0.58 * r.real)
        pos = fin & (r.real > 0)
    sc = np.ones(u.shape[0]) if scale is None else np.asarray(scale, dtype=float)
    rows_m, cols_m = np.nonzero(fin)
    rows_p, cols_p = np.nonzero(pos)
    rows = np.concatenate([rows_m, rows_p])
    w = np.concatenate([mod[rows_m, cols_m], np.sqrt(r.real[rows_p, cols_p])]) * sc[rows]
    nr = np.concatenate([near[rows_m, cols_m], near[rows_p, cols_p]])
    return rows, w, nr


def positive_crossings(poly_u, sign_fn: Callable[[np.ndarray, np.ndarray], np.ndarray], *,
                       upper=None, scale=None, extra=None) -> Crossings:
    """Every sign change of ``sign_fn`` at a real positive root of the polynomial rows ``poly_u``.

    ``poly_u`` (n, k): ascending coefficients of a polynomial in u = (w / scale)^2 (``scale`` (n,),
    1 if omitted) whose positive roots are the crossings; ``sign_fn(rows (m,), w (m,)) -> (m,)`` a
    well-conditioned real function of w with the same sign as the polynomial (NaN where
    undefined); ``upper`` (n,) optional: only roots with w < upper; ``extra`` optional (rows, w):
    further sample frequencies (e.g. the modal frequencies of the underlying polynomials).

    The eigenvalues only *seed* a sign-change scan of ``sign_fn`` itself: every eigenvalue u_c
    gives the samples sqrt|u_c| and sqrt(Re u_c); near-real ones a ladder c (1 -/+ 1e-9 ... 3e-2);
    the scan adds SCAN_PER_DECADE log-spaced points over [min c / 1e3, max c 1e3] and the geometric
    midpoints of consecutive samples.  A real root perturbed off the axis or far along it by an
    ill-conditioned polynomial is therefore still bracketed by the samples around it.  Every sign
    change between consecutive samples is a certified bracket, refined by Illinois regula falsi in
    log w and finished by bisection to (hi - lo) <= 4e-16 hi (checked, see :func:`_refine`).
    """
    u = as_rows(poly_u)
    n = u.shape[0]
    rows, w, near = _candidates(u, scale)
    lad = np.array(LADDER)
    factors = np.concatenate([1.0 - lad, 1.0 + lad])
    rl = np.repeat(rows[near], factors.size)
    wl = (w[near][:, None] * factors[None, :]).ravel()
    parts_r, parts_w = [rows, rl], [w, wl]
    if extra is not None:
        er, ew = extra
        er, ew = np.asarray(er, dtype=int), np.asarray(ew, dtype=float)
        ok = np.isfinite(ew) & (ew > 0)
        parts_r.append(er[ok])
        parts_w.append(ew[ok])
    rows = np.concatenate(parts_r)
    w = np.concatenate(parts_w)
    if rows.size == 0:
        return Crossings(np.zeros(0, dtype=int), np.zeros(0), np.zeros(0, dtype=bool))
    # per-row span: the scan grid and the outer ends
    lo_r = np.full(n, np.inf)
    hi_r = np.zeros(n)
    np.minimum.at(lo_r, rows, w)
    np.maximum.at(hi_r, rows, w)
    has = np.isfinite(lo_r) & (hi_r > 0)
    lo_r = np.where(has, lo_r * 1e-3, 1.0)
    hi_r = np.where(has, hi_r * 1e3, 1.0)
    if upper is not None:
        up = np.broadcast_to(np.asarray(upper, dtype=float), (n,))
        hi_r = np.where(has, np.minimum(hi_r, up), hi_r)
    decades = np.where(has, np.log10(np.maximum(hi_r / lo_r, 1.0)), 0.0)
    cnt = np.where(has, np.ceil(decades * SCAN_PER_DECADE).astype(np.int64) + 1, 0)
    sr = np.repeat(np.arange(n), cnt)
    start = np.cumsum(cnt) - cnt
    k = np.arange(sr.size) - start[sr]
    frac = k / np.maximum(cnt[sr] - 1, 1)
    sw = lo_r[sr] * (hi_r[sr] / lo_r[sr]) ** frac
    rows = np.concatenate([rows, sr, np.flatnonzero(has), np.flatnonzero(has)])
    w = np.concatenate([w, sw, lo_r[has], hi_r[has]])
    keep = np.isfinite(w) & (w > 0) & has[rows]
    if upper is not None:
        keep &= w <= up[rows]
    rows, w = _sorted_by_row(rows[keep], w[keep], n)
    uniq = np.ones(w.size, dtype=bool)
    uniq[1:] = (rows[1:] != rows[:-1]) | (w[1:] != w[:-1])
    rows, w = rows[uniq], w[uniq]
    f = sign_fn(rows, w)
    ok = np.isfinite(f) & (f != 0)
    rows, w, f = rows[ok], w[ok], f[ok]
    f = _accurate_at_changes(sign_fn, rows, w, f)
    ok = np.isfinite(f) & (f != 0)
    rows, w, f = rows[ok], w[ok], f[ok]
    change = (rows[1:] == rows[:-1]) & (np.sign(f[1:]) != np.sign(f[:-1]))
    i = np.flatnonzero(change)                # (samples beyond ``upper`` were dropped above)
    if i.size == 0:
        return Crossings(np.zeros(0, dtype=int), np.zeros(0), np.zeros(0, dtype=bool))
    rr = rows[i]
    x, rising = _refine(sign_fn, rr, w[i], w[i + 1], f[i], f[i + 1])
    x = _polish(sign_fn, rr, x, w[i], w[i + 1])
    return Crossings(rr, x, rising)


def _sorted_by_row(rows, w, n):
    """(rows, w) ordered by row, then by w within a row (what ``np.lexsort((w, rows))`` gives, for
    finite w): scattered into an (n, max count) array padded with +inf, sorted along each row, and
    read back row-major; ~50x faster than the flat lexsort for the scan's ~10^5-10^6 samples."""
    if rows.size == 0:
        return rows, w
    key = rows.astype(np.int16 if n < 2 ** 15 else np.int64)
    order = np.argsort(key, kind="stable")               # radix sort for 16-bit keys
    rs, ws = rows[order], w[order]
    cnt = np.bincount(rs, minlength=n)
    start = np.cumsum(cnt) - cnt
    grid = np.full((n, int(cnt.max())), np.inf)
    grid[rs, np.arange(rs.size) - start[rs]] = ws
    grid.sort(axis=1)
    filled = np.arange(grid.shape[1])[None, :] < cnt[:, None]
    return np.nonzero(filled)[0], grid[filled]


def _accurate_at_changes(sign_fn, rows, w, f):
    """``f`` (the float samples of ``sign_fn`` on the sorted scan) with every sample at either end of
    a sign change replaced by the accurate (twice-precision) value, repeated until every sign change
    lies between accurately evaluated samples: a spurious pair of float sign changes at a tangency
    (|L| touching 1 to within the float evaluation error) is then no crossing."""
    f = f.copy()
    done = np.zeros(f.size, dtype=bool)
    for _ in range(64):
        change = (rows[1:] == rows[:-1]) & (np.sign(f[1:]) != np.sign(f[:-1]))
        i = np.flatnonzero(change)
        ends = np.zeros(f.size, dtype=bool)
        ends[i] = True
        ends[i + 1] = True
        todo = np.flatnonzero(ends & ~done)
        if todo.size == 0:
            break
        fa = sign_fn(rows[todo], w[todo], True)
        f[todo] = np.where(np.isfinite(fa) & (fa != 0), fa, f[todo])
        done[todo] = True
    return f


#: relative half-widths tried for the bracket of the accurate polish around a refined root
POLISH_BRACKETS = (1e-13, 1e-11, 1e-9, 1e-7, 1e-5)


def _polish(sign_fn, rows, x, lo, hi):
    """The refined roots checked again on ``sign_fn(rows, w, True)`` (the caller's twice-precision
    evaluation): where the accurate function changes sign over x (1 -/+ POLISH_BRACKETS[0]), x (a
    root of the float function to 4e-16) is also within 1e-13 of a root of the accurate one and
    stays (every metric value at a crossing or extremum moves by far less than 1e-6 relative over
    1e-13); otherwise the first wider bracket x (1 -/+ d) (inside the scan bracket [lo, hi]) with a
    sign change of the accurate function is refined on it to 4e-16 (:func:`_refine`): the float
    root was off.  Where none changes sign (well conditioned, or at a pole of the function) x stays."""
    out = x.copy()
    todo = np.ones(x.size, dtype=bool)
    acc = lambda r, w: sign_fn(r, w, True)              # noqa: E731
    for k, d in enumerate(POLISH_BRACKETS):
        idx = np.flatnonzero(todo)
        if idx.size == 0:
            break
        a = np.maximum(x[idx] * (1.0 - d), lo[idx])
        b = np.minimum(x[idx] * (1.0 + d), hi[idx])
        fa, fb = acc(rows[idx], a), acc(rows[idx], b)
        ok = np.isfinite(fa) & np.isfinite(fb) & (np.sign(fa) * np.sign(fb) < 0)
        if ok.any():
            j = idx[ok]
            if k > 0:
                out[j], _ = _refine(acc, rows[j], a[ok], b[ok], fa[ok], fb[ok])
            todo[j] = False
    return out
