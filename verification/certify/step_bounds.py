"""Bounds behind the time-domain certificates (``timedomain``): the frequency segments, the
per-cell bound of (1/pi) int |E(jw)| dw from the value-set covers, the tail beyond the last
segment, and the floating-point allowances (arb-certified roots of the fixed polynomials).
The derivation is in ``timedomain``'s docstring and docs/certificates.md.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlsq.verification.certify.bnb import Nodes, node_geometry, node_geometry_with_max
from dlsq.verification.certify.structure import NotCertifiable
from dlsq.verification.certify.valueset import centre_of, hull_distance, pentagon, row_max, z_at

#: the kernel's overshoot may miss an excursion beyond its horizon of at most 1e-7 % (docs/metrics.md);
#: 10x that is added to every centre value used in an upper bound
KERNEL_SLACK_PP = 1e-6
#: relative allowance covering the rounding of every bound formula (see module docstring)
ROUND_REL = 1e-12
#: segments per decade of the frequency cover
PER_DECADE = 12
_CHUNK = 60_000          # nodes per vectorised batch (memory: ~45 complex per node in hull_distance)


def _up(x):
    """x widened upward by the rounding allowance (x >= 0)."""
    return x * (1.0 + ROUND_REL)


#: the certified root enclosures must put every LAPACK root within this relative perturbation of
#: |K| and |F| on the line (else: refused); their effect is then added to every bound
ROOT_REL = 1e-10


def _root_gaps(roots: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    """Upper bounds of |r_lapack - r_true| for every root, from arb ball arithmetic (python-flint):
    certified enclosures of the roots of the polynomial with EXACTLY these float coefficients
    (descending powers), each LAPACK root matched to its nearest enclosure."""
    import flint

    if roots.size == 0:
        return np.zeros(0)
    old = flint.ctx.prec
    try:
        flint.ctx.prec = 212
        poly = flint.acb_poly([flint.acb(float(c)) for c in np.asarray(coeffs, float)[::-1]])
        try:
            balls = poly.roots(tol=flint.arb(2.0) ** -150)
        except ValueError as exc:      # arb could not isolate them (repeated or clustered roots)
            raise NotCertifiable(f"the roots of a fixed polynomial could not be isolated in ball arithmetic "
                                 f"({exc}): repeated roots?") from None
        mids = np.array([complex(b.mid()) for b in balls])
        rads = np.array([float(b.rad()) for b in balls])
    finally:
        flint.ctx.prec = old
    if mids.size != roots.size:
        raise NotCertifiable("certified root enclosures of a fixed polynomial do not match its LAPACK roots")
    gaps = np.empty(roots.size)
    used = np.zeros(mids.size, dtype=bool)
    for i, r in enumerate(roots):
        d = np.where(used, np.inf, np.abs(mids - r))
        j = int(np.argmin(d))
        used[j] = True
        gaps[i] = (d[j] + rads[j] + 1e-300) * (1.0 + 1e-12)
    return gaps


def root_allowance(f, num, den, sigma: float) -> float:
    """eps with |H_true(s)| in |H_lapack(s)| [1 - eps, 1 + eps] on the line Re s = sigma, for
    H = gain prod(s - z)/prod(s - p) (``structure.Factored``): |s - r_true| / |s - r| lies in
    1 +- gap/|Re r - sigma|, multiplied over the factors.  Refused above ROOT_REL."""
    gz = _root_gaps(f.zeros, num)
    gp = _root_gaps(f.poles, den)
    dist = np.abs(np.concatenate([f.zeros.real, f.poles.real]) - sigma)
    gaps = np.concatenate([gz, gp])
    with np.errstate(divide="ignore"):
        t = np.sum(gaps / dist) if gaps.size else 0.0
    eps = float(np.expm1(1.01 * t) * (1.0 + 1e-12)) + 4.0 * 2.2205e-16   # + the gain's rounding
    if not eps <= ROOT_REL:
        raise NotCertifiable(f"roots of a fixed polynomial not certified to {ROOT_REL:g} on the line "
                             f"Re s = {sigma:g} (relative perturbation of |H| up to {eps:.3g})")
    return eps


def _fixed(st):
    """(G(0), F(0)): real, from the factored fixed transfer functions."""
    with np.errstate(divide="ignore", invalid="ignore"):
        g0 = complex(st.g(np.array([0j]))[0])
        f0 = complex(st.prefilter(np.array([0j]))[0]) if st.prefilter is not None else 1.0 + 0j
    if not (np.isfinite(g0) and np.isfinite(f0)) or abs(g0.imag) > 1e-12 * max(abs(g0), 1e-300) \
            or abs(f0.imag) > 1e-12 * max(abs(f0), 1e-300):
        raise NotCertifiable("K(0) or F(0) is singular: no finite final value T(0)")
    if f0.real == 0.0:
        raise NotCertifiable("F(0) = 0: T(0) = 0, the step metrics are undefined")
    return g0.real, f0.real


def _check_structure(st, box, g0):
    k = st.k
    if k.zeros.size >= k.poles.size + 2:
        raise NotCertifiable("L is not strictly proper: T_p - k T_c does not vanish at infinity and the "
                             "step-response difference has no integrable frequency bound")
    if st.prefilter is not None:
        f = st.prefilter
        if f.zeros.size > f.poles.size:
            raise NotCertifiable("improper pre-filter F")
        if f.poles.size and np.max(f.poles.real) >= 0:
            raise NotCertifiable("the pre-filter has a pole in the closed right half-plane")
    if not box.low_array[0] + g0 > 0:
        raise NotCertifiable("K_qi + 1/K(0) changes sign over the box: T(0) is not of one sign")


def _check_reference(opts, f0):
    if opts.get("reference", "final_value") == "command" and not f0 > 0:
        raise NotCertifiable("overshoot against the command with T(0) < 0: the kernel's supremum for that "
                             "case is not refined between grid points, so no centre value is exact")


def segments(st, box, w_end: float, per_decade: int = PER_DECADE):
    """Frequency segments [w1, w2] covering [0, w_end]: one from 0, then geometric."""
    roots = np.abs(np.concatenate([st.k.roots, st.prefilter.roots if st.prefilter is not None else []]))
    roots = roots[roots > 0]
    w_lo = 0.05 * min(float(roots.min()) if roots.size else 1.0, box.low_array[1])
    n = max(2, int(np.ceil(per_decade * np.log10(w_end / w_lo))))
    edges = np.concatenate([[0.0], np.geomspace(w_lo, w_end, n + 1)])
    return edges[:-1].copy(), edges[1:].copy()


#: a segment is split until the cover's frequency motion r is at most this share of dist(-1, hull)
#: at every probe point (vertices and centre of the box); so (d - r)^2 loses at most ~20 %
SEGMENT_RATIO = 0.1
#: most segments of the frequency cover
MAX_SEGMENTS = 3000


def refine_segments(st, box, w1, w2, sigma: float = 0.0):
    """Bisect the segments on which the value-set motion r exceeds SEGMENT_RATIO dist(-1, hull)
    at a probe point (a zero-width cell): the probes' exact |1 + z| decides how fine it must be."""
    probes = np.vstack([box.vertices(), box.nominal_mid()[None, :]])
    pc = np.repeat(probes[:, :, None], 2, axis=2)
    for _ in range(30):
        m = w1.size
        nodes = Nodes(np.repeat(pc, m, axis=0), np.tile(w1, len(pc)), np.tile(w2, len(pc)))
        pts, r, _, _ = node_geometry(st, nodes, sigma)
        d = hull_distance(pts, -1.0)
        bad = ~(r <= SEGMENT_RATIO * d)
        bad = bad.reshape(len(pc), m).any(axis=0)
        if not bad.any():
            return w1, w2
        if m + int(bad.sum()) > MAX_SEGMENTS:
            break
        mid = np.where(w1 > 0, np.sqrt(w1 * w2), 0.5 * (w1 + w2))
        e1 = np.concatenate([w1, mid[bad]])
        e2 = np.concatenate([np.where(bad, mid, w2), w2[bad]])
        o = np.argsort(e1)
        w1, w2 = e1[o], e2[o]
    raise NotCertifiable(f"the frequency cover needs more than {MAX_SEGMENTS} segments for the value-set motion "
                         f"to stay below {SEGMENT_RATIO} of the distance to -1 (a closed-loop pole near the axis?)")


def _tail_constants(f, w, sg: float = 0.0):
    """(c, m): |H(-sg + jw')| <= c w'^m for every w' >= w (m = #zeros - #poles), or None if w is too low."""
    a = np.abs(f.poles.imag)
    if a.size and w <= a.max():
        return None
    c = _up(abs(f.gain) * np.prod(1.0 + (np.abs(f.zeros) + sg) / w) / np.prod(1.0 - a / w))
    return c, f.zeros.size - f.poles.size


def tail_integral(st, box, w: float, kmax: float, sigma: float = 0.0) -> float:
    """Bound of int_w^inf |E(sigma + jw')| dw' for every member of the box (inf if not proved at this w).

    |E| <= (|T_p| + k |T_c|)/|s|, |s| >= w', |T| <= |F|/(|z| - 1), and for w' >= w (``structure``'s
    tail argument on the line Re s = sigma <= 0): |s - p| >= w' - |Im p|, |s - z| <= w' + |sigma| + |z|,
    |1 + beta' s + alpha' s^2| >= alpha'_min w'^2 - beta'_max (w' + |sigma|) - 1, so |z| >= C w'^rho
    (rho = the relative degree of L) and |F| <= Fs (proper F).  With C w^rho >= 2:
    int <= (1 + k_max) 2 Fs / (C rho w^rho)."""
    u1 = 1.0 / box.high_array[1]
    a1 = u1 * u1
    bmax = 2.0 * box.high_array[2] / box.low_array[1]
    sg = abs(float(sigma))
    lead = 1.0 - bmax * (1.0 + sg / w) / (a1 * w) - 1.0 / (a1 * w * w)
    if not lead > 0:
        return np.inf
    kk = _tail_constants(st.k, w, sg)
    if kk is None:
        return np.inf
    ck, mk = kk                       # |K| <= ck w'^mk, mk = nz - np
    rho = 2 - mk
    if rho < 1:
        return np.inf
    c = a1 * lead / (box.high_array[0] * ck)
    if st.prefilter is not None:
        ff = _tail_constants(st.prefilter, w, sg)
        if ff is None:
            return np.inf
        fs = ff[0] * w ** ff[1]
    else:
        fs = 1.0
    if c * w ** rho < 2.0:
        return np.inf
    return _up((1.0 + kmax) * 2.0 * fs / (c * rho * w ** rho))


#: absolute widening of the cell's parameter ranges, relative to their operands (see _cell_params)
CELL_SLACK = 1e-9


def _cell_params(cells, g0):
    """Per cell: (|Delta|_max, |A|_max, |B|_max, k_min, k_max, centre (n, 3))."""
    k1, k2 = cells[:, 0, 0], cells[:, 0, 1]
    n1, n2 = cells[:, 1, 0], cells[:, 1, 1]
    z1, z2 = cells[:, 2, 0], cells[:, 2, 1]
    c = centre_of(cells)
    kc, wc, zc = c[:, 0], c[:, 1], c[:, 2]
    qc = 1.0 + g0 / kc
    delta = np.maximum((kc - k1) / (kc * (k1 + g0)), (k2 - kc) / (kc * (k2 + g0)))
    kg_lo, kg_hi = qc / (k2 + g0), qc / (k1 + g0)          # k gamma_p
    bc, ac = 2.0 * zc / wc / kc, 1.0 / (wc * wc) / kc       # gamma_c beta'_c, gamma_c alpha'_c
    b_lo, b_hi = kg_lo * 2.0 * z1 / n2, kg_hi * 2.0 * z2 / n1
    a_lo, a_hi = kg_lo / (n2 * n2), kg_hi / (n1 * n1)
    amax = np.maximum(np.abs(bc - b_lo), np.abs(b_hi - bc))
    bmax = np.maximum(np.abs(ac - a_lo), np.abs(a_hi - ac))
    # the differences above lose at most ~10 ulps of their operands, and G(0) is known to a relative
    # 2 ROOT_REL (certified roots): widen each by CELL_SLACK of its operands' size
    amax = amax + CELL_SLACK * (bc + b_hi)
    bmax = bmax + CELL_SLACK * (ac + a_hi)
    delta = delta + CELL_SLACK * (k2 / (kc * (k1 + g0)))
    q = 1.0 + g0 / np.stack([k1, k2], axis=1)
    kk = qc[:, None] / q
    return _up(delta), _up(amax), _up(bmax), kk.min(axis=1) * (1 - CELL_SLACK), kk.max(axis=1) * (1 + CELL_SLACK), c


@dataclass(frozen=True)
class _Segs:
    w1: np.ndarray
    w2: np.ndarray
    f_hi: np.ndarray
    g_hi: np.ndarray
    r_hi: np.ndarray
    g_mid: np.ndarray        # G at the segments' midpoints sigma + j (w1 + w2)/2
    b_log: np.ndarray        # |d log K/ds| bound on each segment
    sigma: float             # the line Re s = sigma the segments lie on


class _Tiled:
    """The loop structure as ``bnb.node_geometry`` reads it, for nodes laid out as nc cells x the
    segments (cell-major): G(s_m) and the log-derivative bound depend on the segment only, so they
    are computed once per segment and tiled (the same values node_geometry would compute)."""

    def __init__(self, st, segs: _Segs, nc: int):
        self._segs, self._nc = segs, nc
        self.k = self
        # what node_geometry's rounding allowances read (``rounding``): the real K and its cache
        self.zeros, self.poles, self.roots = st.k.zeros, st.k.poles, st.k.roots
        self.n_k, self.d_k, self.allowances = st.n_k, st.d_k, st.allowances

    def g(self, s):
        return np.tile(self._segs.g_mid, self._nc)

    def log_derivative_bound(self, sigma, w1, w2):
        return np.tile(self._segs.b_log, self._nc)


def allowances(st, rig, sigma: float) -> tuple[float, float]:
    """(eps_K, eps_F): certified relative perturbations of |K| and |F| on the lines Re s = sigma and
    Re s = 0 from the LAPACK roots (``root_allowance``; F from the rig's own coefficients)."""
    lines = {0.0, float(sigma)}
    ek = max(root_allowance(st.k, st.n_k, st.d_k, x) for x in lines)
    ef = 0.0
    if st.prefilter is not None:
        num, den = rig.prefilter.num_array, rig.prefilter.den_array
        ef = max(root_allowance(st.prefilter, np.trim_zeros(np.asarray(num, float), "f"),
                                np.trim_zeros(np.asarray(den, float), "f"), x) for x in lines)
    return ek, ef


def _segment_constants(st, w1, w2, g0, sigma: float = 0.0, allow: tuple = (0.0, 0.0)) -> _Segs:
    """Per segment of the line Re s = sigma: |F|_max, |G|_max, |R|_max (R = (G(0) - G(s))/s), G(s_m)
    and the log-derivative bound of K.  |R| <= (|G(0)| + |G|_max)/|s|_min; on sigma = 0 also
    |R| <= max_[0, w2] |G| * B_[0, w2] (|G(jw) - G(0)| <= w sup |G'|, |G'| <= |G| |d log K/ds|)."""
    k_lo, _ = st.k.magnitude_bounds(sigma, w1, w2)
    smin = np.hypot(sigma, w1)
    with np.errstate(divide="ignore"):
        g_hi = _up(1.0 / k_lo)
        r_hi = np.where(smin > 0, _up((abs(g0) + g_hi) / np.where(smin > 0, smin, 1.0)), np.inf)
        if sigma == 0.0:
            k0_lo, _ = st.k.magnitude_bounds(0.0, np.zeros_like(w1), w2)
            b0 = st.k.log_derivative_bound(0.0, np.zeros_like(w1), w2)
            r_hi = np.minimum(r_hi, _up(_up(1.0 / k0_lo) * b0))
    f_hi = _up(st.prefilter.magnitude_bounds(sigma, w1, w2)[1]) if st.prefilter is not None else np.ones_like(w1)
    # certified roots (arb): the LAPACK roots move |K| and |F| by at most these relative amounts
    ek, ef = allow
    f_hi = f_hi * (1.0 + ef)
    g_hi = g_hi * (1.0 + 2.0 * ek)
    r_hi = r_hi * (1.0 + 2.0 * ek)
    return _Segs(w1, w2, f_hi, np.where(np.isfinite(g_hi), g_hi, np.inf), r_hi,
                 st.g(sigma + 1j * 0.5 * (w1 + w2)), st.k.log_derivative_bound(sigma, w1, w2), float(sigma))


def _distance_lower(pts, r, zc, pts_max=None):
    """Lower bound of |1 + z| over a node (cover hull(P) + disk(r), zc = z at the cell centre and the
    segment midpoint): max of |1 + zc| - max_i |P_i - zc| - r (z(s_m) lies in hull(P), whose farthest
    point from zc is a vertex) and, where that is weak, dist(-1, hull(P)) - r.  Each is lowered by
    8 ulps of the largest modulus involved (rounding of the few operations behind it)."""
    ulp = 8.0 * 2.2205e-16 * ((row_max(np.abs(pts)) if pts_max is None else pts_max) + 1.0 + r)
    a = np.abs(1.0 + zc)
    cheap = a - row_max(np.abs(pts - zc[:, None])) - r - ulp
    weak = ~(cheap >= 0.5 * a)
    out = cheap
    if weak.any():
        idx = np.flatnonzero(weak)
        d = hull_distance(pts[idx], -1.0) - r[idx] - ulp[idx]
        out = cheap.copy()
        out[idx] = np.maximum(cheap[idx], d)
    return np.where(np.isnan(out), -np.inf, out)


def cell_error_bounds(st, cells, segs: _Segs, g0: float, tail: float):
    """E_cell (n,) (see module docstring), the index of the segment contributing most (n,), and the
    cell parameters (delta, A, B, k_min, k_max, centre)."""
    n, m = len(cells), segs.w1.size
    delta, amax, bmax, kmin, kmax, c = _cell_params(cells, g0)
    total = np.zeros(n)
    worst_seg = np.zeros(n, dtype=int)
    worst_val = np.full(n, -1.0)
    per = max(1, _CHUNK // m)
    for a in range(0, n, per):
        b = min(n, a + per)
        nc = b - a
        nodes = Nodes(np.repeat(cells[a:b], m, axis=0), np.tile(segs.w1, nc), np.tile(segs.w2, nc))
        pent = tuple(np.repeat(v, m, axis=0) for v in pentagon(cells[a:b]))     # per cell, not per node
        pts, r, sm, gm, pmax = node_geometry_with_max(_Tiled(st, segs, nc), nodes, segs.sigma, pent)
        dlow = _distance_lower(pts, r, z_at(centre_of(nodes.cells), sm, gm), pmax).reshape(nc, m)
        w2 = segs.w2[None, :]
        ab = np.hypot(amax[a:b, None] + abs(segs.sigma) * bmax[a:b, None], w2 * bmax[a:b, None])  # |A + B s|
        num = _up(segs.f_hi[None, :] * (delta[a:b, None] * segs.r_hi[None, :] + segs.g_hi[None, :] * ab))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            sup = np.where(dlow > 0, _up(num / (dlow * dlow)), np.inf)
            piece = _up(sup * (segs.w2 - segs.w1)[None, :])
        piece = np.where(np.isnan(piece), np.inf, piece)
        total[a:b] = _up(piece.sum(axis=1) * (1.0 + m * 1.2e-16))
        j = np.argmax(piece, axis=1)
        worst_seg[a:b] = j
        worst_val[a:b] = piece[np.arange(nc), j]
    e_cell = _up((total + tail) / np.pi)
    return e_cell, worst_seg, (delta, amax, bmax, kmin, kmax, c)


def _split_axes(st, cells, w_seg):
    """The parameter axis whose half-width moves z(j w_seg) the most, per cell."""
    c = centre_of(cells)
    s = 1j * w_seg
    g = st.g(s)
    effect = np.zeros((len(cells), 3))
    for k in range(3):
        lo, hi = c.copy(), c.copy()
        lo[:, k], hi[:, k] = cells[:, k, 0], cells[:, k, 1]
        effect[:, k] = np.abs(z_at(hi, s, g) - z_at(lo, s, g))
    return np.argmax(effect, axis=1)


def _bisect(cells, axis):
    idx = np.arange(len(cells))
    mid = 0.5 * (cells[idx, axis, 0] + cells[idx, axis, 1])
    a, b = cells.copy(), cells.copy()
    a[idx, axis, 1] = mid
    b[idx, axis, 0] = mid
    return np.concatenate([a, b])


def _t0(k, g0, f0):
    return f0 * k / (k + g0)
