"""The exact metric API on every failing class of issue 10, against independent references.

References: analytic second-order formulas, and ``metric_reference`` (mpmath: high-precision
polynomial roots and a dense-grid + mpmath-refined step response, no shared code).  Tolerances:
1e-6 relative for frequency metrics, 1e-4 relative for step metrics.
"""
from __future__ import annotations

import math

import metric_reference as ref
import numpy as np
import pytest

from dlsq.verification.metrics import MARGINAL_TOLERANCE, METRICS, evaluate


def as_loop(tn, td):
    """L = tn/(td - tn): unity feedback around it is exactly T = tn/td."""
    k = max(len(tn), len(td))
    n, d = np.zeros(k), np.zeros(k)
    n[k - len(tn):], d[k - len(td):] = tn, td
    return n, d - n


def second_order(wn, z, k=1.0):
    return np.array([k * wn * wn]), np.array([1.0, 2 * z * wn, wn * wn])


def one(metric, loop, **kw):
    r = evaluate(metric, open_loop=loop, **kw)
    assert len(r) == 1 and r.value.shape == r.valid.shape == r.at.shape == (1,)
    return r


def approx(a, b, rel, abs_=0.0):
    return a == pytest.approx(b, rel=rel, abs=abs_)


def analytic_overshoot(z):
    return 100.0 * math.exp(-math.pi * z / math.sqrt(1 - z * z))


# ------------------------------------------------------------------------------------ step classes
def test_settling_time_last_exit_late_in_a_slow_tail():
    # a slow doublet (pole 0.1, zero 0.104 rad/s) leaves a 3.8 % tail: the last exit is ~6 s late
    tn = np.polymul([1 / 0.104, 1.0], second_order(50.0, 0.6)[0])
    td = np.polymul([1 / 0.1, 1.0], second_order(50.0, 0.6)[1])
    r = one("settling_time", as_loop(tn, td))
    want = ref.settling_time(ref._mp(tn), ref._mp(td))
    assert r.valid[0] and want > 1.0
    assert approx(r.value[0], want, 1e-4) and approx(r.at[0], want, 1e-4)


def test_overshoot_peak_late_in_a_slow_tail():
    # zero below the pole of a slow doublet: the response creeps above T(0) and peaks late
    tn = np.polymul([1 / 0.09, 1.0], [1.0])
    td = np.polymul([1 / 0.1, 1.0], np.polymul([1 / 30.0, 1.0], [1 / 300.0, 1.0]))
    r = one("overshoot", as_loop(tn, td))
    want, tp = ref.overshoot(ref._mp(tn), ref._mp(td))
    assert r.valid[0] and want > 1.0
    assert approx(r.value[0], want, 1e-4) and approx(r.at[0], tp, 1e-4)


@pytest.mark.parametrize("wn", [3e4, 1e6, 0.05])
def test_overshoot_of_a_loop_faster_or_slower_than_any_fixed_step(wn):
    z = 0.3
    r = one("overshoot", as_loop(*second_order(wn, z)))
    assert r.valid[0] and approx(r.value[0], analytic_overshoot(z), 1e-6)
    assert approx(r.at[0], math.pi / (wn * math.sqrt(1 - z * z)), 1e-6)


def test_overshoot_with_negative_dc_gain():
    z = 0.4
    tn, td = second_order(200.0, z, k=-0.8)
    r = one("overshoot", as_loop(tn, td))
    assert r.valid[0] and approx(r.value[0], analytic_overshoot(z), 1e-6)
    e = one("steady_state_error", as_loop(tn, td))
    assert approx(e.value[0], 180.0, 1e-12)


def test_overshoot_and_settling_of_a_biproper_t():
    tn = np.array([0.3, 2 * 0.2 * 40.0, 1600.0])
    td = np.array([1.0, 2 * 0.2 * 40.0, 1600.0])
    loop = as_loop(tn, td)
    o, s = one("overshoot", loop), one("settling_time", loop)
    want_o, _ = ref.overshoot(ref._mp(tn), ref._mp(td))
    want_s = ref.settling_time(ref._mp(tn), ref._mp(td))
    assert o.valid[0] and s.valid[0]
    assert approx(o.value[0], want_o, 1e-4) and approx(s.value[0], want_s, 1e-4)


def test_biproper_t_starting_above_the_band():
    # y(0+) = 1.5 > T(0) = 1: the overshoot is the jump itself (at t = 0)
    tn, td = np.array([1.5, 10.0]), np.array([1.0, 10.0])
    o = one("overshoot", as_loop(tn, td))
    assert approx(o.value[0], 50.0, 1e-9) and o.at[0] == 0.0
    s = one("settling_time", as_loop(tn, td))
    assert approx(s.value[0], math.log(0.5 / 0.02) / 10.0, 1e-9)


# ------------------------------------------------------------------------------- frequency classes
def test_gain_margin_when_l0_is_negative():
    # L = -0.5/(s/10 + 1): closed loop pole -5; a gain of 2 puts a pole at s = 0 (w = 0 crossing)
    loop = (np.array([-0.5]), np.array([0.1, 1.0]))
    r = one("gain_margin", loop)
    assert r.valid[0] and approx(r.value[0], 20 * math.log10(2.0), 1e-9) and r.at[0] == 0.0


def test_biproper_loop_without_phase_crossing_has_infinite_gain_margin():
    loop = (np.array([2.0, 2.0]), np.array([1.0, 3.0]))         # L = 2 (s+1)/(s+3) > 0 on the axis
    r = one("gain_margin", loop)
    assert r.valid[0] and np.isposinf(r.value[0]) and np.isnan(r.at[0])


def test_gain_margin_at_infinity_of_a_biproper_loop():
    # L = -0.25 (s - 4)/(s + 1): L(0) = 1 > 0, L(inf) = -0.25 -> k = 4 sends a pole through infinity
    loop = (np.array([-0.25, 1.0]), np.array([1.0, 1.0]))
    r = one("gain_margin", loop)
    want, _ = ref.gain_margin(*loop)
    assert approx(r.value[0], want, 1e-9)


def test_phase_margin_without_gain_crossing_is_unbounded():
    r = one("phase_margin", (np.array([0.5]), np.array([1.0, 1.0])))
    assert r.valid[0] and np.isposinf(r.value[0])


@pytest.mark.parametrize("wn,z", [(0.02, 0.05), (0.05, 0.2), (1e6, 0.3)])
def test_phase_margin_at_any_crossover(wn, z):
    # L = wn^2/(s (s + 2 z wn)): PM = atan(2 z / sqrt(sqrt(1 + 4 z^4) - 2 z^2)) at wc = wn sqrt(...)
    loop = (np.array([wn * wn]), np.array([1.0, 2 * z * wn, 0.0]))
    r = one("phase_margin", loop)
    x = math.sqrt(math.sqrt(1 + 4 * z ** 4) - 2 * z * z)
    assert r.valid[0] and approx(r.value[0], math.degrees(math.atan(2 * z / x)), 1e-9)
    assert approx(r.at[0], wn * x, 1e-9)


def test_crossover_above_1e5_rad_s():
    # L = 4 / (s/a + 1)^3, a = 1e6: phase crossing sqrt(3) a, |L| = 1/2 there -> GM 6.02 dB
    a = 1e6
    loop = (np.array([4.0]), np.polymul(np.polymul([1 / a, 1.0], [1 / a, 1.0]), [1 / a, 1.0]))
    g = one("gain_margin", loop)
    assert approx(g.value[0], 20 * math.log10(2.0), 1e-9) and approx(g.at[0], math.sqrt(3) * a, 1e-9)
    m = one("m_circle_peak", loop)
    assert approx(m.value[0], ref.m_circle_peak(*loop), 1e-6) and m.value[0] > 5.0
    o = one("overshoot", loop)
    tn, td = ref.closed(*loop)
    assert approx(o.value[0], ref.overshoot(tn, td)[0], 1e-4) and o.value[0] > 50.0


def test_bandwidth_finds_a_notch_narrower_than_any_grid():
    # T = low-pass(1000 rad/s) x notch at 100 rad/s (zeta 1e-3 / 1e-2): the first -3 dB is in the notch
    wz = 100.0
    tn = np.polymul([1e6], [1.0, 2e-3 * wz, wz * wz])
    td = np.polymul([1.0, 1400.0, 1e6], [1.0, 2e-2 * wz, wz * wz])
    r = one("bandwidth", as_loop(tn, td))
    want = ref.bandwidth_hz(*as_loop(tn, td))
    assert r.valid[0] and approx(r.value[0], want, 1e-9) and abs(r.value[0] - 15.9) < 0.5


def test_m_circle_peak_of_a_narrow_resonance_beside_a_broad_one():
    # C = T1 T2: a broad resonance at 500 rad/s (zeta 0.3) and a narrow one at 700 (zeta 0.01 over 0.05)
    tn = np.polymul([250000.0], [1.0, 2 * 0.05 * 700.0, 490000.0])
    td = np.polymul([1.0, 300.0, 250000.0], [1.0, 2 * 0.01 * 700.0, 490000.0])
    r = one("m_circle_peak", as_loop(tn, td))
    want = ref.m_circle_peak(*as_loop(tn, td))
    assert approx(r.value[0], want, 1e-6) and abs(r.at[0] - 700.0) < 5.0


def test_tracking_envelope_matches_reference():
    tn, td = second_order(300.0, 0.5)
    lower = (np.array([200.0 ** 2]), np.array([1.0, 2 * 0.9 * 200.0, 200.0 ** 2]))
    upper = (np.array([1.05 * 400.0 ** 2]), np.array([1.0, 2 * 0.4 * 400.0, 400.0 ** 2]))
    r = one("tracking_envelope", as_loop(tn, td), lower=lower, upper=upper, band_hz=100.0)
    want = ref.envelope_db(*as_loop(tn, td), ((1.0,), (1.0,)), lower, upper, 100.0)
    assert approx(r.value[0], want, 1e-6, 1e-9)


# ---------------------------------------------------------------------------------- marginal loops
@pytest.mark.parametrize("loop", [
    (np.array([400.0]), np.array([1.0, 0.0, 0.0])),            # L = 400/s^2: char s^2 + 400, poles +/- 20j
    (np.array([1.0, 1.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0])),  # char s^3 + s^2 + s + 1 = (s + 1)(s^2 + 1)
    (np.array([1.0, 0.0]), np.array([1.0, 1.0, 0.0])),         # char s^2 + 2 s: a closed-loop pole at 0
])
def test_marginal_closed_loop_is_not_stable_and_invalidates_every_metric(loop):
    num, den = loop
    pole = evaluate("stability", open_loop=(num, den))
    assert abs(pole.value[0]) <= MARGINAL_TOLERANCE * 20 and not pole.valid[0] and "marginal" in pole.reason[0]
    lower = upper = (np.array([1.0]), np.array([1.0, 1.0]))
    for metric in METRICS:
        kw = {"lower": lower, "upper": upper} if metric == "tracking_envelope" else {}
        r = evaluate(metric, open_loop=(num, den), **kw)
        assert not r.valid[0], metric
        assert "marginal" in r.reason[0], metric


def test_unstable_loop_invalidates_every_metric_but_stability():
    loop = (np.array([4.0]), np.polymul(np.polymul([1.0, 1.0], [1.0, 1.0]), [1.0, 1.0]) * 0.1)
    assert ref.stability(*loop) > 0
    for metric in METRICS:
        kw = {"lower": loop, "upper": loop} if metric == "tracking_envelope" else {}
        r = evaluate(metric, open_loop=loop, **kw)
        assert r.valid[0] == (metric == "stability"), metric


# ------------------------------------------------------------------------------------------- batch
def _class_loops():
    a = 1e6
    return [
        (np.array([-0.5]), np.array([0.1, 1.0])),
        (np.array([2.0, 2.0]), np.array([1.0, 3.0])),
        (np.array([0.02 ** 2]), np.array([1.0, 2 * 0.05 * 0.02, 0.0])),
        (np.array([4.0]), np.polymul(np.polymul([1 / a, 1.0], [1 / a, 1.0]), [1 / a, 1.0])),
        as_loop(np.polymul([1e6], [1.0, 0.2, 1e4]), np.polymul([1.0, 1400.0, 1e6], [1.0, 2.0, 1e4])),
        as_loop(np.array([0.3, 16.0, 1600.0]), np.array([1.0, 16.0, 1600.0])),
        as_loop(*second_order(3e4, 0.3)),
        as_loop(*second_order(200.0, 0.4, k=-0.8)),
        (np.array([400.0]), np.array([1.0, 0.0, 0.0])),
    ]


def test_batch_with_padding_equals_one_at_a_time():
    loops = _class_loops()
    k = max(max(n.size, d.size) for n, d in loops)
    num = np.zeros((len(loops), k))
    den = np.zeros((len(loops), k))
    for i, (n, d) in enumerate(loops):
        num[i, k - n.size:], den[i, k - d.size:] = n, d
    lower = (np.array([1.0]), np.array([0.01, 1.0]))
    upper = (np.array([1.2]), np.array([0.001, 1.0]))
    for metric in METRICS:
        kw = {"lower": lower, "upper": upper} if metric == "tracking_envelope" else {}
        batch = evaluate(metric, open_loop=(num, den), **kw)
        for i, (n, d) in enumerate(loops):
            single = evaluate(metric, open_loop=(n, d), **kw)
            assert batch.valid[i] == single.valid[0], (metric, i)
            np.testing.assert_allclose(batch.value[i], single.value[0], rtol=1e-9, err_msg=f"{metric} {i}")
            np.testing.assert_allclose(batch.at[i], single.at[0], rtol=1e-9, err_msg=f"{metric} {i}")


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown metric"):
        evaluate("nope", open_loop=([1.0], [1.0, 1.0]))
    with pytest.raises(ValueError, match="lower num has non-finite"):      # a bound: common to every loop
        evaluate("tracking_envelope", open_loop=([1.0], [1.0, 1.0]), lower=([np.nan], [1.0]), upper=([1.0], [1.0]))
    r = evaluate("stability", open_loop=([np.nan], [1.0, 1.0]))          # a loop: that loop refused
    assert not r.valid[0] and "row 0 of open_loop num" in r.reason[0] and "nan at s^0" in r.reason[0]
    with pytest.raises(ValueError, match="unknown option"):
        evaluate("stability", open_loop=([1.0], [1.0, 1.0]), drop_db=3)
    with pytest.raises(ValueError, match="lower"):
        evaluate("tracking_envelope", open_loop=([1.0], [1.0, 1.0]))


class _StubRig:
    """Just what the check adapters use: loops(x) (one fixed loop per sample), prefilter, bounds."""

    prefilter = None

    def __init__(self, num, den):
        from dlsq.models.tf import RationalTF

        self.num, self.den = np.asarray(num, float), np.asarray(den, float)
        self.lower_bound = self.upper_bound = RationalTF((1.0,), (1.0, 1.0))

    def loops(self, x):
        from dlsq.models.loop import feedback_loops

        n = len(x)
        return feedback_loops(np.tile(self.num, (n, 1)), np.tile(self.den, (n, 1)))


def test_marginal_loops_fail_every_registered_check():
    from dlsq.verification.catalog import get_check

    rig = _StubRig([400.0], [1.0, 0.0, 0.0])
    x = np.ones((2, 3))
    for metric in METRICS:
        spec = get_check(metric)
        m = spec(rig, x, target=spec.targets[0])
        assert not m.valid.any(), metric
        assert all("marginal" in r for r in m.reasons), metric
