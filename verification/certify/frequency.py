"""Node bounds of the frequency-domain metrics on the imaginary axis (sigma = 0), z = 1/L.

Every metric is a function of z(jw) (``valueset``): with the cover hull(P) ⊕ disk(r) of a node
(``bnb.node_geometry``) and d = dist(-1, hull(P)), m = max |1 + q| over hull(P):

* ``m_circle_peak``  sup 20 log10 |L/(1+L)| = sup -20 log10 |1 + z|  <=  -20 log10 (d - r);
* ``tracking_envelope``  sup max(20 log10 |T_L| - 20 log10 |T|, 20 log10 |T| - 20 log10 |T_U|) with
  |T| = |F| / |1 + z| in [F_min / (m + r), F_max / (d - r)] and |F|, |T_L|, |T_U| bounded factor by
  factor on the segment (``structure.Factored.magnitude_bounds``);
* ``gain_margin``  inf over phase crossings (z real, z < -1) of 20 log10 (-z): the cover meets the
  real axis in [xa, xb] (``valueset.real_axis_range``), so the node's margins are >= 20 log10
  (-min(xb, -1)), and it has none if xa >= -1;
* ``phase_margin``  inf over gain crossings (|z| = 1) of 180 + angle L = -arg(-z) (deg): >= -(max
  arg(y) over y = -z of the cover on the unit circle) (``valueset.max_arg_in_annulus``).

The minimised metrics (margins) are negated so that :func:`bnb.maximise` runs on all of them.
Achieved values come from the exact z at the node's centre parameters: at the segment midpoint
(peaks), or at a crossing inside the segment found by bisection (margins).
"""
from __future__ import annotations

import numpy as np

from dlsq.verification.certify import rounding
from dlsq.verification.certify.bnb import node_geometry, split_axes
from dlsq.verification.certify.valueset import (centre_of, hull_distance, max_arg_in_annulus, max_modulus,
                                                real_axis_range, z_at)

__all__ = ["METRICS", "evaluator", "point_value"]

#: check name -> (sense of the worst value, the check's target)
METRICS = {
    "m_circle_peak": ("max", "complementary"),
    "tracking_envelope": ("max", "closed_loop"),
    "gain_margin": ("min", "open_loop"),
    "phase_margin": ("min", "open_loop"),
}


def _db(x):
    with np.errstate(divide="ignore", invalid="ignore"):
        return 20.0 * np.log10(x)


def _z(st, x, w):
    s = 1j * np.asarray(w, float)
    return z_at(x, s, st.g(s))


def point_value(st, name: str, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The metric's integrand at parameters x (n, 3) and frequency w (n,): M-circle quantity and
    tracking excursion (dB); for the margins the value at a crossing (valid only there)."""
    z = _z(st, x, w)
    if name == "m_circle_peak":
        return -_db(np.abs(1.0 + z))
    if name == "tracking_envelope":
        s = 1j * np.asarray(w, float)
        t_db = _db(np.abs(st.prefilter(s)) / np.abs(1.0 + z)) if st.prefilter is not None else -_db(np.abs(1.0 + z))
        return np.maximum(_db(np.abs(st.lower_bound(s))) - t_db, t_db - _db(np.abs(st.upper_bound(s))))
    if name == "gain_margin":
        return _db(-z.real)
    if name == "phase_margin":
        return -np.degrees(np.angle(-z))
    raise KeyError(name)


def _widened(st, which, nodes):
    """magnitude_bounds of a fixed transfer function on the segments, moved outward by its
    certified-root and rounding allowance (``rounding.magnitude_rel``)."""
    lo, hi = getattr(st, which).magnitude_bounds(0.0, nodes.w1, nodes.w2)
    e = rounding.magnitude_rel(st, which)
    return lo * (1.0 - e), hi * (1.0 + e)


def _crossing(st, x, w1, w2, fn, steps=50):
    """Bisection for a sign change of fn(z) over [w1, w2] at parameters x: (has, w)."""
    f1, f2 = fn(_z(st, x, w1)), fn(_z(st, x, w2))
    has = np.sign(f1) != np.sign(f2)
    lo, hi, flo = w1.copy(), w2.copy(), f1
    for _ in range(steps):
        mid = np.where(lo > 0, np.sqrt(lo * hi), 0.5 * (lo + hi))
        fm = fn(_z(st, x, mid))
        same = np.sign(fm) == np.sign(flo)
        lo, flo, hi = np.where(same, mid, lo), np.where(same, fm, flo), np.where(same, hi, mid)
    return has, 0.5 * (lo + hi)


def evaluator(st, name: str):
    """``evaluate(nodes)`` for :func:`bnb.maximise` (negated for the margins)."""

    def peaks(nodes):
        pts, r, sm, gm = node_geometry(st, nodes)
        d = hull_distance(pts, -1.0)
        lo_den = d - r
        with np.errstate(divide="ignore"):
            inv_lo = np.where(lo_den > 0, 1.0 / lo_den, np.inf)
        c = centre_of(nodes.cells)
        wm = sm.imag
        if name == "m_circle_peak":
            ub = _db(inv_lo)
        else:
            f_lo, f_hi = (_widened(st, "prefilter", nodes) if st.prefilter is not None
                          else (np.ones(len(nodes)), np.ones(len(nodes))))
            tl_lo, tl_hi = _widened(st, "lower_bound", nodes)
            tu_lo, tu_hi = _widened(st, "upper_bound", nodes)
            t_hi = f_hi * inv_lo
            t_lo = f_lo / (max_modulus(pts, -1.0) + r)
            ub = np.maximum(_db(tl_hi) - _db(t_lo), _db(t_hi) - _db(tu_lo))
        val = point_value(st, name, c, wm)
        return ub, val, wm, split_axes(st, nodes, r, sm, gm)

    def gain_margin(nodes):
        pts, r, sm, gm = node_geometry(st, nodes)
        xa, xb = real_axis_range(pts, r)
        with np.errstate(invalid="ignore"):
            none = ~np.isfinite(xa) | (xa >= -1.0)
            lb = np.where(none, np.inf, _db(-np.minimum(xb, -1.0)))
        c = centre_of(nodes.cells)
        has, wc = _crossing(st, c, nodes.w1, nodes.w2, lambda z: z.imag)
        zc = _z(st, c, wc)
        ok = has & (zc.real < -1.0)
        val = np.where(ok, -_db(-zc.real), np.nan)
        return -lb, val, wc, split_axes(st, nodes, r, sm, gm)

    def phase_margin(nodes):
        pts, r, sm, gm = node_geometry(st, nodes)
        amax = max_arg_in_annulus(-pts, r)
        lb = np.where(np.isfinite(amax), -np.degrees(amax), np.inf)
        c = centre_of(nodes.cells)
        has, wc = _crossing(st, c, nodes.w1, nodes.w2, lambda z: np.abs(z) - 1.0)
        val = np.where(has, -point_value(st, "phase_margin", c, wc), np.nan)
        return -lb, val, wc, split_axes(st, nodes, r, sm, gm)

    if name in ("m_circle_peak", "tracking_envelope"):
        return peaks
    if name == "gain_margin":
        return gain_margin
    if name == "phase_margin":
        return phase_margin
    raise KeyError(name)
