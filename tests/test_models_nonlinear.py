"""Nonlinear load actuator (models.nonlinear) against the linear P(s) and the orifice law.

References: ``models.plant_freqresp`` (the linear Eq. 7 x F/Q_L model, itself checked against
python-control in test_models_plant.py) for the small-signal behaviour; the closed-form
square-root law Q = K_qi x_v sqrt(1 - sign(x_v) P_L/P_S) for the valve; A P_S for the force limit.
"""
import numpy as np
import pytest

from dlsq import models
from dlsq.models.nonlinear import (STATE_NAMES, force_loop_rhs, linearise, load_force, servo_valve_flow,
                              simulate_force_loop, spool_limit)

RIG = models.load_rig("nam-hong-2002")
W = np.array([1.0, 10.0, 95.1, 293.2, 514.8, 904.0, 2103.5])


@pytest.mark.parametrize("i", [0, 3, 5, 7])
def test_linearised_rhs_equals_linear_plant(i):
    """Finite-difference Jacobians of the nonlinear RHS at rest give P(j w) (relative 1e-6)."""
    v = RIG.box.vertices()[i]
    lm = linearise(RIG.actuator, v)
    ref = models.plant_freqresp(RIG.actuator, v[None], W)[0]
    np.testing.assert_allclose(lm.freqresp(W), ref, rtol=1e-6)
    assert lm.a.shape == (len(STATE_NAMES), len(STATE_NAMES))


def test_closed_loop_small_sinusoid_matches_linear_T():
    """A 10 lbf, 30 Hz force demand from rest through the simulated loop (RK4, dt 5e-5 s).
    Linear form: equals python-control's forced response of T = F L/(1+L) built from the batch
    coefficients (abs 1e-3 lbf, i.e. 1e-4 of the amplitude).  Nonlinear form: equals the linear
    one to 2e-3 of the amplitude (the sqrt law deviates by ~|P_L|/(2 P_S) ~ 5e-4 here)."""
    import control

    w = 2 * np.pi * 30.0
    v = RIG.box.vertices()[[0, 7]]
    amp = 10.0
    demand = lambda t: amp * np.sin(w * t)  # noqa: E731
    lin = simulate_force_loop(RIG, v, demand, t_end_s=0.05, dt_s=5e-5, linear=True)
    nl = simulate_force_loop(RIG, v, demand, t_end_s=0.05, dt_s=5e-5)
    lp = RIG.loops(v)
    for k in range(len(v)):
        ref = control.forced_response(control.tf(lp.closed_num[k], lp.closed_den[k]), lin.t, demand(lin.t))
        np.testing.assert_allclose(lin.force_lbf[k], np.asarray(ref.outputs), rtol=0, atol=1e-3)
    np.testing.assert_allclose(nl.force_lbf, lin.force_lbf, rtol=0, atol=2e-3 * amp)
    assert np.max(np.abs(lin.force_lbf)) > 0.5 * amp      # the test drives a real response


def test_linear_and_nonlinear_agree_for_small_steps_and_differ_for_large():
    v = RIG.box.vertices()[[0]]
    small_lin = simulate_force_loop(RIG, v, 10.0, t_end_s=0.03, linear=True)
    small_nl = simulate_force_loop(RIG, v, 10.0, t_end_s=0.03)
    # 10 lbf: P_L ~ 3 psi, sqrt factor within 1e-3 of 1 -> responses agree to 1e-3 of the step
    assert np.max(np.abs(small_lin.force_lbf - small_nl.force_lbf)) < 1e-2
    big = simulate_force_loop(RIG, v, 30000.0, t_end_s=0.06)
    # 30,000 lbf demand exceeds the stall force A P_S: the load pressure is held at P_S
    assert np.max(np.abs(big.load_pressure_psi)) <= RIG.actuator.supply_pressure + 1e-9
    assert np.max(big.force_lbf) <= RIG.actuator.max_force + 1e-6
    assert np.max(big.force_lbf) > 0.95 * RIG.actuator.max_force


def test_servo_valve_flow_square_root_law():
    kq, ps = 2.0, 3000.0
    # reference values of Q = K x sqrt(1 - sign(x) P_L / P_S)
    assert servo_valve_flow(10.0, 0.0, kq, ps) == pytest.approx(20.0, rel=1e-15)
    assert servo_valve_flow(10.0, 750.0, kq, ps) == pytest.approx(20.0 * np.sqrt(0.75), rel=1e-15)
    assert servo_valve_flow(-10.0, 750.0, kq, ps) == pytest.approx(-20.0 * np.sqrt(1.25), rel=1e-15)
    assert servo_valve_flow(10.0, ps, kq, ps) == 0.0        # no flow against the supply pressure
    assert servo_valve_flow(10.0, 2 * ps, kq, ps) == 0.0    # clipped radicand, no NaN
    np.testing.assert_array_equal(spool_limit(np.array([-50.0, 5.0, 50.0]), 40.0), [-40.0, 5.0, 40.0])


def test_rhs_is_pure_and_batched():
    v = RIG.box.vertices()
    x = np.tile(np.array([[3.0], [100.0], [200.0], [1e-4], [1e-2]]), (1, 8))
    before = x.copy()
    d = force_loop_rhs(x, 1.0, RIG.actuator, v)
    np.testing.assert_array_equal(x, before)
    assert d.shape == (5, 8)
    for k in range(8):
        np.testing.assert_allclose(force_loop_rhs(x[:, k], 1.0, RIG.actuator, v[k]), d[:, k], rtol=1e-15)
    # spool equation of Eq. 7: x_v'' = w_n^2 (K_sv u - x_v) - 2 zeta w_n x_v'
    kv = RIG.actuator.amplifier_gain
    ref = v[:, 1] ** 2 * (kv * 1.0 - 3.0) - 2 * v[:, 2] * v[:, 1] * 100.0
    np.testing.assert_allclose(d[1], ref, rtol=1e-12)


def test_pressure_limit_in_rhs():
    a = RIG.actuator
    v = RIG.box.vertices()[0]
    # at P_L = P_S with the spool wide open and the surface pushed back, P_L may not rise further
    x = np.array([a.rated_current, 0.0, a.supply_pressure, 0.0, -10.0])
    assert force_loop_rhs(x, 10.0, a, v)[2] == 0.0
    assert load_force(np.array([0, 0, 2 * a.supply_pressure, 0, 0]), a) == pytest.approx(a.max_force)
