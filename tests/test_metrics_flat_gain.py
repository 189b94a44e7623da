"""Issue 32 (metric API): gain crossings where |L(jw)| is flat at 1 (to 1e-9 and closer).

There, the float crossing is uncertain by (evaluation error)/(slope of log|L|) ~ 1e-16/1e-9, and
the scan sees sign changes of rounding noise; such rows are decided on the exact rational
coefficients (``verification/metrics/frequency_gain.py``, ``gain_exact.py``).  References:

* constructed loops with dyadic coefficients whose g(u) = |N|^2 - |D|^2 is linear or quadratic in
  u: the crossings in closed form (``Fraction`` coefficients, the root by mpmath at 50 digits), also
  times a common factor P where the float products are exact (checked: |L| is then unchanged),
  else against ``metric_reference`` on the rounded products; the crossing frequency must agree to
  1e-12 relative, the number of crossings exactly, the phase margin to 1e-9 deg;
* Hypothesis loops N = D + delta M (random degrees 1-7, scales 1e-2..1e3, delta 1e-6..1e-14),
  against ``metric_reference`` (mpmath polyroots of g at 60 digits): crossings to 1e-12, their
  number exactly, the phase margin to 1e-9 deg.
"""
from __future__ import annotations

import itertools
import math
from fractions import Fraction

import hard_loops as H
import metric_reference as ref
import mpmath as mp
import numpy as np
import pytest
from hypothesis import example, HealthCheck, given, settings
from hypothesis import strategies as st

from dlsq.verification.metrics import evaluate

CROSSING_TOL = 1e-12          # relative, the crossing frequency
PM_TOL = 1e-9                 # deg, the phase margin (|d PM / d ln w| ~ 1e-7 deg here: flat phase too)

#: exact common factors: (s + 1)(s + 2), a lightly damped pair s^2 + s/4 + 16 times (s + 1/8)
COMMON = [np.array([1.0]), np.array([1.0, 3.0, 2.0]), np.polymul([1.0, 0.25, 16.0], [1.0, 0.125])]


def g_exact(num, den):
    """g(u) = |num(jw)|^2 - |den(jw)|^2 as Fractions, ascending in u."""
    def abs2(c):
        a = [Fraction(float(x)) for x in reversed(list(c))]
        e = [a[i] * (-1) ** (i // 2) for i in range(0, len(a), 2)]
        o = [a[i] * (-1) ** (i // 2) for i in range(1, len(a), 2)]
        out = [Fraction(0)] * (len(a) + 1)
        for i, x in enumerate(e):
            for j, y in enumerate(e):
                out[i + j] += x * y
        for i, x in enumerate(o):
            for j, y in enumerate(o):
                out[i + j + 1] += x * y
        return out
    gn, gd = abs2(num), abs2(den)
    k = max(len(gn), len(gd))
    return [(gn[i] if i < len(gn) else 0) - (gd[i] if i < len(gd) else 0) for i in range(k)]


def with_common(base, common):
    """(num P, den P, crossings): in closed form (from the base loop) where the float products are
    exact (checked with Fractions: |L| is then exactly the base loop's), else from the 60-digit
    reference on the rounded products."""
    out = []
    exact = True
    for c in base:
        prod = np.polymul(c, common)
        a, b = [Fraction(float(x)) for x in c], [Fraction(float(x)) for x in common]
        want = [sum(a[i] * b[k - i] for i in range(len(a)) if 0 <= k - i < len(b)) for k in range(len(prod))]
        exact &= [Fraction(float(x)) for x in prod] == want
        out.append(prod)
    num, den = out
    return num, den, closed_form_crossings(*base) if exact else reference_crossings(num, den)


def closed_form_crossings(num, den):
    """w > 0 of the roots of g (degree <= 2 in u: the loop without its common factor), 50 digits."""
    g = g_exact(num, den)
    while g and g[-1] == 0:
        g.pop()
    with mp.workdps(50):
        c = [mp.mpf(x.numerator) / x.denominator for x in g]
        if len(c) == 2:
            us = [-c[0] / c[1]]
        elif len(c) == 3:
            disc = c[1] ** 2 - 4 * c[2] * c[0]
            us = [] if disc < 0 else [(-c[1] - mp.sqrt(disc)) / (2 * c[2]), (-c[1] + mp.sqrt(disc)) / (2 * c[2])]
        else:
            raise AssertionError(f"g of degree {len(c) - 1}")
        return sorted(mp.sqrt(u) for u in us if u > 0)


def pm_at(num, den, w):
    """180 + angle L(jw), wrapped into (-180, 180], at 50 digits."""
    with mp.workdps(50):
        lv = ref._ev(ref._mp(num), 1j * mp.mpf(w)) / ref._ev(ref._mp(den), 1j * mp.mpf(w))
        a = mp.degrees(mp.arg(lv))
        return float(a - 180 if a > 0 else a + 180)


def same_angle(a, b):
    """a = b (deg) to PM_TOL, or the same angle on either side of the branch cut of (-180, 180]."""
    return abs(a - b) <= PM_TOL or abs(abs(a - b) - 360.0) <= PM_TOL


def acceptable_minima(pms):
    """The minimum over the crossings' margins, each margin within PM_TOL of +-180 taken on either
    side of the branch cut: the reference evaluates L at its 60-digit root, so where L = +1 exactly
    (a rational root u) it sees an angle of ~1e-50 deg of either sign; the kernel decides it
    exactly (gain_exact: 0, so 180)."""
    choices = [[pm] if abs(abs(pm) - 180.0) > PM_TOL else [pm if pm > 0 else pm + 360.0, pm if pm < 0 else pm - 360.0]
               for pm in pms]
    return [min(c) for c in itertools.product(*choices)]


def check(num, den, want_w):
    """phase_margin of the loop: valid, the crossings counted exactly, the value the minimum over the
    reference crossings (PM_TOL), attained at one of them (CROSSING_TOL).  Where L ~ 1 the margin is
    ~ +-180: the wrap of 180 + angle L decides between the two ends of (-180, 180] on the sign of an
    angle of ~1e-14 deg, so the margin and its crossing are compared modulo 360."""
    r = evaluate("phase_margin", open_loop=(num, den))
    assert r.valid[0], r.reason[0]
    assert r.extra["gain_crossings"][0] == len(want_w), (r.extra["gain_crossings"][0], want_w)
    if not want_w:
        assert r.value[0] == math.inf and math.isnan(r.at[0])
        return r
    pms = [pm_at(num, den, w) for w in want_w]
    assert any(abs(r.value[0] - m) <= PM_TOL for m in acceptable_minima(pms)), (r.value[0], pms)
    assert any(same_angle(r.value[0], pm) and abs(r.at[0] - float(w)) <= CROSSING_TOL * float(w)
               for pm, w in zip(pms, want_w)), (r.at[0], want_w, pms)
    return r


def first_order(a_exp, flat_exp, side):
    """L = (n1 s + n0)/(s + a), a = 2^a_exp, n1 = 1 + 2^-flat_exp, n0 = a (1 - side 2^-(flat_exp+1)):
    |L| within ~2^-flat_exp of 1 at every frequency; g = (n1^2 - 1) u + (n0^2 - a^2)."""
    a = 2.0 ** a_exp
    n1 = 1.0 + 2.0 ** -flat_exp
    n0 = a * (1.0 - side * 2.0 ** -(flat_exp + 1))
    return np.array([n1, n0]), np.array([1.0, a])


@pytest.mark.parametrize("common", range(len(COMMON)))
@pytest.mark.parametrize("flat_exp", [30, 40, 50])        # |L| - 1 ~ 1e-9, 1e-12, 1e-15
@pytest.mark.parametrize("a_exp", [-6, 2, 8])              # crossings near 0.016, 4 and 256 rad/s
def test_one_crossing_of_a_flat_gain(common, flat_exp, a_exp):
    base = first_order(a_exp, flat_exp, side=1.0)           # |L(0)| < 1 < |L(inf)|: one crossing
    assert len(closed_form_crossings(*base)) == 1
    num, den, want = with_common(base, COMMON[common])
    check(num, den, want)


@pytest.mark.parametrize("common", range(len(COMMON)))
@pytest.mark.parametrize("flat_exp", [30, 45])
def test_no_crossing_of_a_flat_gain_above_1(common, flat_exp):
    # n0 = a (1 + 2^-(f+1)) and n1 > 1: |L| > 1 at every frequency, no crossing, PM = +inf
    base = first_order(2, flat_exp, side=-1.0)
    assert closed_form_crossings(*base) == []
    num, den, want = with_common(base, COMMON[common])
    check(num, den, want)


@pytest.mark.parametrize("common", range(len(COMMON)))
@pytest.mark.parametrize("flat_exp", [29, 39])
def test_two_crossings_of_a_flat_gain(common, flat_exp):
    # den (s + 1)(s + 10), num (1 + 2^-f) s^2 + 11 s + 10 + 2^-(f-3): g = alpha u^2 + beta u + gamma
    # with two positive roots (u ~ 10 and 16 for f = 29), |L| - 1 ~ 1e-9 or 1e-12 everywhere
    e = 2.0 ** -flat_exp
    base = np.array([1.0 + e, 11.0, 10.0 + 8 * e]), np.array([1.0, 11.0, 10.0])
    assert len(closed_form_crossings(*base)) == 2
    num, den, want = with_common(base, COMMON[common])
    check(num, den, want)


@pytest.mark.parametrize("flat_exp", [30, 40, 50])
@pytest.mark.parametrize("a_exp", [-3, 2, 7])
def test_flat_gain_with_its_phase_turned_by_an_all_pass(flat_exp, a_exp):
    # L = (n1 s + n0)/(s + a) * (b - s)/(b + s), n1 = 1 - 2^-f, n0 = a (1 + 2^-(f+1)): |L(0)| > 1 > |L(inf)|,
    # one crossing near w = a, where the all-pass turns the phase by ~ -90 deg: PM ~ 90 deg, away
    # from the branch cut (and the closed loop stays stable: den + num leads with 2^-f > 0)
    a = 2.0 ** a_exp
    e = 2.0 ** -flat_exp
    base = (np.array([1.0 - e, a * (1.0 + e / 2)]), np.array([1.0, a]))
    want = closed_form_crossings(*base)
    assert len(want) == 1
    num, den = np.polymul(base[0], [-1.0, a]), np.polymul(base[1], [1.0, a])
    w_num = [Fraction(float(x)) for x in num]
    assert w_num == [-Fraction(1.0 - e), Fraction(1.0 - e) * Fraction(a) - Fraction(a * (1.0 + e / 2)),
                     Fraction(a * (1.0 + e / 2)) * Fraction(a)], "the product is not exact in floats"
    r = check(num, den, want)
    assert 60.0 < r.value[0] < 120.0


def test_the_issue_example_is_exact_and_has_no_spurious_crossing():
    # before: crossing 5e-5 off and three crossings for one
    num, den = first_order(1.5849625007211563, 40, side=1.0)       # a = 3
    r = check(num, den, closed_form_crossings(num, den))
    assert r.extra["gain_crossings"][0] == 1


# ------------------------------------------------------------------------------ property test
@st.composite
def flat_loops(draw):
    """L = N/D with N = D + delta M: D stable (real poles and pairs, 1e-2..1e3 rad/s), M random of
    degree <= deg D, delta 1e-6..1e-14 relative: |L| flat at 1 to ~delta over the whole axis."""
    deg = draw(st.integers(1, 7))
    poles = []
    while len(poles) < deg:
        m = 10 ** draw(st.floats(-2.0, 3.0))
        if len(poles) + 2 <= deg and draw(st.booleans()):
            z = draw(st.floats(0.05, 0.95))
            poles += [complex(-z * m, m * math.sqrt(1 - z * z)), complex(-z * m, -m * math.sqrt(1 - z * z))]
        else:
            poles.append(-m)
    den = np.real(np.poly(poles))
    den = den / np.abs(den).max()
    mm = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(deg + 1)])
    delta = 10 ** draw(st.floats(-14.0, -6.0))
    num = den + delta * mm * np.abs(den).max()
    return num, den


def reference_crossings(num, den):
    """The reference's w > 0 with |L(jw)| = 1; where |num(0)| = |den(0)| exactly, g(0) = 0 and its
    root u = 0 (w = 0, not a crossing) comes back as ~1e-61 from the 60-digit solver: dropped."""
    n, d = ref._mp(num), ref._mp(den)
    ws = ref._positive(ref._add(ref._abs2(n), ref._scale(ref._abs2(d), -1)))
    if g_exact(num, den)[0] == 0:
        ws = [w for w in ws if w > mp.mpf(10) ** -20]
    # a root of even multiplicity (|L| touching 1) comes back once per multiplicity; it is one gain
    # crossing (docs/metrics.md): one w within 1e-20 relative of another is the same point (the
    # 60-digit roots of a double root agree to ~1e-30; distinct crossings that close are beyond floats)
    out: list = []
    for w in sorted(ws):
        if not out or abs(w - out[-1]) > mp.mpf(10) ** -20 * abs(w):
            out.append(w)
    return out


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck), database=None)
@given(flat_loops())
@example(loop=(np.array([0.66666742, 1.0, 0.66666742]), np.array([0.66666667, 1.0, 0.66666667])))
@example(loop=(np.array([2.0 / 3.0 + 7.5e-7, 1.0, 2.0 / 3.0 + 7.5e-7]), np.array([2.0 / 3.0, 1.0, 2.0 / 3.0])))
def test_flat_gain_crossings_against_the_reference(loop):
    num, den = loop
    if not H.reference_stable(num, den):
        return
    want = reference_crossings(num, den)
    r = evaluate("phase_margin", open_loop=(num, den))
    if ref.gain_identically_one(num, den):
        assert not r.valid[0]
        return
    assert r.valid[0] and r.extra["gain_crossings"][0] == len(want), (r.extra["gain_crossings"][0], want)
    if want:
        pms = [pm_at(num, den, w) for w in want]
        assert any(abs(r.value[0] - m) <= PM_TOL for m in acceptable_minima(pms)), (r.value[0], pms)
        assert any(same_angle(r.value[0], pm) and abs(r.at[0] - float(w)) <= CROSSING_TOL * float(w)
                   for pm, w in zip(pms, want)), (r.at[0], want, pms)
    else:
        assert r.value[0] == math.inf
