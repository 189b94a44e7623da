"""The planar geometry and covers under the certificates (verification.certify.valueset / bnb),
against independent references: scipy's convex hulls, dense sampling, the factor-wise loop
response of the checks."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull, Delaunay

from dlsq import models
from dlsq.verification.certify import bnb, valueset
from dlsq.verification.certify.structure import loop_structure


def loop_response(rig, x, w):
    """L(jw) of each sample x[i] at its own w[i], from the rig's loop polynomials (models.loop)."""
    lp = rig.loops(x)
    s = 1j * np.asarray(w, float)
    return np.array([np.polyval(lp.open_num[i], s[i]) / np.polyval(lp.open_den[i], s[i]) for i in range(len(x))])


def _points(seed, m=10):
    rng = np.random.default_rng(seed)
    c = rng.normal(size=2) * 2
    return c[0] + 1j * c[1] + rng.normal(size=m) * rng.uniform(0.05, 2) + 1j * rng.normal(size=m) * rng.uniform(0.05, 2)


class _Hull:
    """Reference hull of a point set from scipy: Delaunay for inside, ConvexHull edges outside."""

    def __init__(self, p):
        xy = np.column_stack([p.real, p.imag])
        self.tri = Delaunay(xy)
        edges = ConvexHull(xy).simplices
        self.a, self.b = p[edges[:, 0]], p[edges[:, 1]]

    def distance(self, x) -> np.ndarray:
        x = np.atleast_1d(np.asarray(x, complex))
        a, b = self.a[None, :] - x[:, None], self.b[None, :] - x[:, None]
        d = b - a
        t = np.clip(-(a.real * d.real + a.imag * d.imag) / np.abs(d) ** 2, 0, 1)
        out = np.abs(a + t * d).min(axis=1)
        inside = self.tri.find_simplex(np.column_stack([x.real, x.imag])) >= 0
        return np.where(inside, 0.0, out)


def _scipy_distance(p, x):
    return float(_Hull(p).distance(x)[0])


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.floats(-3, 3), st.floats(-3, 3))
def test_hull_distance_matches_scipy(seed, xr, xi):
    p = _points(seed)
    x = complex(xr, xi)
    got = valueset.hull_distance(p[None, :], np.array([x]))[0]
    assert got == pytest.approx(_scipy_distance(p, x), abs=1e-12)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 0.5))
def test_real_axis_range_contains_every_real_point_of_the_cover(seed, r):
    p = _points(seed)
    xa, xb = valueset.real_axis_range(p[None, :], np.array([r]))
    xs = np.linspace(-6, 6, 2001)
    real_hits = xs[_Hull(p).distance(xs) <= r]
    if real_hits.size:
        assert xa[0] <= real_hits.min() + 1e-12 and real_hits.max() <= xb[0] + 1e-12
    else:
        # empty cover on the axis may still be reported (conservative), never the other way round
        assert np.isnan(xa[0]) or xa[0] <= xb[0]


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 0.3))
def test_max_arg_bounds_every_unit_circle_point_of_the_cover(seed, r):
    p = 0.5 * _points(seed) + (0.8 - 0.6j)           # near the unit circle's lower right quarter
    bound = valueset.max_arg_in_annulus(p[None, :], np.array([r]))[0]
    th = np.linspace(-np.pi, np.pi, 721)[1:]
    hits = th[_Hull(p).distance(np.exp(1j * th)) <= r]
    if hits.size:
        assert hits.max() <= bound + 1e-12


@settings(max_examples=20, deadline=None)
@given(st.floats(0.5, 3), st.floats(0.01, 2), st.floats(50, 2000), st.floats(0.01, 3), st.floats(0.05, 1.5),
       st.floats(0.01, 1.5))
def test_pentagon_covers_the_cell_image(k, dk, wn, dwn, z, dz):
    cell = np.array([[[k, k + dk], [wn, wn * (1 + dwn)], [z, z + dz]]])
    alpha, beta = valueset.pentagon(cell)
    tri = Delaunay(np.column_stack([alpha[0], beta[0]]))
    rng = np.random.default_rng(0)
    u = 1.0 / rng.uniform(wn, wn * (1 + dwn), 400)
    zz = rng.uniform(z, z + dz, 400)
    pts = np.column_stack([u * u, 2 * zz * u])
    inside = tri.find_simplex(pts, tol=1e-12) >= 0
    assert inside.all()


@pytest.fixture(scope="module")
def rig():
    return models.load_rig()


def test_node_cover_holds_every_point_of_cell_and_segment(rig):
    # Independent reference: 1/L from the rig's loop polynomials at random parameters
    # in random cells and random frequencies in random segments; each must lie within r of the
    # hull of the node's 10 vertex images.
    s = loop_structure(rig)
    rng = np.random.default_rng(3)
    lo, hi = rig.box.low_array, rig.box.high_array
    n = 200
    a = lo + (hi - lo) * rng.random((n, 3))
    b = a + (hi - a) * rng.random((n, 3)) * 0.3
    w1 = 10 ** rng.uniform(0, 4.5, n)
    w2 = w1 * (1 + rng.uniform(0.001, 0.2, n))
    nodes = bnb.Nodes(np.stack([a, b], axis=2), w1, w2)
    pts, r, _, _ = bnb.node_geometry(s, nodes)
    for _ in range(5):
        x = a + (b - a) * rng.random((n, 3))
        w = w1 + (w2 - w1) * rng.random(n)
        z = 1.0 / loop_response(rig, x, w)
        d = valueset.hull_distance(pts, z)
        assert np.all(d <= r * (1 + 1e-6)), float(np.max(d / r))


def test_structure_reproduces_the_rig_loops(rig):
    s = loop_structure(rig)
    w = np.tile(np.geomspace(0.1, 1e5, 50), 8)
    x = np.repeat(rig.box.vertices(), 50, axis=0)
    ref = loop_response(rig, x, w)
    z = valueset.z_at(x, 1j * w, s.g(1j * w))
    assert np.allclose(1.0 / z, ref, rtol=1e-8)


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.4, 0.4), st.floats(0.7, 1.3), st.floats(0.002, 0.1), st.floats(0.0, 0.4),
       st.integers(0, 10_000))
def test_max_arg_bounds_every_cover_point_near_the_branch_cut(dphi, rho, spread, r, seed):
    # Hulls around -1, just below or above the negative real axis, where the cover's disk reaches
    # across the cut (arg near +pi) while the hull's own arguments are near -pi.
    # Reference: a fine scan of the unit circle against scipy's hull.
    rng = np.random.default_rng(seed)
    p = rho * np.exp(1j * (np.pi + dphi)) + spread * (rng.normal(size=10) + 1j * rng.normal(size=10))
    bound = valueset.max_arg_in_annulus(p[None, :], np.array([r]))[0]
    th = np.linspace(-np.pi, np.pi, 40_001)[1:]
    hits = th[_Hull(p).distance(np.exp(1j * th)) <= r]
    if hits.size:
        assert hits.max() <= bound + 1e-12


def test_max_arg_a_hull_just_below_the_cut_whose_disk_crosses_it():
    # The defect of the phase-margin certificate: hull arguments around -173 deg, r = 0.356; the
    # disk holds unit-circle points just above the negative real axis (arg ~ +180 deg).
    p = 0.95 * np.exp(1j * np.radians(-173.0 + np.linspace(-1.0, 1.0, 10)))
    bound = valueset.max_arg_in_annulus(p[None, :], np.array([0.356]))[0]
    assert bound == np.pi
    assert np.exp(1j * np.radians(179.0)) - p[5] != 0 and abs(np.exp(1j * np.radians(179.0)) - p[5]) < 0.356


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 40), st.integers(1, 20),
       st.lists(st.sampled_from([0.0, -0.0, 1.0, -2.5, np.inf, -np.inf, np.nan, 1e-300, 3e300]), max_size=30),
       st.integers(0, 2 ** 32 - 1))
def test_row_max_and_min_are_numpys_reductions(rows, cols, specials, seed):
    """The short-row reductions of the certificates give numpy's values, NaN and infinities included."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(rows, cols)) * 10.0 ** rng.integers(-5, 5, size=(rows, cols))
    flat = a.reshape(-1)
    for v in specials[: flat.size]:
        flat[rng.integers(flat.size)] = v
    for mine, ref in ((valueset.row_max(a), a.max(axis=1)), (valueset.row_min(a), a.min(axis=1))):
        np.testing.assert_array_equal(mine, ref)
