"""Checks on the aircraft-integrated simulation of Nam & Hong (2002) Sec. 4.2 (Fig. 9).

Every check runs ``models.simulate.simulate`` (a step n_z command from trimmed flight through the
airframe of Eq. 13, the pitch law, the DDV actuator and the load actuator with its force loop) for
all samples, in chunks of ``CHUNK_SAMPLES`` so that memory stays bounded and several checks on the
same samples share one cached simulation.  A sample whose force loop (the load simulator's loop
with the DDV held, ``models.integrated.force_loop``) or linearised coupled loop is unstable, or
that the solver could not integrate, is invalid: it fails whatever its value, its value is NaN
(shown as "undefined", never as a number) and its reason names the loop and its rightmost pole.
"""
from __future__ import annotations

import numpy as np

from collections import OrderedDict

from dlsq.models.integrated import force_loop
from dlsq.models.servo_valve import as_samples
from dlsq.models.simulate import DEFAULTS, VARIANTS, SimulationError, physics_key, simulate
from dlsq.models.simulation_metrics import nz_settling_time, replication_error, replication_spread, travel_mismatch
from dlsq.verification.metrics.roots import pole_text
from dlsq.verification.registry import Domain, Metric, Option, register

__all__ = ["nz_command_settling", "hinge_moment_peak_error", "hinge_moment_rms_error", "hinge_moment_spread",
           "travel_following_error", "CHUNK_SAMPLES"]

#: samples per simulation batch (and per cache entry)
CHUNK_SAMPLES = 24
TARGETS = ("integrated_simulation",)
#: the report's shared figure that shows a simulation check's evidence
SIM_FIGURES = ("integrated_simulation",)


def _sim_options(variant: str = "nonlinear") -> dict:
    return {
        "variant": Option(str, variant, "load-valve model: Eq. 7 linear flow, or square-root flow at the supply "
                          "pressure with the spool-travel limit (models.nonlinear)", choices=VARIANTS),
        "duration_s": Option(float, DEFAULTS["duration_s"], "simulated time after the step command, s",
                             domain=Domain(gt=0)),
        "dt_s": Option(float, DEFAULTS["dt_s"], "output time step, s (the linear variant is exact on it)",
                       domain=Domain(gt=0)),
        "command_g": Option(float, DEFAULTS["command_g"], "normal-load-factor step command, g (Sec. 4.2: 1 g)",
                            domain=Domain(nonzero=True)),
        "rtol": Option(float, DEFAULTS["rtol"], "relative tolerance of the stiff solver (nonlinear variant)",
                       domain=Domain(gt=0, lt=1)),
        "atol": Option(float, DEFAULTS["atol"], "absolute tolerance per state, relative to the state's peak "
                       "in the linear run (nonlinear variant)", domain=Domain(gt=0)),
    }


def _settings(options) -> dict:
    return {k: options[k] for k in ("variant", "duration_s", "dt_s", "command_g", "rtol", "atol")}


#: per-chunk metrics (small arrays), shared by every check on the same samples and settings, so a
#: large scope is simulated once per variant even though the full time histories are not kept
_METRICS: "OrderedDict[tuple, dict]" = OrderedDict()
_METRICS_SIZE = 4096


def _chunk_metrics(rig, chunk, options, ref, band=None) -> dict:
    """Every metric of one chunk from one simulation; ``band`` (relative) adds a settling time."""
    settings = _settings(options)
    key = (physics_key(rig), chunk.shape, chunk.tobytes(), tuple(sorted(settings.items())))
    d = _METRICS.get(key)
    if d is not None and (band is None or band in d["settling"] or d["failure"] is not None):
        _METRICS.move_to_end(key)
        return d
    m = chunk.shape[0]
    try:
        res = simulate(rig, chunk, **settings)
    except SimulationError as exc:
        lin = simulate(rig, chunk, **{**settings, "variant": "linear"})
        nan = np.full(m, np.nan)
        d = {"failure": str(exc), "pole": lin.max_pole_real, "force_pole": _force_poles(rig, chunk), "peak": nan,
             "rms": nan, "demand": nan, "at": nan, "spread": nan, "mismatch": nan, "nz_min": nan, "settling": {}}
    else:
        if d is None:
            # an unstable loop's rows diverge: their metrics are not finite (models.simulation_metrics
            # expects it) and ``_metric`` makes those samples invalid
            rep = replication_error(res)
            d = {"failure": None, "pole": res.max_pole_real, "force_pole": _force_poles(rig, chunk),
                 "peak": rep.peak_pct, "rms": rep.rms_pct, "demand": rep.peak_demand_lbf_in, "at": rep.at_time_s,
                 "spread": replication_spread(res, ref), "mismatch": travel_mismatch(res),
                 "nz_min": res.nz_g.min(axis=1), "settling": {}}
        if band is not None:
            st = nz_settling_time(res, band)
            d["settling"][band] = (st.time_s, st.settled, st.final_error_pct)
    _METRICS[key] = d
    while len(_METRICS) > _METRICS_SIZE:
        _METRICS.popitem(last=False)
    return d


def _force_poles(rig, chunk) -> np.ndarray:
    """The rightmost closed-loop pole (complex, rad/s) of each sample's force loop, the DDV held
    (``models.integrated.force_loop``): the load simulator's own loop, whose instability makes every
    simulation metric undefined whatever the coupled loop does."""
    poles = np.linalg.eigvals(force_loop(rig, chunk).a)
    return poles[np.arange(poles.shape[0]), np.argmax(poles.real, axis=1)]


def _per_chunk(rig, samples, options, band=None) -> dict:
    """All metrics for all samples, concatenated over chunks of ``CHUNK_SAMPLES``.

    Keys: ``peak``, ``rms``, ``demand``, ``at``, ``spread`` (against the nominal valve), ``mismatch``,
    ``nz_min``, ``max_pole_real_rad_s`` (the linearised coupled loop's rightmost pole), ``failure``
    (per sample None, or the solver's message for a chunk it could not integrate: zeros, invalid),
    ``nominal_pole``; with ``band``: ``t``, ``settled``, ``final_error_pct``.
    """
    x = as_samples(samples)
    ref = simulate(rig, rig.nominal(), **_settings(options))
    keys = ("peak", "rms", "demand", "at", "spread", "mismatch", "nz_min")
    parts: dict[str, list] = {k: [] for k in (*keys, "max_pole_real_rad_s", "force_pole", "t", "settled",
                                              "final_error_pct")}
    failures: list = []
    for start in range(0, x.shape[0], CHUNK_SAMPLES):
        chunk = x[start:start + CHUNK_SAMPLES]
        d = _chunk_metrics(rig, chunk, options, ref, band)
        failures.extend([d["failure"]] * chunk.shape[0])
        for k in keys:
            parts[k].append(np.asarray(d[k], dtype=float))
        parts["max_pole_real_rad_s"].append(d["pole"])
        parts["force_pole"].append(d["force_pole"])
        if band is not None:
            t, settled, fe = d["settling"].get(band, (np.zeros(chunk.shape[0]),) * 3)
            parts["t"].append(t)
            parts["settled"].append(np.asarray(settled, dtype=float))
            parts["final_error_pct"].append(fe)
    out = {k: np.concatenate(v) for k, v in parts.items() if v}
    out["failure"] = failures
    out["nominal_pole"] = float(ref.max_pole_real[0])
    return out


def _metric(d, key, extra=None, more_invalid=None, more_reason=""):
    """Metric from ``_per_chunk`` output: invalid where the force loop or the coupled loop is
    unstable, the solver failed, ``more_invalid`` holds or the value is not finite, each with its
    reason; the value of an invalid sample is NaN (undefined: a diverging or unintegrated run has no
    meaningful value, so none is shown); extras are kept as computed (NaN where not finite)."""
    n = len(d["failure"])
    values = np.asarray(d[key], dtype=float)
    pole = d["max_pole_real_rad_s"]
    force = d["force_pole"]
    valid = np.ones(n, dtype=bool)
    reasons: list = [None] * n
    for i in range(n):
        if force[i].real >= 0.0:
            valid[i], reasons[i] = False, f"force loop unstable: rightmost closed-loop pole {pole_text(force[i])}"
        elif d["failure"][i] is not None:
            valid[i], reasons[i] = False, d["failure"][i]
        elif pole[i] >= 0.0:
            valid[i], reasons[i] = False, f"coupled closed loop unstable: rightmost pole {pole[i]:+.4g} rad/s"
        elif more_invalid is not None and more_invalid[i]:
            valid[i], reasons[i] = False, more_reason
        elif not np.isfinite(values[i]):
            valid[i], reasons[i] = False, "metric not finite"
    values = np.where(valid, values, np.nan)
    ex = {"max_pole_real_rad_s": pole, "force_loop_max_pole_real_rad_s": force.real}
    for k, v in (extra or {}).items():
        ex[k] = np.asarray(v, dtype=float)
    return Metric(values=values, valid=valid, reasons=tuple(reasons), extra=ex)


@register("nz_command_settling", unit="s", targets=TARGETS, kind="simulation", figures=SIM_FIGURES, options={
    **_sim_options("linear"),
    "band_pct": Option(float, 5.0, "settling band around the command, % of the command",
                       domain=Domain(gt=0, lt=100))})
def nz_command_settling(rig, samples, *, target, options) -> Metric:
    """Settling time of the normal load factor n_z into command_g +/- band_pct % (Sec. 4.2, Fig. 9).

    Definition: the coupled simulation (``models.simulate``) of a step n_z command ``command_g``
    from trimmed flight; n_z = V_T (q - alpha_dot)/g0 (models.aircraft).  Value: the first grid
    time after the last sample with |n_z - command| > band_pct/100 |command| (0 when never outside).
    Invalid: the force loop (DDV held) or the linearised coupled closed loop (airframe, pitch law,
    DDV, load actuator and force loop) has a pole with Re >= 0; n_z outside the band at the end of
    the simulation (not settled within duration_s).  Extra: ``final_error_pct`` (n_z at the end vs
    the command), ``nz_min_g`` (the non-minimum-phase dip), ``max_pole_real_rad_s``,
    ``force_loop_max_pole_real_rad_s``.
    """
    band = float(options["band_pct"]) / 100.0
    if not (0.0 < band < 1.0):
        raise ValueError(f"band_pct must lie in (0, 100). Found: {options['band_pct']!r}")
    d = _per_chunk(rig, samples, options, band)
    return _metric(d, "t", {"final_error_pct": d["final_error_pct"], "nz_min_g": d["nz_min"]},
                   more_invalid=d["settled"] < 0.5, more_reason="n_z not inside the band at the end of the simulation")


@register("hinge_moment_peak_error", unit="%", targets=TARGETS, kind="simulation", figures=SIM_FIGURES,
          options=_sim_options())
def hinge_moment_peak_error(rig, samples, *, target, options) -> Metric:
    """Peak hinge-moment replication error, % of the peak demanded moment (Sec. 4.2, Fig. 9).

    Definition: in the coupled simulation of the n_z step command the demanded hinge moment is
    M_h = q_bar S c_bar (C_h_alpha alpha + C_h_delta delta) of Eq. 1 (from the simulated alpha and
    surface deflection) and the replicated one is the load-cell force times the horn radius, F R_H.
    Value: 100 max_t |F R_H - M_h| / max_t |M_h| over the simulated interval.  Invalid: the force
    loop (DDV held) or the linearised coupled closed loop has a pole with Re >= 0.  Extra:
    ``peak_demand_lbf_in``, ``peak_error_time_s``, ``rms_error_pct``.
    """
    d = _per_chunk(rig, samples, options)
    return _metric(d, "peak", {"peak_demand_lbf_in": d["demand"], "peak_error_time_s": d["at"],
                               "rms_error_pct": d["rms"]})


@register("hinge_moment_rms_error", unit="%", targets=TARGETS, kind="simulation", figures=SIM_FIGURES,
          options=_sim_options())
def hinge_moment_rms_error(rig, samples, *, target, options) -> Metric:
    """RMS hinge-moment replication error, % of the peak demanded moment (Sec. 4.2, Fig. 9).

    Definition: as ``hinge_moment_peak_error``; value: 100 sqrt(mean_t (F R_H - M_h)^2) /
    max_t |M_h|, the mean over the uniform output grid of [0, duration_s].  Invalid: the force loop
    (DDV held) or the linearised coupled closed loop has a pole with Re >= 0.  Extra:
    ``peak_demand_lbf_in``, ``peak_error_pct``.
    """
    d = _per_chunk(rig, samples, options)
    return _metric(d, "rms", {"peak_demand_lbf_in": d["demand"], "peak_error_pct": d["peak"]})


@register("hinge_moment_spread", unit="%", targets=TARGETS, kind="simulation", figures=SIM_FIGURES,
          options=_sim_options())
def hinge_moment_spread(rig, samples, *, target, options) -> Metric:
    """Deviation of the replicated hinge moment from the nominal valve's, % of the peak demand.

    Definition: the coupled simulation is run for every sample and for the rig's nominal valve
    (``rig.nominal()``) with the same settings.  Value: 100 max_t |F R_H (sample) - F R_H (nominal)|
    / max_t |M_h (nominal)|: how far the replicated moment of one valve condition strays from the
    nominal one (Sec. 4.2: the spread over the extreme valve cases is small thanks to QFT).  The
    spread between any two samples is at most twice the largest value.  Invalid: the force loop (DDV
    held) or the linearised coupled closed loop of the sample, or of the nominal valve, has a pole
    with Re >= 0.
    """
    d = _per_chunk(rig, samples, options)
    n = len(d["failure"])
    nominal_bad = d["nominal_pole"] >= 0.0
    return _metric(d, "spread", {"nominal_max_pole_real_rad_s": np.full(n, d["nominal_pole"])},
                   more_invalid=np.full(n, nominal_bad),
                   more_reason="nominal valve's coupled closed loop unstable: "
                               f"rightmost pole {d['nominal_pole']:+.4g} rad/s")


@register("travel_following_error", unit="%", targets=TARGETS, kind="simulation", figures=SIM_FIGURES,
          options=_sim_options("linear"))
def travel_following_error(rig, samples, *, target, options) -> Metric:
    """How closely the load actuator's travel follows the DDV's, % of the peak DDV travel (Fig. 9).

    Definition: in the coupled simulation, Y_P is the DDV ram travel and x_A the load actuator's
    horn travel in its own sign (Fig. 4B, opposite to the DDV's); value:
    100 max_t |Y_P + x_A| / max_t |Y_P| (0: both move the same distance, as Sec. 4.2 says they
    almost do).  Invalid: the force loop (DDV held) or the linearised coupled closed loop has a pole
    with Re >= 0.
    """
    d = _per_chunk(rig, samples, options)
    return _metric(d, "mismatch")
