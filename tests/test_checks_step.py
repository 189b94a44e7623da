"""Tests of the exact step response (verification.metrics.step_response.ModalStep) and the time-domain checks."""
from __future__ import annotations

import dataclasses
import functools

import control
import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from dlsq import models
from dlsq.verification.catalog import get_check
from dlsq.verification.metrics import step_response as lti_step

#: The checks are tested against references on the previous calibration (docs/calibration.md
#: section 6): its loops have the structures these tests need (a mid-band sag below -3 dB,
#: non-monotone |L|, a vertex made unstable by G x 2.5). The default rig is covered by
#: tests/test_checks_speed_equivalence.py and tests/test_calibration.py.
RIG = models.load_rig("nam-hong-2002-on-bound")
VERTICES = RIG.box.vertices()
LABELS = RIG.box.vertex_labels()
UNIT = st.tuples(*[st.floats(0.0, 1.0)] * 3)
T_FINE = np.linspace(0.0, 0.2, 20_001)      # scipy reference grid, 10 us
T_PC = np.linspace(0.0, 0.2, 4_001)         # python-control grid, 50 us (its step_info is slow)


def _closed(sample):
    lp = RIG.loops(np.asarray(sample, dtype=float)[None, :])
    return lp.closed_num[0], lp.closed_den[0]


# ---------------------------------------------------------------------------------------------
def test_modal_step_of_a_second_order_system_is_analytic():
    # y = 1 - exp(-z w t) (cos wd t + z/sqrt(1-z^2) sin wd t); peak at pi/wd, overshoot
    # exp(-pi z / sqrt(1 - z^2)).  Tolerance 1e-12 absolute.
    w, z = 300.0, 0.3
    wd = w * np.sqrt(1 - z * z)
    ms = lti_step.modal_step([[w * w]], [[1.0, 2 * z * w, w * w]])
    t = np.linspace(0, 0.1, 1001)
    ref = 1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / np.sqrt(1 - z * z) * np.sin(wd * t))
    np.testing.assert_allclose(ms.response(t)[0], ref, atol=1e-12)
    tp = np.array([np.pi / wd])
    assert ms.response(tp)[0, 0] - 1 == pytest.approx(np.exp(-np.pi * z / np.sqrt(1 - z * z)), abs=1e-12)
    assert abs(ms.derivative(tp)[0, 0]) < 1e-9 * w
    assert not ms.fallback.any()


def test_modal_step_falls_back_to_expm_for_repeated_poles():
    # 1/(s+1)^3 has a triple pole: partial fractions break down; the expm path is exact.
    ms = lti_step.modal_step([[1.0]], [np.poly([-1.0, -1.0, -1.0])])
    assert ms.fallback.all()
    t = np.linspace(0.0, 10.0, 51)
    np.testing.assert_allclose(ms.response(t)[0], 1 - np.exp(-t) * (1 + t + t * t / 2), atol=1e-12)
    np.testing.assert_allclose(ms.derivative(t)[0], t * t / 2 * np.exp(-t), atol=1e-12)
    t2 = np.array([0.0, 0.3, 2.0, 7.0])             # non-uniform times: one expm per point
    np.testing.assert_allclose(ms.response(t2)[0], 1 - np.exp(-t2) * (1 + t2 + t2 * t2 / 2), atol=1e-12)
    assert ms.envelope(np.array([10.0]))[0, 0] >= abs(ms.response([10.0])[0, 0] - 1.0)


def test_step_response_matches_scipy_and_python_control_at_vertices():
    lp = RIG.loops(VERTICES)
    t = np.linspace(0.0, 0.2, 2001)
    y = lti_step.step_response_batch(lp.closed_num, lp.closed_den, t)
    for i in range(8):
        _, ref = scipy.signal.step((lp.closed_num[i], lp.closed_den[i]), T=t)
        np.testing.assert_allclose(y[i], ref, atol=1e-9)     # scipy: eigen-decomposition too
        pc = control.step_response(control.tf(lp.closed_num[i].tolist(), lp.closed_den[i].tolist()), T=t)
        # python-control's own realisation of the wide-coefficient tf is less accurate (~1e-4)
        np.testing.assert_allclose(y[i], pc.outputs, atol=3e-4)
    env = lti_step.modal_step(lp.closed_num, lp.closed_den).envelope(t)
    assert (env + 1e-12 >= np.abs(y - lp.closed_num[:, -1:] / lp.closed_den[:, -1:])).all()


# ---------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=16)
def _scipy_step(key: tuple) -> np.ndarray:
    num, den = _closed(np.array(key))
    return scipy.signal.step((num, den), T=T_FINE)[1]


@functools.lru_cache(maxsize=16)
def _pc_step_info(key: tuple) -> dict:
    num, den = _closed(np.array(key))
    return control.step_info(control.tf(num.tolist(), den.tolist()), T=T_PC, SettlingTimeThreshold=0.02)


def _reference_overshoot(sample):
    num, den = _closed(sample)
    y = _scipy_step(tuple(float(c) for c in sample))
    yinf = num[-1] / den[-1]
    return 100 * (max(y.max(), yinf) - yinf) / yinf, y, yinf


@pytest.mark.check("overshoot")
def test_overshoot_matches_references_at_vertices():
    m = get_check("overshoot")(RIG, VERTICES, target="closed_loop")
    assert m.valid.all()
    for i, v in enumerate(VERTICES):
        ref, y, _ = _reference_overshoot(v)
        # 10 us reference grid: the refined peak is >= the sampled one and exceeds it by less than
        # the curvature bound |y''| dt^2 / 8 (< 1e-4 %-points here)
        assert ref - 1e-9 <= m.values[i] <= ref + 1e-4, LABELS[i]
        info = _pc_step_info(tuple(float(c) for c in v))
        assert m.values[i] == pytest.approx(info["Overshoot"], abs=0.02), LABELS[i]   # pc ~1e-4 error
        if m.values[i] > 0:
            assert m.extra["peak_time_s"][i] == pytest.approx(T_FINE[np.argmax(y)], abs=1e-5)


@pytest.mark.check("overshoot")
@settings(max_examples=6, deadline=None)
@given(UNIT)
def test_overshoot_matches_scipy_inside_the_box(u):
    x = RIG.box.from_unit_cube(np.array(u))
    m = get_check("overshoot")(RIG, x[None, :], target="closed_loop")
    ref, _, _ = _reference_overshoot(x)
    assert ref - 1e-9 <= m.values[0] <= ref + 1e-4     # as at the vertices


@pytest.mark.check("overshoot")
def test_overshoot_against_the_command():
    m_f = get_check("overshoot")(RIG, VERTICES, target="closed_loop")
    m_c = get_check("overshoot")(RIG, VERTICES, target="closed_loop", options={"reference": "command"})
    yinf = m_f.extra["final_value"]
    peak = np.maximum(m_f.extra["peak_value"], yinf)
    np.testing.assert_allclose(m_c.values, 100 * (peak - 1.0), rtol=1e-12)
    assert (m_c.values[m_f.values == 0] < 0).all()     # monotone responses never reach the command


@pytest.mark.check("settling_time")
def test_settling_time_matches_references_at_vertices():
    m = get_check("settling_time")(RIG, VERTICES, target="closed_loop")
    assert m.valid.all()
    for i, v in enumerate(VERTICES):
        num, den = _closed(v)
        y = _scipy_step(tuple(float(c) for c in v))
        yinf = num[-1] / den[-1]
        out = np.flatnonzero(np.abs(y - yinf) > 0.02 * abs(yinf))
        ref = T_FINE[out[-1]]
        assert ref <= m.values[i] <= ref + (T_FINE[1] - T_FINE[0]), LABELS[i]
        info = _pc_step_info(tuple(float(c) for c in v))
        # python-control: sampled at 50 us, its final value from the last sample
        assert m.values[i] == pytest.approx(info["SettlingTime"], abs=1e-4), LABELS[i]


@pytest.mark.check("settling_time")
@pytest.mark.check("overshoot")
def test_grid_options_are_ignored_and_unstable_loops_are_invalid():
    # the horizon and the time grid come from the loop's own modes: the former grid options
    # (kept so requirement files stay valid) change nothing
    short = {"duration_s": 0.01, "max_duration_s": 0.01, "time_points": 201}
    for name in ("overshoot", "settling_time"):
        a = get_check(name)(RIG, VERTICES, target="closed_loop")
        b = get_check(name)(RIG, VERTICES, target="closed_loop", options=short)
        assert b.valid.all()
        np.testing.assert_array_equal(b.values, a.values)
    g = RIG.controller
    # 4 x G (+12 dB) exceeds the worst vertex's gain margin (6.6 dB on the calibrated rig)
    rig = dataclasses.replace(RIG, controller=dataclasses.replace(g, num=tuple(4.0 * c for c in g.num)))
    i = LABELS.index("Kq+/wn+/z-")
    for name in ("overshoot", "settling_time"):
        m = get_check(name)(rig, VERTICES, target="closed_loop")
        assert not m.valid[i] and m.reasons[i].startswith("closed loop unstable: rightmost pole +")


@given(st.lists(st.tuples(st.floats(0.05, 0.9), st.floats(1.0, 300.0), st.floats(0.2, 20.0),
                          st.floats(0.1, 60.0)), min_size=1, max_size=12))
@settings(max_examples=40, deadline=None)
def test_settling_band_one_per_loop_equals_one_call_per_band(rows):
    """The settling-time certificate asks for one shrunk band per cell in a single call: each
    loop's value is then exactly its own single-band value (random loops
    k wn^2 / ((s + 2 zeta wn)(1 + s / (10 wn))), unlike the rig's)."""
    from dlsq.verification.metrics import evaluate

    nums, dens, bands = [], [], []
    for zeta, wn, k, band in rows:
        nums.append([0.0, 0.0, k * wn * wn])
        dens.append([1.0 / (10 * wn), 1.0 + 2 * zeta / 10, 2 * zeta * wn])
        bands.append(band)
    num, den, bands = np.array(nums), np.array(dens), np.array(bands)
    per = evaluate("settling_time", open_loop=(num, den), band_percent=bands)
    for i, b in enumerate(bands):
        one = evaluate("settling_time", open_loop=(num[i], den[i]), band_percent=float(b))
        assert one.valid[0] == per.valid[i]
        assert np.array_equal(one.value, per.value[i:i + 1], equal_nan=True)


def test_settling_band_per_loop_is_checked_value_by_value():
    from dlsq.verification.metrics import evaluate

    num, den = np.array([[0.0, 4.0], [0.0, 9.0]]), np.array([[1.0, 1.0], [1.0, 2.0]])
    with pytest.raises(ValueError, match=r"one per loop\) has the value 0\.0 outside its domain"):
        evaluate("settling_time", open_loop=(num, den), band_percent=np.array([2.0, 0.0]))
    with pytest.raises(ValueError, match="has 3 values for 2 loops"):
        evaluate("settling_time", open_loop=(num, den), band_percent=np.array([2.0, 1.0, 3.0]))
    with pytest.raises(ValueError, match="outside its domain"):          # only the settling band takes arrays
        evaluate("bandwidth", open_loop=(num, den), drop_db=np.array([3.0, 3.0]))


def test_settling_band_per_loop_reaches_each_row_of_the_row_by_row_fallback(monkeypatch):
    """A chunk that raises is evaluated row by row: each row then gets its own band (the same
    values as the chunk gives when it does not raise)."""
    from dlsq.verification.metrics import api, evaluate

    num = np.array([[0.0, 0.0, k * w * w] for k, w in ((1.0, 20.0), (2.0, 35.0), (0.5, 60.0))])
    den = np.array([[1.0 / (10 * w), 1.0 + 2 * z / 10, 2 * z * w] for z, w in ((0.3, 20.0), (0.6, 35.0), (0.2, 60.0))])
    bands = np.array([1.0, 5.0, 2.0])
    whole = evaluate("settling_time", open_loop=(num, den), band_percent=bands)
    chunk = api._chunk

    def refuse_batches(metric, lp, *a, **k):
        if lp.char_poly.shape[0] > 1:
            raise ValueError("a batch this method cannot handle")
        return chunk(metric, lp, *a, **k)

    monkeypatch.setattr(api, "_chunk", refuse_batches)
    rows = evaluate("settling_time", open_loop=(num, den), band_percent=bands)
    assert np.array_equal(rows.value, whole.value) and rows.valid.all()
