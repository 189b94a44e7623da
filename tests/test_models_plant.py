"""Plant, loop algebra and units against independent references.

References: the closed-form Eq. 7 poles; a hand-written state-space of the load-actuator
mechanics (the equations of Fig. 4c, not the polynomial formula of ``load_actuator``) evaluated
by python-control; python-control products/feedback of single-sample transfer functions;
textbook unit factors.  Tolerances are stated at each assert.
"""
import math

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dlsq import models
from dlsq.models.load_actuator import effective_stiffness
from dlsq.models.units import convert

RIG = models.load_rig("nam-hong-2002")
unit3 = st.tuples(*[st.floats(0.0, 1.0, allow_nan=False)] * 3)


def _nearest(roots, target):
    return roots[np.argmin(np.abs(roots - target))]


@pytest.mark.parametrize("i", range(8))
def test_valve_poles_of_every_vertex_in_rad_s(i):
    """Plant denominator has the Eq. 7 poles s = w_n(-zeta +- sqrt(zeta^2 - 1)), w_n = 2 pi f_n
    with f_n in Hz from the rig file (40 or 75 Hz).  A Hz / rad/s slip moves them by 6.28x."""
    v = RIG.box.vertices()[i]
    f_hz = v[1] / (2 * math.pi)
    assert min(abs(f_hz - 40.0), abs(f_hz - 75.0)) < 1e-9
    zeta = v[2]
    wn = 2 * math.pi * f_hz
    expected = wn * (-zeta + np.sqrt(complex(zeta**2 - 1))), wn * (-zeta - np.sqrt(complex(zeta**2 - 1)))
    roots = np.roots(RIG.loops(v[None]).plant_den[0])
    for p in expected:
        # rel 1e-6: a double root (zeta = 1) is found to ~sqrt(machine eps) by np.roots
        assert abs(_nearest(roots, p) - p) <= 1e-6 * wn
    # the other three poles are the eigenvalues of the hand-written mechanics (rel 1e-6)
    for p in np.linalg.eigvals(_mechanics_ss(RIG.actuator).A):
        assert abs(_nearest(roots, p) - p) <= 1e-6 * max(abs(p), 1.0)


def test_eq8_series_stiffness():
    """1/K_EFF = 1/K_B + 1/(K_ACT1 + K_ACT2) + 1/K_RD; reference: hand values (rel 1e-14)."""
    assert effective_stiffness(1.0, 0.5, 0.5, 1.0) == pytest.approx(1 / 3, rel=1e-14)
    assert effective_stiffness(5e5, 3e5, 3e5, 1e6) == pytest.approx(1 / (2e-6 + 1 / 6e5 + 1e-6), rel=1e-14)
    a = RIG.actuator
    ref = 1 / (1 / a.backup_stiffness + 1 / (a.chamber_stiffness_1 + a.chamber_stiffness_2) + 1 / a.ddv_rod_stiffness)
    assert a.effective_stiffness == pytest.approx(ref, rel=1e-14)
    # a series chain is softer than its softest spring
    assert a.effective_stiffness < min(a.backup_stiffness, a.chamber_stiffness_1 + a.chamber_stiffness_2)


def _mechanics_ss(a):
    """State (P_L, x_A, v_A), input Q_L, output F = A P_L, written from Fig. 4c / Eqs. 3, 5, 6:
    (C_t + A^2/K_RL) dP_L/dt = Q_L - A v_A - C_l P_L;  M_L dv_A/dt = A P_L - c v_A - K_EFF x_A."""
    cap = a.total_volume / (4 * a.bulk_modulus) + a.piston_area**2 / a.rod_stiffness
    cl = a.flow_pressure_coefficient + a.internal_leakage + a.external_leakage / 2
    keff = effective_stiffness(a.backup_stiffness, a.chamber_stiffness_1, a.chamber_stiffness_2, a.ddv_rod_stiffness)
    am = [[-cl / cap, 0.0, -a.piston_area / cap],
          [0.0, 0.0, 1.0],
          [a.piston_area / a.surface_mass, -keff / a.surface_mass, -a.surface_damping / a.surface_mass]]
    return control.ss(am, [[1 / cap], [0.0], [0.0]], [[a.piston_area, 0.0, 0.0]], [[0.0]])


def _paper_g():
    s = control.tf("s")
    return 0.001795 * (s / 154 + 1) * (s / 330 + 1) / ((s / 1700 + 1) * (s**2 / 2200**2 + 1.1 * s / 2200 + 1))


def _paper_f():
    s = control.tf("s")
    return (s / 150 + 1) / (s**2 / 180**2 + 1.4 * s / 180 + 1)


W = np.array([0.5, 10.0, 95.1, 293.2, 514.8, 904.0, 2103.5, 4894.7])


@settings(max_examples=25, deadline=None)
@given(unit3)
def test_batch_frequency_response_equals_python_control(u):
    """Plant, L = G P and T = F L/(1+L) of one random sample of the box: batch code vs
    python-control on the single sample (relative 1e-9)."""
    x = RIG.box.from_unit_cube(np.array(u))
    a = RIG.actuator
    valve = control.tf([x[0]], [1 / x[1] ** 2, 2 * x[2] / x[1], 1.0])
    p_ref = a.amplifier_gain * valve * control.ss2tf(_mechanics_ss(a))
    l_ref = _paper_g() * p_ref
    t_ref = _paper_f() * control.feedback(l_ref, 1)
    fr = RIG.frequency_response(x[None], W)
    for got, ref in ((fr.plant, p_ref), (fr.open_loop, l_ref), (fr.closed_loop, t_ref)):
        np.testing.assert_allclose(got[0], ref(1j * W), rtol=1e-9)
    # the state-space reference directly (no ss2tf step)
    mech = _mechanics_ss(a)(1j * W)
    np.testing.assert_allclose(fr.plant[0], a.amplifier_gain * valve(1j * W) * mech, rtol=1e-9)


def _coefs(tf):
    num = np.atleast_1d(np.squeeze(tf.num[0][0]))
    den = np.atleast_1d(np.squeeze(tf.den[0][0]))
    return num / den[0], den / den[0]


@settings(max_examples=25, deadline=None)
@given(unit3)
def test_batch_coefficients_equal_python_control(u):
    """Coefficient batches (plant, L, T, char poly) vs python-control products of the same sample,
    normalised to a monic denominator (relative 1e-9 per coefficient)."""
    x = RIG.box.from_unit_cube(np.array(u))
    a = RIG.actuator
    s = control.tf("s")
    z = a.surface_mass * s**2 + a.surface_damping * s + a.effective_stiffness
    ct = a.total_volume / (4 * a.bulk_modulus)
    cl = a.flow_pressure_coefficient + a.internal_leakage + a.external_leakage / 2
    krl, area = a.rod_stiffness, a.piston_area
    # F/Q_L = A K_RL Z / (A^2 s (Z + K_RL) + K_RL Z (C_t s + C_l)) as python-control algebra
    fq_num = area * krl * z
    fq_den = area**2 * s * (z + krl) + krl * z * (ct * s + cl)
    valve = control.tf([x[0] * x[1] ** 2], [1.0, 2 * x[2] * x[1], x[1] ** 2])
    p_ref = a.amplifier_gain * valve * fq_num / fq_den
    l_ref = _paper_g() * p_ref
    lp = RIG.loops(x[None])
    for num, den, ref in ((lp.plant_num, lp.plant_den, p_ref), (lp.open_num, lp.open_den, l_ref)):
        rn, rd = _coefs(ref)
        n, d = num[0] / den[0, 0], den[0] / den[0, 0]
        np.testing.assert_allclose(np.trim_zeros(n, "f"), rn, rtol=1e-9)
        np.testing.assert_allclose(d, rd, rtol=1e-9)
    # T = F L/(1+L): python-control's feedback keeps num_L/(den_L + num_L), as the batch does
    tn, td = _coefs(_paper_f() * control.feedback(l_ref, 1))
    np.testing.assert_allclose(np.trim_zeros(lp.closed_num[0] / lp.closed_den[0, 0], "f"), tn, rtol=1e-9)
    np.testing.assert_allclose(lp.closed_den[0] / lp.closed_den[0, 0], td, rtol=1e-9)
    ln, ld = _coefs(l_ref)
    char_ref = np.polyadd(ld, ln)
    np.testing.assert_allclose(lp.char_poly[0] / lp.char_poly[0, 0], char_ref / char_ref[0], rtol=1e-9)
    # closed-loop poles of the batch equal python-control's feedback poles (rel 1e-6: roots of deg 8)
    poles_ref = np.sort_complex(control.feedback(l_ref, 1).poles())
    poles = np.sort_complex(np.roots(lp.char_poly[0]))
    np.testing.assert_allclose(poles, poles_ref, rtol=1e-6)


def test_vertex_order_and_labels():
    v = RIG.box.vertices()
    labels = RIG.box.vertex_labels()
    assert len(labels) == 8 and len(set(labels)) == 8
    lo, hi = RIG.box.low_array, RIG.box.high_array
    for row, lab in zip(v, labels):
        for k, part in enumerate(lab.split("/")):
            assert row[k] == (hi[k] if part.endswith("+") else lo[k])


@pytest.mark.parametrize("value,unit,dim,expected", [
    (1.0, "Hz", "frequency", 2 * math.pi),            # rad/s per Hz
    (1.0, "m^2", "area", 1 / 0.0254**2),               # 1550.0031 in^2
    (1.0, "MPa", "pressure", 145.0377377302),          # psi per MPa
    (1.0, "N", "force", 1 / 4.4482216152605),          # lbf per N (exact definition)
    (1.0, "kg", "mass", 2.2046226218 / 386.08858),     # lbf s^2/in per kg
    (1.0, "N/m", "stiffness", 0.0254 / 4.4482216152605),
    (1.0, "A", "current", 1000.0),
    (1.0, "cm^3", "volume", 1 / 16.387064),            # in^3 per cm^3 (exact)
    (1.0, "bar", "bulk_modulus", 14.503773773),
])
def test_unit_conversions(value, unit, dim, expected):
    assert convert(value, unit, dim) == pytest.approx(expected, rel=1e-9)


def test_unknown_unit_conversion_names_the_accepted_units():
    with pytest.raises(ValueError, match="accepted: Hz, rad/s"):
        convert(1.0, "rpm", "frequency")
