"""Certified worst overshoot and settling time of the unit-step response over the continuous box.

Bound.  T_p = F/(1 + z_p) with z_p = gamma N_p(s) G(s), N_p = 1 + beta' s + alpha' s^2, G = 1/K
(``structure``; gamma = 1/K_qi, alpha' = 1/w_n^2, beta' = 2 zeta/w_n).  For a parameter cell with
centre c, a member p of the cell and k = T_p(0)/T_c(0) = q_c/q_p, q = 1 + gamma G(0), write

    y_p(t) = k y_c(t) + e(t),   e = L^-1[E],   E(s) = (T_p(s) - k T_c(s)) / s.

With the whole box proved stable (``stability``: every pole of T_p in Re s < 0) and L strictly
proper, E is a strictly proper (relative degree >= 2) rational function analytic on Re s >= 0
(s = 0 is removable: the numerator vanishes there), so e is a sum of decaying modes, continuous
with e(0) = lim s E(s) = 0, and by Fourier inversion, for EVERY t,

    |e(t)| <= (1/2 pi) int |E(jw)| dw = (1/pi) int_0^inf |E(jw)| dw  =: E_cell.

Exact algebra gives the numerator in a form whose factors vanish with the cell's width:

    E(s) = F(s) [Delta R(s) + G(s) (A + B s)] / ((1 + z_p(s)) (1 + z_c(s))),
    Delta = (gamma_p - gamma_c)/q_p,  R(s) = (G(0) - G(s))/s,
    A = gamma_c beta'_c - k gamma_p beta'_p,  B = gamma_c alpha'_c - k gamma_p alpha'_p.

With k gamma_p = q_c/(K_qi,p + G(0)) (monotone in K_qi) the ranges of Delta, A and B over the cell
are exact interval bounds; |1 + z| >= dist(-1, hull(P)) - r on a frequency segment is the value-set
cover of ``bnb.node_geometry`` (for p and for the centre, which lies in the cell); |F|, |G| are
bounded factor by factor (``structure.Factored``) and |R| <= min((|G(0)| + |G|_max)/w1,
max_[0,w2] |G| * B_[0,w2]) (|G'| <= |G| |d log K/ds|, integrated from 0).  Segments cover [0, W];
beyond W, |E| <= (|T_p| + k |T_c|)/w with |T| <= |F|/(|z| - 1) and |z| >= C w^rho (rho = the
relative degree of L), integrated in closed form (:func:`tail_integral`).

Consequences (s = sign T(0), constant over the box):

* overshoot (reference ``final_value``): max(sup_t s y_p, |T_p(0)|) = k max(sup_t s y_c, |T_c(0)|)
  +- E_cell, hence |OS_p - OS_c| <= 100 E_cell / min_cell |T_p(0)|; (``command``):
  sup y_p <= k sup y_c + E_cell, k in [k_min, k_max];
* overshoot, cells whose centre does not overshoot: the whole-curve bound
  100 max(0, sup_t [k s (y_c(t) - T_c(0)) + min(E_0, exp(sigma t) E_sigma)]) / min |T_p(0)|
  (:func:`curve_overshoot_bound`), which tends to 0 with the cell where the plain one cannot;
* settling time: |y_p - T_p(0)| > b |T_p(0)| implies |y_c - T_c(0)| > (b - E_cell/|T_p(0)|) |T_c(0)|,
  hence t_s,p <= t_s,c(b - E_cell / min_cell |T_p(0)|), the centre's settling time in a SHRUNK band.

The centre values come from the registered check itself (the exact kernel ``verification.metrics``),
so the certificate and the requirement share one definition.  Branch and bound on the cells (all
frequency segments evaluated for each cell) closes the gap: a cell whose upper bound is within the
tolerance of the best attained value is final; the others are bisected along the parameter axis
that moves z the most at the segment contributing most to E_cell.

Floating point (docs/certificates.md, "Rounding"): the roots of the fixed polynomials K and F are
certified by arb ball arithmetic (python-flint) and their effect on |K|, |F| is added to every
bound (:func:`root_allowance`); the value-set covers carry node_geometry's widening; cell ranges are
widened by CELL_SLACK of their operands; every product, quotient and sum in an upper bound is
multiplied by 1 + ROUND_REL.  The centre values are the kernel's, to its documented accuracy
(+ KERNEL_SLACK_PP for the overshoot).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dlsq.verification.certify.bnb import Nodes, node_geometry
from dlsq.verification.certify.structure import NotCertifiable
from dlsq.verification.certify.valueset import centre_of, hull_distance, z_at

__all__ = ["METRICS", "StepResult", "certify_step", "tail_integral", "cell_error_bounds", "segments",
           "DEFAULT_TOLERANCE", "SETTLING_RTOL", "MAX_NODES", "ROUND_REL", "KERNEL_SLACK_PP"]

#: check name -> the option that parameterises it
METRICS = {"overshoot": "reference", "settling_time": "band_percent"}
#: default width of the overshoot certificate (percentage points)
DEFAULT_TOLERANCE = 0.1
#: settling time: the certificate's width goal relative to the attained worst value
SETTLING_RTOL = 0.5
#: node budget (cells x frequency segments) of one time-domain certificate
MAX_NODES = 20_000_000
#: relative allowance covering the rounding of every bound formula (see module docstring)
ROUND_REL = 1e-12
#: the kernel's overshoot may miss an excursion beyond its horizon of at most 1e-7 % (docs/metrics.md);
#: 10x that is added to every centre value used in an upper bound
KERNEL_SLACK_PP = 1e-6
#: segments per decade of the frequency cover
PER_DECADE = 12
#: largest share of the tolerance the box-wide tail beyond W may take
TAIL_SHARE = 0.02
_CHUNK = 60_000          # nodes per vectorised batch (memory: ~45 complex per node in hull_distance)


@dataclass
class StepResult:
    lower: float
    upper: float
    complete: bool
    cells: int
    nodes: int
    best_x: np.ndarray | None
    leaves: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 2)))
    band: tuple = (0.0, np.inf)
    tolerance: float = DEFAULT_TOLERANCE
    note: str = ""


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


def _distance_lower(pts, r, zc):
    """Lower bound of |1 + z| over a node (cover hull(P) + disk(r), zc = z at the cell centre and the
    segment midpoint): max of |1 + zc| - max_i |P_i - zc| - r (z(s_m) lies in hull(P), whose farthest
    point from zc is a vertex) and, where that is weak, dist(-1, hull(P)) - r.  Each is lowered by
    8 ulps of the largest modulus involved (rounding of the few operations behind it)."""
    ulp = 8.0 * 2.2205e-16 * (np.abs(pts).max(axis=1) + 1.0 + r)
    a = np.abs(1.0 + zc)
    cheap = a - np.abs(pts - zc[:, None]).max(axis=1) - r - ulp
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
        pts, r, sm, gm = node_geometry(_Tiled(st, segs, nc), nodes, segs.sigma)
        dlow = _distance_lower(pts, r, z_at(centre_of(nodes.cells), sm, gm)).reshape(nc, m)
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


def _band_levels(b: float) -> np.ndarray:
    """Shrunk settling bands the kernel is asked for (a band is rounded DOWN to one of them)."""
    lv = np.concatenate([b * np.arange(1, 64) / 64.0, b * (1.0 - 2.0 ** -np.arange(7, 31))])
    return np.unique(lv)


#: where the shifted line lies between the proved abscissa and 0: settling time, overshoot curve bound
SETTLING_FRACTIONS = (0.5, 0.4, 0.6, 0.3, 0.7, 0.2)
CURVE_FRACTIONS = (0.85, 0.8, 0.9, 0.75, 0.7, 0.6)
#: the whole-curve overshoot bound is used only while the best attained overshoot is at most this many
#: tolerances: above, the plain bound needs E_cell/|T(0)| <= (best + tol)/100 only, which it reaches
#: cheaply (a choice of which proved bound to compute, not of what is proved)
CURVE_BELOW = 10.0


def settling_line(st, abscissa: float, fractions=SETTLING_FRACTIONS) -> float:
    """The line Re s = sigma < 0 for the settling-time bound: half way to the proved spectral abscissa
    (and to the pre-filter's poles), kept off K's zeros (poles of G in the bound's formula); 0 if none."""
    base = float(abscissa)
    if st.prefilter is not None and st.prefilter.poles.size:
        base = max(base, float(np.max(st.prefilter.poles.real)))
    if not (np.isfinite(base) and base < 0):
        return 0.0
    for f in fractions:
        sig = f * base
        if not st.k.zeros.size or np.min(np.abs(st.k.zeros.real - sig)) >= 0.1 * abs(sig):
            return sig
    return 0.0


def certify_step(rig, st, spec, name: str, options: dict, *, tol: float | None, max_nodes: int,
                 incumbent=None, abscissa: float = 0.0) -> StepResult:
    """Certified [lower, upper] of the worst ``overshoot`` or ``settling_time`` over ``rig.box``.

    The caller must have proved every closed-loop pole of the box left of Re s = ``abscissa`` < 0
    (``stability``).  Raises NotCertifiable."""
    box = rig.box
    opts = {k: o.default for k, o in spec.options.items()}
    opts.update(options or {})
    g0, f0 = _fixed(st)
    _check_structure(st, box, g0)
    if name == "overshoot":
        _check_reference(opts, f0)
    t0_box = np.abs(_t0(np.array([box.low_array[0], box.high_array[0]]), g0, f0))
    q_box = 1.0 + g0 / np.array([box.low_array[0], box.high_array[0]])
    kmax_box = float(q_box.max() / q_box.min())
    scale = 100.0 / float(t0_box.min())            # E -> percentage points (or band fraction x 100)
    tol_os = DEFAULT_TOLERANCE if tol is None else float(tol)
    if name == "overshoot":
        tail_allow = TAIL_SHARE * tol_os / scale * np.pi
    else:
        bfrac = float(opts["band_percent"]) / 100.0
        if not bfrac > 0:
            raise NotCertifiable("settling band of 0 %: no band to shrink")
        tail_allow = 1e-3 * bfrac * float(t0_box.min()) * np.pi
    if not abscissa < 0:
        raise NotCertifiable("closed-loop stability of the box is not proved")
    sigma = settling_line(st, abscissa) if name == "settling_time" else 0.0
    segs, tail = _line(st, rig, g0, kmax_box, sigma, tail_allow)
    w1, w2 = segs.w1, segs.w2
    m = w1.size
    # overshoot: the whole-curve bound (a shifted line) for the cells the plain bound leaves open
    curve = name == "overshoot" and opts["reference"] == "final_value"
    sig_os = settling_line(st, abscissa, CURVE_FRACTIONS) if curve else 0.0
    line_os = None

    cells = np.stack([box.low_array, box.high_array], axis=1)[None].astype(float)
    best, best_x = -np.inf, None
    if incumbent is not None and incumbent[0] is not None and np.isfinite(incumbent[0]):
        best, best_x = float(incumbent[0]), np.asarray(incumbent[1], float)
    levels = _band_levels(bfrac) if name == "settling_time" else None
    bound_done = -np.inf
    leaves, total, complete = [], 0, True
    tol_used = tol_os if name == "overshoot" else np.nan
    while len(cells):
        e_cell, wseg, (_, _, _, kmin, kmax, c) = cell_error_bounds(st, cells, segs, g0, tail)
        total += len(cells) * m
        t0min = np.minimum(np.abs(_t0(cells[:, 0, 0], g0, f0)), np.abs(_t0(cells[:, 0, 1], g0, f0))) \
            * (1.0 - CELL_SLACK)
        goal = None
        if name == "settling_time":
            def goal(v, best=best):
                b = max(best, float(np.max(v)))
                return b * (1.0 + SETTLING_RTOL) if tol is None else b + float(tol)
        val, ub = _centre_bounds(rig, spec, name, opts, c, e_cell, t0min, kmin, kmax, levels, sigma, goal)
        best_now = max(best, float(np.max(val)))
        if curve and sig_os < 0 and best_now <= CURVE_BELOW * tol_used:
            # cells the plain bound leaves open and whose centre does not overshoot (by more than
            # the tolerance): there OS_c + 100 E_0/|T(0)| cannot close, the whole-curve bound can
            cand = np.flatnonzero(~(ub <= best_now + tol_used) & (val <= tol_used))
            if cand.size:
                if line_os is None:
                    line_os = _line(st, rig, g0, kmax_box, sig_os, tail_allow)
                e_s, _, _ = cell_error_bounds(st, cells[cand], line_os[0], g0, line_os[1])
                total += cand.size * line_os[0].w1.size
                ub_c = curve_overshoot_bound(rig, c[cand], e_cell[cand], e_s, sig_os, kmin[cand], kmax[cand],
                                             t0min[cand], tol_used, target_pp=best_now + tol_used)
                ub[cand] = np.minimum(ub[cand], ub_c)
        k = int(np.argmax(val))
        if val[k] > best:
            best, best_x = float(val[k]), c[k]
        if name == "settling_time":
            tol_used = SETTLING_RTOL * best if tol is None else float(tol)
        done = ub <= best + tol_used
        if done.any():
            bound_done = max(bound_done, float(ub[done].max()))
            leaves.append(cells[done])
        live = ~done
        if not live.any():
            break
        if total + 2 * int(live.sum()) * m > max_nodes:
            complete = False
            bound_done = max(bound_done, float(ub[live].max()))
            leaves.append(cells[live])
            break
        lc = cells[live]
        cells = _bisect(lc, _split_axes(st, lc, 0.5 * (w1[wseg[live]] + w2[wseg[live]])))
    part = np.concatenate(leaves) if leaves else np.zeros((0, 3, 2))
    note = (f"; settling bound on the line Re s = {sigma:.6g} rad/s (|e(t)| <= exp({sigma:.4g} t) E_cell)"
            if name == "settling_time" else "")
    return StepResult(best, bound_done, complete, len(part), total, best_x, part, (0.0, np.inf), tol_used, note)


def _modal_eval(ms, r, a):
    """y, dy/dt and the modal bound sum_k |c_k| |p_k|^2 exp(Re p_k a) of |y''| for all t >= a, at the
    points (rows r, times a): the same modal sums as ``ModalStep.at``/``bound`` (non-fallback rows),
    one exp per mode and point."""
    p, cc = ms.poles[r], ms.amplitudes[r]
    y = np.array(ms.final_value[r], dtype=float)
    dy = np.zeros(a.shape)
    m2 = np.zeros(a.shape)
    for k in range(p.shape[1]):
        pk, ck = p[:, k], cc[:, k]
        live = np.isfinite(pk) & (ck != 0)
        if not live.any():
            continue
        with np.errstate(under="ignore", over="ignore", invalid="ignore"):
            e = np.exp(np.where(live, pk, 0.0) * a)
            ce = np.where(live, ck * e, 0.0)
            y += ce.real
            dy += (ce * np.where(live, pk, 0.0)).real
            m2 += np.where(live, np.abs(ck) * np.abs(pk) ** 2 * np.abs(e), 0.0)
    y = np.where(a == 0, ms.direct[r], y)
    return y, dy, m2


def curve_overshoot_bound(rig, c, e0, e_sig, sigma, kmin, kmax, t0min, tol_pp, *, passes: int = 12,
                          max_intervals: int = 400_000, target_pp: float = 0.0):
    """Upper bound of the overshoot (reference ``final_value``, %) over each cell from the centre's
    whole response curve: with x(t) = s (y_c(t) - T_c(0)), s = sign T(0), and
    eps(t) = min(E_0, exp(sigma t) E_sigma) >= |e(t)| (decreasing),

        OS_p <= 100 max(0, sup_t [k x(t) + eps(t)]) / min |T_p(0)|,   k in [k_min, k_max].

    This is what bounds a box whose members do not overshoot (sup x = 0 only as t -> inf, where
    eps -> 0 too); the plain bound OS_c + 100 E_0/min|T_p(0)| cannot be tighter than 100 E_0/|T(0)|.
    sup_t is bounded on intervals [a, a + h] by x(a) + h (x'(a))+ + h^2/2 M2(a), M2 the modal bound
    of |y''| for all later times (``ModalStep.bound``), eps(a); intervals whose bound exceeds the
    best point value by 5 % of the tolerance, and half the ``target_pp`` the caller needs, are bisected
    up to ``passes`` times (the bound is valid after any number of passes; refining only tightens it).
    Beyond the horizon, x <= the modal bound of |y - T(0)|.  Rows the kernel evaluates by the matrix exponential
    (nearly repeated poles: no modal bound) get +inf."""
    from dlsq.verification.checks.step import closed_loop_step

    n = len(c)
    out = np.full(n, np.inf)
    if n == 0:
        return out
    ms = closed_loop_step(rig, c)
    t0c = ms.final_value
    sg = np.sign(t0c)
    ok = ~ms.fallback & (sg != 0)
    rows = np.flatnonzero(ok)
    if rows.size == 0:
        return out
    tol_abs = tol_pp / 100.0 * t0min
    eps_h = 0.01 * tol_abs

    def eps(r, t):
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            return np.minimum(e0[r], np.exp(sigma * t) * e_sig[r]) if sigma < 0 else e0[r] + 0.0 * t

    # horizon: kmax * modal bound + eps <= eps_h from there on (both decrease)
    t_end = np.full(n, 1e-3)
    for _ in range(60):
        tail = kmax[rows] * ms.bound(rows, t_end[rows]) + eps(rows, t_end[rows])
        bad = ~(tail <= eps_h[rows])
        if not bad.any():
            break
        t_end[rows[bad]] *= 1.5
    else:
        rows = rows[~bad]
    if rows.size == 0:
        return out
    tail = kmax[rows] * ms.bound(rows, t_end[rows]) + eps(rows, t_end[rows])
    csum = np.nansum(np.abs(ms.amplitudes), axis=1)
    m0 = 256
    r = np.repeat(rows, m0)
    h = np.repeat(t_end[rows] / m0, m0)
    a = (np.tile(np.arange(m0), rows.size)) * h
    ub_row = np.full(n, -np.inf)
    ub_row[rows] = tail
    for it in range(passes + 1):
        y, dy, m2 = _modal_eval(ms, r, a)
        x = sg[r] * (y - t0c[r])
        xd = sg[r] * dy
        xu = x + h * np.maximum(xd, 0.0) + 0.5 * h * h * m2
        xu = xu + 1e-14 * (np.abs(t0c[r]) + csum[r])                  # rounding of the modal sums
        gu = np.where(xu > 0, kmax[r] * xu, kmin[r] * xu) + eps(r, a)
        gl = np.where(x > 0, kmin[r] * x, kmax[r] * x)                # a value the bound must reach
        best_pt = np.full(n, -np.inf)
        np.maximum.at(best_pt, r, gl)
        split = gu > np.maximum(best_pt[r] + 0.05 * tol_abs[r], 0.5 * target_pp / 100.0 * t0min[r])
        if it == passes or not split.any() or r.size + int(split.sum()) > max_intervals:
            np.maximum.at(ub_row, r, gu)
            break
        keep = ~split
        np.maximum.at(ub_row, r[keep], gu[keep])
        rs, as_, hs = r[split], a[split], 0.5 * h[split]
        r = np.concatenate([rs, rs])
        a = np.concatenate([as_, as_ + hs])
        h = np.concatenate([hs, hs])
    val = 100.0 * np.maximum(ub_row[rows], 0.0) / t0min[rows]
    out[rows] = _up(val) + KERNEL_SLACK_PP
    return out


def _line(st, rig, g0, kmax_box, sigma, tail_allow):
    """(segment constants, tail integral) of the frequency cover on the line Re s = sigma."""
    box = rig.box
    w_end = max(1e4, 10.0 * float(np.abs(st.k.roots).max()), 10.0 * box.high_array[1])
    tail = np.inf
    for _ in range(40):
        tail = tail_integral(st, box, w_end, kmax_box, sigma)
        if tail <= tail_allow:
            break
        w_end *= 2.0
    if not tail <= tail_allow:
        raise NotCertifiable("no frequency beyond which the step-response difference is proved negligible")
    w1, w2 = refine_segments(st, box, *segments(st, box, w_end), sigma)
    return _segment_constants(st, w1, w2, g0, sigma, allowances(st, rig, sigma)), tail


def _centre_bounds(rig, spec, name, opts, c, e_cell, t0min, kmin, kmax, levels, sigma=0.0, goal=None):
    """(attained value at each centre, upper bound over each cell).

    Settling time: |e(t)| <= exp(sigma t) E_cell (E_cell on the line Re s = sigma), decreasing in t.
    With t0 = t_s,c(b) and t1 = t_s,c(b - exp(sigma t0) E_cell / min |T_p(0)|) >= t0: for t > t1,
    |y_c - T_c(0)| <= (b - delta(t0)) |T_c(0)| and |e(t)| <= delta(t1) |T_p(0)| <= delta(t0) |T_p(0)|,
    so |y_p - T_p(0)| <= b |T_p(0)|: t_s,p <= t1 (the band is rounded down to a kernel level,
    which only makes t1 later).  The same argument with any t* instead of t0: if
    t_s,c(b - exp(sigma t*) E_cell / min |T_p(0)|) <= t*, then t_s,p <= t*; it is tried with t* = the
    round's goal (the width the certificate aims at) for the cells whose t1 exceeds it."""
    m = spec(rig, c, target="closed_loop", options=opts)
    if not np.all(m.valid):
        i = int(np.flatnonzero(~m.valid)[0])
        why = m.reasons[i] if m.reasons is not None else "invalid"
        raise NotCertifiable(f"the step metric is undefined at a cell centre {tuple(c[i])}: {why}")
    val = np.asarray(m.values, float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rel = _up(e_cell / t0min)                         # E / min |T_p(0)|
    if name == "overshoot":
        if opts["reference"] == "command":
            ysup = 1.0 + val / 100.0
            k_use = np.where(ysup >= 0, kmax, kmin)
            ub = 100.0 * (k_use * ysup + e_cell - 1.0)
        else:
            ub = val + _up(100.0 * rel)
        ub = ub + KERNEL_SLACK_PP
        return val, np.where(np.isfinite(ub), ub, np.inf)
    b = float(opts["band_percent"]) / 100.0
    # t0 from the kernel, lowered by its rounding (a later t0 would claim more decay than proved)
    ub = _shrunk_settling(rig, spec, opts, c, b, rel, sigma, np.maximum(val * (1.0 - 1e-9) - 1e-12, 0.0), levels)
    if goal is not None:
        g = goal(val)
        try_g = ~(ub <= g)
        if try_g.any():
            idx = np.flatnonzero(try_g)
            t_g = _shrunk_settling(rig, spec, opts, c[idx], b, rel[idx], sigma, np.full(idx.size, g), levels)
            ub[idx] = np.where(t_g <= g, g, ub[idx])
    return val, ub


def _shrunk_settling(rig, spec, opts, c, b, rel, sigma, t_from, levels):
    """t_s,c(b - exp(sigma t_from) E/min|T_p(0)|) per cell (band rounded down to a level; inf where
    the shrunk band vanishes), widened for the kernel's rounding."""
    with np.errstate(over="ignore", invalid="ignore"):
        shrunk = b - _up(rel * np.exp(sigma * t_from))
    ub = np.full(len(c), np.inf)
    idx = np.searchsorted(levels, shrunk, side="right") - 1      # largest level <= shrunk band
    ok = np.isfinite(shrunk) & (shrunk > 0) & (idx >= 0)
    for li in np.unique(idx[ok]):
        sel = np.flatnonzero(ok & (idx == li))
        o = dict(opts, band_percent=100.0 * float(levels[li]) * (1.0 - 1e-12))   # never above the level
        mm = spec(rig, c[sel], target="closed_loop", options=o)
        v = np.where(mm.valid, np.asarray(mm.values, float), np.inf)
        ub[sel] = v * (1.0 + 1e-9) + 1e-12
    return ub
