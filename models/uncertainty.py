"""The servo-valve uncertainty set of Eq. 7 as data: a box in (K_qi, omega_n, zeta).

Sampling strategies (grids, random draws, worst-case search) live in ``verification``;
this module only knows the box, its vertices and the two nominal plants the paper uses.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .servo_valve import SAMPLE_COLUMNS, SAMPLE_UNITS, as_samples

__all__ = ["UncertaintyBox"]


@dataclass(frozen=True)
class UncertaintyBox:
    """Axis-aligned parameter box, internal units (in^3/s/mA, rad/s, 1)."""

    low: tuple
    high: tuple
    names: tuple = SAMPLE_COLUMNS
    units: tuple = SAMPLE_UNITS
    sources: tuple = ("", "", "")

    def __post_init__(self):
        lo, hi = np.asarray(self.low, float), np.asarray(self.high, float)
        if lo.shape != (3,) or hi.shape != (3,):
            raise ValueError(f"box bounds must have 3 entries. Found: {lo.shape}, {hi.shape}")
        if np.any(~np.isfinite(lo)) or np.any(~np.isfinite(hi)) or np.any(lo > hi):
            raise ValueError(f"box bounds must be finite with low <= high. Found low={self.low}, high={self.high}")

    @property
    def low_array(self) -> np.ndarray:
        return np.asarray(self.low, dtype=float)

    @property
    def high_array(self) -> np.ndarray:
        return np.asarray(self.high, dtype=float)

    def vertices(self) -> np.ndarray:
        """The 8 extreme cases, (8, 3). Order: itertools.product over (low, high) per axis."""
        pts = [tuple(self.high[i] if b else self.low[i] for i, b in enumerate(bits))
               for bits in itertools.product((0, 1), repeat=3)]
        return np.array(pts, dtype=float)

    def vertex_labels(self) -> list[str]:
        """Labels like ``Kq-/wn+/z-`` in the order of :meth:`vertices`."""
        short = ("Kq", "wn", "z")
        return ["/".join(f"{short[i]}{'+' if b else '-'}" for i, b in enumerate(bits))
                for bits in itertools.product((0, 1), repeat=3)]

    def nominal_qft(self) -> np.ndarray:
        """The QFT nominal plant of Sec. 3.2: minimum flow gain, natural frequency and damping."""
        return self.low_array.copy()

    def nominal_mid(self) -> np.ndarray:
        """The lead design's nominal plant of Eq. 12: mid values of every parameter."""
        return 0.5 * (self.low_array + self.high_array)

    def contains(self, samples, rtol: float = 1e-12) -> np.ndarray:
        x = as_samples(samples)
        span = self.high_array - self.low_array
        tol = rtol * np.maximum(np.abs(self.high_array), 1.0) + 0 * span
        return np.all((x >= self.low_array - tol) & (x <= self.high_array + tol), axis=1)

    def from_unit_cube(self, u) -> np.ndarray:
        """Map points from the unit cube [0, 1]^3 into the box."""
        u = np.asarray(u, dtype=float)
        return self.low_array + u * (self.high_array - self.low_array)

    def to_unit_cube(self, x) -> np.ndarray:
        """Map points of the box (n, 3) to the unit cube: the inverse of :meth:`from_unit_cube`."""
        span = np.where(self.high_array > self.low_array, self.high_array - self.low_array, 1.0)
        return (as_samples(x) - self.low_array) / span
