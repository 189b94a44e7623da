"""Batched polynomial algebra on coefficient rows: padding, products, jw-parts, |p(jw)|^2 in w^2.

Conventions.  Public coefficient arrays are in DESCENDING powers of s (rad/s), one row per loop
(n, k); a row may carry leading zeros (padding to a common width).  The polynomials in
u = w^2 built here (``abs2_u``, ``cross_u``, ...) are in ASCENDING powers of u, (n, k), padded
with trailing zeros, which makes sums and products of rows of different degrees simple.

For p(s) = sum_i a_i s^i with real a_i, on the imaginary axis s = jw:

    p(jw) = E(u) + j w O(u),   E(u) = sum_m (-1)^m a_{2m} u^m,   O(u) = sum_m (-1)^m a_{2m+1} u^m,

so |p(jw)|^2 = E^2 + u O^2 and Im(p(jw) conj q(jw)) = w (O_p E_q - E_p O_q) are polynomials in u.
"""
from __future__ import annotations

import numpy as np

from dlsq.models.tf import polymul_batch

__all__ = ["as_rows", "pad_pair", "desc_to_asc", "asc_to_desc", "polymul_rows", "polyadd_rows",
           "jw_parts", "abs2_u", "cross_u", "deriv_u", "deriv_s", "polyval_rows", "polyval_jw",
           "polyval_jw_accurate", "SCALAR_POINTS",
           "leading", "degrees"]


def as_rows(c) -> np.ndarray:
    """Coefficients as a float array (n, k): a 1-D array is one row."""
    a = np.asarray(c, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] == 0:
        raise ValueError(f"coefficients must be a 1-D array or a 2-D (n, k) array of rows. Found shape {a.shape}")
    return a


def pad_pair(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two batches of descending rows broadcast to one row count (n,) and one width (leading zeros)."""
    n = max(a.shape[0], b.shape[0])
    if a.shape[0] not in (1, n) or b.shape[0] not in (1, n):
        raise ValueError(f"batches of {a.shape[0]} and {b.shape[0]} rows cannot be combined")
    k = max(a.shape[1], b.shape[1])
    out_a = np.zeros((n, k))
    out_b = np.zeros((n, k))
    out_a[:, k - a.shape[1]:] = a
    out_b[:, k - b.shape[1]:] = b
    return out_a, out_b


def desc_to_asc(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a[:, ::-1])


def asc_to_desc(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a[:, ::-1])


def polymul_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise product of two batches (same order convention in and out; broadcasts 1 row): the
    one polynomial product of the project, ``models.tf.polymul_batch`` (a convolution reads the same
    in ascending and descending order)."""
    return polymul_batch(a, b)


def polyadd_rows(a: np.ndarray, b: np.ndarray, *, ascending: bool = False) -> np.ndarray:
    """Row-wise sum; descending rows are aligned at the constant term, ascending at u^0."""
    if ascending:
        k = max(a.shape[1], b.shape[1])
        n = max(a.shape[0], b.shape[0])
        out = np.zeros((n, k))
        out[:, : a.shape[1]] += a
        out[:, : b.shape[1]] += b
        return out
    pa, pb = pad_pair(a, b)
    return pa + pb


def jw_parts(p_desc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(E, O), ascending in u, with p(jw) = E(w^2) + j w O(w^2) (module docstring)."""
    a = desc_to_asc(p_desc)
    k = a.shape[1]
    even = a[:, 0::2].copy()
    odd = a[:, 1::2].copy() if k > 1 else np.zeros((a.shape[0], 1))
    even[:, 1::2] *= -1.0
    odd[:, 1::2] *= -1.0
    return even, odd


def _shift(a: np.ndarray) -> np.ndarray:
    """u * a(u) (ascending)."""
    return np.concatenate([np.zeros((a.shape[0], 1)), a], axis=1)


def abs2_u(p_desc: np.ndarray) -> np.ndarray:
    """|p(jw)|^2 = E^2 + u O^2 as an ascending polynomial in u = w^2."""
    e, o = jw_parts(p_desc)
    return polyadd_rows(polymul_rows(e, e), _shift(polymul_rows(o, o)), ascending=True)


def cross_u(p_desc: np.ndarray, q_desc: np.ndarray) -> np.ndarray:
    """g(u) with Im(p(jw) conj q(jw)) = w g(w^2): g = O_p E_q - E_p O_q (ascending in u)."""
    ep, op = jw_parts(p_desc)
    eq, oq = jw_parts(q_desc)
    return polyadd_rows(polymul_rows(op, eq), -polymul_rows(ep, oq), ascending=True)


def deriv_u(a_asc: np.ndarray) -> np.ndarray:
    """d/du of ascending rows."""
    if a_asc.shape[1] == 1:
        return np.zeros_like(a_asc)
    return a_asc[:, 1:] * np.arange(1, a_asc.shape[1])[None, :]


def deriv_s(p_desc: np.ndarray) -> np.ndarray:
    """d/ds of descending rows."""
    k = p_desc.shape[1]
    if k == 1:
        return np.zeros_like(p_desc)
    return p_desc[:, :-1] * np.arange(k - 1, 0, -1)[None, :]


#: at most this many points are evaluated one by one in Python floats by :func:`polyval_jw` and
#: :func:`polyval_jw_accurate` (the same IEEE operations in the same order, so the same bits):
#: below it numpy's per-call cost exceeds the arithmetic (single-loop calls of the searches, the
#: certificates' centre values, the refinement of a few roots)
SCALAR_POINTS = 4


def polyval_jw(p_desc: np.ndarray, rows: np.ndarray, w) -> np.ndarray:
    """``polyval_rows(p_desc, rows, 1j * w)`` for real w (the values on the jw axis), bit for bit.

    Up to :data:`SCALAR_POINTS` points Horner's rule runs on Python complex numbers: with
    s = 0 + jw (what ``1j * w`` is) every step (a + jb) s + c is (a 0 - b w + c) + j (a w + b 0 + 0),
    the same roundings as numpy's complex product and sum, fused or not (the products with the
    zero real part are exact zeros)."""
    w = np.asarray(w, dtype=float)
    if w.ndim != 1 or w.size > SCALAR_POINTS:
        return polyval_rows(p_desc, rows, 1j * w)
    one = p_desc.shape[0] == 1
    out = np.empty(w.size, dtype=complex)
    for i in range(w.size):
        coef = p_desc[0] if one else p_desc[int(rows[i])]
        s = 1j * float(w[i])
        v = 0j
        for c in coef.tolist():
            v = v * s + c
        out[i] = v
    return out


def polyval_rows(p_desc: np.ndarray, rows: np.ndarray, s) -> np.ndarray:
    """p_rows[r](s_r) by Horner: ``rows`` (m,) row indices (into a 1-row batch: all 0), ``s`` (m,)."""
    s = np.asarray(s)
    out = np.zeros(s.shape, dtype=np.result_type(s, float))
    one = p_desc.shape[0] == 1
    rows = np.asarray(rows, dtype=np.intp)
    for j in range(p_desc.shape[1]):        # one column gathered at a time (no (m, k) copy)
        out *= s
        out += p_desc[0, j] if one else p_desc[rows, j]
    return out


def polyval_jw_accurate(p_desc: np.ndarray, rows: np.ndarray, w) -> np.ndarray:
    """p_rows[r](j w_r) as if computed in twice the working precision (compensated Horner,
    Graillat-Langlois-Louvet, on the real and imaginary parts, real polynomials in w): relative
    error ~ eps + cond eps^2 instead of cond eps, for the values at refined points near an
    ill-conditioned feature (a lightly damped resonance of a high-order loop)."""
    w = np.asarray(w, dtype=float)
    if w.ndim == 1 and w.size <= SCALAR_POINTS:
        return _accurate_points(p_desc, rows, w)
    one = p_desc.shape[0] == 1
    rows = np.asarray(rows, dtype=np.intp)
    k = p_desc.shape[1]
    power = np.arange(k - 1, -1, -1) % 4                 # j^power: 1, j, -1, -j
    sign = np.stack([np.array([1.0, 0.0, -1.0, 0.0])[power], np.array([0.0, 1.0, 0.0, -1.0])[power]])
    wh = 134217729.0 * w
    wh = wh - (wh - w)
    wl = w - wh
    s = np.zeros((2,) + w.shape)                          # real and imaginary parts together
    e = np.zeros((2,) + w.shape)
    with np.errstate(over="ignore", invalid="ignore"):
        for j in range(k):
            c = sign[:, j : j + 1] * (p_desc[0, j] if one else p_desc[rows, j][None, :])
            prod = s * w                                  # TwoProd(s, w) (Dekker, w split once)
            sh = 134217729.0 * s
            sh = sh - (sh - s)
            sl = s - sh
            pe = sl * wl - (((prod - sh * wh) - sl * wh) - sh * wl)
            s = prod + c                                  # TwoSum(prod, c)
            bb = s - prod
            e = e * w + ((pe + (prod - (s - bb))) + (c - bb))
        out = s + e
    return out[0] + 1j * out[1]


_SIGN_RE = (1.0, 0.0, -1.0, 0.0)
_SIGN_IM = (0.0, 1.0, 0.0, -1.0)


def _accurate_points(p_desc: np.ndarray, rows, w: np.ndarray) -> np.ndarray:
    """:func:`polyval_jw_accurate` point by point in Python floats: the same operations in the same
    order on the real and the imaginary part (IEEE arithmetic, so the same bits)."""
    one = p_desc.shape[0] == 1
    k = p_desc.shape[1]
    power = [(k - 1 - j) % 4 for j in range(k)]
    out = np.empty(w.size, dtype=complex)
    for i in range(w.size):
        coef = (p_desc[0] if one else p_desc[int(rows[i])]).tolist()
        x = float(w[i])
        xh = 134217729.0 * x
        xh = xh - (xh - x)
        xl = x - xh
        parts = []
        for sign in (_SIGN_RE, _SIGN_IM):
            s = e = 0.0
            for j in range(k):
                c = sign[power[j]] * coef[j]
                prod = s * x
                sh = 134217729.0 * s
                sh = sh - (sh - s)
                sl = s - sh
                pe = sl * xl - (((prod - sh * xh) - sl * xh) - sh * xl)
                s = prod + c
                bb = s - prod
                e = e * x + ((pe + (prod - (s - bb))) + (c - bb))
            parts.append(s + e)
        out[i] = parts[0] + 1j * parts[1]
    return out


def degrees(p_desc: np.ndarray) -> np.ndarray:
    """Degree of every row (leading zeros skipped); -1 for a zero row."""
    nz = p_desc != 0.0
    first = np.argmax(nz, axis=1)
    return np.where(nz.any(axis=1), p_desc.shape[1] - 1 - first, -1)


def leading(p_desc: np.ndarray) -> np.ndarray:
    """The leading (highest nonzero) coefficient of every row (0 for a zero row)."""
    nz = p_desc != 0.0
    first = np.argmax(nz, axis=1)
    return np.where(nz.any(axis=1), p_desc[np.arange(p_desc.shape[0]), first], 0.0)
