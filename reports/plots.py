"""Evidence plots as inline SVG strings (matplotlib, deterministic output).

Every figure is drawn from the evidence dict of :func:`verification.evidence.collect` (or an
outcome's per-sample data): the plots compute nothing that decides a verdict.

Determinism: ``svg.hashsalt`` is fixed per figure (ids stay unique across the figures of one HTML
page), ``svg.fonttype: 'none'`` keeps text as text (no glyph paths, no font files), the ``Date``
metadata is dropped and the ``<metadata>`` block (which names matplotlib's web site) is removed, as
are the ``xmlns`` declarations: inline SVG in HTML needs none, and the page must not contain a URL.
"""
from __future__ import annotations

import io
import math
import re

import numpy as np

__all__ = ["svg", "bode_figure", "nichols_figure", "step_figure", "scatter_figure", "series_figure",
           "integrated_figure", "qft_figure", "VERTEX_STYLES"]

# 8 vertices: colour AND line style differ, so the plots read in black and white too.
_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf")
_DASHES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)), (0, (8, 2)), (0, (1, 2)))
VERTEX_STYLES = tuple(zip(_COLOURS, _DASHES))

_RC = {
    "svg.fonttype": "none",
    "font.size": 9.0,
    "font.family": "sans-serif",
    "axes.grid": True,
    "grid.alpha": 0.35,
    "legend.fontsize": 7.5,
    "lines.linewidth": 1.2,
    "figure.dpi": 100,
    "savefig.dpi": 100,
}


def _figure(w_in: float, h_in: float, ncols: int = 1, nrows: int = 1, **margins):
    """A figure with fixed margins (fractions of the figure): constrained layout costs more than
    the whole drawing and the report's figures have known shapes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w_in, h_in))
    adjust = {"left": 0.09, "right": 0.98, "bottom": 0.12, "top": 0.92, "wspace": 0.32, "hspace": 0.3}
    adjust.update(margins)
    fig.subplots_adjust(**adjust)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, (axes[0] if nrows == 1 else axes[:, 0])


def svg(fig, salt: str) -> str:
    """Serialise ``fig`` to an SVG fragment for inlining (see the module docstring)."""
    import matplotlib

    buf = io.StringIO()
    with matplotlib.rc_context({**_RC, "svg.hashsalt": f"dlsq-{salt}"}):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    text = buf.getvalue()
    text = re.sub(r"<\?xml[^>]*\?>\s*", "", text)
    text = re.sub(r"<!DOCTYPE[^>]*>\s*", "", text)
    text = re.sub(r"<metadata>.*?</metadata>\s*", "", text, flags=re.S)
    text = re.sub(r'\s+xmlns(:\w+)?="[^"]*"', "", text)
    text = re.sub(r"<svg ", f'<svg role="img" aria-label="{salt}" class="plot" ', text, count=1)
    return text.strip()


def _f(values) -> np.ndarray:
    """Evidence lists (None for non-finite) -> float arrays with NaN gaps for matplotlib."""
    return np.array([np.nan if v is None else v for v in np.ravel(np.asarray(values, dtype=object))],
                    dtype=float).reshape(np.shape(values))


def _with_rc(draw):
    import matplotlib

    def wrapped(*args, **kwargs):
        with matplotlib.rc_context(_RC):
            return draw(*args, **kwargs)

    wrapped.__doc__ = draw.__doc__
    wrapped.__name__ = draw.__name__
    return wrapped


@_with_rc
def bode_figure(ev: dict) -> str:
    """Closed-loop |T| (dB) vs frequency: vertices, sample envelope, T_L and T_U (paper Fig. 7)."""
    hz = _f(ev["frequency"]["hz"])
    cl = ev["closed_loop"]
    fig, (ax,) = _figure(7.2, 4.4, top=0.83, bottom=0.11)
    ax.fill_between(hz, _f(cl["envelope_min_db"]), _f(cl["envelope_max_db"]), color="0.82", hatch="...",
                    edgecolor="0.6", linewidth=0.0, label=_envelope_label(ev))
    for (c, d), lab, row in zip(VERTEX_STYLES, ev["vertices"]["labels"], cl["vertices_db"]):
        ax.semilogx(hz, _f(row), color=c, linestyle=d, linewidth=1.0, label=lab)
    ax.semilogx(hz, _f(cl["lower_bound_db"]), color="black", linewidth=2.0, linestyle="--", label="T_L (Eq. 9)")
    ax.semilogx(hz, _f(cl["upper_bound_db"]), color="black", linewidth=2.0, linestyle="-", label="T_U (Eq. 9)")
    ax.axvline(200.0, color="0.3", linewidth=0.8, linestyle=":")
    ax.text(200.0, 4.0, " 200 Hz", fontsize=7.5, color="0.3")
    ax.set_xlim(hz[0], hz[-1])
    ax.set_ylim(-40.0, 8.0)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|T(jω)| (dB)")
    ax.set_title("Closed-loop magnitude |T| = |F L/(1+L)|")
    top = ax.secondary_xaxis("top", functions=(lambda f: f * 2 * math.pi, lambda w: w / (2 * math.pi)))
    top.set_xlabel("frequency (rad/s)")
    ax.legend(loc="lower left", ncol=2)
    return svg(fig, "bode")


@_with_rc
def nichols_figure(ev: dict) -> str:
    """Nichols chart of L: vertices, nominal, and the 2 dB M-circle (paper Fig. 6)."""
    ni = ev["nichols"]
    fig, (ax,) = _figure(7.2, 5.0, top=0.94, bottom=0.09)
    mc = ni["m_circle"]
    ax.fill(_f(mc["phase_deg"]), _f(mc["magnitude_db"]), facecolor="0.9", edgecolor="black", hatch="///",
            linewidth=1.5, label=f"{mc['m_db']:g} dB M-circle |L/(1+L)| = {mc['m_db']:g} dB")
    for (c, d), lab, ph, mag in zip(VERTEX_STYLES, ev["vertices"]["labels"], ni["vertices_phase_deg"],
                                    ni["vertices_magnitude_db"]):
        ax.plot(_f(ph), _f(mag), color=c, linestyle=d, linewidth=1.0, label=lab)
    ax.plot(_f(ni["nominal_phase_deg"]), _f(ni["nominal_magnitude_db"]), color="black", linewidth=2.2,
            label="nominal plant")
    at = ni.get("vertices_at_template")
    if at:
        w0 = at["omega_rad_s"][0]
        ax.plot(_f(at["phase_deg"])[:, 0], _f(at["magnitude_db"])[:, 0], marker="o", markersize=6,
                markerfacecolor="white", markeredgecolor="black", linestyle="none",
                label=f"vertices at {w0:g} rad/s (Sec. 3.2 template)")
    ax.plot([-180.0], [0.0], marker="+", color="black", markersize=10, linestyle="none")
    ax.set_xlim(-360.0, 0.0)
    ax.set_ylim(-30.0, 40.0)
    ax.set_xticks(np.arange(-360, 1, 45))
    ax.set_xlabel("phase of L(jω) (deg)")
    ax.set_ylabel("|L(jω)| (dB)")
    ax.set_title("Nichols chart of the loop L = G P")
    ax.legend(loc="upper left", ncol=2)
    return svg(fig, "nichols")


def _envelope_label(ev: dict) -> str:
    rs = ev["random_samples"]
    n, total = rs["n"], rs.get("total", rs["n"])
    return f"envelope of {n} random samples" if total == n else f"envelope of the first {n} of {total} random samples"


@_with_rc
def step_figure(ev: dict) -> str:
    """Unit-step responses of T for the vertices, the sample envelope, and of T_L, T_U (paper Fig. 8)."""
    st = ev["step"]
    t_ms = _f(st["time_s"]) * 1e3
    fig, (ax,) = _figure(7.2, 4.0, top=0.93, bottom=0.11)
    ax.fill_between(t_ms, _f(st["envelope_min"]), _f(st["envelope_max"]), color="0.82", hatch="...",
                    edgecolor="0.6", linewidth=0.0, label=_envelope_label(ev))
    for (c, d), lab, row in zip(VERTEX_STYLES, ev["vertices"]["labels"], st["vertices"]):
        ax.plot(t_ms, _f(row), color=c, linestyle=d, linewidth=1.0, label=lab)
    ax.plot(t_ms, _f(st["lower_bound"]), color="black", linestyle="--", linewidth=2.0, label="step of T_L")
    ax.plot(t_ms, _f(st["upper_bound"]), color="black", linestyle="-", linewidth=2.0, label="step of T_U")
    ax.set_xlim(t_ms[0], t_ms[-1])
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("force / commanded force (1)")
    ax.set_title("Force step responses of T")
    ax.legend(loc="lower right", ncol=2)
    return svg(fig, "step")


@_with_rc
def scatter_figure(rid: str, data: dict, worst: dict | None = None) -> str:
    """The metric against each uncertain parameter, one panel per parameter, with the limit."""
    params = data["parameters"]
    v = _f(data["metric"])
    valid = np.asarray(data["valid"], dtype=bool) & np.isfinite(v)
    fig, axes = _figure(7.2, 2.6, ncols=len(params), top=0.88, bottom=0.18, left=0.08)
    raster = v.size > 150          # many points: raster markers inside vector axes (size)
    for ax, p in zip(axes, params):
        x = _f(p["values"])
        ax.scatter(x[valid], v[valid], s=6, marker="o", color="#1f77b4", alpha=0.6, linewidths=0,
                   rasterized=raster, label="sample")
        if data.get("limit") is not None:
            ax.axhline(float(data["limit"]), color="black", linestyle="--", linewidth=1.2,
                       label=f"limit {data.get('op') or ''} {float(data['limit']):g}")
        if worst and p["name"] in worst and worst.get("value") is not None:
            ax.plot([worst[p["name"]]], [worst["value"]], marker="*", markersize=11, color="#d62728",
                    markeredgecolor="black", linestyle="none", label="worst case")
        ax.set_xlabel(f"{p['label']} ({p['unit']})")
    axes[0].set_ylabel(f"{data.get('check') or 'metric'} ({data.get('unit') or ''})")
    axes[0].legend(loc="best")
    shown, total = data.get("samples_shown"), data.get("samples_total")
    subset = ""
    if shown and total and shown < total:
        subset = f" ({shown} of {total} samples shown: extremes, failing, even stride)"
    fig.suptitle(f"{rid}: metric against each uncertain parameter{subset}", fontsize=9)
    return svg(fig, f"scatter-{rid}")


def _series_items(data: dict):
    """(time, [(name, 2-D array rows)]) from a loosely structured time-history dict."""
    tkey = next((k for k in ("time_s", "t_s", "time", "t") if k in data), None)
    if tkey is None:
        return None, []
    t = _f(data[tkey])
    out = []

    def visit(prefix, node):
        if isinstance(node, dict):
            for k, v in node.items():
                if k != tkey:
                    visit(f"{prefix}{k}" if not prefix else f"{prefix}.{k}", v)
        elif isinstance(node, list) and node:
            try:
                arr = _f(node)
            except (TypeError, ValueError):
                return
            if arr.ndim == 1 and arr.size == t.size:
                out.append((prefix, arr[None, :]))
            elif arr.ndim == 2 and arr.shape[1] == t.size:
                out.append((prefix, arr))

    visit("", data)
    return t, out


@_with_rc
def series_figure(data: dict, title: str, salt: str) -> str | None:
    """Time histories of a loosely structured dict (``time_s`` + arrays of that length, or rows of
    them, e.g. one per vertex); used for the integrated simulation (paper Fig. 9)."""
    t, items = _series_items(data)
    if t is None or not items:
        return None
    items = items[:6]
    units = data.get("units", {}) if isinstance(data.get("units"), dict) else {}
    labels = data.get("labels") if isinstance(data.get("labels"), list) else None
    h = 1.9 * len(items) + 0.6
    fig, axes = _figure(7.2, h, nrows=len(items), left=0.12, top=1 - 0.45 / h, bottom=0.5 / h, hspace=0.15)
    for ax in axes[1:]:
        ax.sharex(axes[0])
    for ax, (name, rows) in zip(axes, items):
        for i, row in enumerate(rows):
            c, d = VERTEX_STYLES[i % len(VERTEX_STYLES)]
            lab = labels[i] if labels and rows.shape[0] == len(labels) else (None if rows.shape[0] == 1 else f"#{i}")
            ax.plot(t, row, color=c if rows.shape[0] > 1 else "black", linestyle=d, linewidth=1.0, label=lab)
        unit = units.get(name.split(".")[-1], units.get(name, ""))
        ax.set_ylabel(f"{name}" + (f" ({unit})" if unit else ""), fontsize=8)
    if any(rows.shape[0] > 1 for _, rows in items) and labels:
        axes[0].legend(loc="best", ncol=4, fontsize=6.5)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=9)
    return svg(fig, salt)


@_with_rc
def integrated_figure(data: dict) -> str | None:
    """Aircraft-integrated simulation of ``models.simulate.simulation_evidence`` (paper Fig. 9), one
    colour/line style per extreme valve case: (a) normal load factor, (b) DDV deflection and
    load-actuator rotation, (c) demanded and replicated hinge moment.  None for other shapes."""
    cases = data.get("cases")
    if not isinstance(cases, list) or not cases or "time_s" not in data:
        return series_figure(data, "Integrated simulation", "integrated")
    t = _f(data["time_s"])
    units = data.get("units") or {}
    fig, axes = _figure(7.2, 7.6, nrows=3, top=0.95, bottom=0.07, left=0.12, hspace=0.28)
    for ax in axes[1:]:
        ax.sharex(axes[0])
    for i, c in enumerate(cases):
        col, dash = VERTEX_STYLES[i % len(VERTEX_STYLES)]
        lab = c.get("label", f"#{i}")
        if "nz_g" in c:
            axes[0].plot(t, _f(c["nz_g"]), color=col, linestyle=dash, linewidth=1.0, label=lab)
        if "ddv_deflection_deg" in c:
            axes[1].plot(t, _f(c["ddv_deflection_deg"]), color=col, linestyle="-", linewidth=1.0)
        if "load_actuator_deflection_deg" in c:
            axes[1].plot(t, _f(c["load_actuator_deflection_deg"]), color=col, linestyle="--", linewidth=1.0)
        if "moment_replicated_lbf_in" in c:
            axes[2].plot(t, _f(c["moment_replicated_lbf_in"]), color=col, linestyle=dash, linewidth=1.0)
    if "moment_demand_lbf_in" in cases[0]:
        axes[2].plot(t, _f(cases[0]["moment_demand_lbf_in"]), color="black", linewidth=2.2, alpha=0.6,
                     label=f"demanded ({cases[0].get('label', '#0')})")
        axes[2].legend(loc="best", fontsize=7)
    axes[0].set_ylabel(f"n_z ({units.get('nz_g', 'g')})")
    axes[0].set_title("(a) normal load factor")
    axes[0].legend(loc="best", ncol=4, fontsize=6.5)
    axes[1].set_ylabel(f"deflection ({units.get('ddv_deflection_deg', 'deg')})")
    axes[1].set_title("(b) DDV deflection (solid) and load-actuator rotation (dashed)")
    axes[2].set_ylabel(f"hinge moment ({units.get('moment_replicated_lbf_in', 'lbf*in')})")
    axes[2].set_title("(c) hinge moment: demanded (thick grey) and replicated per case")
    axes[2].set_xlabel("time (s)")
    return svg(fig, "integrated")


def _qft_colours(n: int):
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    return [cmap(i / max(n - 1, 1)) for i in range(n)]


@_with_rc
def qft_figure(data: dict) -> str | None:
    """QFT evidence of ``models.qft.qft_evidence`` (paper Fig. 6): top, the plant templates at the
    template frequencies; bottom, the tracking bounds (solid), the 2 dB stability bounds (dashed,
    forbidden band between), the nominal loop L0 with its points at the template frequencies, and the
    M-circle.  Returns None when the data has none of these."""
    tpls = [t for t in data.get("templates") or [] if isinstance(t, dict) and isinstance(t.get("boundary"), dict)]
    if not tpls:
        return None
    fig, (ax1, ax2) = _figure(7.2, 8.4, nrows=2, top=0.96, bottom=0.06, hspace=0.22)
    omegas = [float(t.get("omega_rad_s", 0.0)) for t in tpls]
    colours = dict(zip(omegas, _qft_colours(len(omegas))))
    for t, w in zip(tpls, omegas):
        b = t["boundary"]
        ax1.plot(_f(b.get("phase_deg", [])), _f(b.get("mag_db", [])), color=colours[w], linewidth=1.0,
                 label=f"{w:g} rad/s")
        nom = t.get("nominal") or {}
        if "phase_deg" in nom:
            ax1.plot([nom["phase_deg"]], [nom["mag_db"]], marker="o", markersize=3, color=colours[w])
    ax1.set_xlabel("phase of P(jω) (deg)")
    ax1.set_ylabel("|P(jω)| (dB)")
    ax1.set_title("Plant templates at the template frequencies (dot: nominal plant)")
    ax1.legend(loc="best", fontsize=6, ncol=4, title="ω_T", title_fontsize=6.5)
    for tb in data.get("tracking_bounds") or []:
        w = float(tb.get("omega_rad_s", 0.0))
        ax2.plot(_f(tb["phase_deg"]), _f(tb["bound_db"]), color=colours.get(w, "black"), linewidth=1.2)
    for sb in data.get("stability_bounds") or []:
        w = float(sb.get("omega_rad_s", 0.0))
        for seg in sb.get("segments") or []:
            ph = _f(seg["phase_deg"])
            ax2.plot(ph, _f(seg["upper_db"]), color=colours.get(w, "black"), linestyle="--", linewidth=0.9)
            ax2.plot(ph, _f(seg["lower_db"]), color=colours.get(w, "black"), linestyle="--", linewidth=0.9)
    mc = data.get("m_circle") or {}
    if "phase_deg" in mc:
        ax2.plot(_f(mc["phase_deg"]), _f(mc.get("mag_db", mc.get("magnitude_db", []))), color="black",
                 linestyle=":", linewidth=1.2, label=f"{mc.get('m_db', 2):g} dB M-circle")
    nl = data.get("nominal_loop") or {}
    if "phase_deg" in nl:
        ax2.plot(_f(nl["phase_deg"]), _f(nl["mag_db"]), color="black", linewidth=2.0, label="nominal loop L0")
        at = nl.get("at_template_frequencies") or {}
        for w, ph, mg in zip(at.get("omega_rad_s", []), at.get("phase_deg", []), at.get("mag_db", [])):
            ax2.plot([ph], [mg], marker="s", markersize=4.5, color=colours.get(float(w), "black"),
                     markeredgecolor="black", linestyle="none")
    ax2.set_xlim(-360.0, 0.0)
    ax2.set_ylim(-40.0, 50.0)
    ax2.set_xticks(np.arange(-360, 1, 45))
    ax2.set_xlabel("phase of L0(jω) (deg)")
    ax2.set_ylabel("|L0(jω)| (dB)")
    ax2.set_title("Bounds: tracking (solid), 2 dB stability (dashed); squares: L0 at ω_T (colour as above)")
    if ax2.get_legend_handles_labels()[0]:
        ax2.legend(loc="upper left", fontsize=7)
    return svg(fig, "qft")
