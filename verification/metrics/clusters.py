"""Clusters of nearly repeated roots (:func:`refine_clusters`): detected a posteriori from the
first-order (Wilkinson) error bound of the computed roots, re-solved in extended precision
(mpmath) on the exact float coefficients, or replaced by their centroid.  Split from
:mod:`dlsq.verification.metrics.roots` (which re-exports these names); see its docstring.
"""
from __future__ import annotations

from dlsq.verification.metrics.extended import mp
import numpy as np

from dlsq.verification.metrics.polynomials import as_rows

__all__ = ["refine_clusters", "CLUSTER_LINK", "BACKWARD_ERROR", "CLUSTER_CONDITION", "CLUSTER_DIGITS",
           "CLUSTER_EXTRA_BITS"]


#: poles closer than this (relative) are linked into one cluster
CLUSTER_LINK = 0.02
#: backward error assumed for the companion eigenvalues (relative to the coefficients: a few ulps
#: times the degree covers LAPACK's balanced QR on the scaled companion matrix)
BACKWARD_ERROR = 1e-15
#: a linked root whose first-order (Wilkinson) error bound exceeds this (relative) makes its row
#: ill conditioned: it is re-solved in extended precision
CLUSTER_CONDITION = 1e-10
#: digits of the extended-precision re-solution of an ill-conditioned row (its convergence test is
#: absolute at this precision), and the guard bits it works with (a cluster loses ~m-fold digits)
CLUSTER_DIGITS = 20
CLUSTER_EXTRA_BITS = 200


def _links(r: np.ndarray) -> np.ndarray:
    """(n, d, d) bool: roots i != j of a row within CLUSTER_LINK relative of each other."""
    with np.errstate(invalid="ignore", divide="ignore"):
        mag = np.maximum(np.abs(r)[:, :, None], np.abs(r)[:, None, :])
        rel = np.abs(r[:, :, None] - r[:, None, :]) / mag
    link = np.isfinite(rel) & (rel <= CLUSTER_LINK)
    d = r.shape[1]
    link[:, np.arange(d), np.arange(d)] = False
    return link


def _wilkinson_error(poly: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(n, d) first-order error bound of every computed root relative to its modulus:
    BACKWARD_ERROR * sum_k |a_k| |z|^k / (|z| |p'(z)|), with p'(z) = a_0 prod_{j != i} (z - z_j) from
    the computed roots themselves.  Large for the members of a cluster (the product of the small
    distances), of the order of eps^(1/m - 1) for a repeated root: an a-posteriori test that does not
    depend on how far the ill-conditioned eigenvalues have drifted apart."""
    n, d = r.shape
    k = poly.shape[1]
    p = poly[:, k - 1 - d:]                                # rows of degree d (leading zeros dropped)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore", under="ignore"):
        az = np.abs(r)
        lz = np.log(np.where(az > 0, az, np.nan))
        la = np.log(np.abs(p))                              # -inf for zero coefficients
        powers = np.arange(d, -1, -1)
        terms = la[:, None, :] + lz[:, :, None] * powers[None, None, :]
        top = np.max(terms, axis=2, keepdims=True)
        lsum = top[:, :, 0] + np.log(np.sum(np.exp(terms - top), axis=2))
        diff = np.abs(r[:, :, None] - r[:, None, :])
        diff[:, np.arange(d), np.arange(d)] = 1.0
        lprod = np.log(np.abs(p[:, :1])) + np.sum(np.log(diff), axis=2)
        le = np.log(BACKWARD_ERROR) + lsum - lz - lprod
        return np.where(np.isnan(le), np.inf, np.exp(np.minimum(le, 700.0)))


def _mp_coefficients(*rows) -> list:
    """The exact sum of float coefficient rows (descending, aligned at the constant term) as mpf."""
    k = max(len(r) for r in rows)
    out = [mp.mpf(0)] * k
    with mp.workprec(4000):                 # floats of any exponents add exactly at 4000 bits
        for r in rows:
            for i, x in enumerate(r):
                out[k - len(r) + i] += mp.mpf(float(x))
    return out


def _mp_roots(row, init: np.ndarray) -> np.ndarray | None:
    """Roots of one descending row (exact float coefficients) to CLUSTER_DIGITS digits
    (Durand-Kerner from the eigenvalues ``init``, nudged off the real axis, then from mpmath's own
    start); None if neither converges (an exactly repeated root, where it converges only linearly)."""
    c = list(row) if isinstance(row, list) else [mp.mpf(float(x)) for x in row]
    while len(c) > 1 and c[0] == 0:
        c = c[1:]
    if len(c) < 2:
        return np.zeros(0, dtype=complex)
    # Durand-Kerner keeps real starting points of a real polynomial on the real axis, so computed
    # roots that came back real (a cluster whose true roots are a complex pair) are first nudged off
    # it, each in its own direction; if that still does not converge, mpmath's own start is tried
    z0 = np.asarray(init, dtype=complex)
    nudge = z0 * (1.0 + 1e-4 * (0.4 + 0.9j) ** np.arange(1, z0.size + 1))
    with mp.workdps(CLUSTER_DIGITS):
        for start in ([mp.mpc(complex(z)) for z in nudge], None):
            try:
                r = mp.polyroots(c[::-1], maxsteps=400, extraprec=CLUSTER_EXTRA_BITS, asc=True,
                                 roots_init=start)
            except mp.libmp.libhyper.NoConvergence:
                continue
            return np.array([complex(x) for x in r])
    return None


def refine_clusters(poly, roots, parts=None) -> np.ndarray:
    """``roots`` (n, d) of the rows of ``poly`` (as from :func:`roots_rows`), with every row that has an
    ill-conditioned cluster (nearly repeated roots, see CLUSTER_CONDITION) re-solved exactly in
    extended precision (mpmath); if that does not converge, the cluster's members are replaced by
    their centroid (well conditioned: -1/m of the sum of the cluster's roots).  ``parts``: rows whose
    exact sum is ``poly`` (e.g. den L and num L of char = den L + num L): the re-solution uses that
    exact sum, not its float rounding (to which a cluster's roots are sensitive)."""
    p = as_rows(poly)
    out = np.array(roots, dtype=complex, copy=True)
    if out.shape[1] < 2:
        return out
    # ill conditioned: a root linked to another (a cluster) whose first-order error bound is large
    link = _links(out)
    linked = np.any(link, axis=2)
    cand = np.flatnonzero(np.any(linked, axis=1))
    if cand.size == 0:
        return out
    pp = np.broadcast_to(p, (out.shape[0], p.shape[1]))[cand] if p.shape[0] == 1 else p[cand]
    fin_rows = np.all(np.isfinite(out[cand]) | np.isnan(out[cand]), axis=1)
    err = np.zeros(out[cand].shape)
    for d in np.unique(np.sum(np.isfinite(out[cand]), axis=1)):
        sel = np.flatnonzero(np.sum(np.isfinite(out[cand]), axis=1) == d)
        if d < 2:
            continue
        rr = out[cand[sel]]
        order = np.argsort(~np.isfinite(rr), axis=1, kind="stable")
        rr = np.take_along_axis(rr, order, axis=1)[:, :d]
        e = _wilkinson_error(pp[sel], rr)
        back = np.zeros(out.shape[1])[None, :].repeat(sel.size, axis=0)
        np.put_along_axis(back, order[:, :d], e, axis=1)
        err[sel] = back
    ill = np.any(linked[cand] & (err > CLUSTER_CONDITION), axis=1) & fin_rows
    for i in cand[ill]:
        r = out[i]
        fin = np.flatnonzero(np.isfinite(r))
        src = p[i] if parts is None else _mp_coefficients(*[q[i] if q.shape[0] > 1 else q[0] for q in parts])
        exact = _mp_roots(src, r[fin])
        if exact is not None and exact.size == fin.size:
            out[i, fin] = exact
            continue
        rr = r[fin]
        rel = np.abs(rr[:, None] - rr[None, :]) / np.maximum(np.abs(rr)[:, None], np.abs(rr)[None, :])
        link = rel <= CLUSTER_LINK
        label = np.arange(rr.size)
        for _ in range(rr.size):
            label = np.min(np.where(link, label[None, :], rr.size), axis=1)
        for c in np.unique(label):
            members = label == c
            rr[members] = rr[members].mean()
        out[i, fin] = rr
    return out
