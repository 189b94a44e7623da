"""Calibration evidence: the paper's claims about its own design as named, scaled residuals.

Nam & Hong (2002) give no number for the load-actuator hydraulics and mechanics (docs/calibration.md).
This module evaluates, for a whole *population* of candidate parameter sets at once (vectorised,
no per-candidate Python loop in the frequency domain), the quantities behind every claim the
paper makes about its design, and turns each into a residual with its sentence as source and a
stated scale (``RESIDUALS``).  ``verification.calibration.fit`` searches the parameters.

Plant (models/load_actuator.py), candidate k, valve sample v:

    P_kv(s) = K_sv,k * K_qi,v / ((s/w_n,v)^2 + 2 zeta_v s/w_n,v + 1) * F/Q_L,k(s)
    F/Q_L   = A K_RL Z / (A^2 s (Z + K_RL) + K_RL Z (C_t s + C_l)),  Z = M_L s^2 + c s + K_EFF

Every metric of a closed loop -- overshoot, settling time, rightmost pole, steady-state error,
bandwidth -- is the metric kernel's (``verification.metrics.evaluate``), the same definition the
checks qualify against: the calibration fits exactly what the qualification measures.  The
tracking-bound margins (i), the envelope excursions by frequency band (ii) and the M-circle at
the template frequencies (iii) are the paper's own claims at its own frequencies, evaluated there.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlsq.models.qft import tracking_bound
from dlsq.models.servo_valve import valve_freqresp
from dlsq.models.tf import polyadd_batch, polymul_batch
from dlsq.verification.metrics import evaluate as metric

__all__ = ["TRACKING_FREQS", "TEMPLATE_FREQS", "PARAMS", "Candidates", "BoundTable", "evaluate",
           "residuals", "RESIDUALS", "cost", "loop_metrics", "SETTLE_BAND_PERCENT"]

#: Sec. 3.2: tracking-bound frequencies omega_B and template frequencies omega_T (rad/s).
TRACKING_FREQS = (10.0, 17.5, 30.8, 54.1, 95.1, 293.2, 514.8)
TEMPLATE_FREQS = (10.0, 17.5, 30.8, 54.1, 95.1, 293.2, 514.8, 904.0, 1198.0, 1587.4, 2103.5, 2787.5,
                  3693.8, 4894.7)
#: Load-actuator fields a candidate may set (LoadActuator attribute names).
PARAMS = ("amplifier_gain", "surface_mass", "surface_damping", "total_volume", "bulk_modulus",
          "flow_pressure_coefficient", "internal_leakage", "backup_stiffness", "piston_area")

SETTLE_BAND_PERCENT = 2.0   # DLS-TIM-002: settling to within 2 % of the final value


@dataclass(frozen=True)
class Candidates:
    """Column arrays (n,) of load-actuator values, internal units, one entry per candidate."""

    values: dict

    @classmethod
    def from_rig(cls, rig, n: int = 1, **changes):
        act = rig.actuator
        base = {k: np.full(n, float(getattr(act, k))) for k in PARAMS}
        for k, v in changes.items():
            base[k] = np.broadcast_to(np.asarray(v, float), (n,)).copy()
        return cls(base)

    def __len__(self):
        return len(self.values["amplifier_gain"])


def _fq(rig, cand: Candidates, s):
    """F/Q_L(s) for every candidate (n, m) at complex s (m,), and the cubic coefficient arrays."""
    act, v = rig.actuator, cand.values
    a, krl = v["piston_area"][:, None], act.rod_stiffness
    keff = 1.0 / (1.0 / v["backup_stiffness"] + 1.0 / (act.chamber_stiffness_1 + act.chamber_stiffness_2)
                  + 1.0 / act.ddv_rod_stiffness)[:, None]
    ct = (v["total_volume"] / (4.0 * v["bulk_modulus"]))[:, None]
    cl = (v["flow_pressure_coefficient"] + v["internal_leakage"] + 0.5 * act.external_leakage)[:, None]
    m, c = v["surface_mass"][:, None], v["surface_damping"][:, None]
    z = m * s**2 + c * s + keff
    fq = a * krl * z / (a**2 * s * (z + krl) + krl * z * (ct * s + cl))
    zc = np.concatenate([m, c, keff], axis=1)                                  # (n, 3)
    num = a * krl * zc
    den = a**2 * np.concatenate([m, c, keff + krl, np.zeros_like(m)], axis=1)
    den = den + krl * np.concatenate([zc * ct, np.zeros_like(m)], axis=1) \
        + krl * np.concatenate([np.zeros_like(m), zc * cl], axis=1)
    return fq, num, den


def _open_loop(rig, cand, samples):
    """L = G P coefficient batches (num, den), (n*ns, .) candidate-major, descending powers of s."""
    _, fnum, fden = _fq(rig, cand, np.zeros(1))
    n, ns = len(cand), samples.shape[0]
    kq, wn, z = samples[:, 0], samples[:, 1], samples[:, 2]
    vnum = (kq * wn**2)[:, None]
    vden = np.stack([np.ones_like(wn), 2 * z * wn, wn**2], axis=1)
    ksv = cand.values["amplifier_gain"][:, None]
    pnum = polymul_batch(np.repeat(ksv * fnum, ns, 0), np.tile(vnum, (n, 1)))
    pden = polymul_batch(np.repeat(fden, ns, 0), np.tile(vden, (n, 1)))
    return polymul_batch(pnum, rig.controller.num_array), polymul_batch(pden, rig.controller.den_array)


def _closed_loop(rig, cand, samples):
    """T = F L/(1+L) coefficient batches (num, den) and the characteristic polynomial den L + num L."""
    lnum, lden = _open_loop(rig, cand, samples)
    char = polyadd_batch(lden, lnum)
    pf = rig.prefilter
    tnum = polymul_batch(lnum, pf.num_array) if pf is not None else lnum
    tden = polymul_batch(char, pf.den_array) if pf is not None else char
    return tnum, tden, char


def loop_metrics(rig, cand, samples, names) -> dict:
    """The kernel's metrics ``names`` of every candidate x sample loop, (n*ns,) each; NaN where a
    metric is invalid (an unstable loop), except ``stability`` (its value is the rightmost pole)."""
    lnum, lden = _open_loop(rig, cand, samples)
    pf = rig.prefilter
    pre = (pf.num_array, pf.den_array) if pf is not None else None
    out = {}
    for name in names:
        kw = {"band_percent": SETTLE_BAND_PERCENT} if name == "settling_time" else {}
        r = metric(name, open_loop=(lnum, lden), prefilter=pre, **kw)
        out[name] = r.value if name == "stability" else np.where(r.valid, r.value, np.nan)
    return out


_BOUND_CACHE: dict = {}


@dataclass(frozen=True)
class BoundTable:
    """Tracking bounds B(omega_B, phase) on a phase grid (dB), one row per omega_B.

    The bound depends only on the template P_i/P_0, i.e. on Eq. 7 alone (the actuator factor F/Q_L
    and K_sv cancel), so it is computed once with ``models.qft.tracking_bound`` and interpolated."""

    phases_deg: np.ndarray
    bound_db: np.ndarray

    @classmethod
    def build(cls, rig, step_deg: float = 1.0):
        """Bounds of ``rig`` (its Eq. 7 box and T_L/T_U) every ``step_deg``; cached per box and bounds."""
        key = (rig.box.low_array.tobytes(), rig.box.high_array.tobytes(), rig.lower_bound.num_array.tobytes(),
               rig.lower_bound.den_array.tobytes(), rig.upper_bound.num_array.tobytes(),
               rig.upper_bound.den_array.tobytes(), rig.nominal_kind, float(step_deg))
        if key not in _BOUND_CACHE:
            ph = np.arange(-360.0, 0.0 + 0.5 * step_deg, step_deg)
            _BOUND_CACHE[key] = cls(ph, np.array([tracking_bound(rig, w, ph) for w in TRACKING_FREQS]))
        return _BOUND_CACHE[key]

    def at(self, k: int, phase_deg):
        ph = np.mod(np.asarray(phase_deg, float), -360.0)
        ph = np.where(ph > 0, ph - 360.0, ph)
        return np.interp(ph, self.phases_deg, self.bound_db[k])


def _db(x):
    return 20.0 * np.log10(np.abs(x))


W_ENV = 2 * np.pi * np.geomspace(0.1, 800.0, 700)      # rad/s: tracking-envelope grid (0.1-800 Hz)


def _box_grid(box, n=5):
    g = np.linspace(0.0, 1.0, n)
    return box.from_unit_cube(np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3))


def evaluate(rig, lead, cand: Candidates, bounds: BoundTable) -> dict:
    """Every evidence quantity, arrays (n,) over the candidates.  ``rig``: QFT G with F (nominal min);
    ``lead``: K without F (nominal mid); both with the same Eq. 7 box and tracking bounds."""
    n = len(cand)
    ksv = cand.values["amplifier_gain"][:, None, None]
    verts = rig.box.vertices()
    out = {}
    # (i) nominal loop vs the seven tracking bounds
    wb = np.array(TRACKING_FREQS)
    fq, _, _ = _fq(rig, cand, 1j * wb)
    l0 = ksv[:, 0] * valve_freqresp(rig.nominal(), wb) * fq * rig.controller.freqresp(wb)[None, :]
    ph = np.degrees(np.unwrap(np.angle(l0), axis=1))
    margin = np.stack([_db(l0[:, k]) - bounds.at(k, ph[:, k]) for k in range(wb.size)], axis=1)
    out["i_margin_db"] = margin                                       # (n, 7): > 0 above the bound
    # (ii) extreme closed loops vs T_L/T_U
    fq, _, _ = _fq(rig, cand, 1j * W_ENV)
    lv = ksv * valve_freqresp(verts, W_ENV)[None] * fq[:, None, :] * rig.controller.freqresp(W_ENV)
    t = _db(rig.prefilter.freqresp(W_ENV) * lv / (1 + lv))
    exc = np.maximum(t - _db(rig.upper_bound.freqresp(W_ENV)), _db(rig.lower_bound.freqresp(W_ENV)) - t)
    exc = exc.max(axis=1)                                             # (n, m) worst vertex
    f = W_ENV / (2 * np.pi)
    near10 = (f >= 5.0) & (f <= 20.0)
    out["ii_excursion_below_200hz_db"] = exc[:, f <= 200].max(axis=1)
    out["ii_excursion_near_10hz_db"] = exc[:, near10].max(axis=1)
    out["ii_excursion_elsewhere_below_200hz_db"] = exc[:, (f <= 200) & ~near10].max(axis=1)
    out["ii_excursion_above_200hz_db"] = exc[:, f > 200].max(axis=1)
    # (iii) 2 dB M-circle at the template frequencies, over a 5^3 grid of the box
    wt = np.array(TEMPLATE_FREQS)
    fq, _, _ = _fq(rig, cand, 1j * wt)
    lg = ksv * valve_freqresp(_box_grid(rig.box), wt)[None] * fq[:, None, :] * rig.controller.freqresp(wt)
    comp = _db(lg / (1 + lg)).max(axis=1)                             # (n, 14)
    i904 = TEMPLATE_FREQS.index(904.0)
    out["iii_comp_904_db"] = comp[:, i904]
    out["iii_comp_other_db"] = np.delete(comp, i904, axis=1).max(axis=1)
    # (iv)-(vi) step responses, stability, steady state: QFT over 8 vertices, lead over 8 + mid
    names = ("overshoot", "settling_time", "stability", "steady_state_error")
    q = {k: v.reshape(n, 8) for k, v in loop_metrics(rig, cand, verts, names).items()}
    k = {k: v.reshape(n, 9) for k, v in loop_metrics(lead, cand, np.vstack([verts, lead.nominal()[None]]),
                                                   names).items()}
    out["v_rightmost_pole_G"] = q["stability"].max(axis=1)
    out["v_rightmost_pole_K"] = k["stability"].max(axis=1)
    out["vi_steady_error_G_pct"] = q["steady_state_error"].max(axis=1)
    out["vi_steady_error_K_pct"] = k["steady_state_error"][:, :8].max(axis=1)
    out["iv_qft_max_overshoot_pct"] = q["overshoot"].max(axis=1)
    out["iv_qft_max_settling_s"] = q["settling_time"].max(axis=1)
    out["iv_lead_max_overshoot_pct"] = k["overshoot"][:, :8].max(axis=1)
    out["iv_lead_max_settling_s"] = k["settling_time"][:, :8].max(axis=1)
    out["iv_lead_mid_overshoot_pct"] = k["overshoot"][:, 8]
    out["iv_lead_mid_steady_error_pct"] = k["steady_state_error"][:, 8]
    out["iv_lead_mid_bandwidth_hz"] = loop_metrics(lead, cand, lead.nominal()[None], ("bandwidth",))["bandwidth"]
    return out


def _hinge(x):
    return np.maximum(0.0, x)


#: name -> (paper's sentence, scale, residual function of the evidence dict); 0 = reproduced.
RESIDUALS = {
    "i_tracking": ("Sec. 3.2: 'the Nichols plot of the nominal plant for the frequencies of omega_B is "
                   "located above the matching tracking bounds'", "0.25 dB below the lowest bound",
                   lambda e: _hinge(-e["i_margin_db"].min(axis=1)) / 0.25),
    "ii_within": ("Sec. 4.1 (Fig. 7): the extreme closed loops lie 'almost within' T_L/T_U up to 200 Hz",
                  "0.25 dB outside, beyond an allowance of 0.5 dB",
                  lambda e: _hinge(e["ii_excursion_below_200hz_db"] - 0.5) / 0.25),
    "ii_above200": ("Sec. 4.1 (Fig. 7): they leave the bounds above 200 Hz", "0.5 dB short of 0.5 dB out",
                    lambda e: _hinge(0.5 - e["ii_excursion_above_200hz_db"]) / 0.5),
    "iii_904": ("Sec. 3.2 (Fig. 6): the 904 rad/s template 'slightly penetrates' the 2 dB M-circle",
                "0.5 dB outside 2.0-2.5 dB",
                lambda e: (_hinge(2.0 - e["iii_comp_904_db"]) + _hinge(e["iii_comp_904_db"] - 2.5)) / 0.5),
    "iii_other": ("Sec. 3.2 (Fig. 6): only the 904 rad/s template penetrates", "0.5 dB above 2 dB",
                  lambda e: _hinge(e["iii_comp_other_db"] - 2.0) / 0.5),
    "iv_mid_bandwidth": ("Sec. 4.1: the lead design meets the specifications on its mid plant (35 Hz)",
                         "2 Hz short", lambda e: _hinge(35.0 - e["iv_lead_mid_bandwidth_hz"]) / 2.0),
    "iv_mid_overshoot": ("Sec. 4.1: ... (overshoot < 1.5 %)", "0.5 % over",
                         lambda e: _hinge(e["iv_lead_mid_overshoot_pct"] - 1.5) / 0.5),
    "iv_mid_error": ("Sec. 4.1: ... (steady-state error < 1 %)", "0.2 % over",
                     lambda e: _hinge(e["iv_lead_mid_steady_error_pct"] - 1.0) / 0.2),
    "iv_spread_overshoot": ("Sec. 4.1 (Fig. 8): over the 8 cases the lead shows 'much larger overshoot' "
                            "than QFT", "1 point short of QFT's + 3 points",
                            lambda e: _hinge(e["iv_qft_max_overshoot_pct"] + 3.0
                                             - e["iv_lead_max_overshoot_pct"]) / 1.0),
    "iv_spread_settling": ("Sec. 4.1 (Fig. 8): ... and settling time", "10 ms short of 1.2 x QFT's",
                           lambda e: _hinge(1.2 * e["iv_qft_max_settling_s"] - e["iv_lead_max_settling_s"]) / 0.01),
    "v_stable": ("Sec. 3.2/4.1: all 8 closed loops stable, with G and with K",
                 "5 rad/s right of -20 rad/s (x10)",
                 lambda e: 10 * _hinge(np.maximum(e["v_rightmost_pole_G"], e["v_rightmost_pole_K"]) + 20.0) / 5.0),
    "vi_steady": ("Sec. 3.1: steady-state error < 1 % (a type-1 loop: the flow integrates to force)",
                  "0.1 % over 0.9 %, worst of the 8 cases with G and with K",
                  lambda e: _hinge(np.maximum(e["vi_steady_error_G_pct"], e["vi_steady_error_K_pct"]) - 0.9) / 0.1),
}


def residuals(ev: dict) -> dict:
    """Named residual arrays (n,); a non-finite value (a broken candidate) counts as 1e3."""
    return {k: np.nan_to_num(np.asarray(fn(ev), float), nan=1e3, posinf=1e3) for k, (_, _, fn) in RESIDUALS.items()}


def cost(res: dict, weights: dict | None = None) -> np.ndarray:
    """Weighted sum of squared residuals, (n,); inf where a residual overflows (a broken candidate)."""
    w = weights or {}
    with np.errstate(over="ignore"):
        return sum(w.get(k, 1.0) * r**2 for k, r in res.items())
