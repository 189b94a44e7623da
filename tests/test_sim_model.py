"""The coupled linear model of models.integrated: frozen-DDV reduction, force loop, pitch-loop design."""
import math

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dlsq import models
from dlsq.models import pitch_design
from dlsq.models.integrated import (F, YS, Z, force_loop, integrated_model, load_path,
                               pitch_loop_margins)
from dlsq.models.tf import polyval_batch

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
    return RIG.box.from_unit_cube(np.asarray(u, dtype=float))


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
    # slowest closed-loop mode stated in docs/integrated-simulation.md: -4.30 +/- 4.63j rad/s
    slow = m.poles()[0][np.argmin(np.abs(m.poles()[0]))]
    assert abs(slow.real + 4.30) < 0.01 and abs(abs(slow.imag) - 4.63) < 0.01
    # independent reference: python-control closes the pitch loop broken at the actuator input
    # (L = -c (sI - A_open)^-1 b, unity negative feedback) and must give the same eigenvalues
    from dlsq.models.integrated import pitch_loop

    cl = control.feedback(pitch_loop(RIG, RIG.nominal()), 1)
    ref = np.sort_complex(np.linalg.eigvals(cl.A))
    np.testing.assert_allclose(np.sort_complex(m.poles()[0]), ref, rtol=1e-9)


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
    assert mg.upper_gain_margin_db == pytest.approx(9.49, abs=0.01)
    assert mg.lower_gain_margin_db == pytest.approx(-9.22, abs=0.01)
    assert mg.phase_margin_deg == pytest.approx(49.97, abs=0.01)


def test_pitch_loop_margins_hold_at_every_vertex():
    for v in RIG.box.vertices():
        mg = pitch_loop_margins(RIG, v)
        assert mg.stable and mg.upper_gain_margin_db >= 6.0 and mg.lower_gain_margin_db <= -6.0
        assert mg.phase_margin_deg >= 45.0


def _analytic_surface_gain(rig):
    """k_s = 1 / (1 + T(0) K_h (1/K_B + 1/K_RD)): the hinge-moment spring K_h = dF_cmd/dy_s [lbf/in]
    loads the compliances outside the DDV's LVDT (backup structure and rod); the load actuator
    delivers T(0) of the commanded force at DC."""
    act, hm = rig.actuator, rig.aircraft.hinge
    kh = hm.per_delta_deg * (180.0 / math.pi) / hm.horn_radius_in**2
    loops = rig.loops(rig.nominal())
    t0 = loops.closed_num[0, -1] / loops.closed_den[0, -1]
    return 1.0 / (1.0 + t0 * kh * (1.0 / act.backup_stiffness + 1.0 / act.ddv_rod_stiffness))


def test_surface_static_gain_matches_the_spring_formula():
    ks = pitch_design.surface_static_gain(RIG)
    assert ks == pytest.approx(_analytic_surface_gain(RIG), rel=1e-9)       # same physics, two derivations
    assert ks == pytest.approx(0.802, abs=5e-4)                               # docs/integrated-simulation.md


def test_pitch_law_gains_are_the_rounded_lqr_design():
    air = RIG.aircraft.airframe
    ks = _analytic_surface_gain(RIG)
    # augmented state [alpha, q, xi], xi' = n_cmd - n_z; input delta_cmd (deg) reaching k_s of it
    aa = np.zeros((3, 3))
    aa[:2, :2] = air.a
    aa[2, :2] = -air.nz_row
    ba = ks * np.r_[air.b, -air.nz_delta][:, None]
    # independent LQR solution: scipy's continuous algebraic Riccati equation, K = R^-1 B^T P
    from scipy.linalg import solve_continuous_are

    p = solve_continuous_are(aa, ba, np.diag([100.0, 1.0, 10.0]), np.eye(1))
    k = (ba.T @ p)[0]
    # u = -K x = -k_a alpha - k_q q - k_i xi ; n_z ~ (V/g)(-Z_w) alpha maps k_a to G_nz
    raw = np.array([-k[0] / air.nz_row[0], -k[1], k[2]])
    np.testing.assert_allclose(pitch_design.lqr_gains(air, ks), raw, rtol=1e-6)   # python-control vs scipy
    law = RIG.aircraft.law
    # stored values = the LQR gains rounded to two significant figures (exactly)
    assert (law.g_nz, law.g_q, law.g_i) == tuple(pitch_design.round_sig(v, 2) for v in raw) == (0.9, 11.0, 3.2)


def test_design_procedure_rederives_the_stored_pitch_law():
    d = pitch_design.design_pitch_law(RIG)
    law = RIG.aircraft.law
    assert d.meets_targets
    assert (d.g_nz, d.g_q, d.g_i, d.paf_zero, d.paf_pole) == (law.g_nz, law.g_q, law.g_i, law.paf_zero, law.paf_pole)
    # the chosen PAF is the one with the largest smaller gain margin among those meeting 6 dB / 45 deg
    ok = [c for c in d.candidates if c.meets_targets]
    best = max(ok, key=lambda c: min(c.upper_gain_margin_db, -c.lower_gain_margin_db))
    assert (best.paf_zero, best.paf_pole) == (30.0, 60.0)
    # the law designed on the previous calibration (nam-hong-2002-on-bound) misses the targets here:
    # upper gain margin 4.39 dB < 6 dB, so the re-derivation was needed
    old = pitch_design.with_pitch_law(RIG, g_nz=1.0, g_q=14.0, g_i=3.2, paf_zero=20.0, paf_pole=100.0)
    mg = pitch_loop_margins(old, RIG.nominal())
    assert mg.upper_gain_margin_db < 6.0
    # the lead rig shares the aircraft section; the procedure on its force loop gives the same law
    if "nam-hong-2002-lead" in models.available_rigs():
        dl = pitch_design.design_pitch_law(models.load_rig("nam-hong-2002-lead"))
        assert (dl.g_nz, dl.g_q, dl.g_i, dl.paf_zero, dl.paf_pole) == (d.g_nz, d.g_q, d.g_i, d.paf_zero, d.paf_pole)


def _bandwidth_hz(h, w):
    """First frequency where |h| falls below |h(0)|/sqrt(2), h sampled on an ascending grid w."""
    h = np.abs(h)
    return w[np.argmax(h < h[0] / math.sqrt(2))] / (2 * math.pi)


UNLOADED = ["aircraft.hinge_moment.ch_alpha=0", "aircraft.hinge_moment.ch_delta=0"]


def test_ddv_bandwidth_is_the_documented_one():
    rig = models.load_rig(overrides=UNLOADED)
    ddv = rig.aircraft.ddv
    assert ddv.outer_loop_gain == pitch_design.ddv_outer_loop_gain(ddv) == 126.0   # round(2 pi 10 Hz A / K_qD)
    m = integrated_model(rig, rig.nominal())
    w = np.logspace(0, 3, 3000)
    ram = _freqresp(m.a_open, m.b_v[None, :], m.outputs["ddv_lvdt_in"], w)[0]
    surf = _freqresp(m.a_open, m.b_v[None, :], m.outputs["delta_deg"], w)[0]
    assert abs(surf[0]) == pytest.approx(1.0, abs=1e-3)   # the DDV holds its command at DC
    # the ram (LVDT) loop is in our 10-15 Hz class; the surface behind K_B, K_RD and B_L is not
    assert 10.0 <= _bandwidth_hz(ram, w) <= 15.0
    assert _bandwidth_hz(ram, w) == pytest.approx(12.63, abs=0.05)      # docs/integrated-simulation.md
    assert _bandwidth_hz(surf, w) == pytest.approx(11.31, abs=0.05)     # docs/integrated-simulation.md


def test_surface_bandwidth_is_bounded_by_the_mechanics_not_the_ddv_gain():
    # Analytic limit: an ideal ram loop (LVDT = command) and no load force leave the surface on the
    # spring K2 = (1/K_B + 1/K_RD)^-1 against M_L and B_L:  delta/delta_cmd = K2/(M_L s^2 + B_L s + K2)
    # On the previous calibration (nam-hong-2002-on-bound: M_L 0.17, B_L 908, K_B 45,610) the surface
    # is mechanics-limited; on the shipped one (M_L 0.031, B_L 52, K_B 139,605) the same limit is
    # 429 Hz and the surface follows the ram loop (test_ddv_bandwidth_is_the_documented_one).
    from scipy.optimize import brentq

    ob = models.load_rig("nam-hong-2002-on-bound")
    act = ob.actuator
    k2 = 1.0 / (1.0 / act.backup_stiffness + 1.0 / act.ddv_rod_stiffness)
    def mag(w):
        return abs(k2 / (k2 - act.surface_mass * w * w + 1j * act.surface_damping * w))

    bound_hz = brentq(lambda w: mag(w) - 1 / math.sqrt(2), 1.0, 1e4) / (2 * math.pi)
    assert bound_hz == pytest.approx(7.71, abs=0.01) and bound_hz < 10.0   # docs: no K_out reaches 10 Hz
    w = np.logspace(0, 3, 3000)
    # an 8x stiffer ram loop (K_out 1000 mA/in, ram bandwidth ~98 Hz) with an ideal force source
    # approaches the limit (5 %: the 80 Hz spool adds a little peaking); with the real load actuator
    # and its force loop on the surface the bandwidth stays below 5 Hz
    stiff = models.load_rig("nam-hong-2002-on-bound", overrides=UNLOADED + ["aircraft.ddv.outer_loop_gain=1000"])
    ideal = integrated_model(stiff, stiff.nominal(), load_model="force_source", force_lag_s=1e-6)
    real = integrated_model(stiff, stiff.nominal())
    bw_ideal = _bandwidth_hz(_freqresp(ideal.a_open, ideal.b_v[None, :], ideal.outputs["delta_deg"], w)[0], w)
    bw_real = _bandwidth_hz(_freqresp(real.a_open, real.b_v[None, :], real.outputs["delta_deg"], w)[0], w)
    assert bw_ideal == pytest.approx(bound_hz, rel=0.05)
    assert bw_real < 5.0
    shipped = RIG.actuator
    k2s = 1.0 / (1.0 / shipped.backup_stiffness + 1.0 / shipped.ddv_rod_stiffness)

    def mags(w):
        return abs(k2s / (k2s - shipped.surface_mass * w * w + 1j * shipped.surface_damping * w))

    assert brentq(lambda w: mags(w) - 1 / math.sqrt(2), 1.0, 1e5) / (2 * math.pi) == pytest.approx(428.6, abs=0.1)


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


_coef = st.floats(-1e3, 1e3, allow_nan=False).filter(lambda v: v == 0 or abs(v) > 1e-6)


@given(st.lists(_coef, min_size=1, max_size=6), st.lists(_coef, min_size=1, max_size=7))
@settings(max_examples=200, deadline=None)
def test_controllable_canonical_realisation_is_scipy_tf2ss(num, den):
    """models.integrated._ss writes out scipy.signal.tf2ss (not imported by the package for its
    start-up cost): the same A, B, C, D bit for bit, and the same refusals."""
    import warnings
    from types import SimpleNamespace

    from scipy.signal import tf2ss

    from dlsq.models.integrated import _ss

    tf = SimpleNamespace(num_array=np.array(num), den_array=np.array(den))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = tf2ss(tf.num_array, tf.den_array)
    except ValueError:
        with pytest.raises(ValueError):
            _ss(tf)
        return
    a, b, c, d = _ss(tf)
    assert np.array_equal(a, ref[0]) and np.array_equal(b, ref[1][:, 0]) and np.array_equal(c, ref[2][0])
    assert d == float(ref[3][0, 0])


def test_realisation_of_the_rig_controller_and_prefilter_is_tf2ss():
    from scipy.signal import tf2ss

    from dlsq.models.integrated import _ss

    rig = models.load_rig()
    for tf in (rig.controller, rig.prefilter):
        ref = tf2ss(tf.num_array, tf.den_array)
        a, b, c, d = _ss(tf)
        assert np.array_equal(a, ref[0]) and np.array_equal(c, ref[2][0]) and d == ref[3][0, 0]
