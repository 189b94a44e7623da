"""Value sets of the inverse loop z = 1/L over a parameter cell, and the planar geometry on them.

A cell is a box K_qi in [k1, k2], w_n in [n1, n2], zeta in [z1, z2].  With u = 1/w_n in
[u1, u2] = [1/n2, 1/n1] and (alpha', beta') = (u^2, 2 zeta u) (see ``structure``) the cell maps to

    { gamma (alpha', beta', 1) : gamma in [1/k2, 1/k1], alpha' in [u1^2, u2^2],
                                 2 z1 sqrt(alpha') <= beta' <= 2 z2 sqrt(alpha') }.

sqrt is concave, so the region above 2 z1 sqrt(alpha') lies above its chord and the region below
2 z2 sqrt(alpha') below its tangents at the two ends; the tangents meet at (u1 u2, z2 (u1 + u2)).
Hence the PENTAGON (alpha', beta') with vertices

    (u1^2, 2 z1 u1), (u2^2, 2 z1 u2), (u2^2, 2 z2 u2), (u1 u2, z2 (u1 + u2)), (u1^2, 2 z2 u1)

covers the cell's (alpha', beta') image (four of its vertices are images of cell corners), and the
frustum {gamma q : q in pentagon, gamma in [1/k2, 1/k1]} (convex, 10 vertices) covers the cell.
z(s) is linear in (gamma alpha', gamma beta', gamma) at every fixed s, so the value set of z over
the cell lies in the convex hull of the 10 vertex images (:func:`cover_points`): a polygon on which
distances and extremes are exact (Barmish, *New Tools for Robustness of Linear Systems*, value
sets of polytopes; the hull's edges are among the segments between vertex images, the edge
theorem of Bartlett, Hollot and Lin).

The geometry helpers take point sets P (n, m) complex, one convex hull per row, and never build
the hull explicitly: every extreme over hull(P) is attained on a segment between two points of P.
"""
from __future__ import annotations

import numpy as np

__all__ = ["pentagon", "cover_points", "centre_of", "z_at", "hull_distance", "max_modulus",
           "real_axis_range", "max_arg_in_annulus", "PAIRS", "row_max", "row_min"]


#: rows at most this long are reduced column by column: numpy's reduction along a short last axis
#: pays a per-row cost (measured: ~5x slower than the column loop for 5 columns, ~1.3x for 10;
#: faster for 45, the segments of a 10-point cover)
_SHORT_ROWS = 12


def _reduce_rows(a: np.ndarray, ufunc) -> np.ndarray:
    if a.shape[1] > _SHORT_ROWS or a.shape[1] == 0:
        return ufunc.reduce(a, axis=1)
    out = a[:, 0].copy()
    for j in range(1, a.shape[1]):
        ufunc(out, a[:, j], out=out)
    return out


def row_max(a: np.ndarray) -> np.ndarray:
    """``a.max(axis=1)`` of a 2-D array, the same values (NaN propagates), faster for short rows."""
    return _reduce_rows(a, np.maximum)


def row_min(a: np.ndarray) -> np.ndarray:
    """``a.min(axis=1)`` of a 2-D array, the same values (NaN propagates), faster for short rows."""
    return _reduce_rows(a, np.minimum)


def _pairs(m: int):
    i, j = np.triu_indices(m, k=1)
    return i, j


#: Segment index pairs for the 10-point covers.
PAIRS = _pairs(10)


def pentagon(cells: np.ndarray):
    """(alpha', beta') of the 5 pentagon vertices per cell: two arrays (n, 5)."""
    n1, n2 = cells[:, 1, 0], cells[:, 1, 1]
    z1, z2 = cells[:, 2, 0], cells[:, 2, 1]
    u1, u2 = 1.0 / n2, 1.0 / n1
    alpha = np.stack([u1 * u1, u2 * u2, u2 * u2, u1 * u2, u1 * u1], axis=1)
    beta = np.stack([2 * z1 * u1, 2 * z1 * u2, 2 * z2 * u2, z2 * (u1 + u2), 2 * z2 * u1], axis=1)
    return alpha, beta


def cover_points(cells: np.ndarray, s: np.ndarray, g: np.ndarray, pent=None):
    """Vertex images of z over each cell at s (n,), with g = 1/K(s) (n,): (P (n, 10), Nmax (n,)).

    ``Nmax`` = max over the pentagon of |1 + beta' s + alpha' s^2| (a bound for the true cell).
    ``pent``: ``pentagon(cells)`` if the caller has it (e.g. one cell's repeated over segments)."""
    alpha, beta = pentagon(cells) if pent is None else pent
    s = s[:, None]
    nq = 1.0 + beta * s + alpha * s * s                     # (n, 5)
    gam = 1.0 / cells[:, 0, ::-1]                           # (n, 2): 1/k2, 1/k1
    pts = (gam[:, :, None] * (nq * g[:, None])[:, None, :]).reshape(len(cells), 10)
    return pts, row_max(np.abs(nq))


def centre_of(cells: np.ndarray) -> np.ndarray:
    """Cell centres (n, 3) in (K_qi, w_n, zeta)."""
    return 0.5 * (cells[:, :, 0] + cells[:, :, 1])


def z_at(x: np.ndarray, s: np.ndarray, g: np.ndarray) -> np.ndarray:
    """z = 1/L at parameter points x (n, 3) and s (n,), g = 1/K(s): exact point values (n,)."""
    kq, wn, zeta = x[:, 0], x[:, 1], x[:, 2]
    return (1.0 + 2.0 * zeta * s / wn + (s / wn) ** 2) * g / kq


def _segments(p: np.ndarray):
    i, j = _pairs(p.shape[1])
    return p[:, i], p[:, j]


def hull_distance(p: np.ndarray, x) -> np.ndarray:
    """Distance from x (n,) (or a scalar) to hull(P) per row; 0 if x is in the hull."""
    q = p - np.asarray(x)[..., None] if np.ndim(x) else p - x
    a, b = _segments(q)
    d = b - a
    dd = (d.real ** 2 + d.imag ** 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip(-(a.real * d.real + a.imag * d.imag) / dd, 0.0, 1.0)
    t = np.where(dd > 0, t, 0.0)
    dist = np.abs(a + t * d).min(axis=1)
    # inside: the angles of the points seen from x leave no gap larger than pi
    ang = np.sort(np.angle(q), axis=1)
    gaps = np.diff(np.concatenate([ang, ang[:, :1] + 2 * np.pi], axis=1), axis=1)
    inside = (row_max(gaps) <= np.pi) | (row_min(np.abs(q)) == 0.0)
    return np.where(inside, 0.0, dist)


def max_modulus(p: np.ndarray, x=0.0) -> np.ndarray:
    """max over hull(P) of |z - x| (attained at a point of P)."""
    q = p - np.asarray(x)[..., None] if np.ndim(x) else p - x
    return row_max(np.abs(q))


def real_axis_range(p: np.ndarray, r: np.ndarray):
    """[xa, xb] ⊇ {x real : dist(x, hull(P)) <= r} per row; NaN, NaN where it is empty.

    hull(P) ∩ {|Im| <= r} has its extreme real parts at points of P in the strip or where the
    segments between points cross Im = ±r; widening that range by r gives the cover."""
    r = np.asarray(r, float)
    lo = np.full(p.shape[0], np.inf)
    hi = np.full(p.shape[0], -np.inf)
    ins = np.abs(p.imag) <= r[:, None]
    lo = np.minimum(lo, np.where(ins, p.real, np.inf).min(axis=1))
    hi = np.maximum(hi, np.where(ins, p.real, -np.inf).max(axis=1))
    a, b = _segments(p)
    for level in (r, -r):
        lv = level[:, None]
        da, db = a.imag - lv, b.imag - lv
        cross = (da * db <= 0) & (da != db)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(cross, da / (da - db), 0.0)
        xr = a.real + t * (b.real - a.real)
        lo = np.minimum(lo, np.where(cross, xr, np.inf).min(axis=1))
        hi = np.maximum(hi, np.where(cross, xr, -np.inf).max(axis=1))
    empty = ~np.isfinite(lo)
    return np.where(empty, np.nan, lo - r), np.where(empty, np.nan, hi + r)


def max_arg_in_annulus(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Upper bound of arg(y) (rad, in (-pi, pi]) over y with |y| = 1 and dist(y, hull(P)) <= r.

    -inf where no such y exists; pi where the cover hull(P) ⊕ disk(r) may meet the negative real
    axis in the annulus 1 - r <= |x| <= 1 + r (the branch cut).  Why that test, and why with the
    disk: take y with |y| = 1 and q in hull(P) with |y - q| <= r; then |q| is in the annulus, and
    the segment [q, y] lies in the cover and within r of y, so each of its points x has
    1 - r <= |x| <= 1 + r.  If no real x <= 0 of the cover lies in that annulus, the segment does
    not cross the cut (nor pass through 0, since r < 1), arg is continuous along it, and
    |arg y - arg q| is the angle the segment subtends at 0, at most asin(r / |q|) <= asin(r / (1 - r)).
    Testing the bare hull is not enough: a hull just below the negative real axis has points of
    its r-disk just above it, whose argument is near +pi while the hull's is near -pi.
    The extremes of arg q over hull(P) ∩ annulus lie at points of P in the annulus or where
    segments between points cross the two circles (arg is monotone along a segment and along an
    arc that do not cross the cut)."""
    r = np.asarray(r, float)
    n = p.shape[0]
    r_in, r_out = 1.0 - r, 1.0 + r
    best = np.full(n, -np.inf)
    cut = np.zeros(n, dtype=bool)
    mod = np.abs(p)
    ins = (mod >= r_in[:, None]) & (mod <= r_out[:, None])
    best = np.maximum(best, np.where(ins, np.angle(p), -np.inf).max(axis=1))
    a, b = _segments(p)
    d = b - a
    dd = d.real ** 2 + d.imag ** 2
    ad = a.real * d.real + a.imag * d.imag
    aa = a.real ** 2 + a.imag ** 2
    for rad in (r_in, r_out):
        # |a + t d|^2 = rad^2: dd t^2 + 2 ad t + aa - rad^2 = 0
        c = aa - rad[:, None] ** 2
        disc = ad * ad - dd * c
        ok = (disc >= 0) & (dd > 0)
        sq = np.sqrt(np.where(ok, disc, 0.0))
        for sgn in (-1.0, 1.0):
            with np.errstate(invalid="ignore", divide="ignore"):
                t = np.where(ok, (-ad + sgn * sq) / dd, -1.0)
            hit = ok & (t >= 0) & (t <= 1)
            q = a + np.where(hit, t, 0.0) * d
            best = np.maximum(best, np.where(hit, np.angle(q), -np.inf).max(axis=1))
    # branch cut: (hull(P) ⊕ disk(r)) ∩ R ⊆ [xa, xb]; does its negative part meet [-(1 + r), -(1 - r)]?
    # (the disk belongs in this test: see the docstring)
    xa, xb = real_axis_range(p, r)
    with np.errstate(invalid="ignore"):
        cut |= (xa <= -r_in) & (np.minimum(xb, 0.0) >= -r_out)
    cut |= ~(r_in > 0.0)          # r >= 1 (or NaN): the segment may pass through 0
    # no point of the cover on the unit circle at all
    far = (hull_distance(p, 0.0) - r > 1.0) | (max_modulus(p) + r < 1.0)
    best = np.where(far, -np.inf, best)
    cut &= ~far
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        widen = np.arcsin(np.clip(r / np.maximum(r_in, 1e-300), 0.0, 1.0))
    out = np.where(np.isfinite(best), np.minimum(best + widen, np.pi), -np.inf)
    return np.where(cut, np.pi, out)
