"""reports.svg_axes, the report's direct-SVG plotting layer: tick positions against matplotlib's
own locators (the reference: a test dependency only), subplot geometry against matplotlib's,
the data -> pt mapping, NaN gaps, the polyline simplification's error bound, determinism."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from dlsq.reports.svg_axes import (
    Figure,
    decade_label,
    log_ticks,
    maxn_ticks,
    simplify_mask,
    text_width,
    tick_labels,
)

STEPS = [1, 2, 2.5, 5, 10]


def _in_range(t, lo, hi):
    span = hi - lo
    return t[(t >= lo - 1e-10 * span) & (t <= hi + 1e-10 * span)]


def test_linear_ticks_are_matplotlibs_maxnlocator_positions():
    ticker = pytest.importorskip("matplotlib.ticker")
    rng = np.random.default_rng(20261217)
    cases = [(0.0, 1.0), (-40.0, 8.0), (-6.0, 0.544), (-360.0, 0.0), (0.98, 1.02), (1e5, 1e5 + 3.0),
             (-1e-7, 3e-7), (123456.7, 123999.1), (-2000.0, 8000.0), (0.0, 100.0)]
    cases += [(c, c + s) for c, s in zip(rng.normal(size=3000) * 10.0 ** rng.uniform(-6, 6, 3000),
                                          10.0 ** rng.uniform(-8, 6, 3000))]
    for k, (lo, hi) in enumerate(cases):
        nbins = 1 + k % 9
        ref = _in_range(ticker.MaxNLocator(nbins=nbins, steps=STEPS).tick_values(lo, hi), lo, hi)
        got = maxn_ticks(lo, hi, nbins)
        assert got.shape == ref.shape, (lo, hi, nbins, ref, got)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * (hi - lo))


def test_log_ticks_are_matplotlibs_loglocator_decades_and_minor_ticks():
    ticker = pytest.importorskip("matplotlib.ticker")
    rng = np.random.default_rng(7)
    lows = 10.0 ** rng.uniform(-5, 5, 1500)
    spans = 10.0 ** rng.uniform(1.0, 14.0, 1500)             # at least a decade: minor ticks at 2 and 5
    cases = [(0.159, 1591.5), (1.0, 10000.0), (0.5, 200.0)] + list(zip(lows, lows * spans))
    for k, (lo, hi) in enumerate(cases):
        n = 2 + k % 8
        major = ticker.LogLocator(base=10.0, numticks=n).tick_values(lo, hi)
        minor = ticker.LogLocator(base=10.0, subs=(2.0, 5.0), numticks=n).tick_values(lo, hi)
        got_major, got_minor = log_ticks(lo, hi, n)
        for got, ref in ((got_major, major), (got_minor, minor)):
            ref = ref[(ref >= lo * (1 - 1e-10)) & (ref <= hi * (1 + 1e-10))]
            assert got.shape == ref.shape, (lo, hi, n, ref, got)
            np.testing.assert_allclose(got, ref, rtol=1e-12)


def test_tick_labels_and_decade_labels():
    assert tick_labels([0.0, 0.2, 0.4]) == ["0.0", "0.2", "0.4"]                     # as ScalarFormatter
    assert tick_labels([-40, -30, 0]) == ["\u221240", "\u221230", "0"]
    assert tick_labels([0.98, 0.99, 1.0]) == ["0.98", "0.99", "1.00"]
    assert tick_labels([-2.5, 0.0, 2.5]) == ["\u22122.5", "0.0", "2.5"]
    assert [decade_label(v) for v in (0.01, 0.1, 1.0, 10.0, 1000.0, 1e4, 1e-3)] == \
        ["0.01", "0.1", "1", "10", "1000", "10\u2074", "10\u207b\u00b3"]
    assert decade_label(0.0) == "" and decade_label(float("nan")) == ""
    assert text_width("MMMM", 10.0) > text_width("iiii", 10.0) > 0


def test_subplot_geometry_is_matplotlibs():
    mfig = pytest.importorskip("matplotlib.figure")
    for nrows, ncols, kw in ((2, 1, {"top": 0.86, "bottom": 0.08, "hspace": 0.42, "height_ratios": (1.6, 1.0)}),
                             (3, 1, {"top": 0.95, "bottom": 0.07, "left": 0.12, "hspace": 0.28}),
                             (1, 2, {"top": 0.86, "bottom": 0.16, "left": 0.08}),
                             (2, 3, {"wspace": 0.38, "hspace": 0.62})):
        w_in, h_in = 7.2, 5.0
        margins = {"left": 0.09, "right": 0.98, "bottom": 0.12, "top": 0.92, "wspace": 0.32, "hspace": 0.3}
        margins.update({k: v for k, v in kw.items() if k != "height_ratios"})
        ref = mfig.Figure(figsize=(w_in, h_in))
        ref.subplots_adjust(**margins)
        rax = ref.subplots(nrows, ncols, squeeze=False, gridspec_kw={"height_ratios": kw.get("height_ratios")})
        ours = Figure(w_in, h_in, "geom").subplots(nrows, ncols, **kw)
        for a, r in zip(ours, rax.ravel()):
            p = r.get_position()                                 # figure fractions, origin bottom left
            W, H = 72 * w_in, 72 * h_in
            assert a.x0 == pytest.approx(p.x0 * W, abs=1e-9) and a.w == pytest.approx(p.width * W, abs=1e-9)
            assert a.y0 == pytest.approx((1 - p.y1) * H, abs=1e-9) and a.h == pytest.approx(p.height * H, abs=1e-9)


def _one_axes(**lims):
    fig = Figure(6.0, 4.0, "t")
    (ax,) = fig.subplots(left=0.1, right=0.9, bottom=0.1, top=0.9)
    return fig, ax


def test_data_to_pt_linear_log_and_autoscale():
    fig, ax = _one_axes()
    ax.set_xlim(0.0, 10.0)
    ax.set_ylim(-1.0, 1.0)
    ax.plot([0, 10], [-1, 1])
    fig.svg()
    W, H = 432.0, 288.0
    assert ax.px(0.0) == pytest.approx(0.1 * W) and ax.px(10.0) == pytest.approx(0.9 * W)
    assert ax.px(2.5) == pytest.approx(0.1 * W + 0.25 * 0.8 * W)
    assert ax.py(-1.0) == pytest.approx(0.9 * H) and ax.py(1.0) == pytest.approx(0.1 * H)   # y down
    fig, ax = _one_axes()
    ax.set_xscale("log")
    ax.set_xlim(10.0, 1000.0)
    ax.plot([10.0, 1000.0], [0.0, 1.0])
    fig.svg()
    assert ax.px(100.0) == pytest.approx(0.1 * W + 0.4 * W)              # a decade is half the width
    assert ax.px(10 ** 2.5) == pytest.approx(0.1 * W + 0.6 * W)
    # autoscale as matplotlib: the data's range + 5 % each side (log: in decades)
    fig, ax = _one_axes()
    ax.set_yscale("log")
    ax.plot([0.0, 4.0], [1.0, 100.0])
    ax.axhline(1000.0)
    fig.svg()
    assert ax._xl == pytest.approx((-0.2, 4.2))
    assert ax._yl == pytest.approx((10 ** -0.15, 10 ** 3.15))


def test_nan_gaps_clip_path_and_ids():
    fig, ax = _one_axes()
    ax.set_xlim(0, 10)
    ax.set_ylim(0, 10)
    ax.plot([0, 1, 2, np.nan, 4, 5, 6], [0, 1, 4, 9, 3, np.nan, 1], color="#123456", lw=1.0)
    svg = fig.svg()
    d = re.search(r'<path d="([^"]+)" fill="none" stroke="#123456"', svg).group(1)
    assert d.count("M") == 3                  # three runs: 0-2, 4 alone, 6 alone
    assert "nan" not in svg.lower()
    clip = re.search(r'<clipPath id="([^"]+)">', svg).group(1)
    assert f'clip-path="url(#{clip})"' in svg
    ids = re.findall(r'id="([^"]+)"', svg)
    assert len(ids) == len(set(ids))
    other = Figure(6.0, 4.0, "other")
    other.subplots()[0].plot([0, 1], [0, 1])
    assert not set(ids) & set(re.findall(r'id="([^"]+)"', other.svg()))      # salted per figure
    assert "xmlns" not in svg and "http" not in svg and 'role="img" aria-label="t"' in svg


def _seg_dist(p, a, b):
    d = b - a
    den = float(d @ d)
    u = 0.0 if den == 0 else min(1.0, max(0.0, float((p - a) @ d) / den))
    return float(np.hypot(*(p - (a + u * d))))


@pytest.mark.parametrize("seed", range(6))
def test_simplification_keeps_every_point_within_tolerance(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 3000))
    t = np.linspace(0.0, 1.0, n)
    x = 500.0 * t
    y = 100.0 * np.sin(2 * np.pi * rng.uniform(0.5, 6) * t) + np.cumsum(rng.normal(0, 0.05, n))
    if seed % 2:                                 # a curve that turns back on itself (a Nichols loop)
        x = 200.0 + 150.0 * np.cos(6 * t)
    keep = simplify_mask(x, y, 0.05)
    assert keep[0] and keep[-1]
    kept = np.flatnonzero(keep)
    pts = np.stack([x, y], 1)
    for a, b in zip(kept[:-1], kept[1:]):
        for i in range(a + 1, b):
            assert _seg_dist(pts[i], pts[a], pts[b]) <= 0.05 + 1e-9
    line = simplify_mask(np.linspace(0, 100, 1000), np.linspace(0, 30, 1000))
    assert np.flatnonzero(line).tolist() == [0, 999]


def test_same_data_same_bytes_and_every_artist_drawn():
    def draw():
        fig = Figure(7.2, 4.0, "det")
        a, b = fig.subplots(2, height_ratios=(2, 1))
        x = np.linspace(0.1, 100, 500)
        a.set_xscale("log")
        a.fill_between(x, -np.ones_like(x), np.ones_like(x), color="0.82", hatch="...", edgecolor="0.6",
                       label="band <a>")
        a.plot(x, np.sin(x), dash=(0, (5, 1, 1, 1)), label="curve")
        a.axhline(0.5, dash="-.", color="#b71c1c", label="limit")
        a.axvline(10.0, dash=":", label="edge")
        a.plot([3.0], [0.0], marker="*", ms=10, line=False, label="worst")
        a.secondary_top(2 * math.pi, "frequency (rad/s)")
        a.legend(loc="lower left", ncol=2, fontsize=6.5)
        b.axhspan(-0.1, 0.1, "#2e7d32", alpha=0.12, label="band")
        b.fill([0, 1, 1], [0, 0, 1], facecolor="0.9", edgecolor="#000000", hatch="///")
        b.legend(loc="best")
        fig.suptitle("title")
        return fig.svg()

    s = draw()
    assert s == draw()
    for text in ("band &lt;a&gt;", "curve", "limit", "edge", "worst", "frequency (rad/s)", "title", ">100<"):
        assert text in s, text
    for pid in re.findall(r'url\(#([^)]+)\)', s):
        assert f'id="{pid}"' in s                              # every hatch and clip path defined
    assert s.count("<pattern ") == 2 and "stroke-dasharray" in s
