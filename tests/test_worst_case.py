"""Tests of the bounded worst-case search (verification.worst_case)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import models
from models.uncertainty import UncertaintyBox
from verification import worst_case
from verification.registry import get_check

TWO_PI = 2 * np.pi


@pytest.fixture(scope="module")
def wide_rig():
    # On the default box every check's worst case is a vertex (checked on a 41^3 grid while writing
    # this suite).  With the valve's natural-frequency range widened to 40-85 Hz (a faster valve
    # option; still stable everywhere) the tracking-envelope worst case moves INSIDE the omega_n
    # range, to ~77 Hz on the edge Kq+/z-: no vertex sees it.
    return models.load_rig(overrides=["servo_valve.natural_frequency=[40, 85]"])


@pytest.mark.check("tracking_envelope")
def test_search_finds_the_interior_worst_case_that_the_vertices_miss(wide_rig):
    rig, check = wide_rig, get_check("tracking_envelope")
    vertices = rig.box.vertices()
    mv = check(rig, vertices, target="closed_loop")
    assert mv.valid.all()
    best_vertex = mv.values.max()

    # independent reference: a dense grid (7 x 41 x 7 over the box) then a 1001-point line in
    # omega_n through the grid's worst point (Kq and zeta there are box faces)
    u = np.stack(np.meshgrid(np.linspace(0, 1, 7), np.linspace(0, 1, 41), np.linspace(0, 1, 7),
                             indexing="ij"), axis=-1).reshape(-1, 3)
    dense = check(rig, rig.box.to_unit(u), target="closed_loop")
    assert dense.valid.all()
    k = np.argmax(dense.values)
    line = np.repeat(u[k][None, :], 1001, axis=0)
    line[:, 1] = np.linspace(0, 1, 1001)
    ref = check(rig, rig.box.to_unit(line), target="closed_loop")
    j = np.argmax(ref.values)
    ref_value, ref_wn_hz = ref.values[j], rig.box.to_unit(line[j])[1] / TWO_PI
    assert 41.0 < ref_wn_hz < 84.0                          # strictly inside the omega_n range
    assert ref_value > best_vertex + 1.0                    # and >= 1 dB worse than any vertex

    starts = vertices[np.argsort(-mv.values)[:3]]           # as the engine does: the 3 worst samples
    res = worst_case.search(check, rig, target="closed_loop", options={}, sense="max", starts=starts)
    assert res.valid and res.improved
    assert res.start_value == pytest.approx(best_vertex)
    assert res.value > best_vertex + 1.0
    # tolerance: 0.01 dB of the dense optimum, 0.5 Hz in omega_n (line spacing 0.045 Hz; the
    # search may beat the line slightly, never by more than its resolution allows)
    assert res.value == pytest.approx(ref_value, abs=0.01)
    assert res.value <= ref_value + 1e-3
    assert res.sample[1] / TWO_PI == pytest.approx(ref_wn_hz, abs=0.5)
    assert res.evaluations <= 400
    assert rig.box.contains(res.sample[None, :]).all()


@pytest.mark.check("m_circle_peak")
def test_search_is_drawn_into_instability():
    # With omega_n up to 100 Hz the loop goes unstable near Kq+/wn+/z-.  From a stable interior
    # start the M-peak search must end at an unstable (invalid) point: invalid is worst.
    rig = models.load_rig(overrides=["servo_valve.natural_frequency=[40, 100]"])
    check = get_check("m_circle_peak")
    start = np.array([[2.0, TWO_PI * 80.0, 0.75]])
    assert check(rig, start, target="complementary").valid[0]
    res = worst_case.search(check, rig, target="complementary", options={}, sense="max", starts=start,
                            max_evaluations=200)
    assert not res.valid and res.improved
    assert res.reason.startswith("closed loop unstable: rightmost pole +")
    assert get_check("stability")(rig, res.sample[None, :], target="closed_loop").values[0] > 0


@pytest.mark.check("m_circle_peak")
def test_search_keeps_a_vertex_worst_case_and_is_deterministic():
    rig = models.load_rig()
    check = get_check("m_circle_peak")
    v = rig.box.vertices()[[6]]                              # Kq+/wn+/z-: the box's worst M-peak
    a = worst_case.search(check, rig, target="complementary", options={}, sense="max", starts=v)
    b = worst_case.search(check, rig, target="complementary", options={}, sense="max", starts=v)
    assert a.value == b.value and np.array_equal(a.sample, b.sample) and a.evaluations == b.evaluations
    assert a.value >= a.start_value and a.value == pytest.approx(a.start_value, abs=1e-9)
    assert not a.improved


@pytest.mark.check("bandwidth")
def test_search_min_sense_on_a_parameter_slice():
    # A slice: flow gain fixed (low == high) -> only omega_n and zeta are searched.  Reference for
    # the minimum bandwidth: the vertex Kq-/wn+/z+ (29.83 Hz, python-control in
    # test_checks_frequency) is the slice's worst; the search from the opposite corner reaches it.
    rig = models.load_rig()
    lo, hi = rig.box.low_array.copy(), rig.box.high_array.copy()
    hi[0] = lo[0]
    rig = dataclasses.replace(rig, box=UncertaintyBox(tuple(lo), tuple(hi)))
    check = get_check("bandwidth")
    start = np.array([[lo[0], lo[1], lo[2]]])
    res = worst_case.search(check, rig, target="closed_loop", options={}, sense="min", starts=start)
    ref = check(rig, np.array([[lo[0], hi[1], hi[2]]]), target="closed_loop").values[0]
    assert res.sample[0] == lo[0]
    assert res.value == pytest.approx(ref, abs=1e-3) and res.improved


def test_search_rejects_bad_arguments():
    rig = models.load_rig()
    check = get_check("bandwidth")
    with pytest.raises(ValueError, match="sense must be 'min' or 'max'. Found: 'worst'"):
        worst_case.search(check, rig, target="closed_loop", sense="worst", starts=rig.box.vertices())
    with pytest.raises(ValueError, match="at least one start"):
        worst_case.search(check, rig, target="closed_loop", sense="min", starts=np.zeros((0, 3)))
