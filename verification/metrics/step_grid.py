"""The time grid of the step metrics (``step_metrics``): horizons, the dense modal evaluation on
groups of rows, the checked Illinois/bisection refinement of an extremum or a band exit.
"""
from __future__ import annotations

import numpy as np

from dlsq.verification.metrics.step_response import ModalStep


#: the overshoot horizon: E(t) <= PEAK_EPS |T(0)| beyond it
PEAK_EPS = 1e-9
#: grid step times the largest |p_k| of the live modes (rad)
GRID_STEP = 0.5
#: refuse to grid more than this many points for one row (that row is invalid, with the reason)
MAX_POINTS = 5_000_000
_ILLINOIS = 16      # Illinois iterations: from a grid interval to machine precision for a simple root


def _horizon(ms: ModalStep, eps: np.ndarray) -> np.ndarray:
    """max_k ln(h |c_k| / eps) / |Re p_k| per row (0 if none); fallback rows: 40 slowest time constants."""
    p, c = ms.poles, np.abs(ms.amplitudes)
    h = np.maximum((c > 0).sum(axis=1), 1)[:, None]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = np.log(h * c / eps[:, None]) / np.abs(p.real)
        t = np.where(np.isfinite(t) & (c > 0), np.maximum(t, 0.0), 0.0)
        fb = np.where(np.isfinite(p.real), 40.0 / np.abs(p.real), 0.0)
    return np.where(ms.fallback, fb.max(axis=1, initial=0.0), t.max(axis=1, initial=0.0))


def time_grid(ms: ModalStep, rows: np.ndarray, t_end: np.ndarray):
    """Dense per-row grids for ``rows``: (t (r, M), runs (r, h+2), steps (r, h)).

    Row i's grid is uniform on every segment [b_s, b_{s+1}] between consecutive mode lifetimes
    (clipped to t_end[row]) with ``runs[i, 1 + s]`` steps of ``steps[i, s]`` <= GRID_STEP / max|p|
    over the modes alive there, starts at 0, ends at t_end, and is padded with copies of t_end up to
    the common width M (``runs[i, 0]`` = 1 for the first point, ``runs[i, -1]`` the padding).
    """
    tau = ms.alive_until()[rows]                       # (r, h)
    mag = np.abs(ms.poles[rows])
    mag = np.where(np.isfinite(mag) & (tau > 0), mag, 0.0)
    order = np.argsort(tau, axis=1)
    ri = np.arange(rows.size)[:, None]
    tau_s, mag_s = tau[ri, order], mag[ri, order]
    te = t_end[rows][:, None]
    b = np.minimum(np.concatenate([np.zeros((rows.size, 1)), tau_s], axis=1), te)
    b[:, -1] = te[:, 0]                                # the last segment runs to the horizon
    omega = np.maximum.accumulate(mag_s[:, ::-1], axis=1)[:, ::-1]
    length = np.diff(b, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cnt = np.where(length > 0, np.ceil(length * omega / GRID_STEP), 0)
    cnt = np.where((length > 0) & (cnt < 1), 1, cnt).astype(np.int64)
    per_row = cnt.sum(axis=1) + 1
    m = int(per_row.max(initial=1))
    steps = length / np.maximum(cnt, 1)
    runs = np.concatenate([np.ones((rows.size, 1), dtype=np.int64), cnt, (m - per_row)[:, None]], axis=1)
    dt = np.repeat(np.concatenate([np.zeros((rows.size, 1)), steps, np.zeros((rows.size, 1))], axis=1).ravel(),
                   runs.ravel()).reshape(rows.size, m)
    t = np.cumsum(dt, axis=1)
    t[np.arange(rows.size), per_row - 1] = te[:, 0]
    t = np.where(np.arange(m)[None, :] >= per_row[:, None] - 1, te, t)
    return t, runs, steps


def _dense_eval(ms: ModalStep, rows: np.ndarray, t: np.ndarray, runs: np.ndarray, steps: np.ndarray):
    """y and dy/dt on the dense grid by running products exp(p t_j) = exp(p t_{j-1}) exp(p h_seg)
    (one exp per mode and segment; ~M eps relative); fallback rows by the matrix exponential."""
    p, c = ms.poles[rows], ms.amplitudes[rows]
    y = np.repeat(ms.final_value[rows][:, None], t.shape[1], axis=1)
    dy = np.zeros(t.shape)
    m = t.shape[1]
    buf, tmp = np.empty(t.shape), np.empty(t.shape)      # reused by every mode (no fresh arrays per term)
    for k in range(p.shape[1]):
        live = np.flatnonzero(c[:, k] != 0)
        if live.size == 0:
            continue
        pk, ck = p[live, k], c[live, k]
        full = live.size == rows.size
        b, w = buf[:live.size], tmp[:live.size]
        with np.errstate(under="ignore", over="ignore", invalid="ignore"):
            real = bool(np.all(pk.imag == 0))
            step = np.exp((pk.real if real else pk)[:, None] * steps[live])
            one = np.ones((live.size, 1), dtype=step.dtype)
            table = np.concatenate([one, step, one], axis=1)
            e = np.repeat(table.ravel(), (runs if full else runs[live]).ravel()).reshape(live.size, m)
            np.cumprod(e, axis=1, out=e)
            cd = ck * pk
            # y += Re(c e), dy += Re(c p e): the products, then the difference, then the sum
            for coef, acc in ((ck, y), (cd, dy)):
                np.multiply(coef.real[:, None], e.real if not real else e, out=b)
                if not real:
                    np.multiply(coef.imag[:, None], e.imag, out=w)
                    np.subtract(b, w, out=b)
                if full:
                    acc += b
                else:
                    acc[live] += b
    y[:, 0] = ms.direct[rows]
    fb = np.flatnonzero(ms.fallback[rows])
    own = m - runs[:, -1]                              # a row's own points; the rest pads with t_end
    for i in fb:
        k = int(own[i])
        rw = np.full(k, rows[i])
        y[i, :k] = ms.at(rw, t[i, :k])
        dy[i, :k] = ms.at(rw, t[i, :k], derivative=True)
        y[i, k:], dy[i, k:] = y[i, k - 1], dy[i, k - 1]
    return y, dy


#: points evaluated at once (rows of very different grid lengths are processed in groups)
GROUP_POINTS = 4_000_000


def _groups(ms: ModalStep, rows: np.ndarray, t_end: np.ndarray):
    """Split ``rows`` into groups of similar grid length with at most GROUP_POINTS dense points."""
    if rows.size == 0:
        return []
    tau = ms.alive_until()[rows]
    mag = np.where(np.isfinite(ms.poles[rows]) & (tau > 0), np.abs(ms.poles[rows]), 0.0)
    est = (np.minimum(tau, t_end[rows][:, None]) * mag / GRID_STEP).sum(axis=1) + 2 * tau.shape[1] + 2
    order = np.argsort(est)
    out, start = [], 0
    while start < order.size:
        stop = start + 1
        while stop < order.size and (stop - start + 1) * est[order[stop]] <= GROUP_POINTS:
            stop += 1
        out.append(np.sort(rows[order[start:stop]]))
        start = stop
    return out


#: a refined time is accepted when its bracket is at most this wide (relative), or no float is inside
_CONVERGED = 4e-16
#: bisection steps after Illinois (enough to finish any bracket of floats)
_MAX_BISECTIONS = 1100


def _sub(x, i):
    return x if i is None else x[i]


def _bisect_linear(func, lo, hi, flo, iters: int = _ILLINOIS):
    """A root of ``func`` in every bracket [lo, hi] (sign change, f(lo) = flo): Illinois-modified
    regula falsi (superlinear, the bracket is kept), then bisection of the brackets still wider
    than 4e-16 relative (checked: never an unconverged point), then the end with the smaller |f|.
    ``func(x, idx)``: f at x for the brackets ``idx`` (None: all of them)."""
    lo, hi, flo = np.array(lo, dtype=float), np.array(hi, dtype=float), np.array(flo, dtype=float)
    fhi = func(hi, None)
    side = np.zeros(lo.shape, dtype=int)
    for _ in range(iters):
        with np.errstate(divide="ignore", invalid="ignore"):
            x = hi - fhi * (hi - lo) / (fhi - flo)
        x = np.where(np.isfinite(x) & (x > lo) & (x < hi), x, 0.5 * (lo + hi))
        fx = func(x, None)
        left = np.sign(fx) == np.sign(flo)              # the root is in [x, hi]
        lo, flo = np.where(left, x, lo), np.where(left, fx, flo)
        hi, fhi = np.where(left, hi, x), np.where(left, fhi, fx)
        fhi = np.where(left & (side == 1), 0.5 * fhi, fhi)
        flo = np.where(~left & (side == -1), 0.5 * flo, flo)
        side = np.where(left, 1, -1)
    sl = np.sign(flo)
    for _ in range(_MAX_BISECTIONS):
        mid = 0.5 * (lo + hi)
        act = ~((hi - lo <= _CONVERGED * np.maximum(np.abs(lo), np.abs(hi))) | (mid <= lo) | (mid >= hi))
        if not act.any():
            break
        idx = np.flatnonzero(act)
        fm = func(mid[idx], idx)
        go = (np.sign(fm) == sl[idx]) | ~np.isfinite(fm)
        lo[idx] = np.where(go, mid[idx], lo[idx])
        flo[idx] = np.where(go, fm, flo[idx])
        hi[idx] = np.where(go, hi[idx], mid[idx])
        fhi[idx] = np.where(go, fhi[idx], fm)
    return np.where(np.abs(flo) <= np.abs(fhi), lo, hi)


def _best_per_row(r, v, n):
    """(max v per row, index into v) with -inf / -1 where a row has none."""
    order = np.lexsort((-v, r))
    f = np.ones(order.size, dtype=bool)
    f[1:] = r[order][1:] != r[order][:-1]
    o = order[f]
    best = np.full(n, -np.inf)
    idx = np.full(n, -1)
    best[r[o]] = v[o]
    idx[r[o]] = o
    return best, idx




def _grid_points(ms: ModalStep, rows: np.ndarray, t_end: np.ndarray) -> np.ndarray:
    """Number of grid points :func:`time_grid` would give each of ``rows``."""
    if rows.size == 0:
        return np.zeros(0, dtype=np.int64)
    tau = ms.alive_until()[rows]
    mag = np.where(np.isfinite(ms.poles[rows]) & (tau > 0), np.abs(ms.poles[rows]), 0.0)
    order = np.argsort(tau, axis=1)
    ri = np.arange(rows.size)[:, None]
    tau_s, mag_s = tau[ri, order], mag[ri, order]
    te = t_end[rows][:, None]
    b = np.minimum(np.concatenate([np.zeros((rows.size, 1)), tau_s], axis=1), te)
    b[:, -1] = te[:, 0]
    omega = np.maximum.accumulate(mag_s[:, ::-1], axis=1)[:, ::-1]
    length = np.diff(b, axis=1)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        cnt = np.where(length > 0, np.ceil(length * omega / GRID_STEP), 0)
    cnt = np.where((length > 0) & (cnt < 1), 1, cnt)
    total = cnt.sum(axis=1) + 1
    return np.where(np.isfinite(total), np.minimum(total, 2.0 ** 62), 2.0 ** 62).astype(np.int64)
