"""Certificate of the closed-loop bandwidth over the continuous valve box (docs/certificates.md).

The metric (``verification.metrics.frequency.bandwidth``): with T = F L/(1 + L) and the level
c |T(0)|, c = 10^(-drop_db/20) < 1, the bandwidth of a member p is

    BW(p) = inf { w > 0 : |T(jw, p)| < c |T(0, p)| }      (+inf if the set is empty),

the first FALLING crossing of the level: |T| that touches the level without falling below it is
not a crossing (tangency does not count; ``frequency.bandwidth`` picks the first crossing with a
sign change from above to below).  The worst value is the infimum over the box,

    W* = inf_p BW(p) = inf { w > 0 : there is p with |T(jw, p)| < c |T(0, p)| },

a supremum of f(p, w) = -w where |T| is below the level (-inf elsewhere), which is what
:func:`bnb.maximise` bounds node by node.

**Normalised value set.**  With gamma = 1/K_qi, G = 1/K and G0 = G(0) (0 if K has an integrator),
T(0, p) = F(0)/(1 + gamma G0), so |T(jw)| / |T(0)| = (|F(jw)| / |F(0)|) / |R(jw, p)| with

    R(s, p) = (1 + z(s, p)) / (1 + gamma G0) = 1 + gamma' (G(s) - G0) + gamma' beta' s G(s) + gamma' alpha' s^2 G(s),
    gamma' = gamma / (1 + gamma G0),

AFFINE in (gamma', gamma' beta', gamma' alpha').  gamma' is monotone in gamma (d gamma'/d gamma =
1/(1 + gamma G0)^2 > 0) and 1 + gamma G0 does not vanish on the box (that would be a closed-loop
pole at s = 0; stability is proved first), so a cell maps into the frustum over the ``valueset``
pentagon with gamma' between its values at the cell's two K_qi ends, and the value set of R at
s_m lies in the hull of the 10 vertex images R_i = (1 + P_i)/(1 + gamma_i G0), P_i the vertex
images of z (``valueset.cover_points``).  Over the frequency segment R moves by |z(s) - z(s_m)| /
|1 + gamma G0| <= r / min|1 + gamma G0| (r of ``bnb.node_geometry``; |1 + gamma G0| is linear in
gamma, its minimum over the cell at a K_qi end).  So for every member and frequency of the node

    |T(jw)| / |T(0)| >= F_min(segment) / (|F(0)| (max_i |R_i| + r_R)),

and the node is CLEARED (no point of it is below the level) when that exceeds c.  Node bound of f:
-inf for a cleared node, -w1 for any other (its lowest frequency).  Attained value: -w_m where the
centre member is strictly below the level at the segment midpoint w_m (then BW(centre) <= w_m); a
cleared node with such a centre is a contradiction of the proof (``bnb`` reports it).

**The proved end.**  The segments cover [0, W_end], W_end the smallest bandwidth evaluated before
the search (the seeded sampled worst case, the box's vertices and centre: an exact kernel value).
When the search ends, every node with w1 below W_inc - tol (W_inc the best attained) is cleared,
so for every member and every w < lower = min(W_end, min w1 over the uncleared nodes) |T| stays at
or above the level: W* >= lower.  Since lower <= W_end no frequency above W_end is needed, and no
tail bound.  The attained end is the kernel bandwidth b of the best member, CONFIRMED: the member
is below its level by more than the point value's rounding at b (1 + t) for one of ``PROBES``, and
upper is that frequency (b (1 + 1e-10) on a transversal crossing; at most w_m): W* <= upper in exact
arithmetic.  A kernel value not confirmed that way (|T| only touches the level to rounding) is not
an attained end.  A point value below the level at w_m whose kernel bandwidth exceeds w_m
contradicts the kernel and the certificate is refused.

**Rounding** (``rounding``, docs/certificates.md): r carries the allowances of ``node_geometry``;
G0 carries the certified-root eps_K of K on Re s = 0 and 4 u per factor, 1 + gamma G0 an absolute
error delta_d from it; R_i's error is bounded from the cover points' error (inside r), delta_d and
a few operations; |F| on the segment and |F(0)| carry ``rounding.magnitude_rel``; the test is
made with a relative margin of 1e-12 (c and the last operations are a few ulps).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dlsq.verification.certify import bnb, rounding
from dlsq.verification.certify.bnb import FREQ_AXIS, node_geometry_with_max, split_axes
from dlsq.verification.certify.structure import NotCertifiable
from dlsq.verification.certify.valueset import centre_of, row_max, z_at

__all__ = ["BandwidthResult", "certify_bandwidth", "level_of", "node_lower_bound", "normalised_magnitude"]

TWO_PI = 2.0 * np.pi
#: relative margin of the cleared test (the level c and the last few operations: a few ulps)
TEST_REL = 1e-12


@dataclass
class BandwidthResult:
    lower: float                 # Hz, proved: no member falls below the level at w < 2 pi lower
    upper: float                 # Hz, attained at ``best_x``: its kernel bandwidth, confirmed just past it
    nodes: int
    complete: bool
    best_x: np.ndarray | None
    band: tuple
    leaves: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 2)))
    contradiction: str = ""


def level_of(options) -> float:
    """c = 10^(-drop_db/20), the level relative to |T(0)|, as the kernel computes it."""
    return 10.0 ** (-float(options["drop_db"]) / 20.0)


def _g0(st) -> tuple[float, float]:
    """(G0, absolute error bound) with G0 = 1/K(0) real; 0 exactly if K has a pole at s = 0."""
    if np.any(st.k.zeros == 0.0):
        raise NotCertifiable("K(s) has a zero at s = 0: T(0) = 0, the bandwidth is undefined (no DC level)")
    if np.any(st.k.poles == 0.0):
        raise NotCertifiable("K(s) has a pole at s = 0 (an integrator): the node bounds of the first frequency "
                             "segment are infinite (the log-derivative of K is unbounded at w = 0)")
    g = complex(st.g(np.array([0j]))[0])
    if not np.isfinite(g):
        raise NotCertifiable("K(0) is singular")
    e = 2.0 * rounding.k_allowance(st, 0.0) + 4.0 * (st.k.roots.size + 1) * rounding.UNIT
    return g.real, e * abs(g) + abs(g.imag)


def _f0(st) -> tuple[float, float]:
    """(|F(0)| computed, upper bound of the true |F(0)|); (1, 1) without a pre-filter."""
    if st.prefilter is None:
        return 1.0, 1.0
    if np.any(st.prefilter.zeros == 0.0) or np.any(st.prefilter.poles == 0.0):
        raise NotCertifiable("the pre-filter has a zero or pole at s = 0: |T(0)| is 0 or undefined")
    lo, _ = st.prefilter.magnitude_bounds(0.0, np.zeros(1), np.zeros(1))
    f0 = float(lo[0])
    if not (np.isfinite(f0) and f0 > 0):
        raise NotCertifiable("F(0) is 0 or undefined")
    return f0, f0 * (1.0 + rounding.magnitude_rel(st, "prefilter"))


def normalised_magnitude(st, g0: float, f0: float, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """|T(jw, x)| / |T(0, x)| (float point values) at parameters x (n, 3) and frequencies w (n,)."""
    s = 1j * np.asarray(w, float)
    z = z_at(x, s, st.g(s))
    f = np.abs(st.prefilter(s)) / f0 if st.prefilter is not None else 1.0
    return f * np.abs(1.0 + g0 / x[:, 0]) / np.abs(1.0 + z)


def node_lower_bound(st, nodes, g0: float, g0_err: float, f0_hi: float):
    """A proved lower bound of |T(jw, p)| / |T(0, p)| over every member p of each node's cell and every
    w of its segment (module docstring), and the geometry it used: (bound (n,), r, s_m, g_m)."""
    u = rounding.UNIT
    pts, r, sm, gm, pmax = node_geometry_with_max(st, nodes)
    k1, k2 = nodes.cells[:, 0, 0], nodes.cells[:, 0, 1]
    gam1, gam2 = 1.0 / k2, 1.0 / k1                 # cover_points: pts[:, :5] at 1/k2, pts[:, 5:] at 1/k1
    d1, d2 = 1.0 + gam1 * g0, 1.0 + gam2 * g0
    # |d_true - fl d| for both ends: G0's error, the rounding of gamma, the product and the sum
    dd = gam2 * (g0_err + 4.0 * u * abs(g0)) + 4.0 * u * (1.0 + gam2 * abs(g0))
    dmin = np.minimum(np.abs(d1), np.abs(d2)) - dd
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        dvec = np.concatenate([np.repeat(d1[:, None], 5, axis=1), np.repeat(d2[:, None], 5, axis=1)], axis=1)
        m_r = row_max(np.abs((1.0 + pts) / dvec))
        r_r = ((r / dmin + dd * (1.0 + pmax) / (dmin * dmin) + 4.0 * u * (1.0 + pmax) / dmin + 4.0 * u * m_r)
               * (1.0 + 1e-6) + rounding.ABS_REL * (m_r + 1.0))
        r_r = np.where((dmin > 0) & np.isfinite(r_r), r_r, np.inf)
        if st.prefilter is not None:
            f_lo, _ = st.prefilter.magnitude_bounds(0.0, nodes.w1, nodes.w2)
            f_lo = f_lo * (1.0 - rounding.magnitude_rel(st, "prefilter")) / f0_hi
        else:
            f_lo = np.ones(len(nodes))
        bound = f_lo / ((m_r + r_r) * (1.0 + TEST_REL))
    return np.where(np.isfinite(bound), bound, 0.0), r, sm, gm


def _evaluator(st, c: float, g0: float, g0_err: float, f0: float, f0_hi: float, margin: float):

    def evaluate(nodes):
        lb, r, sm, gm = node_lower_bound(st, nodes, g0, g0_err, f0_hi)
        cleared = lb >= c
        ub = np.where(cleared, -np.inf, -nodes.w1)
        ctr = centre_of(nodes.cells)
        wm = sm.imag
        q_m = normalised_magnitude(st, g0, f0, ctr, wm)
        q_2 = normalised_magnitude(st, g0, f0, ctr, nodes.w2)
        # attained only where the centre is below the level beyond the point value's rounding
        val = np.where(q_m < c * (1.0 - margin), -wm, np.nan)
        axis = split_axes(st, nodes, r, sm, gm)
        # the centre member falls below the level inside the segment: only a frequency split separates
        # the part below the crossing (which can be cleared) from the part above it
        axis = np.where((q_2 < c) | (q_m < c), FREQ_AXIS, axis)
        return ub, val, wm, axis

    return evaluate


#: probes b (1 + t) past a kernel bandwidth b where a member must be below the level beyond rounding
PROBES = (1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3)


def _margin(st) -> float:
    """Relative rounding allowance of a point value |T(jw)|/|T(0)| (``normalised_magnitude``): the
    certified roots' eps of K and F (x2 each: a value and the same at 0) and ~100 operations."""
    return (1e-12 + 4.0 * rounding.k_allowance(st, 0.0)
            + 4.0 * (rounding.tf_allowance(st, "prefilter") if st.prefilter is not None else 0.0)
            + 100.0 * rounding.UNIT * (st.k.roots.size + 1))


def _confirm(st, g0, f0, c, margin, x, bw_hz) -> float | None:
    """The first probe w_u = 2 pi bw (1 + t) at which the member x is below the level by more than the
    rounding of the point value (so BW(x) <= w_u in exact arithmetic), or None: then the kernel's
    value is not confirmed as a crossing (|T| only touches the level to rounding there)."""
    if not np.isfinite(bw_hz):
        return None
    w = TWO_PI * bw_hz * (1.0 + np.asarray(PROBES))
    q = normalised_magnitude(st, g0, f0, np.repeat(np.asarray(x, float)[None, :], w.size, axis=0), w)
    ok = np.flatnonzero(q < c * (1.0 - margin))
    return float(w[ok[0]]) if ok.size else None


def certify_bandwidth(st, rig, spec, options: dict, *, tol: float, max_nodes: int, incumbent=None,
                      target: str = "closed_loop") -> BandwidthResult:
    """Proved [lower, upper] (Hz) of the smallest bandwidth over the box (module docstring).

    ``incumbent`` = (value Hz, sample (3,), w or None): an exact kernel value known beforehand."""
    opts = {k: o.default for k, o in spec.options.items()}
    opts.update(options or {})
    c = level_of(opts)
    if not 0.0 < c < 1.0:
        raise NotCertifiable(f"drop_db = {opts['drop_db']!r} gives no level below |T(0)|")
    g0, g0_err = _g0(st)
    f0, f0_hi = _f0(st)
    margin = _margin(st)
    box = rig.box
    for k in (box.low_array[0], box.high_array[0]):
        if not abs(1.0 + g0 / k) > 10.0 * g0_err / k + 1e-12:
            raise NotCertifiable("1 + G(0)/K_qi vanishes on the box (|T(0)| unbounded)")

    def exact(x):
        m = spec(rig, np.atleast_2d(np.asarray(x, float)), target=target, options=dict(options or {}))
        return np.where(np.asarray(m.valid, bool), np.asarray(m.values, float), np.nan)

    # the seed: the exact kernel at the vertices and the centre, and the caller's incumbent, each
    # confirmed by a point below the level beyond rounding just past it
    seeds = np.vstack([box.vertices(), 0.5 * (box.low_array + box.high_array)[None, :]])
    cand = [(float(v), seeds[i]) for i, v in enumerate(exact(seeds)) if np.isfinite(v)]
    if incumbent is not None and incumbent[0] is not None and np.isfinite(incumbent[0]):
        cand.append((float(incumbent[0]), np.asarray(incumbent[1], float)))
    w_end = x_best = None
    for v, xs in sorted(cand, key=lambda t: t[0]):
        w_u = _confirm(st, g0, f0, c, margin, xs, v)
        if w_u is not None:
            w_end, x_best = w_u, xs
            break
    if w_end is None:
        raise NotCertifiable("no member evaluated (the vertices, the centre, the sampled worst case) falls below "
                             "the level beyond rounding: no finite bandwidth to bound (|T| never drops below "
                             "the level, or only touches it)")
    nodes = bnb.initial_nodes(box.low_array, box.high_array, 0.0, w_end)
    res = bnb.maximise(_evaluator(st, c, g0, g0_err, f0, f0_hi, margin), nodes, tol=TWO_PI * tol,
                       max_nodes=max_nodes, incumbent=(-w_end, x_best, w_end))
    band = (0.0, w_end)
    lower = min(w_end, -res.upper) / TWO_PI
    contradiction = res.contradiction
    upper, x_att = w_end / TWO_PI, x_best
    if -res.lower < w_end:
        # the best attained value is a point below the level at a node centre, w_m: the kernel's
        # bandwidth there is at most w_m, and (confirmed just past it) the attained end
        w_m = -res.lower
        xc = np.asarray(res.best_x, float)
        bw = float(exact(xc)[0])
        if not np.isfinite(bw) or bw > (w_m / TWO_PI) * (1.0 + 1e-9):
            contradiction = contradiction or (
                f"the member {xc.tolist()} is below the level at {w_m / TWO_PI:.9g} Hz but the kernel's "
                f"bandwidth there is {bw:.9g} Hz")
        w_u = _confirm(st, g0, f0, c, margin, xc, bw)
        upper, x_att = min(w_u if w_u is not None else np.inf, w_m) / TWO_PI, xc
    return BandwidthResult(rounding.outward(lower, False), upper, res.nodes, res.complete, x_att, band,
                           res.leaves, contradiction)
