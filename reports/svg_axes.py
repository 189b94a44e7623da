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
  ticks (linear: the positions of matplotlib's ``MaxNLocator`` with steps 1, 2, 2.5, 5, 10, which
  are computed here; log: decades, minor ticks at 2 and 5 per decade), a grid, axis labels,
  a title, a legend (ncol, location, title) and a secondary top x axis (a factor of the bottom
  one: rad/s over Hz);
* everything drawn inside an axes is clipped to it (a ``clipPath``).

Conventions as :mod:`reports.scatter_plot`: text as text (no glyph paths, no font file), the page
contains no URL and no ``xmlns``, ``role="img"`` and ``aria-label`` on the ``<svg>``; ids (clip
paths, hatch patterns) carry a per-figure salt so that they stay unique across the page.
Deterministic: the same data give the same bytes.  Coordinates are written in pt with at most 2
decimals, and polylines are simplified within 0.05 pt (a point is left out only where every left
out point lies within 0.05 pt of the segment drawn instead), so that dense series stay small.
"""
from __future__ import annotations

import math
import re
import zlib
from xml.sax.saxutils import escape

import numpy as np

__all__ = ["Figure", "Axes", "maxn_ticks", "log_ticks", "tick_labels", "decade_label", "text_width",
           "simplify_mask", "DASHES"]

FONT = ("DejaVu Sans, Bitstream Vera Sans, Arial, sans-serif")
_FS = 9.0                     # base font size (pt): tick labels, axis labels
_TICK, _MINOR, _PAD = 3.5, 2.0, 3.5
_GRID = '#b0b0b0'
_SIMPLIFY_PT = 0.05
_ROW = 1.4                    # legend row pitch, in units of the legend font size

#: matplotlib's dash patterns (lines.dashed_pattern etc.), in units of the line width
DASHES = {"-": None, "solid": None, "--": (3.7, 1.6), "dashed": (3.7, 1.6), "-.": (6.4, 1.6, 1.0, 1.6),
          "dashdot": (6.4, 1.6, 1.0, 1.6), ":": (1.0, 1.65), "dotted": (1.0, 1.65)}

# Advance widths of DejaVu Sans (the font the page asks for first), in 1/1000 em, for the
# characters the figures use: ASCII 32..126, then the string below.  Read from the font once;
# used only for layout (legend boxes, the position of a y label left of its tick labels).
_WIDE = "ωζπ−°±⁻⁰¹²³⁴⁵⁶⁷⁸⁹·×≤≥ΔμΩ…–—’"
_ADVANCE = (
    318, 401, 460, 838, 636, 950, 780, 275, 390, 390, 500, 838, 318, 361, 318, 337, 636, 636, 636, 636, 636, 636,
    636, 636, 636, 636, 337, 337, 838, 838, 838, 531, 1000, 684, 686, 698, 770, 631, 575, 775, 752, 295, 295, 656,
    557, 863, 748, 787, 603, 787, 695, 635, 611, 732, 684, 989, 685, 611, 685, 390, 337, 390, 838, 500, 500, 613,
    635, 550, 635, 615, 352, 635, 634, 278, 279, 579, 278, 974, 634, 611, 635, 635, 412, 521, 392, 634, 592, 818,
    592, 592, 525, 637, 337, 636, 838, 837, 544, 602, 838, 500, 838, 528, 401, 401, 401, 401, 401, 400, 401, 401,
    401, 401, 318, 838, 838, 838, 684, 636, 764, 1000, 500, 1000, 318)
_WIDTH = {chr(32 + i): w for i, w in enumerate(_ADVANCE[:95])}
_WIDTH.update(zip(_WIDE, _ADVANCE[95:]))


def text_width(text: str, size: float) -> float:
    """Estimated width (pt) of ``text`` set in DejaVu Sans at ``size`` pt (0.62 em for a character
    not in the table)."""
    return sum(_WIDTH.get(ch, 620) for ch in str(text)) * size / 1000.0


def _q(text) -> str:
    return escape(str(text), {'"': "&quot;"})


def _n(v: float) -> str:
    s = f"{v:.2f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


_GREY = re.compile(r"^[01](\.\d+)?$")


def colour(c) -> str:
    """A colour as SVG text: '#rrggbb' as is, a matplotlib grey level ('0.82') as '#d1d1d1',
    an (r, g, b[, a]) tuple of 0..1 as '#rrggbb' (alpha: see :func:`_alpha_of`)."""
    if isinstance(c, str):
        if _GREY.match(c):
            g = int(round(float(c) * 255))
            return f"#{g:02x}{g:02x}{g:02x}"
        return {"black": "#000000", "white": "#ffffff", "none": "none"}.get(c, c)
    r, g, b = (int(round(float(v) * 255)) for v in tuple(c)[:3])
    return f"#{r:02x}{g:02x}{b:02x}"


# ---------------------------------------------------------------------------------------------
# ticks

def _staircase(steps):
    steps = np.asarray(steps, dtype=float)
    return np.concatenate([0.1 * steps[:-1], steps, [10 * steps[1]]])


def _edge_le(x, step, offset):
    d, m = divmod(x, step)
    return d + 1 if _closeto(m / step, 1.0, step, offset) else d


def _edge_ge(x, step, offset):
    d, m = divmod(x, step)
    return d if _closeto(m / step, 0.0, step, offset) else d + 1


def _closeto(ms, edge, step, offset):
    if offset > 0:
        tol = min(0.4999, max(1e-10, 10 ** (math.log10(offset / step) - 12)))
    else:
        tol = 1e-10
    return abs(ms - edge) < tol


def maxn_ticks(vmin: float, vmax: float, nbins: int, steps=(1, 2, 2.5, 5, 10), min_n_ticks: int = 2) -> np.ndarray:
    """The tick positions of matplotlib's ``MaxNLocator(nbins, steps).tick_values(vmin, vmax)`` (the
    same algorithm, computed here: the smallest 'nice' step giving at most ``nbins`` intervals and
    at least ``min_n_ticks`` ticks in range), clipped to [vmin, vmax]."""
    if vmax < vmin:
        vmin, vmax = vmax, vmin
    if not (math.isfinite(vmin) and math.isfinite(vmax)):
        return np.array([])
    if vmax - vmin <= 1e-14 * max(abs(vmin), abs(vmax), 1e-300) or vmax - vmin < 1e-300:
        d = abs(vmin) * 1e-13 if vmin != 0 else 1e-13          # matplotlib's nonsingular()
        vmin, vmax = vmin - d, vmax + d
    dv = vmax - vmin
    meanv = 0.5 * (vmax + vmin)
    offset = 0.0 if abs(meanv) / dv < 100 else math.copysign(10 ** (math.log10(abs(meanv)) // 1), meanv)
    scale = 10 ** (math.log10(dv / nbins) // 1)
    _vmin, _vmax = vmin - offset, vmax - offset
    ext = _staircase(steps) * scale
    raw_step = (_vmax - _vmin) / nbins
    istep = int(np.nonzero(ext >= raw_step)[0][0])
    ticks = np.array([])
    for step in ext[:istep + 1][::-1]:
        best_vmin = (_vmin // step) * step
        low = _edge_le(_vmin - best_vmin, step, abs(offset))
        high = _edge_ge(_vmax - best_vmin, step, abs(offset))
        ticks = np.arange(low, high + 1) * step + best_vmin
        if ((ticks <= _vmax) & (ticks >= _vmin)).sum() >= min_n_ticks:
            break
    ticks = ticks + offset
    tol = 1e-10 * (vmax - vmin)
    return ticks[(ticks >= vmin - tol) & (ticks <= vmax + tol)]


def log_ticks(vmin: float, vmax: float, numticks: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """(major, minor) ticks of a log10 axis on [vmin, vmax], both clipped to the range: the
    decades of matplotlib's ``LogLocator(numticks=numticks)`` (every ``stride``-th decade when
    there are more than ``numticks``, matplotlib's choice of stride and offset, computed here) and,
    with a stride of 1, minor ticks at 2 and 5 times each decade (``subs=(2, 5)``)."""
    if vmax < vmin:
        vmin, vmax = vmax, vmin
    efmin, efmax = math.log10(vmin), math.log10(vmax)
    emin, emax = math.ceil(efmin), math.floor(efmax)
    n_avail = emax - emin + 1
    n_request = numticks
    stride = n_avail // (n_request + 1) + 1
    nr = math.ceil(n_avail / stride)
    if nr <= n_request:
        n_request = nr
    if n_request == 0:
        decades, stride = [emin - 1, emax + 1], emax - emin + 2
    elif n_request == 1:
        mid = round((efmin + efmax) / 2)
        stride = max(mid - (emin - 1), (emax + 1) - mid)
        decades = [mid - stride, mid, mid + stride]
    else:
        stride = (n_avail - 1) // (n_request - 1)
        if stride < n_avail / n_request:
            stride = n_avail // n_request
        olo = max(n_avail - stride * n_request, 0)
        ohi = min(n_avail - stride * (n_request - 1), stride)
        offset = (-emin) % stride
        if not olo <= offset < ohi:
            offset = olo
        decades = list(range(emin + offset - stride, emax + stride + 1, stride))
    major = 10.0 ** np.asarray(decades, dtype=float)
    if stride == 1 or n_avail <= 1:
        minor = np.concatenate([np.array([2.0, 5.0]) * 10.0 ** d for d in range(emin - 1, emax + 1)])
    else:
        minor = np.array([])
    lo, hi = vmin * (1 - 1e-10), vmax * (1 + 1e-10)
    return major[(major >= lo) & (major <= hi)], minor[(minor >= lo) & (minor <= hi)]


_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def decade_label(v: float) -> str:
    """0.01 .. 1000 as plain numbers, other decades as 10 with a superscript exponent (text)."""
    if v <= 0 or not math.isfinite(v):
        return ""
    e = round(math.log10(v))
    return f"{v:g}" if -2 <= e <= 3 else "10" + str(e).translate(_SUPERSCRIPT)


def tick_labels(ticks) -> list[str]:
    """Labels of linear ticks with the decimals their step needs (plain numbers, a minus sign as
    matplotlib's default formatter writes it); %.3g for very large or very small values."""
    ticks = np.asarray(ticks, dtype=float)
    if ticks.size == 0:
        return []
    step = float(np.min(np.abs(np.diff(ticks)))) if ticks.size > 1 else abs(float(ticks[0])) or 1.0
    big = float(np.max(np.abs(ticks)))
    if big >= 1e6 or (0 < big < 1e-4):
        return [f"{t:.3g}".replace("-", "\u2212") for t in ticks]
    dec = 0
    while dec < 10 and abs(round(step * 10 ** dec) - step * 10 ** dec) > 1e-6 * max(1.0, step * 10 ** dec):
        dec += 1
    out = []
    for t in ticks:
        s = f"{t:.{dec}f}"
        out.append(f"{0.0:.{dec}f}" if float(s) == 0 else s.replace("-", "\u2212"))
    return out


# ---------------------------------------------------------------------------------------------
# polylines

def simplify_mask(px: np.ndarray, py: np.ndarray, tol: float = _SIMPLIFY_PT) -> np.ndarray:
    """Which points of a finite polyline to keep so that every point left out lies within ``tol``
    of the segment drawn in its place.  Blocks of 2^k segments form a binary tree; a block whose
    interior points all lie within ``tol`` of its chord is drawn as that chord, and the coarsest
    such block covering each segment is used (vectorised per level, no loop over points)."""
    n = px.size
    keep = np.ones(n, dtype=bool)
    if n <= 2:
        return keep
    levels = int(math.ceil(math.log2(n - 1)))
    idx = np.arange(n - 1)
    accs = [np.ones(n - 1, dtype=bool)]
    for k in range(1, levels + 1):
        s = 1 << k
        nb = (n - 2) // s + 1
        start = np.arange(nb) * s
        end = np.minimum(start + s, n - 1)
        j = idx // s
        ax, ay = px[start[j]], py[start[j]]
        bx, by = px[end[j]], py[end[j]]
        dx, dy = bx - ax, by - ay
        den = dx * dx + dy * dy
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(den > 0, ((px[:-1] - ax) * dx + (py[:-1] - ay) * dy) / np.where(den > 0, den, 1.0), 0.0)
        u = np.clip(u, 0.0, 1.0)
        d = np.hypot(px[:-1] - (ax + u * dx), py[:-1] - (ay + u * dy))
        accs.append(np.maximum.reduceat(d, start) <= tol)
    keep[:] = False
    keep[0] = keep[-1] = True
    covered = accs[levels]
    if covered[0]:
        return keep
    for k in range(levels - 1, -1, -1):
        s = 1 << k
        acc = accs[k]
        anc = covered[np.arange(acc.size) // 2]
        used = acc & ~anc
        b = np.flatnonzero(used)
        keep[b * s] = True
        keep[np.minimum(b * s + s, n - 1)] = True
        covered = acc | anc
    return keep


def _runs(ok: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True in ``ok``."""
    d = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _path(px: np.ndarray, py: np.ndarray, closed: bool = False, simplify: bool = True) -> str:
    """SVG path data of a polyline (pixel coordinates), broken at non-finite points."""
    ok = np.isfinite(px) & np.isfinite(py)
    out = []
    for a, b in _runs(ok):
        x, y = px[a:b], py[a:b]
        if simplify and not closed and x.size > 2:
            m = simplify_mask(x, y)
            x, y = x[m], y[m]
        pts = [f"{_n(u)} {_n(v)}" for u, v in zip(x.tolist(), y.tolist())]
        if len(pts) == 1:
            out.append(f"M{pts[0]}h0")
        else:
            out.append("M" + pts[0] + "L" + " ".join(pts[1:]) + ("Z" if closed else ""))
    return "".join(out)


def _dasharray(dash, lw: float) -> str | None:
    if isinstance(dash, str):
        pattern = DASHES[dash]
    else:
        pattern = tuple(dash[1]) if dash is not None else None
    if not pattern:
        return None
    return ",".join(_n(v * max(lw, 1e-9)) for v in pattern)


def _stroke_attrs(color, lw, dash="-", alpha=None, cap=None) -> str:
    s = f'stroke="{colour(color)}" stroke-width="{_n(lw)}"'
    da = _dasharray(dash, lw)
    if da:
        s += f' stroke-dasharray="{da}"'
    if alpha is not None and alpha < 1:
        s += f' stroke-opacity="{_n(alpha)}"'
    if cap:
        s += f' stroke-linecap="{cap}"'
    return s


# ---------------------------------------------------------------------------------------------
# markers

def _marker(kind: str, cx: float, cy: float, ms: float, face, edge, mew: float = 1.0) -> str:
    c, e = colour(face), colour(edge)
    if kind == "*":
        r_out, r_in = ms / 2.0, ms / 2.0 * 0.381966
        pts = []
        for i in range(10):
            r = r_out if i % 2 == 0 else r_in
            a = math.pi / 2 + i * math.pi / 5
            pts.append(f"{_n(cx + r * math.cos(a))},{_n(cy - r * math.sin(a))}")
        return f'<polygon points="{" ".join(pts)}" fill="{c}" stroke="{e}" stroke-width="{_n(mew)}"/>'
    if kind in ("o", "."):
        r = ms / 2.0 if kind == "o" else ms / 4.0
        return f'<circle cx="{_n(cx)}" cy="{_n(cy)}" r="{_n(r)}" fill="{c}" stroke="{e}" stroke-width="{_n(mew)}"/>'
    if kind == "s":
        h = ms / 2.0
        return (f'<rect x="{_n(cx - h)}" y="{_n(cy - h)}" width="{_n(ms)}" height="{_n(ms)}" fill="{c}" '
                f'stroke="{e}" stroke-width="{_n(mew)}"/>')
    if kind == "+":
        h = ms / 2.0
        return (f'<path d="M{_n(cx - h)} {_n(cy)}h{_n(ms)}M{_n(cx)} {_n(cy - h)}v{_n(ms)}" stroke="{e}" '
                f'stroke-width="{_n(mew)}" fill="none"/>')
    raise ValueError(f"marker {kind!r} is not drawn by reports.svg_axes")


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
                    self._draw_item(out, item, ids)
        out.append("</g>")
        for item in self.items:
            if item[1] == 3:
                self._draw_item(out, item, ids)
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
            self._draw_legend(out, ids)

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

    def _draw_item(self, out: list, item, ids) -> None:
        kind, _, x, y, s = item
        x0, y0, w, h = self.x0, self.y0, self.w, self.h
        if kind == "line":
            px, py = self.px(x), self.py(y)
            if s["line"] and s["dash"] not in (None, "none", ""):
                d = _path(px, py)
                if d:
                    attrs = _stroke_attrs(s["color"], s["lw"], s["dash"], s["alpha"], s["cap"])
                    out.append(f'<path d="{d}" fill="none" {attrs} stroke-linejoin="round"/>')
            if s["marker"]:
                for u, v in zip(px.tolist(), py.tolist()):
                    if math.isfinite(u) and math.isfinite(v):
                        out.append(_marker(s["marker"], u, v, s["ms"], s["mfc"], s["mec"], s.get("mew", 1.0)))
        elif kind in ("hline", "vline"):
            if kind == "hline":
                p = float(self.py(y))
                d = f"M{_n(x0)} {_n(p)}H{_n(x0 + w)}"
            else:
                p = float(self.px(x))
                d = f"M{_n(p)} {_n(y0)}V{_n(y0 + h)}"
            out.append(f'<path d="{d}" fill="none" {_stroke_attrs(s["color"], s["lw"], s["dash"])}/>')
        elif kind == "hspan":
            a, b = float(self.py(y[0])), float(self.py(y[1]))
            out.append(f'<rect x="{_n(x0)}" y="{_n(min(a, b))}" width="{_n(w)}" height="{_n(abs(a - b))}" '
                       f'{_fill_attrs(s)}/>')
        elif kind in ("between", "polygon"):
            if kind == "between":
                y1, y2 = y
                ok = np.isfinite(x) & np.isfinite(y1) & np.isfinite(y2)
                if self.xs.kind == "log":
                    ok &= x > 0
                d = []
                for a, b in _runs(ok):
                    px = np.concatenate([self.px(x[a:b]), self.px(x[a:b][::-1])])
                    py = np.concatenate([self.py(y2[a:b]), self.py(y1[a:b][::-1])])
                    d.append(_path(px, py, closed=True, simplify=False))
                d = "".join(d)
            else:
                d = _path(self.px(x), self.py(y), closed=True, simplify=False)
            if not d:
                return
            out.append(f'<path d="{d}" {_fill_attrs(s)}/>')
            if s.get("hatch"):
                out.append(f'<path d="{d}" fill="url(#{ids.hatch(s["hatch"], s["hcolor"])})" stroke="none"/>')
            if s.get("edge") and s.get("lw"):
                out.append(f'<path d="{d}" fill="none" stroke="{colour(s["edge"])}" stroke-width="{_n(s["lw"])}"/>')
        elif kind == "rects":
            r = y
            ax0, ax1 = self.px(r[:, 0]), self.px(r[:, 1])
            ay0, ay1 = self.py(r[:, 2]), self.py(r[:, 3])
            seen, parts = set(), []
            for a, b, c, e in zip(ax0.tolist(), ax1.tolist(), ay0.tolist(), ay1.tolist()):
                key = (_n(a), _n(min(c, e)), _n(b - a), _n(abs(e - c)))
                if key in seen:
                    continue
                seen.add(key)
                parts.append(f"M{key[0]} {key[1]}h{key[2]}v{key[3]}h-{key[2]}Z")
            if parts:
                out.append(f'<path d="{"".join(parts)}" fill="none" stroke="{colour(s["edge"])}" '
                           f'stroke-width="{_n(s["lw"])}"/>')
        elif kind == "text":
            tx, ty = float(self.px(x)) + s["dx"], float(self.py(y)) - s["dy"]
            if s["va"] == "center":
                ty += s["fs"] * 0.36
            elif s["va"] == "top":
                ty += s["fs"] * 0.76
            elif s["va"] == "bottom":
                ty -= s["fs"] * 0.24
            anchor = {"left": "start", "center": "middle", "right": "end"}[s["ha"]]
            fill = "" if colour(s["color"]) == "#000000" else f' fill="{colour(s["color"])}"'
            out.append(f'<text x="{_n(tx)}" y="{_n(ty)}" text-anchor="{anchor}" font-size="{_n(s["fs"])}"{fill}>'
                       f'{_q(s["s"])}</text>')

    # -- legend
    def _legend_box(self):
        spec = self.legend_spec
        fs, ncol = spec["fs"], max(1, int(spec["ncol"]))
        n = len(self.entries)
        ncol = min(ncol, n)
        nrows = math.ceil(n / ncol)
        # column-major, the first n % ncol columns one entry longer (as matplotlib)
        cols, k = [], 0
        for c in range(ncol):
            m = nrows if c < (n % ncol or ncol) else nrows - 1
            cols.append(self.entries[k:k + m])
            k += m
        handle, pad, hsep, csep = 2.0 * fs, 0.4 * fs, 0.8 * fs, 2.0 * fs
        row = fs * _ROW
        widths = [max(text_width(lab, fs) for _, _, lab in col) for col in cols]
        inner = sum(handle + hsep + cw for cw in widths) + csep * (len(cols) - 1)
        title_h = spec["tfs"] * 1.3 if spec["title"] else 0.0
        if spec["title"]:
            inner = max(inner, text_width(spec["title"], spec["tfs"]))
        bw = inner + 2 * pad
        bh = title_h + row * nrows - 0.25 * fs + 2 * pad
        return cols, widths, bw, bh, title_h

    def _legend_at(self, loc: str, bw: float, bh: float) -> tuple[float, float]:
        gap = 0.5 * self.legend_spec["fs"]
        x0, y0, w, h = self.x0, self.y0, self.w, self.h
        horiz = "left" if "left" in loc else "right" if "right" in loc else "center"
        vert = "upper" if "upper" in loc else "lower" if "lower" in loc else "center"
        if loc == "right":
            horiz, vert = "right", "center"
        lx = {"left": x0 + gap, "right": x0 + w - gap - bw, "center": x0 + (w - bw) / 2}[horiz]
        ly = {"upper": y0 + gap, "lower": y0 + h - gap - bh, "center": y0 + (h - bh) / 2}[vert]
        return lx, ly

    def _best(self, bw: float, bh: float) -> str:
        """matplotlib's 'best': the candidate location whose box covers the fewest data points
        (first in matplotlib's order on a tie)."""
        xs, ys = [], []
        for kind, _, x, y, _s in self.items:
            if kind == "line":
                xs.append(self.px(x))
                ys.append(self.py(y))
            elif kind == "between":
                xs += [self.px(x), self.px(x)]
                ys += [self.py(y[0]), self.py(y[1])]
        px = np.concatenate(xs) if xs else np.array([])
        py = np.concatenate(ys) if ys else np.array([])
        best, count = "upper right", None
        for loc in ("upper right", "upper left", "lower left", "lower right", "right", "center left",
                    "center right", "lower center", "upper center", "center"):
            lx, ly = self._legend_at(loc, bw, bh)
            c = int(np.count_nonzero((px >= lx) & (px <= lx + bw) & (py >= ly) & (py <= ly + bh)))
            if count is None or c < count:
                best, count = loc, c
        return best

    def _draw_legend(self, out: list, ids) -> None:
        spec = self.legend_spec
        fs = spec["fs"]
        cols, widths, bw, bh, title_h = self._legend_box()
        loc = spec["loc"] if spec["loc"] != "best" else self._best(bw, bh)
        lx, ly = self._legend_at(loc, bw, bh)
        pad, handle, hsep, csep, row = 0.4 * fs, 2.0 * fs, 0.8 * fs, 2.0 * fs, fs * _ROW
        out.append(f'<g font-size="{_n(fs)}">')
        out.append(f'<rect x="{_n(lx)}" y="{_n(ly)}" width="{_n(bw)}" height="{_n(bh)}" fill="#ffffff" '
                   'fill-opacity="0.8" stroke="#cccccc" stroke-width="0.8" rx="2"/>')
        if spec["title"]:
            out.append(f'<text x="{_n(lx + bw / 2)}" y="{_n(ly + pad + spec["tfs"] * 0.9)}" text-anchor="middle" '
                       f'font-size="{_n(spec["tfs"])}">{_q(spec["title"])}</text>')
        cx = lx + pad
        for col, cw in zip(cols, widths):
            for r, (kind, s, lab) in enumerate(col):
                cy = ly + pad + title_h + row * r + 0.5 * fs
                hx = cx
                if kind == "line":
                    if s["line"] and s["dash"] not in (None, "none", ""):
                        out.append(f'<path d="M{_n(hx)} {_n(cy)}h{_n(handle)}" fill="none" '
                                   f'{_stroke_attrs(s["color"], s["lw"], s["dash"], s["alpha"])}/>')
                    if s["marker"]:
                        out.append(_marker(s["marker"], hx + handle / 2, cy, min(s["ms"], 1.4 * fs), s["mfc"],
                                           s["mec"], s.get("mew", 1.0)))
                else:
                    bx, by, bwid, bhgt = hx, cy - 0.35 * fs, handle, 0.7 * fs
                    rect = f'x="{_n(bx)}" y="{_n(by)}" width="{_n(bwid)}" height="{_n(bhgt)}"'
                    out.append(f'<rect {rect} {_fill_attrs(s)}/>')
                    if s.get("hatch"):
                        out.append(f'<rect {rect} fill="url(#{ids.hatch(s["hatch"], s["hcolor"])})"/>')
                    if s.get("edge") and s.get("lw"):
                        out.append(f'<rect {rect} fill="none" stroke="{colour(s["edge"])}" '
                                   f'stroke-width="{_n(min(s["lw"], 1.0))}"/>')
                out.append(f'<text x="{_n(hx + handle + hsep)}" y="{_n(cy + fs * 0.36)}">{_q(lab)}</text>')
            cx += handle + hsep + cw + csep
        out.append("</g>")


def _fill_attrs(s: dict) -> str:
    a = f'fill="{colour(s["face"])}"'
    if s.get("alpha") is not None and s["alpha"] < 1:
        a += f' fill-opacity="{_n(s["alpha"])}"'
    return a + ' stroke="none"'


class _Ids:
    """Salted ids for one figure: clip paths and hatch patterns (each pattern defined once)."""

    def __init__(self, salt: str):
        clean = re.sub(r"[^A-Za-z0-9_-]", "_", salt)[:40]
        self.prefix = f"dlsq-{clean}-{zlib.crc32(salt.encode('utf-8')) & 0xFFFFFFFF:08x}"
        self.count = 0
        self.patterns: dict = {}

    def new(self, kind: str) -> str:
        self.count += 1
        return f"{self.prefix}-{kind}{self.count}"

    def hatch(self, hatch: str, color) -> str:
        key = (hatch, colour(color))
        if key not in self.patterns:
            self.patterns[key] = f"{self.prefix}-h{len(self.patterns) + 1}"
        return self.patterns[key]

    def defs(self) -> str:
        """The hatch patterns (matplotlib's density: 6 lines or rows of dots per inch per symbol)."""
        out = []
        for (hatch, col), pid in self.patterns.items():
            n = max(1, hatch.count(hatch[0])) * 6
            step = 72.0 / n
            s = _n(step)
            if hatch[0] == ".":
                r = _n(step * 0.1)
                body = (f'<circle cx="{_n(step / 4)}" cy="{_n(step / 4)}" r="{r}" fill="{col}"/>'
                        f'<circle cx="{_n(3 * step / 4)}" cy="{_n(3 * step / 4)}" r="{r}" fill="{col}"/>')
            elif hatch[0] == "\\":
                body = f'<path d="M0 0L{s} {s}M-{s} 0L{s} {_n(2 * step)}M0 -{s}L{_n(2 * step)} {s}" stroke="{col}" ' \
                       'stroke-width="0.8"/>'
            else:                                    # "/": lines up to the right
                body = f'<path d="M0 {s}L{s} 0M-{s} {s}L{s} -{s}M0 {_n(2 * step)}L{_n(2 * step)} 0" stroke="{col}" ' \
                       'stroke-width="0.8"/>'
            out.append(f'<pattern id="{pid}" patternUnits="userSpaceOnUse" width="{s}" height="{s}">{body}</pattern>')
        return f"<defs>{''.join(out)}</defs>" if out else ""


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
