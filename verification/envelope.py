"""Magnitude and phase envelopes of a rig response over the whole servo-valve box (Eq. 7).

At each frequency omega the envelope is the minimum and maximum of |H(j omega; x)| (and of its
phase) over the continuous box x = (K_qi, omega_n, zeta) in [low, high]^3 -- not over a few
samples.  Two methods, both returning the arg-min / arg-max points:

``exact`` (``plant``, ``displacement_per_volt``).  Both paths are H = K_sv M(j omega) V(j omega; x)
with the valve V = K_qi / (1 - r^2 + 2 j zeta r), r = omega/omega_n (Eq. 7), and M independent of
x.  So |H| = K_sv |M| K_qi / sqrt(d), d = (1 - q)^2 + 4 zeta^2 q, q = r^2.  |H| grows with K_qi and
d grows with zeta (q > 0): the maximum has K_qi = high, zeta = low, the minimum K_qi = low,
zeta = high.  d is a convex quadratic in q, so over q in [(omega/omega_n,hi)^2, (omega/omega_n,lo)^2]
its minimum is at q* = 1 - 2 zeta^2 clamped to the interval and its maximum at an end.  The valve
phase -theta, theta = atan2(2 zeta r, 1 - r^2) in (0, pi), is monotone in r at fixed zeta and
monotone in zeta at fixed r, so its extremes are at the four (omega_n, zeta) corners.

``search`` (any target, used for ``closed_loop``).  A dense grid over the box (faces included,
``grid`` points per axis), then from the ``starts`` best grid points of each objective a bounded
compass search on the continuous box (step halved until ``tol`` of the box width); the result is
never worse than the grid.  For T = F L/(1+L) the extremes of |T| and arg T over the box lie on
the boundary of the template {P(j omega; x)} (maximum-modulus principle for the Moebius map
L -> L/(1+L), which has no zero or pole on a stable loop's template); the grid includes the faces
and the search is not confined to them.

Phases are in degrees, relative to a reference sample's response (``reference``) whose phase is
unwrapped along the frequencies given, so the phase interval of each frequency is continuous.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TARGETS", "Envelope", "response", "envelope", "exact_envelope", "search_envelope"]

#: Responses an envelope can be computed for.
TARGETS = ("plant", "closed_loop", "displacement_per_volt")
EXACT_TARGETS = ("plant", "displacement_per_volt")


@dataclass(frozen=True)
class Envelope:
    """Per frequency (m,): magnitude in dB and phase in degrees, min and max over the box."""

    omega_rad_s: np.ndarray
    mag_db_min: np.ndarray
    mag_db_max: np.ndarray
    phase_deg_min: np.ndarray
    phase_deg_max: np.ndarray
    argmin_mag: np.ndarray        # (m, 3) box points, internal units
    argmax_mag: np.ndarray
    method: str                   # "exact" | "search"


def _valve(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Eq. 7 with broadcasting: x (n, 3), w (n, m) or (m,) -> (n, m)."""
    kq, wn, z = x[:, 0:1], x[:, 1:2], x[:, 2:3]
    r = 1j * (w if w.ndim == 2 else w[None, :]) / wn
    return kq / (r**2 + 2.0 * z * r + 1.0)


def _fixed_part(rig, w: np.ndarray, target: str) -> np.ndarray:
    """K_sv M(j w): the valve-independent factor of the exact targets (any shape)."""
    act = rig.actuator
    if target == "plant":
        return act.amplifier_gain * act.force_per_flow_freqresp(w)
    if target == "displacement_per_volt":
        return act.amplifier_gain * act.displacement_per_flow_freqresp(w)
    raise ValueError(f"no valve-independent factor for target {target!r}")


def response(rig, samples, omega_rad_s, target: str) -> np.ndarray:
    """H(j omega) of ``target`` for every sample: omega (m,) shared -> (n, m), or (n, m) per sample.

    ``plant`` P = F/u (lbf/V), ``displacement_per_volt`` Y_P/u (in/V, Fig. 5, boundary condition in
    ``models.load_actuator``), ``closed_loop`` T = F L/(1+L) (lbf/lbf) with L = G P.  Evaluated
    factor-wise (valve, actuator, controller, pre-filter), never from the degree-10 polynomials."""
    x = np.atleast_2d(np.asarray(samples, dtype=float))
    w = np.asarray(omega_rad_s, dtype=float)
    if target in EXACT_TARGETS:
        fixed = _fixed_part(rig, w, target)
        return _valve(x, w) * (fixed if w.ndim == 2 else fixed[None, :])
    if target == "closed_loop":
        wg = w if w.ndim == 2 else w[None, :]
        p = _valve(x, w) * _fixed_part(rig, wg, "plant")
        loop = rig.controller.freqresp(wg) * p
        f = rig.prefilter.freqresp(wg) if rig.prefilter is not None else 1.0
        return f * loop / (1.0 + loop)
    raise ValueError(f"envelope: unknown target {target!r}; expected one of {TARGETS}")


def _db(h) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(h))


def _reference_phase(rig, reference, w: np.ndarray, target: str):
    """(H_ref (m,), unwrapped phase of H_ref in deg (m,))."""
    href = response(rig, np.asarray(reference, dtype=float)[None, :], w, target)[0]
    return href, np.degrees(np.unwrap(np.angle(href)))


def exact_envelope(rig, omega_rad_s, target: str, reference=None) -> Envelope:
    """The closed-form envelope of the module docstring (``plant``, ``displacement_per_volt``)."""
    if target not in EXACT_TARGETS:
        raise ValueError(f"exact envelope only for {EXACT_TARGETS}, not {target!r}")
    w = np.asarray(omega_rad_s, dtype=float)
    lo, hi = rig.box.low_array, rig.box.high_array
    m = w.size
    q_lo, q_hi = (w / hi[1]) ** 2, (w / lo[1]) ** 2

    def d(q, z):
        return (1.0 - q) ** 2 + 4.0 * z**2 * q

    q_max = np.clip(1.0 - 2.0 * lo[2] ** 2, q_lo, q_hi)                 # |H| max: smallest d at zeta low
    z_hi = hi[2]
    q_min = np.where(d(q_lo, z_hi) >= d(q_hi, z_hi), q_lo, q_hi)        # |H| min: largest d at zeta high
    argmax = np.column_stack([np.full(m, hi[0]), w / np.sqrt(q_max), np.full(m, lo[2])])
    argmin = np.column_stack([np.full(m, lo[0]), w / np.sqrt(q_min), np.full(m, hi[2])])
    fixed_db = _db(_fixed_part(rig, w, target))
    mag_max = fixed_db + _db(argmax[:, 0]) - 10.0 * np.log10(d(q_max, lo[2]))
    mag_min = fixed_db + _db(argmin[:, 0]) - 10.0 * np.log10(d(q_min, z_hi))
    ref = rig.nominal() if reference is None else np.asarray(reference, dtype=float)
    href, ref_deg = _reference_phase(rig, ref, w, target)
    corners = np.array([[lo[0], wn, z] for wn in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    rel = np.degrees(np.angle(response(rig, corners, w, target) / href[None, :]))
    return Envelope(w, mag_min, mag_max, ref_deg + rel.min(axis=0), ref_deg + rel.max(axis=0),
                    argmin, argmax, "exact")


def _compass(f, u0: np.ndarray, h0: float, tol: float, max_iter: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """Maximise f(u, rows) per row of u0 (k, 3) in the unit cube by a bounded compass search
    (``rows``: which of the k problems each point of ``u`` belongs to)."""
    u = u0.copy()
    fu = f(u, np.arange(u.shape[0]))
    h = np.full(u.shape[0], h0)
    dirs = np.vstack([np.eye(3), -np.eye(3)])
    for _ in range(max_iter):
        act = np.flatnonzero(h > tol)
        if act.size == 0:
            break
        cand = np.clip(u[act, None, :] + h[act, None, None] * dirs[None, :, :], 0.0, 1.0)   # (a, 6, 3)
        fc = f(cand.reshape(-1, 3), np.repeat(act, 6)).reshape(act.size, 6)
        j = np.argmax(fc, axis=1)
        best = fc[np.arange(act.size), j]
        better = best > fu[act]
        mv = act[better]
        u[mv] = cand[better, j[better]]
        fu[mv] = best[better]
        h[act[~better]] *= 0.5
    return u, fu


def search_envelope(rig, omega_rad_s, target: str, reference=None, *, grid: tuple = (9, 33, 17),
                    starts: int = 2, tol: float = 1e-7) -> Envelope:
    """Envelope by dense grid plus bounded compass refinement (module docstring), any target."""
    w = np.asarray(omega_rad_s, dtype=float)
    m = w.size
    box = rig.box
    axes = [np.linspace(0.0, 1.0, int(k)) for k in grid]
    ug = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    ref = rig.nominal() if reference is None else np.asarray(reference, dtype=float)
    href, ref_deg = _reference_phase(rig, ref, w, target)
    hg = response(rig, box.from_unit_cube(ug), w, target)                     # (g, m)
    rel_g = np.angle(hg / href[None, :])
    grid_vals = {"mag_max": _db(hg), "mag_min": -_db(hg), "ph_max": rel_g, "ph_min": -rel_g}
    out = {}
    h0 = 1.0 / (max(int(k) for k in grid) - 1)
    for key, gv in grid_vals.items():
        top = np.argsort(-gv, axis=0)[:starts]                         # (starts, m) grid indices
        freq_idx = np.tile(np.arange(m), starts)
        u0 = ug[top.reshape(-1)]

        def f(u, rows, key=key, freq_idx=freq_idx):
            fi = freq_idx[rows]
            h = response(rig, box.from_unit_cube(u), w[fi][:, None], target)[:, 0]
            if key.startswith("mag"):
                v = _db(h)
            else:
                v = np.angle(h / href[fi])
            return v if key.endswith("max") else -v

        u, fu = _compass(f, u0, h0, tol)
        fu = fu.reshape(starts, m)
        pick = np.argmax(fu, axis=0)
        best_u = u.reshape(starts, m, 3)[pick, np.arange(m)]
        val = np.maximum(fu[pick, np.arange(m)], gv.max(axis=0))
        out[key] = (val, box.from_unit_cube(best_u))
    return Envelope(w, -out["mag_min"][0], out["mag_max"][0],
                    ref_deg - np.degrees(out["ph_min"][0]), ref_deg + np.degrees(out["ph_max"][0]),
                    out["mag_min"][1], out["mag_max"][1], "search")


def envelope(rig, omega_rad_s, target: str, reference=None, **search_options) -> Envelope:
    """The exact envelope where one exists (``plant``, ``displacement_per_volt``), else the search."""
    if target in EXACT_TARGETS:
        return exact_envelope(rig, omega_rad_s, target, reference)
    return search_envelope(rig, omega_rad_s, target, reference, **search_options)
