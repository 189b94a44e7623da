"""Tests of the sampling scopes (verification.sampling)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlsq import models
from dlsq.verification import sampling

RIG = models.load_rig()
BOX = RIG.box


def test_nominal_and_vertices():
    s = sampling.nominal(RIG)
    np.testing.assert_array_equal(s.samples, BOX.low_array[None, :])   # QFT nominal = minimum (Sec. 3.2)
    assert s.sources == ("nominal",) and s.kinds == ("nominal",)
    v = sampling.vertices(RIG)
    np.testing.assert_array_equal(v.samples, BOX.vertices())
    assert len(v) == 8 and v.sources[6] == "vertex Kq+/wn+/z-" and set(v.kinds) == {"vertices"}
    np.testing.assert_allclose(v.samples[6], [2.2376, 2 * math.pi * 75, 0.5])   # Eq. 7 in rad/s


def test_grid_includes_faces_and_has_k_cubed_points():
    g = sampling.grid(RIG, 3)
    assert len(g) == 27 and set(g.kinds) == {"grid"}
    for col in range(3):
        np.testing.assert_allclose(np.unique(g.samples[:, col]),
                                   [BOX.low[col], 0.5 * (BOX.low[col] + BOX.high[col]), BOX.high[col]])
    assert g.sources[0] == "grid(0,0,0)" and g.sources[-1] == "grid(2,2,2)"
    with pytest.raises(ValueError, match="at least 2 points per axis"):
        sampling.grid(RIG, 1)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 300), st.integers(0, 2**32 - 1))
def test_random_is_reproducible_inside_the_box_and_records_its_seed(n, seed):
    a, b = sampling.random(RIG, n, seed), sampling.random(RIG, n, seed)
    np.testing.assert_array_equal(a.samples, b.samples)
    assert a.seed == seed and len(a) == n
    assert BOX.contains(a.samples).all() if n else a.samples.shape == (0, 3)
    if n:
        assert a.sources[-1] == f"random#{n - 1}"
        # another seed draws other points; the same seed is independent of the draw size (a prefix)
        assert not np.array_equal(sampling.random(RIG, n, seed + 1).samples, a.samples)
        np.testing.assert_array_equal(sampling.random(RIG, n + 7, seed).samples[:n], a.samples)


def test_random_is_uniform_over_the_box():
    # Kolmogorov-Smirnov against the uniform law on each parameter's range (independent of how the
    # points are drawn); 4000 points: a uniform draw fails at p < 1e-4 once in 10^4 runs, seed fixed
    from scipy import stats
    x = sampling.random(RIG, 4000, 12345).samples
    for k in range(3):
        lo, hi = BOX.low_array[k], BOX.high_array[k]
        assert stats.kstest((x[:, k] - lo) / (hi - lo), "uniform").pvalue > 1e-4, k
    # and the three coordinates are not correlated
    c = np.corrcoef(x.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 0.08)


def test_scope_defaults_order_and_deduplication():
    s = sampling.scope_samples(RIG, {})
    # nominal + 8 vertices, but the QFT nominal IS vertex Kq-/wn-/z-: kept once, labels joined
    assert len(s) == 8
    assert s.sources[0] == "nominal = vertex Kq-/wn-/z-" and s.kinds[0] == "nominal"
    full = sampling.scope_samples(RIG, {"nominal": True, "vertices": True, "grid": 2, "random": 5, "seed": 7,
                                        "worst_case_search": True})
    # a 2-point grid is exactly the 8 vertices again: 8 + 5 distinct points
    assert len(full) == 13 and full.seed == 7
    assert full.kinds[-5:] == ("random",) * 5
    np.testing.assert_array_equal(full.samples[-5:], sampling.random(RIG, 5, 7).samples)
    assert "vertex Kq+/wn+/z+ = grid(1,1,1)" in full.sources
    only = sampling.scope_samples(RIG, {"nominal": False, "vertices": False, "random": 3, "seed": 1})
    assert len(only) == 3 and set(only.kinds) == {"random"}


def test_scope_errors_name_the_key_and_value():
    with pytest.raises(ValueError, match="unknown scope keys"):
        sampling.scope_samples(RIG, {"vertex": True})
    with pytest.raises(ValueError, match=r"scope.random must be an integer >= 0. Found: -1"):
        sampling.scope_samples(RIG, {"random": -1})
    with pytest.raises(ValueError, match="scope.nominal must be true or false"):
        sampling.scope_samples(RIG, {"nominal": "yes"})
    with pytest.raises(ValueError, match="selects no samples"):
        sampling.scope_samples(RIG, {"nominal": False, "vertices": False})


def test_sample_set_is_frozen():
    s = sampling.vertices(RIG)
    with pytest.raises(ValueError):
        s.samples[0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.seed = 3  # type: ignore[misc]


def test_display_sample_in_hz():
    d = sampling.display_sample(np.array([2.0, 2 * math.pi * 40.0, 0.7]))
    assert d == {"flow_gain_in3_s_mA": 2.0, "natural_frequency_hz": pytest.approx(40.0), "damping": 0.7}
    with pytest.raises(ValueError, match="one sample of 3 values"):
        sampling.display_sample([1.0, 2.0])
