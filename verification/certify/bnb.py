"""Branch and bound over (parameter cell) x (frequency segment) nodes, vectorised by rounds.

A node is a cell of the valve box and a segment s = sigma + j w, w in [w1, w2].  Its value set
of z = 1/L is covered by

    hull(P(s_m)) ⊕ disk(r),   s_m = sigma + j (w1 + w2)/2,

with P the 10 vertex images of ``valueset.cover_points`` at the midpoint and r a rigorous bound on
how far z(s, p) moves from z(s_m, p) for any p in the cell and s on the segment
(:func:`node_geometry`):

    z(s) - z(s_m) = gamma [(N(s) - N(s_m)) G(s) + N(s_m) (G(s) - G(s_m))],   N = 1 + beta' s + alpha' s^2,
    |N(s) - N(s_m)| <= h (beta'_max + alpha'_max |s + s_m|_max),   h = (w2 - w1)/2,
    |G(s) - G(s_m)| <= |G(s_m)| (e^(B h) - 1),   |G(s)| <= |G(s_m)| e^(B h),

where B >= |d log K / ds| on the segment (sum over K's zeros and poles of 1/distance, see
``structure.Factored``).  So every frequency of the segment is covered, not just grid points.

:func:`maximise` runs the generic loop for a worst value that is a supremum: each round bounds
all live nodes at once (an upper bound per node and an achieved value at its centre), discards
the nodes whose bound is within ``tol`` of the best achieved value, and splits the others, in
frequency or along the parameter axis that moves z the most.  When no node is left the proved
interval is [best achieved value, max bound of the discarded nodes], at most ``tol`` wide.

The result keeps the two ends apart: ``lower`` is the best achieved value (incumbent included),
``upper`` the largest bound of the final partition -- never ``max(upper, lower)``.  An achieved
value above its own node's bound is reported in ``BnBResult.contradiction``; ``lower > upper`` (or
any other value evaluated in the run above the proved end) contradicts the proof as well, and the
caller refuses the certificate instead of widening the interval to absorb it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dlsq.verification.certify import rounding
from dlsq.verification.certify.valueset import cover_points, centre_of, row_max, z_at

__all__ = ["Nodes", "BnBResult", "node_geometry", "node_geometry_with_max", "initial_nodes", "split", "maximise",
           "FREQ_AXIS", "ROUNDING"]

#: split code for "split the frequency segment"
FREQ_AXIS = 3
#: relative widening of every computed radius, for floating-point rounding (``rounding``, item 3)
ROUNDING = rounding.RADIUS_REL


@dataclass
class Nodes:
    cells: np.ndarray     # (n, 3, 2) low/high of K_qi, w_n, zeta (internal units)
    w1: np.ndarray        # (n,)
    w2: np.ndarray        # (n,)

    def __len__(self) -> int:
        return self.w1.size

    def take(self, mask) -> "Nodes":
        return Nodes(self.cells[mask], self.w1[mask], self.w2[mask])


@dataclass
class BnBResult:
    lower: float                  # best achieved value (a point of the box and band attains it)
    upper: float                  # proved bound on the supremum (over the partition's nodes)
    nodes: int                    # nodes bounded in total
    complete: bool                # False: the node budget ran out before the tolerance was met
    best_x: np.ndarray | None     # parameters of the best achieved value
    best_w: float | None
    leaves: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 2)))  # parameter cells of the final partition
    #: "" when every achieved value lies under the proved bound; else what contradicts it (a wrong
    #: proof, never absorbed into the interval)
    contradiction: str = ""


def node_geometry(st, nodes: Nodes, sigma: float = 0.0):
    """(P (n, 10), r (n,), s_m (n,), g_m (n,)) for every node (see module docstring).

    r includes the floating-point allowances of ``rounding``: the certified roots' eps_K on |G| and B,
    the cover points' rounding (``rounding.point_error``), RADIUS_REL of r and ABS_REL (max|P| + 1)
    for the geometry computed on P."""
    return node_geometry_with_max(st, nodes, sigma)[:4]


def node_geometry_with_max(st, nodes: Nodes, sigma: float = 0.0, pent=None):
    """:func:`node_geometry` and max_i |P_i| (n,) per node, which it computes anyway (callers that
    need it again take it from here); ``pent``: ``valueset.pentagon(nodes.cells)`` if known."""
    w1, w2 = nodes.w1, nodes.w2
    wm = 0.5 * (w1 + w2)
    h = 0.5 * (w2 - w1)
    sm = sigma + 1j * wm
    gm = st.g(sm)
    pts, nmax = cover_points(nodes.cells, sm, gm, pent)
    u2 = 1.0 / nodes.cells[:, 1, 0]
    beta_max = 2.0 * nodes.cells[:, 2, 1] * u2
    alpha_max = u2 * u2
    dn = h * (beta_max + alpha_max * np.hypot(2.0 * sigma, w2 + wm))
    eps = rounding.k_allowance(st, sigma)
    bh = st.k.log_derivative_bound(sigma, w1, w2) * h * (1.0 + 2.0 * eps)
    with np.errstate(over="ignore", invalid="ignore"):
        e = np.exp(bh)
        ag = np.abs(gm) * (1.0 + 2.0 * eps + 4.0 * (st.k.roots.size + 1) * rounding.UNIT)
        r = (1.0 / nodes.cells[:, 0, 0]) * (dn * ag * e + nmax * ag * np.expm1(bh))
        r = np.where(np.isfinite(r), r, np.inf)
        pmax = row_max(np.abs(pts))
        r = (r * (1.0 + ROUNDING) + rounding.point_error(st, nodes.cells, sm, gm, pts, sigma, pmax)
             + rounding.ABS_REL * (pmax + 1.0))
    return pts, r, sm, gm, pmax


def initial_nodes(box_low, box_high, w_lo: float, w_hi: float, per_decade: int = 12) -> Nodes:
    """One cell (the box) times frequency segments covering [w_lo, w_hi] (w_lo may be 0)."""
    if w_lo > 0:
        edges = np.geomspace(w_lo, w_hi, max(2, int(np.ceil(per_decade * np.log10(w_hi / w_lo)))) + 1)
    else:
        first = min(1.0, w_hi)
        rest = np.geomspace(first, w_hi, max(2, int(np.ceil(per_decade * np.log10(w_hi / first)))) + 1) \
            if w_hi > first else np.array([first])
        edges = np.concatenate([[0.0, first / 2], rest])
    edges = np.unique(edges)
    n = edges.size - 1
    cell = np.stack([np.asarray(box_low, float), np.asarray(box_high, float)], axis=1)
    return Nodes(np.broadcast_to(cell, (n, 3, 2)).copy(), edges[:-1].copy(), edges[1:].copy())


def split_axes(st, nodes: Nodes, r: np.ndarray, sm: np.ndarray, gm: np.ndarray) -> np.ndarray:
    """Where to split each node: FREQ_AXIS if the frequency motion r dominates, else the
    parameter axis whose half-widths move z(s_m) the most (exact point values)."""
    c = centre_of(nodes.cells)
    effect = np.zeros((len(nodes), 3))
    for k in range(3):
        half = 0.5 * (nodes.cells[:, k, 1] - nodes.cells[:, k, 0])
        lo, hi = c.copy(), c.copy()
        lo[:, k] -= half
        hi[:, k] += half
        effect[:, k] = np.abs(z_at(hi, sm, gm) - z_at(lo, sm, gm))
    axis = np.argmax(effect, axis=1)
    return np.where(r >= effect.max(axis=1), FREQ_AXIS, axis)


def split(nodes: Nodes, axis: np.ndarray) -> Nodes:
    """Bisect every node along its axis (frequency: geometric midpoint, arithmetic from 0)."""
    fa = axis == FREQ_AXIS
    w1, w2 = nodes.w1, nodes.w2
    wmid = np.where(w1 > 0, np.sqrt(w1 * np.maximum(w2, w1)), 0.5 * (w1 + w2))
    cells_a, cells_b = nodes.cells.copy(), nodes.cells.copy()
    idx = np.flatnonzero(~fa)
    ax = axis[idx]
    mid = 0.5 * (nodes.cells[idx, ax, 0] + nodes.cells[idx, ax, 1])
    cells_a[idx, ax, 1] = mid
    cells_b[idx, ax, 0] = mid
    a_w2 = np.where(fa, wmid, w2)
    b_w1 = np.where(fa, wmid, w1)
    return Nodes(np.concatenate([cells_a, cells_b]), np.concatenate([w1, b_w1]), np.concatenate([a_w2, w2]))


def maximise(evaluate, nodes: Nodes, *, tol: float, max_nodes: int, incumbent=None) -> BnBResult:
    """Generic round-wise branch and bound for a supremum (see module docstring).

    ``evaluate(nodes) -> (ub (n,), value (n,), value_w (n,), axis (n,))``: an upper bound of the
    metric over each node (``-inf``: the node holds no point where the metric is defined), an
    achieved value at a point of it (NaN: none), that point's frequency, and the split axis.
    ``incumbent`` = (value, x (3,), w): an achieved value known beforehand (e.g. the engine's
    sampled worst case)."""
    best, best_x, best_w = -np.inf, None, None
    if incumbent is not None and np.isfinite(incumbent[0]):
        best, best_x, best_w = float(incumbent[0]), incumbent[1], incumbent[2]
    bound_done = -np.inf
    total = 0
    leaves = []
    complete = True
    contradiction = ""
    while len(nodes):
        ub, val, val_w, axis = _chunked(evaluate, nodes)
        total += len(nodes)
        ok = np.isfinite(val)
        over = ok & (val > ub + _slack(ub))
        if over.any() and not contradiction:
            k = int(np.flatnonzero(over)[0])
            contradiction = (f"a value {val[k]:.9g} attained at the centre of a node exceeds that node's proved "
                             f"bound {ub[k]:.9g} (w in [{nodes.w1[k]:.6g}, {nodes.w2[k]:.6g}] rad/s)")
        if ok.any():
            k = int(np.argmax(np.where(ok, val, -np.inf)))
            if val[k] > best:
                best, best_x, best_w = float(val[k]), centre_of(nodes.cells[k:k + 1])[0], float(val_w[k])
        done = ub <= best + tol
        if done.any():
            bound_done = max(bound_done, float(ub[done].max()))
            leaves.append(nodes.cells[done])
        live = ~done
        if not live.any():
            break
        if total + 2 * int(live.sum()) > max_nodes:
            complete = False
            bound_done = max(bound_done, float(ub[live].max()))
            leaves.append(nodes.cells[live])
            break
        nodes = split(nodes.take(live), axis[live])
    cells = np.concatenate(leaves) if leaves else np.zeros((0, 3, 2))
    cells = np.unique(cells.reshape(len(cells), 6), axis=0).reshape(-1, 3, 2) if len(cells) else cells
    return BnBResult(best, bound_done, total, complete, best_x, best_w, cells, contradiction)


#: nodes per call of ``evaluate`` (memory: the geometry holds ~45 complex numbers per node at a time)
CHUNK = 100_000


def _chunked(evaluate, nodes: Nodes):
    """``evaluate(nodes)`` in batches of at most CHUNK nodes, concatenated (the same values)."""
    if len(nodes) <= CHUNK:
        return evaluate(nodes)
    parts = [evaluate(nodes.take(slice(a, a + CHUNK))) for a in range(0, len(nodes), CHUNK)]
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))


def _slack(bound):
    """Rounding allowance when an achieved value is compared with a proved bound."""
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(bound), 1e-9 * np.maximum(1.0, np.abs(bound)), 0.0)
