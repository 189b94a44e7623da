"""The box partition of a certificate (``verification.certify``) as an inline SVG figure.

Each cell of the final branch-and-bound partition is drawn as a rectangle in two projections of
the valve box: natural frequency (Hz) against damping, and natural frequency against flow gain.
Cells are read from ``Outcome.certificate_partition`` (internal units: K_qi, w_n in rad/s, zeta);
the plot computes nothing that decides a verdict.  Written with :mod:`reports.svg_axes` (cells
whose projections coincide are drawn once: a few thousand cells stay a small vector path).
"""
from __future__ import annotations

import math

import numpy as np

from dlsq.reports.svg_axes import Figure

__all__ = ["partition_figure"]


def partition_figure(rid: str, cells, worst=None) -> str:
    """Rectangles of the partition cells; ``worst`` (K_qi, w_n, zeta) marks the attained end."""
    c = np.asarray(cells, dtype=float).reshape(-1, 3, 2)
    c[:, 1, :] /= 2.0 * math.pi                       # w_n in Hz
    fig = Figure(7.2, 3.0, f"partition-{rid}")
    axes = fig.subplots(1, 2, top=0.86, bottom=0.16, left=0.08)
    for ax, (ix, iy, label) in zip(axes, ((1, 2, "damping ζ"), (1, 0, "flow gain K_qi (in^3/s/mA)"))):
        ax.rects(c[:, ix, 0], c[:, ix, 1], c[:, iy, 0], c[:, iy, 1], edgecolor="#1f77b4", lw=0.5)
        ax.set_xlim(c[:, ix, 0].min(), c[:, ix, 1].max())
        ax.set_ylim(c[:, iy, 0].min(), c[:, iy, 1].max())
        if worst is not None:
            w = np.asarray(worst, dtype=float)
            ax.plot([w[ix] / (2 * math.pi) if ix == 1 else w[ix]], [w[iy]], marker="*", ms=11, color="#d62728",
                    mec="#000000", line=False, label="attained worst value")
            ax.legend(loc="upper right", fontsize=6.5)
        ax.set_xlabel("natural frequency ω_n (Hz)")
        ax.set_ylabel(label)
        ax.grid = False
    fig.suptitle(f"{rid}: parameter cells of the certificate's final partition ({len(c)} cells, projections)",
                 fontsize=9)
    return fig.svg()
