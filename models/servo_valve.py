"""Load-actuator servo valve, Nam & Hong (2002) Eq. 7.

    Q_L(s) / i(s) = K_qi / ((s/omega_n)^2 + 2 zeta s/omega_n + 1)

K_qi in in^3/s/mA, omega_n in rad/s (the paper states Hz; the rig loader converts once),
zeta dimensionless.  All functions take a batch of samples, shape (n, 3), columns
``SAMPLE_COLUMNS``.
"""
from __future__ import annotations

import numpy as np

__all__ = ["SAMPLE_COLUMNS", "SAMPLE_UNITS", "as_samples", "valve_num_den", "valve_freqresp", "valve_poles"]

#: Column order of every sample array in the suite.
SAMPLE_COLUMNS = ("flow_gain", "natural_frequency", "damping")
#: Internal units of those columns.
SAMPLE_UNITS = ("in^3/s/mA", "rad/s", "1")


def as_samples(samples) -> np.ndarray:
    """Validate and return a float array of shape (n, 3)."""
    x = np.asarray(samples, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(
            "samples must have shape (n, 3) with columns "
            f"{SAMPLE_COLUMNS}. Found an array with shape: {x.shape}"
        )
    return x


def valve_num_den(samples) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 7 as coefficient batches: num (n, 1), den (n, 3) = [1, 2 zeta wn, wn^2] with num K_qi wn^2."""
    x = as_samples(samples)
    kq, wn, z = x[:, 0], x[:, 1], x[:, 2]
    num = (kq * wn**2)[:, None]
    den = np.stack([np.ones_like(wn), 2.0 * z * wn, wn**2], axis=1)
    return num, den


def valve_freqresp(samples, omega_rad_s) -> np.ndarray:
    """Q_L/i at j*omega for every sample: complex array (n, m), in^3/s/mA."""
    x = as_samples(samples)
    w = np.asarray(omega_rad_s, dtype=float)[None, :]
    kq, wn, z = x[:, 0:1], x[:, 1:2], x[:, 2:3]
    r = 1j * w / wn
    return kq / (r**2 + 2.0 * z * r + 1.0)


def valve_poles(samples) -> np.ndarray:
    """The two valve poles of every sample, (n, 2) complex, from the closed-form quadratic roots."""
    x = as_samples(samples)
    wn, z = x[:, 1], x[:, 2]
    disc = np.sqrt((z**2 - 1.0).astype(complex))
    return np.stack([wn * (-z + disc), wn * (-z - disc)], axis=1)
