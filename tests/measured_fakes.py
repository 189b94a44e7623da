"""Synthetic measured data for the measured-data tests, generated from the models.

The responses come from the rig's coefficient polynomials (``Rig.loops`` for P and T,
``models.load_actuator.displacement_num_den`` for Y_P/u) evaluated with numpy.polyval, not from
the factor-wise code the envelope uses, so a test compares two independent evaluations.
"""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from dlsq.models.load_actuator import displacement_num_den

__all__ = ["INTERIOR", "coefficient_response", "frf_csv", "prbs_log", "write_rows", "measured_req"]

#: An interior point of the Eq. 7 box: K_qi in^3/s/mA, omega_n rad/s, zeta.
INTERIOR = np.array([2.05, 2.0 * np.pi * 57.0, 0.73])


def _horner(c, s):
    out = np.zeros((c.shape[0], s.size), dtype=complex)
    for k in range(c.shape[1]):
        out = out * s[None, :] + c[:, k:k + 1]
    return out


def coefficient_response(rig, x, omega_rad_s, target: str) -> np.ndarray:
    """H(j omega) from num/den coefficients (descending powers of s, rad/s): one sample (3,) -> (m,),
    a batch (n, 3) -> (n, m)."""
    x = np.asarray(x, dtype=float)
    xs = np.atleast_2d(x)
    if target == "displacement_per_volt":
        num, den = displacement_num_den(rig.actuator, xs)
    else:
        lp = rig.loops(xs)
        num, den = {"plant": (lp.plant_num, lp.plant_den), "closed_loop": (lp.closed_num, lp.closed_den)}[target]
    s = 1j * np.asarray(omega_rad_s, dtype=float).ravel()
    h = _horner(num, s) / _horner(den, s)
    return h[0] if x.ndim == 1 else h


def write_rows(path: Path, header, rows) -> Path:
    path.write_text(",".join(header) + "\n" + "".join(",".join(str(c) for c in r) + "\n" for r in rows))
    return path


def frf_csv(path: Path, rig, target="plant", x=INTERIOR, *, offset_db=0.0, noise_db=0.03, noise_deg=0.2,
            f_hz=None, seed=0, coherence=None) -> Path:
    """An FRF file of ``target`` at ``x`` with Gaussian noise on magnitude and phase."""
    rng = np.random.default_rng(seed)
    f = np.logspace(np.log10(0.5), np.log10(200.0), 120) if f_hz is None else np.asarray(f_hz)
    h = coefficient_response(rig, x, 2 * np.pi * f, target)
    mag = 20 * np.log10(np.abs(h)) + offset_db + noise_db * rng.standard_normal(f.size)
    ph = np.degrees(np.angle(h)) + noise_deg * rng.standard_normal(f.size)
    header = ["frequency_hz", "magnitude_db", "phase_deg"] + (["coherence"] if coherence is not None else [])
    cols = [f, mag, ph] + ([np.broadcast_to(coherence, f.shape)] if coherence is not None else [])
    return write_rows(path, header, [[repr(float(v)) for v in r] for r in zip(*cols)])


def prbs_log(path: Path, rig, target="closed_loop", x=INTERIOR, *, fs=1000.0, duration_s=20.0, level=0.9,
             noise=0.002, seed=1, names=("time_s", "command", "response")) -> Path:
    """A random binary (PRBS-like) input of +-level, and the target's exact periodic steady-state
    response to the band-limited signal with those samples (FFT over a period 3x the record, of
    which the first ``duration_s`` are kept), output noise of ``noise`` x the output RMS."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * fs)
    u_all = level * np.where(rng.random(3 * n) < 0.5, -1.0, 1.0)
    w = 2 * np.pi * np.fft.rfftfreq(u_all.size, 1.0 / fs)
    y_all = np.fft.irfft(coefficient_response(rig, x, w, target) * np.fft.rfft(u_all), u_all.size)
    u, y = u_all[:n], y_all[:n]
    y = y + noise * np.sqrt(np.mean(y**2)) * rng.standard_normal(n)
    t = np.arange(n) / fs
    return write_rows(path, names, [[repr(float(a)), repr(float(b)), repr(float(c))] for a, b, c in zip(t, u, y)])


def measured_req(folder: Path, rid="DLS-MEA-001", *, of="plant", file="data.csv", kind="frf", input=None,
                 output=None, value=0.3, options="{band_hz: [1, 100]}", extra="") -> Path:
    cols = "".join(f", {k}: {v}" for k, v in (("input", input), ("output", output)) if v is not None)
    text = textwrap.dedent(f"""\
        id: {rid}
        title: Measured response within the model envelope
        text: The measured response shall lie within {value} dB of the model envelope.
        source: Nam & Hong 2002, Fig. 5
        verification:
          method: test
          check: measured_frf
          of: {of}
          data: {{file: {file}, kind: {kind}{cols}}}
          criterion: {{op: "<=", value: {value}, unit: dB}}
          scope: {{nominal: true, vertices: false}}
          options: {options}
        """) + extra
    p = folder / f"{rid}.yaml"
    p.write_text(text)
    return p
