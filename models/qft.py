"""QFT design evidence on the Nichols plane (Nam & Hong 2002, Sec. 3.2, Fig. 6).

The templates live in :mod:`models.qft_templates`, the tracking and stability bounds and the
Nichols margins in :mod:`models.qft_bounds`; this module gathers them (the public QFT API) and
produces the report's evidence, :func:`qft_evidence`.
"""
from __future__ import annotations

import numpy as np

from .qft_bounds import (MCircleCrossing, NicholsMargins, StabilityBound, TrackingBound, m_circle_contour,
                         m_circle_crossings, nichols_margins, nominal_loop_nichols, stability_bound,
                         tracking_bound, tracking_bound_result, tracking_tolerance_db)
from .qft_templates import (BOUND_FREQUENCIES_RAD_S, M_CIRCLE_DB, TEMPLATE_FREQUENCIES_RAD_S, Template,
                            default_phase_grid, template, templates, unwrapped_phase_deg)

__all__ = [
    "TEMPLATE_FREQUENCIES_RAD_S", "BOUND_FREQUENCIES_RAD_S", "M_CIRCLE_DB",
    "Template", "TrackingBound", "StabilityBound", "MCircleCrossing", "NicholsMargins",
    "template", "templates", "tracking_bound", "tracking_bound_result", "stability_bound",
    "tracking_tolerance_db", "m_circle_crossings", "m_circle_contour", "nominal_loop_nichols",
    "unwrapped_phase_deg", "nichols_margins", "qft_evidence", "default_phase_grid",
]


def _runs(mask):
    """Index ranges [a, b) of the True runs of a boolean array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(int))
    return list(zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]))


def qft_evidence(rig, *, phase_step_deg: float = 2.5, m_db: float = M_CIRCLE_DB, template_list=None) -> dict:
    """Nichols-chart evidence (paper Fig. 6), JSON-serialisable and NaN-free.

    Keys: ``templates`` (per omega_T: boundary polyline, nominal point, tolerance achieved),
    ``tracking_bounds`` (per omega_B: phase grid, bound dB, clipped flags, delta), ``stability_bounds``
    (per omega_T: forbidden-band segments as closed-able polylines), ``nominal_loop`` (L0 over a
    dense frequency grid and at omega_T), ``m_circle`` (the M-dB contour around -180 deg), and
    ``margins`` (the design check's per-frequency distances).
    """
    phases = default_phase_grid(phase_step_deg)
    tpls = template_list if template_list is not None else templates(rig)
    out_t, out_tr, out_st = [], [], []
    for tpl in tpls:
        out_t.append({
            "omega_rad_s": tpl.omega_rad_s,
            # simplified (RDP, within 0.2 of the tolerance): the same curve at a fraction of the points
            "boundary": {"phase_deg": tpl.boundary[tpl.bound_index, 0].tolist(),
                         "mag_db": tpl.boundary[tpl.bound_index, 1].tolist()},
            "nominal": {"phase_deg": float(tpl.nominal[0]), "mag_db": float(tpl.nominal[1])},
            "tolerance": {"requested_db": tpl.tol_db, "requested_deg": tpl.tol_deg,
                          "achieved_db": tpl.achieved_db, "achieved_deg": tpl.achieved_deg,
                          "converged": tpl.converged, "level": tpl.level},
        })
        if any(np.isclose(tpl.omega_rad_s, wb) for wb in BOUND_FREQUENCIES_RAD_S):
            tb = tracking_bound_result(rig, tpl.omega_rad_s, phases, template=tpl)
            out_tr.append({"omega_rad_s": tpl.omega_rad_s, "phase_deg": phases.tolist(),
                           "bound_db": tb.bound_db.tolist(), "clipped_below": tb.clipped_below.tolist(),
                           "delta_db": tb.delta_db, "floor_db": tb.gain_range_db[0]})
        sb = stability_bound(rig, tpl.omega_rad_s, phases, m_db=m_db, template=tpl)
        segs = [{"phase_deg": phases[a:b].tolist(), "lower_db": sb.lower_db[a:b].tolist(),
                 "upper_db": sb.upper_db[a:b].tolist()} for a, b in _runs(sb.forbidden)]
        out_st.append({"omega_rad_s": tpl.omega_rad_s, "any_forbidden": bool(np.any(sb.forbidden)),
                       "segments": segs})
    wd = np.geomspace(1.0, 1e4, 400)
    L0 = nominal_loop_nichols(rig, wd)
    Lt = nominal_loop_nichols(rig, [t.omega_rad_s for t in tpls])
    mg = nichols_margins(rig, template_list=tpls, m_db=m_db)
    return {
        "nominal_sample": [float(x) for x in rig.nominal()],
        "phase_grid_deg": {"start": float(phases[0]), "stop": float(phases[-1]), "step": float(phase_step_deg)},
        "templates": out_t,
        "tracking_bounds": out_tr,
        "stability_bounds": out_st,
        "nominal_loop": {"omega_rad_s": wd.tolist(), "phase_deg": L0["phase_deg"].tolist(),
                         "mag_db": L0["mag_db"].tolist(),
                         "at_template_frequencies": {"omega_rad_s": Lt["omega_rad_s"].tolist(),
                                                     "phase_deg": Lt["phase_deg"].tolist(),
                                                     "mag_db": Lt["mag_db"].tolist()}},
        "m_circle": m_circle_contour(m_db),
        "margins": {
            "tracking_db": {str(k): v for k, v in mg.tracking_margin_db.items()},
            "stability_db": {str(k): v for k, v in mg.stability_margin_db.items()},
            "worst_db": mg.worst_margin_db, "worst_omega_rad_s": mg.worst_omega_rad_s,
            "worst_kind": mg.worst_kind,
        },
    }
