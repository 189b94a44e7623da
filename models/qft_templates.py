"""QFT plant templates on the Nichols plane (Nam & Hong 2002, Sec. 3.2, Fig. 6).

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
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field

import numpy as np

from .load_actuator import plant_freqresp

__all__ = [
    "TEMPLATE_FREQUENCIES_RAD_S", "BOUND_FREQUENCIES_RAD_S", "M_CIRCLE_DB", "Template", "template", "templates",
    "unwrapped_phase_deg", "default_phase_grid", "db",
]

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


def db(x) -> np.ndarray:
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
    nominal = np.array([ph0, float(db(p0))])

    prev = None
    changes = []
    levels = []
    for n in _LEVELS:
        faces = _face_units(n)
        ph_f, mg_f = [], []
        for f in faces:
            x = box.from_unit_cube(f.reshape(-1, 3))
            p = plant_freqresp(act, x, [w])[:, 0].reshape(n, n)
            ph_f.append(ph0 + np.degrees(np.angle(p / p0)))
            mg_f.append(db(p))
        allph = np.concatenate([a.ravel() for a in ph_f])
        pmin, pmax = float(allph.min()), float(allph.max())
        if pmax - pmin < 1e-9:
            c = np.array([0.5 * (pmin + pmax)])
            ph_f = [np.full_like(a, c[0]) for a in ph_f]
        else:
            # phase sampling finer than the face grid, plus the exact phases of every node on the
            # faces' edges: the template's corners (box vertices, edge kinks) lie there, and linear
            # interpolation between two sampled phases would cut such a corner off
            edge_ph = np.concatenate([np.concatenate([a[0, :], a[-1, :], a[:, 0], a[:, -1]]) for a in ph_f])
            c = np.unique(np.concatenate([np.linspace(pmin, pmax, 16 * n), edge_ph]))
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




_TEMPLATE_CACHE: dict = {}
#: ``template``'s keyword defaults (the tolerances), the one place they are declared
_TEMPLATE_DEFAULTS = {k: p.default for k, p in inspect.signature(template).parameters.items()
                      if p.kind is inspect.Parameter.KEYWORD_ONLY}
_TEMPLATE_CACHE_MAX = 8


def templates(rig, omegas_rad_s=TEMPLATE_FREQUENCIES_RAD_S, **kw) -> tuple:
    """Templates at every frequency (default omega_T), memoised.

    A template depends only on the (frozen, hashable) actuator, box and nominal choice, the
    frequency and the tolerances, so the design check and the chart evidence share one computation.
    The returned arrays are read-only.
    """
    # the tolerances as ``template`` resolves them: a call that spells out the defaults shares the
    # computation with one that omits them (the design check passes its options, the evidence none)
    tols = {**_TEMPLATE_DEFAULTS, **kw}
    key = (rig.actuator, rig.box, rig.nominal_kind, tuple(float(w) for w in omegas_rad_s),
           tuple(sorted((k, float(v)) for k, v in tols.items())))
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


