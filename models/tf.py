"""Rational transfer functions built from the paper's factored forms, and batch polynomial algebra.

Coefficients are always in descending powers of s with s in rad/s (the ``results.json``
contract).  Batch arrays have shape ``(n_samples, degree + 1)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "RationalTF", "first_order", "second_order", "poly_from_factors",
    "polyval_batch", "polymul_batch", "polyadd_batch", "controllable_canonical",
]


def first_order(corner_rad_s: float) -> np.ndarray:
    """(s/a + 1) as coefficients."""
    return np.array([1.0 / corner_rad_s, 1.0])


def second_order(wn_rad_s: float, zeta: float) -> np.ndarray:
    """(s^2/wn^2 + 2 zeta s/wn + 1) as coefficients."""
    return np.array([1.0 / wn_rad_s**2, 2.0 * zeta / wn_rad_s, 1.0])


def poly_from_factors(factors) -> np.ndarray:
    out = np.array([1.0])
    for f in factors:
        out = np.polymul(out, np.asarray(f, dtype=float))
    return out


@dataclass(frozen=True)
class RationalTF:
    """A fixed (not uncertain) transfer function num(s)/den(s), s in rad/s."""

    num: tuple
    den: tuple
    name: str = ""
    source: str = ""

    @classmethod
    def from_factors(cls, gain: float, zeros, poles, name: str = "", source: str = "") -> "RationalTF":
        num = gain * poly_from_factors(zeros)
        den = poly_from_factors(poles)
        return cls(tuple(float(c) for c in num), tuple(float(c) for c in den), name, source)

    @property
    def num_array(self) -> np.ndarray:
        return np.asarray(self.num, dtype=float)

    @property
    def den_array(self) -> np.ndarray:
        return np.asarray(self.den, dtype=float)

    def dc_gain(self) -> float:
        return self.num[-1] / self.den[-1]

    def freqresp(self, omega_rad_s) -> np.ndarray:
        s = 1j * np.asarray(omega_rad_s, dtype=float)
        return np.polyval(self.num_array, s) / np.polyval(self.den_array, s)

    def to_control(self):
        import control

        return control.tf(list(self.num), list(self.den))


def controllable_canonical(num, den) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(A, b, c, d) of the controllable canonical form of the proper num/den (descending powers,
    den[0] != 0): both divided by den[0], num then padded to den's length; A's first row -den[1:],
    ones below its diagonal; b = e_1; c = num[1:] - num[0] den[1:]; d = num[0].  b and c are 1-D;
    a constant den gives no states (A is 0 x 0)."""
    num, den = np.asarray(num, dtype=float), np.asarray(den, dtype=float)
    if num.size > den.size:
        raise ValueError("Improper transfer function. `num` is longer than `den`.")
    num, den = num / den[0], den / den[0]
    num = np.concatenate([np.zeros(den.size - num.size), num])
    n = den.size - 1
    a, b = np.zeros((n, n)), np.zeros(n)
    if n:
        a[0, :] = -den[1:]
        a[1:, :-1] = np.eye(n - 1)
        b[0] = 1.0
    return a, b, num[1:] - num[0] * den[1:], float(num[0])


def _as2d(c) -> np.ndarray:
    c = np.asarray(c, dtype=float)
    return c[None, :] if c.ndim == 1 else c


def polyval_batch(coefs, s) -> np.ndarray:
    """Evaluate each row of ``coefs`` (n, k) at every point of ``s`` (m,): result (n, m). Horner."""
    c = _as2d(coefs)
    s = np.asarray(s)
    out = np.zeros((c.shape[0], s.size), dtype=np.result_type(c, s, complex))
    for k in range(c.shape[1]):
        out = out * s[None, :] + c[:, k : k + 1]
    return out


def polymul_batch(a, b) -> np.ndarray:
    """Row-wise polynomial product; a single row broadcasts against a batch."""
    a, b = _as2d(a), _as2d(b)
    n = max(a.shape[0], b.shape[0])
    if 0 in (a.shape[0], b.shape[0]):
        n = 0                     # an empty batch stays empty (no broadcasting of a single row)
    a = np.broadcast_to(a, (n, a.shape[1])) if a.shape[0] != n else a
    b = np.broadcast_to(b, (n, b.shape[1])) if b.shape[0] != n else b
    out = np.zeros((n, a.shape[1] + b.shape[1] - 1))
    for j in range(b.shape[1]):
        out[:, j : j + a.shape[1]] += a * b[:, j : j + 1]
    return out


def polyadd_batch(a, b) -> np.ndarray:
    """Row-wise polynomial sum, aligned at the constant term."""
    a, b = _as2d(a), _as2d(b)
    k = max(a.shape[1], b.shape[1])
    n = max(a.shape[0], b.shape[0])
    out = np.zeros((n, k))
    out[:, k - a.shape[1]:] += a
    out[:, k - b.shape[1]:] += b
    return out
