"""Unit tests of the Sec. 4.2 simulation checks (verification/checks/simulation.py)."""
import dataclasses

import numpy as np
import pytest

from dlsq import models
from dlsq.models.simulate import simulate
from dlsq.models.simulation_metrics import nz_settling_time, replication_error, replication_spread, travel_mismatch
from dlsq.verification.catalog import get_check

RIG = models.load_rig()
V = RIG.box.vertices()
# pitch law without n_z and q feedback: the unstable airframe stays unstable
UNSTABLE = models.load_rig(overrides=["aircraft.pitch_law.g_nz=0", "aircraft.pitch_law.g_q=0"])
SIM_CHECKS = ("nz_command_settling", "hinge_moment_peak_error", "hinge_moment_rms_error", "hinge_moment_spread",
              "travel_following_error")


def _run(name, rig=RIG, x=V, **opts):
    return get_check(name)(rig, x, target="integrated_simulation", options=opts)


def test_registered_as_simulation_checks():
    for name in SIM_CHECKS:
        spec = get_check(name)
        assert spec.kind == "simulation" and spec.targets == ("integrated_simulation",)
        assert spec.options["variant"].choices == ("linear", "nonlinear")
        assert "Definition" in spec.definition


@pytest.mark.check("nz_command_settling")
def test_nz_command_settling():
    m = _run("nz_command_settling")
    st = nz_settling_time(simulate(RIG, V), 0.05)
    np.testing.assert_allclose(m.values, st.time_s)
    assert m.valid.all() and np.all(m.extra["nz_min_g"] < 0)           # the NMP dip is reported
    # a 0.1 % band is not reached within 0.4 s (5 % settling takes 0.54 s): invalid (not settled), never a pass
    short = _run("nz_command_settling", band_pct=0.1, duration_s=0.4)
    assert not short.valid.any() and "not inside the band" in short.reasons[0]
    with pytest.raises(ValueError, match="band_pct"):
        _run("nz_command_settling", band_pct=0.0)


@pytest.mark.check("nz_command_settling")
def test_nz_command_settling_unstable_is_invalid():
    m = _run("nz_command_settling", rig=UNSTABLE, x=V[:2])
    assert not m.valid.any() and "unstable" in m.reasons[0]


@pytest.mark.check("hinge_moment_peak_error")
def test_hinge_moment_peak_error():
    m = _run("hinge_moment_peak_error")
    rep = replication_error(simulate(RIG, V, variant="nonlinear"))
    np.testing.assert_allclose(m.values, rep.peak_pct)
    np.testing.assert_allclose(m.extra["peak_demand_lbf_in"], rep.peak_demand_lbf_in)
    lin = _run("hinge_moment_peak_error", variant="linear")
    np.testing.assert_allclose(lin.values, replication_error(simulate(RIG, V)).peak_pct)
    bad = _run("hinge_moment_peak_error", rig=UNSTABLE, x=V[:1], variant="linear")
    assert not bad.valid[0]


@pytest.mark.check("hinge_moment_peak_error")
def test_peak_error_chunks_give_the_same_values():
    from dlsq.verification.checks import simulation as mod

    rng = np.random.default_rng(3)
    x = RIG.box.from_unit_cube(rng.random((mod.CHUNK_SAMPLES + 3, 3)))
    m = _run("hinge_moment_peak_error", x=x, variant="linear")
    whole = replication_error(simulate(RIG, x)).peak_pct
    np.testing.assert_allclose(m.values, whole, rtol=1e-12)


@pytest.mark.check("hinge_moment_rms_error")
def test_hinge_moment_rms_error():
    m = _run("hinge_moment_rms_error")
    rep = replication_error(simulate(RIG, V, variant="nonlinear"))
    np.testing.assert_allclose(m.values, rep.rms_pct)
    assert np.all(m.values < m.extra["peak_error_pct"])              # RMS never exceeds the peak
    bad = _run("hinge_moment_rms_error", rig=UNSTABLE, x=V[:1], variant="linear")
    assert not bad.valid[0]


@pytest.mark.check("hinge_moment_spread")
def test_hinge_moment_spread():
    x = np.vstack([RIG.nominal(), V])
    m = _run("hinge_moment_spread", x=x)
    # the nominal against itself: zero up to the solver's accuracy (the stacked solve shares step
    # sizes over the batch, so a sample's trajectory depends on its batch at the tolerance level)
    assert m.values[0] < 1e-3
    lin = _run("hinge_moment_spread", x=x, variant="linear")
    assert lin.values[0] == 0.0                                       # exact for the linear variant
    ref = simulate(RIG, RIG.nominal(), variant="nonlinear")
    np.testing.assert_allclose(m.values, replication_spread(simulate(RIG, x, variant="nonlinear"), ref))
    assert np.all(m.values[1:] > 0)
    bad = _run("hinge_moment_spread", rig=UNSTABLE, x=V[:1], variant="linear")
    assert not bad.valid[0]


@pytest.mark.check("travel_following_error")
def test_travel_following_error():
    m = _run("travel_following_error")
    r = simulate(RIG, V)
    np.testing.assert_allclose(m.values, travel_mismatch(r))
    # the mismatch is the DDV rod compression F_D/K_RD: a 10x stiffer rod gives ~10x less
    stiff = _run("travel_following_error", rig=RIG.with_actuator(ddv_rod_stiffness=1e7))
    assert np.all(stiff.values < 0.2 * m.values)
    bad = _run("travel_following_error", rig=UNSTABLE, x=V[:1])
    assert not bad.valid[0]


@pytest.mark.check("hinge_moment_peak_error")
def test_unstable_vertex_fails_the_nonlinear_check_without_crashing():
    # force controller G x 2 (+6.02 dB): exceeds the 5.47 dB force-loop gain margin of vertex
    # Kq+/wn+/z- (index 6) only; the other seven vertices keep >= 6.56 dB
    g = RIG.controller
    rig = dataclasses.replace(RIG, controller=dataclasses.replace(g, num=tuple(2.0 * c for c in g.num)))
    m = _run("hinge_moment_peak_error", rig=rig, duration_s=1.0)
    assert list(np.flatnonzero(~m.valid)) == [6]
    # the force loop itself is unstable there: the reason says so with its pole; its value is
    # undefined (NaN, shown as "undefined"), the seven stable vertices keep finite values
    assert m.reasons[6].startswith("force loop unstable: rightmost closed-loop pole +")
    assert np.isnan(m.values[6]) and np.all(np.isfinite(np.delete(m.values, 6)))
    force = m.extra["force_loop_max_pole_real_rad_s"]
    assert force[6] > 0 > np.delete(force, 6).max()
