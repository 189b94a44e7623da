"""Metrics of fixed closed loops and the systems a tracking envelope admits (``consistency``).

The registered checks evaluate T = F L/(1+L) of a rig's plant family; an envelope system is a
fixed T with no loop behind it.  Its metrics come from the same implementation as the checks,
``verification.metrics.evaluate``, applied to the open loop L = num_T / (den_T - num_T), for
which den L + num L = den_T and L/(1+L) = T exactly (no cancellation: the stability gate judges
the poles of T itself).  Also the margins an M-circle guarantees (analytic, see ``consistency``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dlsq.models.tf import RationalTF
from dlsq.verification.metrics import OPTIONS, evaluate

__all__ = ["FixedSystem", "m_circle_margin_bounds", "MarginBounds", "fixed_metric", "fixed_bandwidth_hz",
           "fixed_steady_state_error_percent", "fixed_metrics", "fixed_overshoot_percent",
           "fixed_envelope_excursion_db",
           "envelope_systems", "lowest_envelope_bandwidth_hz", "ADMISSIBLE_TOLERANCE_DB"]

#: an envelope system counts as admissible if it leaves T_L..T_U by at most this (rounding)
ADMISSIBLE_TOLERANCE_DB = 1e-9

TWO_PI = 2.0 * math.pi


# ----------------------------------------------------------------------------- M-circle margins
@dataclass(frozen=True)
class MarginBounds:
    """Margins guaranteed by sup_w |L/(1+L)| <= m_db (see module docstring)."""

    m_db: float
    gain_margin_db: float            # 20 log10(1 + 1/M)
    gain_reduction_margin_db: float  # 20 log10(M/(M-1)), for a crossing with |L| > 1
    phase_margin_deg: float          # 2 asin(1/(2M))


def m_circle_margin_bounds(m_db: float) -> MarginBounds:
    if not m_db > 0:
        raise ValueError(f"the M-circle level must be > 0 dB for margin bounds. Found: {m_db!r}")
    M = 10.0 ** (m_db / 20.0)
    return MarginBounds(float(m_db), 20.0 * math.log10(1.0 + 1.0 / M), 20.0 * math.log10(M / (M - 1.0)),
                        math.degrees(2.0 * math.asin(1.0 / (2.0 * M))))


# ----------------------------------------------------------------------------- fixed-T metrics
@dataclass(frozen=True)
class FixedSystem:
    """A fixed closed loop T(s) the derived requirement admits."""

    name: str
    description: str
    tf: RationalTF
    excursion_db: float = 0.0        # envelope excursion (<= tolerance: admissible)

    @property
    def minimum_phase(self) -> bool:
        """Zeros in the open left half-plane and a positive DC gain (the physically plausible ones)."""
        num = np.trim_zeros(self.tf.num_array, "f")
        zeros_ok = num.size <= 1 or bool(np.all(np.roots(num).real < 0))
        return bool(zeros_ok and self.tf.dc_gain() > 0)


def _db(x):
    return 20.0 * np.log10(np.abs(x))


def check_options(check_name: str, given) -> dict:
    """The check's declared option defaults, overridden by the requirement's options."""
    from dlsq.verification.catalog import get_check

    out = {k: o.default for k, o in get_check(check_name).options.items()}
    out.update(dict(given or {}))
    return out


def _stable(tf: RationalTF) -> bool:
    den = np.trim_zeros(tf.den_array, "f")
    return bool(den.size <= 1 or np.all(np.roots(den).real < 0))


def _as_loop(tf: RationalTF) -> tuple:
    """The open loop L = num_T / (den_T - num_T) whose unity feedback is exactly T (module docstring)."""
    num, den = tf.num_array, tf.den_array
    k = max(num.size, den.size)
    n, d = np.zeros(k), np.zeros(k)
    n[k - num.size:], d[k - den.size:] = num, den
    return n, d - n


def _fixed(metric: str, tf: RationalTF, **kw) -> float:
    return _fixed_batch(metric, [tf], **kw)[0]


def _fixed_batch(metric: str, tfs, **kw) -> list:
    """The metric of each fixed T of ``tfs``: one kernel call per loop length (the metric's rows
    are independent, so a batch gives each T the value it gets alone)."""
    loops = [_as_loop(tf) for tf in tfs]
    out = [0.0] * len(loops)
    by_size: dict = {}
    for i, (n, _) in enumerate(loops):
        by_size.setdefault(n.size, []).append(i)
    for idx in by_size.values():
        num = np.stack([loops[i][0] for i in idx])
        den = np.stack([loops[i][1] for i in idx])
        for i, v in zip(idx, evaluate(metric, open_loop=(num, den), **kw).value):
            out[i] = float(v)
    return out


def fixed_metric(check_name: str, tf: RationalTF, options=None, **pairs) -> float:
    """The registered check's kernel metric (its declaration's ``metric``) on a fixed T, with the
    check's options that the metric takes (defaults from the declaration, overridden by ``options``);
    ``pairs``: further (num, den) inputs of the metric (``lower``/``upper`` of tracking_envelope)."""
    return fixed_metrics(check_name, [tf], options, **pairs)[0]


def fixed_metrics(check_name: str, tfs, options=None, **pairs) -> list:
    """:func:`fixed_metric` of each fixed T of ``tfs``, batched (one kernel call per loop length)."""
    from dlsq.verification.catalog import get_check

    metric = get_check(check_name).metric
    if metric is None:
        raise ValueError(f"check {check_name!r} is not backed by a kernel metric: no fixed-T value")
    o = check_options(check_name, options)
    return _fixed_batch(metric, list(tfs), **{k: o[k] for k in OPTIONS.get(metric, {})}, **pairs)


def fixed_bandwidth_hz(tf: RationalTF, options=None) -> float:
    """``bandwidth`` check's definition on a fixed T (Hz): first w where |T| drops drop_db below |T(0)|."""
    return fixed_metric("bandwidth", tf, options)


def fixed_steady_state_error_percent(tf: RationalTF, options=None) -> float:
    """``steady_state_error`` check's definition: 100 |1 - T(0)| (%)."""
    return fixed_metric("steady_state_error", tf, options)


def fixed_overshoot_percent(tf: RationalTF, options=None) -> float:
    """``overshoot`` check's definition on a fixed T (%): exact sup of the step response vs T(0) or 1."""
    return fixed_metric("overshoot", tf, options)


def fixed_envelope_excursion_db(tf: RationalTF, lower: RationalTF, upper: RationalTF, options=None) -> float:
    """``tracking_envelope`` check's definition on a fixed T: max over 0 <= w <= 2 pi band_hz of
    max(20log|T_L| - 20log|T|, 20log|T| - 20log|T_U|) (dB)."""
    return _excursions([tf], lower, upper, options)[0]


def _excursions(tfs, lower: RationalTF, upper: RationalTF, options=None) -> list:
    """:func:`fixed_envelope_excursion_db` of each fixed T of ``tfs``, batched."""
    return fixed_metrics("tracking_envelope", tfs, options, lower=(lower.num_array, lower.den_array),
                         upper=(upper.num_array, upper.den_array))


# ----------------------------------------------------------------------------- envelope systems
def _mul(name, desc, a: RationalTF, num, den) -> tuple:
    return name, desc, RationalTF(tuple(np.polymul(a.num_array, num)), tuple(np.polymul(a.den_array, den)), name)


def lowest_envelope_bandwidth_hz(lower: RationalTF, upper: RationalTF, drop_db: float = 3.0) -> float:
    """Infimum of the -drop_db bandwidth over the envelope: |T(0)| <= T_U(0), and |T| >= T_L, so the
    drop below |T(0)| cannot come before T_L(w) = T_U(0) 10^(-drop/20) (first such w, Hz): the
    bandwidth of T_L itself with the drop measured from T_U(0) instead of T_L(0)."""
    drop = drop_db + 20.0 * math.log10(abs(lower.dc_gain()) / abs(upper.dc_gain()))
    return _fixed("bandwidth", lower, drop_db=drop)


def envelope_systems(rig, options=None) -> list:
    """Fixed closed loops inside T_L..T_U (see module docstring), each with its envelope excursion."""
    lo, up = rig.lower_bound, rig.upper_bound
    cand = [("T_L", "the lower bound itself (Eq. 9)", lo), ("T_U", "the upper bound itself (Eq. 9)", up),
            ("-T_L", f"T_L with inverted sign: same |T|, T(0) = {-lo.dc_gain():.4g}",
             RationalTF(tuple(-c for c in lo.num), lo.den, "-T_L"))]
    # lag from T_U(0) at DC down onto T_L: (k)(s/z + 1)/(s/p + 1), k = T_U(0)/T_L(0), z = k p
    k = up.dc_gain() / lo.dc_gain()
    p = 1.0
    cand.append(_mul("T_L lag-hug", f"T_L * {k:.6g} (s/{k * p:.6g} + 1)/(s/{p:g} + 1): |T(0)| = T_U(0), "
                     "then onto T_L (lowest bandwidth the envelope admits)", lo,
                     k * np.array([1.0 / (k * p), 1.0]), np.array([1.0 / p, 1.0])))
    for base_name, base in (("T_U", up), ("T_L", lo)):
        for a in (200.0, 800.0):
            cand.append(_mul(f"{base_name} * (1 - s/{a:g})/(1 + s/{a:g})", "first-order all-pass: same |T|, "
                             "non-minimum phase", base, np.array([-1.0 / a, 1.0]), np.array([1.0 / a, 1.0])))
        for wa in (100.0, 200.0, 400.0):
            for z in (0.3, 0.7):
                cand.append(_mul(f"{base_name} * AP2(wn={wa:g}, zeta={z:g})",
                                 "second-order all-pass (s^2 - 2 zeta wn s + wn^2)/(s^2 + 2 zeta wn s + wn^2): "
                                 "same |T|, non-minimum phase", base,
                                 np.array([1.0, -2 * z * wa, wa * wa]), np.array([1.0, 2 * z * wa, wa * wa])))
    # minimum phase, |T| pushed from T_U down towards T_L: T_U times a non-peaking low-pass
    # wc^2/(s^2 + 2 zeta wc s + wc^2) (zeta >= 0.75 so |R| <= 1), the lowest admissible wc of a grid
    # (the 3 x 25 corners in one batched kernel call; per zeta the first admissible corner is kept)
    grid = [_mul(f"T_U * LP2(wn={wc:.4g}, zeta={z:g})", "T_U times a second-order low-pass: minimum phase, |T| "
                 "from T_U towards T_L (lowest admissible corner of a 25-point grid)", up, np.array([wc * wc]),
                 np.array([1.0, 2 * z * wc, wc * wc]))
            for z in (0.75, 0.85, 0.95)    # not 1.0: a double pole would need the slow expm fallback
            for wc in np.geomspace(150.0, 3000.0, 25)]
    grid_e = _excursions([s[2] for s in grid], lo, up, options)
    known = {}
    for k in range(0, len(grid), 25):
        first = next((j for j in range(k, k + 25) if grid_e[j] <= ADMISSIBLE_TOLERANCE_DB), None)
        if first is not None:
            cand.append(grid[first])
            known[len(cand) - 1] = grid_e[first]
    todo = [i for i in range(len(cand)) if i not in known]
    known.update(zip(todo, _excursions([cand[i][2] for i in todo], lo, up, options)))
    out = []
    for i, (name, desc, tf) in enumerate(cand):
        e = known[i]
        if e <= ADMISSIBLE_TOLERANCE_DB and _stable(tf):
            out.append(FixedSystem(name, desc, tf, e))
    return out
