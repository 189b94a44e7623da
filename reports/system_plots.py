"""Figures of the integrated simulation (paper Fig. 9) and of the QFT design (Sec. 3.2), and the
generic time-history figure: inline SVG as :mod:`reports.plots` (same conventions, deterministic
output); drawn from the record's evidence, computing nothing that decides a verdict."""
from __future__ import annotations

import numpy as np

from .plots import VERTEX_STYLES, _f, _first, _limit_label
from .svg_axes import Figure
from .svg_draw import TAB20

__all__ = ["series_figure", "integrated_figure", "qft_figure"]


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
    fig = Figure(7.2, h, salt)
    axes = fig.subplots(len(items), left=0.12, top=1 - 0.45 / h, bottom=0.5 / h, hspace=0.15)
    for ax in axes[1:]:
        ax.sharex_with = axes[0]
    for ax, (name, rows) in zip(axes, items):
        for i, row in enumerate(rows):
            c, d = VERTEX_STYLES[i % len(VERTEX_STYLES)]
            lab = labels[i] if labels and rows.shape[0] == len(labels) else (None if rows.shape[0] == 1 else f"#{i}")
            ax.plot(t, row, color=c if rows.shape[0] > 1 else "#000000", dash=d, lw=1.0, label=lab)
        unit = units.get(name.split(".")[-1], units.get(name, ""))
        ax.set_ylabel(f"{name}" + (f" ({unit})" if unit else ""), fontsize=8)
    if any(rows.shape[0] > 1 for _, rows in items) and labels:
        axes[0].legend(loc="best", ncol=4, fontsize=6.5)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=9)
    return fig.svg()


def integrated_figure(data: dict, limits: dict | None = None) -> str | None:
    """Aircraft-integrated simulation of ``models.simulate.simulation_evidence`` (paper Fig. 9), one
    colour/line style per extreme valve case: (a) normal load factor with the n_z settling band and
    time limit, (b) DDV deflection and load-actuator rotation, (c) demanded and replicated hinge
    moment with the peak-error tolerance around the demand.  None for other shapes."""
    cases = data.get("cases")
    if not isinstance(cases, list) or not cases or "time_s" not in data:
        return series_figure(data, "Integrated simulation", "integrated")
    t = _f(data["time_s"])
    units = data.get("units") or {}
    fig = Figure(7.2, 7.6, "integrated")
    axes = fig.subplots(3, top=0.95, bottom=0.07, left=0.12, hspace=0.28)
    for ax in axes[1:]:
        ax.sharex_with = axes[0]
    for i, c in enumerate(cases):
        col, dash = VERTEX_STYLES[i % len(VERTEX_STYLES)]
        lab = c.get("label", f"#{i}")
        if "nz_g" in c:
            axes[0].plot(t, _f(c["nz_g"]), color=col, dash=dash, lw=1.0, label=lab)
        if "ddv_deflection_deg" in c:
            axes[1].plot(t, _f(c["ddv_deflection_deg"]), color=col, dash="-", lw=1.0)
        if "load_actuator_deflection_deg" in c:
            axes[1].plot(t, _f(c["load_actuator_deflection_deg"]), color=col, dash="--", lw=1.0)
        if "moment_replicated_lbf_in" in c:
            axes[2].plot(t, _f(c["moment_replicated_lbf_in"]), color=col, dash=dash, lw=1.0)
    _simulation_limits(axes, t, cases, data, limits)
    if "moment_demand_lbf_in" in cases[0]:
        axes[2].plot(t, _f(cases[0]["moment_demand_lbf_in"]), color="#000000", lw=2.2, alpha=0.6,
                     label=f"demanded ({cases[0].get('label', '#0')})")
    if axes[2].has_entries():
        axes[2].legend(loc="lower right", fontsize=7)
    axes[0].set_ylabel(f"n_z ({units.get('nz_g', 'g')})")
    axes[0].set_title("(a) normal load factor")
    axes[0].legend(loc="best", ncol=4, fontsize=6.5)
    axes[1].set_ylabel(f"deflection ({units.get('ddv_deflection_deg', 'deg')})")
    axes[1].set_title("(b) DDV deflection (solid) and load-actuator rotation (dashed)")
    axes[2].set_ylabel(f"hinge moment ({units.get('moment_replicated_lbf_in', 'lbf*in')})")
    axes[2].set_title("(c) hinge moment: demanded (thick grey) and replicated per case")
    axes[2].set_xlabel("time (s)")
    return fig.svg()


def _simulation_limits(axes, t, cases, data: dict, limits: dict | None) -> None:
    """The limits of the integrated-simulation requirements that are lines on these axes: the n_z
    settling band and time (nz_command_settling), the peak replication error as a band around the
    demanded moment (hinge_moment_peak_error: |F R_H - M_h| <= limit % of max |M_h|)."""
    st = _first(limits, "nz_command_settling")
    if st is not None:
        o = st.get("options") or {}
        cmd = float(o.get("command_g", data.get("command_g", 1.0)))
        band = float(o.get("band_pct", 5.0)) / 100.0 * abs(cmd)
        other = o.get("variant") not in (None, data.get("variant"))
        note = f" ({o['variant']} variant judged)" if other else ""
        axes[0].axhspan(cmd - band, cmd + band, color="#2e7d32", alpha=0.12,
                        label=f"{st['id']}: ±{o.get('band_pct', 5.0):g} % band{note}")
        if st.get("value") is not None:
            axes[0].axvline(float(st["value"]), color="#2e7d32", dash="-.", lw=1.4,
                            label=_limit_label(st, "settling time"))
    pk = _first(limits, "hinge_moment_peak_error")
    if pk is not None and pk.get("value") is not None and "moment_demand_lbf_in" in cases[0]:
        dem = _f(cases[0]["moment_demand_lbf_in"])
        tol = float(pk["value"]) / 100.0 * float(np.nanmax(np.abs(dem)))
        axes[2].fill_between(t, dem - tol, dem + tol, color="#b71c1c", alpha=0.12,
                             label=f"{pk['id']}: ±{float(pk['value']):g} % of the peak demand "
                                   f"({cases[0].get('label', '#0')})")


def _qft_colours(n: int):
    """``n`` colours a reader can tell apart (tab20's pairs interleaved: dark tones first); each
    bound is also labelled with its frequency on the plot."""
    order = list(range(0, 20, 2)) + list(range(1, 20, 2))
    return [TAB20[order[i % 20]] for i in range(n)]


def qft_figure(data: dict) -> str | None:
    """QFT evidence of ``models.qft.qft_evidence`` (paper Fig. 6): top, the plant templates at the
    template frequencies; bottom, the tracking bounds (solid), the 2 dB stability bounds (dashed,
    forbidden band between), the nominal loop L0 with its points at the template frequencies, and the
    M-circle.  Returns None when the data has none of these."""
    tpls = [t for t in data.get("templates") or [] if isinstance(t, dict) and isinstance(t.get("boundary"), dict)]
    if not tpls:
        return None
    fig = Figure(7.2, 8.4, "qft")
    ax1, ax2 = fig.subplots(2, top=0.96, bottom=0.06, hspace=0.22, right=0.93)
    omegas = [float(t.get("omega_rad_s", 0.0)) for t in tpls]
    colours = dict(zip(omegas, _qft_colours(len(omegas))))
    for t, w in zip(tpls, omegas):
        b = t["boundary"]
        ax1.plot(_f(b.get("phase_deg", [])), _f(b.get("mag_db", [])), color=colours[w], lw=1.0,
                 label=f"{w:g} rad/s")
        nom = t.get("nominal") or {}
        if "phase_deg" in nom:
            ax1.plot([nom["phase_deg"]], [nom["mag_db"]], marker="o", ms=3, color=colours[w], line=False)
    ax1.set_xlabel("phase of P(jω) (deg)")
    ax1.set_ylabel("|P(jω)| (dB)")
    ax1.set_title("Plant templates at the template frequencies (dot: nominal plant)")
    ax1.legend(loc="best", fontsize=6, ncol=4, title="ω_T", title_fontsize=6.5)
    edge = []
    for tb in data.get("tracking_bounds") or []:
        w = float(tb.get("omega_rad_s", 0.0))
        ph, bd = _f(tb["phase_deg"]), _f(tb["bound_db"])
        ax2.plot(ph, bd, color=colours.get(w, "#000000"), lw=1.2)
        ok = np.isfinite(ph) & np.isfinite(bd) & (ph >= -360.0) & (ph <= 0.0) & (bd >= -40.0) & (bd <= 50.0)
        if ok.any():                   # where the bound leaves the chart on the right
            i = int(np.flatnonzero(ok)[np.argmax(ph[ok])])
            edge.append((float(bd[i]), w))
    # direct labels at the right edge, pushed apart so that none overlaps its neighbour
    y_prev = -np.inf
    for y, w in sorted(edge):
        y_prev = max(y, y_prev + 2.8)
        ax2.text(0.0, y_prev, f"{w:g}", dx=3, fontsize=6, color=colours.get(w, "#000000"), ha="left", va="center")
    if edge:
        ax2.text(0.0, 50.0, "ω_T, rad/s", dx=3, dy=2, fontsize=6, ha="left", va="bottom")
    for sb in data.get("stability_bounds") or []:
        w = float(sb.get("omega_rad_s", 0.0))
        for seg in sb.get("segments") or []:
            ph = _f(seg["phase_deg"])
            ax2.plot(ph, _f(seg["upper_db"]), color=colours.get(w, "#000000"), dash="--", lw=0.9)
            ax2.plot(ph, _f(seg["lower_db"]), color=colours.get(w, "#000000"), dash="--", lw=0.9)
    mc = data.get("m_circle") or {}
    if "phase_deg" in mc:
        ax2.plot(_f(mc["phase_deg"]), _f(mc.get("mag_db", mc.get("magnitude_db", []))), color="#000000",
                 dash=":", lw=1.2, label=f"{mc.get('m_db', 2):g} dB M-circle")
    nl = data.get("nominal_loop") or {}
    if "phase_deg" in nl:
        ax2.plot(_f(nl["phase_deg"]), _f(nl["mag_db"]), color="#000000", lw=2.0, label="nominal loop L0")
        at = nl.get("at_template_frequencies") or {}
        for w, ph, mg in zip(at.get("omega_rad_s", []), at.get("phase_deg", []), at.get("mag_db", [])):
            ax2.plot([ph], [mg], marker="s", ms=4.5, color=colours.get(float(w), "#000000"), mec="#000000",
                     line=False)
    ax2.set_xlim(-360.0, 0.0)
    ax2.set_ylim(-40.0, 50.0)
    ax2.set_xticks(np.arange(-360, 1, 45))
    ax2.set_xlabel("phase of L0(jω) (deg)")
    ax2.set_ylabel("|L0(jω)| (dB)")
    ax2.set_title("Bounds: tracking (solid), 2 dB stability (dashed); squares: L0 at ω_T (colour as above)")
    if ax2.has_entries():
        ax2.legend(loc="upper left", fontsize=7)
    return fig.svg()
