"""Measured rig data for ``method: test`` requirements: reading, validation, H1 estimation.

A requirement names its data in ``verification.data`` (:class:`MeasuredData`):

- ``kind: frf``: a CSV file with a header row and the columns ``frequency_hz``, ``magnitude_db``,
  ``phase_deg`` and, optionally, ``coherence`` (other columns are ignored).  Frequencies strictly
  increasing and >= 0.
- ``kind: time_series``: a CSV file with a header row, a uniformly sampled ``time_s`` column and
  the ``input`` and ``output`` columns the requirement names.  The frequency response is estimated
  with the H1 estimator H1(f) = S_xy(f) / S_xx(f) and the coherence
  gamma^2(f) = |S_xy|^2 / (S_xx S_yy), spectra by Welch's method (``scipy.signal.csd`` /
  ``scipy.signal.welch``): Hann windows of ``nperseg`` samples, 50 % overlap (``noverlap`` =
  floor(nperseg/2)), mean removed per segment.  nperseg = ceil(fs * segment_s), where
  ``segment_s`` defaults to 2/f_lo (f_lo the band's lowest frequency: bin spacing <= f_lo/2, so
  f_lo is at least the second bin, clear of the DC bins the Hann window leaks into).  A record is
  too short unless it holds ``min_averages`` segments at that overlap:
  N >= nperseg + (min_averages - 1) (nperseg - noverlap).

Time is uniform when every time stamp is within 1 % of a sample interval of t_0 + k dt,
dt = (t_end - t_0)/(N - 1).  Every problem is an :class:`dlsq.models.errors.Issue` naming the file,
the line and the column; :func:`read_measured` raises them together as one ``InputError`` (exit
code 2 at the command line), before any computation on the rig.
"""
from __future__ import annotations

import csv
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from dlsq.models.errors import InputError, Issue

__all__ = ["MeasuredData", "MeasuredFRF", "read_measured", "segment_samples", "h1_estimate",
           "FRF_COLUMNS", "TIME_COLUMN", "UNIFORM_TOLERANCE", "OVERLAP"]

FRF_COLUMNS = ("frequency_hz", "magnitude_db", "phase_deg")
COHERENCE_COLUMN = "coherence"
TIME_COLUMN = "time_s"
#: Allowed deviation of a time stamp from the uniform grid, as a fraction of the sample interval.
UNIFORM_TOLERANCE = 0.01
#: Segment overlap of the Welch averages.
OVERLAP = 0.5


class MeasuredData(BaseModel):
    """``verification.data`` of a requirement: which measured file, of what kind, which columns."""

    model_config = ConfigDict(strict=True, frozen=True, extra="forbid")
    file: str = Field(min_length=1, description="CSV file, relative to the requirement file")
    kind: Literal["frf", "time_series"] = Field(
        description="frf: columns frequency_hz, magnitude_db, phase_deg [, coherence]; "
                    "time_series: time_s and the input and output columns")
    input: str | None = Field(None, min_length=1, description="time_series: column of the input (command) signal")
    output: str | None = Field(None, min_length=1, description="time_series: column of the output (response) signal")
    synthetic: bool = Field(False, description="true: the data are synthetic (made from a model, not measured on "
                                               "a rig); every record and verdict resting on them says 'synthetic'")


@dataclass(frozen=True)
class MeasuredFRF:
    """A measured frequency response, whatever its origin.  Arrays (m,) in increasing frequency."""

    file: str
    sha256: str
    kind: str
    frequency_hz: np.ndarray
    magnitude_db: np.ndarray
    phase_deg: np.ndarray
    coherence: np.ndarray | None       # None: the file gave none (all bins are used)
    estimator: str                     # how the response was obtained (for the report)
    sample_rate_hz: float | None = None
    nperseg: int | None = None
    averages: int | None = None


def segment_samples(sample_rate_hz: float, segment_s: float) -> int:
    """nperseg = ceil(fs * segment_s) (at least 8); a hair of rounding slack (1e-9) so that
    fs * segment_s = 8190.000000001 stays 8190."""
    return max(8, math.ceil(sample_rate_hz * segment_s - 1e-9))


def _averages(n: int, nperseg: int) -> int:
    step = nperseg - int(nperseg * OVERLAP)
    return 0 if n < nperseg else 1 + (n - nperseg) // step


def h1_estimate(x, y, sample_rate_hz: float, nperseg: int):
    """(f Hz, H1 = S_xy/S_xx, coherence) by Welch averaging (Hann, 50 % overlap, mean removed)."""
    kw = dict(fs=sample_rate_hz, window="hann", nperseg=nperseg, noverlap=int(nperseg * OVERLAP),
              detrend="constant")
    from scipy import signal                  # here, not at import: scipy.signal costs ~1 s to import

    f, sxx = signal.welch(x, **kw)
    _, syy = signal.welch(y, **kw)
    _, sxy = signal.csd(x, y, **kw)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = sxy / sxx
        coh = np.abs(sxy) ** 2 / (sxx * syy)
    return f, h, np.clip(np.nan_to_num(coh, nan=0.0), 0.0, 1.0)


class _Table:
    """A CSV file read into named float columns, every problem an Issue with file, line, column."""

    def __init__(self, path: Path, raw: bytes, required: tuple, optional: tuple = ()):
        self.file = str(path)
        self.issues: list[Issue] = []
        self.columns: dict[str, np.ndarray] = {}
        self.lines: np.ndarray = np.zeros(0, dtype=int)
        text = raw.decode("utf-8-sig", errors="replace")
        rows = [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines()))]
        rows = [(ln, r) for ln, r in rows if r and not (len(r) == 1 and not r[0].strip())]
        if not rows:
            self._err(1, "header", "empty file", None, f"a header row with columns {', '.join(required)}")
            return
        hline, header = rows[0]
        names = [h.strip() for h in header]
        missing = [c for c in required if c not in names]
        for c in missing:
            self._err(hline, f"column '{c}'", "missing column", ", ".join(names),
                      f"a header with columns {', '.join(required)}")
        dup = sorted({c for c in names if names.count(c) > 1 and c in required + optional})
        for c in dup:
            self._err(hline, f"column '{c}'", "column given twice", ", ".join(names), "each column once")
        if missing or dup:
            return
        want = [c for c in required + optional if c in names]
        idx = {c: names.index(c) for c in want}
        data = rows[1:]
        if not data:
            self._err(hline, "rows", "no data rows after the header", None, "at least one row of numbers")
            return
        vals = {c: np.empty(len(data)) for c in want}
        for k, (ln, r) in enumerate(data):
            if len(r) != len(names):
                self._err(ln, "row", f"has {len(r)} cells, the header has {len(names)}", ",".join(r),
                          f"{len(names)} comma-separated cells")
                continue
            for c in want:
                cell = r[idx[c]].strip()
                try:
                    v = float(cell)
                except ValueError:
                    v = math.nan
                    self._err(ln, f"column '{c}'", "not a number", cell, "a finite number")
                    continue
                if not math.isfinite(v):
                    self._err(ln, f"column '{c}'", "not a finite number", cell, "a finite number (no NaN or inf)")
                vals[c][k] = v
            if len(self.issues) > 50:
                self._err(ln, "rows", "too many problems, stopped reading", None, None)
                return
        self.columns = vals
        self.lines = np.array([ln for ln, _ in data])

    def _err(self, line, column, message, value, expected):
        self.issues.append(Issue(self.file, line, column, message, value, expected))


def _read_frf(path: Path, raw: bytes, sha: str, band_hz) -> tuple[MeasuredFRF | None, list[Issue]]:
    t = _Table(path, raw, FRF_COLUMNS, (COHERENCE_COLUMN,))
    if t.issues:
        return None, t.issues
    f = t.columns["frequency_hz"]
    bad = np.flatnonzero(np.diff(f) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        t._err(int(t.lines[k]), "column 'frequency_hz'", "frequencies not strictly increasing", f"{f[k]:g}",
               f"> {f[k - 1]:g} (the previous row): rows sorted by frequency, each once")
    if f[0] < 0:
        t._err(int(t.lines[0]), "column 'frequency_hz'", "negative frequency", f"{f[0]:g}", ">= 0")
    coh = t.columns.get(COHERENCE_COLUMN)
    if coh is not None:
        out = np.flatnonzero((coh < 0) | (coh > 1))
        if out.size:
            k = int(out[0])
            t._err(int(t.lines[k]), f"column '{COHERENCE_COLUMN}'", "coherence outside [0, 1]", f"{coh[k]:g}",
                   "0 <= coherence <= 1")
    if not np.any((f >= band_hz[0]) & (f <= band_hz[1])):
        t._err(int(t.lines[0]), "column 'frequency_hz'", "no frequency inside the band",
               f"{f[0]:g} .. {f[-1]:g} Hz", f"at least one row with {band_hz[0]:g} <= frequency_hz <= {band_hz[1]:g}")
    if t.issues:
        return None, t.issues
    return MeasuredFRF(str(path), sha, "frf", f, t.columns["magnitude_db"], t.columns["phase_deg"], coh,
                       "frequency response as given in the file"), []


def _read_time_series(path: Path, raw: bytes, sha: str, data: MeasuredData, band_hz, segment_s: float | None,
                      min_averages: int) -> tuple[MeasuredFRF | None, list[Issue]]:
    t = _Table(path, raw, tuple(dict.fromkeys((TIME_COLUMN, data.input, data.output))))
    if t.issues:
        return None, t.issues
    ts = t.columns[TIME_COLUMN]
    n = ts.size
    if n < 2:
        t._err(int(t.lines[0]), f"column '{TIME_COLUMN}'", "a time series needs at least 2 rows", n, ">= 2 rows")
        return None, t.issues
    dts = np.diff(ts)
    bad = np.flatnonzero(dts <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        t._err(int(t.lines[k]), f"column '{TIME_COLUMN}'", "time does not increase", f"{ts[k]:.9g}",
               f"> {ts[k - 1]:.9g} (the previous row)")
        return None, t.issues
    dt = (ts[-1] - ts[0]) / (n - 1)
    dev = np.abs(ts - (ts[0] + dt * np.arange(n)))
    k = int(np.argmax(dev))
    if dev[k] > UNIFORM_TOLERANCE * dt:
        t._err(int(t.lines[k]), f"column '{TIME_COLUMN}'", "time is not uniformly sampled", f"{ts[k]:.9g}",
               f"{ts[0] + dt * k:.9g} (t_0 + k dt, dt = {dt:.6g} s, within {UNIFORM_TOLERANCE:g} dt)")
        return None, t.issues
    fs = 1.0 / dt
    f_lo = float(band_hz[0])
    nperseg = segment_samples(fs, segment_s if segment_s else 2.0 / f_lo)
    need = nperseg + (min_averages - 1) * (nperseg - int(nperseg * OVERLAP))
    if n < need:
        t._err(int(t.lines[-1]), f"column '{TIME_COLUMN}'", "record too short for the band's lowest frequency",
               f"{n} samples ({n * dt:.4g} s)",
               f">= {need} samples ({need * dt:.4g} s): {min_averages} Hann segments of {nperseg} samples "
               f"({nperseg * dt:.4g} s, bin spacing {fs / nperseg:.4g} Hz for {f_lo:g} Hz) at 50 % overlap")
        return None, t.issues
    if band_hz[1] > fs / 2:
        t._err(int(t.lines[0]), f"column '{TIME_COLUMN}'", "sampled too slowly for the band",
               f"{fs:.6g} Hz", f"a sample rate above 2 x {band_hz[1]:g} Hz (the band's highest frequency)")
        return None, t.issues
    f, h, coh = h1_estimate(t.columns[data.input], t.columns[data.output], fs, nperseg)
    with np.errstate(divide="ignore"):
        mag = 20.0 * np.log10(np.abs(h))
    est = (f"H1 = S_xy/S_xx, Welch: Hann, {nperseg} samples ({nperseg * dt:.4g} s) per segment, "
           f"50 % overlap, {_averages(n, nperseg)} averages, fs = {fs:.6g} Hz")
    return MeasuredFRF(str(path), sha, "time_series", f, mag, np.degrees(np.angle(h)), coh, est, fs, nperseg,
                       _averages(n, nperseg)), []


def read_measured(path, data: MeasuredData, *, band_hz=(1.0, 100.0), segment_s: float | None = None,
                  min_averages: int = 3) -> MeasuredFRF:
    """Read and validate a measured-data file; estimate the FRF of a time series (module docstring).

    Raises :class:`InputError` with every problem found (file, line, column, value, expected)."""
    p = Path(path)
    if not p.is_file():
        raise InputError([Issue(str(p), None, "verification.data.file", "data file not found", str(p),
                                "an existing CSV file (the path is relative to the requirement file)")])
    raw = p.read_bytes()
    sha = hashlib.sha256(raw).hexdigest()
    if data.kind == "frf":
        rec, issues = _read_frf(p, raw, sha, band_hz)
    else:
        rec, issues = _read_time_series(p, raw, sha, data, band_hz, segment_s, int(min_averages))
    if issues:
        raise InputError(issues)
    return rec
