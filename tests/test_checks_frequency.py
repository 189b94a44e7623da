"""Tests of the frequency-domain checks against python-control on single samples, analytic
values and synthetic rigs (notch pre-filter for the dip-below-3-dB case, controller gain x 2.5
for an unstable loop, x 0.562 for several gain crossings, a double lag for a gain-reduction
crossing)."""
from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlsq import models
from dlsq.models.tf import RationalTF, second_order
from dlsq.verification.catalog import get_check
from dlsq.verification.metrics import polynomials

#: The checks are tested against references on the previous calibration (docs/calibration.md
#: section 6): its loops have the structures these tests need (a mid-band sag below -3 dB,
#: non-monotone |L|, a vertex made unstable by G x 2.5). The default rig is covered by
#: tests/test_checks_speed_equivalence.py and tests/test_calibration.py.
RIG = models.load_rig("nam-hong-2002-on-bound")
VERTICES = RIG.box.vertices()
LABELS = RIG.box.vertex_labels()
UNIT = st.tuples(*[st.floats(0.0, 1.0)] * 3)


def _tfs(rig, sample):
    lp = rig.loops(np.asarray(sample, dtype=float)[None, :])
    loop = control.tf(lp.open_num[0].tolist(), lp.open_den[0].tolist())
    closed = control.tf(lp.closed_num[0].tolist(), lp.closed_den[0].tolist())
    return loop, closed


def _pc_margins(loop):
    """python-control over all crossings: (gain-increase margin dB, phase margin deg)."""
    gm, pm, _, _, _, _ = control.stability_margins(loop, returnall=True)
    gm = np.asarray(gm, dtype=float)
    inc = gm[gm > 1.0]                       # 1/|L| > 1: a gain-increase margin
    return 20 * np.log10(inc.min()), np.asarray(pm, dtype=float).min()


def _scaled_rig(factor):
    """The default rig with the controller G multiplied by ``factor``."""
    g = RIG.controller
    return dataclasses.replace(RIG, controller=dataclasses.replace(g, num=tuple(factor * c for c in g.num)))


def _unstable_rig():
    # G x 2.5 = +7.96 dB: above the 6.58 dB gain margin of vertex Kq+/wn+/z- and below the 8.33 dB
    # of the next vertex (Kq-/wn+/z-) on the calibrated rig (python-control; asserted in
    # test_checks_poles.test_unstable_loop_has_positive_rightmost_pole): exactly that vertex is unstable.
    return _scaled_rig(2.5)


# ---------------------------------------------------------------------------------------------
@pytest.mark.check("bandwidth")
def test_bandwidth_matches_python_control_at_vertices():
    m = get_check("bandwidth")(RIG, VERTICES, target="closed_loop")
    assert m.valid.all()
    for i, v in enumerate(VERTICES):
        _, closed = _tfs(RIG, v)
        ref_hz = control.bandwidth(closed) / (2 * np.pi)
        assert m.values[i] == pytest.approx(ref_hz, rel=1e-6), LABELS[i]   # both root-refined
        assert m.at_rad_s[i] == pytest.approx(2 * np.pi * m.values[i])
    # the paper's 35 Hz spec is missed at some vertices on the calibrated rig (6.5-40.4 Hz): the
    # check reports it, it does not hide it
    assert m.values.min() < 35.0 < m.values.max()


@pytest.mark.check("bandwidth")
@settings(max_examples=12, deadline=None)
@given(UNIT)
def test_bandwidth_matches_python_control_inside_the_box(u):
    x = RIG.box.from_unit_cube(np.array(u))
    m = get_check("bandwidth")(RIG, x[None, :], target="closed_loop")
    _, closed = _tfs(RIG, x)
    assert m.values[0] == pytest.approx(control.bandwidth(closed) / (2 * np.pi), rel=1e-6)


def _first_and_last_crossing(closed, w):
    """Brute force on the grid w: the first frequency where |T| < |T(0)| - 3 dB, and the start of
    the last run below that level (the final roll-off crossing); equal if |T| never recovers."""
    mag = 20 * np.log10(np.abs(closed(1j * w)))
    below = mag < 20 * np.log10(abs(control.dcgain(closed))) - 3.0
    last_above = below.size - 1 - np.argmax(~below[::-1])
    return w[np.argmax(below)], w[min(last_above + 1, w.size - 1)], below


@pytest.mark.check("bandwidth")
def test_bandwidth_first_crossing_of_a_narrow_dip():
    # Pre-filter with a notch at 100 rad/s (depth zeta_z/zeta_p = 0.1, -20 dB): |T| dips below
    # -3 dB around 100 rad/s and recovers; the bandwidth is the FIRST crossing (< 100 rad/s),
    # not the 40.4 Hz roll-off of vertex Kq+/wn-/z- (whose |T| stays above -3 dB up to there
    # without the notch: asserted).  Reference: python-control's bandwidth (first crossing,
    # refined) and a brute-force scan on 2e5 points.
    x = VERTICES[LABELS.index("Kq+/wn-/z-")]
    _, plain = _tfs(RIG, x)
    assert control.bandwidth(plain) / (2 * np.pi) > 35.0
    notch_num, notch_den = second_order(100.0, 0.02), second_order(100.0, 0.2)
    f = RIG.prefilter
    pre = RationalTF(tuple(np.polymul(f.num_array, notch_num)), tuple(np.polymul(f.den_array, notch_den)))
    rig = dataclasses.replace(RIG, prefilter=pre)
    m = get_check("bandwidth")(rig, x[None, :], target="closed_loop")
    assert m.valid[0]
    _, closed = _tfs(rig, x)
    w = np.linspace(1.0, 100.0, 200_001)
    first, _, _ = _first_and_last_crossing(closed, w)
    assert m.at_rad_s[0] == pytest.approx(first, abs=2 * (w[1] - w[0]))
    assert m.values[0] == pytest.approx(control.bandwidth(closed) / (2 * np.pi), rel=1e-6)
    assert m.at_rad_s[0] < 100.0


@pytest.mark.check("bandwidth")
def test_bandwidth_is_the_first_crossing_of_the_calibrated_mid_band_sag():
    # On the calibrated rig |T| of vertex Kq-/wn-/z- sags to -3.4 dB between ~45 and ~120 rad/s,
    # comes back above |T(0)| - 3 dB (to about -2.7 dB near 150 rad/s) and finally crosses it at
    # 210 rad/s (33.5 Hz, brute force).  The bandwidth is the FIRST crossing (7.25 Hz), as defined
    # (and as python-control defines it); the final roll-off crossing is not the metric (here it
    # would miss the 35 Hz requirement too).  Reference: python-control bandwidth and a
    # brute-force scan on 2e5 points.
    x = VERTICES[LABELS.index("Kq-/wn-/z-")]
    _, closed = _tfs(RIG, x)
    w = np.linspace(1.0, 1000.0, 200_001)
    first, last, below = _first_and_last_crossing(closed, w)
    assert below[-1] and last > 2 * first                # |T| recovers in between (roll-off later)
    m = get_check("bandwidth")(RIG, x[None, :], target="closed_loop")
    assert m.valid[0]
    assert m.at_rad_s[0] == pytest.approx(first, abs=2 * (w[1] - w[0]))
    assert m.values[0] == pytest.approx(control.bandwidth(closed) / (2 * np.pi), rel=1e-6)
    assert m.values[0] < 10.0 and last > 4 * first       # 7.25 Hz reported; final crossing 33.5 Hz


@pytest.mark.check("bandwidth")
def test_bandwidth_of_a_first_order_response():
    # Analytic: L = a/s closes to T = a/(s + a); |T| = 1/sqrt(1 + (w/a)^2) is drop_db (3 dB by the
    # check's definition, not 3.0103) down at w = a sqrt(10^(drop/10) - 1).
    from dlsq.verification.metrics import evaluate
    a = 250.0
    for drop in (3.0, 10 * np.log10(2.0), 6.0):
        r = evaluate("bandwidth", open_loop=([a], [1.0, 0.0]), drop_db=drop)
        w = a * np.sqrt(10 ** (drop / 10) - 1)
        assert r.valid[0]
        assert r.value[0] == pytest.approx(w / (2 * np.pi), rel=1e-12)
        assert r.at[0] == pytest.approx(w, rel=1e-12)


@pytest.mark.check("bandwidth")
@pytest.mark.check("gain_margin")
@pytest.mark.check("phase_margin")
@pytest.mark.check("m_circle_peak")
@pytest.mark.check("tracking_envelope")
@pytest.mark.check("steady_state_error")
def test_unstable_samples_are_invalid_with_the_pole_in_the_reason():
    rig = _unstable_rig()
    i = LABELS.index("Kq+/wn+/z-")
    stable = get_check("stability")(rig, VERTICES, target="closed_loop").values < 0
    assert not stable[i] and stable.sum() == 7              # the construction (see _unstable_rig)
    for name, target in [("bandwidth", "closed_loop"), ("gain_margin", "open_loop"),
                         ("phase_margin", "open_loop"), ("m_circle_peak", "complementary"),
                         ("tracking_envelope", "closed_loop"), ("steady_state_error", "closed_loop")]:
        m = get_check(name)(rig, VERTICES, target=target)
        assert not m.valid[i], name
        assert m.reasons[i].startswith("closed loop unstable: rightmost pole +"), name
        assert (m.valid == stable).all() if name != "bandwidth" else not (m.valid & ~stable).any()


# ---------------------------------------------------------------------------------------------
@pytest.mark.check("steady_state_error")
def test_steady_state_error_is_the_dc_gain_error():
    m = get_check("steady_state_error")(RIG, VERTICES, target="closed_loop")
    for i, v in enumerate(VERTICES):
        _, closed = _tfs(RIG, v)
        assert m.values[i] == pytest.approx(100 * abs(1 - control.dcgain(closed)), rel=1e-9)
    # analytic: T(0) = F(0) L(0)/(1 + L(0)) with F(0) = 1
    lp = RIG.loops(VERTICES)
    l0 = lp.open_num[:, -1] / lp.open_den[:, -1]
    np.testing.assert_allclose(m.values, 100 / (1 + l0), rtol=1e-9)


# ---------------------------------------------------------------------------------------------
@pytest.mark.check("gain_margin")
@pytest.mark.check("phase_margin")
def test_margins_match_python_control_at_vertices():
    gm = get_check("gain_margin")(RIG, VERTICES, target="open_loop")
    pm = get_check("phase_margin")(RIG, VERTICES, target="open_loop")
    assert gm.valid.all() and pm.valid.all()
    for i, v in enumerate(VERTICES):
        loop, _ = _tfs(RIG, v)
        ref_gm, ref_pm = _pc_margins(loop)
        assert gm.values[i] == pytest.approx(ref_gm, abs=1e-6), LABELS[i]      # dB
        assert pm.values[i] == pytest.approx(ref_pm, abs=1e-6), LABELS[i]      # deg
    # on the calibrated rig every vertex has exactly one gain and one phase crossing
    # (python-control agrees); several crossings: test_phase_margin_is_the_smallest_over_several_gain_crossings
    assert (pm.extra["gain_crossings"] == 1).all() and (gm.extra["phase_crossings"] == 1).all()
    for v in VERTICES:
        gms, pms, _, _, _, _ = control.stability_margins(_tfs(RIG, v)[0], returnall=True)
        assert len(pms) == 1 and len(gms) == 1


@pytest.mark.check("phase_margin")
@pytest.mark.check("gain_margin")
def test_phase_margin_is_the_smallest_over_several_gain_crossings():
    # |L| of the calibrated rig is not monotone between 100 and 500 rad/s: at vertex Kq+/wn+/z- it
    # has a local minimum of 3.37 dB near 123 rad/s and a local maximum of 6.31 dB near 419 rad/s
    # (asserted below on a dense grid).  With G x 10^(-5/20) = 0.562 both extrema move across
    # 0 dB (-1.63 and +1.31 dB), so that vertex has THREE gain crossings; every other vertex keeps
    # its extrema >= 0.4 dB away from 0 dB (no crossing that a grid could miss).
    # Reference: python-control stability_margins(returnall=True), all crossings.
    factor = 10 ** (-5.0 / 20)
    rig = _scaled_rig(factor)
    k = LABELS.index("Kq+/wn+/z-")
    w = np.logspace(2, np.log10(600), 20001)
    g = 20 * np.log10(np.abs(_tfs(RIG, VERTICES[k])[0](1j * w)))
    inner = g[(w > 110) & (w < 140)].min(), g[(w > 350) & (w < 500)].max()
    assert inner[0] + 20 * np.log10(factor) < -1.0 and inner[1] + 20 * np.log10(factor) > 1.0
    pm = get_check("phase_margin")(rig, VERTICES, target="open_loop")
    gm = get_check("gain_margin")(rig, VERTICES, target="open_loop")
    assert pm.valid.all() and gm.valid.all()
    for i, v in enumerate(VERTICES):
        loop, _ = _tfs(rig, v)
        ref_gm, ref_pm = _pc_margins(loop)
        _, pms, _, _, wps, _ = control.stability_margins(loop, returnall=True)
        assert pm.extra["gain_crossings"][i] == len(pms), LABELS[i]
        assert pm.values[i] == pytest.approx(ref_pm, abs=1e-6), LABELS[i]      # deg
        assert gm.values[i] == pytest.approx(ref_gm, abs=1e-6), LABELS[i]      # dB
        assert pm.at_rad_s[i] == pytest.approx(np.asarray(wps)[np.argmin(pms)], rel=1e-6), LABELS[i]
    assert pm.extra["gain_crossings"][k] == 3


@pytest.mark.check("gain_margin")
@pytest.mark.check("phase_margin")
@settings(max_examples=12, deadline=None)
@given(UNIT)
def test_margins_match_python_control_inside_the_box(u):
    x = RIG.box.from_unit_cube(np.array(u))
    loop, _ = _tfs(RIG, x)
    ref_gm, ref_pm = _pc_margins(loop)
    assert get_check("gain_margin")(RIG, x[None, :], target="open_loop").values[0] == pytest.approx(ref_gm, abs=1e-6)
    assert get_check("phase_margin")(RIG, x[None, :], target="open_loop").values[0] == pytest.approx(ref_pm, abs=1e-6)


@pytest.mark.check("gain_margin")
def test_gain_reduction_crossing_is_not_a_gain_increase_margin():
    # A conditionally stable loop: the controller gets a double lag-lead ((s+30)/(s+1))^2 (x 900
    # = +59 dB at DC, -> 1 above ~300 rad/s, up to 139 deg of lag near 5.5 rad/s).  At vertex
    # Kq-/wn-/z- the phase of L then crosses -180 deg twice at low frequency with |L| > 1 (1.48 rad/s,
    # |L| = +79 dB, and 18.5 rad/s, |L| = +20.3 dB: gain-REDUCTION margins), and once near
    # 1.29 krad/s with |L| < 1 (the gain-increase margin, 17.8 dB); the loop is still stable
    # (the two low-frequency crossings of the negative real axis left of -1 cancel in the Nyquist
    # count; asserted from python-control's closed-loop poles).  Reference: python-control returnall.
    g = RIG.controller
    lag_num = np.polymul([1.0, 30.0], [1.0, 30.0])
    lag_den = np.polymul([1.0, 1.0], [1.0, 1.0])
    c = RationalTF(tuple(np.polymul(g.num_array, lag_num)), tuple(np.polymul(g.den_array, lag_den)))
    rig = dataclasses.replace(RIG, controller=c)
    x = VERTICES[:1]
    m = get_check("gain_margin")(rig, x, target="open_loop")
    loop, _ = _tfs(rig, x[0])
    assert control.poles(control.feedback(loop, 1)).real.max() < 0      # stable, conditionally
    assert m.valid[0]
    gms, _, _, wgs, _, _ = control.stability_margins(loop, returnall=True)
    gms = np.asarray(gms, dtype=float)
    assert (gms < 1).sum() == 2 and (gms > 1).sum() == 1  # both kinds of crossing exist
    assert m.values[0] == pytest.approx(20 * np.log10(gms[gms > 1].min()), abs=1e-6)
    assert m.at_rad_s[0] == pytest.approx(np.asarray(wgs)[gms > 1][0], rel=1e-6)
    # the smaller of the two reductions (the crossing with the smaller |L| is reached first)
    assert m.extra["gain_reduction_margin_db"][0] == pytest.approx(-20 * np.log10(gms[gms < 1].max()), abs=1e-6)
    assert m.extra["phase_crossings"][0] == gms.size


# ---------------------------------------------------------------------------------------------
def _dense_peak(h, w):
    mag = 20 * np.log10(np.abs(h))
    j = np.argmax(mag)
    return mag[j], w[j]


@pytest.mark.check("m_circle_peak")
def test_m_circle_peak_matches_a_dense_python_control_scan():
    m = get_check("m_circle_peak")(RIG, VERTICES, target="complementary")
    assert m.valid.all()
    for i, v in enumerate(VERTICES):
        loop, _ = _tfs(RIG, v)
        comp = control.feedback(loop, 1)
        w0 = m.at_rad_s[i]
        # the supremum over 0 <= w < inf: at w = 0 when |L/(1+L)| falls from DC on
        w = np.linspace(0.97 * w0, 1.03 * w0, 20001) if w0 > 1.0 else np.linspace(0.0, 1.0, 2001)
        ref, at = _dense_peak(comp(1j * w), w)
        # tolerance 1e-6 dB: python-control evaluates the degree-8 polynomials, we the factors
        assert m.values[i] == pytest.approx(ref, abs=1e-6), LABELS[i]
    k = LABELS.index("Kq+/wn+/z-")
    assert m.values[k] > 2.0     # the 2 dB M-circle spec is violated at this vertex (3.32 dB, calibrated rig)


@pytest.mark.check("tracking_envelope")
def test_tracking_envelope_matches_a_dense_python_control_scan():
    m = get_check("tracking_envelope")(RIG, VERTICES, target="closed_loop")
    w = np.logspace(-1, np.log10(2 * np.pi * 200), 200_001)
    tl = 20 * np.log10(np.abs(RIG.lower_bound.to_control()(1j * w)))
    tu = 20 * np.log10(np.abs(RIG.upper_bound.to_control()(1j * w)))
    for i, v in enumerate(VERTICES):
        _, closed = _tfs(RIG, v)
        t = 20 * np.log10(np.abs(closed(1j * w)))
        e = np.maximum(tl - t, t - tu)
        j = np.argmax(e)
        # tolerance 1e-3 dB (dense grid spacing 4e-5 in log10 w)
        assert m.values[i] == pytest.approx(e[j], abs=1e-3), LABELS[i]
        assert m.extra["side"][i] == ("below T_L" if tl[j] - t[j] >= t[j] - tu[j] else "above T_U")
    assert m.at_rad_s.max() <= 2 * np.pi * 200 * (1 + 1e-12)


def test_coefficient_evaluation_matches_the_factor_wise_response():
    # the metrics evaluate the loop polynomials (Horner at jw); the models evaluate the physics
    # factor by factor: they agree to 1e-11 relative over six decades on every vertex
    w = np.logspace(-1, 5, 300)
    fr = RIG.frequency_response(VERTICES, w)
    lp = RIG.loops(VERTICES)
    n, m = VERTICES.shape[0], w.size
    rows = np.repeat(np.arange(n), m)
    s = 1j * np.tile(w, n)

    def tf(num, den):
        return (polynomials.polyval_rows(num, rows, s) / polynomials.polyval_rows(den, rows, s)).reshape(n, m)

    np.testing.assert_allclose(tf(lp.open_num, lp.open_den), fr.open_loop, rtol=1e-11)
    np.testing.assert_allclose(tf(lp.open_num, lp.char_poly), fr.complementary, rtol=1e-11)
    np.testing.assert_allclose(tf(lp.closed_num, lp.closed_den), fr.closed_loop, rtol=1e-11)
    np.testing.assert_allclose(tf(lp.sens_num, lp.sens_den), fr.sensitivity, rtol=1e-11)


@pytest.mark.check("phase_margin")
@pytest.mark.check("gain_margin")
def test_margins_without_a_gain_crossing():
    # Controller gain x 1e-3: |L| < 1 at every frequency (|L(0)| = 0.128 at Kq-; python-control
    # finds no gain crossing either, asserted below), so there is no gain
    # crossing: PM is +inf (no phase lag can destabilise the loop: the metric is unbounded), valid;
    # GM still follows python-control (all crossings).
    g = RIG.controller
    rig = dataclasses.replace(RIG, controller=dataclasses.replace(g, num=tuple(1e-3 * c for c in g.num)))
    x = VERTICES[:2]
    pm = get_check("phase_margin")(rig, x, target="open_loop")
    gm = get_check("gain_margin")(rig, x, target="open_loop")
    assert pm.valid.all() and np.isposinf(pm.values).all() and (pm.extra["gain_crossings"] == 0).all()
    assert np.isnan(pm.at_rad_s).all()
    for i in range(2):
        loop, _ = _tfs(rig, x[i])
        gms, pms, _, _, _, _ = control.stability_margins(loop, returnall=True)
        assert len(pms) == 0                                  # python-control: no gain crossing either
        gms = np.asarray(gms, dtype=float)
        assert gm.values[i] == pytest.approx(20 * np.log10(gms[gms > 1].min()), abs=1e-6)
