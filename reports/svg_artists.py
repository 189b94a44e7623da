"""The artists and the legend of an :class:`reports.svg_axes.Axes`, drawn into its SVG (functions
of the axes: its data -> pt mapping ``ax.px``/``ax.py``, its items and legend entries)."""
from __future__ import annotations

import math

import numpy as np

from .svg_draw import _fill_attrs, _marker, _n, _path, _q, _runs, _stroke_attrs, colour, text_width

__all__ = ["draw_item", "draw_legend"]

_ROW = 1.4                    # legend row pitch, in units of the legend font size


def draw_item(ax, out: list, item, ids) -> None:
    kind, _, x, y, s = item
    x0, y0, w, h = ax.x0, ax.y0, ax.w, ax.h
    if kind == "line":
        px, py = ax.px(x), ax.py(y)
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
            p = float(ax.py(y))
            d = f"M{_n(x0)} {_n(p)}H{_n(x0 + w)}"
        else:
            p = float(ax.px(x))
            d = f"M{_n(p)} {_n(y0)}V{_n(y0 + h)}"
        out.append(f'<path d="{d}" fill="none" {_stroke_attrs(s["color"], s["lw"], s["dash"])}/>')
    elif kind == "hspan":
        a, b = float(ax.py(y[0])), float(ax.py(y[1]))
        out.append(f'<rect x="{_n(x0)}" y="{_n(min(a, b))}" width="{_n(w)}" height="{_n(abs(a - b))}" '
                   f'{_fill_attrs(s)}/>')
    elif kind in ("between", "polygon"):
        if kind == "between":
            y1, y2 = y
            ok = np.isfinite(x) & np.isfinite(y1) & np.isfinite(y2)
            if ax.xs.kind == "log":
                ok &= x > 0
            d = []
            for a, b in _runs(ok):
                px = np.concatenate([ax.px(x[a:b]), ax.px(x[a:b][::-1])])
                py = np.concatenate([ax.py(y2[a:b]), ax.py(y1[a:b][::-1])])
                d.append(_path(px, py, closed=True, simplify=False))
            d = "".join(d)
        else:
            d = _path(ax.px(x), ax.py(y), closed=True, simplify=False)
        if not d:
            return
        out.append(f'<path d="{d}" {_fill_attrs(s)}/>')
        if s.get("hatch"):
            out.append(f'<path d="{d}" fill="url(#{ids.hatch(s["hatch"], s["hcolor"])})" stroke="none"/>')
        if s.get("edge") and s.get("lw"):
            out.append(f'<path d="{d}" fill="none" stroke="{colour(s["edge"])}" stroke-width="{_n(s["lw"])}"/>')
    elif kind == "rects":
        r = y
        ax0, ax1 = ax.px(r[:, 0]), ax.px(r[:, 1])
        ay0, ay1 = ax.py(r[:, 2]), ax.py(r[:, 3])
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
        tx, ty = float(ax.px(x)) + s["dx"], float(ax.py(y)) - s["dy"]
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


def legend_box(ax):
    spec = ax.legend_spec
    fs, ncol = spec["fs"], max(1, int(spec["ncol"]))
    n = len(ax.entries)
    ncol = min(ncol, n)
    nrows = math.ceil(n / ncol)
    # column-major, the first n % ncol columns one entry longer (as matplotlib)
    cols, k = [], 0
    for c in range(ncol):
        m = nrows if c < (n % ncol or ncol) else nrows - 1
        cols.append(ax.entries[k:k + m])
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

def legend_at(ax, loc: str, bw: float, bh: float) -> tuple[float, float]:
    gap = 0.5 * ax.legend_spec["fs"]
    x0, y0, w, h = ax.x0, ax.y0, ax.w, ax.h
    horiz = "left" if "left" in loc else "right" if "right" in loc else "center"
    vert = "upper" if "upper" in loc else "lower" if "lower" in loc else "center"
    if loc == "right":
        horiz, vert = "right", "center"
    lx = {"left": x0 + gap, "right": x0 + w - gap - bw, "center": x0 + (w - bw) / 2}[horiz]
    ly = {"upper": y0 + gap, "lower": y0 + h - gap - bh, "center": y0 + (h - bh) / 2}[vert]
    return lx, ly

def best(ax, bw: float, bh: float) -> str:
    """matplotlib's 'best': the candidate location whose box covers the fewest data points
    (first in matplotlib's order on a tie)."""
    xs, ys = [], []
    for kind, _, x, y, _s in ax.items:
        if kind == "line":
            xs.append(ax.px(x))
            ys.append(ax.py(y))
        elif kind == "between":
            xs += [ax.px(x), ax.px(x)]
            ys += [ax.py(y[0]), ax.py(y[1])]
    px = np.concatenate(xs) if xs else np.array([])
    py = np.concatenate(ys) if ys else np.array([])
    best, count = "upper right", None
    for loc in ("upper right", "upper left", "lower left", "lower right", "right", "center left",
                "center right", "lower center", "upper center", "center"):
        lx, ly = legend_at(ax, loc, bw, bh)
        c = int(np.count_nonzero((px >= lx) & (px <= lx + bw) & (py >= ly) & (py <= ly + bh)))
        if count is None or c < count:
            best, count = loc, c
    return best

def draw_legend(ax, out: list, ids) -> None:
    spec = ax.legend_spec
    fs = spec["fs"]
    cols, widths, bw, bh, title_h = legend_box(ax)
    loc = spec["loc"] if spec["loc"] != "best" else best(ax, bw, bh)
    lx, ly = legend_at(ax, loc, bw, bh)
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
