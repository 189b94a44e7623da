"""Envelopes over the continuous valve box, and the Fig. 5 displacement path, against independent references.

References: a state-space model of the load actuator written from the physical equations (not the
eliminated transfer function), brute-force dense grids, and scipy.optimize multistart on the box.
"""
from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from dlsq.models import load_rig
from dlsq.models.load_actuator import displacement_freqresp, displacement_num_den
from dlsq.models.uncertainty import UncertaintyBox
from dlsq.verification.envelope import exact_envelope, response, search_envelope

W = 2 * np.pi * np.logspace(0, 2, 40)      # 1-100 Hz


@pytest.fixture(scope="module")
def rig():
    return load_rig()


def _state_space_displacement(act, x):
    """Y_P/u from the equations of Fig. 4c as states, independent of the eliminated form:
    valve i -> Q_L (2nd order), C_t' dP_L/dt = Q_L - A v_A - C_l P_L with C_t' = C_t + A^2/K_RL
    (massless piston, F = A P_L = K_RL (Y_P - x_A)), M_L dv_A/dt = A P_L - c v_A - K_EFF x_A,
    output Y_P = x_A + A P_L / K_RL.  States [q, dq/dt, P_L, x_A, v_A]."""
    kq, wn, z = x
    a, krl, ct, cl = act.piston_area, act.rod_stiffness, act.oil_compliance, act.leakage
    m, c, k = act.surface_mass, act.surface_damping, act.effective_stiffness
    ctp = ct + a**2 / krl
    A = np.array([
        [0, 1, 0, 0, 0],
        [-wn**2, -2 * z * wn, 0, 0, 0],
        [1 / ctp, 0, -cl / ctp, 0, -a / ctp],
        [0, 0, 0, 0, 1],
        [0, 0, a / m, -k / m, -c / m],
    ])
    B = np.array([[0], [wn**2 * kq * act.amplifier_gain], [0], [0], [0]])
    C = np.array([[0, 0, a / krl, 1, 0]])
    return control.ss(A, B, C, [[0]])


def test_displacement_path_equals_state_space_model(rig):
    x = np.array([2.0, 2 * np.pi * 60, 0.8])
    sys = _state_space_displacement(rig.actuator, x)
    ref = np.array([complex(sys(1j * w)) for w in W])
    got = displacement_freqresp(rig.actuator, x[None, :], W)[0]
    np.testing.assert_allclose(got, ref, rtol=1e-9)
    num, den = displacement_num_den(rig.actuator, x[None, :])
    np.testing.assert_allclose(np.polyval(num[0], 1j * W) / np.polyval(den[0], 1j * W), ref, rtol=1e-8)


def test_displacement_free_rod_is_the_unloaded_integrator(rig):
    act = dataclasses.replace(rig.actuator, surface_mass=1e-12, surface_damping=1e-12, backup_stiffness=1e-12,
                              internal_leakage=0.0, flow_pressure_coefficient=0.0)
    x = np.array([2.0, 2 * np.pi * 60, 0.8])
    y = displacement_freqresp(act, x[None, :], W)[0]
    valve = 2.0 / ((1j * W / x[1]) ** 2 + 2 * 0.8 * 1j * W / x[1] + 1)
    np.testing.assert_allclose(y, act.amplifier_gain * valve / (act.piston_area * 1j * W), rtol=1e-6)


def _brute(rig, w, target, n=(7, 61, 31)):
    axes = [np.linspace(lo, hi, k) for lo, hi, k in zip(rig.box.low, rig.box.high, n)]
    x = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    db = 20 * np.log10(np.abs(response(rig, x, w, target)))
    return db.min(axis=0), db.max(axis=0)


def _multistart(rig, w, target, sign):
    """max over the box of sign * |H|dB at one frequency: L-BFGS-B from 8 starts (reference)."""
    lo, hi = rig.box.low_array, rig.box.high_array

    def f(u):
        x = lo + np.clip(u, 0, 1) * (hi - lo)
        return -sign * 20 * np.log10(abs(response(rig, x[None, :], np.array([w]), target)[0, 0]))

    starts = np.stack(np.meshgrid(*[[0.2, 0.8]] * 3, indexing="ij"), -1).reshape(-1, 3)
    best = max(-minimize(f, s, method="L-BFGS-B", bounds=[(0, 1)] * 3).fun for s in starts)
    return sign * best


@pytest.mark.parametrize("target", ["plant", "displacement_per_volt"])
def test_exact_envelope_bounds_a_dense_grid_and_is_attained(rig, target):
    env = exact_envelope(rig, W, target)
    lo, hi = _brute(rig, W, target)
    assert np.all(env.mag_db_min <= lo + 1e-12) and np.all(env.mag_db_max >= hi - 1e-12)
    # attained: the arg points are in the box and give the envelope values
    for arg, val in ((env.argmin_mag, env.mag_db_min), (env.argmax_mag, env.mag_db_max)):
        assert rig.box.contains(arg).all()
        got = 20 * np.log10(np.abs(np.diagonal(response(rig, arg, W, target))))
        np.testing.assert_allclose(got, val, atol=1e-9)
    # and the dense grid comes within its resolution
    assert np.max(lo - env.mag_db_min) < 0.01 and np.max(env.mag_db_max - hi) < 0.01


@pytest.mark.parametrize("target", ["plant", "displacement_per_volt"])
def test_search_equals_exact_envelope(rig, target):
    a, b = exact_envelope(rig, W, target), search_envelope(rig, W, target)
    for k in ("mag_db_min", "mag_db_max", "phase_deg_min", "phase_deg_max"):
        np.testing.assert_allclose(getattr(b, k), getattr(a, k), atol=1e-6, err_msg=k)


def test_closed_loop_envelope_matches_multistart_optimisation(rig):
    w = 2 * np.pi * np.array([7.0, 35.0, 100.0])
    env = search_envelope(rig, w, "closed_loop")
    lo, hi = _brute(rig, w, "closed_loop")
    assert np.all(env.mag_db_min <= lo + 1e-12) and np.all(env.mag_db_max >= hi - 1e-12)
    for i, wi in enumerate(w):
        assert env.mag_db_max[i] == pytest.approx(_multistart(rig, wi, "closed_loop", +1), abs=1e-6)
        assert env.mag_db_min[i] == pytest.approx(_multistart(rig, wi, "closed_loop", -1), abs=1e-6)


def test_phase_envelope_contains_every_sample(rig):
    rng = np.random.default_rng(3)
    x = rig.box.from_unit_cube(rng.random((300, 3)))
    for target in ("plant", "closed_loop", "displacement_per_volt"):
        env = exact_envelope(rig, W, target) if target != "closed_loop" else search_envelope(rig, W, target)
        ph = np.degrees(np.angle(response(rig, x, W, target)))
        c = 0.5 * (env.phase_deg_min + env.phase_deg_max)
        ph = ph - 360 * np.round((ph - c) / 360)
        assert np.all(ph >= env.phase_deg_min - 1e-9) and np.all(ph <= env.phase_deg_max + 1e-9), target


@settings(max_examples=12, deadline=None)
@given(st.floats(0.2, 5.0), st.floats(1.0, 4.0), st.floats(5.0, 400.0), st.floats(1.2, 6.0),
       st.floats(0.05, 1.5), st.floats(1.1, 4.0), st.floats(0.3, 3.0))
def test_exact_envelope_on_boxes_and_actuators_unlike_ours(k0, kr, wn0, wr, z0, zr, mass_scale):
    base = load_rig()
    box = UncertaintyBox(low=(k0, wn0, z0), high=(k0 * kr, wn0 * wr, z0 * zr))
    rig = dataclasses.replace(base.with_actuator(surface_mass=base.actuator.surface_mass * mass_scale), box=box)
    w = np.logspace(0, 3.5, 25)
    for target in ("plant", "displacement_per_volt"):
        a, b = exact_envelope(rig, w, target), search_envelope(rig, w, target, grid=(3, 9, 5))
        np.testing.assert_allclose(b.mag_db_max, a.mag_db_max, atol=1e-6)
        np.testing.assert_allclose(b.mag_db_min, a.mag_db_min, atol=1e-6)
        lo, hi = _brute(rig, w, target, n=(3, 41, 21))
        assert np.all(a.mag_db_min <= lo + 1e-9) and np.all(a.mag_db_max >= hi - 1e-9)


@settings(max_examples=6, deadline=None)
@given(st.floats(0.3, 3.0), st.floats(1.0, 3.0), st.floats(10.0, 300.0), st.floats(1.2, 4.0),
       st.floats(0.1, 1.0), st.floats(1.1, 3.0), st.floats(0.2, 3.0))
def test_closed_loop_search_on_loops_unlike_ours(k0, kr, wn0, wr, z0, zr, gain):
    """Any box and controller gain: the searched envelope contains a dense grid and every value is
    attained at its arg point inside the box."""
    base = load_rig()
    g = base.controller
    box = UncertaintyBox(low=(k0, wn0, z0), high=(k0 * kr, wn0 * wr, z0 * zr))
    rig = dataclasses.replace(base, box=box, controller=dataclasses.replace(g, num=tuple(gain * c for c in g.num)))
    w = np.logspace(0.5, 3.3, 9)
    env = search_envelope(rig, w, "closed_loop")
    lo, hi = _brute(rig, w, "closed_loop", n=(5, 25, 13))
    assert np.all(env.mag_db_min <= lo + 1e-9) and np.all(env.mag_db_max >= hi - 1e-9)
    for arg, val in ((env.argmin_mag, env.mag_db_min), (env.argmax_mag, env.mag_db_max)):
        assert rig.box.contains(arg).all()
        got = 20 * np.log10(np.abs(np.diagonal(response(rig, arg, w, "closed_loop"))))
        np.testing.assert_allclose(got, val, atol=1e-9)
