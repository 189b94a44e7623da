"""Issue 32 (metric API): loops that are not well-posed inputs are refused, each alone.

Improper L (deg num > deg den), ill-posed feedback (deg(den + num) < deg den: L(inf) = -1 exactly),
an improper pre-filter and non-finite coefficients make that loop invalid for every metric, with
the reason (``verification/metrics/screen.py``, docs/metrics.md "Refused loops"); the other rows of
the batch are evaluated exactly as alone (1e-9 relative, the padded-batch tolerance of
tests/test_metrics_exact.py).  A near cancellation of the leading terms is well-posed and is
compared with ``metric_reference`` (mpmath, 60 digits) at the frequency tolerance 1e-6.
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

BOUNDS = {"lower": H.LOWER, "upper": H.UPPER}


def kw_of(metric):
    return BOUNDS if metric == "tracking_envelope" else {}


def every_metric(open_loop, **kw):
    return {m: evaluate(m, open_loop=open_loop, **kw_of(m), **kw) for m in METRICS}


def assert_refused(results, rows, pattern):
    for metric, r in results.items():
        for i in rows:
            assert not r.valid[i], (metric, i)
            assert math.isnan(r.value[i]) and math.isnan(r.at[i]), (metric, i)
            assert r.reason[i] is not None and pattern in r.reason[i], (metric, i, r.reason[i])


def assert_same_as_alone(results, num, den, rows, **kw):
    """Rows ``rows`` of the batch results equal the loop evaluated alone (1e-9 relative)."""
    for metric, r in results.items():
        for i in rows:
            alone = evaluate(metric, open_loop=(num[i], den[i]), **kw_of(metric), **kw)
            assert r.valid[i] == alone.valid[0], (metric, i)
            assert r.reason[i] == alone.reason[0], (metric, i)
            np.testing.assert_allclose(r.value[i], alone.value[0], rtol=1e-9, err_msg=f"{metric} {i}")
            np.testing.assert_allclose(r.at[i], alone.at[0], rtol=1e-9, err_msg=f"{metric} {i}")


def padded(rows):
    k = max(len(r) for r in rows)
    out = np.zeros((len(rows), k))
    for i, r in enumerate(rows):
        out[i, k - len(r):] = r
    return out


# ------------------------------------------------------------------------------ 1. improper L
@pytest.mark.parametrize("extra", [1, 2, 3])
def test_improper_open_loop_is_refused_for_every_metric(extra):
    den = np.polymul([1.0, 2.0], [1.0, 1.0, 4.0])                    # degree 3
    num = np.polymul(np.poly(-np.arange(1.0, extra + 1)), 0.1 * den)   # degree 3 + extra
    res = every_metric((num, den))
    assert_refused(res, [0], f"improper open loop L: deg num {3 + extra} > deg den 3")


def test_improper_is_decided_after_the_leading_zeros():
    # num padded to width 5: deg num 2 = deg den 2 (biproper, valid); deg 3 > 2 (improper)
    num = np.array([[0.0, 0.0, 1.0, 3.0, 2.0], [0.0, 1.0, 1.0, 3.0, 2.0]])
    den = np.array([1.0, 5.0, 6.0])
    res = every_metric((num, den))
    assert res["stability"].valid[0] and res["phase_margin"].valid[0]
    assert_refused(res, [1], "improper open loop L: deg num 3 > deg den 2")


# ------------------------------------------------------------------------------ 2. ill-posed 1 + L
@pytest.mark.parametrize("loop", [
    ([-1.0, -3.0], [1.0, 2.0]),                                       # L = -(s + 3)/(s + 2)
    ([-2.0, -1.0, -5.0], [2.0, 3.0, 1.0]),                            # L(inf) = -1, second order
    ([0.0, 0.0, -4.0, -8.0], [4.0, 1.0]),                             # leading zeros in num
    ([-1.0], [1.0]),                                                  # L = -1: den + num = 0
    ([-0.5, 0.0, 0.0], [0.0, 0.5, 1.0, 2.0]),                         # the loss of two degrees
])
def test_ill_posed_feedback_is_refused_for_every_metric(loop):
    res = every_metric(tuple(np.asarray(c, dtype=float) for c in loop))
    assert_refused(res, [0], "ill-posed feedback: 1 + L loses its leading term")


def test_ill_posed_single_row_broadcast_against_a_batch():
    # num = -(s + 1) for every loop; only the den rows whose leading coefficient is 1 cancel it
    num = np.array([-1.0, -1.0])
    den = np.array([[1.0, 2.0], [2.0, 5.0], [0.0, 1.0], [1.0, 0.5]])
    res = every_metric((num, den))
    assert_refused(res, [0, 3], "deg(den + num) 0 < deg den 1")
    assert res["stability"].valid[1]                                  # L(inf) = -1/2: well-posed
    assert_refused(res, [2], "improper open loop L: deg num 1 > deg den 0")
    assert_same_as_alone(res, np.broadcast_to(num, (4, 2)), den, [1])


def test_near_cancellation_is_well_posed_and_exact():
    # L = -(1 + d)(s + 2)/(s + 1), d = 2^-40: den + num = -d s - (1 + 2d), a pole at -(1 + 2d)/d
    d = 2.0 ** -40
    num, den = np.array([-(1 + d), -2 * (1 + d)]), np.array([1.0, 1.0])
    st_ = evaluate("stability", open_loop=(num, den))
    assert st_.valid[0] and H.close(st_.value[0], ref.stability(num, den), H.FREQ_TOL)
    assert H.close(st_.value[0], -(1 + 2 * d) / d, 1e-12)
    m = evaluate("m_circle_peak", open_loop=(num, den))
    assert m.valid[0] and H.close(m.value[0], ref.m_circle_peak(num, den), H.FREQ_TOL)
    g = evaluate("gain_margin", open_loop=(num, den))
    want, want_red = ref.gain_margin(num, den)
    assert g.value[0] == want == math.inf
    assert H.close(g.extra["gain_reduction_margin_db"][0], want_red, H.FREQ_TOL)


# ------------------------------------------------------------------------------ improper pre-filter
def test_improper_prefilter_is_refused_a_biproper_one_is_not():
    loop = (np.array([10.0]), np.array([1.0, 3.0, 0.0]))
    bad = every_metric(loop, prefilter=(np.array([1.0, 1.0, 1.0]), np.array([0.0, 0.1, 1.0])))
    assert_refused(bad, [0], "improper pre-filter F: deg num 2 > deg den 1")
    good = evaluate("bandwidth", open_loop=loop, prefilter=(np.array([0.5, 1.0]), np.array([0.1, 1.0])))
    assert good.valid[0]


# ------------------------------------------------------------------------------ 4. non-finite rows
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_row_is_invalid_alone(bad):
    loops = [([400.0], [1.0, 30.0, 0.0]), ([1.0, 2.0], [1.0, 3.0, 3.0, 1.0]), ([5.0], [0.1, 1.0, 1.0]),
             ([2.0, 1.0], [0.5, 2.0, 1.0, 0.0])]
    both = padded([n for n, _ in loops] + [d for _, d in loops])      # one width 4
    num, den = both[:4], both[4:]
    num[1, 2] = bad                                   # s^1 of row 1's num
    den[3, 0] = bad                                   # s^3 of row 3's den
    res = every_metric((num, den))
    text = {np.nan: "nan", np.inf: "+inf", -np.inf: "-inf"}[bad]
    assert_refused(res, [1], f"row 1 of open_loop num has non-finite coefficients: {text} at s^1")
    assert_refused(res, [3], f"row 3 of open_loop den has non-finite coefficients: {text} at s^3")
    assert_same_as_alone(res, num, den, [0, 2])


def test_a_non_finite_prefilter_refuses_every_loop_that_uses_it():
    num, den = np.array([[400.0], [100.0]]), np.array([1.0, 30.0, 0.0])
    res = every_metric((num, den), prefilter=(np.array([1.0]), np.array([np.nan, 1.0])))
    assert_refused(res, [0, 1], "row 0 of prefilter den has non-finite coefficients: nan at s^1")


# ------------------------------------------------------------------------------ property tests
@st.composite
def batches(draw):
    """A batch of random loops unlike the paper's: degrees 0-7, coefficient scales 1e-3..1e3, random
    leading-zero padding; some rows made improper, ill-posed (lead num = -lead den) or non-finite.
    Returns (num, den, expected reason pattern per row or None)."""
    n = draw(st.integers(2, 6))
    rows_n, rows_d, expect, kinds = [], [], [], []
    coef = st.floats(-1.0, 1.0).filter(lambda x: abs(x) > 1e-3)
    for _ in range(n):
        dd = draw(st.integers(0, 7))
        kind = draw(st.sampled_from(["proper", "proper", "improper", "ill", "nonfinite"]))
        dn = dd + draw(st.integers(1, 3)) if kind == "improper" else draw(st.integers(0, dd))
        if kind == "ill":
            dn = dd
        scale = 10.0 ** draw(st.floats(-3.0, 3.0))
        den = np.array([draw(coef) * scale for _ in range(dd + 1)])
        num = np.array([draw(coef) * scale for _ in range(dn + 1)])
        if kind == "ill":
            num[0] = -den[0]
        elif dn == dd and num[0] == -den[0]:
            num[0] *= 0.5
        pattern = {"proper": None, "improper": f"improper open loop L: deg num {dn} > deg den {dd}",
                   "ill": "ill-posed feedback", "nonfinite": None}[kind]
        rows_n.append(num)
        rows_d.append(den)
        expect.append(pattern)
        kinds.append(kind)
    k = max(len(r) for r in rows_n + rows_d) + draw(st.integers(0, 2))        # extra padding
    num, den = np.zeros((n, k)), np.zeros((n, k))
    for i in range(n):
        num[i, k - len(rows_n[i]):], den[i, k - len(rows_d[i]):] = rows_n[i], rows_d[i]
    for i in range(n):
        if kinds[i] == "nonfinite" or (expect[i] is None and draw(st.integers(0, 4)) == 0):
            which, col = draw(st.sampled_from(["num", "den"])), draw(st.integers(0, k - 1))
            (num if which == "num" else den)[i, col] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
            expect[i] = f"row {i} of open_loop {which} has non-finite coefficients"
    return num, den, expect


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(batches(), st.sampled_from(METRICS))
def test_refused_rows_are_exactly_the_ill_posed_ones_and_the_others_are_unaffected(case, metric):
    num, den, expect = case
    r = evaluate(metric, open_loop=(num, den), **kw_of(metric))
    for i, pattern in enumerate(expect):
        if pattern is not None:
            assert not r.valid[i] and math.isnan(r.value[i]) and pattern in r.reason[i], (i, r.reason[i])
        else:
            assert r.reason[i] is None or not any(w in r.reason[i] for w in ("improper", "ill-posed", "non-finite"))
    ok = [i for i, p in enumerate(expect) if p is None]
    assert_same_as_alone({metric: r}, num, den, ok)


def test_a_prefilter_of_one_row_per_loop_refuses_only_its_loop():
    num, den = np.array([[1.0], [2.0], [3.0]]), np.array([[1.0, 1.0], [1.0, 2.0], [1.0, 3.0]])
    fn, fd = np.array([[1.0], [2.0], [1.0]]), np.array([[1.0, 3.0], [np.inf, 4.0], [1.0, 5.0]])
    for metric in ("stability", "bandwidth", "overshoot"):
        r = evaluate(metric, open_loop=(num, den), prefilter=(fn, fd))
        assert not r.valid[1] and "row 1 of prefilter den has non-finite coefficients: +inf at s^1" in r.reason[1]
        for i in (0, 2):
            alone = evaluate(metric, open_loop=(num[i], den[i]), prefilter=(fn[i], fd[i]))
            assert r.valid[i] == alone.valid[0] and r.value[i] == pytest.approx(alone.value[0], rel=1e-9)
    with pytest.raises(ValueError, match="prefilter has 2 rows for 3 loops"):
        evaluate("stability", open_loop=(num, den), prefilter=(fn[:2], fd[:2]))
