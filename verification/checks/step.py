"""Time-domain checks on the exact unit-step response of T = F L/(1+L) (Sec. 2.1 specs, Fig. 8).

The response is the exact modal (partial-fraction) solution of ``verification.lti.ModalStep``
(matrix-exponential fallback for ill-conditioned rows): not an ODE integrator, so values between
grid samples are exact too and peaks / band exits are refined by bisection on the exact y and
dy/dt.  Samples are processed in chunks of ``verification.lti.CHUNK_SAMPLES``.
"""
from __future__ import annotations

import numpy as np

from dlsq.models.servo_valve import as_samples
from dlsq.verification.checks.poles import instability_reasons
from dlsq.verification.lti import ModalStep, bisect_bracket, evaluate_in_chunks, modal_step, rightmost
from dlsq.verification.registry import Metric, Option, register

__all__ = ["overshoot", "settling_time", "closed_loop_step", "SETTLED_FRACTION"]

#: For the overshoot the horizon must be long enough that the response is settled to this fraction
#: of |T(0)| at its end (a later peak could then change the overshoot by < 0.01 percentage point).
SETTLED_FRACTION = 1e-4


def _time_options() -> dict:
    return {
        "duration_s": Option(float, 0.2, "length of the uniformly sampled part of the step response, s; "
                             "the horizon is extended (geometric tail) until the response has settled"),
        "max_duration_s": Option(float, 100.0, "longest horizon the tail may reach, s; a response not "
                                 "settled by then is invalid"),
        "time_points": Option(int, 1001, "number of uniformly spaced time samples on [0, duration_s] "
                              "(1001 on 0.2 s: a 0.2 ms step, under a tenth of the ~2.5 ms period of the fastest "
                              "closed-loop mode on the default rig; values between samples are exact)"),
    }


#: Samples of the geometric tail that extends the horizon past ``duration_s`` when needed.
TAIL_POINTS = 120


def _time_grid(options) -> np.ndarray:
    h, m = float(options["duration_s"]), int(options["time_points"])
    hmax = float(options.get("max_duration_s", h))
    if h <= 0 or m < 3 or hmax < h:
        raise ValueError("step response needs duration_s > 0, time_points >= 3 and max_duration_s >= "
                         f"duration_s. Found: {h}, {m}, {hmax}")
    return np.linspace(0.0, h, m)


def _horizon(ms: ModalStep, t: np.ndarray, tol: np.ndarray, options) -> np.ndarray:
    """The time grid, extended past ``duration_s`` by a geometric tail up to the latest time any row
    needs for its modal bound sum_k |r_k/p_k| exp(Re p_k t) to fall below ``tol`` (capped at
    ``max_duration_s``).  A slow closed-loop pole with a small residue (leakage) then no longer makes
    a response 'unsettled' merely because the uniform part of the grid is short."""
    hmax = float(options["max_duration_s"])
    h = t[-1]
    need = np.flatnonzero(ms.envelope(t[-1:])[:, 0] > tol)
    if need.size == 0 or hmax <= h:
        return t
    reach = np.flatnonzero(ms.envelope(np.array([hmax]))[need, 0] <= tol[need])
    if reach.size == 0:
        return np.concatenate([t, np.geomspace(h, hmax, TAIL_POINTS)[1:]])
    rows = need[reach]
    sub = _subset(ms, rows)
    t_need = bisect_bracket(lambda tt: sub.envelope(tt[:, None])[:, 0] - tol[rows],
                            np.full(rows.size, h), np.full(rows.size, hmax), log=True)
    t_end = min(hmax, 1.01 * float(t_need.max()))
    return np.concatenate([t, np.geomspace(h, t_end, TAIL_POINTS)[1:]])


def closed_loop_step(rig, samples) -> ModalStep:
    """The exact unit-step response of T = F L/(1+L) for every sample."""
    lp = rig.loops(as_samples(samples))
    return modal_step(lp.closed_num, lp.closed_den)


def _subset(ms: ModalStep, rows: np.ndarray) -> ModalStep:
    return ModalStep(ms.poles[rows], ms.amplitudes[rows], ms.final_value[rows], ms.fallback[rows],
                     {k: ms.realisations[int(i)] for k, i in enumerate(rows) if int(i) in ms.realisations})


def _at_times(ms: ModalStep, t: np.ndarray, derivative=False) -> np.ndarray:
    """Row k at its own time t[k]: (k,)."""
    tt = np.asarray(t, dtype=float)[:, None]
    return (ms.derivative(tt) if derivative else ms.response(tt))[:, 0]


@register("overshoot", unit="%", targets=("closed_loop",), kind="time", options={
    "reference": Option(str, "final_value", "what the peak is compared with: the final value T(0) "
                        "or the unit command 1.0", choices=("final_value", "command")),
    **_time_options()})
def overshoot(rig, samples, *, target, options) -> Metric:
    """Peak overshoot of the unit-step response of T, in % of the reference (spec < 1.5 %, Sec. 2.1).

    Definition: y(t) is the exact step response of T = F L/(1+L) (Eqs. 7-11) from its modal
    solution y = T(0) + sum_k (r_k/p_k) exp(p_k t).  On ``time_points`` uniform samples of
    [0, duration_s] (default 1001 on 0.2 s), extended when needed by a 120-point geometric tail up to
    the time the modal bound below reaches 0.01 % of T(0) (at most max_duration_s, default 100 s),
    the largest sample is located and refined to the root of
    dy/dt (32 bisection steps) between its neighbours.  y_peak = max(that maximum, T(0)), i.e. the
    supremum of y over t >= 0 (a response that approaches T(0) from below has y_peak = T(0)).
    Value: 100 (y_peak - ref)/ref with ref = T(0) (``reference: final_value``, value >= 0,
    0 = no overshoot) or ref = 1 (``reference: command``; negative when y never reaches the
    command).  Invalid: closed loop unstable; not settled to 0.01 % of T(0) at max_duration_s by the
    modal bound sum_k |r_k/p_k| exp(Re p_k t) (horizon too short).  Extra: ``peak_time_s`` (time
    of the maximum on [0, duration_s]), ``peak_value``, ``final_value``.
    """
    t0 = _time_grid(options)
    use_command = options["reference"] == "command"

    def chunk(x):
        n = x.shape[0]
        ms = closed_loop_step(rig, x)
        pole = rightmost(ms.poles)          # poles of T = those of F and the feedback loop
        reasons = list(instability_reasons(pole))
        stable = pole.real < 0
        t = _horizon(ms, t0, np.where(stable, SETTLED_FRACTION * np.abs(ms.final_value), np.inf), options)
        y = ms.response(t)
        j = np.argmax(y, axis=1)
        peak = y[np.arange(n), j]
        tp = t[j]
        inner = np.flatnonzero((j > 0) & (j < t.size - 1))
        if inner.size:
            sub = _subset(ms, inner)
            lo, hi = t[j[inner] - 1], t[j[inner] + 1]
            d_lo, d_hi = _at_times(sub, lo, True), _at_times(sub, hi, True)
            ok = (d_lo > 0) & (d_hi < 0)
            tr = bisect_bracket(lambda tt: _at_times(sub, tt, True), lo, hi, log=False)
            yr = _at_times(sub, tr)
            better = ok & (yr > peak[inner])
            peak[inner[better]] = yr[better]
            tp[inner[better]] = tr[better]
        final = ms.final_value
        sup = np.maximum(peak, final)
        ref = np.ones(n) if use_command else final
        value = 100.0 * (sup - ref) / ref
        settled = ms.envelope(t[-1:])[:, 0] <= SETTLED_FRACTION * np.abs(final)
        for i in np.flatnonzero(~settled):
            if reasons[i] is None:
                reasons[i] = (f"step response not settled to {100 * SETTLED_FRACTION:g} % of T(0) within "
                              f"{t[-1]:g} s (increase max_duration_s)")
        valid = (pole.real < 0) & settled
        return Metric(value, valid, tuple(reasons), None,
                      {"peak_time_s": tp, "peak_value": peak, "final_value": final})

    return evaluate_in_chunks(chunk, samples)


@register("settling_time", unit="s", targets=("closed_loop",), kind="time", options={
    "band_percent": Option(float, 2.0, "settling band about the final value, % of T(0)"),
    **_time_options()})
def settling_time(rig, samples, *, target, options) -> Metric:
    """Settling time of the unit-step response of T into a +/- band_percent band about T(0) (s).

    Definition: y(t) as for ``overshoot`` (exact modal step response of T = F L/(1+L),
    Eqs. 7-11; final value T(0) from the DC gain).  t_s = the last time |y(t) - T(0)| exceeds
    (band_percent/100) |T(0)| (default 2 %): the last grid sample outside the band is found on
    ``time_points`` uniform samples of [0, duration_s] (default 1001 on 0.2 s, extended by a geometric
    tail until the modal bound is inside the band, at most max_duration_s) and the exit is
    refined by 32 bisection steps of |y - T(0)| - band on the interval to the next sample.
    Invalid: closed loop unstable; not settled within the horizon (last sample outside the band,
    or the modal bound sum_k |r_k/p_k| exp(Re p_k t) at the horizon's end exceeds the band, so the
    response could leave it again).  Extra: ``final_value``.
    """
    t0 = _time_grid(options)
    frac = float(options["band_percent"]) / 100.0

    def chunk(x):
        n = x.shape[0]
        ms = closed_loop_step(rig, x)
        pole = rightmost(ms.poles)          # poles of T = those of F and the feedback loop
        reasons = list(instability_reasons(pole))
        final = ms.final_value
        band = frac * np.abs(final)
        t = _horizon(ms, t0, np.where(pole.real < 0, band, np.inf), options)
        outside = np.abs(ms.response(t) - final[:, None]) > band[:, None]
        any_out = outside.any(axis=1)
        last = t.size - 1 - np.argmax(outside[:, ::-1], axis=1)
        value = np.where(any_out, t[last], 0.0)
        inner = np.flatnonzero(any_out & (last < t.size - 1))
        if inner.size:
            sub = _subset(ms, inner)
            value[inner] = bisect_bracket(lambda tt: np.abs(_at_times(sub, tt) - final[inner]) - band[inner],
                                          t[last[inner]], t[last[inner] + 1], log=False)
        settled = (~any_out | (last < t.size - 1)) & (ms.envelope(t[-1:])[:, 0] <= band)
        for i in np.flatnonzero(~settled):
            if reasons[i] is None:
                reasons[i] = f"not settled into the {100 * frac:g} % band within {t[-1]:g} s"
        valid = (pole.real < 0) & settled
        return Metric(value, valid, tuple(reasons), None, {"final_value": final})

    return evaluate_in_chunks(chunk, samples)
