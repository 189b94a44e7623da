#!/usr/bin/env python3
"""Make the SYNTHETIC PRBS test log of the measured-data example (not a rig measurement).

The file imitates the model check of Nam & Hong (2002), Fig. 5: load-actuator displacement per
volt, excited with a band-limited PRBS of 1.8 V peak to peak.  It is generated from the rig model
itself at one interior point of the servo-valve box, with measurement noise, so a requirement
using it demonstrates the data path (CSV -> H1 estimate -> envelope comparison) and proves nothing
about any hardware.

Parameter set (all written into the CSV's companion note in docs/model-validation.md):

- rig ``nam-hong-2002``; path ``displacement_per_volt`` (Y_P/u, in/V, boundary condition in
  ``models/load_actuator.py``);
- valve point K_qi = 2.0 in^3/s/mA, omega_n = 55 Hz, zeta = 0.7 (inside the Eq. 7 box);
- PRBS: maximal-length 16-bit LFSR (x^16 + x^15 + x^13 + x^4 + 1, period 65,535 bits) clocked at
  1 kHz, levels +-0.9 V, one sample per bit at 1 kHz, read as the band-limited signal whose samples
  these are (content up to the 500 Hz Nyquist frequency of the log; the paper's PRBS is
  band-limited to 1 kHz);
- response: the exact periodic steady state of the continuous model to that input over one LFSR
  period (FFT of the period, times H(j omega_k), inverse FFT), so no start-up transient and no
  discretisation error; the log is its first RECORD_S seconds (shorter than the period, so the
  excitation looks random to the Welch segments, as a real PRBS test does);
- noise: white Gaussian, standard deviation 10 micro-inch on the displacement (a displacement
  sensor's noise floor) and 0.5 mV on the command; numpy.random.default_rng(SEED);
- record 24 s (24,000 rows), columns time_s, command_v, displacement_in; the requirement
  (examples/measured/requirements/DLS-VAL-001.yaml) uses 4 s Welch segments (11 averages).

Usage:
    python3 scripts/make_synthetic_prbs.py [--out examples/measured/data/synthetic-prbs-displacement.csv]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from dlsq.models.rig import load_rig
from dlsq.verification.envelope import response

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "examples" / "measured" / "data" / "synthetic-prbs-displacement.csv"

RIG = "nam-hong-2002"
TARGET = "displacement_per_volt"
VALVE_POINT = (2.0, 55.0, 0.7)         # K_qi in^3/s/mA, omega_n Hz, zeta
SAMPLE_RATE_HZ = 1000.0
PRBS_CLOCK_HZ = 1000.0
PRBS_LEVEL_V = 0.9                     # +-0.9 V: 1.8 V peak to peak
RECORD_S = 24.0
OUTPUT_NOISE_IN = 1.0e-5
INPUT_NOISE_V = 0.0005
SEED = 20021


def prbs() -> np.ndarray:
    """One period (65,535 bits) of the 16-bit Fibonacci LFSR x^16 + x^15 + x^13 + x^4 + 1, as +-1."""
    state = 0xACE1
    out = np.empty(65535)
    for k in range(out.size):
        bit = (state ^ (state >> 1) ^ (state >> 3) ^ (state >> 12)) & 1
        state = (state >> 1) | (bit << 15)
        out[k] = 1.0 if state & 1 else -1.0
    return out


def periodic_response(h_of_omega, u: np.ndarray, fs: float) -> np.ndarray:
    """Exact periodic steady state of a continuous system H to the band-limited periodic input u."""
    n = u.size
    w = 2.0 * np.pi * np.fft.rfftfreq(n, 1.0 / fs)
    return np.fft.irfft(h_of_omega(w) * np.fft.rfft(u), n)


def make(rig_name: str = RIG, target: str = TARGET, point=VALVE_POINT, seed: int = SEED) -> dict:
    rig = load_rig(rig_name)
    x = np.array([point[0], 2.0 * np.pi * point[1], point[2]])
    hold = int(round(SAMPLE_RATE_HZ / PRBS_CLOCK_HZ))
    u1 = PRBS_LEVEL_V * np.repeat(prbs(), hold)
    y1 = periodic_response(lambda w: response(rig, x[None, :], w, target)[0], u1, SAMPLE_RATE_HZ)
    n = int(round(RECORD_S * SAMPLE_RATE_HZ))
    u, y = u1[:n], y1[:n]
    rng = np.random.default_rng(seed)
    y_noisy = y + OUTPUT_NOISE_IN * rng.standard_normal(n)
    u_noisy = u + INPUT_NOISE_V * rng.standard_normal(n)
    return {"time_s": np.arange(n) / SAMPLE_RATE_HZ, "command_v": u_noisy, "displacement_in": y_noisy}


def write_csv(path: Path, columns: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    rows = np.column_stack([columns[k] for k in names])
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(names) + "\n")
        for r in rows:
            fh.write(f"{r[0]:.3f},{r[1]:.5f},{r[2]:.7f}\n")
    tmp.replace(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    write_csv(args.out, make())
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes, SYNTHETIC data from the model)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
