"""Issue 24: exact metrics on hard loops (light damping, high order, repeated poles, notches, wide
time scales, tiny coefficients) and a batch that one row cannot break.

Every value is compared with ``metric_reference`` (mpmath, 60 digits, shares no code with the
kernel): 1e-6 relative for the frequency metrics and the stability value, 1e-4 for the step
metrics, validity equal.  The reproducers are the issue's; the Hypothesis families
(tests/hard_loops.py) generate each class.
"""
from __future__ import annotations

import math

import hard_loops as H
import metric_reference as ref
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dlsq.verification.metrics import METRICS, evaluate

LOWER, UPPER = H.LOWER, H.UPPER
NO_PRE = ((1.0,), (1.0,))


def one(metric, loop, **kw):
    if metric == "tracking_envelope":
        kw = {"lower": LOWER, "upper": UPPER, **kw}
    r = evaluate(metric, open_loop=loop, **kw)
    assert len(r) == 1
    return r


def rel_close(a, b, rel):
    return H.close(float(a), float(b), rel)


# ------------------------------------------------------------------------- 1. refinement converges
C1 = ([0.0054214063935067915, 0.011423937771193828, 1.477727592356469, 3.092828239374409, 99.19215240568796,
       206.01234356207866],
      [6.24495841906627e-07, 2.9297570604873702e-05, 0.0002330330925194654, 0.010852557744784691,
       0.021641303725051266, 1.0, 0.0])
C1_TRACK = ([-1.2925226309043245, 576.1874612996463, 1.0],
            [0.0008934536542543463, 0.16270682841738401, 4.630911089460383, 19.776067265688425, 0.0])


def test_m_circle_peak_of_a_closed_loop_damped_to_1e_4():
    # closed-loop zeta ~ 9e-5: the eigenvalue candidate is 8.5e-7 off the stationary point
    r = one("m_circle_peak", C1)
    want = ref.m_circle_peak(*C1)
    assert r.valid[0] and rel_close(r.value[0], want, 1e-6) and abs(want - 15.8187) < 1e-3
    assert r.at[0] == pytest.approx(12.3611, abs=1e-4)


def test_tracking_envelope_refined_up_to_the_band_edge():
    r = one("tracking_envelope", C1_TRACK, band_hz=200.0)
    want = ref.envelope_db(*C1_TRACK, NO_PRE, LOWER, UPPER, 200.0)
    assert r.valid[0] and rel_close(r.value[0], want, 1e-6) and abs(want - 43.5827) < 1e-3


# ---------------------------------------------------------- 2. real roots that come back complex
@pytest.mark.slow
@pytest.mark.parametrize("gain", [2.0, 30.0])
def test_three_resonance_pairs_between_25_and_35_rad_s(gain):
    # an order-15 loop with three lightly damped anti-resonance / resonance pairs in 25-35 rad/s: the
    # stationary-point polynomials have clusters of real roots there that the companion eigenvalues
    # return complex (the former kernel: envelope 48.46 dB at gain 2, 25.35 dB at gain 30)
    num, den = np.array([1.0]), np.array([1.0, 0.0])
    for wz, wp, zp, zz in ((26.0, 27.5, 2e-3, 1e-3), (29.5, 31.0, 1e-3, 3e-3), (33.0, 34.5, 5e-3, 1e-3)):
        num = np.polymul(num, H.pair(wz, zz))
        den = np.polymul(den, H.pair(wp, zp))
    for p in (300.0, 900.0, 2500.0, 8000.0, 20000.0, 60000.0, 150000.0, 400000.0):
        den = np.polymul(den, [1.0 / p, 1.0])
    loop = (gain * num, den)
    assert H.reference_stable(*loop)
    assert H.check_frequency(*loop, metrics=("stability", "tracking_envelope", "gain_margin")) == []


# ---------------------------------------------------------------- 3. two close crossings, one pair
def test_bandwidth_dip_7e_6_below_the_level():
    loop = ([2.8016990145444273e-10, 1.1926569140445497e-08, 1.900478425111365e-05, 0.000808048429962895,
             0.40973587788880816, 17.39919107792804, 2841.7070585988527, 120521.13546264663],
            [1.0225022695420248e-16, 4.9442807445677433e-14, 8.598370450296416e-12, 4.156064026461964e-09,
             2.3374340273370336e-07, 0.00011293077701316473, 0.002070781256216511, 1.0, 0.0])
    r = one("bandwidth", loop)
    want = ref.bandwidth_hz(*loop)
    assert r.valid[0] and rel_close(r.value[0], want, 1e-6) and abs(want - 20.2712) < 1e-3


# -------------------------------------------------------------------- 4. zeros of T on the jw axis
def test_ideal_notch_in_the_band_makes_the_envelope_unbounded():
    loop = ([2000 / 600 ** 2, 0.0, 2000.0], np.polymul([1.0, 0.0], np.polymul([1 / 3000, 1.0], [1 / 5000, 1.0])))
    assert math.isinf(ref.envelope_db(*loop, NO_PRE, LOWER, UPPER, 200.0))
    r = one("tracking_envelope", loop)
    assert r.valid[0] and np.isposinf(r.value[0]) and r.at[0] == pytest.approx(600.0, rel=1e-12)
    # beyond the band the notch does not count
    r = one("tracking_envelope", loop, band_hz=50.0)
    want = ref.envelope_db(*loop, NO_PRE, LOWER, UPPER, 50.0)
    assert np.isfinite(r.value[0]) and rel_close(r.value[0], want, 1e-6)


def test_notch_rounded_off_the_axis_has_its_finite_peak():
    # (s^2/wn^2 + 1)(s/a + 1) expanded in floats: the zeros sit ~1e-16 off the axis, |T_L/T| ~ 1e16
    # (a second lag keeps L proper: an improper L is refused, issue 32)
    num = 20.0 * np.polymul([1 / 40.0 ** 2, 0.0, 1.0], [1 / 7.0, 1.0])
    loop = (num, np.polymul(np.polymul([1.0, 0.0], [1 / 300.0, 1.0]), [1 / 3000.0, 1.0]))
    want = ref.envelope_db(*loop, NO_PRE, LOWER, UPPER, 200.0)
    r = one("tracking_envelope", loop)
    assert r.valid[0] and rel_close(r.value[0], want, 1e-6)
    gm, want_gm = one("gain_margin", loop), ref.gain_margin(*loop)
    assert rel_close(gm.value[0], want_gm[0], 1e-6)


def test_prefilter_notch_is_on_the_axis_factor_wise():
    # the zero is in F's numerator: T's numerator F num_L is a float product, the zero stays exact
    loop = (np.array([50.0]), np.array([1 / 400.0, 1.0, 0.0]))
    pre = (np.array([1 / 80.0 ** 2, 0.0, 1.0]), np.array([1 / 80.0 ** 2, 2 * 0.5 / 80.0, 1.0]))
    r = one("tracking_envelope", loop, prefilter=pre)
    assert r.valid[0] and np.isposinf(r.value[0]) and ref.envelope_db(*loop, pre, LOWER, UPPER, 200.0) == math.inf


# ---------------------------------------------------------------------------- 5. repeated poles
@pytest.mark.parametrize("den,num", [
    ([1.0, 4.0, 6.0, 4.0, 0.0], [1.0]),                                  # closed loop (s + 1)^4 exactly
    (np.polysub(np.real(np.poly([-1.3] * 4 + [-5.0, -20.0])), [2.0]), [2.0]),   # (s + 1.3)^4 rounded: split
    (np.polysub(np.real(np.poly([-2.0] * 3)), [8.0]), [8.0]),              # (s + 2)^3
])
def test_stability_of_repeated_closed_loop_poles(den, num):
    r = one("stability", (np.asarray(num), np.asarray(den)))
    want = ref.stability(num, den)
    assert r.valid[0] and rel_close(r.value[0], want, 1e-6)


def test_step_metrics_of_a_fourfold_pole():
    tn, td = [1.0], [1.0, 4.0, 6.0, 4.0, 1.0]
    bad, refused = H.check_step(tn, td)
    assert bad == [] and refused == []


# ------------------------------------------------------------------- 6. command overshoot, T(0) < 0
def test_command_overshoot_with_negative_dc_gain_is_sup_y():
    loop, pre = ([-0.5, 1.0], [0.2, 1.2, 1.0]), ([-1.0], [1.0])
    r = one("overshoot", loop, prefilter=pre, reference="command")
    tn, td = ref.closed(*loop, pre=pre)
    want, tp = ref.overshoot(tn, td, reference="command")
    assert r.valid[0] and rel_close(r.value[0], want, 1e-4) and abs(want - (-73.728)) < 1e-3
    # at / peak_value describe the same supremum of y (the early positive bump of the RHP zero)
    assert r.at[0] == pytest.approx(tp, rel=1e-4)
    assert r.extra["peak_value"][0] == pytest.approx(1.0 + want / 100.0, rel=1e-4)
    fv = one("overshoot", loop, prefilter=pre)
    assert rel_close(fv.value[0], ref.overshoot(tn, td)[0], 1e-4)


# ---------------------------------------------------------- 7. rows that cannot be gridded / scaled
ZETA_1E6 = ([0.9], [2e-4, 0.010000004, 0.0200002, 0.1])       # closed loop: -50 and -1e-5 +/- 10j
# two slow pairs damped to ~1e-6 (10 and 13 rad/s) beside a fast pole: no single-mode tail
TWO_SLOW = H.as_loop([1.0], np.polymul(np.polymul([1 / 50.0, 1.0], H.pair(10.0, 1e-6)), H.pair(13.0, 2e-6)))


@pytest.mark.parametrize("metric,opts", [("overshoot", {}), ("overshoot", {"reference": "command"}),
                                         ("settling_time", {})])
def test_a_zeta_1e_6_mode_is_answered_exactly(metric, opts):
    # 42.8 million grid points: gridded until the fast pole dies, the single slow pair's tail in
    # closed form (the reference: a dense window in mpmath, see metric_reference.LONG_GRID)
    r = one(metric, ZETA_1E6, **opts)
    tn, td = ref.closed(*ZETA_1E6)
    want = ref.overshoot(tn, td, **opts)[0] if metric == "overshoot" else ref.settling_time(tn, td)
    assert r.valid[0] and rel_close(r.value[0], want, 1e-4)


@pytest.mark.parametrize("metric", ["overshoot", "settling_time"])
def test_two_slow_modes_too_long_to_grid_are_invalid_with_a_reason(metric):
    r = one(metric, TWO_SLOW)
    assert not r.valid[0] and "grid points" in r.reason[0] and np.isnan(r.value[0])


@pytest.mark.slow
def test_degree_16_loop_with_coefficients_down_to_1e_70():
    poles = 10 ** np.linspace(4.2, 5.2, 15)
    den = np.array([1.0, 0.0])
    for p in poles:
        den = np.polymul(den, [1.0 / p, 1.0])
    loop = (np.array([300.0]), den)
    pre = (np.array([1.0]), np.array([1 / 500.0, 1.0]))
    assert abs(den[0]) < 1e-69
    r = one("tracking_envelope", loop, prefilter=pre)
    want = ref.envelope_db(*loop, pre, LOWER, UPPER, 200.0)
    assert r.valid[0] == H.reference_stable(*loop)
    if r.valid[0]:
        assert rel_close(r.value[0], want, 1e-6)
    for metric in METRICS:
        assert len(one(metric, loop, prefilter=pre)) == 1


# ------------------------------------------------------------------------------ 8. static loops
def test_static_loop_has_no_poles_and_is_stable():
    r = one("stability", ([0.5], [1.0]))
    assert r.valid[0] and np.isneginf(r.value[0]) and np.isnan(r.at[0])


def test_l_equal_minus_1_at_infinity_is_ill_posed():
    # L(inf) = -1 exactly: 1 + L = 1.5/(s + 1) loses its leading term, (1 + L)^-1 is improper; the
    # loop is refused for every metric (issue 32) -- formerly k = 1 at w -> inf, neither margin
    loop = ([-1.0, 0.5], [1.0, 1.0])
    for metric in METRICS:
        r = one(metric, loop)
        assert not r.valid[0] and "ill-posed feedback" in r.reason[0], metric


# ------------------------------------------------------------------------------------- 9. batches
def _stack(loops):
    k = max(max(len(n), len(d)) for n, d in loops)
    num, den = np.zeros((len(loops), k)), np.zeros((len(loops), k))
    for i, (n, d) in enumerate(loops):
        num[i, k - len(n):], den[i, k - len(d):] = n, d
    return num, den


@pytest.mark.slow
def test_one_awkward_row_never_breaks_the_batch():
    loops = [C1, ZETA_1E6, (np.array([4.0]), np.array([0.1, 1.0, 0.0])), ([0.5], [1.0]),
             ([1.0], [1.0, 4.0, 6.0, 4.0, 0.0]), TWO_SLOW]
    num, den = _stack(loops)
    for metric in METRICS:
        kw = {"lower": LOWER, "upper": UPPER} if metric == "tracking_envelope" else {}
        batch = evaluate(metric, open_loop=(num, den), **kw)
        for i, loop in enumerate(loops):
            single = one(metric, loop)
            assert batch.valid[i] == single.valid[0], (metric, i)
            assert batch.reason[i] == single.reason[0], (metric, i)
            np.testing.assert_allclose(batch.value[i], single.value[0], rtol=1e-9, err_msg=f"{metric} {i}")
        if metric in ("overshoot", "settling_time"):
            assert not batch.valid[5] and batch.valid[1], metric


def test_a_matrix_exponential_row_costs_the_same_in_a_batch(monkeypatch):
    # (s+1)^4 needs the matrix exponential; the other row a long grid (poles 0.05 and 2e4 rad/s).
    # The cost that grew with batching (issue 24: 5.95 s vs 0.05 s) is the number of points at which
    # the matrix exponential is evaluated: it must not depend on the batch (a deterministic count,
    # not a wall-clock time on a shared machine)
    from dlsq.verification.metrics.step_response import ModalStep

    loops = [H.as_loop([1.0], [1.0, 4.0, 6.0, 4.0, 1.0]),
             H.as_loop([1.0], np.polymul([1 / 2e4, 1.0], np.polymul([1 / 0.05, 1.0], [1 / 300.0, 1.0])))]
    num, den = _stack(loops)
    points = []
    real = ModalStep._expm_points

    def counted(self, rows, t, derivative):
        points.append(np.size(t))
        return real(self, rows, t, derivative)

    monkeypatch.setattr(ModalStep, "_expm_points", counted)
    for metric in ("overshoot", "settling_time"):
        points.clear()
        singles = [one(metric, loop) for loop in loops]
        n_single = sum(points)
        points.clear()
        batch = evaluate(metric, open_loop=(num, den))
        n_batch = sum(points)
        for i, s in enumerate(singles):
            np.testing.assert_allclose(batch.value[i], s.value[0], rtol=1e-9)
        assert 0 < n_batch <= n_single, (metric, n_batch, n_single)


# ----------------------------------------------------------------------------- Hypothesis families
def family(n):
    return settings(max_examples=n, deadline=None, suppress_health_check=list(HealthCheck), database=None)


@pytest.mark.slow
@family(10)
@given(H.resonant_loops())
def test_family_resonance_and_anti_resonance_pairs(loop):
    if ref.min_relative_damping(*loop) > 1e-6:
        assert H.check_frequency(*loop) == []


@pytest.mark.slow
@family(15)
@given(H.notch_loops())
def test_family_ideal_notches(loop):
    if ref.min_relative_damping(*loop) > 1e-6:
        assert H.check_frequency(*loop) == []


@pytest.mark.slow
@family(4)
@given(H.high_order_loops(), st.integers(0, 4))
def test_family_high_order_and_tiny_coefficients(loop, k):
    # k > 0: the same loop in units of 10^k rad/s (coefficients down to ~1e-60)
    loop = H.scaled(loop, 10.0 ** k) if k else loop
    if ref.min_relative_damping(*loop) > 1e-6:
        assert H.check_frequency(*loop) == []


@pytest.mark.slow
@family(6)
@given(H.repeated_pole_closed_loops())
def test_family_repeated_poles(case):
    tn, td = case
    bad, refused = H.check_step(tn, td)
    assert bad == [] and refused == []
    loop = H.as_loop(tn, td)
    r = one("stability", loop)
    assert r.valid[0] and H.close(r.value[0], ref.stability(*loop), 1e-6, 1e-12)


@pytest.mark.slow
@family(10)
@given(H.negative_dc_cases())
def test_family_negative_dc_gain(case):
    loop, pre = case
    if not H.reference_stable(*loop, pre[1]):
        return
    bad, refused = H.check_step(None, None, pre=(loop, pre))
    assert bad == [] and refused == []


@pytest.mark.slow
@family(10)
@given(H.wide_time_scale_closed_loops())
def test_family_very_wide_time_scales(case):
    tn, td = case
    bad, refused = H.check_step(tn, td)
    assert bad == []
    assert all("grid points" in why for _, why in refused)


# ------------------------------------------------------- exact pole-zero cancellation of a cluster
K_CLUSTER = 7.07106774e7
CLUSTER_DEN = np.polymul(np.poly([-1.0] * 4), [1.0, 100.0, 1e8])
C_CANCEL = (K_CLUSTER * np.poly([-1.0] * 5), CLUSTER_DEN)        # closed loop: 4-fold cluster near -1
C_TANGENT = (50.00000025 * np.polymul(np.poly([1.0] * 3), np.poly([-1.0] * 2)),
             np.array([1.0, 10003.01, 30104.03, 40304.03, 40303.01, 30101.0, 10000.0]))


def _poles_at(num, den, dps):
    """Closed-loop poles of the float polynomial den + num (exact sum) by mpmath.polyroots at ``dps``
    digits: a check of the 60-digit reference at higher precision."""
    import mpmath as mp
    k = max(len(num), len(den))
    with mp.workdps(dps):
        c = [mp.mpf(0)] * k
        for p in (num, den):
            for i, x in enumerate(p):
                c[k - len(p) + i] += mp.mpf(float(x))
        return [complex(r) for r in mp.polyroots(c[::-1], maxsteps=4000, extraprec=8 * dps, asc=True)]


def test_reference_poles_of_a_cancelled_cluster_hold_at_150_digits():
    got = [complex(p) for p in ref.poles(*C_CANCEL)]
    want = _poles_at(*C_CANCEL, 150)
    assert len(got) == len(want) == 6
    for w in want:                                        # every pole matched, to 12 digits
        assert min(abs(g - w) for g in got) <= 1e-12 * abs(w)
    assert abs(ref.stability(*C_CANCEL) + 0.99999666) < 1e-7       # not -1: rounding splits the cluster


@pytest.mark.slow
def test_stability_of_a_fourfold_cluster_left_by_an_exact_cancellation():
    # the companion eigenvalues of the cluster are spread 0.6 % although the cluster is 7e-6 wide
    r = one("stability", C_CANCEL)
    assert r.valid[0] and rel_close(r.value[0], ref.stability(*C_CANCEL), 1e-6)
    assert H.check_frequency(*C_CANCEL) == []


def test_a_slow_pole_far_below_the_fastest_is_not_at_the_origin():
    # closed-loop poles -0.0697 and -7.07e7 (ratio 1e-9): a pole at the origin is decided exactly (the
    # constant coefficient of den + num is zero), not by its modulus
    num, den = K_CLUSTER * np.polymul(np.poly([1.0] * 3), np.poly([-1.0] * 2)), CLUSTER_DEN
    r = one("stability", (num, den))
    assert r.valid[0] and rel_close(r.value[0], ref.stability(num, den), 1e-6)
    assert r.value[0] > 0 and "unstable" in evaluate("phase_margin", open_loop=(num, den)).reason[0]


@pytest.mark.slow
def test_gain_touching_1_within_the_float_evaluation_error_is_no_crossing():
    # max |L| = 1 - 4.5e-15 near 1 rad/s: float samples change sign spuriously, the accurate ones not
    assert ref.phase_margin(*C_TANGENT) == math.inf
    assert one("phase_margin", C_TANGENT).value[0] == math.inf
    assert H.check_frequency(*C_TANGENT) == []


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), database=None)
@given(H.cancelled_cluster_loops())
def test_family_cancelled_repeated_poles(loop):
    if ref.min_relative_damping(*loop) > 1e-6:
        assert H.check_frequency(*loop, metrics=("stability", "gain_margin", "phase_margin", "m_circle_peak",
                                                 "bandwidth")) == []


@pytest.mark.parametrize("num,want", [
    ([0.5, 2.0, 3.0, 2.0, 0.5], 180.0),         # L = 0.5 (s+1)^2 / (s^2+s+1): max |L| = 1 exactly, at L = +1
    ([0.5, 1.0, 0.0, -1.0, -0.5], -90.0),       # L = 0.5 (s+1)(s-1) / (s^2+s+1): touches 1 at L = j
])
def test_gain_touching_1_exactly_is_a_gain_crossing(num, want):
    den = [1.0, 3.0, 4.0, 3.0, 1.0]                 # (s+1)^2 (s^2+s+1), cancelled by (s+1)^2 in num
    assert ref.phase_margin(num, den) == pytest.approx(want, abs=1e-9)
    r = one("phase_margin", (num, den))
    assert r.valid[0] and r.value[0] == pytest.approx(want, abs=1e-6) and r.at[0] == pytest.approx(1.0, rel=1e-7)


def test_gain_identically_1_has_no_phase_margin():
    loop = ([1.0, 4.0, 6.0, 4.0, 1.0], [1.0, 4.0, 6.0, 4.0, 1.0])
    assert ref.gain_identically_one(*loop)
    r = one("phase_margin", loop)
    assert not r.valid[0] and "every frequency" in r.reason[0]


# ------------------------------------------- clusters whose true roots are a complex pair; |L| = 1 +- ulps
def test_stability_of_a_cluster_whose_eigenvalues_are_real_but_roots_a_complex_pair():
    # closed loop: -1016.4 and a 3-cluster near -17.356 whose companion eigenvalues come back real while
    # two of its roots are a pair -17.355898 +- 1.1e-5 j; Durand-Kerner started on the real axis stays
    # there (the old re-solve failed and fell back to the centroid, -17.35671: 5e-5 off)
    loop = ([999.0575984970784, 52021.0627578009, 902914.5628783538, 5223875.758840317],
            [1.0, 69.42603185819988, 1807.4902101095167, 20914.478766770615, 90750.57898638674])
    r = one("stability", loop)
    assert r.valid[0] and rel_close(r.value[0], ref.stability(*loop), 1e-9)
    assert rel_close(r.value[0], -17.3558981018893635526, 1e-12)


@pytest.mark.parametrize("ulps", [-3, -1, 1, 2])
@pytest.mark.parametrize("poles", [[-1.0, -3.0], [-0.5, -40.0, -1e3]])
def test_gain_a_few_ulps_from_1_at_every_frequency_has_no_crossing(ulps, poles):
    # L = k (2 - s)/(s + 2) (all-pass, L(0) = k) times cancelled factors: |L| = k at every w, k = 1 +- a few
    # ulps; the float samples of log|L| change sign anywhere and the float |N|^2 - |D|^2 cancels to zero,
    # but in exact arithmetic |L| never equals 1
    eps = np.finfo(float).eps
    k = 1.0 + ulps * (eps if ulps > 0 else eps / 2)
    common = np.poly(poles)
    num = k * np.polymul([-1.0, 2.0], common)
    den = np.polymul([1.0, 2.0], common)
    r = one("phase_margin", (num, den))
    if ulps < 0:        # closed-loop leading coefficient (1 - k) > 0: stable (a pole near -2e16 rad/s)
        assert H.reference_stable(num, den) and ref.phase_margin(num, den) == math.inf
        assert r.valid[0] and r.value[0] == math.inf
    else:               # 1 - k < 0: a real pole near +2e16 rad/s
        assert not H.reference_stable(num, den)
        assert not r.valid[0] and "unstable" in r.reason[0]


@family(12)
@given(k_ulps=st.integers(-40, 40).filter(lambda v: v != 0), w=st.floats(0.1, 1e3),
       extra=st.lists(st.floats(0.1, 1e3), min_size=0, max_size=2))
def test_family_constant_gain_near_1(k_ulps, w, extra):
    # |L| = |k| constant (all-pass (w - s)/(w + s) and cancelled poles): PM is +inf for |k| < 1
    k = 1.0 - abs(k_ulps) * np.finfo(float).eps / 2
    common = np.poly([-x for x in extra]) if extra else np.array([1.0])
    num = k * np.polymul([-1.0, w], common)
    den = np.polymul([1.0, w], common)
    assert ref.phase_margin(num, den) == math.inf
    r = one("phase_margin", (num, den))
    assert r.valid[0] and r.value[0] == math.inf


@pytest.mark.parametrize("loop", [
    ([0.00019999999999997797, 0.0, -0.00019999999999997797], [1.0, 2.0002, 2.0004, 2.0002, 1.0]),
    ([0.020000000000000018, 0.0, -0.020000000000000018], [1.0, 2.02, 2.04, 2.02, 1.0]),   # a Hypothesis find
])
def test_phase_margin_at_the_branch_cut_is_the_wrapped_minimum(loop):
    # L = c (s^2 - 1) / ((s^2 + 2c s + 1)(s + 1)^2): two gain crossings next to w = 1.  In the float
    # coefficients (exact rationals) 2 c = a2 - 2 and a1 = a3, so g(1) = 0 and L(j) = +1 exactly
    # (checked with Fractions below): angle L = 0, 180 + 0 = 180 at that crossing.  The other one has
    # L = e^(j theta), theta > 0: 180 + theta wraps to theta - 180, the minimum (-179.98854 for c = 2e-4).
    # (The 60-digit reference root u = 1 is off by ~1e-60: the angle there, ~1e-49 deg of either sign,
    # is below its resolution and taken as 0 by metric_reference; the kernel decides it in Arb.)
    from fractions import Fraction

    c, a1, a2, a3 = (Fraction(x) for x in (loop[0][0], loop[1][3], loop[1][2], loop[1][1]))
    assert a1 == a3 and -2 * c / (2 - a2) == 1                     # L(j1) = N(j)/D(j) = +1 exactly
    r = one("phase_margin", loop)
    assert r.valid[0] and r.extra["gain_crossings"][0] == 2
    w_other = min(float(w) for w in ref._positive(ref._add(ref._abs2(ref._mp(loop[0])),
                                                           ref._scale(ref._abs2(ref._mp(loop[1])), -1))))
    lv = ref._ev(ref._mp(loop[0]), 1j * w_other) / ref._ev(ref._mp(loop[1]), 1j * w_other)
    want = float(ref.mp.degrees(ref.mp.arg(lv))) - 180.0          # angle L > 0 there: 180 + angle - 360
    assert w_other < 1.0 and rel_close(r.value[0], want, 1e-12) and rel_close(ref.phase_margin(*loop), want, 1e-12)
    assert rel_close(r.at[0], w_other, 1e-13)


def test_settling_of_a_pair_split_1e_8_from_critical_damping():
    # T = 316.2 / (s^2 + 35.566 s + 316.2): poles -17.7828 +- 1.07e-7 j (residues ~8e7 that cancel);
    # settling = (1 + x) e^-x = 0.02 at x = a t, to 40 digits 0.32806552609129618
    tn, td = np.array([316.22776601683796]), np.array([1.0, 35.56558820077846, 316.22776601683796])
    r = one("settling_time", H.as_loop(tn, td))
    assert r.valid[0] and rel_close(r.value[0], 0.3280655260912961841, 1e-9)
    assert H.check_step(tn, td) == ([], [])


def test_command_overshoot_peak_before_the_first_grid_point():
    # T = F L/(1+L) with F = -1/(s+1), L = (1 - 0.237 s)/(s^2 + s): relative degree 2, so y'(0) = 0 and its
    # float value (-3e-16) has the wrong sign; sup y = 0.0059596 at 0.41172 s lies before the first grid
    # point (0.499 s) and was missed (-99.482 % instead of -99.404 %); 40-digit value from mpmath
    loop = (np.array([-0.23713737056616555, 1.0]), np.array([1.0, 1.0, 0.0]))
    pre = (np.array([-1.0]), np.array([1.0, 1.0]))
    r = evaluate("overshoot", open_loop=loop, prefilter=pre, reference="command")
    assert r.valid[0] and rel_close(r.value[0], 100 * (0.005959615973688326694 - 1), 1e-9)
    assert rel_close(r.extra["peak_time_s"][0], 0.4117147878762254466, 1e-9)
    assert H.check_step(None, None, pre=(loop, pre)) == ([], [])


@pytest.mark.slow
@pytest.mark.parametrize("a,c", [(2, 6), (3, 5), (1, 7), (5, 11)])
@pytest.mark.parametrize("k,w0", [(0.375, 1.0), (0.375, 8.0), (0.25, 0.25), (0.25, 64.0)])
def test_phase_with_a_triple_root_at_minus_180(a, c, k, w0):
    # L = -k (s^2 + a s + 1)(s^2 + c s + 1)/(s^2 + b s + 1)^2 in units of w0, b = 2ac/(a+c) (exact): the
    # phase passes -180 deg at w0 with zero slope (an inflection: a triple root of the phase-crossing
    # polynomial) where |L| = k ac/b^2, so the gain margin is -20 log10(k ac/b^2) there, below the
    # -20 log10 k of w = 0 (k ac/b^2 < 1 for these k); the reference's exact square-free path (Fractions)
    # must keep the root's sign. A triple root is located to ~eps^(1/3): ``at`` to 1e-4
    b = 2.0 * a * c / (a + c)

    def sc(p):
        return np.asarray(p, float) * w0 ** np.arange(len(p))
    num, den = -k * np.polymul(sc([1, a, 1]), sc([1, c, 1])), np.polymul(sc([1, b, 1]), sc([1, b, 1]))
    want = -20.0 * math.log10(k * a * c / b ** 2)
    assert ref.gain_margin(num, den)[0] == pytest.approx(want, rel=1e-12)
    r = one("gain_margin", (num, den))
    assert r.valid[0] and rel_close(r.value[0], want, 1e-9) and rel_close(r.at[0], w0, 1e-4)
    assert H.check_frequency(num, den) == []


@pytest.mark.slow
@family(10)
@given(H.resonant_loops(), H.prefilters())
def test_family_prefiltered_bandwidth_and_tracking(loop, pre):
    # the factor-wise path of T = F L/(1+L): resonant loops with a lag, lead, resonant, notch or double-lag
    # pre-filter (DC gain +-1, 0.98, 1.02) against the reference's T built from the exact factors
    num, den = loop
    if not H.reference_stable(num, den, pre[1]) or ref.min_relative_damping(num, den, pre[1]) < 1e-6:
        return
    for metric, want in (("bandwidth", ref.bandwidth_hz(num, den, pre)),
                         ("tracking_envelope", ref.envelope_db(num, den, pre, H.LOWER, H.UPPER, 200.0))):
        kw = {"lower": H.LOWER, "upper": H.UPPER} if metric == "tracking_envelope" else {}
        r = evaluate(metric, open_loop=(num, den), prefilter=pre, **kw)
        assert r.valid[0] and H.close(float(r.value[0]), want, H.FREQ_TOL, 1e-6), (metric, r.value[0], want)


def test_a_flat_gain_crossing_far_below_the_poles_is_kept():
    # L = 31622778.34/((s + 1e4)(s + 3162.3)): |L(0)| = 1 + 5.5e-8, a gain crossing near 1 rad/s where
    # log|L| has slope 1.1e-7 and its float rounding (~2e-15) moves the float root by ~2e-8: the 40-digit
    # re-decision of a crossing flat at |L| = 1 must widen its bracket beyond that (it once dropped it: +inf)
    loop = ([31622778.34093648], [1.0, 1.3162277660168380e+04, 3.1622776601683795e+07])
    want = ref.phase_margin(*loop)
    assert want == pytest.approx(179.976151906, abs=1e-8)
    r = one("phase_margin", loop)
    assert r.valid[0] and rel_close(r.value[0], want, 1e-9)
