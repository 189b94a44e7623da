"""Tests of the bounded worst-case search (verification.worst_case)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dlsq import models
from dlsq.models.uncertainty import UncertaintyBox
from dlsq.verification import worst_case
from dlsq.verification.catalog import get_check

TWO_PI = 2 * np.pi


#: The widened box of the interior-worst-case test (see ``wide_rig``).
WIDE_WN_HZ = (40.0, 110.0)


def _grid(n0, n1, n2):
    """A regular grid over the unit cube, (n0 n1 n2, 3)."""
    axes = [np.linspace(0, 1, n) for n in (n0, n1, n2)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


PAPER_BOX_CHECKS = [("stability", "closed_loop", max), ("gain_margin", "open_loop", min),
                    ("phase_margin", "open_loop", min), ("m_circle_peak", "complementary", max),
                    ("bandwidth", "closed_loop", min), ("tracking_envelope", "closed_loop", max),
                    ("steady_state_error", "closed_loop", max)]


@pytest.mark.slow
@pytest.mark.check("stability")
@pytest.mark.check("gain_margin")
@pytest.mark.check("phase_margin")
@pytest.mark.check("m_circle_peak")
@pytest.mark.check("bandwidth")
@pytest.mark.check("tracking_envelope")
@pytest.mark.check("steady_state_error")
def test_on_the_paper_box_the_worst_cases_are_vertices():
    # Independent reference: a dense 5 x 41 x 9 grid over the calibrated rig's Eq. 7 box
    # (K_qi 1.8308-2.2376, omega_n 40-75 Hz, zeta 0.5-1).  Every pole and frequency check's worst
    # case is a vertex there (also on a 9 x 61 x 21 grid while writing this test; overshoot and
    # settling time too, on 5 x 21 x 9): the interior-worst-case test below needs a wider box.
    rig = models.load_rig()
    x = rig.box.from_unit_cube(_grid(5, 41, 9))
    v = rig.box.vertices()
    for name, target, worst in PAPER_BOX_CHECKS:
        check = get_check(name)
        dense, at_vertices = check(rig, x, target=target), check(rig, v, target=target)
        assert dense.valid.all() and at_vertices.valid.all()
        # the grid contains the vertices, so equality (to rounding) means no grid point is worse
        assert worst(dense.values) == pytest.approx(worst(at_vertices.values), abs=1e-9), name


@pytest.fixture(scope="module")
def wide_rig():
    # On the paper's box every check's worst case is a vertex (test above).  The previous calibration
    # (nam-hong-2002-on-bound, docs/calibration.md section 6) with a widened box: the
    # valve's natural-frequency range 40-110 Hz (a faster valve option; K_qi and zeta keep Eq. 7).
    # Still stable everywhere (smallest vertex gain margin 0.88 dB at Kq+/wn+/z-).  The tracking-
    # envelope worst case then lies INSIDE the omega_n range, at ~93.3 Hz on the edge Kq+/z-: there
    # the closed-loop resonance (M-peak 9.7 dB near 222 Hz, moving up with omega_n: 191 Hz at
    # omega_n = 80 Hz, 251 Hz at 110 Hz) lifts |T| at the 200 Hz band edge 5.28 dB above T_U; at
    # higher omega_n the resonance leaves the band, at lower omega_n it is smaller.  The worst vertex
    # is Kq-/wn+/z- with 3.47 dB (same mechanism, also at the 200 Hz band edge; Kq+/wn+/z- has
    # 3.25 dB): no vertex sees the interior case.
    return models.load_rig("nam-hong-2002-on-bound",
                           overrides=[f"servo_valve.natural_frequency=[{WIDE_WN_HZ[0]:g}, {WIDE_WN_HZ[1]:g}]"])


@pytest.mark.slow
@pytest.mark.check("tracking_envelope")
def test_search_finds_the_interior_worst_case_that_the_vertices_miss(wide_rig):
    rig, check = wide_rig, get_check("tracking_envelope")
    vertices = rig.box.vertices()
    mv = check(rig, vertices, target="closed_loop")
    assert mv.valid.all()
    best_vertex = mv.values.max()

    # independent reference: a dense grid (7 x 71 x 7 over the box) then a 1001-point line in
    # omega_n through the grid's worst point (Kq and zeta there are box faces)
    u = _grid(7, 71, 7)
    dense = check(rig, rig.box.from_unit_cube(u), target="closed_loop")
    assert dense.valid.all()
    k = np.argmax(dense.values)
    assert u[k][0] == 1.0 and u[k][2] == 0.0                # on the edge Kq+/z-
    line = np.repeat(u[k][None, :], 1001, axis=0)
    line[:, 1] = np.linspace(0, 1, 1001)
    ref = check(rig, rig.box.from_unit_cube(line), target="closed_loop")
    j = np.argmax(ref.values)
    ref_value, ref_wn_hz = ref.values[j], rig.box.from_unit_cube(line[j])[1] / TWO_PI
    assert WIDE_WN_HZ[0] + 1.0 < ref_wn_hz < WIDE_WN_HZ[1] - 1.0   # strictly inside the omega_n range
    assert ref_value > best_vertex + 1.0                    # and >= 1 dB worse than any vertex

    starts = vertices[np.argsort(-mv.values)[:3]]           # as the engine does: the 3 worst samples
    res = worst_case.search(check, rig, target="closed_loop", options={}, sense="max", starts=starts)
    assert res.valid and res.improved
    assert res.start_value == pytest.approx(best_vertex)
    assert res.value > best_vertex + 1.0
    # tolerance: 0.01 dB of the dense optimum, 0.5 Hz in omega_n (line spacing 0.07 Hz; the
    # search may beat the line slightly, never by more than its resolution allows)
    assert res.value == pytest.approx(ref_value, abs=0.01)
    assert res.value <= ref_value + 1e-3
    assert res.sample[1] / TWO_PI == pytest.approx(ref_wn_hz, abs=0.5)
    assert res.evaluations <= 400
    assert rig.box.contains(res.sample[None, :]).all()


@pytest.mark.check("m_circle_peak")
def test_search_is_drawn_into_instability():
    # With omega_n up to 150 Hz the loop goes unstable at the vertices Kq-/wn+/z- and Kq+/wn+/z-
    # (rightmost poles +80 and +168 rad/s).  From a stable interior start (K_qi 2.0, 80 Hz,
    # zeta 0.75; M-peak -0.06 dB) the M-peak search must end at an unstable (invalid) point, and,
    # as invalid points are ranked by their rightmost pole, at the most unstable one of the box.
    # Reference for the latter: the stability check on a 5 x 23 x 5 grid over the box.
    rig = models.load_rig(overrides=["servo_valve.natural_frequency=[40, 150]"])
    check = get_check("m_circle_peak")
    start = np.array([[2.0, TWO_PI * 80.0, 0.75]])
    assert check(rig, start, target="complementary").valid[0]
    res = worst_case.search(check, rig, target="complementary", options={}, sense="max", starts=start,
                            max_evaluations=200)
    assert not res.valid and res.improved
    assert res.reason.startswith("closed loop unstable: rightmost pole +")
    stability = get_check("stability")
    growth = stability(rig, res.sample[None, :], target="closed_loop").values[0]
    dense = stability(rig, rig.box.from_unit_cube(_grid(5, 23, 5)), target="closed_loop").values
    assert growth > 0 and growth >= dense.max() - 1e-6 * abs(dense.max())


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
    # the minimum bandwidth: a dense 41 x 41 grid over the slice (its minimum, 6.49 Hz, is the
    # corner wn+/z-, i.e. vertex Kq-/wn+/z-); the search starts from the opposite corner wn-/z+
    # (8.53 Hz) and must reach it.
    rig = models.load_rig()
    lo, hi = rig.box.low_array.copy(), rig.box.high_array.copy()
    hi[0] = lo[0]
    rig = dataclasses.replace(rig, box=UncertaintyBox(tuple(lo), tuple(hi)))
    check = get_check("bandwidth")
    u = np.stack(np.meshgrid([0.0], np.linspace(0, 1, 41), np.linspace(0, 1, 41), indexing="ij"),
                 axis=-1).reshape(-1, 3)
    dense = check(rig, rig.box.from_unit_cube(u), target="closed_loop")
    assert dense.valid.all()
    ref = dense.values.min()
    start = np.array([[lo[0], lo[1], hi[2]]])
    res = worst_case.search(check, rig, target="closed_loop", options={}, sense="min", starts=start)
    assert res.sample[0] == lo[0] and res.improved
    assert res.start_value > ref + 1.0                       # the start is far from the minimum
    # tolerance 1e-3 Hz (the grid holds the corner, so the search cannot legitimately beat it)
    assert res.value == pytest.approx(ref, abs=1e-3)


def test_search_rejects_bad_arguments():
    rig = models.load_rig()
    check = get_check("bandwidth")
    with pytest.raises(ValueError, match="sense must be 'min' or 'max'. Found: 'worst'"):
        worst_case.search(check, rig, target="closed_loop", sense="worst", starts=rig.box.vertices())
    with pytest.raises(ValueError, match="at least one start"):
        worst_case.search(check, rig, target="closed_loop", sense="min", starts=np.zeros((0, 3)))
