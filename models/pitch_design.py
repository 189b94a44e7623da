"""Design procedure of the pitch law and the DDV ram loop (docs/integrated-simulation.md, Sec. 1).

The paper gives no pitch-law or DDV gains; ours are computed here from the rig so that the stored
values in the rig file's ``aircraft:`` section can be re-derived by a test.

DDV ram loop.  Proportional LVDT feedback with the velocity constant of a first-order 10 Hz
actuator (our bandwidth assumption for a fighter taileron)::

    K_a = K_out K_qD / A = 2 pi f_a,        K_out = round(2 pi f_a A / K_qD)          [mA/in]

Pitch law (Fig. 1).  LQR on the airframe of Eq. 13 augmented with the n_z integral, x = [alpha, q,
xi], xi' = n_cmd - n_z, with the DDV command as input.  The actuator's dynamics are neglected but
its *static* gain is not: under the hinge moment of Eq. 1 the surface reaches only

    k_s = delta / delta_cmd |_(s=0, alpha = q = 0)  ~=  1 / (1 + T(0) K_h (1/K_B + 1/K_RD))

of its command (K_h = dF_cmd/dy_s, the hinge-moment spring at the horn; K_B, K_RD the compliances
outside the DDV's LVDT), so the LQR input matrix is k_s [Z_delta/V_T, M_delta, -dn_z/d delta].
With Q = diag(100, 1, 10), R = 1 the state feedback u = -K x maps to the law's gains through
n_z ~ (V_T/g0)(-Z_w) alpha:  G_nz = -K_alpha / ((V_T/g0)(-Z_w)), G_q = -K_q, G_I = K_xi.  The
gains are rounded to two significant figures; then the phase-advance filter (s/w_z+1)/(s/w_p+1) is
chosen from the grid w_z in {10, 20, 30}, w_p in {40, 60, 100} rad/s as the candidate with the
largest smaller gain margin among those with >= 6 dB both ways and >= 45 deg phase margin at the
actuator input (nominal valve, full coupled model, ``models.integrated.pitch_loop_margins``).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "LQR_WEIGHTS", "LQR_R", "PAF_ZEROS", "PAF_POLES", "DDV_TARGET_HZ", "MARGIN_DB", "MARGIN_DEG",
    "round_sig", "ddv_outer_loop_gain", "surface_static_gain", "lqr_gains", "PafCandidate",
    "PitchLawDesign", "design_pitch_law", "with_pitch_law",
]

LQR_WEIGHTS = (100.0, 1.0, 10.0)     # Q = diag(alpha, q, xi)
LQR_R = 1.0
PAF_ZEROS = (10.0, 20.0, 30.0)        # rad/s
PAF_POLES = (40.0, 60.0, 100.0)       # rad/s
DDV_TARGET_HZ = 10.0                  # first-order ram-loop target (assumption: 10-15 Hz class)
MARGIN_DB = 6.0                       # design targets at the actuator input (usual flight-control margins)
MARGIN_DEG = 45.0


def round_sig(x: float, digits: int = 2) -> float:
    """``x`` rounded to ``digits`` significant figures."""
    if x == 0 or not math.isfinite(x):
        return float(x)
    return float(round(x, digits - 1 - int(math.floor(math.log10(abs(x))))))


def ddv_outer_loop_gain(ddv, target_hz: float = DDV_TARGET_HZ) -> float:
    """K_out = round(2 pi f_a A / K_qD) in mA/in: ram-loop velocity constant 2 pi f_a (1/s)."""
    return float(round(2.0 * math.pi * target_hz * ddv.piston_area_in2 / ddv.flow_gain))


def surface_static_gain(rig, sample=None) -> float:
    """k_s = delta/delta_cmd at s = 0 with alpha, q, xi and the PAF state frozen (the actuator with
    its hinge-moment load, the load actuator and its force loop), from the coupled model."""
    from .integrated import AL, Q, W, XI, integrated_model

    x = rig.nominal() if sample is None else sample
    m = integrated_model(rig, np.atleast_2d(x)[:1])
    keep = np.array([i for i in range(m.n_states) if i not in (AL, Q, XI, W)])
    a = m.a_open[0][np.ix_(keep, keep)]
    return float(-m.outputs["delta_deg"][keep] @ np.linalg.solve(a, m.b_v[keep]))


def lqr_gains(airframe, k_s: float = 1.0, weights=LQR_WEIGHTS, r: float = LQR_R) -> np.ndarray:
    """Unrounded [G_nz, G_q, G_I] of the LQR design (module docstring), python-control ``lqr``."""
    import control

    aa = np.zeros((3, 3))
    aa[:2, :2] = airframe.a
    aa[2, :2] = -airframe.nz_row
    ba = k_s * np.r_[airframe.b, -airframe.nz_delta][:, None]
    k, _, _ = control.lqr(aa, ba, np.diag(weights), r * np.eye(1))
    k = np.asarray(k)[0]
    return np.array([-k[0] / airframe.nz_row[0], -k[1], k[2]])


def with_pitch_law(rig, **changes):
    """The rig with pitch-law fields replaced (design candidates only: provenance not updated)."""
    ac = rig.aircraft
    return dataclasses.replace(rig, aircraft=dataclasses.replace(ac, law=dataclasses.replace(ac.law, **changes)))


@dataclass(frozen=True)
class PafCandidate:
    paf_zero: float
    paf_pole: float
    stable: bool
    upper_gain_margin_db: float | None
    lower_gain_margin_db: float | None
    phase_margin_deg: float | None

    @property
    def meets_targets(self) -> bool:
        return bool(self.stable and self.upper_gain_margin_db is not None and self.lower_gain_margin_db is not None
                    and self.phase_margin_deg is not None and self.upper_gain_margin_db >= MARGIN_DB
                    and self.lower_gain_margin_db <= -MARGIN_DB and self.phase_margin_deg >= MARGIN_DEG)

    @property
    def smaller_gain_margin_db(self) -> float:
        if self.upper_gain_margin_db is None or self.lower_gain_margin_db is None:
            return -math.inf
        return min(self.upper_gain_margin_db, -self.lower_gain_margin_db)


@dataclass(frozen=True)
class PitchLawDesign:
    surface_static_gain: float
    lqr: np.ndarray              # unrounded [G_nz, G_q, G_I]
    g_nz: float
    g_q: float
    g_i: float
    paf_zero: float
    paf_pole: float
    candidates: tuple            # PafCandidate, over the PAF grid
    meets_targets: bool


def design_pitch_law(rig, sample=None) -> PitchLawDesign:
    """Run the design procedure of the module docstring on ``rig`` (its DDV and load mechanics)."""
    from .integrated import pitch_loop_margins

    x = rig.nominal() if sample is None else sample
    ks = surface_static_gain(rig, x)
    raw = lqr_gains(rig.aircraft.airframe, ks)
    g_nz, g_q, g_i = (round_sig(v) for v in raw)
    cands = []
    for wz in PAF_ZEROS:
        for wp in PAF_POLES:
            mg = pitch_loop_margins(with_pitch_law(rig, g_nz=g_nz, g_q=g_q, g_i=g_i, paf_zero=wz, paf_pole=wp), x)
            cands.append(PafCandidate(wz, wp, mg.stable, mg.upper_gain_margin_db, mg.lower_gain_margin_db,
                                      mg.phase_margin_deg))
    ok = [c for c in cands if c.meets_targets]
    best = max(ok or cands, key=lambda c: c.smaller_gain_margin_db)
    return PitchLawDesign(ks, raw, g_nz, g_q, g_i, best.paf_zero, best.paf_pole, tuple(cands), bool(ok))
