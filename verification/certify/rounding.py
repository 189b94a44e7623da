"""The floating-point error analysis the frequency-domain certificates apply (docs/certificates.md,
"Rounding").  Every node bound is computed in IEEE double precision (round to nearest, unit
roundoff u = 2^-53); this module supplies the allowances that make the computed bound a bound of the
exact one, and ``tests/test_certify_rounding.py`` checks them against 128-bit ball arithmetic.

1. Roots of the fixed polynomials (LAPACK, ``structure.Factored``).  ``step_bounds.root_allowance``
   encloses the true roots of the polynomials with exactly the rig's float coefficients in arb balls
   (python-flint) and gives eps with H_true(s) = H_lapack(s) (1 + theta), |theta| <= eps, on a line
   Re s = sigma (refused above 1e-10).  For G = 1/K the factor is 1/(1 + theta): |.| - 1 <= 2 eps.
   The log-derivative bound B = sum 1/dist(root, segment) uses the LAPACK roots; a true root is at
   most gap <= eps |Re r - sigma| <= eps dist away, so B_true <= B (1 + 2 eps).
2. The cover points P_i = gamma (1 + beta' s + alpha' s^2) g (``valueset.cover_points``): about 12
   correctly rounded operations from the cell bounds and g = 1/K(s_m) (2 n operations on n roots),
   so |fl(P_i) - P_i| <= (12 + 2n) u (1 + 2 eps_K) gamma |g| (1 + |beta' s| + |alpha' s^2|) + 2 eps_K |P_i|
   (the sum 1 + beta's + alpha's^2 may cancel: the bound is on its terms, not on its value).
   :func:`point_error` is that bound per node, with 2x the operation count.
3. The radius r (``bnb.node_geometry``): a product of ~15 non-negative rounded factors, exp and expm1
   (numpy/libm: within a few ulps), so relative error <= 40 u; r is multiplied by 1 + RADIUS_REL.
4. The planar geometry on P (``valueset``: distances, ranges, arguments): each reported quantity is an
   expression of <= 30 rounded operations on numbers of modulus <= max|P| + 1 (arcsin, angle: a few
   ulps), so its absolute error is <= 60 u (max|P| + 1) in the plane, and <= 60 u (max|P| + 1)/(1 - r)
   in angle.  r is widened by point_error (2.) and by ABS_REL (max|P| + 1) (this item): every bound
   is monotone in r, hull(P_true) ⊕ disk(r_true) ⊆ hull(fl P) ⊕ disk(r_true + max_i |P_i - fl P_i|),
   and the extra ABS_REL disk contains every point the computed geometry might have missed.
   The segment's midpoint s_m is fl((w1 + w2)/2), off the true midpoint by u w_m: a motion of z by
   <= |z'| u w_m <= |z| B u w_m ~ n u |z|, inside the same ABS_REL term.  The partition itself is
   exact: a split gives both halves the same float end point, so the nodes cover the box and band.
5. The metric's conversion (20 log10, degrees): a few ulps of the value, below the 1e-9 relative
   allowance (``bnb._slack``) with which an attained value is compared to a bound; the final end is
   moved outward by OUT_REL of its size (:func:`outward`).

The allowances are orders of magnitude above the analysis (ABS_REL = 1e-9 against ~1e-14), so the
analysis needs no tight constants; what it needs is that every term is present.  Not covered: the
structure check (``structure``) is evidence at 15 points for rigs not built by ``models/``; numpy's
exp, expm1, arcsin, angle, hypot are assumed within a few ulps (glibc documents <= 1-2 ulp).
"""
from __future__ import annotations

import numpy as np

__all__ = ["UNIT", "ABS_REL", "RADIUS_REL", "OUT_REL", "k_allowance", "tf_allowance", "point_error", "magnitude_rel",
           "outward"]

UNIT = 2.0 ** -53
#: absolute widening of every radius, relative to max|P| + 1 (covers item 4)
ABS_REL = 1e-9
#: relative widening of every radius (item 3)
RADIUS_REL = 1e-9
#: the certificate's proved end is moved outward by this relative amount (item 5)
OUT_REL = 1e-13


def _cache(st) -> dict:
    return st.allowances


def k_allowance(st, sigma: float) -> float:
    """eps_K on the line Re s = sigma (item 1); cached on the loop structure."""
    key = ("K", float(sigma))
    c = _cache(st)
    if key not in c:
        from dlsq.verification.certify.step_bounds import root_allowance   # (step_bounds imports bnb)
        c[key] = root_allowance(st.k, st.n_k, st.d_k, float(sigma))
    return c[key]


def tf_allowance(st, which: str) -> float:
    """eps of the fixed transfer function ``which`` (prefilter, lower_bound, upper_bound) on Re s = 0."""
    key = (which, 0.0)
    c = _cache(st)
    if key not in c:
        from dlsq.verification.certify.step_bounds import root_allowance
        f = getattr(st, which)
        c[key] = 0.0 if f is None else root_allowance(f, *st.coefficients[which], 0.0)
    return c[key]


def point_error(st, cells: np.ndarray, s: np.ndarray, g: np.ndarray, pts: np.ndarray, sigma: float,
                pts_max: np.ndarray | None = None) -> np.ndarray:
    """Upper bound of max_i |fl(P_i) - P_i| per node (item 2); ``pts_max``: max_i |P_i| if the
    caller has it."""
    eps = k_allowance(st, sigma)
    n = st.k.roots.size
    u2 = 1.0 / cells[:, 1, 0]
    terms = 1.0 + 2.0 * cells[:, 2, 1] * u2 * np.abs(s) + u2 * u2 * np.abs(s) ** 2
    gam = 1.0 / cells[:, 0, 0]
    ops = 2.0 * (12 + 2 * n) * UNIT
    pmax = np.abs(pts).max(axis=1) if pts_max is None else pts_max
    return (ops * (1.0 + 2.0 * eps) * gam * np.abs(g) * terms + 2.0 * eps * pmax) * (1.0 + 1e-6)


def magnitude_rel(st, which: str) -> float:
    """Relative error bound of ``Factored.magnitude_bounds`` of ``which`` on Re s = 0: the roots' eps
    plus 4 u per factor (a distance: hypot, clip; a product or quotient)."""
    f = getattr(st, which)
    return 0.0 if f is None else tf_allowance(st, which) + 4.0 * (f.roots.size + 1) * UNIT * (1.0 + 1e-6)


def outward(value: float, up: bool) -> float:
    """``value`` moved outward by OUT_REL of its size (item 5): up for an upper end."""
    if not np.isfinite(value):
        return value
    d = OUT_REL * max(1.0, abs(value))
    return value + d if up else value - d
