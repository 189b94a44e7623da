"""Drawing primitives of :mod:`reports.svg_axes`: text metrics, number and colour formatting,
polyline simplification and path data with NaN gaps, dash patterns, markers, fills, and the salted
ids (clip paths, hatch patterns) of one figure."""
from __future__ import annotations

import math
import re
import zlib
from xml.sax.saxutils import escape

import numpy as np

__all__ = ["text_width", "colour", "simplify_mask", "DASHES", "FONT", "TAB20", "TAB10"]

FONT = "DejaVu Sans, Bitstream Vera Sans, Arial, sans-serif"
#: matplotlib's tab20 colours, and its default colour cycle tab10 (tab20's darker tone of each pair)
TAB20 = ("#1f77b4", "#aec7e8", "#ff7f0e", "#ffbb78", "#2ca02c", "#98df8a", "#d62728", "#ff9896", "#9467bd",
         "#c5b0d5", "#8c564b", "#c49c94", "#e377c2", "#f7b6d2", "#7f7f7f", "#c7c7c7", "#bcbd22", "#dbdb8d",
         "#17becf", "#9edae5")
TAB10 = TAB20[::2]
_SIMPLIFY_PT = 0.05           # the polylines' simplification tolerance (pt)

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

def star_points(cx: float, cy: float, size: float) -> str:
    """The ``points`` of a five-pointed star of diameter ``size`` (pt) centred on (cx, cy)."""
    r_out, r_in = size / 2.0, size / 2.0 * 0.381966
    pts = []
    for i in range(10):
        r = r_out if i % 2 == 0 else r_in
        a = math.pi / 2 + i * math.pi / 5
        pts.append(f"{_n(cx + r * math.cos(a))},{_n(cy - r * math.sin(a))}")
    return " ".join(pts)


def _marker(kind: str, cx: float, cy: float, ms: float, face, edge, mew: float = 1.0) -> str:
    c, e = colour(face), colour(edge)
    if kind == "*":
        return f'<polygon points="{star_points(cx, cy, ms)}" fill="{c}" stroke="{e}" stroke-width="{_n(mew)}"/>'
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
