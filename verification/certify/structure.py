"""The loop structure a certificate rests on, extracted from a rig and verified against it.

The servo valve of Eq. 7 enters the loop only through its quadratic, so every loop of the family
factors as

    L(s) = K_qi K(s) / D_v(s),     D_v(s) = 1 + 2 zeta s / w_n + s^2 / w_n^2,

with a FIXED factor K(s) = N_K(s) / D_K(s) (amplifier, Eqs. 3-8 and the controller of Eq. 10).
With the change of variables gamma = 1/K_qi, alpha' = 1/w_n^2, beta' = 2 zeta / w_n the inverse
loop is LINEAR in (gamma alpha', gamma beta', gamma):

    z(s) = 1 / L(s) = gamma (1 + beta' s + alpha' s^2) / K(s),

and the characteristic polynomial den(L) + num(L) = K_qi w_n^2 N_K(s) (1 + z(s)) is affine in the
same variables.  :func:`loop_structure` reads N_K and D_K off the rig's own loop polynomials
(``rig.loops``) and refuses (:class:`NotCertifiable`) a rig for which this factorisation does not
reproduce the loops and frequency responses the checks use, at the box's vertices, centre and
seeded random points, to 1e-9 relative: such a rig's parameters do not enter as above and no
certificate is issued for it.

Fixed transfer functions are kept in factored form (gain, zeros, poles: roots of the fixed
polynomials, computed once), which gives their values and rigorous magnitude/log-derivative
bounds over a frequency segment (:class:`Factored`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["NotCertifiable", "Factored", "LoopStructure", "loop_structure", "tail_bound", "STRUCTURE_RTOL"]

#: Relative agreement the factorisation must reach against the rig's own loops.
STRUCTURE_RTOL = 1e-9


class NotCertifiable(Exception):
    """The proof machinery cannot cover this case; the message says why (``certified: false``)."""


def _trim(c) -> np.ndarray:
    c = np.atleast_1d(np.asarray(c, dtype=float))
    nz = np.flatnonzero(c != 0.0)
    return c[nz[0]:] if nz.size else np.zeros(1)


@dataclass(frozen=True)
class Factored:
    """H(s) = gain prod(s - zeros) / prod(s - poles), a fixed rational function."""

    gain: float
    zeros: np.ndarray
    poles: np.ndarray

    @classmethod
    def from_coefficients(cls, num, den) -> "Factored":
        n, d = _trim(num), _trim(den)
        if not np.any(n) or not np.any(d):
            raise NotCertifiable("a fixed transfer function has a zero numerator or denominator")
        return cls(float(n[0] / d[0]), np.roots(n), np.roots(d))

    @property
    def roots(self) -> np.ndarray:
        return np.concatenate([self.zeros, self.poles])

    def __call__(self, s) -> np.ndarray:
        s = np.asarray(s, dtype=complex)
        out = np.full(s.shape, self.gain, dtype=complex)
        for r in self.zeros:
            out = out * (s - r)
        for r in self.poles:
            out = out / (s - r)
        return out

    @staticmethod
    def _segment_distances(roots, sigma, w1, w2):
        """min and max over s in sigma + j[w1, w2] of |s - r| for every root: (k, n) each."""
        r = roots[:, None]
        dx = r.real - sigma
        dmin = np.hypot(dx, np.clip(r.imag, w1, w2) - r.imag)
        dmax = np.maximum(np.hypot(dx, w1 - r.imag), np.hypot(dx, w2 - r.imag))
        return dmin, dmax

    def magnitude_bounds(self, sigma, w1, w2):
        """Rigorous [min, max] of |H(s)| over the segment s = sigma + j w, w in [w1, w2]
        (exact per factor: the distance from a root to a segment; the product is conservative)."""
        w1, w2 = np.asarray(w1, float), np.asarray(w2, float)
        lo = np.full(w1.shape, abs(self.gain))
        hi = lo.copy()
        if self.zeros.size:
            dmin, dmax = self._segment_distances(self.zeros, sigma, w1, w2)
            lo, hi = lo * dmin.prod(axis=0), hi * dmax.prod(axis=0)
        if self.poles.size:
            dmin, dmax = self._segment_distances(self.poles, sigma, w1, w2)
            with np.errstate(divide="ignore"):
                lo, hi = lo / dmax.prod(axis=0), hi / dmin.prod(axis=0)
        return lo, hi

    def log_derivative_bound(self, sigma, w1, w2) -> np.ndarray:
        """B >= |d log H / ds| on the segment: sum over zeros and poles of 1/dist(root, segment)."""
        w1 = np.asarray(w1, float)
        if not self.roots.size:
            return np.zeros(w1.shape)
        dmin, _ = self._segment_distances(self.roots, sigma, w1, np.asarray(w2, float))
        with np.errstate(divide="ignore"):
            return (1.0 / dmin).sum(axis=0)


@dataclass(frozen=True)
class LoopStructure:
    """The verified factorisation of a rig's loop family (see module docstring)."""

    k: Factored                 # K(s) = L(s) D_v(s) / K_qi
    n_k: np.ndarray             # N_K coefficients (descending powers of s)
    d_k: np.ndarray             # D_K coefficients
    prefilter: Factored | None
    lower_bound: Factored | None
    upper_bound: Factored | None
    #: the float coefficients (num, den) of prefilter / lower_bound / upper_bound (``rounding``)
    coefficients: dict = field(default_factory=dict, compare=False, repr=False)
    #: certified root allowances, computed on first use (``rounding``)
    allowances: dict = field(default_factory=dict, compare=False, repr=False)

    def g(self, s) -> np.ndarray:
        """G(s) = 1 / K(s)."""
        return 1.0 / self.k(s)


def _tf(tf) -> Factored | None:
    return None if tf is None else Factored.from_coefficients(tf.num_array, tf.den_array)


def _rel_err(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    scale = max(float(np.max(np.abs(b))), 1e-300)
    return float(np.max(np.abs(a - b))) / scale


def _divide_by_valve(den: np.ndarray, zeta: float, wn: float) -> tuple[np.ndarray, float]:
    """(D_K, relative remainder) with den(s) = D_K(s) (s^2 + 2 zeta w_n s + w_n^2) + remainder.

    The division is done in the scaled variable s = w_n x, by x^2 + 2 zeta x + 1, in ASCENDING powers
    (backward deflation): the valve's roots are then the smallest of the reversed polynomial, whose
    division is stable.  Dividing den(s) in descending powers (forward deflation of the largest
    roots) loses the low-order coefficients when w_n is far above the other roots (1e-6 relative at
    w_n = 2 pi 5 kHz).  The remainder (the two highest powers) is relative to the largest scaled
    coefficient; ``loop_structure`` then verifies the factorisation at 15 points of the box."""
    n = den.size - 1
    scaled = den * wn ** np.arange(n, -1, -1, dtype=float)
    q_rev, rem = np.polydiv(scaled[::-1], np.array([1.0, 2.0 * zeta, 1.0]))
    q = q_rev[::-1]
    m = q.size - 1
    d_k = q / (wn ** 2 * wn ** np.arange(m, -1, -1, dtype=float))
    return _trim(d_k), float(np.max(np.abs(rem)) / np.max(np.abs(scaled)))


def loop_structure(rig, *, seed: int = 0, checks: int = 6) -> LoopStructure:
    """Extract and verify L = K_qi K / D_v for ``rig``; raise :class:`NotCertifiable` if it fails."""
    box = rig.box
    lo = box.low_array
    if lo.shape != (3,) or np.any(lo <= 0):
        raise NotCertifiable("the uncertainty box must be (K_qi, omega_n, zeta) with positive lower bounds")
    pts = np.vstack([box.vertices(), box.nominal_mid()[None, :],
                     box.from_unit_cube(np.random.default_rng(seed).random((checks, 3)))])
    loops = rig.loops(pts)
    kq, wn, zeta = pts[:, 0], pts[:, 1], pts[:, 2]
    centre = 8
    a = kq * wn**2
    n_k = _trim(loops.open_num[centre] / a[centre])
    d_k, rem = _divide_by_valve(_trim(loops.open_den[centre]), zeta[centre], wn[centre])
    if rem > STRUCTURE_RTOL:
        raise NotCertifiable("the open-loop denominator is not divisible by the valve quadratic "
                             "s^2 + 2 zeta w_n s + w_n^2: the valve does not enter as Eq. 7")
    if d_k.size + 2 < n_k.size:
        raise NotCertifiable("improper loop (more zeros than poles): the root bound does not apply")
    for i in range(pts.shape[0]):
        num = a[i] * n_k
        den = np.polymul(d_k, [1.0, 2 * zeta[i] * wn[i], wn[i]**2])
        if _rel_err(_trim(loops.open_num[i]), num) > STRUCTURE_RTOL or \
                _rel_err(_trim(loops.open_den[i]), den) > STRUCTURE_RTOL:
            raise NotCertifiable(
                "the rig's loop polynomials are not K_qi w_n^2 N_K(s) / (D_K(s)(s^2 + 2 zeta w_n s + w_n^2)) "
                "with fixed N_K, D_K: its uncertain parameters do not enter affinely after the change "
                "of variables (1/K_qi, 1/w_n^2, 2 zeta/w_n)")
    k = Factored.from_coefficients(n_k, d_k)
    common = [z for z in k.zeros if np.any(np.abs(k.poles - z) <= 1e-9 * max(abs(z), 1.0))]
    if common:
        raise NotCertifiable(f"K(s) has a pole-zero cancellation at {common[0]:.6g} rad/s: zero exclusion "
                             "on 1 + 1/L would not see that closed-loop pole")
    # the checks evaluate the metrics on these loop polynomials: same responses?
    w = np.geomspace(1.0, 1e4, 7)
    s = 1j * w
    lr = np.array([np.polyval(loops.open_num[i], s) / np.polyval(loops.open_den[i], s) for i in range(len(pts))])
    mine = kq[:, None] * k(1j * w)[None, :] / (1.0 + 2j * zeta[:, None] * w / wn[:, None]
                                               - (w / wn[:, None]) ** 2)
    if _rel_err(lr, mine) > 1e-8:
        raise NotCertifiable("the rig's loop response differs from K_qi K(s)/D_v(s): the "
                             "frequency-domain metrics are not functions of the certified family")
    coeffs = {name: (_trim(tf.num_array), _trim(tf.den_array))
              for name, tf in (("prefilter", rig.prefilter), ("lower_bound", rig.lower_bound),
                               ("upper_bound", rig.upper_bound)) if tf is not None}
    return LoopStructure(k, n_k, d_k, _tf(rig.prefilter), _tf(rig.lower_bound), _tf(rig.upper_bound), coeffs)


def tail_bound(st: LoopStructure, box, w_from: float) -> float:
    """Z >= 0 with |z(jw)| >= Z for every w >= w_from and every valve of the box (0: no bound).

    |z| = |1 + 2 zeta j w/w_n - w^2/w_n^2| / (K_qi |K(jw)|) >= (w^2/w_n,max^2 - 1) prod(w - |Im p|)
    / (K_qi,max |k| prod(w + |z|)) over K's zeros z and poles p; for a strictly proper L that
    lower bound increases with w once w/w_n,max > 1 and w > every |Im p|, so its value at w_from
    holds for the whole tail."""
    k = st.k
    if k.zeros.size > k.poles.size + 1:
        return 0.0                      # L not strictly proper: z tends to a constant
    u1 = 1.0 / box.high_array[1]
    a = np.abs(k.poles.imag)
    if w_from * u1 <= 1.0 or (a.size and w_from <= a.max()):
        return 0.0
    h = (w_from * u1) ** 2 - 1.0
    h *= np.prod(w_from - a) / np.prod(w_from + np.abs(k.zeros))
    return float(h / (box.high_array[0] * abs(k.gain)))
