"""Time-domain checks on the exact unit-step response of T = F L/(1+L) (Sec. 2.1 specs, Fig. 8):
thin adapters over ``verification.metrics`` (exact modal solution, horizons and time grids set by
each loop's own modes, every extremum and band exit bracketed and refined; docs/metrics.md).
"""
from __future__ import annotations

from dlsq.models.servo_valve import as_samples
from dlsq.verification.checks.adapter import DEPRECATED_GRID_NOTE, kernel_options, metric_check, rig_metric
from dlsq.verification.metrics.step_response import ModalStep, modal_step
from dlsq.verification.registry import Domain, Metric, Option

__all__ = ["overshoot", "settling_time", "closed_loop_step"]


def _time_options() -> dict:
    return {
        "duration_s": Option(float, 0.2, DEPRECATED_GRID_NOTE, domain=Domain(gt=0)),
        "max_duration_s": Option(float, 100.0, DEPRECATED_GRID_NOTE, domain=Domain(gt=0)),
        "time_points": Option(int, 1001, DEPRECATED_GRID_NOTE, domain=Domain(ge=2)),
    }


def closed_loop_step(rig, samples) -> ModalStep:
    """The exact unit-step response of T = F L/(1+L) for every sample."""
    lp = rig.loops(as_samples(samples))
    return modal_step(lp.closed_num, lp.closed_den)


@metric_check("overshoot", targets=("closed_loop",), kind="time", options=_time_options(), certifier="overshoot",
              figures=("step",))
def overshoot(rig, samples, *, target, options) -> Metric:
    """Peak overshoot of the unit-step response of T, in % of the reference (spec < 1.5 %, Sec. 2.1).

    Definition: y(t) is the exact step response of T = F L/(1+L) (Eqs. 7-11), y = T(0) +
    sum_k (r_k/p_k) exp(p_k t) (+ the feedthrough of a biproper T from t = 0).  The excursion beyond
    the final value in its own direction: with s = sign T(0), y_peak = sup over t >= 0 of s y(t),
    at least |T(0)|.  Value 100 (y_peak - |T(0)|)/|T(0)| (``reference: final_value``; >= 0, 0 = no
    overshoot, correct for T(0) < 0) or 100 (sup y - 1) (``reference: command``).  Computed exactly
    over t >= 0: the horizon is where the modal bound sum_k |r_k/p_k| exp(Re p_k t) falls below
    1e-9 |T(0)|; the time grid's step follows the fastest mode still alive (0.5 / |p|); every sign
    change of dy/dt whose certified bound could beat the best value is refined to machine precision.
    Invalid: closed loop unstable or marginal; T(0) = 0; improper T.  Extra: ``peak_time_s`` (NaN if
    the supremum is the final value), ``peak_value``, ``final_value``.
    """
    return rig_metric("overshoot", rig, samples, frequency=False, **kernel_options("overshoot", options))


@metric_check("settling_time", targets=("closed_loop",), kind="time", options=_time_options(),
              certifier="settling_time", figures=("step",))
def settling_time(rig, samples, *, target, options) -> Metric:
    """Settling time of the unit-step response of T into a +/- band_percent band about T(0) (s).

    Definition: y(t) as for ``overshoot`` (exact modal step response of T = F L/(1+L), Eqs. 7-11).
    t_s = the LAST time |y(t) - T(0)| exceeds (band_percent/100) |T(0)| (default 2 %); 0 if it
    never does.  Computed exactly over t >= 0: beyond the time where the modal bound sum_k
    |r_k/p_k| exp(Re p_k t) falls below the band the response cannot leave it; up to there the
    grid's step follows the fastest live mode, every extremum that could poke out of the band
    between grid points is refined, and the last exit is the root of |y - T(0)| - band after the
    latest point outside (Illinois regula falsi to machine precision).  Invalid: closed loop
    unstable or marginal; T(0) = 0; improper T.  Extra: ``settling_time_s``, ``final_value``.
    """
    return rig_metric("settling_time", rig, samples, frequency=False, extra_at="settling_time_s",
                      **kernel_options("settling_time", options))
