"""The coupled linear model of models.integrated: frozen-DDV reduction, force loop, pitch-loop design."""
import math

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import models
from models.integrated import (F, YS, Z, force_loop, integrated_model, load_path,
                               pitch_loop_margins)
from models.tf import polyval_batch

RIG = models.load_rig()
W = np.logspace(-1, 4, 120)       # 0.1 .. 10,000 rad/s


def _freqresp(a, b, c, w):
    """c (j w I - a)^-1 b for a batch (n, k, k), (n, k), (k,): (n, m)."""
    n, k = b.shape
    eye = np.eye(k)
    out = np.empty((n, w.size), dtype=complex)
    for j, wk in enumerate(w):
        out[:, j] = np.linalg.solve(1j * wk * eye[None] - a, b[..., None])[..., 0] @ c
    return out


def _samples(u):
    return RIG.box.to_unit(np.asarray(u, dtype=float))


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3))
def test_frozen_ddv_reduces_to_load_actuator_plant(u):
    x = _samples([u])
    lp = load_path(RIG, x)
    got = _freqresp(lp.a, lp.b_u, lp.c_force, W)
    num, den = models.plant_num_den(RIG.actuator, x)
    s = 1j * W
    ref = polyval_batch(num, s) / polyval_batch(den, s)
    np.testing.assert_allclose(got, ref, rtol=1e-8)       # brief: relative 1e-8 on the frequency response


def test_integrated_model_embeds_the_load_path_and_force_loop():
    x = RIG.box.vertices()
    m = integrated_model(RIG, x)
    fl = force_loop(RIG, x)
    idx = np.array([YS, YS + 1, F, F + 1, F + 2])
    np.testing.assert_array_equal(m.a[:, idx[:, None], idx[None, :]], load_path(RIG, x).a)
    np.testing.assert_array_equal(m.a[:, idx, Z], load_path(RIG, x).b_z)
    # the force-loop block sits unchanged in the whole model (its F_cmd input is wired to M_h / R_H)
    k = fl.a.shape[-1]
    s = np.r_[idx, np.arange(m.n_states - k + 5, m.n_states)]
    fcmd = m.outputs["force_command_lbf"]
    np.testing.assert_allclose(m.a[:, s[:, None], s[None, :]] - fl.b_fcmd[:, :, None] * fcmd[s][None, None, :], fl.a,
                               rtol=0, atol=1e-9 * np.abs(fl.a).max())


def test_force_loop_is_the_closed_loop_T():
    x = np.vstack([RIG.box.vertices(), RIG.nominal()])
    fl = force_loop(RIG, x)
    got = _freqresp(fl.a, fl.b_fcmd, fl.c_force, W)
    ref = RIG.frequency_response(x, W).closed_loop          # T = F L/(1+L), models.loop
    np.testing.assert_allclose(got, ref, rtol=1e-8)


def test_augmented_aircraft_is_stable_for_every_vertex():
    m = integrated_model(RIG, RIG.box.vertices())
    assert np.all(m.poles().real.max(axis=1) < 0)
    # slowest closed-loop mode stated in docs/integrated-simulation.md: -4.63 +/- 4.79j rad/s
    slow = m.poles()[0][np.argmin(np.abs(m.poles()[0]))]
    assert abs(slow.real + 4.63) < 0.01 and abs(abs(slow.imag) - 4.79) < 0.01


def _margins_from_grid(m):
    """Independent of python-control: L(j w) = -c (j w I - A)^-1 b by eigen-decomposition on a dense
    grid; gain crossovers where |L| crosses 1, phase crossovers where L crosses the negative real axis."""
    lam, v = np.linalg.eig(m.a_open[0])
    cv = -m.c_dcmd @ v
    vb = np.linalg.solve(v, m.b_v)
    w = np.logspace(-1, 3.5, 400000)
    l = (cv * vb) @ (1.0 / (1j * w[None, :] - lam[:, None]))
    mag = np.abs(l)
    i = np.flatnonzero(np.diff(np.sign(mag - 1.0)))
    pms = [np.degrees(np.angle(-l[k])) for k in i]          # 180 deg + phase, wrapped to (-180, 180]
    j = np.flatnonzero((np.diff(np.sign(l.imag)) != 0) & (l.real[:-1] < 0))
    gms = [-20.0 * np.log10(mag[k]) for k in j]
    return pms, gms


def test_pitch_loop_margins_rederived():
    mg = pitch_loop_margins(RIG, RIG.nominal())
    assert mg.stable
    pms, gms = _margins_from_grid(integrated_model(RIG, RIG.nominal()))
    assert min(abs(p) for p in pms) == pytest.approx(mg.phase_margin_deg, abs=0.05)
    up = min(g for g in gms if g > 0)
    lo = max(g for g in gms if g < 0)
    assert up == pytest.approx(mg.upper_gain_margin_db, abs=0.01)
    assert lo == pytest.approx(mg.lower_gain_margin_db, abs=0.01)
    # the design targets (docs/integrated-simulation.md): >= 6 dB both ways, >= 45 deg
    assert mg.upper_gain_margin_db >= 6.0 and mg.lower_gain_margin_db <= -6.0 and mg.phase_margin_deg >= 45.0
    # the documented values
    assert mg.upper_gain_margin_db == pytest.approx(7.59, abs=0.01)
    assert mg.lower_gain_margin_db == pytest.approx(-10.84, abs=0.01)
    assert mg.phase_margin_deg == pytest.approx(53.09, abs=0.01)


def test_pitch_loop_margins_hold_at_every_vertex():
    for v in RIG.box.vertices():
        mg = pitch_loop_margins(RIG, v)
        assert mg.stable and mg.upper_gain_margin_db >= 6.0 and mg.phase_margin_deg >= 45.0


def test_pitch_law_gains_are_the_rounded_lqr_design():
    air = RIG.aircraft.airframe
    # augmented state [alpha, q, xi], xi' = n_cmd - n_z; input delta (deg)
    aa = np.zeros((3, 3))
    aa[:2, :2] = air.a
    aa[2, :2] = -air.nz_row
    ba = np.r_[air.b, -air.nz_delta][:, None]
    k, _, _ = control.lqr(aa, ba, np.diag([100.0, 1.0, 10.0]), np.eye(1))
    k = np.asarray(k)[0]
    law = RIG.aircraft.law
    # u = -K x = -k_a alpha - k_q q - k_i xi ; n_z ~ (V/g)(-Z_w) alpha maps k_a to G_nz
    assert law.g_nz == pytest.approx(-k[0] / air.nz_row[0], rel=0.01)
    assert law.g_q == pytest.approx(-k[1], rel=0.01)
    assert law.g_i == pytest.approx(k[2], rel=0.02)


def test_ddv_bandwidth_is_the_documented_one():
    rig = models.load_rig(overrides=["aircraft.hinge_moment.ch_alpha=0", "aircraft.hinge_moment.ch_delta=0"])
    m = integrated_model(rig, rig.nominal())
    w = np.logspace(0, 3, 3000)
    h = np.abs(_freqresp(m.a_open, m.b_v[None, :], m.outputs["delta_deg"], w)[0])
    assert h[0] == pytest.approx(1.0, abs=1e-3)           # the DDV holds its command at DC
    bw_hz = w[np.argmax(h < h[0] / math.sqrt(2))] / (2 * math.pi)
    assert 10.0 <= bw_hz <= 15.0                           # our assumption: a 10-15 Hz taileron actuator
    assert bw_hz == pytest.approx(12.26, abs=0.05)         # docs/integrated-simulation.md


def test_force_source_model_rejects_bad_lag():
    with pytest.raises(ValueError, match="force_lag_s"):
        integrated_model(RIG, RIG.nominal(), load_model="force_source", force_lag_s=0.0)
    with pytest.raises(ValueError, match="load_model"):
        integrated_model(RIG, RIG.nominal(), load_model="magic")


def test_force_loop_with_the_biproper_lead_controller_is_T():
    if "nam-hong-2002-lead" not in models.available_rigs():
        pytest.skip("lead rig not present")
    lead = models.load_rig("nam-hong-2002-lead")
    assert len(lead.controller.num) == len(lead.controller.den)      # Eq. 12 is biproper
    x = lead.box.vertices()
    fl = force_loop(lead, x)
    got = _freqresp(fl.a, fl.b_fcmd, fl.c_force, W)
    np.testing.assert_allclose(got, lead.frequency_response(x, W).closed_loop, rtol=1e-8)
    if lead.aircraft is not None:
        assert lead.aircraft == RIG.aircraft                            # same aircraft, other force loop
