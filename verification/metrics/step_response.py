"""Exact unit-step responses of batches of proper T(s) = num(s)/den(s), evaluated anywhere.

Modal (partial-fraction) form, exact for distinct poles p_k with residues r_k = R(p_k)/den'(p_k)
of the strictly proper part R/den = T - d (d = the feedthrough of a biproper T, else 0):

    y(t) = T(0) + sum_k c_k exp(p_k t),   c_k = r_k / p_k,    dy/dt = sum_k r_k exp(p_k t)   (t > 0),

so y(0) = d.  Rows whose partial fractions are ill conditioned (nearly repeated poles: the
amplitudes exceed the response scale by more than ``MODAL_AMPLIFICATION_LIMIT``, or they do not
reproduce y_R(0) = 0 to ``MODAL_Y0_TOLERANCE``) are evaluated instead from a scaled
controllable-canonical realisation and the matrix exponential of [[A, B], [0, 0]]
(``scipy.linalg.expm``), also exact; ``fallback`` marks them.

Evaluation is on flat lists of (row, time) points (:meth:`ModalStep.at`), so every row can have
its own time grid (``verification.metrics.step_metrics``).  Conjugate pairs are summed as one mode
with doubled amplitude, real poles in real arithmetic, and a mode whose bound |c_k| exp(Re p_k t)
is below ``NEGLIGIBLE_MODE`` of |T(0)| at a point is skipped there (``alive``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlsq.verification.metrics.polynomials import as_rows, degrees, pad_pair
from dlsq.verification.metrics.roots import reference_frequency, roots_rows

__all__ = ["ModalStep", "modal_step", "step_response_batch", "MODAL_AMPLIFICATION_LIMIT",
           "MODAL_Y0_TOLERANCE", "NEGLIGIBLE_MODE"]

#: partial fractions are used only if sum_k |c_k| <= this times the response scale max(|T(0)|, |d|)
MODAL_AMPLIFICATION_LIMIT = 1e4
#: ... and if they reproduce y_R(0) = 0 to this fraction of the scale
MODAL_Y0_TOLERANCE = 1e-9
#: a mode bounded by less than this fraction of |T(0)| (times its bound) at a time is skipped there
NEGLIGIBLE_MODE = 1e-13
#: points per block of :meth:`ModalStep.at` (a block holds points x modes complex terms)
_AT_POINTS = 32768


def _polyval_rows(coefs: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Row-wise Horner: coefs (n, k), points x (n, d) -> (n, d)."""
    out = np.zeros(x.shape, dtype=complex)
    for j in range(coefs.shape[1]):
        out = out * x + coefs[:, j : j + 1]
    return out


@dataclass(frozen=True)
class ModalStep:
    """Exact unit-step responses of a batch (module docstring).  All arrays have n rows."""

    poles: np.ndarray          # (n, h) complex: modes with Im p >= 0 (NaN padding), rad/s
    amplitudes: np.ndarray     # (n, h) complex c_k (pairs doubled); 0 for padding / fallback rows
    final_value: np.ndarray    # (n,) T(0)
    direct: np.ndarray         # (n,) d = y(0) (feedthrough of a biproper T)
    fallback: np.ndarray       # (n,) bool
    realisations: dict         # row -> (A, B, C, w0): scaled realisation of R/den, fallback rows only
    all_poles: np.ndarray      # (n, d) complex, every pole (NaN padding)

    def __len__(self) -> int:
        return self.final_value.shape[0]

    @property
    def scale(self) -> np.ndarray:
        """max(|T(0)|, |d|): the response scale of the tolerances."""
        return np.maximum(np.abs(self.final_value), np.abs(self.direct))

    def alive_until(self, fraction=NEGLIGIBLE_MODE) -> np.ndarray:
        """(n, h): time after which mode k's bound |c_k| exp(Re p_k t) < fraction * scale (s).
        Fallback rows (no amplitudes): 30 time constants of each pole."""
        p, c = self.poles, np.abs(self.amplitudes)
        sc = np.maximum(self.scale, 1e-300)[:, None]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            tau = np.log(c / (fraction * sc)) / np.abs(p.real)
            tau = np.where(np.isfinite(tau), np.maximum(tau, 0.0), 0.0)
            fb = np.where(np.isfinite(p.real) & (p.real < 0), 30.0 / np.abs(p.real), 0.0)
        return np.where(self.fallback[:, None], fb, tau)

    def bound(self, rows, t, order: int = 0) -> np.ndarray:
        """sum_k |c_k| |p_k|^order exp(Re p_k t) at points (rows, t): bounds |y - T(0)| (order 0) and
        |d^order y / dt^order| for all later times."""
        p, c = self.poles[rows], np.abs(self.amplitudes[rows])
        with np.errstate(invalid="ignore", over="ignore", under="ignore"):
            term = c * np.abs(p) ** order * np.exp(p.real * np.asarray(t, dtype=float)[:, None])
        return np.nansum(term, axis=1)

    def at(self, rows, t, *, derivative: bool = False, tau=None) -> np.ndarray:
        """y (or dy/dt) at the points (rows (m,), t (m,) s); ``tau`` (n, h) from :meth:`alive_until`
        skips modes negligible at a point."""
        rows = np.asarray(rows, dtype=int)
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape) if derivative else np.array(self.final_value[rows], dtype=float)
        for a in range(0, t.size, _AT_POINTS):
            self._add_modes(out[a:a + _AT_POINTS], rows[a:a + _AT_POINTS], t[a:a + _AT_POINTS], derivative,
                            None if tau is None else tau)
        if not derivative:
            out[t == 0] = self.direct[rows[t == 0]]
        fb = self.fallback[rows]
        if fb.any():
            out[fb] = self._expm_points(rows[fb], t[fb], derivative)
        return out

    def _add_modes(self, out, rows, t, derivative, tau):
        """out += sum_k Re(c_k exp(p_k t)) (c_k p_k for dy/dt), mode by mode in column order, over
        all points at once: a (points x modes) block instead of one pass per mode.  A real mode's
        term is c_k exp(p_k t) in real arithmetic; a skipped term (padding, negligible) adds 0."""
        p, c = self.poles[rows], self.amplitudes[rows]
        live = c != 0
        if tau is not None:
            live &= t[:, None] < tau[rows]
        if not live.any():
            return
        if derivative:
            c = c * p
        real = p.imag == 0
        with np.errstate(under="ignore", over="ignore", invalid="ignore"):
            term = np.where(real, c.real * np.exp(p.real * t[:, None]), 0.0)
            cz = live & ~real
            if cz.any():
                term[cz] = (c[cz] * np.exp(p[cz] * np.broadcast_to(t[:, None], p.shape)[cz])).real
        term[~live] = 0.0
        for k in range(term.shape[1]):      # the modes added in order, as one mode at a time would
            out += term[:, k]

    def points(self, rows, *, derivative: bool = False) -> "PointEvaluator":
        """``f(t, idx=None)`` = :meth:`at` (rows[idx], t) with the rows' modes gathered once: the
        refinements evaluate the same rows at new times many times."""
        return PointEvaluator(self, np.asarray(rows, dtype=int), derivative)

    def _expm_points(self, rows, t, derivative):
        import scipy.linalg      # here, not at import: only fallback rows need it (~0.2 s of every CLI start)

        out = np.empty(t.shape)
        for r in np.unique(rows):
            a, b, c, w0 = self.realisations[int(r)]
            d = a.shape[0]
            m = np.zeros((d + 1, d + 1))
            m[:d, :d], m[:d, d] = a, b
            sel = np.flatnonzero(rows == r)
            e = scipy.linalg.expm(m[None, :, :] * (w0 * t[sel])[:, None, None])
            if derivative:
                out[sel] = w0 * ((e[:, :d, :d] @ b) @ c)
            else:
                out[sel] = e[:, :d, d] @ c + self.direct[r]
                out[sel[t[sel] == 0]] = self.direct[r]
        return out

    # shared-grid conveniences ------------------------------------------------------------------
    def _grid(self, t):
        t = np.asarray(t, dtype=float)
        tt = np.broadcast_to(t[None, :] if t.ndim == 1 else t, (len(self), t.shape[-1]))
        rows = np.repeat(np.arange(len(self)), tt.shape[1])
        return rows, tt.reshape(-1), tt.shape

    def response(self, t) -> np.ndarray:
        """y(t), (n, m); ``t`` shared (m,) or per row (n, m), seconds."""
        if np.ndim(t) == 1:
            return self._shared_grid(np.asarray(t, dtype=float), False)
        rows, tf, shape = self._grid(t)
        return self.at(rows, tf).reshape(shape)

    def derivative(self, t) -> np.ndarray:
        """dy/dt (the impulse response for t > 0), (n, m), 1/s."""
        if np.ndim(t) == 1:
            return self._shared_grid(np.asarray(t, dtype=float), True)
        rows, tf, shape = self._grid(t)
        return self.at(rows, tf, derivative=True).reshape(shape)

    def _shared_grid(self, t: np.ndarray, derivative: bool) -> np.ndarray:
        """:meth:`at` on every row at the shared times ``t``, mode by mode on (rows x times) blocks
        with the same arithmetic as :meth:`at` (the same values), without its flat point lists."""
        n, m = len(self), t.size
        out = np.zeros((n, m)) if derivative else np.repeat(np.asarray(self.final_value, float)[:, None], m, axis=1)
        block = max(1, _AT_POINTS * 8 // max(m, 1))
        with np.errstate(under="ignore", over="ignore", invalid="ignore"):
            for a in range(0, n, block):
                sl = slice(a, min(a + block, n))
                o = out[sl]
                for k in range(self.poles.shape[1]):
                    p, c = self.poles[sl, k], self.amplitudes[sl, k]
                    if derivative:
                        c = c * p
                    live = c != 0
                    r = np.flatnonzero(live & (p.imag == 0))
                    z = np.flatnonzero(live & (p.imag != 0))
                    if r.size:
                        o[r] += c[r].real[:, None] * np.exp(p[r].real[:, None] * t[None, :])
                    if z.size:
                        o[z] += (c[z][:, None] * np.exp(p[z][:, None] * t[None, :])).real
        if not derivative:
            out[:, t == 0] = self.direct[:, None]
        for r in np.flatnonzero(self.fallback):
            out[r] = self.at(np.full(m, r), t, derivative=derivative)
        return out

    def envelope(self, t) -> np.ndarray:
        """Upper bound on |y(tau) - T(0)| for all tau >= t: sum_k |c_k| exp(Re p_k t), (n, m).
        (Fallback rows: no modal bound; +inf.)"""
        rows, tf, shape = self._grid(t)
        out = self.bound(rows, tf).reshape(shape)
        out[self.fallback] = np.inf
        return out


class PointEvaluator:
    """:meth:`ModalStep.at` on fixed rows (one time per row) at changing times: the same values,
    the per-row mode data (poles, amplitudes, which modes live, which are real) gathered once."""

    def __init__(self, ms: ModalStep, rows: np.ndarray, derivative: bool):
        self.ms, self.rows, self.derivative = ms, rows, derivative
        p, c = ms.poles[rows], ms.amplitudes[rows]
        self.live = c != 0
        self.p, self.c = p, (c * p if derivative else c)
        self.real = p.imag == 0
        self.cplx = self.live & ~self.real
        self.base = None if derivative else np.asarray(ms.final_value[rows], dtype=float)
        self.fallback = ms.fallback[rows]

    def __call__(self, t, idx=None) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        sel = (lambda a: a) if idx is None else (lambda a: a[idx])
        p, c, live, real, cz = sel(self.p), sel(self.c), sel(self.live), sel(self.real), sel(self.cplx)
        out = np.zeros(t.shape) if self.derivative else np.array(sel(self.base), dtype=float)
        if live.any():
            with np.errstate(under="ignore", over="ignore", invalid="ignore"):
                term = np.where(real, c.real * np.exp(p.real * t[:, None]), 0.0)
                if cz.any():
                    term[cz] = (c[cz] * np.exp(p[cz] * np.broadcast_to(t[:, None], p.shape)[cz])).real
            term[~live] = 0.0
            for k in range(term.shape[1]):
                out += term[:, k]
        rows = sel(self.rows)
        if not self.derivative:
            out[t == 0] = self.ms.direct[rows[t == 0]]
        fb = sel(self.fallback)
        if fb.any():
            out[fb] = self.ms._expm_points(rows[fb], t[fb], self.derivative)
        return out


def _realisation(num_row: np.ndarray, den_row: np.ndarray, w0: float):
    """Scaled controllable canonical form of num/den (strictly proper) in x = s / w0 (tau = w0 t)."""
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


def modal_step(num, den, poles=None) -> ModalStep:
    """The exact step response of every row of T = num/den (proper: deg num <= deg den).

    Rows may carry leading zeros; they are grouped by the degree of den.  ``poles`` (n, >= d):
    the roots of den if already known (NaN padding), else computed here.
    """
    num, den = pad_pair(as_rows(num), as_rows(den))
    n, k = den.shape
    dd, dn = degrees(den), degrees(num)
    if np.any(dd < 0):
        raise ValueError("modal_step: a denominator row is zero")
    if np.any(dn > dd):
        raise ValueError(f"modal_step needs a proper T: numerator degree {int(dn.max())} > denominator "
                         f"degree {int(dd[np.argmax(dn > dd)])}")
    dmax = int(dd.max())
    if poles is None:
        all_poles = roots_rows(den)[:, :dmax] if dmax else np.zeros((n, 0), dtype=complex)
    else:                                   # known roots, NaN padding moved last
        pr = np.asarray(poles, dtype=complex)
        o = np.argsort(np.isnan(pr.real), axis=1, kind="stable")
        all_poles = pr[np.arange(n)[:, None], o][:, :dmax]
    amps = np.zeros((n, dmax), dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        final = num[:, -1] / den[:, -1] if n else np.zeros(0)
    lead = den[np.arange(n), k - 1 - dd]
    direct = np.where(dn == dd, num[np.arange(n), k - 1 - dd] / lead, 0.0)
    rem = num - direct[:, None] * den                      # R = num - d den: strictly proper
    fallback = np.zeros(n, dtype=bool)
    realisations = {}
    for d in np.unique(dd):
        rows = np.flatnonzero(dd == d)
        if d == 0:
            continue
        dq, rq = den[rows, k - 1 - d:], rem[rows, k - d:]
        w0 = reference_frequency(dq)
        poles = all_poles[rows, :d]
        x = poles / w0[:, None]
        ld = dq[:, 0] * w0 ** d
        nq = rq * (w0[:, None] ** np.arange(d - 1, -1, -1)[None, :]) / ld[:, None]
        mq = dq * (w0[:, None] ** np.arange(d, -1, -1)[None, :]) / ld[:, None]
        dmq = mq[:, :-1] * np.arange(d, 0, -1)[None, :]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            res = w0[:, None] * _polyval_rows(nq, x) / _polyval_rows(dmq, x)
            c = res / poles
            total = np.abs(c).sum(axis=1)
            sc = np.maximum(np.maximum(np.abs(final[rows]), np.abs(direct[rows])), 1e-300)
            y0 = final[rows] - direct[rows] + c.sum(axis=1).real
            ok = (np.isfinite(total) & np.isfinite(final[rows]) & (total <= MODAL_AMPLIFICATION_LIMIT * sc)
                  & (np.abs(y0) <= MODAL_Y0_TOLERANCE * sc))
        amps[rows, :d] = np.where(ok[:, None], c, 0.0)
        for j in np.flatnonzero(~ok):
            i = int(rows[j])
            fallback[i] = True
            realisations[i] = _realisation(rq[j], dq[j], float(w0[j]))
    # one mode per conjugate pair (Im p >= 0, amplitude doubled), padding last
    p = all_poles
    weight = np.where(np.isnan(p.real), 0.0, np.where(p.imag > 0, 2.0, np.where(p.imag == 0, 1.0, 0.0)))
    order = np.argsort(weight == 0.0, axis=1, kind="stable")
    r = np.arange(n)[:, None]
    p, c, weight = p[r, order], amps[r, order], weight[r, order]
    h = int(max(1, (weight > 0).sum(axis=1).max())) if p.size else 0
    half_p = np.where(weight[:, :h] > 0, p[:, :h], np.nan)
    half_c = np.where(weight[:, :h] > 0, c[:, :h] * weight[:, :h], 0.0)
    return ModalStep(half_p, half_c, final, direct, fallback, realisations, all_poles)


def step_response_batch(num, den, t) -> np.ndarray:
    """Exact unit-step response y (n, m) of every row of num/den at times ``t`` (s)."""
    return modal_step(num, den).response(t)
