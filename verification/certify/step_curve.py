"""Whole-curve overshoot bound of a cell whose centre does not overshoot (``timedomain``):
|e(t)| <= min(E_0, exp(sigma t) E_sigma) followed along the centre's exact modal step response.
"""
from __future__ import annotations

import numpy as np

from dlsq.verification.certify.step_bounds import KERNEL_SLACK_PP, _up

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
