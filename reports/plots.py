"""Evidence plots as inline SVG strings, written directly (:mod:`reports.svg_axes`; deterministic).

Every figure is drawn from the evidence dict of :func:`verification.evidence.collect` (or an
outcome's per-sample data): the plots compute nothing that decides a verdict.

Conventions (all figures of the report): text as text (no glyph paths, no font files), no URL and
no ``xmlns`` in the page (inline SVG in HTML needs none), ``role="img"`` and an ``aria-label``
naming the figure on the ``<svg>``, ids salted per figure so that they stay unique across one HTML
page, and the same data give the same bytes.
"""
from __future__ import annotations

import math

import numpy as np

from .svg_axes import Figure

__all__ = ["bode_figure", "nichols_figure", "step_figure", "scatter_figure", "VERTEX_STYLES"]

# 8 vertices: colour AND line style differ, so the plots read in black and white too.
_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf")
_DASHES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)), (0, (8, 2)), (0, (1, 2)))
VERTEX_STYLES = tuple(zip(_COLOURS, _DASHES))


def _f(values) -> np.ndarray:
    """Evidence lists (None for non-finite) -> float arrays with NaN gaps (breaks in the lines)."""
    return np.array([np.nan if v is None else v for v in np.ravel(np.asarray(values, dtype=object))],
                    dtype=float).reshape(np.shape(values))


def _first(limits: dict | None, check: str) -> dict | None:
    """The first requirement judging ``check`` (its id, op, value, unit, options, worst case)."""
    items = (limits or {}).get(check) or []
    return items[0] if items else None


def _limit_label(lim: dict, what: str) -> str:
    return f"{lim['id']}: {what} {lim.get('op') or ''} {float(lim['value']):g} {lim.get('unit') or ''}".strip()


def _cited(refs: dict | None, key: str, what: str = "") -> str:
    """`` (Eq. 9)`` (`` (Sec. 3.2 template)`` with ``what``): the rig's source's number of ``key``
    (the record's ``rig.references`` ``equations``), or nothing for a rig that declares none."""
    label = ((refs or {}).get("equations") or {}).get(key)
    return f" ({label}{' ' + what if what else ''})" if label else ""


def bode_figure(ev: dict, limits: dict | None = None, refs: dict | None = None) -> str:
    """Closed-loop |T| (dB) vs frequency: vertices, sample envelope, T_L and T_U (paper Fig. 7),
    the bandwidth limit and its -drop dB line; below, the excursion outside T_L..T_U (dB, > 0:
    outside) with the tracking requirement's limit and band, so a small violation is visible.
    ``refs``: the record's ``rig.references`` (the legend cites the tracking bounds' equation)."""
    hz = _f(ev["frequency"]["hz"])
    cl = ev["closed_loop"]
    track = _first(limits, "tracking_envelope")
    fig = Figure(7.2, 6.6, "bode")
    ax, ax2 = fig.subplots(2, top=0.86, bottom=0.08, hspace=0.42, height_ratios=(1.6, 1.0))
    ax.set_xscale("log")
    ax2.set_xscale("log")
    ax.fill_between(hz, _f(cl["envelope_min_db"]), _f(cl["envelope_max_db"]), color="0.82", hatch="...",
                    edgecolor="0.6", label=_envelope_label(ev))
    for (c, d), lab, row in zip(VERTEX_STYLES, ev["vertices"]["labels"], cl["vertices_db"]):
        ax.plot(hz, _f(row), color=c, dash=d, lw=1.0, label=lab)
    lo, up = _f(cl["lower_bound_db"]), _f(cl["upper_bound_db"])
    ax.plot(hz, lo, color="#000000", lw=2.0, dash="--", label="T_L" + _cited(refs, "tracking_bounds"))
    ax.plot(hz, up, color="#000000", lw=2.0, dash="-", label="T_U" + _cited(refs, "tracking_bounds"))
    levels: set = set()
    for bw in (limits or {}).get("bandwidth") or []:   # every bandwidth requirement's limit (a set may hold several)
        if bw.get("value") is None:
            continue
        drop = float((bw.get("options") or {}).get("drop_db", 3.0))
        f_lim = float(bw["value"]) / (2 * math.pi) if bw.get("unit") == "rad/s" else float(bw["value"])
        ax.axvline(f_lim, color="#b71c1c", lw=1.4, dash="-.", label=_limit_label(bw, "bandwidth"))
        if drop not in levels:
            levels.add(drop)
            ax.axhline(-drop, color="#b71c1c", lw=0.9, dash=":", label=f"-{drop:g} dB (bandwidth level)")
        w = (bw.get("worst") or {}).get("value")
        if w is not None:
            ax.plot([float(w)], [-drop], marker="*", ms=10, color="#d62728", mec="#000000", line=False,
                    label=f"worst bandwidth {float(w):.4g} Hz")
    ax.set_xlim(hz[0], hz[-1])
    ax.set_ylim(-40.0, 8.0)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|T(jω)| (dB)")
    ax.secondary_top(2 * math.pi, "frequency (rad/s)")
    fig.suptitle("(a) closed-loop magnitude |T| = |F L/(1+L)|", fontsize=9, y=0.995)
    ax.legend(loc="lower left", ncol=3, fontsize=6.5)
    # (b) the excursion outside the tracking bounds, on its own scale
    with np.errstate(invalid="ignore"):
        rows = [np.fmax(lo - _f(r), _f(r) - up) for r in cl["vertices_db"]]
        env = np.fmax(lo - _f(cl["envelope_min_db"]), _f(cl["envelope_max_db"]) - up)
    ax2.fill_between(hz, np.full_like(env, -100.0), env, color="0.85", label="envelope of the random samples")
    for (c, d), row in zip(VERTEX_STYLES, rows):
        ax2.plot(hz, row, color=c, dash=d, lw=1.0)
    lim_db = float(track["value"]) if track is not None and track.get("value") is not None else 0.0
    ax2.axhline(lim_db, color="#b71c1c", lw=1.4, dash="-.",
                label=_limit_label(track, "excursion") if track else "0 dB: on a bound")
    band = float((track or {}).get("options", {}).get("band_hz", 200.0)) if track else 200.0
    ax2.axvline(band, color="0.3", lw=0.8, dash=":", label=f"judged band ends {band:g} Hz")
    wc = (track or {}).get("worst") or {}
    if wc.get("value") is not None and wc.get("frequency_rad_s"):
        ax2.plot([wc["frequency_rad_s"] / (2 * math.pi)], [wc["value"]], marker="*", ms=11, color="#d62728",
                 mec="#000000", line=False,
                 label=f"worst {wc['value']:.3g} dB at {wc['frequency_rad_s'] / (2 * math.pi):.4g} Hz")
    in_band = hz <= band
    peak = np.nanmax([np.nanmax(r[in_band]) for r in rows] + [np.nanmax(env[in_band]), lim_db])
    ax2.set_xlim(hz[0], hz[-1])
    ax2.set_ylim(min(-6.0, lim_db - 3.0), max(peak, lim_db) + 0.6)
    ax2.set_xlabel("frequency (Hz)")
    ax2.set_ylabel("outside T_L..T_U (dB)")
    ax2.set_title("(b) excursion outside the tracking bounds: max(T_L − |T|, |T| − T_U), > 0 is outside",
                  fontsize=9)
    ax2.legend(loc="lower left", ncol=2, fontsize=6.5)
    return fig.svg()


def nichols_figure(ev: dict, limits: dict | None = None, refs: dict | None = None) -> str:
    """Nichols chart of L: vertices, nominal, the 2 dB M-circle (paper Fig. 6) and the gain- and
    phase-margin limits (segments the loop must pass below / to the right of).  ``refs``: the
    record's ``rig.references`` (the legend cites where the source gives the template)."""
    ni = ev["nichols"]
    fig = Figure(7.2, 5.0, "nichols")
    (ax,) = fig.subplots(top=0.94, bottom=0.09)
    mc = ni["m_circle"]
    mcl = _first(limits, "m_circle_peak")
    ax.fill(_f(mc["phase_deg"]), _f(mc["magnitude_db"]), facecolor="0.9", edgecolor="#000000", hatch="///",
            lw=1.5, label=(f"{mcl['id']}: " if mcl else "") + f"{mc['m_db']:g} dB M-circle")
    for (c, d), lab, ph, mag in zip(VERTEX_STYLES, ev["vertices"]["labels"], ni["vertices_phase_deg"],
                                    ni["vertices_magnitude_db"]):
        ax.plot(_f(ph), _f(mag), color=c, dash=d, lw=1.0, label=lab)
    ax.plot(_f(ni["nominal_phase_deg"]), _f(ni["nominal_magnitude_db"]), color="#000000", lw=2.2,
            label="nominal plant")
    at = ni.get("vertices_at_template")
    if at:
        w0 = at["omega_rad_s"][0]
        ax.plot(_f(at["phase_deg"])[:, 0], _f(at["magnitude_db"])[:, 0], marker="o", ms=6, mfc="#ffffff",
                mec="#000000", line=False, label=f"vertices at {w0:g} rad/s" + _cited(refs, "templates", "template"))
    gm = _first(limits, "gain_margin")
    if gm is not None and gm.get("value") is not None:
        ax.plot([-180.0, -180.0], [0.0, -float(gm["value"])], color="#b71c1c", lw=3.0, cap="butt",
                label=_limit_label(gm, "gain margin") + " (L crosses -180° below)")
    pm = _first(limits, "phase_margin")
    if pm is not None and pm.get("value") is not None:
        ax.plot([-180.0, -180.0 + float(pm["value"])], [0.0, 0.0], color="#6a1b9a", lw=3.0, cap="butt",
                label=_limit_label(pm, "phase margin") + " (L crosses 0 dB right of)")
    ax.plot([-180.0], [0.0], marker="+", color="#000000", ms=10, line=False)
    ax.set_xlim(-360.0, 0.0)
    ax.set_ylim(-30.0, 40.0)
    ax.set_xticks(np.arange(-360, 1, 45))
    ax.set_xlabel("phase of L(jω) (deg)")
    ax.set_ylabel("|L(jω)| (dB)")
    ax.set_title("Nichols chart of the loop L = G P")
    ax.legend(loc="upper left", ncol=2, fontsize=6.5)
    return fig.svg()


def _envelope_label(ev: dict) -> str:
    rs = ev["random_samples"]
    n, total = rs["n"], rs.get("total", rs["n"])
    return f"envelope of {n} random samples" if total == n else f"envelope of the first {n} of {total} random samples"


#: |force / commanded force| beyond which a unit-step response is drawn as diverging (axes clipped)
STEP_DIVERGED = 10.0


def step_figure(ev: dict, limits: dict | None = None) -> str:
    """Unit-step responses of T for the vertices, the sample envelope, and of T_L, T_U (paper
    Fig. 8), with the overshoot limit and the settling band (and time limit, when there is one)."""
    st = ev["step"]
    t_ms = _f(st["time_s"]) * 1e3
    shown = np.concatenate([_f(st["envelope_min"]), _f(st["envelope_max"]), *(_f(r) for r in st["vertices"])])
    shown = shown[np.isfinite(shown)]
    # an unstable loop's response diverges (to ~1e307): drawn on the axes of a unit step, its
    # values clipped to a range the axes' transform holds (the plot area clips them again)
    diverged = bool(shown.size and np.abs(shown).max() > STEP_DIVERGED)

    def y(values):
        v = _f(values)
        return np.clip(v, -100.0 * STEP_DIVERGED, 100.0 * STEP_DIVERGED) if diverged else v

    fig = Figure(7.2, 4.2, "step")
    (ax,) = fig.subplots(top=0.93, bottom=0.11)
    ax.fill_between(t_ms, y(st["envelope_min"]), y(st["envelope_max"]), color="0.82", hatch="...",
                    edgecolor="0.6", label=_envelope_label(ev))
    for (c, d), lab, row in zip(VERTEX_STYLES, ev["vertices"]["labels"], st["vertices"]):
        ax.plot(t_ms, y(row), color=c, dash=d, lw=1.0, label=lab)
    ax.plot(t_ms, _f(st["lower_bound"]), color="#000000", dash="--", lw=2.0, label="step of T_L")
    ax.plot(t_ms, _f(st["upper_bound"]), color="#000000", dash="-", lw=2.0, label="step of T_U")
    ov = _first(limits, "overshoot")
    if ov is not None and ov.get("value") is not None:
        ax.axhline(1.0 + float(ov["value"]) / 100.0, color="#b71c1c", lw=1.4, dash="-.",
                   label=_limit_label(ov, "overshoot") + " (final value 1)")
        wv = (ov.get("worst") or {}).get("value")
        if wv is not None:
            ax.axhline(1.0 + float(wv) / 100.0, color="#d62728", lw=0.8, dash=":",
                       label=f"worst overshoot {float(wv):.4g} %")
    ts = _first(limits, "settling_time")
    if ts is not None:
        band = float((ts.get("options") or {}).get("band_percent", 2.0)) / 100.0
        ax.axhspan(1.0 - band, 1.0 + band, color="#2e7d32", alpha=0.12,
                   label=f"{ts['id']}: ±{band * 100:g} % settling band")
        if ts.get("value") is not None:
            ax.axvline(float(ts["value"]) * 1e3, color="#2e7d32", lw=1.4, dash="-.",
                       label=_limit_label(ts, "settling time"))
        wv = (ts.get("worst") or {}).get("value")
        if wv is not None:
            ax.axvline(float(wv) * 1e3, color="#2e7d32", lw=0.9, dash=":",
                       label=f"worst settling time {float(wv) * 1e3:.4g} ms")
    ax.set_xlim(t_ms[0], t_ms[-1])
    title = "Force step responses of T"
    if diverged:
        ax.set_ylim(-1.0, 3.0)
        title += " (diverging responses clipped: a loop is unstable)"
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("force / commanded force (1)")
    ax.set_title(title)
    ax.legend(loc="lower right", ncol=2, fontsize=6.5)
    return fig.svg()


def scatter_figure(rid: str, data: dict, worst: dict | None = None) -> str:
    """The metric against each uncertain parameter, one panel per parameter, with the limit and the
    worst case; the points as one raster image inside the vector axes.  Written as SVG directly
    (:mod:`reports.scatter_plot`): a report draws one per sampled requirement, and a matplotlib
    figure's fixed cost was most of the report's time."""
    from .scatter_plot import scatter_svg

    return scatter_svg(rid, data, worst, f=_f)
