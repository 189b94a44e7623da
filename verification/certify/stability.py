"""Certified spectral abscissa of the closed loop by zero exclusion on shifted lines.

The closed-loop poles are the roots of the characteristic polynomial
c(s) = D_K(s)(s^2 + 2 zeta w_n s + w_n^2) + K_qi w_n^2 N_K(s) = K_qi w_n^2 N_K(s) (1 + z(s)) and the
fixed poles of the pre-filter.  c has the same degree and leading coefficient for every valve of
the box (the valve quadratic is monic), the box is connected, and the roots move continuously,
so (zero-exclusion principle, Barmish, *New Tools for Robustness of Linear Systems*, Ch. 7): if one
member has all roots left of the line Re s = sigma and no member has a root ON the line, no member
has a root right of it.  On the line, c = 0 exactly where 1 + z = 0 (K has no pole-zero
cancellation: ``structure``), and no root has |s| > R (Fujiwara's bound with the coefficients'
ranges over the box), so it suffices to show dist(-1, hull(P)) > r on segments covering
sigma + j[0, R] (``bnb.node_geometry``; real coefficients make w < 0 the mirror image).

The worst value of the metric max Re(pole) lies in [lower, sigma] with lower the largest value
attained at an evaluated point (vertices, centre, the engine's sampled worst case) and
sigma = lower + 0.9 tol proved by the exclusion.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlsq.verification.certify.bnb import Nodes, initial_nodes, node_geometry, split, split_axes
from dlsq.verification.certify.structure import NotCertifiable
from dlsq.verification.certify.valueset import centre_of, hull_distance
from dlsq.verification.checks.poles import rightmost_closed_loop_pole

__all__ = ["StabilityResult", "root_bound", "exclude_line", "spectral_abscissa"]


@dataclass(frozen=True)
class StabilityResult:
    lower: float
    upper: float
    nodes: int
    best_x: np.ndarray
    leaves: np.ndarray
    line: float


def root_bound(st, box) -> float:
    """R >= |s| for every root of c(s) over the box (Fujiwara), from coefficient ranges."""
    lo, hi = box.low_array, box.high_array
    corners = []
    for a in (lo[0] * lo[1] ** 2, hi[0] * hi[1] ** 2):
        for b in (2 * lo[2] * lo[1], 2 * hi[2] * hi[1]):
            for c in (lo[1] ** 2, hi[1] ** 2):
                num = a * st.n_k
                den = np.polymul(st.d_k, [1.0, b, c])
                corners.append(np.polyadd(den, num))
    coef = np.array(corners)                    # affine in (a, b, c): extremes at the corners
    lead = coef[:, 0]
    if np.any(lead == 0) or np.any(np.sign(lead) != np.sign(lead[0])):
        raise NotCertifiable("the characteristic polynomial's leading coefficient changes over the box "
                             "(degree not invariant): zero exclusion does not apply")
    ratio = np.abs(coef[:, 1:]).max(axis=0) / np.abs(lead).min()
    n = ratio.size
    k = np.arange(1, n + 1, dtype=float)
    ratio[-1] /= 2.0
    return float(2.0 * np.max(ratio ** (1.0 / k)))


def exclude_line(st, box, sigma: float, *, max_nodes: int):
    """Prove 1 + z(s) != 0 on Re s = sigma for the whole box; (proved, nodes, leaves, closest centre)."""
    big = root_bound(st, box) * (1.0 + 1e-9) + 1.0
    if np.any(np.abs(st.k.zeros.real - sigma) <= 1e-9 * max(1.0, abs(sigma))):
        return False, 0, np.zeros((0, 3, 2)), None
    nodes: Nodes = initial_nodes(box.low_array, box.high_array, 0.0, np.sqrt(max(big ** 2 - sigma ** 2, 1.0)))
    total, leaves, worst_x = 0, [], None
    while len(nodes):
        pts, r, sm, gm = node_geometry(st, nodes, sigma)
        gap = hull_distance(pts, -1.0) - r
        total += len(nodes)
        done = gap > 0
        if (~done).any():
            k = int(np.argmin(np.where(done, np.inf, gap)))
            worst_x = centre_of(nodes.cells[k:k + 1])[0]
        leaves.append(nodes.cells[done])
        live = ~done
        if not live.any():
            break
        if total + 2 * int(live.sum()) > max_nodes:
            return False, total, np.concatenate(leaves), worst_x
        nodes = split(nodes.take(live), split_axes(st, nodes.take(live), r[live], sm[live], gm[live]))
    cells = np.concatenate(leaves)
    cells = np.unique(cells.reshape(len(cells), 6), axis=0).reshape(-1, 3, 2)
    return True, total, cells, worst_x


def _abscissa(rig, x) -> np.ndarray:
    return rightmost_closed_loop_pole(rig, np.atleast_2d(x)).real


def spectral_abscissa(st, rig, *, tol: float, max_nodes: int, incumbent=None) -> StabilityResult:
    """Certified [lower, upper] of max over the box of max Re(closed-loop pole) (rad/s)."""
    box = rig.box
    pts = np.vstack([box.vertices(), box.nominal_mid()[None, :]])
    vals = _abscissa(rig, pts)
    k = int(np.argmax(vals))
    lower, best_x = float(vals[k]), pts[k]
    if incumbent is not None and np.isfinite(incumbent[0]) and incumbent[0] > lower:
        lower, best_x = float(incumbent[0]), np.asarray(incumbent[1], float)
    total = 0
    for _ in range(4):
        # the line: 0.9 tol right of the best value, nudged off any zero of K (z is singular there)
        cands = lower + tol * np.array([0.9, 0.8, 0.95, 0.7, 0.6])
        dz = np.array([np.min(np.abs(st.k.zeros.real - c)) if st.k.zeros.size else np.inf for c in cands])
        sigma = float(cands[np.argmax(dz >= 0.1 * tol)] if np.any(dz >= 0.1 * tol) else cands[np.argmax(dz)])
        proved, n, leaves, closest = exclude_line(st, box, sigma, max_nodes=max_nodes - total)
        total += n
        if proved:
            return StabilityResult(lower, sigma, total, best_x, leaves, sigma)
        if closest is None or total >= max_nodes:
            break
        v = float(_abscissa(rig, closest)[0])
        if v <= lower:
            break                                   # no worse point found: refuse, do not guess
        lower, best_x = v, closest
    raise NotCertifiable(f"zero exclusion on Re s = lower + {0.9 * tol:g} rad/s not proved within {total} nodes "
                         f"(best value found {lower:.6g} rad/s)")
