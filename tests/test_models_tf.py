"""Printed transfer functions (Eqs. 9-12) against hand-expanded products of the paper's factors.

Reference: each coefficient is written out from the printed factors by hand (no polynomial
library), so a wrong corner, a Hz/rad/s slip or a dropped zeta changes a coefficient.
Tolerance: relative 1e-12 (the only difference is floating-point rounding of the products).
"""
import numpy as np
import pytest

from dlsq import models

RTOL = 1e-12


@pytest.fixture(scope="module")
def qft():
    return models.load_rig("nam-hong-2002")


@pytest.fixture(scope="module")
def lead():
    return models.load_rig("nam-hong-2002-lead")


def _normalise(num, den):
    """Scale so the constant term of the denominator is 1 (the paper's factored form has it so)."""
    num, den = np.asarray(num, float), np.asarray(den, float)
    return num / den[-1], den / den[-1]


def test_controller_g_eq10(qft):
    k = 0.001795
    num = [k / (154 * 330), k * (1 / 154 + 1 / 330), k]
    den = [1 / (1700 * 2200**2), 1.1 / (1700 * 2200) + 1 / 2200**2, 1 / 1700 + 1.1 / 2200, 1.0]
    n, d = _normalise(qft.controller.num, qft.controller.den)
    np.testing.assert_allclose(n, num, rtol=RTOL)
    np.testing.assert_allclose(d, den, rtol=RTOL)
    assert qft.controller.dc_gain() == pytest.approx(0.001795, rel=1e-15)


def test_prefilter_eq11(qft):
    n, d = _normalise(qft.prefilter.num, qft.prefilter.den)
    np.testing.assert_allclose(n, [1 / 150, 1.0], rtol=RTOL)
    np.testing.assert_allclose(d, [1 / 180**2, 1.4 / 180, 1.0], rtol=RTOL)
    assert qft.prefilter.dc_gain() == pytest.approx(1.0, rel=1e-15)


def test_lead_controller_eq12(lead):
    n, d = _normalise(lead.controller.num, lead.controller.den)
    np.testing.assert_allclose(n, [0.000846 / 66.4, 0.000846], rtol=RTOL)
    np.testing.assert_allclose(d, [1 / 664.1, 1.0], rtol=RTOL)
    assert lead.prefilter is None
    assert lead.nominal_kind == "mid"


def test_lower_bound_eq9(qft):
    den = [1 / (220 * 280 * 2200), 1 / (220 * 280) + 1 / (220 * 2200) + 1 / (280 * 2200),
           1 / 220 + 1 / 280 + 1 / 2200, 1.0]
    n, d = _normalise(qft.lower_bound.num, qft.lower_bound.den)
    np.testing.assert_allclose(n, [0.99], rtol=RTOL)
    np.testing.assert_allclose(d, den, rtol=RTOL)
    assert qft.lower_bound.dc_gain() == pytest.approx(0.99, rel=1e-15)


def test_upper_bound_eq9(qft):
    num = [1.01 / (242 * 528), 1.01 * (1 / 242 + 1 / 528), 1.01]
    q = 1 / 220**2
    r = 1.6 / 220
    den = [q / (990 * 2200),
           q * (1 / 990 + 1 / 2200) + r / (990 * 2200),
           q + r * (1 / 990 + 1 / 2200) + 1 / (990 * 2200),
           r + 1 / 990 + 1 / 2200,
           1.0]
    n, d = _normalise(qft.upper_bound.num, qft.upper_bound.den)
    np.testing.assert_allclose(n, num, rtol=RTOL)
    np.testing.assert_allclose(d, den, rtol=RTOL)
    assert qft.upper_bound.dc_gain() == pytest.approx(1.01, rel=1e-15)


def test_lead_rig_shares_bounds_and_plant(qft, lead):
    assert lead.lower_bound.num == qft.lower_bound.num and lead.lower_bound.den == qft.lower_bound.den
    assert lead.upper_bound.num == qft.upper_bound.num and lead.upper_bound.den == qft.upper_bound.den
    assert lead.actuator == qft.actuator
    assert lead.box == qft.box
    # mid-value nominal of Eq. 12: K_qi 2.0342, omega_n 57.5 Hz, zeta 0.75 (arithmetic means)
    np.testing.assert_allclose(lead.nominal(), [2.0342, 2 * np.pi * 57.5, 0.75], rtol=1e-12)
    np.testing.assert_allclose(qft.nominal(), [1.8308, 2 * np.pi * 40, 0.5], rtol=1e-12)


def test_freqresp_matches_factored_form(qft):
    """G(j w) evaluated from the coefficients equals the product of the printed factors (rel 1e-12)."""
    w = np.array([1.0, 154.0, 1700.0, 2200.0, 1e4])
    s = 1j * w
    ref = 0.001795 * (s / 154 + 1) * (s / 330 + 1) / ((s / 1700 + 1) * (s**2 / 2200**2 + 1.1 * s / 2200 + 1))
    np.testing.assert_allclose(qft.controller.freqresp(w), ref, rtol=1e-12)
