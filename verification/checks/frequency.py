"""Frequency-domain checks (Sec. 2.1/3.1 specifications), all samples at once.

Crossings and peaks are bracketed on a shared log grid (scanned with
``verification.lti.loop_gain_sq_scan`` / ``open_loop_phase_parts``: one small matrix product per
scan) and refined per sample with vectorised bisection / golden-section search on the factor-wise
response (``loop_response``, ``loop_gain_db``), which also gives every reported value.  Samples are processed in
chunks of ``verification.lti.CHUNK_SAMPLES`` to bound memory.

A frequency-domain metric of an unstable closed loop is meaningless, so such samples are invalid
(they fail) with the rightmost pole in the reason; their value is still computed formally from
the frequency response, for evidence only.
"""
from __future__ import annotations

import numpy as np

from dlsq.verification.checks.poles import instability_reasons, rightmost_closed_loop_pole
from dlsq.verification.lti import (bisect_bracket, evaluate_in_chunks, golden_max, loop_gain_db, loop_gain_sq_scan,
                              loop_response, open_loop_phase_parts)
from dlsq.verification.registry import Metric, Option, register

__all__ = ["log_grid", "bandwidth", "steady_state_error", "gain_margin", "phase_margin",
           "m_circle_peak", "tracking_envelope"]

TWO_PI = 2.0 * np.pi


def _grid_options(points: int = 2000) -> dict:
    return {
        "grid_points": Option(int, points, "number of log-spaced grid frequencies"),
        "grid_min_rad_s": Option(float, 0.1, "lowest grid frequency, rad/s"),
        "grid_max_rad_s": Option(float, 1.0e5, "highest grid frequency, rad/s"),
    }


def log_grid(options: dict) -> np.ndarray:
    """The check's frequency grid (rad/s) from its ``grid_*`` options."""
    lo, hi, m = float(options["grid_min_rad_s"]), float(options["grid_max_rad_s"]), int(options["grid_points"])
    if not (0 < lo < hi) or m < 3:
        raise ValueError(f"frequency grid needs 0 < grid_min_rad_s < grid_max_rad_s and grid_points >= 3. "
                         f"Found: {lo}, {hi}, {m}")
    return np.logspace(np.log10(lo), np.log10(hi), m)


def _db(h) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(h))


def _at(rig, x, w, target) -> np.ndarray:
    """Response of each sample k at its own frequency w[k]: (k,) complex."""
    return loop_response(rig, x, np.asarray(w, dtype=float)[:, None], target)[:, 0]


def _at_db(rig, x, w, target) -> np.ndarray:
    """20 log10|response| of each sample k at its own frequency w[k]: (k,)."""
    return loop_gain_db(rig, x, np.asarray(w, dtype=float)[:, None], target)[:, 0]


def _stability(rig, x):
    pole = rightmost_closed_loop_pole(rig, x)
    return pole, pole.real < 0, list(instability_reasons(pole))


def _nonzero_2d(mask: np.ndarray):
    """``np.nonzero`` of a C-contiguous 2-D mask (same order: row-major), via the flat index
    (numpy's 2-D nonzero is ~10x slower than ``flatnonzero`` on a (2000, 2000) mask)."""
    flat = np.flatnonzero(mask)
    return np.divmod(flat, mask.shape[1])


def _first_per_sample(sample_idx: np.ndarray, key: np.ndarray, n: int):
    """For candidates (sample_idx, key): index of the smallest key per sample, and a has-mask (n,)."""
    order = np.lexsort((key, sample_idx))
    s_sorted = sample_idx[order]
    first = np.ones(s_sorted.size, dtype=bool)
    first[1:] = s_sorted[1:] != s_sorted[:-1]
    pick = np.full(n, -1)
    pick[s_sorted[first]] = order[first]
    return pick, pick >= 0


# ---------------------------------------------------------------------------------------------
@register("bandwidth", unit="Hz", targets=("closed_loop",), kind="frequency", options={
    "drop_db": Option(float, 3.0, "drop below |T(0)| that defines the bandwidth, dB"),
    **_grid_options()})
def bandwidth(rig, samples, *, target, options) -> Metric:
    """Closed-loop bandwidth: first frequency where |T(jw)| has dropped drop_db below |T(0)| (Hz).

    Definition: T = F L/(1+L) (Eqs. 7-11).  |T(0)| = |num_T(0)/den_T(0)| analytically from the
    coefficients.  On a log grid of ``grid_points`` frequencies from ``grid_min_rad_s`` to
    ``grid_max_rad_s`` (default 2000 points, 0.1 to 1e5 rad/s), the FIRST grid frequency with
    20 log10|T| < 20 log10|T(0)| - drop_db (default 3 dB) is found, so a dip below the level
    counts even if |T| recovers later; the crossing is refined by 32 steps of geometric bisection
    of 20 log10|T(jw)| - level on the bracketing grid interval.  Value: crossing frequency / 2 pi.
    A dip narrower than one grid interval (0.7 % at the defaults) can be missed.
    Invalid: closed loop unstable (reason names the rightmost pole); no crossing up to
    grid_max_rad_s (value = grid_max in Hz, a lower bound); level already crossed at
    grid_min_rad_s (value = grid_min in Hz, an upper bound).  Extra: ``dc_gain`` T(0).
    """
    w = log_grid(options)
    drop = float(options["drop_db"])

    def chunk(x):
        n = x.shape[0]
        _, stable, reasons = _stability(rig, x)
        lp = rig.loops(x)
        dc = lp.closed_num[:, -1] / lp.closed_den[:, -1]
        level = _db(dc) - drop
        # scan in |T|^2 (no logarithms on the grid): |T|^2 < |T(0)|^2 10^(-drop/10)
        below = loop_gain_sq_scan(rig, x, w, target) < (np.abs(dc) ** 2 * 10.0 ** (-drop / 10.0))[:, None]
        has = below.any(axis=1)
        j = np.argmax(below, axis=1)
        value_rad = np.where(has, w[j], w[-1])
        ok = has & (j > 0)
        idx = np.flatnonzero(ok)
        if idx.size:
            xs, lev = x[idx], level[idx]
            value_rad[idx] = bisect_bracket(lambda ww: _at_db(rig, xs, ww, target) - lev,
                                            w[j[idx] - 1], w[j[idx]])
        for i in range(n):
            if reasons[i] is None and not has[i]:
                reasons[i] = f"|T| stays within {drop:g} dB of |T(0)| up to {w[-1]:.4g} rad/s (no crossing)"
            elif reasons[i] is None and j[i] == 0:
                reasons[i] = f"|T| is already {drop:g} dB below |T(0)| at the grid start {w[0]:.4g} rad/s"
        valid = stable & ok
        return Metric(value_rad / TWO_PI, valid, tuple(reasons), value_rad, {"dc_gain": dc})

    return evaluate_in_chunks(chunk, samples)


# ---------------------------------------------------------------------------------------------
@register("steady_state_error", unit="%", targets=("closed_loop",), kind="frequency")
def steady_state_error(rig, samples, *, target, options) -> Metric:
    """Steady-state error of the unit-step response: 100 |1 - T(0)| (%).

    Definition: T(0) = num_T[-1] / den_T[-1], the ratio of the constant coefficients of
    T = F L/(1+L) (exact DC gain, no frequency grid).  Invalid if the closed loop is unstable
    (no steady state).  Extra: ``dc_gain`` T(0).
    """
    def chunk(x):
        _, stable, reasons = _stability(rig, x)
        lp = rig.loops(x)
        dc = lp.closed_num[:, -1] / lp.closed_den[:, -1]
        return Metric(100.0 * np.abs(1.0 - dc), stable, tuple(reasons), np.zeros(x.shape[0]), {"dc_gain": dc})

    return evaluate_in_chunks(chunk, samples)


# ---------------------------------------------------------------------------------------------
def _phase_crossings(rig, x, w, target):
    """All refined -180 deg crossings: (sample index, frequency, L there)."""
    # L = K_qi K / D with K_qi > 0: sign(Im L) = sign(Im(K conj D)), sign(Re L) = sign(Re(K conj D))
    neg_im = np.signbit(open_loop_phase_parts(rig, x, w, imag_only=True))
    si, ji = _nonzero_2d(neg_im[:, :-1] != neg_im[:, 1:])          # sign changes of Im L
    # ... with Re L < 0 at one end (Re only at these few grid points)
    re_lo, re_hi = open_loop_phase_parts(rig, x[si], np.stack([w[ji], w[ji + 1]], axis=1))
    cand = (re_lo < 0) | (re_hi < 0)
    si, ji = si[cand], ji[cand]
    if si.size == 0:
        return si, np.zeros(0), np.zeros(0, dtype=complex)
    xs = x[si]
    # sign of Im L (= sin of its phase) changes across the bracket; refine that root
    wc = bisect_bracket(lambda ww: _at(rig, xs, ww, target).imag, w[ji], w[ji + 1])
    lc = _at(rig, xs, wc, target)
    keep = lc.real < 0                                      # -180 deg, not a 0 deg crossing
    return si[keep], wc[keep], lc[keep]


@register("gain_margin", unit="dB", targets=("open_loop",), kind="frequency", options=_grid_options())
def gain_margin(rig, samples, *, target, options) -> Metric:
    """Gain margin: smallest gain increase (dB) that brings L(jw) onto -1 at a phase crossing.

    Definition: phase crossings are the frequencies where L = G P (Eqs. 7-10) crosses the negative
    real axis (phase -180 deg mod 360): sign changes of Im L between neighbouring points of the log
    grid (default 2000 points, 0.1 to 1e5 rad/s) with Re L < 0, refined by 32 geometric
    bisection steps of Im L, kept if Re L < 0 at the root.  Gain-increase margin = min over the
    crossings with |L| < 1 of -20 log10|L|; at_rad_s is that crossing.  A crossing with |L| > 1
    gives a gain-REDUCTION margin (the loop goes unstable if the gain falls by 20 log10|L| dB),
    which is not a gain-increase margin: reported in extra ``gain_reduction_margin_db`` (smallest
    one; None if there is none).  No crossing with |L| < 1 up to grid_max_rad_s: the margin is
    unbounded within the analysed band and the value reported is -20 log10|L(j grid_max)|, with
    at_rad_s = grid_max and extra ``note`` saying so (still valid).  Invalid if the closed loop is
    unstable.  Extra: ``phase_crossings`` (count).
    """
    w = log_grid(options)

    def chunk(x):
        n = x.shape[0]
        _, stable, reasons = _stability(rig, x)
        si, wc, lc = _phase_crossings(rig, x, w, target)
        mag_db = _db(lc)
        inc = mag_db < 0
        pick, has = _first_per_sample(si[inc], -mag_db[inc], n)
        value = -_at_db(rig, x, np.full(n, w[-1]), target)
        at = np.full(n, w[-1])
        value[has] = -mag_db[inc][pick[has]]
        at[has] = wc[inc][pick[has]]
        rpick, rhas = _first_per_sample(si[~inc], mag_db[~inc], n)
        reduction = np.full(n, None, dtype=object)
        reduction[rhas] = mag_db[~inc][rpick[rhas]]
        note = np.full(n, None, dtype=object)
        note[~has] = f"no phase crossing with |L| < 1 up to {w[-1]:.4g} rad/s: value is -20log|L| there"
        return Metric(value, stable, tuple(reasons), at,
                      {"phase_crossings": np.bincount(si, minlength=n), "gain_reduction_margin_db": reduction,
                       "note": note})

    return evaluate_in_chunks(chunk, samples)


# ---------------------------------------------------------------------------------------------
def _wrap_deg(a):
    """Wrap degrees into (-180, 180]."""
    return 180.0 - np.mod(180.0 - a, 360.0)


@register("phase_margin", unit="deg", targets=("open_loop",), kind="frequency", options=_grid_options())
def phase_margin(rig, samples, *, target, options) -> Metric:
    """Phase margin: min over all gain crossings |L(jw)| = 1 of 180 deg + angle L (deg).

    Definition: L = G P (Eqs. 7-10).  Gain crossings are sign changes of 20 log10|L| between
    neighbouring points of the log grid (default 2000 points, 0.1 to 1e5 rad/s), refined by 32
    geometric bisection steps.  At each crossing PM = 180 + angle L(jw) wrapped into (-180, 180];
    the metric is the minimum over all crossings, at_rad_s its crossing frequency.  No gain
    crossing and |L| < 1 at grid_max_rad_s: no phase lag can destabilise the loop; value 180 (the
    largest value the definition yields), at_rad_s = grid_min, extra ``note``.  Invalid: closed
    loop unstable; no gain crossing but |L| >= 1 at grid_max_rad_s (grid too short).
    Extra: ``gain_crossings`` (count).
    """
    w = log_grid(options)

    def chunk(x):
        n = x.shape[0]
        _, stable, reasons = _stability(rig, x)
        above = loop_gain_sq_scan(rig, x, w, target) >= 1.0
        si, ji = _nonzero_2d(above[:, :-1] != above[:, 1:])
        pm_all = np.zeros(0)
        wc = np.zeros(0)
        if si.size:
            xs = x[si]
            wc = bisect_bracket(lambda ww: _at_db(rig, xs, ww, target), w[ji], w[ji + 1])
            pm_all = _wrap_deg(180.0 + np.degrees(np.angle(_at(rig, xs, wc, target))))
        pick, has = _first_per_sample(si, pm_all, n)
        value = np.full(n, 180.0)
        at = np.full(n, w[0])
        value[has] = pm_all[pick[has]]
        at[has] = wc[pick[has]]
        short = ~has & above[:, -1]
        note = np.full(n, None, dtype=object)
        note[~has & ~short] = f"|L| < 1 on the whole grid {w[0]:.4g}-{w[-1]:.4g} rad/s: no gain crossing"
        for i in np.flatnonzero(short):
            if reasons[i] is None:
                reasons[i] = f"no gain crossing and |L| >= 1 at {w[-1]:.4g} rad/s (grid too short)"
        return Metric(value, stable & ~short, tuple(reasons), at,
                      {"gain_crossings": np.bincount(si, minlength=n), "note": note})

    return evaluate_in_chunks(chunk, samples)


# ---------------------------------------------------------------------------------------------
def _refined_peak(rig, x, w, target, value_fn, grid_fn):
    """Maximum of value_fn(gain_db, w) per sample, refined by golden section: (w_peak, peak).

    ``grid_fn(gain_sq, w)`` is a monotone transform of value_fn used for the grid scan (no
    logarithms on the whole grid)."""
    j = np.argmax(grid_fn(loop_gain_sq_scan(rig, x, w, target), w[None, :]), axis=1)
    grid_peak = value_fn(_at_db(rig, x, w[j], target), w[j])
    lo, hi = w[np.maximum(j - 1, 0)], w[np.minimum(j + 1, w.size - 1)]
    wp, peak = golden_max(lambda ww: value_fn(_at_db(rig, x, ww, target), ww), lo, hi)
    better = peak >= grid_peak
    return np.where(better, wp, w[j]), np.where(better, peak, grid_peak)


@register("m_circle_peak", unit="dB", targets=("complementary",), kind="frequency", options=_grid_options())
def m_circle_peak(rig, samples, *, target, options) -> Metric:
    """Peak of the M-circle quantity: max over w of 20 log10|L/(1+L)| (dB); spec <= 2 dB (Sec. 3.1).

    Definition: L = G P (Eqs. 7-10).  20 log10|L(jw)/(1+L(jw))| on the log grid (default 2000
    points, 0.1 to 1e5 rad/s); the grid maximum is refined by 40 golden-section steps in log w on
    the two grid intervals around it (kept only if it is not below the grid maximum).
    at_rad_s is the peak frequency.  Invalid if the closed loop is unstable.
    """
    w = log_grid(options)

    def chunk(x):
        _, stable, reasons = _stability(rig, x)
        wp, peak = _refined_peak(rig, x, w, target, lambda g, ww: g, lambda gsq, ww: gsq)
        return Metric(peak, stable, tuple(reasons), wp, {})

    return evaluate_in_chunks(chunk, samples)


# ---------------------------------------------------------------------------------------------
@register("tracking_envelope", unit="dB", targets=("closed_loop",), kind="frequency", options={
    "band_hz": Option(float, 200.0, "upper end of the band where T must lie within T_L..T_U, Hz"),
    "grid_points": Option(int, 2000, "number of log-spaced grid frequencies in the band"),
    "grid_min_rad_s": Option(float, 0.1, "lowest grid frequency, rad/s (stands for w -> 0+)"),
})
def tracking_envelope(rig, samples, *, target, options) -> Metric:
    """Worst excursion of |T| outside the tracking bounds T_L..T_U (Eq. 9) over the band (dB).

    Definition: e(w) = max(20 log10|T_L(jw)| - 20 log10|T(jw)|, 20 log10|T(jw)| - 20 log10|T_U(jw)|)
    with T = F L/(1+L) (Eqs. 7-11); e > 0 means outside the envelope by that many dB.  Metric:
    max of e over 0 < w <= 2 pi band_hz (default 200 Hz), on a log grid of ``grid_points``
    (default 2000) from ``grid_min_rad_s`` (0.1 rad/s, standing for w -> 0+) to 2 pi band_hz,
    refined by 40 golden-section steps in log w around the grid maximum.  at_rad_s is where; extra
    ``side``: "below T_L" or "above T_U" at that frequency.  Criterion: <= 0 dB.  Invalid if the
    closed loop is unstable.
    """
    opts = {"grid_min_rad_s": options["grid_min_rad_s"], "grid_max_rad_s": TWO_PI * float(options["band_hz"]),
            "grid_points": options["grid_points"]}
    w = log_grid(opts)
    lower, upper = rig.lower_bound, rig.upper_bound

    def sides(t_db, ww):
        return _db(lower.freqresp(ww)) - t_db, t_db - _db(upper.freqresp(ww))

    def excursion(h, ww):
        below, above = sides(h, ww)
        return np.maximum(below, above)

    lower_sq, upper_sq = np.abs(lower.freqresp(w)) ** 2, np.abs(upper.freqresp(w)) ** 2

    def excursion_ratio(gsq, ww):
        # 10 log10 of this is e(w): the larger of |T_L|^2/|T|^2 and |T|^2/|T_U|^2
        return np.maximum(lower_sq[None, :] / gsq, gsq / upper_sq[None, :])

    def chunk(x):
        _, stable, reasons = _stability(rig, x)
        wp, peak = _refined_peak(rig, x, w, target, excursion, excursion_ratio)
        below, above = sides(_at_db(rig, x, wp, target), wp)
        side = np.where(below >= above, "below T_L", "above T_U").astype(object)
        return Metric(peak, stable, tuple(reasons), wp, {"side": side})

    return evaluate_in_chunks(chunk, samples)
