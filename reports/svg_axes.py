"""A small plotting layer that writes SVG directly: the report's evidence figures without matplotlib.

Through matplotlib each figure of the report cost ~0.1-0.4 s of fixed work (artist tree, text and
tick layout, serialisation); the figures here are simple enough to write.  What they need:

* :class:`Figure`: a size in inches (drawn in pt, 72 per inch, as matplotlib's SVG), a grid of
  :class:`Axes` with matplotlib's subplot geometry (left/right/bottom/top fractions, wspace,
  hspace, height ratios), a suptitle, and :meth:`Figure.svg` -> one ``<svg>`` element for inlining;
* :class:`Axes`: linear or log10 x and y scales, limits set or autoscaled as matplotlib does (the
  data plus 5 % in the scale's coordinates), lines with matplotlib's dash patterns scaled by the
  line width (``-``, ``--``, ``-.``, ``:`` and ``(offset, (on, off, ...))``), NaN gaps,
  ``fill_between``, filled polygons with an optional hatch (``/``, ``.``), axhline / axvline /
  axhspan, rectangles, markers (``*``, ``o``, ``+``, ``.``, ``s``), text in data coordinates,
  ticks (linear: the positions of matplotlib's ``MaxNLocator`` with steps 1, 2, 2.5, 5, 10; log:
  its ``LogLocator`` decades, minor ticks at 2 and 5 per decade; both computed by
  :mod:`reports.svg_ticks`), a grid, axis labels,
  a title, a legend (ncol, location, title) and a secondary top x axis (a factor of the bottom
  one: rad/s over Hz);
* everything drawn inside an axes is clipped to it (a ``clipPath``).

Conventions as :mod:`reports.scatter_plot`: text as text (no glyph paths, no font file), the page
contains no URL and no ``xmlns``, ``role="img"`` and ``aria-label`` on the ``<svg>``; ids (clip
paths, hatch patterns) carry a per-figure salt so that they stay unique across the page.
Deterministic: the same data give the same bytes.  Coordinates are written in pt with at most 2
decimals, and polylines are simplified within 0.05 pt (a point is left out only where every left
out point lies within 0.05 pt of the segment drawn instead), so that dense series stay small.
The primitives (text metrics, paths, markers, ids) are in :mod:`reports.svg_draw`, the artists'
and the legend's drawing in :mod:`reports.svg_artists`.
"""
from __future__ import annotations

import math

import numpy as np

from .svg_artists import draw_item, draw_legend
from .svg_draw import DASHES, FONT, _Ids, _n, _q, simplify_mask, text_width
from .svg_ticks import decade_label, log_ticks, maxn_ticks, tick_labels

__all__ = ["Figure", "Axes", "maxn_ticks", "log_ticks", "tick_labels", "decade_label", "text_width",
           "simplify_mask", "DASHES"]

_FS = 9.0                     # base font size (pt): tick labels, axis labels
_TICK, _MINOR, _PAD = 3.5, 2.0, 3.5
_GRID = "#b0b0b0"


# ---------------------------------------------------------------------------------------------
# axes

class _Scale:
    def __init__(self, kind: str = "linear"):
        self.kind = kind

    def fwd(self, v):
        v = np.asarray(v, dtype=float)
        if self.kind == "log":
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.where(v > 0, np.log10(np.where(v > 0, v, 1.0)), np.nan)
        return v

    def inv(self, t):
        return 10.0 ** t if self.kind == "log" else t


class Axes:
    """One axes of a :class:`Figure` (see the module docstring); ``x0, y0`` its top-left corner
    in pt, ``w, h`` its size."""

    def __init__(self, fig: Figure, x0: float, y0: float, w: float, h: float):
        self.fig, self.x0, self.y0, self.w, self.h = fig, x0, y0, w, h
        self.xs, self.ys = _Scale(), _Scale()
        self.xlim = self.ylim = None
        self.items: list = []
        self.entries: list = []
        self.title = self.xlabel = self.ylabel = None
        self.title_size = 10.8
        self.label_size = self.xlabel_size = _FS
        self.tick_size = _FS
        self.minor = True
        self.xticks_fixed = None
        self.grid = True
        self.legend_spec = None
        self.top_axis = None
        self.sharex_with: Axes | None = None

    # -- configuration
    def set_xscale(self, kind: str):
        self.xs = _Scale(kind)

    def set_yscale(self, kind: str):
        self.ys = _Scale(kind)

    def set_xlim(self, lo, hi):
        self.xlim = (float(lo), float(hi))

    def set_ylim(self, lo, hi):
        self.ylim = (float(lo), float(hi))

    def set_title(self, text: str, fontsize: float = 10.8):
        self.title, self.title_size = text, fontsize

    def set_xlabel(self, text: str, fontsize: float = _FS):
        self.xlabel, self.xlabel_size = text, fontsize

    def set_ylabel(self, text: str, fontsize: float = _FS):
        self.ylabel, self.label_size = text, fontsize

    def set_xticks(self, ticks, labels=None):
        t = [float(v) for v in ticks]
        self.xticks_fixed = (t, list(labels) if labels is not None else None)

    def secondary_top(self, factor: float, label: str):
        """A top x axis showing the bottom one times ``factor`` (log axes: its own decades)."""
        self.top_axis = (float(factor), label)

    def legend(self, loc: str = "best", ncol: int = 1, fontsize: float = 7.5, title: str | None = None,
               title_fontsize: float | None = None):
        self.legend_spec = {"loc": loc, "ncol": ncol, "fs": fontsize, "title": title,
                            "tfs": title_fontsize or fontsize}

    def has_entries(self) -> bool:
        return bool(self.entries)

    # -- artists (data coordinates; drawn in the order added within each layer)
    def plot(self, x, y, color="#1f77b4", dash="-", lw=1.2, label=None, marker=None, ms=6.0, mfc=None, mec=None,
             alpha=None, line=True, cap=None, mew=1.0):
        x, y = np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
        style = {"color": color, "dash": dash, "lw": lw, "marker": marker, "ms": ms, "mfc": mfc or color,
                 "mec": mec or color, "alpha": alpha, "line": line, "cap": cap, "mew": mew}
        self.items.append(("line", 2, x, y, style))
        if label:
            self.entries.append(("line", style, label))

    def fill_between(self, x, y1, y2, color="#1f77b4", alpha=None, hatch=None, edgecolor=None, label=None):
        x = np.asarray(x, dtype=float).ravel()
        y1 = np.broadcast_to(np.asarray(y1, dtype=float), x.shape)
        y2 = np.broadcast_to(np.asarray(y2, dtype=float), x.shape)
        style = {"face": color, "alpha": alpha, "hatch": hatch, "hcolor": edgecolor or color, "edge": None, "lw": 0}
        self.items.append(("between", 1, x, (y1, y2), style))
        if label:
            self.entries.append(("patch", style, label))

    def fill(self, x, y, facecolor, edgecolor=None, hatch=None, lw=1.0, alpha=None, label=None):
        style = {"face": facecolor, "alpha": alpha, "hatch": hatch, "hcolor": edgecolor or facecolor,
                 "edge": edgecolor, "lw": lw}
        self.items.append(("polygon", 1, np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel(),
                           style))
        if label:
            self.entries.append(("patch", style, label))

    def axhline(self, y, color="#000000", lw=1.2, dash="-", label=None):
        style = {"color": color, "lw": lw, "dash": dash, "marker": None, "line": True, "alpha": None, "cap": None}
        self.items.append(("hline", 2, None, float(y), style))
        if label:
            self.entries.append(("line", style, label))

    def axvline(self, x, color="#000000", lw=1.2, dash="-", label=None):
        style = {"color": color, "lw": lw, "dash": dash, "marker": None, "line": True, "alpha": None, "cap": None}
        self.items.append(("vline", 2, float(x), None, style))
        if label:
            self.entries.append(("line", style, label))

    def axhspan(self, y0, y1, color, alpha=None, label=None):
        style = {"face": color, "alpha": alpha, "hatch": None, "edge": None, "lw": 0}
        self.items.append(("hspan", 1, None, (float(y0), float(y1)), style))
        if label:
            self.entries.append(("patch", style, label))

    def rects(self, x0, x1, y0, y1, edgecolor="#1f77b4", lw=0.5):
        """Outlines of rectangles [x0, x1] x [y0, y1] (arrays), one path; duplicates drawn once."""
        self.items.append(("rects", 1, None, np.stack([np.ravel(x0), np.ravel(x1), np.ravel(y0), np.ravel(y1)], 1),
                           {"edge": edgecolor, "lw": lw}))

    def text(self, x, y, s, dx=0.0, dy=0.0, fontsize=6.0, color="#000000", ha="left", va="center"):
        """Text at data point (x, y) offset by (dx, dy) pt (dy up), not clipped to the axes."""
        self.items.append(("text", 3, float(x), float(y), {"s": s, "dx": dx, "dy": dy, "fs": fontsize,
                                                           "color": color, "ha": ha, "va": va}))

    # -- geometry
    def _data_lims(self, axis: str):
        vals = []
        for kind, _, x, y, _s in self.items:
            if kind == "text" or kind == "rects":
                continue
            if axis == "x":
                if kind in ("hline", "hspan"):
                    continue
                v = np.atleast_1d(np.asarray(x, dtype=float))
                vals.append(self.xs.fwd(v))
            else:
                if kind == "vline":
                    continue
                if kind == "between":
                    v = np.concatenate([y[0], y[1]])
                else:
                    v = np.atleast_1d(np.asarray(y, dtype=float))
                vals.append(self.ys.fwd(v))
        v = np.concatenate(vals) if vals else np.array([])
        v = v[np.isfinite(v)]
        return (float(v.min()), float(v.max())) if v.size else None

    def _auto(self, axis: str, lim, others=()):
        scale = self.xs if axis == "x" else self.ys
        if lim is not None:
            return lim
        spans = [a._data_lims(axis) for a in (self, *others)]
        spans = [s for s in spans if s is not None]
        if not spans:
            return (scale.inv(0.0), scale.inv(1.0)) if scale.kind == "linear" else (1.0, 10.0)
        lo, hi = min(s[0] for s in spans), max(s[1] for s in spans)
        if lo == hi:
            d = abs(lo) * 0.05 if lo != 0 else 0.05
            lo, hi = lo - d, hi + d
        else:
            d = 0.05 * (hi - lo)
            lo, hi = lo - d, hi + d
        return float(scale.inv(lo)), float(scale.inv(hi))

    def _finalise(self):
        group = [a for a in self.fig.axes if a is not self and (a.sharex_with is self or self.sharex_with is a
                                                                 or (self.sharex_with is not None
                                                                     and a.sharex_with is self.sharex_with))]
        if self.xlim is None and group:
            fixed = next((a.xlim for a in group if a.xlim is not None), None)
            self._xl = fixed if fixed is not None else self._auto("x", None, group)
        else:
            self._xl = self._auto("x", self.xlim)
        self._yl = self._auto("y", self.ylim)
        self._tx = self.xs.fwd(np.asarray(self._xl))
        self._ty = self.ys.fwd(np.asarray(self._yl))

    def px(self, x):
        t = self.xs.fwd(x)
        return self.x0 + (t - self._tx[0]) / (self._tx[1] - self._tx[0]) * self.w

    def py(self, y):
        t = self.ys.fwd(y)
        return self.y0 + self.h - (t - self._ty[0]) / (self._ty[1] - self._ty[0]) * self.h

    def _ticks(self, axis: str):
        """(major positions, labels, minor positions) of the x or y axis."""
        scale = self.xs if axis == "x" else self.ys
        lo, hi = self._xl if axis == "x" else self._yl
        if axis == "x" and self.xticks_fixed is not None:
            t, labels = self.xticks_fixed
            t = np.asarray(t, dtype=float)
            return t, labels if labels is not None else tick_labels(t), np.array([])
        length = self.w if axis == "x" else self.h
        space = int(math.floor(length / (self.tick_size * (3 if axis == "x" else 2))))
        if scale.kind == "log":
            major, minor = log_ticks(lo, hi, int(np.clip(space, 2, 9)))
            return major, [decade_label(v) for v in major], minor if self.minor else np.array([])
        t = maxn_ticks(lo, hi, int(np.clip(space, 1, 9)))
        return t, tick_labels(t), np.array([])

    # -- drawing
    def _draw(self, out: list, ids) -> None:
        x0, y0, w, h = self.x0, self.y0, self.w, self.h
        clip = ids.new("c")
        out.append(f'<clipPath id="{clip}"><rect x="{_n(x0)}" y="{_n(y0)}" width="{_n(w)}" height="{_n(h)}"/>'
                   '</clipPath>')
        out.append(f'<rect x="{_n(x0)}" y="{_n(y0)}" width="{_n(w)}" height="{_n(h)}" fill="#ffffff"/>')
        xt, xl, xm = self._ticks("x")
        yt, yl, ym = self._ticks("y")
        xpix = [float(self.px(v)) for v in xt]
        ypix = [float(self.py(v)) for v in yt]
        if self.grid:
            g = [f"M{_n(p)} {_n(y0)}V{_n(y0 + h)}" for p in xpix] + [f"M{_n(x0)} {_n(p)}H{_n(x0 + w)}" for p in ypix]
            if g:
                out.append(f'<path d="{"".join(g)}" stroke="{_GRID}" stroke-opacity="0.35" stroke-width="0.8" '
                           'fill="none"/>')
        out.append(f'<g clip-path="url(#{clip})">')
        for layer in (1, 2):
            for item in self.items:
                if item[1] == layer:
                    draw_item(self, out, item, ids)
        out.append("</g>")
        for item in self.items:
            if item[1] == 3:
                draw_item(self, out, item, ids)
        out.append(f'<rect x="{_n(x0)}" y="{_n(y0)}" width="{_n(w)}" height="{_n(h)}" fill="none" '
                   'stroke="#000000" stroke-width="0.8"/>')
        ticks = [f"M{_n(p)} {_n(y0 + h)}v{_TICK}" for p in xpix] + [f"M{_n(x0)} {_n(p)}h-{_TICK}" for p in ypix]
        minor = [f"M{_n(float(self.px(v)))} {_n(y0 + h)}v{_MINOR}" for v in xm]
        minor += [f"M{_n(x0)} {_n(float(self.py(v)))}h-{_MINOR}" for v in ym]
        if ticks:
            out.append(f'<path d="{"".join(ticks)}" stroke="#000000" stroke-width="0.8" fill="none"/>')
        if minor:
            out.append(f'<path d="{"".join(minor)}" stroke="#000000" stroke-width="0.6" fill="none"/>')
        fs = self.tick_size
        tsize = "" if fs == _FS else f' font-size="{_n(fs)}"'
        for p, s in zip(xpix, xl):
            out.append(f'<text x="{_n(p)}" y="{_n(y0 + h + _TICK + _PAD + fs * 0.76)}" text-anchor="middle"{tsize}>'
                       f'{_q(s)}</text>')
        for p, s in zip(ypix, yl):
            out.append(f'<text x="{_n(x0 - _TICK - _PAD)}" y="{_n(p + fs * 0.36)}" text-anchor="end"{tsize}>'
                       f'{_q(s)}</text>')
        if self.xlabel:
            xs = "" if self.xlabel_size == _FS else f' font-size="{_n(self.xlabel_size)}"'
            out.append(f'<text x="{_n(x0 + w / 2)}" '
                       f'y="{_n(y0 + h + _TICK + _PAD + fs * 1.0 + 4.0 + self.xlabel_size * 0.76)}" '
                       f'text-anchor="middle"{xs}>{_q(self.xlabel)}</text>')
        if self.ylabel:
            widest = max((text_width(s, fs) for s in yl), default=0.0)
            lx = x0 - _TICK - _PAD - widest - 4.0 - self.label_size * 0.24
            size = "" if self.label_size == _FS else f' font-size="{_n(self.label_size)}"'
            out.append(f'<text transform="translate({_n(lx)} {_n(y0 + h / 2)}) rotate(-90)" text-anchor="middle"'
                       f'{size}>{_q(self.ylabel)}</text>')
        top = y0
        if self.top_axis is not None:
            top = self._draw_top(out)
        if self.title:
            out.append(f'<text x="{_n(x0 + w / 2)}" y="{_n(top - 6.0)}" text-anchor="middle" '
                       f'font-size="{_n(self.title_size)}">{_q(self.title)}</text>')
        if self.legend_spec is not None and self.entries:
            draw_legend(self, out, ids)

    def _draw_top(self, out: list) -> float:
        """The secondary top axis (bottom axis x ``factor``): ticks, labels, label; returns the y
        above which a title may go."""
        factor, label = self.top_axis
        lo, hi = self._xl[0] * factor, self._xl[1] * factor
        x0, y0 = self.x0, self.y0
        space = int(math.floor(self.w / (self.tick_size * 3)))
        if self.xs.kind == "log":
            major, minor = log_ticks(lo, hi, int(np.clip(space, 2, 9)))
            labels = [decade_label(v) for v in major]
        else:
            major, minor = maxn_ticks(lo, hi, int(np.clip(space, 1, 9))), np.array([])
            labels = tick_labels(major)
        d = [f"M{_n(float(self.px(v / factor)))} {_n(y0)}v-{_TICK}" for v in major]
        dm = [f"M{_n(float(self.px(v / factor)))} {_n(y0)}v-{_MINOR}" for v in minor]
        if d:
            out.append(f'<path d="{"".join(d)}" stroke="#000000" stroke-width="0.8" fill="none"/>')
        if dm:
            out.append(f'<path d="{"".join(dm)}" stroke="#000000" stroke-width="0.6" fill="none"/>')
        fs = self.tick_size
        base = y0 - _TICK - _PAD - fs * 0.24
        for v, s in zip(major, labels):
            out.append(f'<text x="{_n(float(self.px(v / factor)))}" y="{_n(base)}" text-anchor="middle">{_q(s)}</text>')
        ly = base - fs * 0.76 - 4.0 - _FS * 0.24
        out.append(f'<text x="{_n(x0 + self.w / 2)}" y="{_n(ly)}" text-anchor="middle">{_q(label)}</text>')
        return ly - _FS * 0.76


class Figure:
    """A figure of ``w_in`` x ``h_in`` inches drawn in pt; ``salt`` names it (the ``aria-label``
    of its ``<svg>``) and makes its ids unique on the page."""

    def __init__(self, w_in: float, h_in: float, salt: str):
        self.W, self.H, self.salt = 72.0 * w_in, 72.0 * h_in, salt
        self.axes: list[Axes] = []
        self.sup = None

    def subplots(self, nrows: int = 1, ncols: int = 1, *, left=0.09, right=0.98, bottom=0.12, top=0.92, wspace=0.32,
                 hspace=0.3, height_ratios=None) -> list[Axes]:
        """A grid of axes with matplotlib's subplot geometry; row-major list."""
        W, H = self.W, self.H
        tot_w, tot_h = (right - left) * W, (top - bottom) * H
        cw = tot_w / (ncols + wspace * (ncols - 1))
        ch = tot_h / (nrows + hspace * (nrows - 1))
        ratios = np.asarray(height_ratios if height_ratios else [1.0] * nrows, dtype=float)
        heights = ch * nrows * ratios / ratios.sum()
        out = []
        y = (1.0 - top) * H
        for r in range(nrows):
            for c in range(ncols):
                ax = Axes(self, left * W + c * cw * (1 + wspace), y, cw, float(heights[r]))
                self.axes.append(ax)
                out.append(ax)
            y += float(heights[r]) + hspace * ch
        return out

    def suptitle(self, text: str, fontsize: float = 10.8, y: float = 0.98):
        """A title centred at the top; ``y`` the fraction of the height at the top of its text."""
        self.sup = (text, fontsize, y)

    def svg(self) -> str:
        """The figure as one ``<svg>`` element (no xmlns, no URL; see the module docstring)."""
        ids = _Ids(self.salt)
        for ax in self.axes:
            ax._finalise()
        body: list = []
        for ax in self.axes:
            ax._draw(body, ids)
        if self.sup is not None:
            text, fs, y = self.sup
            body.append(f'<text x="{_n(self.W / 2)}" y="{_n((1.0 - y) * self.H + fs * 0.76)}" text-anchor="middle" '
                        f'font-size="{_n(fs)}">{_q(text)}</text>')
        head = (f'<svg role="img" aria-label="{_q(self.salt)}" class="plot" width="{_n(self.W)}pt" '
                f'height="{_n(self.H)}pt" viewBox="0 0 {_n(self.W)} {_n(self.H)}" version="1.1" '
                f'font-family="{FONT}" font-size="{_n(_FS)}">')
        return "\n".join([head, f'<rect width="{_n(self.W)}" height="{_n(self.H)}" fill="#ffffff"/>', ids.defs(),
                          *body, "</svg>"])
