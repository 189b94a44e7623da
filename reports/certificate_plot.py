"""The box partition of a certificate (``verification.certify``) as an inline SVG figure.

Each cell of the final branch-and-bound partition is drawn as a rectangle in two projections of
the valve box: natural frequency (Hz) against damping, and natural frequency against flow gain.
Cells are read from ``Outcome.certificate_partition`` (internal units: K_qi, w_n in rad/s, zeta);
the plot computes nothing that decides a verdict.
"""
from __future__ import annotations

import math

import numpy as np

from dlsq.reports.plots import _figure, _with_rc, svg

__all__ = ["partition_figure"]


@_with_rc
def partition_figure(rid: str, cells, worst=None) -> str:
    """Rectangles of the partition cells; ``worst`` (K_qi, w_n, zeta) marks the attained end."""
    from matplotlib.collections import PolyCollection

    c = np.asarray(cells, dtype=float).reshape(-1, 3, 2)
    c[:, 1, :] /= 2.0 * math.pi                       # w_n in Hz
    fig, axes = _figure(7.2, 3.0, ncols=2, top=0.86, bottom=0.16, left=0.08)
    for ax, (ix, iy, label) in zip(axes, ((1, 2, "damping ζ"), (1, 0, "flow gain K_qi (in^3/s/mA)"))):
        x0, x1, y0, y1 = c[:, ix, 0], c[:, ix, 1], c[:, iy, 0], c[:, iy, 1]
        polys = np.stack([np.stack([x0, y0], 1), np.stack([x1, y0], 1), np.stack([x1, y1], 1),
                          np.stack([x0, y1], 1)], axis=1)
        # one collection per panel, rasterized: thousands of cells as vector paths cost seconds
        ax.add_collection(PolyCollection(polys, facecolors="none", edgecolors="#1f77b4", linewidths=0.5,
                                         rasterized=True))
        ax.set_xlim(c[:, ix, 0].min(), c[:, ix, 1].max())
        ax.set_ylim(c[:, iy, 0].min(), c[:, iy, 1].max())
        if worst is not None:
            w = np.asarray(worst, dtype=float)
            ax.plot([w[ix] / (2 * math.pi) if ix == 1 else w[ix]], [w[iy]], marker="*", markersize=11,
                    color="#d62728", markeredgecolor="black", linestyle="none", label="attained worst value")
            ax.legend(loc="upper right", fontsize=6.5)   # "best" scans every cell: seconds
        ax.set_xlabel("natural frequency ω_n (Hz)")
        ax.set_ylabel(label)
        ax.grid(False)
    fig.suptitle(f"{rid}: parameter cells of the certificate's final partition ({len(c)} cells, projections)",
                 fontsize=9)
    return svg(fig, f"partition-{rid}")
