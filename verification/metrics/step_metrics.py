"""Exact overshoot and settling time of unit-step responses, on time grids set by each loop's modes.

Horizon.  With y(t) = T(0) + sum_k c_k exp(p_k t) (``verification.metrics.step_response``),
|y(t) - T(0)| <= E(t) = sum_k |c_k| exp(Re p_k t) for every later time, and E(t) <= eps as soon as
t >= max_k ln(h |c_k| / eps) / |Re p_k| (h modes).  That time is the horizon: eps = ``PEAK_EPS``
|T(0)| for the overshoot (a later excursion changes it by less than 1e-7 %), eps = the settling band
for the settling time (the response cannot leave the band again).

Grid.  Mode k matters until its bound |c_k| exp(Re p_k t) falls below ``NEGLIGIBLE_MODE`` |T(0)|
(``ModalStep.alive_until``); between consecutive such times the grid is uniform with step
``GRID_STEP`` / max|p_k| over the modes still alive (about 12.6 points per period of the fastest live
oscillation, per time constant of the fastest live real mode), so the step grows as fast modes die.

Extrema and exits.  Every sign change of dy/dt between grid points brackets an extremum; one whose
certified upper bound y(a) + h y'(a)+ + h^2/2 sum_k |c_k||p_k|^2 exp(Re p_k a) can exceed the best
value (overshoot) or the band (settling) is refined by bisection on dy/dt to ~1e-15 of its bracket.
The settling time is the last time |y - T(0)| exceeds the band: the latest grid point or refined
extremum outside it, then the root of |y - T(0)| - band up to the next grid point, by bisection.

A row whose grid would exceed ``MAX_POINTS`` is not evaluated: it is returned in ``refused`` with
the reason (the API marks it invalid); the other rows are unaffected.
"""
from __future__ import annotations

import numpy as np

from dlsq.verification.metrics.step_grid import (GRID_STEP, MAX_POINTS, PEAK_EPS, _best_per_row, _bisect_linear,
                                                _dense_eval, _grid_points, _groups, _horizon, _sub, time_grid)
from dlsq.verification.metrics.step_response import ModalStep

__all__ = ["overshoot", "settling_time", "time_grid", "PEAK_EPS", "GRID_STEP", "MAX_POINTS"]

#: |dy/dt(0)| below this fraction of sum_k |c_k p_k| is rounding of an exact zero (relative degree >= 2)
START_SLOPE_ZERO = 1e-9


def _start_slope(ms: ModalStep, rows: np.ndarray, s: np.ndarray, dz0: np.ndarray) -> np.ndarray:
    """s dy/dt at t = 0 for the sign test of the local maxima: where the computed slope is rounding
    of an exact zero (T of relative degree r >= 2: y' (0) = ... = y^(r-1)(0) = 0), the sign of the
    first derivative y^(m)(0) = Re sum_k c_k p_k^m that is not (the direction y leaves y(0) in),
    so a maximum between t = 0 and the first grid point is bracketed whatever the rounding's sign."""
    p, c = ms.poles[rows], ms.amplitudes[rows]
    live = c != 0
    p, c = np.where(live, p, 0.0), np.where(live, c, 0.0)
    out = dz0.copy()
    todo = np.abs(dz0) <= START_SLOPE_ZERO * np.sum(np.abs(c * p), axis=1)
    todo &= live.any(axis=1)
    pk = p.copy()
    for _ in range(2 * p.shape[1]):          # pairs are one mode: the relative degree is <= 2 modes
        if not todo.any():
            break
        with np.errstate(over="ignore", invalid="ignore"):        # p^m of fast poles may overflow: not found
            pk = pk * p
            v = np.sum(c * pk, axis=1).real
            found = todo & (np.abs(v) > START_SLOPE_ZERO * np.sum(np.abs(c * pk), axis=1))
        out[found] = s[found] * np.sign(v[found]) * np.finfo(float).tiny
        todo &= ~found
    return out


def _overshoot_rows(ms: ModalStep, rows: np.ndarray, *, reference: str = "final_value", horizon=None):
    """100 (sup_t s y - |T(0)|) / |T(0)| (%), s = sign T(0) (sup over t >= 0 including t -> inf);
    ``reference="command"``: 100 (sup_t y - 1), sup y over t >= 0 including the limit T(0) (s = +1:
    the command's direction, whatever the sign of T(0)).  ``at`` and ``peak`` describe that same
    supremum (peak = sup s y times s; at = NaN when the supremum is the limit).  Rows ``rows`` only;
    (value, at, peak) arrays (n,)."""
    n = len(ms)
    value, at, peak = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    if rows.size == 0:
        return value, at, peak
    final = ms.final_value[rows]
    # the direction the peak is measured in: that of T(0) (final_value), or the command's (+1)
    s = np.sign(final) if reference != "command" else np.ones(rows.size)
    fa = s * final                                     # the floor: the limit t -> inf in that direction
    t_end = np.zeros(n)
    t_end[rows] = (_horizon(ms, PEAK_EPS * np.abs(ms.final_value)) if horizon is None else horizon)[rows]
    t, runs, steps = time_grid(ms, rows, t_end)
    y, dy = _dense_eval(ms, rows, t, runs, steps)
    z, dz = s[:, None] * y, s[:, None] * dy
    dz[:, 0] = _start_slope(ms, rows, s, dz[:, 0])
    jg = np.argmax(z, axis=1)
    ri = np.arange(rows.size)
    best = np.maximum(z[ri, jg], fa)
    best_t = np.where(z[ri, jg] > fa, t[ri, jg], np.nan)
    a, j = np.nonzero((dz[:, :-1] > 0) & (dz[:, 1:] <= 0))      # local maxima between grid points
    if a.size:
        ta, hstep = t[a, j], t[a, j + 1] - t[a, j]
        bound = z[a, j] + hstep * dz[a, j] + 0.5 * hstep ** 2 * ms.bound(rows[a], ta, order=2)
        keep = ~(bound <= best[a])
        a, j = a[keep], j[keep]
    if a.size:
        ra = rows[a]
        dya = ms.points(ra, derivative=True)
        tp = _bisect_linear(lambda tt, i: _sub(s[a], i) * dya(tt, i), t[a, j], t[a, j + 1], dz[a, j])
        zp = s[a] * ms.at(ra, tp)
        bz, bi = _best_per_row(a, zp, rows.size)
        up = bz > best
        best = np.where(up, bz, best)
        best_t = np.where(up, tp[np.maximum(bi, 0)] if bi.size else best_t, best_t)
    if reference == "command":
        value[rows] = 100.0 * (best - 1.0)
    else:
        value[rows] = 100.0 * (best - fa) / fa
    at[rows] = best_t
    peak[rows] = s * best
    return value, at, peak


def _settling_rows(ms: ModalStep, rows: np.ndarray, *, band_fraction=0.02, horizon=None):
    """Last time |y(t) - T(0)| > band_fraction |T(0)| (s), 0 if never; rows ``rows`` only.
    ``band_fraction``: one value, or one per loop (n,)."""
    n = len(ms)
    value = np.full(n, np.nan)
    if rows.size == 0:
        return value
    bf = np.broadcast_to(np.asarray(band_fraction, dtype=float), (n,))
    final = ms.final_value[rows]
    band = bf[rows] * np.abs(final)
    t_end = np.zeros(n)
    t_end[rows] = (_horizon(ms, np.where(bf > 0, bf * np.abs(ms.final_value), 1.0))
                   if horizon is None else horizon)[rows]
    t, runs, steps = time_grid(ms, rows, t_end)
    y, dy = _dense_eval(ms, rows, t, runs, steps)
    g = np.abs(y - final[:, None]) - band[:, None]
    outside = g > 0
    m = t.shape[1]
    last = np.where(outside.any(axis=1), m - 1 - np.argmax(outside[:, ::-1], axis=1), -1)
    ri = np.arange(rows.size)
    out_t = np.where(last >= 0, t[ri, np.maximum(last, 0)], np.nan)
    a, j = np.nonzero(np.sign(dy[:, :-1]) * np.sign(dy[:, 1:]) < 0)      # extrema between grid points
    keep = j >= last[a]                                                    # ... after the last grid exit
    a, j = a[keep], j[keep]
    if a.size:
        hstep = t[a, j + 1] - t[a, j]
        bound = (np.abs(y[a, j] - final[a]) + hstep * np.abs(dy[a, j])
                 + 0.5 * hstep ** 2 * ms.bound(rows[a], t[a, j], order=2))
        keep = ~(bound <= band[a])
        a, j = a[keep], j[keep]
    jn = np.where(last >= 0, np.minimum(last + 1, m - 1), 0)               # next grid point
    if a.size:
        ra = rows[a]
        te = _bisect_linear(ms.points(ra, derivative=True), t[a, j], t[a, j + 1], dy[a, j])
        ge = np.abs(ms.at(ra, te) - final[a]) - band[a]
        o = ge > 0
        if o.any():
            bt, bi = _best_per_row(a[o], te[o], rows.size)
            later = np.isfinite(bt) & ~(bt <= out_t)
            out_t = np.where(later, bt, out_t)
            jn = np.where(later, j[o][np.maximum(bi, 0)] + 1, jn)
    value[rows] = 0.0
    sel = np.flatnonzero(np.isfinite(out_t))
    if sel.size:
        lo, hi = out_t[sel], t[sel, jn[sel]]
        rs = rows[sel]
        glo = np.abs(ms.at(rs, lo) - final[sel]) - band[sel]
        fs, bs = final[sel], band[sel]
        ys = ms.points(rs)
        value[rows[sel]] = _bisect_linear(lambda tt, i: np.abs(ys(tt, i) - _sub(fs, i)) - _sub(bs, i), lo, hi, glo)
    return value


def _split_refused(ms: ModalStep, rows: np.ndarray, t_end: np.ndarray):
    """(rows that fit MAX_POINTS, {row: reason} for those that do not)."""
    rows = np.asarray(rows, dtype=int)
    pts = _grid_points(ms, rows, t_end)
    bad = pts > MAX_POINTS
    refused = {}
    for i in np.flatnonzero(bad):
        r = int(rows[i])
        p = ms.poles[r]
        p = p[np.isfinite(p)]
        slow, fast = float(np.min(np.abs(p.real))), float(np.max(np.abs(p)))
        refused[r] = (f"step response needs {int(pts[i]):,} grid points (> {MAX_POINTS:,}): its modes span "
                      f"too many time scales (slowest decay {slow:.3g} 1/s, fastest mode {fast:.3g} rad/s)")
    return rows[~bad], refused


def _single_tail(ms: ModalStep, rows: np.ndarray):
    """For rows whose grid is too long: (rows that have one slow mode outliving all others with a
    grid up to its predecessors' lifetime within MAX_POINTS, that time t1 (n,), the mode's column)."""
    n = len(ms)
    t1 = np.zeros(n)
    col = np.full(n, -1)
    ok = []
    for r in rows:
        r = int(r)
        if ms.fallback[r]:
            continue
        tau = ms.alive_until()[r]
        live = np.flatnonzero(np.isfinite(ms.poles[r]) & (np.abs(ms.amplitudes[r]) > 0))
        if live.size == 0:
            continue
        k = int(live[np.argmax(tau[live])])
        others = tau[live[live != k]]
        t1[r] = float(others.max()) if others.size else 0.0
        if t1[r] >= tau[k]:
            continue
        if _grid_points(ms, np.array([r]), t1)[0] > MAX_POINTS:
            continue
        col[r] = k
        ok.append(r)
    return np.array(ok, dtype=int), t1, col


def _mode_angles(ms: ModalStep, r: int, k: int):
    p, c = ms.poles[r, k], ms.amplitudes[r, k]
    return p, c, float(np.angle(p)), float(np.angle(c))


def _tail_overshoot(ms: ModalStep, r: int, t1: float, k: int, s: float) -> tuple[float, float]:
    """sup over t >= t1 of s y(t) (and where) when only mode k is alive after t1 (the others below
    NEGLIGIBLE_MODE of |T(0)|): y - T(0) = Re(c e^(pt)) has its extrema at t_j = (pi/2 - arg p -
    arg c + j pi)/omega with excursions |c| (omega/|p|) e^(Re p t_j), decreasing: the sup is at t1
    or at one of the first two extrema after it."""
    p, c, th, ga = _mode_angles(ms, r, k)
    cand = [t1]
    if p.imag > 0:
        j0 = np.ceil((p.imag * t1 + ga + th - np.pi / 2) / np.pi)
        cand += [(np.pi / 2 - th - ga + j * np.pi) / p.imag for j in (j0, j0 + 1)]
    t = np.array([x for x in cand if x >= t1])
    z = s * ms.at(np.full(t.size, r), t)
    i = int(np.argmax(z))
    return float(z[i]), float(t[i])


def _tail_exit(ms: ModalStep, r: int, t1: float, k: int, band: float) -> float:
    """The last time after t1 that |y - T(0)| > band when only mode k is alive there; NaN if none."""
    p, c, th, ga = _mode_angles(ms, r, k)
    final = ms.final_value[r]

    def g(tt, idx=None):
        return np.abs(ms.at(np.full(np.size(tt), r), np.atleast_1d(tt)) - final) - band

    if p.imag <= 0:                                    # a real mode: |c| e^(p t) = band, if after t1
        with np.errstate(divide="ignore"):
            te = np.log(np.abs(c) / band) / abs(p.real)
        if not np.isfinite(te) or te <= t1:
            return np.nan
        lo, hi = np.array([t1]), np.array([2.0 * te + 1.0 / abs(p.real)])
    else:
        w = p.imag
        with np.errstate(divide="ignore"):
            t_star = np.log(np.abs(c) * w / (np.abs(p) * band)) / abs(p.real)
        if not np.isfinite(t_star):
            return np.nan
        big_k = np.floor((w * t_star + ga + th - np.pi / 2) / np.pi)
        t_k = (np.pi / 2 - th - ga + big_k * np.pi) / w        # the last extremum outside the band
        t_zero = (np.pi / 2 - ga + big_k * np.pi) / w          # the zero of y - T(0) after it
        if t_zero <= t1:
            return np.nan
        lo, hi = np.array([max(t_k, t1)]), np.array([t_zero])
    glo = g(lo)
    if not glo[0] > 0:
        return np.nan
    ghi = g(hi)
    if not ghi[0] <= 0:
        return np.nan
    return float(_bisect_linear(g, lo, hi, glo)[0])


def overshoot(ms: ModalStep, rows: np.ndarray, *, reference: str = "final_value"):
    """Overshoot of the rows ``rows`` (see :func:`_overshoot_rows`): (value, at, peak, refused) with
    arrays (n,) and ``refused`` {row: reason} for rows whose grid would exceed MAX_POINTS (NaN) --
    except rows where one slow mode outlives all others: they are gridded up to the others'
    lifetime and the single-mode tail is solved in closed form (:func:`_tail_overshoot`)."""
    n = len(ms)
    value, at, peak = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    t_end = _horizon(ms, PEAK_EPS * np.abs(ms.final_value))
    rows, refused = _split_refused(ms, rows, t_end)
    for g in _groups(ms, rows, t_end):
        v, a, p = _overshoot_rows(ms, g, reference=reference)
        value[g], at[g], peak[g] = v[g], a[g], p[g]
    tail, t1, col = _single_tail(ms, np.array(sorted(refused), dtype=int))
    for r in tail:
        v, a, p = _overshoot_rows(ms, np.array([r]), reference=reference, horizon=t1)
        final = ms.final_value[r]
        s = np.sign(final) if reference != "command" else 1.0
        best, best_t = s * p[r], a[r]
        zt, tt = _tail_overshoot(ms, int(r), float(t1[r]), int(col[r]), s)
        if zt > best:
            best, best_t = zt, tt
        value[r] = 100.0 * (best - 1.0) if reference == "command" else 100.0 * (best - s * final) / (s * final)
        at[r], peak[r] = best_t, s * best
        del refused[int(r)]
    return value, at, peak, refused


def settling_time(ms: ModalStep, rows: np.ndarray, *, band_fraction=0.02):
    """Settling time of the rows ``rows`` (see :func:`_settling_rows`): (value (n,), refused); rows
    with one slow mode outliving all others as for :func:`overshoot` (:func:`_tail_exit`).
    ``band_fraction``: one value, or one per loop (n,) (a row's value depends on its own band only)."""
    n = len(ms)
    value = np.full(n, np.nan)
    bf = np.broadcast_to(np.asarray(band_fraction, dtype=float), (n,))
    t_end = _horizon(ms, np.maximum(bf * np.abs(ms.final_value), 1e-300))
    rows, refused = _split_refused(ms, rows, t_end)
    for g in _groups(ms, rows, t_end):
        value[g] = _settling_rows(ms, g, band_fraction=bf)[g]
    tail, t1, col = _single_tail(ms, np.array(sorted(refused), dtype=int))
    for r in tail:
        band = bf[r] * abs(ms.final_value[r])
        te = _tail_exit(ms, int(r), float(t1[r]), int(col[r]), band)
        value[r] = te if np.isfinite(te) else _settling_rows(ms, np.array([r]), band_fraction=bf,
                                                             horizon=t1)[r]
        del refused[int(r)]
    return value, refused
