"""The per-requirement scatter figure (metric against each uncertain parameter) as inline SVG,
written directly: no matplotlib figure.

A report has one of these per sampled requirement; through matplotlib each cost ~90 ms of fixed
per-figure work (tick and text layout, artist tree, raster encoding), more than all of the
report's shared figures together.  The figure is simple enough to write: per panel a frame, ticks
at matplotlib's tick positions (``MaxNLocator``'s algorithm with steps 1, 2, 2.5, 5, 10, computed
by :func:`reports.svg_axes.maxn_ticks`), a grid, the sample points as one PNG image inside the
vector axes (anti-aliased discs, alpha composited), the limit as a dashed line and the worst
case as a star; a legend and a title.
Axis ranges follow matplotlib's autoscaling: the data (points, limit, worst case) plus 5 %.
Deterministic: the same data give the same bytes.  Conventions as :mod:`reports.plots` (text as
text, no URL, ``role="img"`` and ``aria-label`` on the ``<svg>``).
"""
from __future__ import annotations

import base64
import math
import struct
import zlib
from xml.sax.saxutils import escape

import numpy as np

from .svg_axes import maxn_ticks
from .svg_draw import star_points
from .svg_ticks import tick_labels

__all__ = ["scatter_svg", "png_rgba"]

_W, _H = 518.4, 194.4                       # 7.2 x 2.7 in, in pt (the matplotlib figure's size)
_LEFT, _RIGHT, _BOTTOM, _TOP, _WSPACE = 0.09, 0.98, 0.18, 0.82, 0.32
_DPI = 100.0                                # raster resolution of the point cloud
_FONT = 9.0
_BLUE = (0x1F, 0x77, 0xB4)
_ALPHA = 0.6
_MARKER_PT = math.sqrt(6.0)                 # scatter s=6 (pt^2): marker diameter in pt


def _q(text) -> str:
    return escape(str(text), {'"': "&quot;"})


def _n(v: float) -> str:
    return f"{v:.2f}".rstrip("0").rstrip(".")


def png_rgba(rgba: np.ndarray) -> bytes:
    """An (h, w, 4) uint8 array as PNG bytes (8-bit RGBA, no filter, zlib level 6)."""
    h, w, _ = rgba.shape
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rgba.reshape(h, w * 4)], axis=1).tobytes()

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def _disc_kernel(diameter_px: float, over: int = 4) -> np.ndarray:
    """Coverage (0..1) of a disc of ``diameter_px`` centred on a pixel, by supersampling."""
    r = diameter_px / 2.0
    k = int(math.ceil(r - 0.5))
    n = 2 * k + 1
    s = (np.arange(n * over) + 0.5) / over - n / 2.0
    inside = (s[:, None] ** 2 + s[None, :] ** 2) <= r * r
    return inside.reshape(n, over, n, over).mean(axis=(1, 3))


def _points_png(px: np.ndarray, py: np.ndarray, w: int, h: int) -> str:
    """Base64 PNG of the points (pixel coordinates, y down) as blue discs, alpha over each other."""
    ker = _disc_kernel(_MARKER_PT * _DPI / 72.0)
    k = ker.shape[0] // 2
    logt = np.zeros(h * w)
    ix, iy = np.floor(px).astype(int), np.floor(py).astype(int)
    for dy in range(-k, k + 1):
        for dx in range(-k, k + 1):
            c = ker[dy + k, dx + k]
            if c <= 0.0:
                continue
            x, y = ix + dx, iy + dy
            ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
            np.add.at(logt, y[ok] * w + x[ok], math.log1p(-_ALPHA * c))
    alpha = np.round(255.0 * -np.expm1(logt)).astype(np.uint8).reshape(h, w)
    rgba = np.empty((h, w, 4), np.uint8)
    rgba[..., :3] = _BLUE
    rgba[..., 3] = alpha
    return base64.b64encode(png_rgba(rgba)).decode("ascii")


def _limits(values: list) -> tuple[float, float]:
    """matplotlib's autoscaled view of the values: their range plus 5 % each side (a single value:
    +- 5 % of it, or +- 0.05 around zero; nothing: 0..1)."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return 0.0, 1.0
    lo, hi = float(v.min()), float(v.max())
    if lo == hi:
        d = abs(lo) * 0.05 if lo != 0 else 0.05
        return lo - d, hi + d
    d = 0.05 * (hi - lo)
    return lo - d, hi + d


def _ticks(lo: float, hi: float, nbins: int) -> np.ndarray:
    return maxn_ticks(lo, hi, nbins)


def _tick_text(ticks: np.ndarray) -> list[str]:
    """Tick labels with the decimals the step needs (plain numbers, as matplotlib's default); this
    figure's conventions: %.3g from 1e5 and below 1e-3 (ASCII minus there), zero as "0"."""
    return tick_labels(ticks, sci_at=(1e5, 1e-3), sci_minus=False, bare_zero=True)


def _star(cx: float, cy: float, size: float) -> str:
    return (f'<polygon points="{star_points(cx, cy, size)}" fill="#d62728" stroke="#000000" stroke-width="0.8" '
            'stroke-linejoin="miter"/>')


def _panel(out: list, x0: float, y0: float, w: float, h: float, px, py, xlim, ylim, *, xlabel: str,
           limit: float | None, star: tuple | None) -> None:
    """One axes: (x0, y0) its top-left corner in pt, data px/py, limits, labels."""
    def sx(v):
        return x0 + (v - xlim[0]) / (xlim[1] - xlim[0]) * w

    def sy(v):
        return y0 + h - (v - ylim[0]) / (ylim[1] - ylim[0]) * h

    xt, yt = _ticks(*xlim, 5), _ticks(*ylim, 5)
    out.append(f'<rect x="{_n(x0)}" y="{_n(y0)}" width="{_n(w)}" height="{_n(h)}" fill="#ffffff"/>')
    grid = [f"M{_n(sx(t))} {_n(y0)}V{_n(y0 + h)}" for t in xt] + [f"M{_n(x0)} {_n(sy(t))}H{_n(x0 + w)}" for t in yt]
    out.append(f'<path d="{"".join(grid)}" stroke="#b0b0b0" stroke-opacity="0.35" stroke-width="0.8" fill="none"/>')
    if px.size:
        wpx, hpx = max(1, int(round(w * _DPI / 72.0))), max(1, int(round(h * _DPI / 72.0)))
        ix = (px - xlim[0]) / (xlim[1] - xlim[0]) * wpx
        iy = (1.0 - (py - ylim[0]) / (ylim[1] - ylim[0])) * hpx
        out.append(f'<image x="{_n(x0)}" y="{_n(y0)}" width="{_n(w)}" height="{_n(h)}" preserveAspectRatio="none" '
                   f'href="data:image/png;base64,{_points_png(ix, iy, wpx, hpx)}"/>')
    if limit is not None:
        out.append(f'<path d="M{_n(x0)} {_n(sy(limit))}H{_n(x0 + w)}" stroke="#000000" stroke-width="1.2" '
                   'stroke-dasharray="4.44,1.92" fill="none"/>')
    if star is not None:
        out.append(_star(sx(star[0]), sy(star[1]), 11.0))
    out.append(f'<rect x="{_n(x0)}" y="{_n(y0)}" width="{_n(w)}" height="{_n(h)}" fill="none" stroke="#000000" '
               'stroke-width="0.8"/>')
    ticks = [f"M{_n(sx(t))} {_n(y0 + h)}v3.5" for t in xt] + [f"M{_n(x0)} {_n(sy(t))}h-3.5" for t in yt]
    out.append(f'<path d="{"".join(ticks)}" stroke="#000000" stroke-width="0.8" fill="none"/>')
    for t, s in zip(xt, _tick_text(xt)):
        out.append(f'<text x="{_n(sx(t))}" y="{_n(y0 + h + 5.5 + _FONT * 0.8)}" text-anchor="middle">{s}</text>')
    for t, s in zip(yt, _tick_text(yt)):
        out.append(f'<text x="{_n(x0 - 5.5)}" y="{_n(sy(t) + _FONT * 0.35)}" text-anchor="end">{s}</text>')
    out.append(f'<text x="{_n(x0 + w / 2)}" y="{_n(y0 + h + 7.0 + 2 * _FONT)}" text-anchor="middle">'
               f'{_q(xlabel)}</text>')


def _legend(out: list, x1: float, y0: float, items: list) -> None:
    """Legend box at the upper right of the axes whose right edge is x1 (items: (kind, text))."""
    fs, row = 6.5, 6.5 * 1.5
    width = 24.0 + max(len(t) for _, t in items) * fs * 0.56
    left, top = x1 - 4.0 - width, y0 + 4.0
    height = row * len(items) + 4.0
    out.append(f'<rect x="{_n(left)}" y="{_n(top)}" width="{_n(width)}" height="{_n(height)}" fill="#ffffff" '
               'fill-opacity="0.8" stroke="#cccccc" stroke-width="0.8" rx="2"/>')
    for k, (kind, text) in enumerate(items):
        cy = top + 2.0 + row * (k + 0.5)
        mx = left + 10.0
        if kind == "sample":
            out.append(f'<circle cx="{_n(mx)}" cy="{_n(cy)}" r="{_n(_MARKER_PT / 2)}" fill="#1f77b4" '
                       f'fill-opacity="{_ALPHA}"/>')
        elif kind == "limit":
            out.append(f'<path d="M{_n(mx - 7)} {_n(cy)}h14" stroke="#000000" stroke-width="1.2" '
                       'stroke-dasharray="4.44,1.92"/>')
        else:
            out.append(_star(mx, cy, 8.0))
        out.append(f'<text x="{_n(left + 21.0)}" y="{_n(cy + fs * 0.35)}" font-size="{fs}">{_q(text)}</text>')


def scatter_svg(rid: str, data: dict, worst: dict | None, *, f) -> str:
    """The scatter figure of ``data`` (``evidence.requirements[rid]``) as an SVG fragment; ``f``
    turns evidence lists (None for non-finite) into float arrays (``plots._f``)."""
    params = data["parameters"]
    v = f(data["metric"])
    valid = np.asarray(data["valid"], dtype=bool) & np.isfinite(v)
    limit = float(data["limit"]) if data.get("limit") is not None else None
    n = max(1, len(params))
    aw = (_RIGHT - _LEFT) * _W / (n + (n - 1) * _WSPACE)
    gap = aw * _WSPACE
    top, ah = (1.0 - _TOP) * _H, (_TOP - _BOTTOM) * _H
    yv = list(v[valid]) + ([limit] if limit is not None else [])
    has_star = bool(worst) and worst.get("value") is not None
    if has_star and any(p["name"] in worst for p in params):
        yv.append(float(worst["value"]))
    ylim = _limits(yv)
    out = [f'<svg role="img" aria-label="scatter-{_q(rid)}" class="plot" width="{_W}pt" height="{_H}pt" '
           f'viewBox="0 0 {_W} {_H}" version="1.1" font-family="DejaVu Sans, Bitstream Vera Sans, Arial, sans-serif" '
           f'font-size="{_FONT}">', f'<rect width="{_W}" height="{_H}" fill="#ffffff"/>']
    for j, p in enumerate(params):
        x = f(p["values"])
        ok = valid & np.isfinite(x)
        star = None
        if has_star and p["name"] in worst and worst[p["name"]] is not None:
            star = (float(worst[p["name"]]), float(worst["value"]))
        xlim = _limits(list(x[ok]) + ([star[0]] if star else []))
        _panel(out, _LEFT * _W + j * (aw + gap), top, aw, ah, x[ok], v[ok], xlim, ylim,
               xlabel=f"{p['label']} ({p['unit']})", limit=limit, star=star)
    widest = max((len(t) for t in _tick_text(_ticks(*ylim, 5))), default=1)
    lx = max(_FONT * 0.6, _LEFT * _W - 5.5 - widest * _FONT * 0.6 - 4.0 - _FONT * 0.4)
    out.append(f'<text transform="translate({_n(lx)} {_n(top + ah / 2)}) rotate(-90)" text-anchor="middle">'
               f'{_q(data.get("check") or "metric")} ({_q(data.get("unit") or "")})</text>')
    items = [("sample", "sample")]
    if limit is not None:
        items.append(("limit", f"limit {data.get('op') or ''} {limit:g}"))
    if has_star and params and params[0]["name"] in worst:
        items.append(("star", "worst case"))
    _legend(out, _LEFT * _W + aw, top, items)
    shown, total = data.get("samples_shown"), data.get("samples_total")
    title = [f"{rid}: metric against each uncertain parameter"]
    if shown and total and shown < total:
        title.append(f"{shown} of {total} samples shown (extremes, failing, even stride)")
    y = 14.0 if len(title) == 1 else 9.5
    for line in title:
        out.append(f'<text x="{_n(_W / 2)}" y="{_n(y)}" text-anchor="middle" font-size="8.5">{_q(line)}</text>')
        y += 10.5
    out.append("</svg>")
    return "\n".join(out)
