"""Model validation against rig test data: a measured frequency response against the model's
uncertainty envelope (Nam & Hong 2002, Fig. 5: displacement per volt of the load actuator,
measured with a band-limited PRBS and compared with the extreme analytic cases, 1-100 Hz).

Reading and estimation: ``verification.measured_data``; the envelope over the continuous box:
``verification.envelope``.  ``requirement_data_issues`` is the loader's hook: it resolves and
validates a requirement's data file when the requirement set is loaded, before any computation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dlsq.models.errors import InputError, Issue
from dlsq.models.parameters import IssueCollector
from dlsq.verification.envelope import Envelope, envelope, response
from dlsq.verification.measured_data import MeasuredFRF, read_measured
from dlsq.verification.registry import Domain, Metric, Option, register

__all__ = ["measured_frf", "Comparison", "compare", "read_for", "requirement_data_issues",
           "measured_evidence", "MEASURED_TARGETS"]

MEASURED_TARGETS = ("plant", "closed_loop", "displacement_per_volt")
_TWO_PI = 2.0 * math.pi
_UNITS = {"plant": "lbf/V", "closed_loop": "lbf/lbf", "displacement_per_volt": "in/V"}


@dataclass(frozen=True)
class Comparison:
    """The measured response against the envelope, on the measured frequencies in the band."""

    frequency_hz: np.ndarray          # in-band measured frequencies (m,)
    used: np.ndarray                  # (m,) bool: coherence >= threshold (all True without coherence)
    magnitude_db: np.ndarray
    phase_deg: np.ndarray             # measured phase, shifted by whole turns next to the envelope
    coherence: np.ndarray | None
    envelope: Envelope
    excursion_db: np.ndarray          # (m,) distance outside the magnitude envelope, 0 inside
    phase_excursion_deg: np.ndarray   # (m,) distance outside the phase envelope, 0 inside
    value_db: float                   # max excursion over the used bins (NaN if none is used)
    at_hz: float                      # where it is attained
    phase_value_deg: float
    excluded: int                     # in-band bins left out for low coherence

    @property
    def bins_used(self) -> int:
        return int(np.count_nonzero(self.used))


def compare(rig, record: MeasuredFRF, target: str, band_hz, coherence_min: float, **envelope_options) -> Comparison:
    """Excursions of ``record`` outside the ``target`` envelope of ``rig`` within ``band_hz``."""
    f = record.frequency_hz
    band = (f >= band_hz[0]) & (f <= band_hz[1]) & (f > 0)
    fb = f[band]
    coh = record.coherence[band] if record.coherence is not None else None
    used = np.ones(fb.size, dtype=bool) if coh is None else coh >= coherence_min
    env = envelope(rig, _TWO_PI * fb, target, **envelope_options)
    mag = record.magnitude_db[band]
    exc = np.maximum(np.maximum(env.mag_db_min - mag, mag - env.mag_db_max), 0.0)
    centre = 0.5 * (env.phase_deg_min + env.phase_deg_max)
    ph = record.phase_deg[band]
    ph = ph - 360.0 * np.round((ph - centre) / 360.0)
    pexc = np.maximum(np.maximum(env.phase_deg_min - ph, ph - env.phase_deg_max), 0.0)
    if used.any():
        k = np.flatnonzero(used)[int(np.argmax(exc[used]))]
        value, at = float(exc[k]), float(fb[k])
        pval = float(pexc[used].max())
    else:
        value = at = pval = math.nan
    return Comparison(fb, used, mag, ph, coh, env, exc, pexc, value, at, pval,
                      int(np.count_nonzero(~used)))


def read_for(data, options) -> MeasuredFRF:
    """The measured FRF of a resolved ``verification.data`` with the check's options."""
    seg = float(options.get("segment_s", 0.0)) or None
    return read_measured(data.file, data, band_hz=tuple(options["band_hz"]), segment_s=seg,
                         min_averages=int(options["min_averages"]))


@register("measured_frf", unit="dB", targets=MEASURED_TARGETS, kind="measured", data=True,
          figures={"closed_loop": ("bode",)}, options={
    "band_hz": Option(tuple, (1.0, 100.0), "frequency band [low, high] of the comparison, Hz (Fig. 5: 1-100 Hz)",
                      domain=Domain(gt=0, band=True)),
    "coherence_min": Option(float, 0.9, "bins with a lower coherence are left out (and counted)",
                            domain=Domain(ge=0, le=1)),
    "segment_s": Option(float, 0.0, "time series: Welch segment length, s (0: 2 / band low)", domain=Domain(ge=0)),
    "min_averages": Option(int, 3, "time series: least number of 50 %-overlapping Hann segments the record "
                                   "must hold", domain=Domain(ge=1)),
})
def measured_frf(rig, samples, *, target, options, data) -> Metric:
    """Largest distance (dB) of the measured magnitude outside the model's envelope over the whole box, in the band.

    Definition: the measured response H_m (``verification.data``: an FRF file, or a time series
    estimated with H1 = S_xy/S_xx by Welch averaging with Hann windows at 50 % overlap, see
    ``verification.measured_data``) is compared at each measured frequency f in ``band_hz`` whose
    coherence is >= ``coherence_min`` with the envelope [min, max] over the continuous
    servo-valve box (Eq. 7) of 20 log10|H(j 2 pi f)| of the target: ``plant`` P = F/u (lbf/V),
    ``closed_loop`` T = F L/(1+L), ``displacement_per_volt`` Y_P/u (in/V, Fig. 5; boundary condition
    in ``models.load_actuator``).  The envelope is exact for the plant and displacement paths and a
    dense grid plus bounded compass refinement for the closed loop (``verification.envelope``).
    Value: max over the used bins of max(lo - |H_m|dB, |H_m|dB - hi, 0); 0 when the measurement
    lies inside.  The envelope covers the whole box, so every sample of the scope gets the same value.
    ``at_rad_s``: the frequency of the largest excursion.  Invalid: no in-band bin reaches the
    coherence threshold.  Extra: ``phase_excursion_deg`` (the same distance for the phase, measured
    phase taken modulo 360 deg next to the envelope), ``bins_used``, ``bins_excluded``.
    """
    n = np.asarray(samples).shape[0]
    if data is None:
        raise ValueError("measured_frf needs the requirement's verification.data")
    c = compare(rig, read_for(data, options), target, tuple(options["band_hz"]), float(options["coherence_min"]))
    ok = c.bins_used > 0
    reason = None if ok else (f"no bin in {options['band_hz']} Hz with coherence >= {options['coherence_min']:g} "
                              f"({c.excluded} left out)")
    return Metric(np.full(n, c.value_db), np.full(n, ok), (reason,) * n if reason else None,
                  np.full(n, _TWO_PI * c.at_hz),
                  {"phase_excursion_deg": np.full(n, c.phase_value_deg), "bins_used": np.full(n, c.bins_used),
                   "bins_excluded": np.full(n, c.excluded)})


def requirement_data_issues(req, spec, lines, requirement_file) -> tuple[list[Issue], object, dict]:
    """The loader's hook for ``verification.data`` (file, kind, columns) of one requirement.

    Returns (issues, the requirement with ``data.file`` resolved against the requirement file's
    folder, {data file: SHA-256}).  Reads and validates the data file itself, so bad data is an
    input error when the requirement set is loaded, before any computation on the rig."""
    v = req.verification
    ctx = IssueCollector(lines)          # the suite's one graded-issue path (file, line, field, value)
    issues, err = ctx.issues, ctx.err

    needs = bool(spec is not None and spec.needs_data)
    if v.method == "test" and v.data is None:
        err("verification", "missing field 'data'", None,
            "data: {file, kind: frf | time_series, input, output} (a test names its measured data)")
        return issues, req, {}
    if v.data is None:
        if needs:
            err("verification", f"check '{v.check}' needs measured data: missing field 'data'", None,
                "method: test with data: {file, kind, input, output}")
        return issues, req, {}
    if v.method != "test":
        err("verification.method", "only a test names measured data", v.method, "'test'")
    if spec is not None and not needs:
        err("verification.data", f"check '{v.check}' takes no measured data", v.data.model_dump(),
            "a check that compares measured data (measured_frf)")
    if not needs:
        return issues, req, {}
    if v.scope.worst_case_search:
        err("verification.scope.worst_case_search", "a measured-data check covers the whole box already",
            True, "false")
    d = v.data
    if d.kind == "time_series":
        for key in ("input", "output"):
            if getattr(d, key) is None:
                err("verification.data", f"missing field '{key}'", None, f"the CSV column of the {key} signal")
    # the options' values (band_hz, coherence_min, segment_s, min_averages) are checked by the loader
    # against the domains declared with them (registry.Domain): one definition
    path = (Path(requirement_file).resolve().parent / d.file).resolve()
    if not path.is_file():
        err("verification.data.file", "data file not found", str(path),
            "an existing CSV file (the path is relative to the requirement file)")
    if issues:
        return issues, req, {}
    resolved = d.model_copy(update={"file": str(path)})
    try:
        rec = read_for(resolved, v.options)
    except InputError as exc:
        return list(exc.issues), req, {}
    new_v = v.model_copy(update={"data": resolved})
    return [], req.model_copy(update={"verification": new_v}), {str(path): rec.sha256}


def measured_evidence(rig, req) -> dict:
    """Plot data of one measured-data requirement (Fig. 5 style): the measured response, the
    envelope and the coherence over the band widened by a factor 2 each side, the band, and the
    paper's two extreme analytic cases (largest K_qi and omega_n with the smallest zeta, and the
    opposite), which the envelope contains."""
    v = req.verification
    opts = dict(v.options)
    band = tuple(float(b) for b in opts["band_hz"])
    rec = read_for(v.data, opts)
    wide = (band[0] / 2.0, band[1] * 2.0)
    c = compare(rig, rec, v.of, wide, float(opts["coherence_min"]))
    inband = (c.frequency_hz >= band[0]) & (c.frequency_hz <= band[1])
    lo, hi = rig.box.low_array, rig.box.high_array
    cases = {"K+/wn+/z-": np.array([hi[0], hi[1], lo[2]]), "K-/wn-/z+": np.array([lo[0], lo[1], hi[2]])}
    extreme = {}
    for label, x in cases.items():
        h = response(rig, x[None, :], _TWO_PI * c.frequency_hz, v.of)[0]
        ph = np.degrees(np.angle(h))
        centre = 0.5 * (c.envelope.phase_deg_min + c.envelope.phase_deg_max)
        extreme[label] = {"magnitude_db": 20.0 * np.log10(np.abs(h)),
                          "phase_deg": ph - 360.0 * np.round((ph - centre) / 360.0)}
    return {
        "extreme_cases": extreme,
        "target": v.of, "unit": _UNITS.get(v.of, ""), "band_hz": list(band),
        "coherence_min": float(opts["coherence_min"]),
        "file": Path(rec.file).name, "kind": rec.kind, "estimator": rec.estimator,
        "frequency_hz": c.frequency_hz, "magnitude_db": c.magnitude_db, "phase_deg": c.phase_deg,
        "coherence": c.coherence, "used": c.used & inband,
        "envelope_db_min": c.envelope.mag_db_min, "envelope_db_max": c.envelope.mag_db_max,
        "envelope_phase_min": c.envelope.phase_deg_min, "envelope_phase_max": c.envelope.phase_deg_max,
        "envelope_method": c.envelope.method,
        "excursion_db": float(np.max(c.excursion_db[c.used & inband], initial=0.0)),
        "phase_excursion_deg": float(np.max(c.phase_excursion_deg[c.used & inband], initial=0.0)),
        "excluded": int(np.count_nonzero(~c.used & inband)),
    }
