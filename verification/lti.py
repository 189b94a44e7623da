"""Batched LTI helpers shared by the checks: scaled roots, loop responses, exact step responses.

Everything works on a batch of samples at once (arrays, no per-sample python-control objects).

Conditioning.  The loop polynomials have degree 8-10 with coefficients spanning ~20 decades
(e.g. ``char_poly`` of the calibrated default rig: degree 8, 3e-10 to 2.5e13).  Before forming a companion matrix every row is
rescaled by its own reference frequency ``w0 = |a_d / a_0|^(1/d)`` (the geometric mean of the
root magnitudes): with ``s = w0 x`` the scaled polynomial has leading and constant coefficients
of modulus 1, and LAPACK's balanced ``geev`` (``np.linalg.eigvals``) sees entries of order one.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import scipy.linalg

from dlsq.models.servo_valve import as_samples

__all__ = [
    "reference_frequency", "scaled_roots", "rightmost", "pole_text", "loop_parts", "loop_response",
    "loop_gain_sq", "loop_gain_sq_scan", "loop_gain_db", "open_loop_phase_parts", "bisect_bracket", "Peak", "golden_max", "ModalStep", "modal_step",
    "step_response_batch", "evaluate_in_chunks", "CHUNK_SAMPLES", "MODAL_AMPLIFICATION_LIMIT",
    "MODAL_Y0_TOLERANCE", "NEGLIGIBLE_MODE",
]


def _as2d(c) -> np.ndarray:
    c = np.asarray(c, dtype=float)
    return c[None, :] if c.ndim == 1 else c


def _trim_leading(poly: np.ndarray) -> np.ndarray:
    """Drop leading columns that are zero in every row (a batch shares one degree)."""
    k = 0
    while k < poly.shape[1] - 1 and np.all(poly[:, k] == 0.0):
        k += 1
    return poly[:, k:]


def reference_frequency(poly) -> np.ndarray:
    """Per-row ``w0 = |a_d / a_0|^(1/d)`` (rad/s): the geometric mean of the root magnitudes.

    Falls back to 1 rad/s where the constant term is zero (a root at the origin).
    """
    p = _trim_leading(_as2d(poly))
    d = p.shape[1] - 1
    if d == 0:
        return np.ones(p.shape[0])
    ratio = np.abs(p[:, -1]) / np.abs(p[:, 0])
    return np.where(ratio > 0, ratio ** (1.0 / d), 1.0)


def _scaled(poly: np.ndarray, w0: np.ndarray) -> np.ndarray:
    """Monic coefficients of q(x) = p(w0 x) / (a_0 w0^d), rows (n, d+1)."""
    d = poly.shape[1] - 1
    powers = w0[:, None] ** np.arange(d, -1, -1)[None, :]
    q = poly * powers
    return q / q[:, :1]


def scaled_roots(poly) -> np.ndarray:
    """Roots of every row of ``poly`` (n, d+1), descending powers of s: array (n, d) complex.

    Companion matrix of the monic polynomial in x = s / w0 (see module docstring), eigenvalues of
    the whole stack with one ``np.linalg.eigvals`` call, then s = w0 x.
    """
    p = _trim_leading(_as2d(poly))
    n, k = p.shape
    d = k - 1
    if d == 0:
        return np.zeros((n, 0), dtype=complex)
    w0 = reference_frequency(p)
    q = _scaled(p, w0)
    comp = np.zeros((n, d, d))
    comp[:, 0, :] = -q[:, 1:]
    if d > 1:
        idx = np.arange(d - 1)
        comp[:, idx + 1, idx] = 1.0
    return np.linalg.eigvals(comp) * w0[:, None]


def rightmost(roots) -> np.ndarray:
    """The root with the largest real part in every row, (n,) complex (ties: larger imaginary part)."""
    r = np.asarray(roots)
    key = r.real + 1e-12 * np.abs(r) * np.sign(r.imag)
    return r[np.arange(r.shape[0]), np.argmax(key, axis=1)]


def pole_text(p: complex) -> str:
    """``+70.3`` or ``+70.3 ± 512j`` (rad/s) for report messages."""
    if abs(p.imag) < 1e-9 * max(abs(p), 1.0):
        return f"{p.real:+.4g} rad/s"
    return f"{p.real:+.4g} ± {abs(p.imag):.4g}j rad/s"


def loop_parts(rig, samples, omega_rad_s):
    """The loop split into its sample-dependent valve denominator and a fixed factor.

    With D = 1 - (w/w_n)^2 + 2 j zeta w/w_n (Eq. 7) and the fixed factor
    K(jw) = K_sv G(jw) (F/Q_L)(jw) (Eqs. 3-8, 10): P = K_sv K_qi (F/Q_L) / D and L = K_qi K / D.
    Returns kq (n, 1), dr, di (real and imaginary part of D) and K, broadcastable to (n, m).
    """
    x = as_samples(samples)
    w = np.asarray(omega_rad_s, dtype=float)
    wgrid = w[None, :] if w.ndim == 1 else w
    kq, wn, z = x[:, 0:1], x[:, 1:2], x[:, 2:3]
    q = wgrid / wn
    dr = 1.0 - q * q
    di = 2.0 * z * q
    act = rig.actuator
    k = act.amplifier_gain * rig.controller.freqresp(wgrid) * act.force_per_flow_freqresp(wgrid)
    return kq, dr, di, k


def loop_response(rig, samples, omega_rad_s, target: str) -> np.ndarray:
    """A loop quantity at j*omega, factor-wise (well conditioned), complex (n, m).

    ``omega_rad_s`` is either a shared grid (m,) or per-sample frequencies (n, m).
    ``target``: ``plant`` P, ``open_loop`` L = G P, ``complementary`` L/(1+L),
    ``closed_loop`` T = F L/(1+L), ``sensitivity`` 1/(1+L).  Same algebra as
    ``models.loop.frequency_response`` (factor-wise, never the degree-10 polynomials) but
    computes only what is asked and accepts per-sample frequencies (needed by the vectorised root
    refinement).
    """
    kq, dr, di, k = loop_parts(rig, samples, omega_rad_s)
    d = dr + 1j * di
    if target == "plant":
        act = rig.actuator
        w = np.asarray(omega_rad_s, dtype=float)
        wgrid = w[None, :] if w.ndim == 1 else w
        return act.amplifier_gain * kq * act.force_per_flow_freqresp(wgrid) / d
    if target == "open_loop":
        return kq * k / d
    if target == "sensitivity":
        return d / (d + kq * k)
    if target in ("complementary", "closed_loop"):
        comp = kq * k / (d + kq * k)
        if target == "complementary" or rig.prefilter is None:
            return comp
        w = np.asarray(omega_rad_s, dtype=float)
        return rig.prefilter.freqresp(w[None, :] if w.ndim == 1 else w) * comp
    raise ValueError(f"loop_response: unknown target {target!r}")


def loop_gain_sq(rig, samples, omega_rad_s, target: str) -> np.ndarray:
    """|loop quantity|^2 (n, m), as :func:`loop_response` but in real arithmetic only.

    |L|^2 = K_qi^2 |K|^2 / |D|^2 and |L/(1+L)|^2 = K_qi^2 |K|^2 / |D + K_qi K|^2 (see
    ``loop_parts``): no complex division, no logarithm, in-place updates.  The grid scans of the
    magnitude checks use this; decibels are taken only where a value is reported.
    """
    if target == "plant":
        return np.abs(loop_response(rig, samples, omega_rad_s, target)) ** 2
    x = as_samples(samples)
    w = np.asarray(omega_rad_s, dtype=float)
    if w.ndim == 1 and target in ("complementary", "closed_loop", "open_loop"):
        return _gain_sq_shared_grid(rig, x, w, target)
    wgrid = w[None, :] if w.ndim == 1 else w
    kq, inv_wn, z2 = x[:, 0:1], 1.0 / x[:, 1:2], 2.0 * x[:, 2:3]
    act = rig.actuator
    k = act.amplifier_gain * rig.controller.freqresp(wgrid) * act.force_per_flow_freqresp(wgrid)
    q = wgrid * inv_wn                       # w / w_n
    di = z2 * q                              # Im D = 2 zeta w / w_n
    np.multiply(q, q, out=q)
    dr = np.subtract(1.0, q, out=q)          # Re D = 1 - (w / w_n)^2
    num = (kq * kq) * (k.real ** 2 + k.imag ** 2)
    if target == "open_loop":
        return num / (dr * dr + di * di)
    if target == "sensitivity":
        d2 = dr * dr + di * di
    er = np.add(dr, kq * k.real, out=dr)
    ei = np.add(di, kq * k.imag, out=di)
    np.multiply(er, er, out=er)
    np.multiply(ei, ei, out=ei)
    e2 = np.add(er, ei, out=er)              # |D + K_qi K|^2
    if target == "sensitivity":
        return d2 / e2
    if target == "closed_loop" and rig.prefilter is not None:
        f = rig.prefilter.freqresp(wgrid)
        num = num * (f.real ** 2 + f.imag ** 2)
    if target in ("complementary", "closed_loop"):
        return np.divide(num, e2, out=e2)
    raise ValueError(f"loop_gain_sq: unknown target {target!r}")


def _gain_sq_shared_grid(rig, x: np.ndarray, w: np.ndarray, target: str) -> np.ndarray:
    """:func:`loop_gain_sq` on one grid shared by all samples, as two small matrix products.

    Re(D + K_qi K) = [1, -1/w_n^2, K_qi] . [1, w^2, Re K] and Im(D + K_qi K) = [2 zeta/w_n, K_qi] .
    [w, Im K]: rank-3 / rank-2 products (BLAS) instead of ~10 elementwise passes over (n, m).
    """
    kq, inv_wn, z = x[:, 0], 1.0 / x[:, 1], x[:, 2]
    act = rig.actuator
    k = act.amplifier_gain * rig.controller.freqresp(w) * act.force_per_flow_freqresp(w)
    open_loop = target == "open_loop"
    gain = k.real ** 2 + k.imag ** 2
    if target == "closed_loop" and rig.prefilter is not None:
        f = rig.prefilter.freqresp(w)
        gain = gain * (f.real ** 2 + f.imag ** 2)
    ones = np.ones_like(kq)
    cr = np.stack([ones, -inv_wn ** 2] + ([] if open_loop else [kq]), axis=1)
    br = np.stack([np.ones_like(w), w * w] + ([] if open_loop else [k.real]), axis=0)
    ci = np.stack([2.0 * z * inv_wn] + ([] if open_loop else [kq]), axis=1)
    bi = np.stack([w] + ([] if open_loop else [k.imag]), axis=0)
    er = cr @ br
    ei = ci @ bi
    np.multiply(er, er, out=er)
    np.multiply(ei, ei, out=ei)
    e2 = np.add(er, ei, out=er)
    num = np.multiply.outer(kq * kq, gain)
    return np.divide(num, e2, out=num)


def loop_gain_sq_scan(rig, samples, omega_rad_s, target: str) -> np.ndarray:
    """|loop quantity|^2 (n, m) on one grid (m,) shared by all samples, for grid SCANS only.

    Locating crossings / grid maxima needs the grid values only to decide comparisons; every value
    a check reports is recomputed factor-wise (:func:`loop_gain_sq` / :func:`loop_response` at the
    refined frequencies).  Here the squared moduli are expanded into one quadratic form per
    sample, a single small matrix product (BLAS) and one in-place division:

        |D|^2 / K_qi^2 = [1, (4 zeta^2 - 2)/w_n^2, 1/w_n^4] . [1, w^2, w^4] / K_qi^2        (open loop)
        |D + K_qi K|^2 / K_qi^2 = (Re^2 + Im^2) / K_qi^2 with Re = 1 - w^2/w_n^2 + K_qi Re K,
            Im = 2 zeta w/w_n + K_qi Im K, expanded into 9 products (rank 9)

    and |L|^2 = |K|^2 / (|D|^2/K_qi^2), |L/(1+L)|^2 = |K|^2 / (|D + K_qi K|^2 / K_qi^2), times |F|^2
    for ``closed_loop``.  Expanding a square costs relative accuracy ~eps (sum of |terms|)^2 / value:
    measured <= 4e-15 against :func:`loop_response` on both shipped rigs (1.1e-14 on a
    re-tuned rig with a 5.8 % overshoot); a comparison can come out
    differently only where two grid values (or a value and a level) agree to ~1e-14, and then the
    refinement that follows brackets the same root / peak from the neighbouring interval.
    Other targets or per-sample frequencies: :func:`loop_gain_sq`.
    """
    w = np.asarray(omega_rad_s, dtype=float)
    if w.ndim != 1 or target not in ("open_loop", "complementary", "closed_loop"):
        return loop_gain_sq(rig, samples, omega_rad_s, target)
    x = as_samples(samples)
    kq, inv_wn, z = x[:, 0], 1.0 / x[:, 1], x[:, 2]
    inv_kq2 = 1.0 / (kq * kq)
    act = rig.actuator
    k = act.amplifier_gain * rig.controller.freqresp(w) * act.force_per_flow_freqresp(w)
    kr, ki = k.real, k.imag
    gain = kr * kr + ki * ki
    if target == "closed_loop" and rig.prefilter is not None:
        f = rig.prefilter.freqresp(w)
        gain = gain * (f.real ** 2 + f.imag ** 2)
    w2 = w * w
    iw2 = inv_wn * inv_wn
    if target == "open_loop":
        a = np.stack([inv_kq2, (4.0 * z * z - 2.0) * iw2 * inv_kq2, iw2 * iw2 * inv_kq2], axis=1)
        b = np.stack([np.ones_like(w), w2, w2 * w2], axis=0)
    else:
        # Re^2 = 1 + w^4/w_n^4 + K_qi^2 Re K^2 - 2 w^2/w_n^2 + 2 K_qi Re K - 2 K_qi w^2 Re K/w_n^2,
        # Im^2 = 4 zeta^2 w^2/w_n^2 + 4 zeta K_qi w Im K/w_n + K_qi^2 Im K^2; all over K_qi^2
        ones = np.ones_like(kq)
        a = np.stack([inv_kq2, iw2 * iw2 * inv_kq2, ones, -2.0 * iw2 * inv_kq2, 2.0 / kq,
                      -2.0 * iw2 / kq, 4.0 * z * z * iw2 * inv_kq2, 4.0 * z * inv_wn / kq, ones], axis=1)
        b = np.stack([np.ones_like(w), w2 * w2, kr * kr, w2, kr, w2 * kr, w2, w * ki, ki * ki], axis=0)
    den = a @ b
    return np.divide(gain[None, :], den, out=den)


def open_loop_phase_parts(rig, samples, omega_rad_s, *, imag_only: bool = False):
    """Im and Re of K(jw) conj(D(jw)): on a shared grid (m,) two real arrays (n, m) (only Im if
    ``imag_only``); on per-sample pairs of frequencies (n, 2) the Re parts at each, (n,) and (n,).

    L = K_qi K / D = K_qi K conj(D) / |D|^2 with K_qi > 0 (see ``loop_parts``), so these have the
    signs of Im L and Re L (the phase-crossing scan of the gain margin).  With D = 1 - w^2/w_n^2 +
    2 j zeta w/w_n both are rank-3 products (BLAS on the shared grid):

        Im(K conj D) = [1, -1/w_n^2, -2 zeta/w_n] . [Im K, w^2 Im K, w Re K],
        Re(K conj D) = [1, -1/w_n^2,  2 zeta/w_n] . [Re K, w^2 Re K, w Im K].
    """
    x = as_samples(samples) if np.asarray(samples).size else np.zeros((0, 3))
    w = np.asarray(omega_rad_s, dtype=float)
    inv_wn, z = 1.0 / x[:, 1], x[:, 2]
    act = rig.actuator
    k = act.amplifier_gain * rig.controller.freqresp(w) * act.force_per_flow_freqresp(w)
    kr, ki = k.real, k.imag
    if w.ndim == 2:          # per-sample (n, 2): Re at both frequencies of every row
        inv, zz = inv_wn[:, None], z[:, None]
        re = kr * (1.0 - (w * inv) ** 2) + ki * (2.0 * zz * w * inv)
        return re[:, 0], re[:, 1]
    a = np.stack([np.ones_like(inv_wn), -inv_wn ** 2, -2.0 * z * inv_wn], axis=1)
    im = a @ np.stack([ki, w * w * ki, w * kr], axis=0)
    if imag_only:
        return im
    a[:, 2] *= -1.0
    re = a @ np.stack([kr, w * w * kr, w * ki], axis=0)
    return im, re


def loop_gain_db(rig, samples, omega_rad_s, target: str) -> np.ndarray:
    """20 log10 |loop quantity| (n, m), from :func:`loop_gain_sq`."""
    return 10.0 * np.log10(loop_gain_sq(rig, samples, omega_rad_s, target))


def bisect_bracket(func, lo, hi, *, steps: int = 32, log: bool = True) -> np.ndarray:
    """Vectorised bisection: for every k, a root of ``func`` in [lo_k, hi_k].

    ``func(x (k,)) -> (k,)`` real; the caller guarantees a sign change over each bracket.  On a
    log-spaced bracket (``log=True``) the midpoint is geometric.  32 steps shrink a grid
    interval by 2^-32 (a 0.7 % grid interval to ~2e-12 relative).
    """
    lo = np.asarray(lo, dtype=float).copy()
    hi = np.asarray(hi, dtype=float).copy()
    flo = func(lo)
    for _ in range(steps):
        mid = np.sqrt(lo * hi) if log else 0.5 * (lo + hi)
        fm = func(mid)
        keep_hi = np.sign(fm) == np.sign(flo)
        lo = np.where(keep_hi, mid, lo)
        flo = np.where(keep_hi, fm, flo)
        hi = np.where(keep_hi, hi, mid)
    return np.sqrt(lo * hi) if log else 0.5 * (lo + hi)


_GOLD = (np.sqrt(5.0) - 1.0) / 2.0


class Peak(NamedTuple):
    """Result of :func:`golden_max` (unpacks as ``at, value``)."""

    at: np.ndarray       # argmax per bracket
    value: np.ndarray    # the maximum there


def golden_max(func, lo, hi, *, steps: int = 40, log: bool = True) -> Peak:
    """Vectorised golden-section search for a maximum of ``func`` on every [lo_k, hi_k].

    Returns ``Peak(at, value)``.  On a bracket around a grid maximum the function is unimodal to within
    the grid resolution; 40 steps shrink the bracket by 0.618^40 ~ 4e-9 (6e-11 relative in w).
    """
    tr = np.exp if log else (lambda v: v)
    a = np.log(lo) if log else np.asarray(lo, dtype=float)
    b = np.log(hi) if log else np.asarray(hi, dtype=float)
    c = b - _GOLD * (b - a)
    d = a + _GOLD * (b - a)
    fc, fd = func(tr(c)), func(tr(d))
    for _ in range(steps):
        left = fc >= fd                      # the maximum lies in [a, d]
        a, b = np.where(left, a, c), np.where(left, d, b)
        c_new = np.where(left, b - _GOLD * (b - a), d)
        d_new = np.where(left, c, a + _GOLD * (b - a))
        f_new = func(tr(np.where(left, c_new, d_new)))   # one new point per bracket
        fc, fd = np.where(left, f_new, fd), np.where(left, fc, f_new)
        c, d = c_new, d_new
    best = fc >= fd
    return Peak(tr(np.where(best, c, d)), np.where(best, fc, fd))


def _polyval_rows(coefs: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Row-wise Horner: coefs (n, k), points x (n, d) -> (n, d)."""
    out = np.zeros(x.shape, dtype=complex)
    for j in range(coefs.shape[1]):
        out = out * x + coefs[:, j : j + 1]
    return out


#: A modal step response is used only if the sum of |mode amplitudes| exceeds |y_inf| by less than
#: this factor: larger means cancellation between nearly repeated poles (digits lost).
MODAL_AMPLIFICATION_LIMIT = 1e4
#: ... and if it reproduces y(0) = 0 (strictly proper T) to this fraction of |y_inf|.
MODAL_Y0_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ModalStep:
    """Exact unit-step response of a batch of strictly proper T(s) = num(s)/den(s).

    Modal (partial-fraction) form, exact for distinct poles p_k with residues r_k = num(p_k)/den'(p_k):

        y(t) = T(0) + sum_k (r_k / p_k) exp(p_k t),     dy/dt = sum_k r_k exp(p_k t).

    Rows whose partial fractions are ill conditioned (nearly repeated poles: large cancelling
    amplitudes, or y(0) != 0 beyond ``MODAL_Y0_TOLERANCE``) are evaluated instead from a scaled
    controllable-canonical realisation with the matrix exponential of the augmented matrix
    [[A, B], [0, 0]] (``scipy.linalg.expm``), also exact; ``fallback`` marks them.

    Evaluation (same values as one ``exp`` per mode and time, to ~1e-13 of |T(0)| + sum_k |c_k|):
    on the uniform prefix of a time grid shared by all rows, one small batched matrix product per
    row (``_uniform_modal_sum``); on other times ``exp`` per mode, skipping a (row, mode) whose
    bound |c_k| exp(Re p_k t) is below ``NEGLIGIBLE_MODE`` of that scale (real poles in real
    arithmetic).
    """

    poles: np.ndarray          # (n, d) complex, rad/s
    amplitudes: np.ndarray     # (n, d) complex, c_k = r_k / p_k
    final_value: np.ndarray    # (n,) T(0)
    fallback: np.ndarray       # (n,) bool
    realisations: dict         # row -> (A, B, C, w0) of the scaled realisation, fallback rows only
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def __len__(self) -> int:
        return self.final_value.shape[0]

    def _times(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.broadcast_to(t[None, :] if t.ndim == 1 else t, (len(self), t.shape[-1]))

    def _half(self, derivative: bool) -> tuple[np.ndarray, np.ndarray]:
        """Modes with Im p >= 0 only, complex-pair amplitudes doubled (the pair's real parts add)."""
        if derivative in self._cache:
            return self._cache[derivative]
        p, c = self.poles, self.amplitudes * self.poles if derivative else self.amplitudes
        weight = np.where(p.imag > 0, 2.0, np.where(p.imag == 0, 1.0, 0.0))
        order = np.argsort(weight == 0.0, axis=1, kind="stable")      # dropped modes last
        rows = np.arange(p.shape[0])[:, None]
        p, c, weight = p[rows, order], c[rows, order], weight[rows, order]
        h = int(max(1, (weight > 0).sum(axis=1).max())) if p.size else 0
        half = (np.where(weight[:, :h] > 0, p[:, :h], -1.0), c[:, :h] * weight[:, :h])
        self._cache[derivative] = half
        return half

    def _modal(self, t: np.ndarray, derivative: bool) -> np.ndarray:
        poles, amp = self._half(derivative)
        u = _uniform_prefix(t)            # times [0, u) are shared and uniformly spaced (u = 0: none)
        final = None if derivative else self.final_value[:, None]
        if u:
            # A step check's grid is uniform on [0, duration_s] (verification.checks.step), possibly
            # followed by a geometric tail (evaluated with exp below).
            # (the head is written straight into the output buffer; its block padding beyond u is
            # overwritten by the tail)
            out = _uniform_modal_sum(poles, amp, t[0, 0], t[0, 1] - t[0, 0], u, width=t.shape[1])
            if final is not None:
                out[:, :u] += final
            if u == t.shape[1]:
                return out
            out[:, u:] = 0.0
        else:
            out = np.zeros(t.shape)
        if u < t.shape[1]:
            rest = t[:, u:]
            if rest.shape[1] >= _SKIP_MIN_POINTS:
                # A mode whose bound |c_k| exp(Re p_k t) is below NEGLIGIBLE_MODE of the row's scale
                # |T(0)| + sum_k |c_k| at the first of these times (the bound only falls later for
                # Re p_k < 0) changes y there by less than that fraction: such (row, mode) pairs are
                # skipped (the fast modes on a step check's geometric tail, ~60 % of its exp calls).
                scale = np.abs(self.final_value) + np.abs(amp).sum(axis=1)
                with np.errstate(over="ignore", under="ignore", invalid="ignore"):
                    bound = np.abs(amp) * np.exp(poles.real * rest.min(axis=1)[:, None])
                    active = ~(bound < NEGLIGIBLE_MODE * scale[:, None])
            for k in range(poles.shape[1]):
                if rest.shape[1] >= _SKIP_MIN_POINTS:
                    # real poles (leakage, lags) in real arithmetic: Re(c exp(p t)) = Re c exp(p t)
                    real = poles[:, k].imag == 0.0
                    rows = np.flatnonzero(active[:, k] & ~real)
                    if rows.size:
                        out[rows, u:] += (amp[rows, k : k + 1] * np.exp(poles[rows, k : k + 1] * rest[rows])).real
                    rows = np.flatnonzero(active[:, k] & real)
                    if rows.size:
                        out[rows, u:] += amp[rows, k : k + 1].real * np.exp(poles[rows, k : k + 1].real * rest[rows])
                    continue
                p, c = poles[:, k : k + 1], amp[:, k : k + 1]
                out[:, u:] += (c * np.exp(p * rest)).real
            if final is not None:
                out[:, u:] += final          # after the modes (the order of the sums as on the head)
        return out

    def _expm_rows(self, t: np.ndarray, out: np.ndarray, derivative: bool) -> None:
        for i, (a, b, c, w0) in self.realisations.items():
            d = a.shape[0]
            m = np.zeros((d + 1, d + 1))
            m[:d, :d], m[:d, d] = a, b
            ti = t[i]
            steps = np.diff(ti)
            if ti.size > 8 and steps[0] > 0 and np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):
                # uniform times: exp(M (t0 + j dt)) = exp(M t0) exp(M dt)^j, one expm per factor
                # instead of one per time point
                e = np.empty((ti.size, d + 1, d + 1))
                e[0] = scipy.linalg.expm(m * (w0 * ti[0]))
                stepm = scipy.linalg.expm(m * (w0 * steps[0]))
                for j in range(1, ti.size):
                    e[j] = e[j - 1] @ stepm
            else:
                e = scipy.linalg.expm(m[None, :, :] * (w0 * ti)[:, None, None])
            out[i] = (w0 * e[:, :d, :d] @ b) @ c if derivative else e[:, :d, d] @ c

    def response(self, t) -> np.ndarray:
        """y(t), (n, m); ``t`` shared (m,) or per sample (n, m), seconds."""
        tt = self._times(t)
        out = self._modal(tt, derivative=False)
        self._expm_rows(tt, out, derivative=False)
        return out

    def derivative(self, t) -> np.ndarray:
        """dy/dt (the impulse response), (n, m), 1/s."""
        tt = self._times(t)
        out = self._modal(tt, derivative=True)
        self._expm_rows(tt, out, derivative=True)
        return out

    def envelope(self, t) -> np.ndarray:
        """Upper bound on |y(tau) - T(0)| for all tau >= t: sum_k |c_k| exp(Re p_k t), (n, m).

        For fallback rows (no reliable modes) an estimate: the largest |y - T(0)| sampled on
        [t, 4 t] (64 points), doubled.
        """
        tt = self._times(t)
        out = np.zeros(tt.shape)
        for k in range(self.poles.shape[1]):
            out += np.abs(self.amplitudes[:, k : k + 1]) * np.exp(self.poles[:, k : k + 1].real * tt)
        if self.realisations:
            rows = np.array(sorted(self.realisations))
            for j in range(tt.shape[1]):
                probe = tt[:, j : j + 1] * np.linspace(1.0, 4.0, 64)[None, :]
                sub = ModalStep(self.poles[rows], self.amplitudes[rows], self.final_value[rows],
                                self.fallback[rows], {r: self.realisations[i] for r, i in enumerate(rows)})
                dev = np.abs(sub.response(probe[rows]) - self.final_value[rows, None]).max(axis=1)
                out[rows, j] = 2.0 * dev
        return out


#: A mode contributing less than this fraction of |T(0)| + sum_k |c_k| to y (by its bound) on the
#: non-uniform part of a time grid is not evaluated there (see ``ModalStep._modal``).
NEGLIGIBLE_MODE = 1e-18
_SKIP_MIN_POINTS = 16      # the skip test costs more than it saves on short time rows


def _uniform_modal_sum(poles: np.ndarray, amp: np.ndarray, t0: float, dt: float, u: int,
                       width: int = 0) -> np.ndarray:
    """sum_k Re(c_k exp(p_k t_j)) on the uniform times t_j = t0 + j dt, j < u: columns [0, u) of a
    writable (n, max(u, width)) array (a view; columns from u on hold scratch values).

    Split j = a B + b (B ~ sqrt(u)): c_k exp(p_k t_j) = [c_k exp(p_k (t0 + a B dt))] [exp(p_k b dt)],
    so with U_ak = c_k exp(p_k (t0 + a B dt)) and V_kb = exp(p_k b dt) the response block is

        y[a, b] = sum_k Re(U_ak V_kb) = sum_k (Re U_ak Re V_kb + Im U_ak Im conj(V_kb)),

    one small real matrix product per sample (batched BLAS; the complex arrays are read as
    interleaved (re, im) floats) instead of one complex pass over the whole (n, u) grid per mode.
    U and V are running products over <= sqrt(u) ~ 32 factors (2 exp calls per mode instead of
    sqrt(u): complex exp costs ~20 complex multiplies), so every term is accurate to ~2 sqrt(u) eps
    relative to |c_k exp(p_k t_j)| (one running product along the whole grid: ~u eps).
    """
    n, h = poles.shape
    nb = max(1, int(np.ceil(np.sqrt(u))))
    na = -(-u // nb)
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        big = np.empty((na, n, h), dtype=complex)           # big[a] = c exp(p (t0 + a B dt))
        big[0] = amp * np.exp(poles * t0)
        step = np.exp(poles * (nb * dt))
        for a in range(1, na):
            np.multiply(big[a - 1], step, out=big[a])
        small = np.empty((nb, n, h), dtype=complex)         # small[b] = conj(exp(p b dt))
        small[0] = 1.0
        step = np.conj(np.exp(poles * dt))
        for b in range(1, nb):
            np.multiply(small[b - 1], step, out=small[b])
        left = big.view(float).transpose(1, 0, 2)           # (n, na, 2h): Re U, Im U interleaved
        right = small.view(float).transpose(1, 2, 0)        # (n, 2h, nb): Re V, -Im V interleaved
        buf = np.empty((n, max(na * nb, width)))
        np.matmul(left, right, out=buf[:, : na * nb].reshape(n, na, nb))    # (n, na, nb) blocks
    return buf[:, : max(u, width)]


def _uniform_prefix(t: np.ndarray) -> int:
    """Length of the leading run of times shared by all rows of ``t`` (n, m) and uniformly spaced
    (relative step tolerance 1e-9); 0 if that run has fewer than 3 points."""
    if t.shape[1] < 3 or not (t.strides[0] == 0 or np.all(t == t[0])):     # stride 0: one shared row
        return 0
    step = np.diff(t[0])
    if step[0] <= 0:
        return 0
    same = np.isclose(step, step[0], rtol=1e-9, atol=0.0)
    run = step.size if same.all() else int(np.argmin(same))      # number of equal leading steps
    return run + 1 if run >= 2 else 0


def _realisation(num_row: np.ndarray, den_row: np.ndarray, w0: float):
    """Scaled controllable canonical form of num/den in x = s / w0 (time tau = w0 t)."""
    d = den_row.size - 1
    q = den_row * w0 ** np.arange(d, -1, -1)
    lead = q[0]
    q = q / lead
    b = np.zeros(d + 1)
    b[d + 1 - num_row.size:] = num_row * w0 ** np.arange(num_row.size - 1, -1, -1) / lead
    a = np.zeros((d, d))
    a[0, :] = -q[1:]
    a[np.arange(1, d), np.arange(d - 1)] = 1.0
    bvec = np.zeros(d)
    bvec[0] = 1.0
    return a, bvec, b[1:], float(w0)


def modal_step(num, den) -> ModalStep:
    """Build the exact step response of every row of T = num/den (strictly proper, see ModalStep)."""
    num, den = _trim_leading(_as2d(num)), _trim_leading(_as2d(den))
    n = max(num.shape[0], den.shape[0])
    num = np.broadcast_to(num, (n, num.shape[1]))
    den = np.broadcast_to(den, (n, den.shape[1]))
    d = den.shape[1] - 1
    if num.shape[1] - 1 >= d:
        raise ValueError(f"modal_step needs a strictly proper T: numerator degree {num.shape[1] - 1} "
                         f">= denominator degree {d}")
    w0 = reference_frequency(den)
    poles = scaled_roots(den)
    x = poles / w0[:, None]
    lead = den[:, 0] * w0**d
    nq = num * (w0[:, None] ** np.arange(num.shape[1] - 1, -1, -1)[None, :]) / lead[:, None]
    dq = _scaled(den, w0)
    ddq = dq[:, :-1] * np.arange(d, 0, -1)[None, :]              # derivative of the monic q(x)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        residues = w0[:, None] * _polyval_rows(nq, x) / _polyval_rows(ddq, x)
        amplitudes = residues / poles
    final = num[:, -1] / den[:, -1]
    with np.errstate(invalid="ignore", over="ignore"):
        total = np.abs(amplitudes).sum(axis=1)
        y0 = final + amplitudes.sum(axis=1).real
        ok = (np.isfinite(total) & np.isfinite(final)
              & (total <= MODAL_AMPLIFICATION_LIMIT * np.maximum(np.abs(final), 1e-300))
              & (np.abs(y0) <= MODAL_Y0_TOLERANCE * np.maximum(np.abs(final), 1e-300)))
    fallback = ~ok
    amplitudes = np.where(fallback[:, None], 0.0, amplitudes)
    real = {int(i): _realisation(num[i], den[i], w0[i]) for i in np.flatnonzero(fallback)}
    return ModalStep(poles, amplitudes, final, fallback, real)


def step_response_batch(num, den, t) -> np.ndarray:
    """Exact unit-step response y (n, m) of every row of num/den at times ``t`` (s)."""
    return modal_step(num, den).response(t)


#: Samples per chunk in the frequency and time checks.  A (2000 x 2000) float array is 32 MB, so a
#: chunk's handful of temporaries stays in the low hundreds of MB (< 2 GB budget); larger chunks
#: amortise the per-call overhead of the vectorised refinement steps (measured: 2000 per chunk
#: ~25 % less CPU than 250).
CHUNK_SAMPLES = 2000


def evaluate_in_chunks(func, samples, chunk: int = CHUNK_SAMPLES):
    """Apply ``func(samples_chunk) -> Metric`` chunk by chunk and concatenate the Metrics."""
    from dlsq.verification.registry import Metric

    x = as_samples(samples) if np.asarray(samples).size else np.zeros((0, 3))
    if x.shape[0] == 0:      # nothing to evaluate (the loop algebra needs at least one row)
        return Metric(np.zeros(0), np.zeros(0, dtype=bool), (), None, {})
    if x.shape[0] <= chunk:
        return func(x)
    parts = [func(x[i : i + chunk]) for i in range(0, x.shape[0], chunk)]
    reasons = None
    if any(p.reasons is not None for p in parts):
        reasons = tuple(r for p in parts for r in (p.reasons or (None,) * p.values.size))
    at = None
    if all(p.at_rad_s is not None for p in parts):
        at = np.concatenate([p.at_rad_s for p in parts])
    extra = {k: np.concatenate([np.asarray(p.extra[k]) for p in parts]) for k in parts[0].extra}
    return Metric(np.concatenate([p.values for p in parts]), np.concatenate([p.valid for p in parts]),
                  reasons, at, extra)
