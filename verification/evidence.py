"""Plot data behind the qualification report: computes evidence, decides nothing.

``collect(rig, requirements, outcomes)`` returns a JSON-serialisable dict (no NaN, no inf:
non-finite numbers become ``None``) with

- ``frequency``: the grid (rad/s and Hz) shared by every frequency-domain series;
- ``closed_loop``: |T(jw)| in dB of the 8 vertices, the min/max envelope over a seeded random set
  of samples (``n`` and ``seed`` recorded), and |T_L|, |T_U| of Eq. 9 (paper Fig. 7);
- ``nichols``: phase (deg) and magnitude (dB) of L = G P for the vertices and the nominal plant, and
  the contour |L/(1+L)| = 2 dB (the M-circle of Sec. 3.1; paper Fig. 6);
- ``step``: unit-step responses of T for the vertices, the sample envelope, and of T_L, T_U
  (paper Fig. 8; force normalised by the commanded force);
- ``requirements``: per requirement the metric against each uncertain parameter (from
  ``Outcome.per_sample``), with the limit; at most ``PLOT_SAMPLES`` samples per requirement
  (:func:`plot_selection`: the extremes, the failing samples, an even stride through the rest;
  ``samples_total``/``samples_shown`` say how many);
- ``measured``: per ``method: test`` requirement the measured response, the model envelope over
  the whole box and the coherence (``verification.checks.measured.measured_evidence``, Fig. 5);
- ``integrated_simulation`` / ``qft``: whatever ``models.integrated.simulation_evidence(rig)`` and
  ``models.qft.qft_evidence(rig)`` return, when those producers exist.

Step responses are the metric kernel's exact modal responses
(``verification.metrics.step_response.step_response_batch``, the same ones the overshoot and
settling-time checks use), evaluated at the plot's time points.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from dlsq.models import qft, simulation_metrics
from dlsq.verification.checks.measured import measured_evidence
from dlsq.verification.metrics.step_response import step_response_batch
from dlsq.models.servo_valve import SAMPLE_COLUMNS

__all__ = [
    "collect", "frequency_grid", "random_samples", "m_circle", "nichols_phase",
    "DEFAULT_RANDOM_SAMPLES", "DEFAULT_SEED", "PLOT_SAMPLES", "plot_selection", "M_CIRCLE_DB",
    "STEP_DURATION_S", "MAX_ENVELOPE_SAMPLES", "step_duration_s", "rig_evidence",
]

DEFAULT_RANDOM_SAMPLES = 500
#: Per-requirement samples kept as plot evidence (results.json, report scatter plots): the record
#: and the report stay bounded at any --samples (writing and drawing every sample dominated large runs).
#: The one definition: the engine keeps this many per requirement (``engine.requirement._plot_subset``).
PLOT_SAMPLES = 2000
#: At most this many random samples draw the envelopes of the figures (memory and report size
#: stay bounded at any --samples): the first ones of the largest random scope's seeded draw
#: (numpy's generator yields the same leading rows for any n), the count stated in the figure.
MAX_ENVELOPE_SAMPLES = 2000
DEFAULT_SEED = 0
#: Sec. 3.1: the margins are taken as met when every loop lies outside the 2 dB M-circle.
M_CIRCLE_DB = 2.0
#: Fig. 8 shows the force steps over 0 - 0.1 s.
STEP_DURATION_S = 0.1
STEP_POINTS = 501
#: Grid: 1 rad/s (0.16 Hz) to 10^4 rad/s (1.6 kHz), beyond the 200 Hz of Fig. 7 and the 4894.7 rad/s
#: highest template frequency of Sec. 3.2.
FREQ_MIN_RAD_S = 1.0
FREQ_MAX_RAD_S = 1.0e4
FREQ_POINTS = 400
#: Sec. 3.2: "the template at 904 rad/s slightly penetrates the 2 dB M-circle".
TEMPLATE_OF_NOTE_RAD_S = 904.0
_TWO_PI = 2.0 * math.pi


def frequency_grid(n: int = FREQ_POINTS) -> np.ndarray:
    return np.logspace(math.log10(FREQ_MIN_RAD_S), math.log10(FREQ_MAX_RAD_S), n)


def random_samples(box, n: int, seed: int) -> np.ndarray:
    """n points uniformly in the box: ``box.from_unit_cube(numpy.random.default_rng(seed).random((n, 3)))``."""
    rng = np.random.default_rng(int(seed))
    return box.from_unit_cube(rng.random((int(n), 3)))


def _db(x) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(x))


def nichols_phase(values) -> np.ndarray:
    """Unwrapped phase in degrees along the last axis, shifted by whole turns so that the
    lowest-frequency point lies in (-360, 0] (the Nichols chart's window around -180 deg)."""
    ph = np.degrees(np.unwrap(np.angle(values), axis=-1))
    turns = np.ceil(ph[..., :1] / 360.0)    # ph0 - 360 k in (-360, 0]
    return ph - 360.0 * turns


def m_circle(m_db: float = M_CIRCLE_DB, n: int = 721) -> dict:
    """Nichols contour where |L/(1+L)| = M: with T = M e^{j theta}, L = T / (1 - T).

    For M > 1 this is a closed curve around the critical point (-180 deg, 0 dB); its phase stays
    in (-270, -90) deg, so it needs no unwrapping.
    """
    m = 10.0 ** (m_db / 20.0)
    theta = np.linspace(0.0, _TWO_PI, n)
    t = m * np.exp(1j * theta)
    with np.errstate(divide="ignore", invalid="ignore"):
        ell = t / (1.0 - t)
    ph = np.degrees(np.angle(ell))
    ph = np.where(ph > 0.0, ph - 360.0, ph)
    ok = np.isfinite(ell)
    return {"m_db": m_db, "phase_deg": ph[ok], "magnitude_db": _db(ell[ok])}


def _scope_random(scope) -> tuple[int | None, int | None]:
    """(n, seed) of a random scope given as an Outcome.scope dict or a requirement scope object."""
    if scope is None:
        return None, None
    get = scope.get if isinstance(scope, dict) else (lambda k, d=None: getattr(scope, k, d))
    r = get("random", None)
    seed = get("seed", None)
    if isinstance(r, dict):
        seed = r.get("seed", seed)
        r = r.get("n", r.get("count", r.get("samples")))
    if isinstance(r, bool) or not isinstance(r, (int, float)) or r <= 0:
        return None, None
    return int(r), (int(seed) if isinstance(seed, (int, float)) and not isinstance(seed, bool) else None)


def _random_plan(requirements, outcomes) -> dict:
    best = (0, None, "")
    for o in outcomes or ():
        n, seed = _scope_random(getattr(o, "scope", None))
        if n and n > best[0]:
            best = (n, seed, getattr(o, "requirement_id", ""))
    for r in requirements or ():
        ver = getattr(r, "verification", None)
        n, seed = _scope_random(getattr(ver, "scope", None))
        if n and n > best[0]:
            best = (n, seed, getattr(r, "id", ""))
    if best[0] == 0:
        return {"n": DEFAULT_RANDOM_SAMPLES, "seed": DEFAULT_SEED, "from": "default",
                "method": "numpy.random.default_rng(seed).random((n, 3)) mapped onto the box"}
    return {"n": min(best[0], MAX_ENVELOPE_SAMPLES), "total": best[0],
            "seed": DEFAULT_SEED if best[1] is None else best[1],
            "from": f"largest random scope ({best[2]})",
            "method": "numpy.random.default_rng(seed).random((n, 3)) mapped onto the box"}


def _human_sample(x) -> dict:
    return {"flow_gain": float(x[0]), "natural_frequency_hz": float(x[1]) / _TWO_PI, "damping": float(x[2])}


def _closed_loop(rig, w, vertices, rand) -> dict:
    tv = rig.frequency_response(vertices, w).closed_loop
    tr = rig.frequency_response(rand, w).closed_loop
    db_r = _db(tr)
    return {
        "vertices_db": _db(tv),
        "envelope_min_db": np.min(db_r, axis=0),
        "envelope_max_db": np.max(db_r, axis=0),
        "lower_bound_db": _db(rig.lower_bound.freqresp(w)),
        "upper_bound_db": _db(rig.upper_bound.freqresp(w)),
    }


def _points_on_curves(rig, samples, w, phase_curves, at_rad_s) -> dict:
    """L(j w_k) of each sample at the given frequencies, its phase taken on the same branch as the
    plotted (unwrapped) curve: the exact angle plus the whole turns nearest the curve's
    interpolated phase."""
    at = np.asarray(at_rad_s, dtype=float)
    lk = rig.frequency_response(samples, at).open_loop
    interp = np.array([np.interp(np.log(at), np.log(w), row) for row in phase_curves])
    exact = np.degrees(np.angle(lk))
    phase = exact + 360.0 * np.round((interp - exact) / 360.0)
    return {"omega_rad_s": at, "phase_deg": phase, "magnitude_db": _db(lk)}


def _nichols(rig, w, vertices) -> dict:
    lv = rig.frequency_response(vertices, w).open_loop
    ln = rig.frequency_response(np.asarray(rig.nominal())[None, :], w).open_loop
    phv = nichols_phase(lv)
    return {
        "vertices_phase_deg": phv, "vertices_magnitude_db": _db(lv),
        # Sec. 3.2: the 904 rad/s template is the one the paper says penetrates the M-circle
        "vertices_at_template": _points_on_curves(rig, vertices, w, phv, [TEMPLATE_OF_NOTE_RAD_S]),
        "nominal_phase_deg": nichols_phase(ln)[0], "nominal_magnitude_db": _db(ln)[0],
        "nominal_sample": _human_sample(np.asarray(rig.nominal())),
        "m_circle": m_circle(M_CIRCLE_DB),
    }


def step_duration_s(outcomes) -> float:
    """Length of the step figure: Fig. 8's 0.1 s, or longer so that it spans the longest settling
    time (worst case of a ``settling_time`` requirement, s) it is evidence for, plus 20 %."""
    longest = 0.0
    for o in outcomes or ():
        wc = getattr(o, "worst_case", None)
        value = getattr(wc, "value", None)
        unit = (getattr(o, "criterion", None) or {}).get("unit") or "s"
        if getattr(o, "check", None) == "settling_time" and value is not None and math.isfinite(value):
            longest = max(longest, float(value) * (1e-3 if unit == "ms" else 1.0))
    return max(STEP_DURATION_S, 1.2 * longest)


def _steps(rig, vertices, rand, duration_s: float = STEP_DURATION_S) -> dict:
    t = np.linspace(0.0, duration_s, STEP_POINTS)
    lv = rig.loops(vertices)
    lr = rig.loops(rand)
    yv = step_response_batch(lv.closed_num, lv.closed_den, t)
    yr = step_response_batch(lr.closed_num, lr.closed_den, t)
    # the two fixed bounds have different degrees: one call each (never pad a denominator's lead)
    tl = step_response_batch(rig.lower_bound.num_array, rig.lower_bound.den_array, t)[0]
    tu = step_response_batch(rig.upper_bound.num_array, rig.upper_bound.den_array, t)[0]
    return {"time_s": t, "vertices": yv, "envelope_min": np.min(yr, axis=0), "envelope_max": np.max(yr, axis=0),
            "lower_bound": tl, "upper_bound": tu,
            "method": "exact modal step response (verification.metrics.step_response), sampled at time_s"}


def _per_requirement(requirements, outcomes) -> dict:
    out = {}
    by_id = {getattr(r, "id", None): r for r in requirements or ()}
    for o in outcomes or ():
        ps = getattr(o, "per_sample", None) or {}
        samples = ps.get("samples")
        values = ps.get("values")
        if samples is None or values is None or len(values) == 0:
            continue
        cols = ps.get("columns")
        if cols is not None and tuple(cols) != tuple(SAMPLE_COLUMNS):   # not the internal-unit columns
            continue
        x = np.asarray(samples, dtype=float).reshape(-1, 3)
        v = np.asarray([np.nan if val is None else val for val in values], dtype=float)
        valid = np.asarray(ps.get("valid", [True] * v.size), dtype=bool)
        if x.shape[0] != v.size or valid.size != v.size:
            continue
        passed = np.asarray(ps.get("passed", valid), dtype=bool)
        keep = plot_selection(passed if passed.size == v.size else valid, v)
        total = int(ps.get("total", v.size))      # the engine may already keep a subset (it says so)
        x, v, valid = x[keep], v[keep], valid[keep]
        crit = getattr(o, "criterion", None) or {}
        req = by_id.get(o.requirement_id)
        out[o.requirement_id] = {
            "shown": int(keep.size), "total": total,
            "parameters": [
                {"name": "flow_gain", "label": "flow gain K_qi", "unit": "in^3/s/mA", "values": x[:, 0]},
                {"name": "natural_frequency_hz", "label": "natural frequency ω_n", "unit": "Hz",
                 "values": x[:, 1] / _TWO_PI},
                {"name": "damping", "label": "damping ζ", "unit": "1", "values": x[:, 2]},
            ],
            "metric": v, "valid": valid,
            "op": crit.get("op"), "limit": crit.get("value"), "unit": crit.get("unit", ""),
            "check": o.check, "title": getattr(req, "title", o.title),
            "samples_total": int(total), "samples_shown": int(keep.size),
        }
    return out


def plot_selection(passed, values, limit: int = PLOT_SAMPLES) -> np.ndarray:
    """Indices (sorted) of at most ``limit`` samples to plot and record as evidence: every sample
    when there are no more; else the smallest and largest value, then the failing samples (all of
    them, or an even stride through them when they alone exceed half the budget) and an even stride
    through the passing ones.  Deterministic; the verdict and worst case use every sample."""
    passed = np.asarray(passed, dtype=bool)
    v = np.asarray(values, dtype=float)
    n = v.size
    if n <= limit:
        return np.arange(n)

    def stride(idx, k):
        if k <= 0 or idx.size == 0:
            return idx[:0]
        if idx.size <= k:
            return idx
        return idx[np.unique(np.linspace(0, idx.size - 1, k).round().astype(int))]

    finite = np.flatnonzero(np.isfinite(v))
    ends = np.array([finite[np.argmin(v[finite])], finite[np.argmax(v[finite])]]) if finite.size else np.zeros(0, int)
    fail, ok = np.flatnonzero(~passed), np.flatnonzero(passed)
    room = limit - ends.size
    k_fail = min(fail.size, max(room // 2, room - ok.size))
    picked = stride(fail, k_fail)
    picked = np.union1d(picked, stride(ok, room - picked.size))
    return np.union1d(ends, picked).astype(int)      # <= 2 + room = limit indices


def _optional(name: str, producer, rig) -> tuple[Any, str | None]:
    """Plot data from an optional producer; a failure is recorded as a note, never hidden."""
    try:
        return producer(rig), None
    except Exception as exc:  # evidence is not a verdict: record the failure, never hide it
        return None, f"{name} failed: {type(exc).__name__}: {exc}"


def jsonable(obj):
    """numpy -> lists, non-finite floats -> None, tuples -> lists, recursively."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind == "c":
            return {"real": jsonable(obj.real), "imag": jsonable(obj.imag)}
        if obj.dtype.kind in "fiub" and (obj.dtype.kind != "f" or np.isfinite(obj).all()):
            return obj.tolist()            # already plain floats / ints / bools: nothing to replace
        return jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, complex):
        return {"real": jsonable(obj.real), "imag": jsonable(obj.imag)}
    if obj is None or isinstance(obj, str):
        return obj
    if hasattr(obj, "__dataclass_fields__"):
        import dataclasses

        return jsonable(dataclasses.asdict(obj))
    return str(obj)


def default_producers(rig) -> dict:
    """The optional evidence producers for ``rig``: key -> (name, function of the rig)."""
    producers = {"qft": ("models.qft.qft_evidence", qft.qft_evidence)}
    if getattr(rig, "aircraft", None) is not None:
        producers["integrated_simulation"] = ("models.simulation_metrics.simulation_evidence",
                                            simulation_metrics.simulation_evidence)
    return producers


def rig_evidence(rig, requirements, duration_s: float = STEP_DURATION_S) -> dict:
    """The figures' data that need the rig and the requirement documents only, not the outcomes:
    the closed-loop and Nichols series and the step responses over ``duration_s``, each with the
    inputs it was computed for (the random plan, the duration).  :func:`collect` takes it as
    ``base`` (a ``--jobs`` worker computes it while the requirements are evaluated) and uses a piece
    only where its own inputs are the same; otherwise it computes that piece itself."""
    w = frequency_grid()
    vertices = rig.box.vertices()
    plan = _random_plan(requirements, ())
    rand = random_samples(rig.box, plan["n"], plan["seed"])
    return {"plan": plan, "closed_loop": _closed_loop(rig, w, vertices, rand), "nichols": _nichols(rig, w, vertices),
            "step_duration_s": float(duration_s), "step": _steps(rig, vertices, rand, duration_s)}


def collect(rig, requirements, outcomes, *, producers: dict | None = None, base: dict | None = None) -> dict:
    """All plot data of the report (see the module docstring).  JSON-serialisable, no NaN.

    ``producers`` (key -> (name, function of the rig)) adds optional evidence, by default
    :func:`default_producers`; a producer that raises is recorded in ``notes``.  ``base``: what
    :func:`rig_evidence` computed for the same rig and requirements, used where its random plan
    and step duration are the ones of this run (the data are then the same)."""
    w = frequency_grid()
    vertices = rig.box.vertices()
    plan = _random_plan(requirements, outcomes)
    duration = step_duration_s(outcomes)
    same_plan = base is not None and base["plan"] == plan
    same_steps = same_plan and base["step_duration_s"] == duration
    rand = None if same_steps else random_samples(rig.box, plan["n"], plan["seed"])
    ev: dict[str, Any] = {
        "frequency": {"omega_rad_s": w, "hz": w / _TWO_PI},
        "vertices": {"labels": list(rig.box.vertex_labels()),
                     "samples": [_human_sample(x) for x in vertices]},
        "random_samples": plan,
        "closed_loop": base["closed_loop"] if same_plan else _closed_loop(rig, w, vertices, rand),
        "nichols": base["nichols"] if base is not None else _nichols(rig, w, vertices),
        "step": base["step"] if same_steps else _steps(rig, vertices, rand, duration),
        "requirements": _per_requirement(requirements, outcomes),
        "notes": [],
    }
    measured = {}
    for req in requirements or ():
        if getattr(getattr(req, "verification", None), "data", None) is not None:
            data, err = _optional(f"measured evidence of {req.id}", lambda r, req=req: measured_evidence(r, req), rig)
            if data is not None:
                measured[req.id] = data
            if err:
                ev["notes"].append(err)
    if measured:
        ev["measured"] = measured
    if producers is None:
        producers = default_producers(rig)
    for key, (name, producer) in producers.items():
        data, err = _optional(name, producer, rig)
        if data is not None:
            ev[key] = data
        if err:
            ev["notes"].append(err)
    return jsonable(ev)
