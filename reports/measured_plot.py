"""The Fig. 5-style figure of a measured-data requirement: measured response against the model's
envelope over the whole valve box, with the coherence (inline SVG written with
:mod:`reports.svg_axes`, conventions as :mod:`reports.plots`)."""
from __future__ import annotations

import numpy as np

from .plots import _f
from .svg_axes import Figure

__all__ = ["measured_figure"]


def measured_figure(rid: str, data: dict) -> str:
    """Magnitude (dB) and phase (deg) of the measurement and the envelope; coherence below."""
    f = _f(data["frequency_hz"])
    used = np.asarray(data["used"], dtype=bool)
    coh = data.get("coherence")
    rows = 3 if coh is not None else 2
    fig = Figure(7.2, 2.0 * rows + 0.4, f"measured-{rid}")
    # at least 0.45 in below the last axes: its tick labels and the x label
    axes = fig.subplots(rows, left=0.1, top=0.93, bottom=max(0.08, 0.45 / (2.0 * rows + 0.4)), hspace=0.35)
    lo, hi = float(data["band_hz"][0]), float(data["band_hz"][1])
    panels = (("magnitude_db", "envelope_db_min", "envelope_db_max", f"|H| (dB re 1 {data.get('unit', '')})"),
              ("phase_deg", "envelope_phase_min", "envelope_phase_max", "phase (deg)"))
    for ax, (meas, emin, emax, label) in zip(axes, panels):
        ax.set_xscale("log")
        ax.fill_between(f, _f(data[emin]), _f(data[emax]), color="#bbbbbb", alpha=0.6, hatch="//",
                        edgecolor="#777777", label="model envelope (whole box)")
        m = _f(data[meas])
        ax.plot(f, m, color="#1f77b4", lw=0.6, alpha=0.5, label="measured (all bins)")
        ax.plot(f[used], m[used], line=False, marker=".", ms=3, color="#1f77b4", label="measured (bins judged)")
        key = "magnitude_db" if meas == "magnitude_db" else "phase_deg"
        for (label_case, case), style in zip((data.get("extreme_cases") or {}).items(), ("--", "-.")):
            ax.plot(f, _f(case[key]), color="#d62728", dash=style, lw=1.0, label=f"extreme case {label_case}")
        ax.set_ylabel(label)
        for edge in (lo, hi):
            ax.axvline(edge, color="#000000", dash=":", lw=1.0)
    axes[0].legend(loc="best")
    if coh is not None:
        ax = axes[2]
        ax.set_xscale("log")
        ax.plot(f, _f(coh), color="#2ca02c", lw=1.0, label="coherence")
        ax.axhline(float(data["coherence_min"]), color="#000000", dash="--", lw=1.0,
                   label=f"threshold {float(data['coherence_min']):g}")
        ax.set_ylim(0.0, 1.05)
        ax.set_ylabel("coherence")
        ax.legend(loc="lower left")
        for edge in (lo, hi):
            ax.axvline(edge, color="#000000", dash=":", lw=1.0)
    axes[-1].set_xlabel("frequency (Hz)")
    fig.suptitle(f"{rid}: measured {data.get('target', '')} against the model envelope "
                 f"({data.get('file', '')})", fontsize=9)
    return fig.svg()
