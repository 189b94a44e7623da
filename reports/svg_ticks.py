"""Tick positions and labels of :mod:`reports.svg_axes`: matplotlib's ``MaxNLocator`` (steps 1, 2,
2.5, 5, 10) and ``LogLocator`` (decades; minor ticks at 2 and 5) computed here, the same
algorithms (tests/test_svg_axes.py compares them with matplotlib's over thousands of ranges)."""
from __future__ import annotations

import math

import numpy as np

__all__ = ["maxn_ticks", "log_ticks", "decade_label", "tick_labels"]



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


def tick_labels(ticks, *, sci_at: tuple = (1e6, 1e-4), sci_minus: bool = True,
                bare_zero: bool = False) -> list[str]:
    """Labels of linear ticks with the decimals their step needs (plain numbers, a minus sign as
    matplotlib's default formatter writes it); %.3g when the largest |tick| is >= sci_at[0] or
    below sci_at[1] (with the typographic minus if ``sci_minus``); zero as "0" if ``bare_zero``,
    else with the step's decimals.  The scatter figures (``reports.scatter_plot``) keep their own
    conventions through the keywords."""
    ticks = np.asarray(ticks, dtype=float)
    if ticks.size == 0:
        return []
    step = float(np.min(np.abs(np.diff(ticks)))) if ticks.size > 1 else abs(float(ticks[0])) or 1.0
    big = float(np.max(np.abs(ticks)))
    if big >= sci_at[0] or (0 < big < sci_at[1]):
        return [f"{t:.3g}".replace("-", "\u2212") if sci_minus else f"{t:.3g}" for t in ticks]
    dec = 0
    while dec < 10 and abs(round(step * 10 ** dec) - step * 10 ** dec) > 1e-6 * max(1.0, step * 10 ** dec):
        dec += 1
    out = []
    for t in ticks:
        s = f"{t:.{dec}f}"
        zero = "0" if bare_zero else f"{0.0:.{dec}f}"
        out.append(zero if float(s) == 0 else s.replace("-", "\u2212"))
    return out
