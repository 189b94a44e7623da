"""QFT design evidence on the Nichols plane (Nam & Hong 2002, Sec. 3.2, Fig. 6).

Coordinates: phase in degrees (unwrapped continuously from DC), magnitude in dB.

Templates
    The set {P(j omega): (K_qi, omega_n, zeta) in the uncertainty box} at one frequency.  The
    plant is P = K_sv * K_qi / ((s/omega_n)^2 + 2 zeta s/omega_n + 1) * (F/Q_L)(s)  (Eq. 7 and the
    load-actuator factor), so K_qi only shifts a point vertically (dB) and, for fixed zeta, the
    valve phase -atan2(2 zeta r, 1 - r^2), r = omega/omega_n, is strictly monotone in omega_n and,
    for fixed r, monotone in zeta.  Hence every constant-phase fibre of the box is connected and the
    template is *vertically convex*: at each phase it is one magnitude interval
    [lower(phase), upper(phase)].  It need not be convex.  The boundary of the image of the box
    comes from its faces (the Jacobian of the map has rank 2 in the interior); since P is
    proportional to K_qi, a box point (K, omega_n, zeta) has the phase of (K_max, omega_n, zeta) and
    (K_min, omega_n, zeta) and a magnitude between theirs, so the upper envelope comes from the face
    K_qi = K_max and the lower from K_qi = K_min (the other four faces map inside).  Each of the two
    faces is sampled on an n x n grid (its edges included): on every grid edge the constant-phase
    contour is located by linear interpolation (marching squares) and the envelopes are the max
    (K_max face) / min (K_min face) magnitude over all crossings, on 16 n phases.  n is doubled
    (17 ... 513) until the boundary polyline moves by less than the tolerance between successive
    refinements (scaled Hausdorff distance).

Bounds (nominal loop L0 = G P0 at a nominal phase and magnitude; the controller shifts every
template point by the same (deg, dB) offset, so L_i = L0 * P_i / P0):
    tracking:  lowest |L0| (dB) such that for every larger |L0|
               max_i 20log|L_i/(1+L_i)| - min_i 20log|L_i/(1+L_i)| <= delta(omega),
               delta(omega) = 20log|T_U(j omega)| - 20log|T_L(j omega)|      (Eq. 9 bounds)
    stability: the band of |L0| (dB) for which some template point enters the M-circle
               |L/(1+L)| > M (M = 2 dB, Sec. 3.1), solved analytically per template point.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .load_actuator import plant_freqresp

__all__ = [
    "TEMPLATE_FREQUENCIES_RAD_S", "BOUND_FREQUENCIES_RAD_S", "M_CIRCLE_DB",
    "Template", "TrackingBound", "StabilityBound", "MCircleCrossing", "NicholsMargins",
    "template", "templates", "tracking_bound", "tracking_bound_result", "stability_bound",
    "tracking_tolerance_db", "m_circle_crossings", "m_circle_contour", "nominal_loop_nichols",
    "unwrapped_phase_deg", "nichols_margins", "qft_evidence", "default_phase_grid",
]

#: omega_T, rad/s (Sec. 3.2)
TEMPLATE_FREQUENCIES_RAD_S = (10.0, 17.5, 30.8, 54.1, 95.1, 293.2, 514.8, 904.0, 1198.0, 1587.4,
                              2103.5, 2787.5, 3693.8, 4894.7)
#: omega_B: the first seven template frequencies (Sec. 3.2)
BOUND_FREQUENCIES_RAD_S = TEMPLATE_FREQUENCIES_RAD_S[:7]
#: The stability spec as an M-circle, |L/(1+L)| <= 2 dB (Sec. 3.1)
M_CIRCLE_DB = 2.0

_LEVELS = (17, 33, 65, 129, 257, 513)


def default_phase_grid(step_deg: float = 2.5) -> np.ndarray:
    """Nominal-phase grid from -360 deg to 0 deg inclusive."""
    n = int(round(360.0 / step_deg))
    return np.linspace(-360.0, 0.0, n + 1)


# --------------------------------------------------------------------------- phase unwrapping
def unwrapped_phase_deg(freqresp, omega_rad_s, *, points_per_decade: int = 200) -> np.ndarray:
    """Phase (deg) of ``freqresp(w)`` at ``omega_rad_s``, unwrapped continuously from low frequency.

    ``freqresp`` maps a 1-D frequency array to a 1-D complex array.  The response is evaluated on
    a dense log grid from 1e-3 rad/s (or 1e-3 of the lowest requested frequency, whichever is lower)
    where every rig transfer function sits at its DC phase, so the principal value there is right.
    """
    w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
    if np.any(w <= 0) or not np.all(np.isfinite(w)):
        raise ValueError(f"frequencies must be finite and > 0 rad/s. Found: {w}")
    w_lo = min(1e-3, float(w.min()) * 1e-3)
    decades = np.log10(w.max() / w_lo)
    grid = np.geomspace(w_lo, w.max(), max(int(decades * points_per_decade), 2))
    allw, inv = np.unique(np.concatenate([grid, w]), return_inverse=True)
    ph = np.unwrap(np.angle(np.asarray(freqresp(allw))))
    return np.degrees(ph[inv[grid.size:]])


def _db(x) -> np.ndarray:
    return 20.0 * np.log10(np.abs(x))


# --------------------------------------------------------------------------- templates
@dataclass(frozen=True, eq=False)
class Template:
    """The plant template at one frequency on the Nichols plane (deg, dB).

    ``points`` (N, 2): every sampled plant point (the K_qi = min and max faces of the box at the
    final refinement level; the template is their vertical sweep);
    ``boundary`` (M, 2): closed polyline (first point repeated last), upper envelope from the
    lowest to the highest phase then lower envelope back; ``nominal`` (2,): the nominal plant
    ``rig.nominal()``; ``change`` the scaled Hausdorff distance between the last two refinements
    (boundary moved by at most ``change * tol_db`` dB and ``change * tol_deg`` deg); ``converged``
    means ``change <= 1``.
    """

    omega_rad_s: float
    points: np.ndarray
    boundary: np.ndarray
    nominal: np.ndarray
    nominal_sample: np.ndarray
    phase_deg: np.ndarray          # envelope phases (K,)
    upper_db: np.ndarray           # upper envelope (K,)
    lower_db: np.ndarray           # lower envelope (K,)
    nominal_response: complex      # P0(j omega), lbf/V
    tol_db: float
    tol_deg: float
    change: float
    converged: bool
    level: int                     # grid points per face side at the final refinement
    levels: tuple = ()             # grid sizes tried
    bound_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # RDP subset used by bounds
    changes: tuple = ()            # scaled change at each refinement step

    @property
    def achieved_db(self) -> float:
        return self.change * self.tol_db

    @property
    def achieved_deg(self) -> float:
        return self.change * self.tol_deg

    def relative_boundary(self, spacing: float | None = None) -> np.ndarray:
        """Boundary points minus the nominal point: (d_phase_deg, d_mag_db), (M, 2).

        ``spacing=None``: every point of the refined polyline.  Otherwise the polyline simplified
        (Ramer-Douglas-Peucker, within 0.2 of the tolerance) and re-sampled so consecutive points
        are at most ``spacing`` tolerance units apart (fewer points for the tracking search).
        """
        if spacing is None:
            return self.boundary - self.nominal[None, :]
        scale = np.array([self.tol_deg, self.tol_db])
        pts = _densify(self.boundary[self.bound_index] / scale, spacing) * scale
        return pts - self.nominal[None, :]

    def contains(self, phase_deg, mag_db, *, slack_db: float = 0.0, slack_deg: float = 0.0) -> np.ndarray:
        """Whether points lie in the (vertically convex) template, boundary included (plus slack)."""
        ph = np.asarray(phase_deg, dtype=float)
        mg = np.asarray(mag_db, dtype=float)
        lo_ph, hi_ph = self.phase_deg[0] - slack_deg, self.phase_deg[-1] + slack_deg
        eps = 1e-9 + slack_db
        inside_ph = (ph >= lo_ph - 1e-9) & (ph <= hi_ph + 1e-9)
        phc = np.clip(ph, self.phase_deg[0], self.phase_deg[-1])
        if self.phase_deg.size == 1:
            up = np.full_like(phc, self.upper_db[0])
            lo = np.full_like(phc, self.lower_db[0])
        else:
            up = np.interp(phc, self.phase_deg, self.upper_db)
            lo = np.interp(phc, self.phase_deg, self.lower_db)
        return inside_ph & (mg <= up + eps) & (mg >= lo - eps)


def _face_units(n: int, axes=(0,)) -> list[np.ndarray]:
    """Faces of the unit cube normal to ``axes`` (low side, then high), each an (n, n, 3) unit grid."""
    t = np.linspace(0.0, 1.0, n)
    u, v = np.meshgrid(t, t, indexing="ij")
    faces = []
    for axis in axes:
        others = [a for a in range(3) if a != axis]
        for side in (0.0, 1.0):
            f = np.empty((n, n, 3))
            f[..., axis] = side
            f[..., others[0]] = u
            f[..., others[1]] = v
            faces.append(f)
    return faces


def _envelopes(ph_faces, mg_faces, c):
    """Upper/lower magnitude over all constant-phase contour crossings of the face grids at phases c."""
    upper = np.full(c.size, -np.inf)
    lower = np.full(c.size, np.inf)
    for ph, mg in zip(ph_faces, mg_faces):
        for a_ph, b_ph, a_m, b_m in (
            (ph[:, :-1], ph[:, 1:], mg[:, :-1], mg[:, 1:]),
            (ph[:-1, :], ph[1:, :], mg[:-1, :], mg[1:, :]),
        ):
            p1, p2, m1, m2 = a_ph.ravel(), b_ph.ravel(), a_m.ravel(), b_m.ravel()
            lo = np.minimum(p1, p2)
            hi = np.maximum(p1, p2)
            # a rounding-level slack: the K_min and K_max faces have the same phases in exact
            # arithmetic, and the template's end phases must see crossings from both faces
            eps = 1e-9 * (1.0 + np.abs(hi))
            i0 = np.searchsorted(c, lo - eps, side="left")
            i1 = np.searchsorted(c, hi + eps, side="right")
            cnt = i1 - i0
            keep = cnt > 0
            if not np.any(keep):
                continue
            e = np.repeat(np.nonzero(keep)[0], cnt[keep])
            # index of each crossing's phase: i0[e] + running offset within its edge
            start = np.repeat(i0[keep], cnt[keep])
            offs = np.arange(e.size) - np.repeat(np.cumsum(cnt[keep]) - cnt[keep], cnt[keep])
            k = start + offs
            span = p2[e] - p1[e]
            flat = np.abs(span) < 1e-12
            t = np.clip(np.where(flat, 0.0, (c[k] - p1[e]) / np.where(flat, 1.0, span)), 0.0, 1.0)
            val = m1[e] + t * (m2[e] - m1[e])
            up = np.where(flat, np.maximum(m1[e], m2[e]), val)
            dn = np.where(flat, np.minimum(m1[e], m2[e]), val)
            np.maximum.at(upper, k, up)
            np.minimum.at(lower, k, dn)
    return upper, lower


def _densify(poly, spacing):
    """Points along the polyline (M, 2) no further apart than ``spacing``."""
    seg = np.diff(poly, axis=0)
    n = np.maximum(np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / spacing).astype(int), 1)
    i = np.repeat(np.arange(seg.shape[0]), n)
    t = (np.arange(i.size) - np.repeat(np.cumsum(n) - n, n)) / n[i]
    return np.vstack([poly[i] + t[:, None] * seg[i], poly[-1:]])


def _simplify(poly, sx, sy, eps: float = 0.5):
    """Ramer-Douglas-Peucker: indices of a sub-polyline within ``eps`` (scaled units) of ``poly``."""
    p = poly / np.array([sx, sy])
    keep = np.zeros(p.shape[0], dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, p.shape[0] - 1)]
    while stack:
        a, b = stack.pop()
        if b <= a + 1:
            continue
        seg = p[b] - p[a]
        w = p[a + 1:b] - p[a]
        L2 = float(seg @ seg)
        if L2 > 0:
            t = np.clip(w @ seg / L2, 0.0, 1.0)
            d = np.hypot(*(w - t[:, None] * seg).T)
        else:
            d = np.hypot(*w.T)
        k = int(np.argmax(d))
        if d[k] > eps:
            keep[a + 1 + k] = True
            stack += [(a, a + 1 + k), (a + 1 + k, b)]
    return np.flatnonzero(keep)


def _hausdorff(a, b, sx, sy, spacing: float = 0.1):
    """Symmetric point-to-polyline (Hausdorff-type) distance, coordinates scaled by (sx, sy).

    Each polyline is densified to ``spacing`` (scaled units) and distances come from a k-d tree,
    so the value overestimates the exact point-to-segment distance by at most spacing / 2.
    """
    from scipy.spatial import cKDTree

    sa = a / np.array([sx, sy])
    sb = b / np.array([sx, sy])
    da = cKDTree(_densify(sb, spacing)).query(sa)[0].max()
    db = cKDTree(_densify(sa, spacing)).query(sb)[0].max()
    return float(max(da, db))


def template(rig, omega_rad_s, *, tol_db: float = 0.01, tol_deg: float = 0.05) -> Template:
    """Plant template at ``omega_rad_s`` over the whole uncertainty box ``rig.box``.

    See the module docstring for the method.  Phases of all points are the nominal plant's phase
    (unwrapped from DC) plus angle(P/P0), which lies in (-180, 180) because both valve phases lie
    in (-180, 0); so every template is unwrapped consistently with the nominal loop.
    """
    w = float(omega_rad_s)
    if not (np.isfinite(w) and w > 0):
        raise ValueError(f"omega_rad_s must be a finite frequency > 0. Found: {omega_rad_s!r}")
    if not (tol_db > 0 and tol_deg > 0):
        raise ValueError(f"tol_db and tol_deg must be > 0. Found: {tol_db!r}, {tol_deg!r}")
    act, box = rig.actuator, rig.box
    nom = np.asarray(rig.nominal(), dtype=float)
    p0 = complex(plant_freqresp(act, nom[None, :], [w])[0, 0])
    ph0 = float(unwrapped_phase_deg(lambda x: plant_freqresp(act, nom[None, :], x)[0], [w])[0])
    nominal = np.array([ph0, float(_db(p0))])

    prev = None
    changes = []
    levels = []
    for n in _LEVELS:
        faces = _face_units(n)
        ph_f, mg_f = [], []
        for f in faces:
            x = box.to_unit(f.reshape(-1, 3))
            p = plant_freqresp(act, x, [w])[:, 0].reshape(n, n)
            ph_f.append(ph0 + np.degrees(np.angle(p / p0)))
            mg_f.append(_db(p))
        allph = np.concatenate([a.ravel() for a in ph_f])
        pmin, pmax = float(allph.min()), float(allph.max())
        if pmax - pmin < 1e-9:
            c = np.array([0.5 * (pmin + pmax)])
            ph_f = [np.full_like(a, c[0]) for a in ph_f]
        else:
            c = np.linspace(pmin, pmax, 16 * n)   # phase sampling, finer than the face grid: corners
        upper, lower = _envelopes(ph_f, mg_f, c)
        boundary = np.vstack([np.column_stack([c, upper]), np.column_stack([c[::-1], lower[::-1]])])
        boundary = np.vstack([boundary, boundary[:1]])
        levels.append(n)
        if prev is not None:
            changes.append(_hausdorff(boundary, prev, tol_deg, tol_db))
            if changes[-1] <= 1.0:
                break
        prev = boundary
    points = np.column_stack([np.concatenate([a.ravel() for a in ph_f]),
                              np.concatenate([a.ravel() for a in mg_f])])
    change = changes[-1] if changes else float("inf")
    return Template(
        omega_rad_s=w, points=points, boundary=boundary, nominal=nominal, nominal_sample=nom,
        phase_deg=c, upper_db=upper, lower_db=lower, nominal_response=p0, tol_db=float(tol_db),
        tol_deg=float(tol_deg), change=float(change), converged=bool(change <= 1.0), level=levels[-1],
        levels=tuple(levels), changes=tuple(changes),
        bound_index=_simplify(boundary, tol_deg, tol_db, 0.2),
    )


_make_template = template   # the bound functions take a ``template=`` argument that shadows the name


_TEMPLATE_CACHE: dict = {}
_TEMPLATE_CACHE_MAX = 8


def templates(rig, omegas_rad_s=TEMPLATE_FREQUENCIES_RAD_S, **kw) -> tuple:
    """Templates at every frequency (default omega_T), memoised.

    A template depends only on the (frozen, hashable) actuator, box and nominal choice, the
    frequency and the tolerances, so the design check and the chart evidence share one computation.
    The returned arrays are read-only.
    """
    key = (rig.actuator, rig.box, rig.nominal_kind, tuple(float(w) for w in omegas_rad_s),
           tuple(sorted((k, float(v)) for k, v in kw.items())))
    hit = _TEMPLATE_CACHE.get(key)
    if hit is None:
        hit = tuple(_frozen_arrays(template(rig, w, **kw)) for w in omegas_rad_s)
        if len(_TEMPLATE_CACHE) >= _TEMPLATE_CACHE_MAX:
            _TEMPLATE_CACHE.pop(next(iter(_TEMPLATE_CACHE)))
        _TEMPLATE_CACHE[key] = hit
    return hit


def _frozen_arrays(tpl: Template) -> Template:
    for name in ("points", "boundary", "nominal", "nominal_sample", "phase_deg", "upper_db", "lower_db",
                 "bound_index"):
        getattr(tpl, name).setflags(write=False)
    return tpl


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


def _tracking_ok(tpl, dph, dmg, phases, gains, delta):
    # L_i = L0 r_i with r_i = P_i/P0 (one complex product per point; no exp/log on the K x M grid);
    # |T_i|^2 = |L_i|^2 / |1 + L_i|^2 and only the extreme ratios are taken to dB
    r = 10.0 ** (dmg / 20.0) * np.exp(1j * dph)
    L0 = 10.0 ** (np.asarray(gains, dtype=float) / 20.0) * np.exp(1j * np.radians(phases))
    L = L0[:, None] * r[None, :]
    a, b = L.real, L.imag
    q = (a * a + b * b) / ((1.0 + a) ** 2 + b * b)
    spread = 10.0 * np.log10(q.max(axis=1) / q.min(axis=1))
    return (spread <= delta) & ~_minus_one_inside(tpl, phases, gains)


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
        pk = np.repeat(phases[a:a + per], g.size)
        gk = np.tile(g, pk.size // g.size)
        ok[a:a + per] = _tracking_ok(tpl, dph, dmg, pk, gk, delta).reshape(-1, g.size)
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
