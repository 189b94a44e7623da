"""The per-run cache (closed-loop poles and step responses shared by the checks) and the bounded
plot evidence: sharing changes no value, and the evidence subset keeps what a reader needs."""
from __future__ import annotations

import numpy as np
import pytest

from dlsq.models import load_rig
from dlsq.verification import cache
from dlsq.verification.catalog import get_check
from dlsq.verification.metrics import closed_loop_poles
from dlsq.verification.evidence import plot_selection


@pytest.fixture(scope="module")
def rig():
    return load_rig()


def _samples(rig, n, seed=0):
    return rig.box.from_unit_cube(np.random.default_rng(seed).random((n, 3)))


def _poles_of(rig, x):
    lp = rig.loops(x)
    return closed_loop_poles(lp, rig.prefilter.den_array)


def test_results_computed_once_per_input_arrays_and_read_only(rig):
    x = _samples(rig, 30)
    calls = []
    poles = {}                     # computed outside the run (closed_loop_poles uses the cache itself)
    for seed in (0, 1):
        xx = _samples(rig, 30, seed=seed)
        poles[xx.tobytes()] = _poles_of(rig, xx)

    def compute(xx):
        calls.append(1)
        return poles[xx.tobytes()].copy()

    with cache.run_cache() as c:
        a = cache.shared("poles", rig, x, lambda: compute(x))
        b = cache.shared("poles", rig, x.copy(), lambda: compute(x))       # same bytes, another array
        y = _samples(rig, 30, seed=1)
        other = cache.shared("poles", rig, y, lambda: compute(y))
        assert b is a and other is not a and len(calls) == 2
        assert (c.hits, c.misses) == (1, 2)
        with pytest.raises(ValueError):
            a[0, 0] = 0.0                              # shared results cannot be changed in place
        with cache.run_cache() as inner:               # nested: the outer cache stays in force
            assert inner is c and cache.shared("poles", rig, x, lambda: compute(x)) is a
        stiff = rig.with_actuator(rod_stiffness=rig.actuator.rod_stiffness * 2)
        assert cache.shared("poles", stiff, x, lambda: compute(x)) is not a   # the owner is part of the key
        assert cache.shared("other kind", rig, x, lambda: compute(x)) is not a
    fresh = cache.shared("poles", rig, x, lambda: compute(x))               # outside a run: computed anew
    assert fresh is not a and np.array_equal(fresh, a) and fresh.flags.writeable


CHECKS = [("stability", "closed_loop"), ("bandwidth", "closed_loop"), ("steady_state_error", "closed_loop"),
          ("gain_margin", "open_loop"), ("m_circle_peak", "complementary"), ("overshoot", "closed_loop"),
          ("settling_time", "closed_loop")]


def test_sharing_changes_no_value(rig):
    x = _samples(rig, 40, seed=3)
    alone = {n: get_check(n)(rig, x, target=t) for n, t in CHECKS}
    with cache.run_cache() as c:
        shared = {n: get_check(n)(rig, x, target=t) for n, t in CHECKS}
    assert c.hits >= len(CHECKS)                       # poles (every check) and the modal step were reused
    for n, _ in CHECKS:
        assert np.array_equal(alone[n].values, shared[n].values, equal_nan=True), n
        assert np.array_equal(alone[n].valid, shared[n].valid), n


def test_cache_evicts_beyond_its_bound(rig):
    one = _poles_of(rig, _samples(rig, 20)).nbytes
    with cache.run_cache(max_bytes=3 * one) as c:             # room for three 20-sample pole arrays
        for seed in range(6):
            x = _samples(rig, 20, seed=seed)
            cache.shared("poles", rig, x, lambda x=x: _poles_of(rig, x))
        assert c.bytes <= c.max_bytes and len(c.entries) == 3


def test_plot_selection_keeps_extremes_and_failures_within_the_bound():
    rng = np.random.default_rng(5)
    v = rng.normal(size=9000)
    passed = v < 1.5                                  # ~7 % fail: fewer than half the budget
    k = plot_selection(passed, v, limit=2000)
    assert k.size <= 2000 and np.all(np.diff(k) > 0)
    assert v.argmin() in k and v.argmax() in k
    assert np.count_nonzero(~passed[k]) == np.count_nonzero(~passed)   # all failures fit: all kept
    few = plot_selection(passed[:500], v[:500], limit=2000)
    assert np.array_equal(few, np.arange(500))
    mostly_fail = plot_selection(v < -1.0, v, limit=2000)   # 84 % fail: half the budget each side
    assert 900 <= np.count_nonzero(~(v < -1.0)[mostly_fail]) <= 1002
