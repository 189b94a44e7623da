"""Evidence numbers against independent references (python-control, scipy, analytic formulas)."""
from __future__ import annotations

import dataclasses
import json
import math
from types import SimpleNamespace

import control
import numpy as np
import pytest
from scipy import signal

from dlsq import models
from dlsq.verification import evidence as E
from dlsq.verification.record import Outcome, WorstCase


@pytest.fixture(scope="module")
def rig():
    return models.load_rig()


def _outcome(rid, samples, values, scope=None):
    return Outcome(requirement_id=rid, title=rid, verdict="pass", check="bandwidth", target="closed_loop",
                   criterion={"op": ">=", "value": 35.0, "unit": "Hz"},
                   worst_case=WorstCase(1.0, 1.0, {}), samples_evaluated=len(values), samples_failed=0,
                   scope=scope or {"vertices": True}, message="",
                   per_sample={"samples": np.asarray(samples).tolist(), "values": list(values),
                               "valid": [v is not None for v in values]})


@pytest.fixture(scope="module")
def ev(rig):
    return _collect(rig)


def _collect(rig):
    vx = rig.box.vertices()
    outs = [_outcome("R-1", vx, [40.0 + i for i in range(7)] + [None], scope={"random": 64, "seed": 7}),
            _outcome("R-2", vx[:3], [1.0, 2.0, 3.0], scope={"random": 16, "seed": 1})]
    scope = SimpleNamespace(random=32, seed=3)
    reqs = [SimpleNamespace(id="R-1", title="one", verification=SimpleNamespace(scope=scope))]
    return E.collect(rig, reqs, outs, producers={})   # without the slow QFT/simulation producers


def test_json_serialisable_without_nan(ev):
    text = json.dumps(ev, allow_nan=False)         # raises on NaN/inf
    assert len(text) < 2_000_000


def test_random_plan_uses_the_largest_random_scope(ev):
    assert (ev["random_samples"]["n"], ev["random_samples"]["seed"]) == (64, 7)
    assert "R-1" in ev["random_samples"]["from"]
    empty = E._random_plan([], [])
    assert (empty["n"], empty["seed"]) == (E.DEFAULT_RANDOM_SAMPLES, E.DEFAULT_SEED)


def test_vertex_closed_loop_magnitude_matches_python_control(rig, ev):
    # reference: python-control's own evaluation of the T coefficients (independent of the
    # factor-wise models.loop.frequency_response used by the evidence); tolerance 1e-9 relative
    w = np.asarray(ev["frequency"]["omega_rad_s"])
    idx = [0, 57, 150, 233, 300, 399]
    loops = rig.loops(rig.box.vertices())
    for i in range(8):
        tf = control.tf(loops.closed_num[i].tolist(), loops.closed_den[i].tolist())
        ref = np.abs(control.frequency_response(tf, w[idx]).complex).ravel()
        got = 10.0 ** (np.asarray(ev["closed_loop"]["vertices_db"][i])[idx] / 20.0)
        np.testing.assert_allclose(got, ref, rtol=1e-9)


def test_bounds_and_nichols_match_python_control(rig, ev):
    w = np.asarray(ev["frequency"]["omega_rad_s"])
    idx = [10, 200, 390]
    for key, tf in (("lower_bound_db", rig.lower_bound), ("upper_bound_db", rig.upper_bound)):
        ref = np.abs(control.frequency_response(tf.to_control(), w[idx]).complex).ravel()
        np.testing.assert_allclose(10.0 ** (np.asarray(ev["closed_loop"][key])[idx] / 20.0), ref, rtol=1e-9)
    loops = rig.loops(rig.box.vertices())
    for i in (0, 7):
        resp = control.frequency_response(control.tf(loops.open_num[i].tolist(), loops.open_den[i].tolist()), w[idx])
        l_ref = resp.complex.ravel()
        mag = 10.0 ** (np.asarray(ev["nichols"]["vertices_magnitude_db"][i])[idx] / 20.0)
        np.testing.assert_allclose(mag, np.abs(l_ref), rtol=1e-9)
        ph = np.asarray(ev["nichols"]["vertices_phase_deg"][i])[idx]
        # same angle modulo a full turn (tolerance 1e-7 deg)
        diff = (ph - np.degrees(np.angle(l_ref)) + 180.0) % 360.0 - 180.0
        np.testing.assert_allclose(diff, 0.0, atol=1e-7)


def test_nichols_phase_is_continuous_and_starts_in_window(ev):
    ph = np.asarray(ev["nichols"]["vertices_phase_deg"])
    assert np.all((ph[:, 0] > -360.0) & (ph[:, 0] <= 0.0))
    assert np.max(np.abs(np.diff(ph, axis=1))) < 90.0        # unwrapped: no 360 deg jumps on this grid


def test_m_circle_contour_is_the_2_db_locus(ev):
    mc = ev["nichols"]["m_circle"]
    ell = 10.0 ** (np.asarray(mc["magnitude_db"]) / 20.0) * np.exp(1j * np.radians(mc["phase_deg"]))
    # analytic: |L/(1+L)| = 10^(2/20) on the contour, to rounding (1e-9 relative)
    np.testing.assert_allclose(np.abs(ell / (1.0 + ell)), 10.0 ** (2.0 / 20.0), rtol=1e-9)
    # circle in the L plane: centre -M^2/(M^2-1), radius M/(M^2-1) -> phase within +-asin(r/c) of -180
    m2 = 10.0 ** (2.0 / 10.0)
    half_width = math.degrees(math.asin(math.sqrt(m2) / m2))
    assert max(mc["phase_deg"]) == pytest.approx(-180.0 + half_width, abs=0.05)
    assert min(mc["phase_deg"]) == pytest.approx(-180.0 - half_width, abs=0.05)


def test_vertex_steps_match_scipy(rig, ev):
    t = np.asarray(ev["step"]["time_s"])
    loops = rig.loops(rig.box.vertices())
    for i in (0, 3, 7):
        _, y = signal.step(signal.lti(loops.closed_num[i], loops.closed_den[i]), T=t)
        np.testing.assert_allclose(ev["step"]["vertices"][i], y, atol=1e-9)   # absolute, unit step
    _, yl = signal.step(signal.lti(rig.lower_bound.num, rig.lower_bound.den), T=t)
    np.testing.assert_allclose(ev["step"]["lower_bound"], yl, atol=1e-9)
    # T_L(0) = 0.99 (Eq. 9): the step of T_L settles there by 0.1 s (poles >= 220 rad/s)
    assert ev["step"]["lower_bound"][-1] == pytest.approx(0.99, abs=1e-6)


def test_envelopes_bound_the_seeded_samples(rig, ev):
    n, seed = ev["random_samples"]["n"], ev["random_samples"]["seed"]
    x = E.random_samples(rig.box, n, seed)
    assert np.all(rig.box.contains(x))
    w = np.asarray(ev["frequency"]["omega_rad_s"])
    db = 20 * np.log10(np.abs(rig.frequency_response(x[:5], w).closed_loop))
    assert np.all(db >= np.asarray(ev["closed_loop"]["envelope_min_db"]) - 1e-12)
    assert np.all(db <= np.asarray(ev["closed_loop"]["envelope_max_db"]) + 1e-12)
    lo, hi = np.asarray(ev["step"]["envelope_min"]), np.asarray(ev["step"]["envelope_max"])
    assert np.all(lo <= hi)


def test_metric_against_parameters_in_human_units(rig, ev):
    r1 = ev["requirements"]["R-1"]
    names = [p["name"] for p in r1["parameters"]]
    assert names == ["flow_gain", "natural_frequency_hz", "damping"]
    hz = np.asarray(r1["parameters"][1]["values"])
    np.testing.assert_allclose(hz, rig.box.vertices()[:, 1] / (2 * math.pi), rtol=1e-15)
    assert set(np.round(hz, 9)) == {40.0, 75.0}          # Eq. 7: 40-75 Hz
    assert r1["metric"][-1] is None and r1["valid"][-1] is False
    assert (r1["op"], r1["limit"], r1["unit"]) == (">=", 35.0, "Hz")


def test_step_evidence_is_the_kernels_exact_response(rig):
    # the report's step curves are the modal responses the overshoot check uses: at the vertex
    # with the worst overshoot, the plotted peak cannot exceed the check's exact sup y
    from dlsq.verification.catalog import get_check
    ev = E.collect(rig, [], [], producers={})
    check = get_check("overshoot")(rig, rig.box.vertices(), target="closed_loop")
    k = int(np.argmax(check.values))
    y = np.asarray(ev["step"]["vertices"][k], float)
    lp = rig.loops(rig.box.vertices()[k:k + 1])
    dc = lp.closed_num[0][-1] / lp.closed_den[0][-1]              # T(0), the overshoot's reference
    peak_pct = 100.0 * (np.nanmax(y) / dc - 1.0)
    assert peak_pct <= check.values[k] + 1e-9
    assert peak_pct >= check.values[k] - 0.5          # the plot's time grid comes close to the peak


def test_optional_producers_are_included_and_failures_noted(rig):
    def fake_qft(r):
        return {"templates": [{"omega_rad_s": 904.0, "phase_deg": [1.0], "magnitude_db": [np.nan]}]}

    def broken(r):
        raise RuntimeError("no aircraft section")

    ev = E.collect(rig, [], [], producers={"qft": ("qft", fake_qft), "integrated_simulation": ("sim", broken)})
    assert ev["qft"]["templates"][0]["magnitude_db"] == [None]        # NaN sanitised
    assert "integrated_simulation" not in ev
    assert any("no aircraft section" in n for n in ev["notes"])


def test_template_points_lie_on_the_plotted_curves(rig, ev):
    at = ev["nichols"]["vertices_at_template"]
    assert at["omega_rad_s"] == [904.0]
    loops = rig.loops(rig.box.vertices())
    w = np.asarray(ev["frequency"]["omega_rad_s"])
    for i in range(8):
        l_ref = control.frequency_response(control.tf(loops.open_num[i].tolist(), loops.open_den[i].tolist()),
                                           [904.0]).complex.ravel()[0]
        assert 10 ** (at["magnitude_db"][i][0] / 20) == pytest.approx(abs(l_ref), rel=1e-9)
        # same branch as the unwrapped curve: within a few degrees of its interpolated phase
        curve = np.interp(np.log(904.0), np.log(w), ev["nichols"]["vertices_phase_deg"][i])
        assert abs(at["phase_deg"][i][0] - curve) < 5.0
        turns = (at["phase_deg"][i][0] - np.degrees(np.angle(l_ref))) / 360.0   # whole turns only
        assert abs(turns - round(turns)) < 1e-9


def _same(a, b) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_rig_evidence_base_gives_the_same_evidence_and_is_used_only_where_its_inputs_match(rig, monkeypatch):
    vx = rig.box.vertices()
    outs = [_outcome("R-1", vx, [40.0 + i for i in range(8)], scope={"random": 64, "seed": 7})]

    def req(n, seed):
        scope = SimpleNamespace(random=n, seed=seed)
        return SimpleNamespace(id="R-1", title="one", verification=SimpleNamespace(scope=scope))

    reqs = [req(64, 7)]
    fresh = E.collect(rig, reqs, outs, producers={})
    base = E.rig_evidence(rig, reqs)
    assert base["plan"]["n"] == 64 and base["plan"]["seed"] == 7
    assert _same(E.collect(rig, reqs, outs, producers={}, base=base), fresh)
    # a base whose inputs differ from the run's is not used: its pieces are recomputed
    other = E.rig_evidence(rig, [req(16, 1)], duration_s=0.3)
    assert other["plan"] != base["plan"]
    assert _same(E.collect(rig, reqs, outs, producers={}, base=other), fresh)
    # the step duration follows the outcomes (a long settling time): a base drawn for 0.1 s is not used
    slow = _outcome("R-2", vx[:1], [0.5], scope={"vertices": True})
    slow = dataclasses.replace(slow, check="settling_time", criterion={"op": "<=", "value": 1.0, "unit": "s"},
                               worst_case=WorstCase(0.5, 0.5, {}))
    got = E.collect(rig, reqs, outs + [slow], producers={}, base=base)
    assert got["step"]["time_s"][-1] == pytest.approx(0.6)
    assert _same(got, E.collect(rig, reqs, outs + [slow], producers={}))
