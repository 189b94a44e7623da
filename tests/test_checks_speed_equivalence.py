"""The optimised checks give the values of a straightforward reference (no timing asserts).

The speed work (``verification.lti``: rank-3/rank-9 matrix-product grid scans, batched-matmul modal
step response with short running products, negligible tail modes skipped) must not change any
value.  Each reference here is the plain definition: complex ``loop_response`` on the whole grid
(numpy's own ``np.nonzero`` / ``argmax``) with the same refinement primitives, and the step response
as T(0) + sum_k Re(c_k exp(p_k t)) with one ``np.exp`` per mode and time point.  Samples: 300 random
points plus the 8 vertices of the box, on both shipped rigs and on a re-tuned rig WITH overshoot.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dlsq import models
from dlsq.verification import lti
from dlsq.verification.checks import frequency, step
from dlsq.verification.catalog import get_check

#: re-tuned load actuator whose step response overshoots (several % over the box)
OVERSHOOT_RIG = ("load_actuator.amplifier_gain=3", "load_actuator.surface_mass=0.5",
                 "load_actuator.surface_damping=200", "load_actuator.backup_stiffness=500000",
                 "load_actuator.total_volume=20", "load_actuator.flow_pressure_coefficient=2e-4")
RIGS = {"default": ("nam-hong-2002", ()), "lead": ("nam-hong-2002-lead", ()),
        "overshoot": ("nam-hong-2002", OVERSHOOT_RIG)}
REL = 1e-9       # the brief's equivalence tolerance (relative), see _close


def _samples(rig, n=300, seed=3):
    return np.concatenate([rig.box.vertices(), rig.box.to_unit(np.random.default_rng(seed).random((n, 3)))])


@pytest.fixture(scope="module", params=sorted(RIGS))
def case(request):
    name, overrides = RIGS[request.param]
    rig = models.load_rig(name, overrides=overrides)
    return request.param, rig, _samples(rig)


def _close(a, b, rel=REL, abs_=0.0):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    np.testing.assert_allclose(a, b, rtol=rel, atol=abs_)


W = frequency.log_grid({"grid_points": 2000, "grid_min_rad_s": 0.1, "grid_max_rad_s": 1e5})


# --- straightforward references (the definitions in the check docstrings, complex arithmetic) ----
def _ref_bandwidth(rig, x, drop=3.0):
    lp = rig.loops(x)
    dc = lp.closed_num[:, -1] / lp.closed_den[:, -1]
    level = 20 * np.log10(np.abs(dc)) - drop
    t_db = 20 * np.log10(np.abs(lti.loop_response(rig, x, W, "closed_loop")))
    below = t_db < level[:, None]
    has, j = below.any(axis=1), np.argmax(below, axis=1)
    value = np.where(has, W[j], W[-1])
    idx = np.flatnonzero(has & (j > 0))
    value[idx] = lti.bisect_bracket(lambda ww: frequency._at_db(rig, x[idx], ww, "closed_loop") - level[idx],
                                    W[j[idx] - 1], W[j[idx]])
    return value / (2 * np.pi), has & (j > 0)


def _ref_gain_margin(rig, x):
    lw = lti.loop_response(rig, x, W, "open_loop")
    si, ji = np.nonzero((np.sign(lw.imag[:, :-1]) != np.sign(lw.imag[:, 1:]))
                        & ((lw.real[:, :-1] < 0) | (lw.real[:, 1:] < 0)))
    wc = lti.bisect_bracket(lambda ww: frequency._at(rig, x[si], ww, "open_loop").imag, W[ji], W[ji + 1])
    lc = frequency._at(rig, x[si], wc, "open_loop")
    value = -frequency._at_db(rig, x, np.full(x.shape[0], W[-1]), "open_loop")
    for i in range(x.shape[0]):
        m = (si == i) & (lc.real < 0) & (np.abs(lc) < 1)
        if m.any():
            value[i] = (-20 * np.log10(np.abs(lc[m]))).min()
    return value


def _ref_phase_margin(rig, x):
    above = np.abs(lti.loop_response(rig, x, W, "open_loop")) >= 1.0
    si, ji = np.nonzero(above[:, :-1] != above[:, 1:])
    wc = lti.bisect_bracket(lambda ww: frequency._at_db(rig, x[si], ww, "open_loop"), W[ji], W[ji + 1])
    pm = frequency._wrap_deg(180 + np.degrees(np.angle(frequency._at(rig, x[si], wc, "open_loop"))))
    return np.array([pm[si == i].min() if (si == i).any() else 180.0 for i in range(x.shape[0])])


def _ref_m_circle(rig, x):
    j = np.argmax(np.abs(lti.loop_response(rig, x, W, "complementary")), axis=1)
    grid_peak = frequency._at_db(rig, x, W[j], "complementary")
    lo, hi = W[np.maximum(j - 1, 0)], W[np.minimum(j + 1, W.size - 1)]
    _, peak = lti.golden_max(lambda ww: frequency._at_db(rig, x, ww, "complementary"), lo, hi)
    return np.maximum(peak, grid_peak)


def _direct_response(ms: lti.ModalStep, t, derivative=False):
    """T(0) + sum_k Re(c_k exp(p_k t)) (or sum_k Re(c_k p_k exp(p_k t))), every mode, every time."""
    t = np.asarray(t, dtype=float)
    tt = t[None, :] if t.ndim == 1 else t
    c = ms.amplitudes * ms.poles if derivative else ms.amplitudes
    y = sum((c[:, k : k + 1] * np.exp(ms.poles[:, k : k + 1] * tt)).real for k in range(ms.poles.shape[1]))
    return y if derivative else y + ms.final_value[:, None]


# --- tests ---------------------------------------------------------------------------------------
@pytest.mark.check("bandwidth")
def test_bandwidth_equals_the_complex_grid_reference(case):
    _, rig, x = case
    m = get_check("bandwidth")(rig, x, target="closed_loop")
    ref, crossed = _ref_bandwidth(rig, x)
    _close(m.values, ref)
    stable = get_check("stability")(rig, x, target="closed_loop").values < 0
    assert np.array_equal(m.valid, crossed & stable)


@pytest.mark.check("gain_margin")
def test_gain_margin_equals_the_complex_grid_reference(case):
    _, rig, x = case
    m = get_check("gain_margin")(rig, x, target="open_loop")
    _close(m.values, _ref_gain_margin(rig, x), abs_=1e-9)     # dB; abs for margins near 0 dB


@pytest.mark.check("phase_margin")
def test_phase_margin_equals_the_complex_grid_reference(case):
    _, rig, x = case
    m = get_check("phase_margin")(rig, x, target="open_loop")
    _close(m.values, _ref_phase_margin(rig, x), abs_=1e-9)    # deg


@pytest.mark.check("m_circle_peak")
def test_m_circle_peak_equals_the_complex_grid_reference(case):
    _, rig, x = case
    m = get_check("m_circle_peak")(rig, x, target="complementary")
    _close(m.values, _ref_m_circle(rig, x), abs_=1e-9)        # dB


def test_grid_scans_match_the_factor_wise_response(case):
    # expanded quadratic forms vs |loop_response|^2: measured <= 1.1e-14 relative; 1e-13 asserted
    _, rig, x = case
    for target in ("open_loop", "complementary", "closed_loop"):
        ref = np.abs(lti.loop_response(rig, x, W, target)) ** 2
        _close(lti.loop_gain_sq_scan(rig, x, W, target), ref, rel=1e-13)
    im, re = lti.open_loop_phase_parts(rig, x, W)
    lw = lti.loop_response(rig, x, W, "open_loop")
    big = np.abs(lw) > 1e-12 * np.abs(lw).max(axis=1, keepdims=True)     # signs away from exact zeros
    assert np.array_equal(np.signbit(im)[big], np.signbit(lw.imag)[big])
    assert np.array_equal(np.signbit(re)[big], np.signbit(lw.real)[big])


@pytest.mark.check("overshoot")
def test_modal_step_equals_direct_exponentials_on_the_check_grid(case):
    # the batched-matmul head (running products over <= 32 factors) and the tail that skips modes
    # below 1e-18 of the row's scale vs one exp per mode and time; 1e-12 of |T(0)| + sum |c_k|
    _, rig, x = case
    ms = step.closed_loop_step(rig, x)
    opts = {"duration_s": 0.2, "time_points": 1001, "max_duration_s": 100.0}
    t = step._horizon(ms, step._time_grid(opts), 1e-4 * np.abs(ms.final_value), opts)
    scale = (np.abs(ms.final_value) + np.abs(ms.amplitudes).sum(axis=1))[:, None]
    ok = ~ms.fallback
    for derivative in (False, True):
        got = (ms.derivative(t) if derivative else ms.response(t))[ok]
        ref = _direct_response(ms, t, derivative)[ok]
        s = scale[ok] * (np.abs(ms.poles[ok]).max(axis=1, keepdims=True) if derivative else 1.0)
        assert np.max(np.abs(got - ref) / s) < 1e-12


@pytest.mark.check("overshoot")
def test_overshoot_equals_a_dense_direct_reference(case):
    # reference: direct exponentials on a 40,001-point grid of [0, 0.2 s] plus the check's tail, the
    # maximum refined by bisection of the direct dy/dt; the 1001-point check grid differs by 2e-14
    name, rig, x = case
    m = get_check("overshoot")(rig, x, target="closed_loop")
    ms = step.closed_loop_step(rig, x)
    opts = {"duration_s": 0.2, "time_points": 1001, "max_duration_s": 100.0}
    t_check = step._horizon(ms, step._time_grid(opts), 1e-4 * np.abs(ms.final_value), opts)
    t = np.concatenate([np.linspace(0.0, 0.2, 40_001), t_check[1001:]])
    y = _direct_response(ms, t)
    j = np.argmax(y, axis=1)
    peak = y[np.arange(len(x)), j]
    inner = np.flatnonzero((j > 0) & (j < t.size - 1))
    sub = step._subset(ms, inner)
    tr = lti.bisect_bracket(lambda tt: _direct_response(sub, tt[:, None], True)[:, 0],
                            t[j[inner] - 1], t[j[inner] + 1], log=False)
    yr = _direct_response(sub, tr[:, None])[:, 0]
    peak[inner] = np.maximum(peak[inner], yr)
    final = ms.final_value
    ref = 100.0 * (np.maximum(peak, final) - final) / final
    _close(m.values, ref, rel=1e-9, abs_=1e-9)                # %-points
    if name == "overshoot":
        assert m.values.max() > 1.0                           # the rig really overshoots


def test_modal_step_per_sample_times_and_an_unstable_loop():
    # per-sample times (the refinement path: plain exp, no uniform prefix) vs direct exponentials
    rig = models.load_rig()
    x = _samples(rig, n=20)
    ms = step.closed_loop_step(rig, x)
    tt = np.random.default_rng(0).random((x.shape[0], 5)) * 0.3
    _close(ms.response(tt), _direct_response(ms, tt), rel=1e-12, abs_=1e-12 * np.abs(ms.final_value).max())
    # an unstable closed loop (G x 4 = +12 dB, above the 6.6 dB worst-vertex gain margin): the
    # growing modes go through the batched head and the tail without skipping, as the reference
    g = rig.controller
    bad = dataclasses.replace(rig, controller=dataclasses.replace(g, num=tuple(4.0 * c for c in g.num)))
    ms = step.closed_loop_step(bad, rig.box.vertices())
    assert (ms.poles.real.max(axis=1) > 0).any()
    t = np.concatenate([np.linspace(0.0, 0.2, 1001), np.geomspace(0.2, 0.5, 40)[1:]])
    got, ref = ms.response(t), _direct_response(ms, t)
    ok = ~ms.fallback
    scale = (np.abs(ms.final_value) + np.abs(ms.amplitudes).sum(axis=1))[:, None] * np.maximum(
        1.0, np.exp(ms.poles.real.max(axis=1, keepdims=True) * t[None, :]))
    assert np.max(np.abs(got - ref)[ok] / scale[ok]) < 1e-12
