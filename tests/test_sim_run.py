"""Time simulation of the Sec. 4.2 pull-up (models.simulate): physics, limits, accuracy, settings."""
import dataclasses
import json
import math

import numpy as np
import pytest

from dlsq import models
from dlsq.models.simulate import clear_cache, simulate, simulate_force_source
from dlsq.models.simulation_metrics import (nz_settling_time, replication_error, replication_spread,
                                            simulation_evidence, travel_mismatch)

RIG = models.load_rig()
V = RIG.box.vertices()
TWO = V[[0, 7]]                    # the two opposite extreme valve cases


def unstable_vertex_rig():
    """The default rig with the force controller G x 2 (+6.02 dB): above the 5.47 dB force-loop
    gain margin of vertex Kq+/wn+/z- (index 6) and below the 6.56 dB of the next vertex on the
    calibrated rig, so exactly that vertex's coupled loop is unstable (asserted where used)."""
    import dataclasses

    g = RIG.controller
    return dataclasses.replace(RIG, controller=dataclasses.replace(g, num=tuple(2.0 * c for c in g.num)))


def test_nz_shows_the_non_minimum_phase_dip_then_reaches_1g():
    # 6 s: the slowest closed-loop mode (-4.30 +/- 4.63j rad/s) has decayed to < 1e-6 of its start
    r = simulate(RIG, TWO, duration_s=6.0)
    t = r.time_s
    early = t < 0.3
    # the taileron's direct lift first pushes n_z the wrong way (Fig. 9, first plot)
    assert np.all(r.nz_g[:, early].min(axis=1) < -0.01)
    assert np.all(t[r.nz_g.argmin(axis=1)] < 0.15)
    # integral action: no steady-state error; the trim of Eq. 13 at 1 g is reached
    alpha, q, delta = RIG.aircraft.airframe.trim(1.0)
    np.testing.assert_allclose(r.nz_g[:, -1], 1.0, rtol=1e-4)
    np.testing.assert_allclose(r.alpha_rad[:, -1], alpha, rtol=1e-3)
    np.testing.assert_allclose(r.delta_deg[:, -1], delta, rtol=2e-3)   # surface = DDV command less structural give


def test_trim_deflection_reverses_sign_for_the_unstable_airframe():
    r = simulate(RIG, TWO)
    # nose-up demand: trailing edge up first (delta < 0), then down to hold the unstable airframe
    assert np.all(r.delta_deg.min(axis=1) < 0) and np.all(r.delta_deg[:, -1] > 0)


def test_linear_variant_is_exact_on_any_grid():
    a = simulate(RIG, TWO, dt_s=1e-3)
    b = simulate(RIG, TWO, dt_s=5e-4)
    # ZOH of a step input is exact: the coarse grid equals every second point of the fine one
    np.testing.assert_allclose(a.moment_replicated_lbf_in, b.moment_replicated_lbf_in[:, ::2], rtol=0,
                               atol=1e-9 * np.abs(a.moment_replicated_lbf_in).max())


def test_ideal_force_source_limit_drives_the_error_to_zero():
    lags = [1e-2, 1e-3, 1e-4, 1e-5]
    peak = [replication_error(simulate_force_source(RIG, TWO, lag)).peak_pct.max() for lag in lags]
    assert all(b < a for a, b in zip(peak, peak[1:]))          # monotone decrease
    assert peak[-1] < 0.01                                     # < 0.01 % of the peak demand
    # first-order lag: error ~ lag * dM/dt, so a tenfold smaller lag gives ~ a tenfold smaller error
    for a, b in zip(peak[1:], peak[2:]):
        assert 8.0 < a / b < 12.0


def test_linear_and_nonlinear_agree_for_a_small_command():
    a = simulate(RIG, TWO, command_g=0.01)
    b = simulate(RIG, TWO, command_g=0.01, variant="nonlinear")
    peak = np.abs(a.moment_demand_lbf_in).max(axis=1, keepdims=True)
    # square-root flow deviates by ~P_L/(2 P_S) ~ 1e-5 at 0.01 g; stated tolerance 1e-4 of the peak
    assert np.all(np.abs(a.moment_replicated_lbf_in - b.moment_replicated_lbf_in) / peak < 1e-4)
    np.testing.assert_allclose(a.nz_g, b.nz_g, rtol=0, atol=1e-4 * 0.01)


def test_nonlinear_effect_grows_with_the_command():
    diffs = []
    for c in (0.01, 1.0):
        a = simulate(RIG, TWO, command_g=c)
        b = simulate(RIG, TWO, command_g=c, variant="nonlinear")
        peak = np.abs(a.moment_demand_lbf_in).max()
        diffs.append(np.abs(a.moment_replicated_lbf_in - b.moment_replicated_lbf_in).max() / peak)
    # the flow nonlinearity scales with the load pressure, i.e. with the command: ~100x here
    assert 30.0 < diffs[1] / diffs[0] < 300.0


def test_halving_the_solver_tolerance_changes_the_metrics_little():
    a = simulate(RIG, V, variant="nonlinear")
    b = simulate(RIG, V, variant="nonlinear", rtol=0.5e-6, atol=0.5e-6)
    ra, rb = replication_error(a), replication_error(b)
    # stated accuracy of the default tolerances: < 0.001 percentage points on peak and RMS error
    assert np.abs(ra.peak_pct - rb.peak_pct).max() < 1e-3
    assert np.abs(ra.rms_pct - rb.rms_pct).max() < 1e-3
    assert a.solver["method"] == "Radau" and "successfully" in a.solver["message"]


def test_metrics_on_synthetic_traces_with_known_answers():
    # Traces built by hand (not by the simulator), so each metric has a closed form:
    # demand M sin(w t), replicated = demand + e0 cos(w t) (peak error e0, RMS error e0/sqrt(2) over
    # whole periods), n_z = 1 - exp(-t/tau) (5 % settling at tau ln 20), DDV travel A sin, load
    # travel -(A - d) sin (mismatch 100 d/A).
    base = simulate(RIG, TWO[:1])
    t = np.linspace(0.0, 2.0, 20001)                      # 2 s = 4 whole periods of 2 Hz
    w, m, e0, tau, a, d = 2 * np.pi * 2.0, 4000.0, 120.0, 0.05, 0.3, 0.012
    row = lambda v: np.asarray(v, float)[None, :]        # noqa: E731
    syn = dataclasses.replace(
        base, time_s=t, moment_demand_lbf_in=row(m * np.sin(w * t)),
        moment_replicated_lbf_in=row(m * np.sin(w * t) + e0 * np.cos(w * t)),
        nz_g=row(1.0 - np.exp(-t / tau)), ddv_travel_in=row(a * np.sin(w * t)),
        load_travel_in=row(-(a - d) * np.sin(w * t)))
    rep = replication_error(syn)
    assert rep.peak_pct[0] == pytest.approx(100 * e0 / m, rel=1e-6)
    assert rep.rms_pct[0] == pytest.approx(100 * e0 / np.sqrt(2) / m, rel=1e-3)
    assert travel_mismatch(syn)[0] == pytest.approx(100 * d / a, rel=1e-6)
    st = nz_settling_time(syn, 0.05)
    assert st.settled[0] and st.time_s[0] == pytest.approx(tau * np.log(20.0), abs=2 * (t[1] - t[0]))
    assert replication_spread(syn, syn)[0] == 0.0
    # and on a real run: the replicated moment is the load-cell force times the horn radius (Fig. 4B)
    np.testing.assert_allclose(base.moment_replicated_lbf_in, base.force_lbf * 5.0)   # R_H = 5 in


def test_result_is_frozen_and_cached():
    a = simulate(RIG, TWO)
    assert simulate(RIG, TWO) is a
    assert simulate(RIG, TWO, variant="nonlinear") is not a
    with pytest.raises(ValueError):
        a.nz_g[0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.variant = "x"
    other = RIG.with_actuator(rod_stiffness=200000.0)
    assert simulate(other, TWO) is not a                       # the physics is part of the key
    clear_cache()
    assert simulate(RIG, TWO) is not a


def test_stiffer_rod_gives_a_larger_mismatch():
    # Sec. 4.2: a stiffer connection than K_RL = 100,000 lbf/in is expected to give a larger mismatch
    # (on the calibrated rig the coupled loop stays stable over this range, asserted below)
    peaks = []
    for k in (50000.0, 100000.0, 150000.0):
        r = simulate(RIG.with_actuator(rod_stiffness=k), V)
        assert r.stable.all()
        peaks.append(replication_error(r).peak_pct.max())
    assert peaks[0] < peaks[1] < peaks[2]


def test_nonlinear_skips_unstable_samples_and_flags_them():
    rig = unstable_vertex_rig()                            # vertex Kq+/wn+/z- loses force-loop stability
    r = simulate(rig, V, variant="nonlinear", duration_s=1.0)
    np.testing.assert_array_equal(r.integrated, r.stable)
    assert r.stable.sum() == 7 and not r.stable[6]
    assert r.solver["not_integrated"] == 1
    # the stable rows are the nonlinear solution (same as integrating them alone, to solver accuracy)
    alone = simulate(rig, V[r.stable], variant="nonlinear", duration_s=1.0)
    peak = np.abs(alone.moment_demand_lbf_in).max()
    assert np.abs(r.moment_replicated_lbf_in[r.stable] - alone.moment_replicated_lbf_in).max() < 1e-4 * peak


@pytest.mark.parametrize("kwargs, name", [
    ({"duration_s": -1.0}, "duration_s"), ({"duration_s": 0.0}, "duration_s"), ({"duration_s": math.nan}, "duration_s"),
    ({"dt_s": 0.0}, "dt_s"), ({"dt_s": 10.0}, "dt_s"), ({"variant": "quadratic"}, "variant"),
    ({"command_g": math.inf}, "command_g"), ({"command_g": math.nan}, "command_g"), ({"rtol": 0.0}, "rtol"),
    ({"atol": -1e-6}, "atol"), ({"command_g": "1"}, "command_g"),
])
def test_bad_settings_raise_value_error_naming_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        simulate(RIG, TWO, **kwargs)


def test_bad_samples_raise():
    with pytest.raises(ValueError, match="shape"):
        simulate(RIG, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="positive"):
        simulate(RIG, -TWO)


def test_evidence_is_json_with_fig9_traces():
    ev = simulation_evidence(RIG)
    text = json.dumps(ev)
    assert len(text) > 1000
    assert len(ev["cases"]) == 8 and len(ev["time_s"]) <= 400
    r = simulate(RIG, V, variant="nonlinear")
    stride = int(math.ceil(r.time_s.size / 400))
    for i, case in enumerate(ev["cases"]):
        for key in ("nz_g", "ddv_deflection_deg", "load_actuator_deflection_deg", "moment_demand_lbf_in",
                    "moment_replicated_lbf_in"):
            assert len(case[key]) == len(ev["time_s"])
        np.testing.assert_allclose(case["moment_replicated_lbf_in"], r.moment_replicated_lbf_in[i, ::stride])
        assert case["label"] == RIG.box.vertex_labels()[i]


def test_linear_run_matches_an_independent_lti_solver():
    from scipy import signal

    from dlsq.models.integrated import integrated_model

    r = simulate(RIG, TWO[:1])
    m = integrated_model(RIG, TWO[:1])
    c = np.stack([m.outputs["moment_replicated_lbf_in"], m.outputs["nz_g"]])
    sys = signal.StateSpace(m.a[0], m.b_cmd[0][:, None], c, np.zeros((2, 1)))
    t_ref, y_ref = signal.step(sys, T=r.time_s)          # scipy's own matrix-exponential step response
    scale = np.abs(y_ref).max(axis=0)
    np.testing.assert_allclose(r.moment_replicated_lbf_in[0], y_ref[:, 0], rtol=0, atol=1e-8 * scale[0])
    np.testing.assert_allclose(r.nz_g[0], y_ref[:, 1], rtol=0, atol=1e-8 * scale[1])


def test_steady_replication_error_is_one_minus_T0():
    # at rest the DDV's motion no longer disturbs the load actuator: F/F_cmd -> T(0) of the force loop
    r = simulate(RIG, V)
    loops = RIG.loops(V)
    t0 = loops.closed_num[:, -1] / loops.closed_den[:, -1]
    np.testing.assert_allclose(r.force_lbf[:, -1] / r.force_command_lbf[:, -1], t0, rtol=1e-5)
