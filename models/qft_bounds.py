"""QFT bounds on the Nichols plane (Nam & Hong 2002, Sec. 3.1-3.2, Fig. 6).

Coordinates: phase in degrees (unwrapped continuously from DC), magnitude in dB.

Bounds (nominal loop L0 = G P0 at a nominal phase and magnitude; the controller shifts every
template point by the same (deg, dB) offset, so L_i = L0 * P_i / P0):
    tracking:  lowest |L0| (dB) such that for every larger |L0|
               max_i 20log|L_i/(1+L_i)| - min_i 20log|L_i/(1+L_i)| <= delta(omega),
               delta(omega) = 20log|T_U(j omega)| - 20log|T_L(j omega)|      (Eq. 9 bounds)
    stability: the band of |L0| (dB) for which some template point enters the M-circle
               |L/(1+L)| > M (M = 2 dB, Sec. 3.1), solved analytically per template point.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .load_actuator import plant_freqresp
from .qft_templates import BOUND_FREQUENCIES_RAD_S, M_CIRCLE_DB, Template, templates, unwrapped_phase_deg
from .qft_templates import template as _make_template
from .qft_templates import db as _db

__all__ = [
    "TrackingBound", "StabilityBound", "MCircleCrossing", "NicholsMargins", "tracking_bound",
    "tracking_bound_result", "stability_bound", "tracking_tolerance_db", "m_circle_crossings",
    "m_circle_contour", "nominal_loop_nichols", "nichols_margins",
]


# --------------------------------------------------------------------------- tracking bounds
def tracking_tolerance_db(rig, omega_rad_s) -> np.ndarray:
    """delta(omega) = 20log|T_U(j omega)| - 20log|T_L(j omega)| (Eq. 9), dB."""
    w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
    return _db(rig.upper_bound.freqresp(w)) - _db(rig.lower_bound.freqresp(w))


@dataclass(frozen=True, eq=False)
class TrackingBound:
    """Tracking bound at one frequency: the nominal loop must lie on or above ``bound_db``.

    ``clipped_below[k]``: every examined magnitude down to ``gain_range_db[0]`` satisfied the
    spread condition, so the bound there is "none above the range's floor" and ``bound_db[k]``
    holds that floor (not a sentinel: the true bound is at or below it).
    """

    omega_rad_s: float
    phases_deg: np.ndarray
    bound_db: np.ndarray
    delta_db: float
    clipped_below: np.ndarray
    gain_range_db: tuple
    resolution_db: float


#: spacing (tolerance units) of the boundary points the tracking search uses
TRACKING_POINT_SPACING = 10.0


def _rel_points(tpl: Template, spacing=TRACKING_POINT_SPACING):
    rel = tpl.relative_boundary(spacing)
    return np.radians(rel[:, 0]), rel[:, 1]


def _minus_one_inside(tpl: Template, phases_deg, gains_db):
    """Whether L = -1 lies inside the template shifted to nominal (phase, gain), (K,) bool."""
    out = np.zeros(np.shape(phases_deg), dtype=bool)
    for k in range(-3, 3):
        # -1 at (-180 + 360 k, 0 dB) in loop coordinates -> plant coordinates
        ph = -180.0 + 360.0 * k - (np.asarray(phases_deg) - tpl.nominal[0])
        mg = 0.0 - (np.asarray(gains_db) - tpl.nominal[1])
        out |= tpl.contains(ph, mg)
    return out


def _spread_ok(d, delta):
    """max_i |T_i| / min_i |T_i| within delta (dB) from d = g^2 / |T_i|^2 along the last axis."""
    with np.errstate(divide="ignore", invalid="ignore"):
        spread = 10.0 * np.log10(d.max(axis=-1) / d.min(axis=-1))
    return spread <= delta


def _tracking_ok(tpl, dph, dmg, phases, gains, delta):
    # L_i = L0 r_i with r_i = P_i/P0, L0 = g e^{j theta}.  With 1/r_i = e^{-j phi_i}/rho_i,
    # g / T_i = g (1 + 1/L_i) = g + e^{-j(theta + phi_i)}/rho_i, so |T_i|^-2 g^2 = (g + A)^2 + B^2 with
    # A, B its real and imaginary parts: the spread max|T_i|/min|T_i| is that of g^2/|T_i|^2
    # (one positive factor per row), with no complex product and no cancellation in |1 + L|.
    g = 10.0 ** (np.asarray(gains, dtype=float) / 20.0)
    ang = np.radians(np.asarray(phases, dtype=float))[:, None] + dph[None, :]
    inv = 10.0 ** (-dmg / 20.0)
    a, b = np.cos(ang) * inv, np.sin(ang) * inv
    a += g[:, None]
    d = a * a + b * b
    return _spread_ok(d, delta) & ~_minus_one_inside(tpl, phases, gains)


def _tracking_ok_grid(tpl, dph, dmg, phases, gains, delta):
    """:func:`_tracking_ok` on the grid phases x gains, (K, G): the angle terms once per phase."""
    g = 10.0 ** (np.asarray(gains, dtype=float) / 20.0)
    ang = np.radians(np.asarray(phases, dtype=float))[:, None] + dph[None, :]
    inv = 10.0 ** (-dmg / 20.0)
    a, b = np.cos(ang) * inv, np.sin(ang) * inv
    d = a[:, None, :] + g[None, :, None]
    d *= d
    d += (b * b)[:, None, :]
    ok = _spread_ok(d, delta)
    inside = _minus_one_inside(tpl, np.repeat(phases, g.size), np.tile(gains, len(phases)))
    return ok & ~inside.reshape(ok.shape)


def tracking_bound_result(rig, omega_rad_s, phases_deg, *, template=None,
                          gain_range_db=(-60.0, 100.0), step_db: float = 1.0,
                          resolution_db: float = 1e-4) -> TrackingBound:
    """Tracking bound as a named result (see :func:`tracking_bound`)."""
    tpl = template if template is not None else _make_template(rig, omega_rad_s)
    w = float(omega_rad_s)
    phases = np.atleast_1d(np.asarray(phases_deg, dtype=float))
    delta = float(tracking_tolerance_db(rig, w)[0])
    if not delta > 0:
        raise ValueError(f"tracking tolerance delta at {w} rad/s must be > 0 dB; T_U and T_L give {delta} dB")
    dph, dmg = _rel_points(tpl)
    g = np.arange(gain_range_db[0], gain_range_db[1] + 0.5 * step_db, step_db)
    K = phases.size
    ok = np.empty((K, g.size), dtype=bool)
    per = max(1, int(4_000_000 // max(1, g.size * dph.size)))   # phases per chunk: bounded memory
    for a in range(0, K, per):
        ok[a:a + per] = _tracking_ok_grid(tpl, dph, dmg, phases[a:a + per], g, delta)
    if not np.all(ok[:, -1]):
        bad = phases[~ok[:, -1]]
        raise ValueError(f"tracking bound at {w} rad/s lies above {gain_range_db[1]} dB at phases {bad[:5]} deg; "
                         "widen gain_range_db")
    # lowest grid index from which every larger gain is ok
    bad_from_top = np.cumsum(~ok[:, ::-1], axis=1) > 0
    first_ok = g.size - np.argmax(bad_from_top, axis=1)       # index of first ok gain above last bad
    clipped = ~np.any(~ok, axis=1)
    first_ok = np.where(clipped, 0, first_ok)
    hi = g[first_ok]                                           # ok
    lo = np.where(clipped, g[0], g[np.maximum(first_ok - 1, 0)])  # not ok (unless clipped)
    act = ~clipped
    while np.any(act) and np.max(hi[act] - lo[act]) > resolution_db:
        mid = 0.5 * (lo + hi)
        okm = _tracking_ok(tpl, dph, dmg, phases[act], mid[act], delta)
        h, l_ = hi[act], lo[act]
        hi[act] = np.where(okm, mid[act], h)
        lo[act] = np.where(okm, l_, mid[act])
    return TrackingBound(w, phases, hi, delta, clipped, tuple(float(x) for x in gain_range_db), resolution_db)


def tracking_bound(rig, omega_rad_s, phases_deg, *, template=None) -> np.ndarray:
    """Lowest nominal-loop magnitude (dB) at each nominal phase (deg) meeting the tracking spec.

    For the nominal loop at (phase, |L0| dB) the template points give L_i = L0 P_i/P0; the bound
    is the lowest |L0| such that at it and at every larger |L0| (searched on a 1 dB grid up to
    100 dB, then bisected to 1e-4 dB; a violating band thinner than the grid step can be missed)

        max_i 20log|L_i/(1+L_i)| - min_i 20log|L_i/(1+L_i)| <= delta(omega)
        delta(omega) = 20log|T_U(j omega)| - 20log|T_L(j omega)|      (Eq. 9)

    and -1 is not inside the shifted template.  Where every examined magnitude qualifies the
    value is the floor of the search range (-60 dB); :func:`tracking_bound_result` flags it.
    """
    return tracking_bound_result(rig, omega_rad_s, phases_deg, template=template).bound_db


# --------------------------------------------------------------------------- stability bounds
@dataclass(frozen=True, eq=False)
class MCircleCrossing:
    """Magnitudes |L| (dB) where the ray at a loop phase crosses the M-circle |L/(1+L)| = M."""

    phase_deg: np.ndarray
    crosses: np.ndarray      # bool: the ray at that phase meets the circle
    lower_db: np.ndarray     # valid where crosses (elsewhere the circle's nearest value, see below)
    upper_db: np.ndarray


def m_circle_crossings(phase_deg, m_db: float = M_CIRCLE_DB) -> MCircleCrossing:
    """Roots x = |L| of (M^2 - 1) x^2 + 2 M^2 cos(phi) x + M^2 = 0, i.e. |x e^{j phi}/(1 + x e^{j phi})| = M.

    For M > 1 the region |L/(1+L)| > M is the open disc with centre -M^2/(M^2-1) and radius
    M/(M^2-1); a ray at phase phi meets it iff cos(phi) <= -sqrt(1 - 1/M^2).  Where it does not,
    ``lower_db`` and ``upper_db`` hold the (equal) magnitude of the ray's closest approach and
    ``crosses`` is False.
    """
    if not m_db > 0:
        raise ValueError(f"m_db must be > 0 dB (an M-circle around -1). Found: {m_db!r}")
    M2 = 10.0 ** (m_db / 10.0)
    phi = np.radians(np.asarray(phase_deg, dtype=float))
    cos = np.cos(phi)
    a, b, c = M2 - 1.0, 2.0 * M2 * cos, M2
    disc = b * b - 4.0 * a * c
    crosses = (disc > 0) & (cos < 0)
    sq = np.sqrt(np.maximum(disc, 0.0))
    x_lo = np.where(crosses, (-b - sq) / (2 * a), np.maximum(-b / (2 * a), 1e-300))
    x_hi = np.where(crosses, (-b + sq) / (2 * a), np.maximum(-b / (2 * a), 1e-300))
    return MCircleCrossing(np.asarray(phase_deg, dtype=float), crosses, _db(x_lo), _db(x_hi))


@dataclass(frozen=True, eq=False)
class StabilityBound:
    """Forbidden nominal-loop magnitudes at one frequency: [lower_db, upper_db] where ``forbidden``.

    Where ``forbidden`` is False no nominal magnitude puts a template point inside the M-circle;
    ``lower_db``/``upper_db`` then repeat the template's closest approach (not a sentinel: never
    read them without ``forbidden``).
    """

    omega_rad_s: float
    phases_deg: np.ndarray
    forbidden: np.ndarray
    lower_db: np.ndarray
    upper_db: np.ndarray
    m_db: float

    def margin_db(self, phase_index: int, gain_db: float):
        """Signed vertical distance (dB) of a nominal loop at (phase k, gain) outside the band.

        Negative inside the forbidden band; None when the phase has no forbidden band.
        """
        if not self.forbidden[phase_index]:
            return None
        lo, hi = self.lower_db[phase_index], self.upper_db[phase_index]
        if gain_db >= hi:
            return float(gain_db - hi)
        if gain_db <= lo:
            return float(lo - gain_db)
        return float(-min(gain_db - lo, hi - gain_db))


def stability_bound(rig, omega_rad_s, phases_deg, *, m_db: float = M_CIRCLE_DB, template=None) -> StabilityBound:
    """The 2 dB M-circle as a bound on the nominal loop at ``omega_rad_s``.

    Template point i (offsets dphi_i, dm_i from the nominal) lies inside the circle for nominal
    (phi, g) iff g + dm_i is strictly between the circle's crossings at phase phi + dphi_i; the
    forbidden band is the union over the boundary points, which is one interval (the template is
    vertically convex and each M-disc phase fibre is an interval), so
    [min_i (x_lo_i - dm_i), max_i (x_hi_i - dm_i)].  Exact up to the template's tolerance.
    """
    tpl = template if template is not None else _make_template(rig, omega_rad_s)
    phases = np.atleast_1d(np.asarray(phases_deg, dtype=float))
    rel = tpl.relative_boundary()
    ph = phases[:, None] + rel[None, :, 0]
    cr = m_circle_crossings(ph, m_db)
    lo = np.where(cr.crosses, cr.lower_db - rel[None, :, 1], np.inf)
    hi = np.where(cr.crosses, cr.upper_db - rel[None, :, 1], -np.inf)
    forbidden = np.any(cr.crosses, axis=1)
    lower = np.where(forbidden, lo.min(axis=1), 0.0)
    upper = np.where(forbidden, hi.max(axis=1), 0.0)
    # where nothing is forbidden, report the closest approach magnitude (finite) instead of inf
    closest = np.min(cr.lower_db - rel[None, :, 1], axis=1)
    lower = np.where(forbidden, lower, closest)
    upper = np.where(forbidden, upper, closest)
    return StabilityBound(float(omega_rad_s), phases, forbidden, lower, upper, float(m_db))


def m_circle_contour(m_db: float = M_CIRCLE_DB, *, points: int = 181, centre_deg: float = -180.0) -> dict:
    """The closed M-circle contour on the Nichols plane around (centre_deg, 0 dB): {phase_deg, mag_db}."""
    M2 = 10.0 ** (m_db / 10.0)
    half = np.degrees(np.arccos(np.sqrt(1.0 - 1.0 / M2)))
    # rays at phase centre +/- t for t < half cross; parametrise by t and close the curve
    t = half * np.sin(np.linspace(-np.pi / 2, np.pi / 2, points))  # denser near the tips
    ph = 180.0 - t
    cr = m_circle_crossings(ph, m_db)        # at the two tips lower == upper (tangent ray)
    phase = np.concatenate([ph, ph[::-1], ph[:1]]) - 180.0 + centre_deg
    mag = np.concatenate([cr.upper_db, cr.lower_db[::-1], cr.upper_db[:1]])
    return {"m_db": float(m_db), "phase_deg": phase.tolist(), "mag_db": mag.tolist(),
            "phase_half_width_deg": float(half)}


# --------------------------------------------------------------------------- nominal loop
def nominal_loop_nichols(rig, omega_rad_s) -> dict:
    """L0 = G P0 at ``omega_rad_s`` on the Nichols plane: phase unwrapped from DC, magnitude dB."""
    w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
    nom = np.asarray(rig.nominal(), dtype=float)[None, :]

    def L(x):
        return rig.controller.freqresp(x) * plant_freqresp(rig.actuator, nom, x)[0]

    return {"omega_rad_s": w, "phase_deg": unwrapped_phase_deg(L, w), "mag_db": _db(L(w)),
            "response": L(w)}


@dataclass(frozen=True, eq=False)
class NicholsMargins:
    """Signed dB distances of the nominal loop to its bounds at each frequency (negative = violated)."""

    omega_rad_s: np.ndarray
    nominal_phase_deg: np.ndarray
    nominal_mag_db: np.ndarray
    tracking_margin_db: dict         # omega -> float (at omega_B)
    tracking_bound_db: dict
    stability_margin_db: dict        # omega -> float, only where the phase has a forbidden band
    stability_band_db: dict          # omega -> (lower, upper)
    worst_margin_db: float
    worst_omega_rad_s: float
    worst_kind: str                  # "tracking" | "stability"


def nichols_margins(rig, *, template_list=None, m_db: float = M_CIRCLE_DB) -> NicholsMargins:
    """Margins of the nominal loop above the tracking bounds and outside the stability bounds."""
    tpls = template_list if template_list is not None else templates(rig)
    w = np.array([t.omega_rad_s for t in tpls])
    L0 = nominal_loop_nichols(rig, w)
    tr_m, tr_b, st_m, st_b = {}, {}, {}, {}
    worst = (np.inf, float(w[0]), "tracking")
    for k, tpl in enumerate(tpls):
        ph, g = float(L0["phase_deg"][k]), float(L0["mag_db"][k])
        if any(np.isclose(tpl.omega_rad_s, wb) for wb in BOUND_FREQUENCIES_RAD_S):
            b = float(tracking_bound(rig, tpl.omega_rad_s, [ph], template=tpl)[0])
            tr_b[tpl.omega_rad_s] = b
            tr_m[tpl.omega_rad_s] = g - b
            if g - b < worst[0]:
                worst = (g - b, tpl.omega_rad_s, "tracking")
        sb = stability_bound(rig, tpl.omega_rad_s, [ph], m_db=m_db, template=tpl)
        m = sb.margin_db(0, g)
        if m is not None:
            st_m[tpl.omega_rad_s] = m
            st_b[tpl.omega_rad_s] = (float(sb.lower_db[0]), float(sb.upper_db[0]))
            if m < worst[0]:
                worst = (m, tpl.omega_rad_s, "stability")
    return NicholsMargins(w, L0["phase_deg"], L0["mag_db"], tr_m, tr_b, st_m, st_b,
                          float(worst[0]), float(worst[1]), worst[2])


# --------------------------------------------------------------------------- evidence
