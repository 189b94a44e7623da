"""QFT design check: the nominal loop against its Nichols-chart bounds (Nam & Hong 2002, Sec. 3.2, Fig. 6)."""
from __future__ import annotations

import dataclasses

import numpy as np

from dlsq.models import qft
from dlsq.models.load_actuator import plant_freqresp
from dlsq.models.servo_valve import as_samples
from dlsq.verification.checks.poles import instability_reasons, rightmost_closed_loop_pole
from dlsq.verification.registry import Domain, Metric, Option, register

__all__ = ["qft_nominal_design", "design_templates", "renominal"]

def design_templates(rig, tol_db: float, tol_deg: float) -> tuple:
    """Templates at every omega_T for the rig's box (memoised in ``models.qft.templates``)."""
    return qft.templates(rig, tol_db=float(tol_db), tol_deg=float(tol_deg))


def renominal(tpl: qft.Template, rig, sample) -> qft.Template:
    """The same template with another nominal plant: phase unwrapped relative to the old nominal."""
    x = as_samples(sample)[:1]
    p = complex(plant_freqresp(rig.actuator, x, [tpl.omega_rad_s])[0, 0])
    ph = tpl.nominal[0] + float(np.degrees(np.angle(p / tpl.nominal_response)))
    return dataclasses.replace(tpl, nominal=np.array([ph, 20.0 * np.log10(abs(p))]),
                               nominal_sample=x[0].copy(), nominal_response=p)


def _key(kind: str, w: float) -> str:
    return f"{kind}_margin_db_at_{w:g}_rad_s"


@register("qft_nominal_design", unit="dB", targets=("nominal_loop",), kind="design", figures=("qft",),
          certifier="qft_nominal_design", options={
    "m_db": Option(float, qft.M_CIRCLE_DB, "M-circle level of the stability bounds, dB", domain=Domain(gt=0)),
    "tol_db": Option(float, 0.01, "template boundary convergence tolerance, dB", domain=Domain(gt=0)),
    "tol_deg": Option(float, 0.05, "template boundary convergence tolerance, deg", domain=Domain(gt=0)),
})
def qft_nominal_design(rig, samples, *, target, options) -> Metric:
    """Worst signed distance (dB) of the nominal loop above its tracking bounds and outside its stability bounds.

    Definition (Sec. 3.2, Fig. 6): each sample is taken as the nominal plant P0 and L0 = G P0.
    Templates of the whole uncertainty box at the 14 template frequencies omega_T are computed
    (``models.qft.template``, boundary converged to ``tol_db`` / ``tol_deg``).  At the first seven
    (omega_B) the tracking bound B_T is the lowest |L0| (dB) at the nominal phase such that the
    spread of 20log|L/(1+L)| over the template is <= delta = 20log|T_U| - 20log|T_L| (Eq. 9) for it
    and every larger |L0|; margin = |L0|dB - B_T.  At every omega_T the stability bound is the band
    [lo, hi] of |L0| for which a template point enters |L/(1+L)| > m_db (the 2 dB M-circle);
    margin = distance of |L0|dB outside the band (negative inside it); a phase with no forbidden
    band contributes nothing.  Value: the minimum margin; ``at_rad_s`` its frequency.
    Invalid: the nominal closed loop is unstable (QFT bounds presuppose a stable nominal loop).
    Extra: per-frequency margins ``tracking_margin_db_at_<w>_rad_s`` and
    ``stability_margin_db_at_<w>_rad_s`` with ``stability_band_at_<w>_rad_s`` (False: no forbidden
    band at that omega, the margin entry is then a placeholder 0.0 and was not used),
    ``worst_kind`` ("tracking" or "stability").
    """
    x = as_samples(samples)
    tpls = design_templates(rig, float(options["tol_db"]), float(options["tol_deg"]))
    pole = rightmost_closed_loop_pole(rig, x)
    reasons = list(instability_reasons(pole))
    n = x.shape[0]
    values = np.empty(n)
    at = np.empty(n)
    kinds = []
    extra: dict = {}
    for i in range(n):
        tl = [renominal(t, rig, x[i]) for t in tpls]
        m = _margins(rig, tl, x[i], float(options["m_db"]))
        values[i], at[i] = m.worst_margin_db, m.worst_omega_rad_s
        kinds.append(m.worst_kind)
        for w, v in m.tracking_margin_db.items():
            extra.setdefault(_key("tracking", w), np.full(n, 0.0))[i] = v
        for w, v in m.stability_margin_db.items():
            extra.setdefault(_key("stability", w), np.full(n, 0.0))[i] = v
            # which samples have a forbidden band at w (the margin array is 0.0 where they do not)
            extra.setdefault(f"stability_band_at_{w:g}_rad_s", np.zeros(n, dtype=bool))[i] = True
    extra["worst_kind"] = np.array(kinds)
    valid = pole.real < 0
    return Metric(values, valid, tuple(reasons), at, extra)


def _margins(rig, tl, sample, m_db):
    """``models.qft.nichols_margins`` with the nominal taken from ``sample`` instead of rig.nominal()."""
    box = rig.box
    one = dataclasses.replace(box, low=tuple(float(v) for v in sample), high=tuple(float(v) for v in sample))
    # a rig whose nominal() is exactly ``sample`` (a one-point box), used only for L0 = G P0
    rig0 = dataclasses.replace(rig, box=one)
    m = qft.nichols_margins(rig0, template_list=tl, m_db=m_db)
    return m
