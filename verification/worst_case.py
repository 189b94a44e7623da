"""Worst-case search: a bounded, deterministic optimiser over the uncertainty box.

Sampling (vertices, grids, random draws) only sees the points it draws; the worst case of a metric
can lie between them (an interior point, or inside an edge).  :func:`search` starts a bounded
Nelder-Mead search from each of the worst sampled points and returns the worst value found.

Ordering of "worse" (the objective that is minimised, in unit-cube coordinates of the box):

* an invalid sample (e.g. an unstable closed loop) is worse than every valid one; among invalid
  samples the one with the larger real part of the rightmost closed-loop pole is worse, so the
  search is drawn towards (and deeper into) instability;
* among valid samples, a smaller value is worse for ``sense="min"`` (e.g. bandwidth >= 35 Hz),
  a larger value for ``sense="max"`` (e.g. M-circle peak <= 2 dB).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlsq.models.servo_valve import as_samples
from dlsq.verification.checks.poles import rightmost_closed_loop_pole

__all__ = ["SearchResult", "search", "INVALID_PENALTY"]

#: Objective offset of an invalid sample: far beyond any valid metric value in any check's unit.
INVALID_PENALTY = 1.0e12


@dataclass(frozen=True)
class SearchResult:
    """The worst point found.  ``value``/``valid``/``at_rad_s``/``reason`` are the check's there."""

    sample: np.ndarray          # (3,) internal units
    value: float
    valid: bool
    at_rad_s: float | None
    evaluations: int            # check evaluations spent (starts included)
    start_value: float          # the check's value at the worst start
    improved: bool              # the search found a strictly worse point than every start
    reason: str | None = None   # why the worst point is invalid, if it is
    start_sample: np.ndarray | None = None


class _Objective:
    """Memoised single-point evaluation of the check plus the "worse" ordering."""

    def __init__(self, check, rig, target, options, sense, free, fixed_u):
        self.check, self.rig, self.target, self.options = check, rig, target, options
        self.sign = 1.0 if sense == "min" else -1.0
        self.free, self.fixed_u = free, fixed_u
        self.cache: dict = {}
        self.evaluations = 0

    def full_u(self, v) -> np.ndarray:
        u = self.fixed_u.copy()
        u[self.free] = np.clip(v, 0.0, 1.0)
        return u

    def point(self, u) -> dict:
        key = tuple(np.round(u, 12))
        if key not in self.cache:
            x = self.rig.box.from_unit_cube(u)[None, :]
            m = self.check(self.rig, x, target=self.target, options=self.options)
            self.evaluations += 1
            value, valid = float(m.values[0]), bool(m.valid[0])
            if valid:
                obj = self.sign * value
            else:
                growth = max(float(rightmost_closed_loop_pole(self.rig, x)[0].real), 0.0)
                obj = -INVALID_PENALTY - growth
            self.cache[key] = {
                "u": np.asarray(u, dtype=float), "objective": obj, "value": value, "valid": valid,
                "at": None if m.at_rad_s is None else float(m.at_rad_s[0]),
                "reason": None if m.reasons is None else m.reasons[0],
            }
        return self.cache[key]

    def __call__(self, v) -> float:
        return self.point(self.full_u(v))["objective"]


def search(check, rig, *, target: str, options: dict | None = None, sense: str,
           starts, max_evaluations: int = 400) -> SearchResult:
    """Bounded worst-case search of ``check`` over ``rig.box`` from each row of ``starts`` (k, 3).

    Each start runs ``scipy.optimize.minimize(method="Nelder-Mead", bounds=[0, 1]^d)`` in the unit
    cube of the box's non-degenerate axes (an axis with low == high, i.e. a parameter slice, is held
    fixed), with an initial simplex of steps of 0.25 towards the inside of the box, until the
    budget share ``max_evaluations / k`` of that start is spent or the simplex has shrunk to
    1e-4 of the box.  The ordering of "worse" is in the module docstring.  Deterministic: same
    inputs, same result.  ``check`` is a ``CheckSpec`` (``verification.registry.get_check``).
    """
    import scipy.optimize      # here, not at import: ~0.15 s of every CLI start, and most runs never search

    if sense not in ("min", "max"):
        raise ValueError(f"search: sense must be 'min' or 'max'. Found: {sense!r}")
    x0 = as_samples(starts)
    if x0.shape[0] == 0:
        raise ValueError("search: at least one start point is needed")
    box = rig.box
    u0 = np.clip(box.to_unit_cube(x0), 0.0, 1.0)
    free = np.flatnonzero(box.high_array > box.low_array)
    obj = _Objective(check, rig, target, dict(options or {}), sense, free, u0[0].copy())
    start_points = [obj.point(u) for u in u0]
    worst_start = min(start_points, key=lambda p: p["objective"])
    best = worst_start
    if free.size:
        budget = max(int(max_evaluations) - obj.evaluations, 0)
        per_start = max(budget // len(start_points), free.size + 2) if budget else 0
        for p in start_points:
            if obj.evaluations >= max_evaluations or per_start == 0:
                break
            obj.fixed_u = p["u"].copy()
            v0 = p["u"][free]
            step = np.where(v0 > 0.5, -0.25, 0.25)
            simplex = np.vstack([v0] + [v0 + np.eye(free.size)[i] * step[i] for i in range(free.size)])
            limit = min(per_start, max_evaluations - obj.evaluations)
            res = scipy.optimize.minimize(
                obj, v0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * free.size,
                options={"initial_simplex": simplex, "maxfev": limit, "xatol": 1e-4, "fatol": 0.0})
            cand = obj.point(obj.full_u(res.x))
            found = min(obj.cache.values(), key=lambda q: q["objective"])
            for q in (cand, found):
                if q["objective"] < best["objective"]:
                    best = q
    return SearchResult(
        sample=box.from_unit_cube(best["u"]), value=best["value"], valid=best["valid"], at_rad_s=best["at"],
        evaluations=obj.evaluations, start_value=worst_start["value"],
        improved=best["objective"] < worst_start["objective"], reason=best["reason"],
        start_sample=box.from_unit_cube(worst_start["u"]))
