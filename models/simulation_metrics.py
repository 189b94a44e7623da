"""Metrics of a time simulation (``models.simulate``) and the Fig. 9 evidence for the report.

Replication error of the hinge moment, spread against a reference run, n_z settling time and the
DDV / load-actuator travel mismatch (Nam & Hong 2002, Sec. 4.2, Fig. 9), per valve sample.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .aircraft import DEG_PER_RAD
from .simulate import SimulationResult, simulate

__all__ = ["ReplicationError", "replication_error", "replication_spread", "SettlingTime", "nz_settling_time",
           "travel_mismatch", "simulation_evidence"]


# --- metrics of a simulation (used by verification/checks/simulation.py) ------------------------

@dataclass(frozen=True)
class ReplicationError:
    """Hinge-moment replication error per sample, relative to the peak |demanded moment|."""

    peak_pct: np.ndarray          # 100 max_t |M_rep - M_dem| / max_t |M_dem|
    rms_pct: np.ndarray           # 100 rms_t (M_rep - M_dem) / max_t |M_dem|
    peak_demand_lbf_in: np.ndarray
    at_time_s: np.ndarray         # time of the peak error


#: The metrics below are per sample row; the row of an unstable loop diverges (its histories
#: overflow to inf, inf - inf is NaN), so its metric is not finite.  That is expected and handled
#: by the caller (the simulation checks mark such a sample invalid, the evidence marks the case
#: unstable), hence the local ``np.errstate`` rather than a warning per diverging run.
_DIVERGING_ROWS = dict(over="ignore", invalid="ignore", divide="ignore")


def replication_error(res: SimulationResult) -> ReplicationError:
    with np.errstate(**_DIVERGING_ROWS):
        err = res.moment_replicated_lbf_in - res.moment_demand_lbf_in
        peak = np.abs(res.moment_demand_lbf_in).max(axis=1)
        k = np.abs(err).argmax(axis=1)
        return ReplicationError(100.0 * np.abs(err).max(axis=1) / peak,
                                100.0 * np.sqrt(np.mean(err**2, axis=1)) / peak, peak, res.time_s[k])


def replication_spread(res: SimulationResult, reference: SimulationResult) -> np.ndarray:
    """100 max_t |M_rep,i - M_rep,ref| / max_t |M_dem,ref| per sample (reference: one sample, same grid)."""
    if reference.time_s.shape != res.time_s.shape or not np.allclose(reference.time_s, res.time_s):
        raise ValueError("reference and result must share the time grid")
    ref = reference.moment_replicated_lbf_in[0]
    with np.errstate(**_DIVERGING_ROWS):
        peak = np.abs(reference.moment_demand_lbf_in[0]).max()
        return 100.0 * np.abs(res.moment_replicated_lbf_in - ref[None, :]).max(axis=1) / peak


@dataclass(frozen=True)
class SettlingTime:
    time_s: np.ndarray            # last time n_z is outside the band (0 if never); meaningful where settled
    settled: np.ndarray           # inside the band at the end of the simulation
    final_error_pct: np.ndarray   # 100 (n_z(end) - command)/command


def nz_settling_time(res: SimulationResult, band: float = 0.05) -> SettlingTime:
    """Settling time of n_z into command_g (1 +/- band); ``band`` relative (0.05 = 5 %)."""
    if not (0 < band < 1):
        raise ValueError(f"band must lie in (0, 1). Found: band={band!r}")
    c = res.command_g
    if c == 0:
        raise ValueError("settling time needs a non-zero command_g")
    with np.errstate(**_DIVERGING_ROWS):
        out = ~(np.abs(res.nz_g - c) <= band * abs(c))          # a NaN (diverged) sample is outside
        settled = ~out[:, -1]
        last = np.where(out.any(axis=1), out.shape[1] - 1 - np.argmax(out[:, ::-1], axis=1), -1)
        t = np.where(last >= 0, res.time_s[np.minimum(last + 1, res.time_s.size - 1)], 0.0)
        return SettlingTime(t, settled, 100.0 * (res.nz_g[:, -1] - c) / c)


def travel_mismatch(res: SimulationResult) -> np.ndarray:
    """100 max_t |Y_P + x_A| / max_t |Y_P|: the load actuator's horn travel x_A (its sign, Fig. 4B)
    against the DDV ram travel Y_P, relative to the peak DDV travel (the second plot of Fig. 9)."""
    with np.errstate(**_DIVERGING_ROWS):
        diff = res.ddv_travel_in + res.load_travel_in
        return 100.0 * np.abs(diff).max(axis=1) / np.abs(res.ddv_travel_in).max(axis=1)


# --- Fig. 9 evidence for the report -----------------------------------------------------------

def simulation_evidence(rig, *, variant: str = "nonlinear", max_points: int = 400, **settings) -> dict:
    """Fig. 9 time histories for the 8 extreme valve cases, JSON-serialisable, <= max_points per trace."""
    res = simulate(rig, rig.box.vertices(), variant=variant, **settings)
    stride = max(1, int(math.ceil(res.time_s.size / max_points)))
    sel = slice(None, None, stride)
    rep = replication_error(res)
    deg = DEG_PER_RAD / res.horn_radius_in

    def tr(a):
        return [float(v) for v in a[sel]]

    cases = []
    for i, label in enumerate(rig.box.vertex_labels()):
        s = res.samples[i]
        cases.append({
            "label": label,
            "sample": {"flow_gain": float(s[0]), "natural_frequency_hz": float(s[1] / (2 * math.pi)),
                       "damping": float(s[2])},
            "nz_g": tr(res.nz_g[i]),
            "ddv_deflection_deg": tr(res.ddv_travel_in[i] * deg),
            "load_actuator_deflection_deg": tr(-res.load_travel_in[i] * deg),
            "moment_demand_lbf_in": tr(res.moment_demand_lbf_in[i]),
            "moment_replicated_lbf_in": tr(res.moment_replicated_lbf_in[i]),
            # an unstable case diverges: no replication error (None in the record), and it says so
            "stable": bool(res.stable[i]), "max_pole_real_rad_s": float(res.max_pole_real[i]),
            "replication_peak_error_pct": float(rep.peak_pct[i]) if res.stable[i] else math.nan,
            "replication_rms_error_pct": float(rep.rms_pct[i]) if res.stable[i] else math.nan,
        })
    return {
        "variant": variant,
        "command_g": res.command_g,
        "time_s": tr(res.time_s),
        "units": {"nz_g": "g", "ddv_deflection_deg": "deg", "load_actuator_deflection_deg": "deg (DDV sign)",
                  "moment_demand_lbf_in": "lbf*in", "moment_replicated_lbf_in": "lbf*in"},
        "notes": ("DDV deflection = ram travel Y_P / R_H; load-actuator deflection = -x_A / R_H (its horn travel in "
                  "the DDV's sign); replicated moment = load-cell force x R_H."),
        "cases": cases,
    }
