"""Hypothesis: the exact metrics of random loops unlike the rig's, against mpmath references.

Loops: open-loop orders 2-10, real poles and lightly damped pairs with magnitudes 0.1-1e4 rad/s,
up to two integrators, zeros of either sign (right-half-plane zeros), the gain set for a gain
crossing at a random frequency.  Frequency metrics within 1e-6 relative (or 1e-6 dB / deg near 0),
step metrics within 1e-4 relative, loops nearer than 1e-6 relative to marginal skipped (their
verdict is decided by the stated 1e-9 tolerance, not by the metric's value).
"""
from __future__ import annotations

import math

import metric_reference as ref
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from dlsq.verification.metrics import evaluate

MAG = st.floats(min_value=-1.0, max_value=4.0)          # log10 of a pole / zero magnitude


@st.composite
def loops(draw, max_order=10, spread=5.0):
    order = draw(st.integers(2, max_order))
    integrators = draw(st.integers(0, min(2, order - 1)))
    poles = [0.0] * integrators
    lo = draw(st.floats(-1.0, 4.0 - min(spread, 5.0)))
    while len(poles) < order:
        m = 10 ** draw(st.floats(lo, lo + spread))
        if len(poles) + 2 <= order and draw(st.booleans()):
            z = draw(st.sampled_from([0.005, 0.02, 0.1, 0.3, 0.7]))
            poles += [complex(-z * m, m * math.sqrt(1 - z * z)), complex(-z * m, -m * math.sqrt(1 - z * z))]
        else:
            poles.append(-m)
    nz = draw(st.integers(0, order - 1))
    zeros = [draw(st.sampled_from([-1.0, 1.0])) * 10 ** draw(st.floats(lo, lo + spread)) for _ in range(nz)]
    den = np.real(np.poly(poles))
    num = np.real(np.poly(zeros)) if zeros else np.array([1.0])
    wc = 10 ** draw(st.floats(lo, lo + spread))
    s = 1j * wc
    k = abs(np.polyval(den, s) / np.polyval(num, s)) * 10 ** draw(st.floats(-0.5, 0.5))
    return k * num, den


def _close(a, b, rel, abs_):
    if math.isinf(b) or math.isinf(a):
        return a == b
    return abs(a - b) <= max(rel * abs(b), abs_)


@pytest.mark.slow
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(loops())
def test_frequency_metrics_match_mpmath(loop):
    num, den = loop
    assume(ref.min_relative_damping(num, den) > 1e-6)
    stable = ref.stability(num, den) < 0
    r = evaluate("stability", open_loop=loop)
    assert _close(r.value[0], ref.stability(num, den), 1e-6, 1e-9 * max(1.0, float(np.abs(np.roots(den)).max())))
    assert r.valid[0]
    gm = evaluate("gain_margin", open_loop=loop)
    want_gm, want_red = ref.gain_margin(num, den)
    assert gm.valid[0] == stable
    assert _close(gm.value[0], want_gm, 1e-6, 1e-6), (gm.value[0], want_gm)
    red = gm.extra["gain_reduction_margin_db"][0]
    assert (math.isnan(red) and math.isnan(want_red)) or _close(red, want_red, 1e-6, 1e-6)
    pm = evaluate("phase_margin", open_loop=loop)
    assert _close(pm.value[0], ref.phase_margin(num, den), 1e-6, 1e-6), (pm.value[0], ref.phase_margin(num, den))
    mc = evaluate("m_circle_peak", open_loop=loop)
    assert _close(mc.value[0], ref.m_circle_peak(num, den), 1e-6, 1e-6)
    bw = evaluate("bandwidth", open_loop=loop)
    assert _close(bw.value[0], ref.bandwidth_hz(num, den), 1e-6, 0.0), (bw.value[0], ref.bandwidth_hz(num, den))


@pytest.mark.slow
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(loops(max_order=7, spread=3.0))
def test_step_metrics_match_mpmath(loop):
    num, den = loop
    assume(ref.min_relative_damping(num, den) > 1e-6 and ref.stability(num, den) < 0)
    tn, td = ref.closed(num, den)
    assume(abs(float(tn[-1] / td[-1])) > 1e-12)
    o = evaluate("overshoot", open_loop=loop)
    s = evaluate("settling_time", open_loop=loop)
    assert o.valid[0] and s.valid[0]
    want_o, _ = ref.overshoot(tn, td)
    assert _close(o.value[0], want_o, 1e-4, 1e-5), (o.value[0], want_o)
    want_s = ref.settling_time(tn, td)
    assert _close(s.value[0], want_s, 1e-4, 0.0), (s.value[0], want_s)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(st.lists(loops(max_order=6, spread=3.0), min_size=2, max_size=5))
def test_a_padded_batch_equals_one_at_a_time(batch):
    k = max(max(n.size, d.size) for n, d in batch)
    num, den = np.zeros((len(batch), k)), np.zeros((len(batch), k))
    for i, (n, d) in enumerate(batch):
        num[i, k - n.size:], den[i, k - d.size:] = n, d
    for metric in ("stability", "bandwidth", "gain_margin", "phase_margin", "m_circle_peak", "overshoot",
                   "settling_time", "steady_state_error"):
        b = evaluate(metric, open_loop=(num, den))
        for i, (n, d) in enumerate(batch):
            one = evaluate(metric, open_loop=(n, d))
            assert b.valid[i] == one.valid[0]
            np.testing.assert_allclose(b.value[i], one.value[0], rtol=1e-9, atol=0, err_msg=metric)
