"""Hypothesis strategies for the hard loop families of issue 24, and the metric-vs-reference
comparison they share (tests/test_metrics_hard.py).

Families: lightly damped structural modes (resonance / anti-resonance pairs, closed-loop damping
down to 1e-4), ideal notches (zeros of T exactly on the jw axis), high order (12-16), repeated
closed-loop poles, T(0) < 0, very wide time scales, tiny coefficients (the loop seen in units of
10^k rad/s).  The reference is ``metric_reference`` (mpmath, 60 digits, no shared code).
"""
from __future__ import annotations

import math

import metric_reference as ref
import numpy as np
from hypothesis import strategies as st

from dlsq.verification.metrics import evaluate

#: the paper's tracking bounds T_L, T_U (the default rig's, Eq. 9)
LOWER = (np.array([0.99]), np.array([7.378984651711924e-09, 1.9923258559622194e-05, 0.00857142857142857, 1.0]))
UPPER = (np.array([7.904457801152018e-06, 0.006086432506887052, 1.01]),
         np.array([9.486297991181537e-12, 3.3600467484765006e-08, 3.17722681359045e-05, 0.008737373737373736, 1.0]))

FREQ_TOL = 1e-6      # relative, frequency metrics and stability (issue 24)
STEP_TOL = 1e-4      # relative, step metrics


def as_loop(tn, td):
    """L = tn/(td - tn): unity feedback around it is exactly T = tn/td."""
    k = max(len(tn), len(td))
    n, d = np.zeros(k), np.zeros(k)
    n[k - len(tn):], d[k - len(td):] = tn, td
    return n, d - n


def pair(w, z):
    """s^2/w^2 + 2 z s/w + 1."""
    return np.array([1.0 / (w * w), 2.0 * z / w, 1.0])


def close(a, b, rel, abs_=0.0):
    if math.isnan(b):
        return math.isnan(a)
    if math.isinf(b) or math.isinf(a):
        return a == b
    return abs(a - b) <= max(rel * abs(b), abs_)


# ------------------------------------------------------------------------------------- strategies
@st.composite
def resonant_loops(draw, max_pairs=3, extra_poles=4):
    """Open loops K (zero pairs)/(s (real poles) (pole pairs)): 1-3 lightly damped resonance /
    anti-resonance pairs (damping 1e-4 .. 0.05) near the crossover, up to order 4 + 2 max_pairs."""
    wc = 10 ** draw(st.floats(0.5, 3.0))
    pairs = draw(st.integers(1, max_pairs))
    num, den = np.array([1.0]), np.array([1.0, 0.0])
    for _ in range(pairs):
        wp = wc * 10 ** draw(st.floats(-0.7, 0.7))
        wz = wp * 10 ** draw(st.floats(-0.15, 0.15))
        zp = 10 ** draw(st.floats(-4.0, -1.3))
        zz = 10 ** draw(st.floats(-4.0, -1.3))
        num = np.polymul(num, pair(wz, zz))
        den = np.polymul(den, pair(wp, zp))
    for _ in range(draw(st.integers(0, extra_poles))):
        den = np.polymul(den, [1.0 / (wc * 10 ** draw(st.floats(0.3, 2.0))), 1.0])
    k = wc * 10 ** draw(st.floats(-0.4, 0.2))
    return k * num, den


@st.composite
def notch_loops(draw):
    """L = K (s^2/wn^2 + 1) (lead) / (s (lags)): an ideal notch, so T has zeros +/- j wn exactly."""
    wn = 10 ** draw(st.floats(1.0, 3.0))
    wc = 10 ** draw(st.floats(1.0, 3.0))
    num = np.array([1.0 / (wn * wn), 0.0, 1.0])
    lead = draw(st.booleans())
    if lead:
        num = np.polymul(num, [1.0 / (wc * 0.3), 1.0])
    den = np.array([1.0, 0.0])
    for _ in range(draw(st.integers(2 if lead else 1, 3))):             # L proper (improper: refused)
        den = np.polymul(den, [1.0 / (wc * 10 ** draw(st.floats(0.3, 1.5))), 1.0])
    return wc * 10 ** draw(st.floats(-0.3, 0.0)) * num, den


@st.composite
def high_order_loops(draw):
    """Open loops of order 12-16: real poles and pairs 0.1-1e4 rad/s, damping down to 1e-3."""
    order = draw(st.integers(12, 16))
    wc = 10 ** draw(st.floats(0.0, 3.0))
    poles = [0.0]
    while len(poles) < order:
        m = wc * 10 ** draw(st.floats(-1.0, 2.0))
        if len(poles) + 2 <= order and draw(st.booleans()):
            z = 10 ** draw(st.floats(-3.0, -0.2))
            poles += [complex(-z * m, m * math.sqrt(1 - z * z)), complex(-z * m, -m * math.sqrt(1 - z * z))]
        else:
            poles.append(-m)
    zeros = [-wc * 10 ** draw(st.floats(-1.0, 1.0)) for _ in range(draw(st.integers(0, 6)))]
    den = np.real(np.poly(poles))
    num = np.real(np.poly(zeros)) if zeros else np.array([1.0])
    k = abs(np.polyval(den, 1j * wc) / np.polyval(num, 1j * wc)) * 10 ** draw(st.floats(-0.3, 0.3))
    return k * num, den


@st.composite
def repeated_pole_closed_loops(draw):
    """(tn, td): T with a pole of multiplicity 2-4 (exact in the coefficients, or rounded), plus
    distinct poles; T(0) of either sign."""
    a = 10 ** draw(st.floats(-0.5, 2.0))
    if draw(st.booleans()):
        a = float(draw(st.sampled_from([1.0, 2.0, 4.0, 10.0])))     # exactly representable expansions
    m = draw(st.integers(2, 4))
    td = np.real(np.poly([-a] * m))
    for _ in range(draw(st.integers(0, 2))):
        td = np.polymul(td, [1.0, a * 10 ** draw(st.floats(0.3, 1.5))])
    sign = draw(st.sampled_from([1.0, -1.0]))
    tn = np.array([sign * td[-1]])
    if draw(st.booleans()):
        z = a * 10 ** draw(st.floats(-0.5, 0.5)) * draw(st.sampled_from([1.0, -1.0]))
        tn = np.polymul(tn, [1.0 / z, 1.0])
    return tn, td


@st.composite
def cancelled_cluster_loops(draw):
    """(num, den): an open loop whose num cancels j of the m-fold (m 2-4) repeated pole (s + a)^m of
    den exactly in the factors (a 0.1-1e3 rad/s, or a small integer whose expansion is exact), so
    the closed loop has an m-fold cluster near -a (only rounding splits it: the coefficients of
    den + num are rounded sums), times another factor (a real pole, or a pair of any damping up to
    1e4 rad/s) and further zeros of either sign; gain 1e-3..1e8 relative to a gain crossing."""
    a = float(draw(st.sampled_from([1.0, 2.0, 10.0]))) if draw(st.booleans()) else 10 ** draw(st.floats(-1.0, 3.0))
    m = draw(st.integers(2, 4))
    j = draw(st.integers(1, m))
    den = np.real(np.poly([-a] * m))
    if draw(st.booleans()):
        den = np.polymul(den, pair(a * 10 ** draw(st.floats(-1.0, 4.0)), draw(st.sampled_from([1e-4, 0.01, 0.5]))))
    else:
        den = np.polymul(den, [1.0, a * 10 ** draw(st.floats(-1.0, 3.0))])
    num = np.real(np.poly([-a] * j))
    for _ in range(draw(st.integers(0, min(3, den.size - 1 - j)))):      # proper: deg num <= deg den
        z = draw(st.sampled_from([1.0, -1.0])) * a * (float(draw(st.sampled_from([1.0, 2.0]))) if draw(st.booleans())
                                                       else 10 ** draw(st.floats(-1.0, 1.0)))
        num = np.polymul(num, [1.0, -z])
    wc = a * 10 ** draw(st.floats(-1.0, 2.0))
    k = abs(np.polyval(den, 1j * wc) / np.polyval(num, 1j * wc)) * 10 ** draw(st.floats(-3.0, 8.0))
    return k * num, den


@st.composite
def prefilters(draw):
    """(fn, fd): a pre-filter F of one of five shapes (lag, lead, resonant pair with damping down to
    0.003, notch of damping 1e-3..0.1, double lag) at 3-3000 rad/s, DC gain 1, 0.98, 1.02 or -1."""
    kind = draw(st.sampled_from(["lag", "lead", "pair", "notch", "lag2"]))
    w = 10 ** draw(st.floats(0.5, 3.5))
    g = draw(st.sampled_from([1.0, 0.98, 1.02, -1.0]))
    if kind == "lag":
        return g * np.array([1.0]), np.array([1.0 / w, 1.0])
    if kind == "lead":
        return g * np.array([1.0 / w, 1.0]), np.array([1.0 / (5.0 * w), 1.0])
    if kind == "pair":
        return g * np.array([1.0]), pair(w, 10 ** draw(st.floats(-2.5, -0.3)))
    if kind == "notch":
        return g * pair(w, 10 ** draw(st.floats(-3.0, -1.0))), pair(w, 0.7)
    return g * np.array([1.0]), np.polymul([1.0 / w, 1.0], [1.0 / (3.0 * w), 1.0])


@st.composite
def wide_time_scale_closed_loops(draw):
    """(tn, td): a fast pole (1e2-1e4 rad/s) with a slow pair 0.1-30 rad/s, damped either so lightly
    (zeta 1e-7 .. 2e-6) that the kernel must refuse its grid, or zeta 3e-4 .. 0.1 (the reference's
    own dense grid stays feasible)."""
    fast = 10 ** draw(st.floats(2.0, 4.0))
    wslow = 10 ** draw(st.floats(-1.0, 1.5))
    z = 10 ** (draw(st.floats(-7.0, -5.7)) if draw(st.booleans()) else draw(st.floats(-3.5, -1.0)))
    td = np.polymul([1.0 / fast, 1.0], pair(wslow, z))
    tn = np.array([draw(st.floats(0.5, 1.0))])
    return tn, td


def scaled(loop, w0):
    """The loop in units of w0 rad/s: L(s w0) -> coefficients a_k w0^k (k the power of s)."""
    num, den = (np.asarray(c, dtype=float) for c in loop)
    sn = num * w0 ** np.arange(num.size - 1, -1, -1)
    sd = den * w0 ** np.arange(den.size - 1, -1, -1)
    top = max(np.abs(sn).max(), np.abs(sd).max())
    return sn / top, sd / top


# ------------------------------------------------------------------------------- the comparisons
def reference_stable(num, den, pre_den=(1.0,)):
    return ref.stability(num, den, pre_den) < 0 and ref.min_relative_damping(num, den, pre_den) > 1e-6


def check_frequency(num, den, *, metrics=("stability", "gain_margin", "phase_margin", "m_circle_peak",
                                          "bandwidth", "tracking_envelope")):
    """Every frequency metric of one open loop (no prefilter) against the reference; returns the
    list of (metric, got, want) disagreements (empty when all agree)."""
    bad = []
    num, den = np.asarray(num, float), np.asarray(den, float)
    rho = float(np.abs(np.roots(np.polyadd(den, num))).max()) if den.size > 1 else 1.0
    stable = reference_stable(num, den)
    for metric in metrics:
        kw = {"lower": LOWER, "upper": UPPER} if metric == "tracking_envelope" else {}
        r = evaluate(metric, open_loop=(num, den), **kw)
        got, valid = float(r.value[0]), bool(r.valid[0])
        if metric == "stability":
            want, tol = ref.stability(num, den), (FREQ_TOL, 1e-9 * max(1.0, rho))
            if not valid or not close(got, want, *tol):
                bad.append((metric, got, want))
            continue
        expect_valid = stable and not (metric == "phase_margin" and ref.gain_identically_one(num, den))
        if valid != expect_valid:
            bad.append((metric + " validity", valid, expect_valid))
            continue
        if not expect_valid:
            continue
        if metric == "gain_margin":
            want, want_red = ref.gain_margin(num, den)
            red = float(r.extra["gain_reduction_margin_db"][0])
            if not ((math.isnan(red) and math.isnan(want_red)) or close(red, want_red, FREQ_TOL, 1e-6)):
                bad.append(("gain_reduction_margin_db", red, want_red))
        elif metric == "phase_margin":
            want = ref.phase_margin(num, den)
            if math.isfinite(want) and math.isfinite(got) and abs(abs(got - want) - 360.0) <= FREQ_TOL * 180.0:
                continue              # the same angle on either side of the branch cut of (-180, 180]
        elif metric == "m_circle_peak":
            want = ref.m_circle_peak(num, den)
        elif metric == "bandwidth":
            want = ref.bandwidth_hz(num, den)
        else:
            want = ref.envelope_db(num, den, ((1.0,), (1.0,)), LOWER, UPPER, 200.0)
        if not close(got, want, FREQ_TOL, 1e-6):
            bad.append((metric, got, want))
    return bad


def check_step(tn, td, *, pre=None, references=("final_value", "command")):
    """overshoot (both references) and settling_time of T = tn/td (as a unity loop, or the loop of
    ``pre`` = (open_loop, prefilter)) against the reference; disagreements as for check_frequency.
    A row the kernel refuses must say why (valid False with a reason) -- reported separately."""
    bad, refused = [], []
    if pre is None:
        loop, kw = as_loop(tn, td), {}
        rtn, rtd = ref._mp(tn), ref._mp(td)
    else:
        loop, prefilter = pre
        kw = {"prefilter": prefilter}
        rtn, rtd = ref.closed(*loop, pre=prefilter)
    for metric, opts in [("overshoot", {"reference": r}) for r in references] + [("settling_time", {})]:
        r = evaluate(metric, open_loop=loop, **kw, **opts)
        if not r.valid[0]:
            refused.append((metric, r.reason[0]))
            continue
        got = float(r.value[0])
        if metric == "overshoot":
            want, _ = ref.overshoot(rtn, rtd, reference=opts["reference"])
            ok = close(got, want, STEP_TOL, 1e-5)
        else:
            want = ref.settling_time(rtn, rtd)
            ok = close(got, want, STEP_TOL)
        if not ok:
            bad.append((metric + str(opts), got, want))
    return bad, refused


@st.composite
def negative_dc_cases(draw):
    """(open loop, prefilter) with T(0) < 0: a stable second/third-order loop (possibly with a
    right-half-plane zero) and a pre-filter F = -g / (s/a + 1)."""
    wn = 10 ** draw(st.floats(0.0, 2.0))
    z = draw(st.floats(0.1, 0.9))
    num = np.array([wn * wn])
    if draw(st.booleans()):
        num = np.polymul(num, [draw(st.sampled_from([-1.0, 1.0])) / (wn * 10 ** draw(st.floats(-0.3, 0.7))), 1.0])
    den = np.array([1.0, 2 * z * wn, 0.0])
    g = draw(st.floats(0.2, 2.0))
    a = wn * 10 ** draw(st.floats(-0.5, 1.0))
    return (num, den), (np.array([-g]), np.array([1.0 / a, 1.0]))
