"""One requirement on one rig: samples, the check, the worst case, the certificate (``engine``).

:func:`evaluate_requirement` draws the scope's samples (``verification.sampling``), evaluates the
registered check on all of them in chunks, finds the worst sample, proves an interval for the worst
value where a certificate procedure exists (``verification.certify``; a certificate must agree with
every value evaluated, else it is refused) and, where none is proved, runs the bounded local
worst-case search (``verification.worst_case``) from the worst samples.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Callable

import numpy as np

from dlsq.models.servo_valve import SAMPLE_COLUMNS
from dlsq.verification import certify as certification
from dlsq.verification import evidence as _evidence
from dlsq.verification import sampling as _sampling
from dlsq.verification import worst_case as _worst_case
from dlsq.verification.catalog import get_check
from dlsq.verification.record import Outcome, WorstCase
from dlsq.verification.record import summary as _summary

__all__ = ["evaluate_requirement", "SEARCH_STARTS", "CHUNK_SAMPLES", "PLOT_SAMPLES", "summary_statistics",
           "independent_parameters", "INDEPENDENCE_RTOL", "effective_requirement", "overrides_for",
           "display_sample"]

#: How many of the worst samples seed the worst-case search.
SEARCH_STARTS = 3
#: Samples per check call: the checks work on (samples x frequencies) arrays, so memory grows
#: with the chunk, not with the sample count (about 150 MB per chunk for the heaviest check).
CHUNK_SAMPLES = 5000
#: Per-sample points kept per requirement for the report's scatter plots (and results.json
#: evidence, ``evidence.PLOT_SAMPLES``): all of them below this count, else this many (every fixed
#: sample -- nominal, vertices, grid -- the worst one, the rest evenly spread over the random ones).
PLOT_SAMPLES = _evidence.PLOT_SAMPLES

# ---------------------------------------------------------------------------------------------
# adaptors to the sampling / search modules


def _scope_dict(scope, samples: int | None, seed: int | None) -> dict:
    """The scope as a dict with the command-line overrides applied.

    ``samples`` replaces the random count only of scopes that already draw random samples: a
    nominal-only or vertices-only scope stays what its requirement says.  Callers pass ``None``
    for requirements the overrides do not touch (:func:`_overrides_for`)."""
    d = scope.model_dump() if hasattr(scope, "model_dump") else dict(scope)
    if samples is not None and d.get("random"):
        d["random"] = int(samples)
    if seed is not None and d.get("random"):
        d["seed"] = int(seed)
    return d


def _draw(rig, scope: dict):
    """(samples (n, 3), kind per sample, label per sample) for a scope (``sampling.SampleSet``)."""
    res = _sampling.scope_samples(rig, scope)
    x = np.atleast_2d(np.asarray(res.samples, dtype=float))
    return x, list(res.kinds), list(res.sources)


def display_sample(rig, sample) -> dict:
    return dict(_sampling.display_sample(sample))


def _search(search, spec, rig, *, target, options, sense, starts):
    """Run the worst-case search; return the sample it found (3,) and its evaluation count."""
    res = search(spec, rig, target=target, options=options, sense=sense, starts=starts)
    return np.asarray(res.sample, dtype=float).reshape(-1), int(res.evaluations)


# ---------------------------------------------------------------------------------------------
# one requirement


def _worst_index(values: np.ndarray, valid: np.ndarray, sense: str) -> int:
    bad = np.flatnonzero(~valid)
    if bad.size:
        return int(bad[0])
    return int(np.argmin(values)) if sense == "min" else int(np.argmax(values))


def _is_worse(v1, ok1, v2, ok2, sense: str) -> bool:
    """Is (v1, ok1) strictly worse than (v2, ok2)?"""
    if ok1 != ok2:
        return not ok1
    if not ok1:
        return False
    return v1 < v2 if sense == "min" else v1 > v2


def _finite(x) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def _criterion_dict(req, unit: str | None) -> dict:
    c = req.verification.criterion
    if c is None:
        return {"op": None, "value": None, "unit": unit}
    return {"op": c.op, "value": float(c.value), "unit": c.unit}


def _certify(spec, rig, v, crit, value, ok, sample, at, points=None):
    """The requirement's certificate (``verification.certify``), seeded with the sampled worst case;
    ``points``: how many points the scope evaluated (a parameter-free check is exact on one)."""
    incumbent = (value, sample, at) if ok and value is not None else None
    return certification.certify(rig, spec, target=v.of, options=dict(v.options), criterion=crit,
                                 incumbent=incumbent, points=points)


@dataclasses.dataclass(frozen=True)
class _Point:
    """A point of the box with the check's value there and where it came from."""
    x: np.ndarray
    value: float
    ok: bool
    at: float | None
    reason: str | None
    source: str
    label: str

    def worse_of(self, other: "_Point", sense: str) -> "_Point":
        return other if _is_worse(other.value, other.ok, self.value, self.ok, sense) else self


def _meets(crit, p: _Point) -> bool:
    return p.ok and (bool(crit.holds([p.value])[0]) if crit is not None else True)


def _evaluate_at(spec, rig, v, x, source: str, label: str) -> _Point:
    """The check at one point, so that a verdict rests on the check itself."""
    m = spec(rig, np.asarray(x, float)[None, :], target=v.of, options=dict(v.options), **_data_kw(v))
    return _Point(np.asarray(x, float), float(m.values[0]), bool(m.valid[0]),
                  m.at_rad_s[0] if m.at_rad_s is not None else None,
                  m.reasons[0] if m.reasons is not None else None, source, label)


def _search_step(search, spec, rig, v, sense, x, values) -> tuple[_Point, int]:
    """Worst-case search from the worst samples; the point found, re-evaluated."""
    order = np.argsort(values if sense == "min" else -values, kind="stable")
    sx, n_search = _search(search, spec, rig, target=v.of, options=dict(v.options), sense=sense,
                           starts=x[order[:SEARCH_STARTS]])
    return _evaluate_at(spec, rig, v, sx, "search", "worst-case search"), n_search


def _certificate_step(spec, rig, v, crit, sense, worst: _Point, sampled, points=None) -> tuple:
    """(certificate, the check at its attained end or None).

    The certificate is seeded with the sampled worst case and must agree with every valid sampled
    value and with the check's value at its own attained end; otherwise it is refused
    (``certify.check_consistent``).  An exact certificate (a parameter-free check) is at the one
    point already evaluated: nothing more to evaluate."""
    cert = _certify(spec, rig, v, crit, _finite(worst.value), worst.ok, worst.x, _finite(worst.at), points)
    if not cert.certified:
        return cert, None
    cert = certification.check_consistent(cert, sampled, sense)
    if not cert.certified or cert.worst_sample is None or cert.kind == "exact":
        return cert, None
    found = _evaluate_at(spec, rig, v, cert.worst_sample, "certificate", "certificate's worst point")
    if found.ok:
        cert = certification.check_consistent(cert, [found.value], sense,
                                              "the check's value at the certificate's worst point")
    return cert, found


def _data_kw(v) -> dict:
    """The measured data a 'test' check takes (``data=``), else nothing."""
    return {"data": v.data} if getattr(v, "data", None) is not None else {}


def _evaluate_chunked(spec, rig, x, v, progress=None):
    """The check on ``x`` in chunks of :data:`CHUNK_SAMPLES`: (values, valid, at_rad_s or None,
    {index: reason} of the invalid samples).  Peak memory is that of one chunk."""
    n = len(x)
    values = np.empty(n)
    valid = np.empty(n, dtype=bool)
    at = None
    reasons: dict = {}
    data = _data_kw(v)
    for a in range(0, max(n, 1), CHUNK_SAMPLES):
        b = min(a + CHUNK_SAMPLES, n)
        metric = spec(rig, x[a:b], target=v.of, options=dict(v.options), **data)
        if len(metric.values) != b - a:
            raise ValueError(f"check {v.check!r} returned {len(metric.values)} values for {b - a} samples")
        values[a:b] = metric.values
        valid[a:b] = metric.valid
        if metric.at_rad_s is not None:
            if at is None:
                at = np.full(n, np.nan)
            at[a:b] = np.asarray(metric.at_rad_s, dtype=float)
        if metric.reasons is not None:
            reasons.update({a + j: r for j, r in enumerate(metric.reasons) if r})
        if progress is not None and n > CHUNK_SAMPLES:
            progress(b, n)
    return values, valid, at, reasons


def _plot_subset(x, kinds, values, valid, ok, at, worst: int) -> dict:
    """Per-sample arrays for the scatter plots, at most :data:`PLOT_SAMPLES` points (see there);
    ``shown``/``total`` state the count, ``failing_at_rad_s_range`` the extremes of the frequencies
    of *every* failing sample (waiver band checks need all of them, not the shown ones)."""
    n = len(x)
    if n <= PLOT_SAMPLES:
        keep = np.arange(n)
    else:
        fixed = np.flatnonzero(np.asarray(kinds, dtype=object) != "random")[:PLOT_SAMPLES // 2]
        rest = np.setdiff1d(np.arange(n), fixed)
        room = PLOT_SAMPLES - fixed.size - 1
        spread = rest[np.linspace(0, rest.size - 1, max(room, 0)).astype(int)] if rest.size and room > 0 else rest[:0]
        keep = np.unique(np.concatenate([fixed, spread, [worst]]))
    failing = None
    if at is not None:
        fa = at[~ok]
        fa = fa[np.isfinite(fa)]
        failing = [float(fa.min()), float(fa.max())] if fa.size else None
    return {
        "columns": list(SAMPLE_COLUMNS),
        "samples": x[keep].tolist(),
        "values": [_finite(a) for a in values[keep]],
        "valid": [bool(a) for a in valid[keep]],
        "passed": [bool(a) for a in ok[keep]],
        "at_rad_s": [_finite(a) for a in at[keep]] if at is not None else None,
        "shown": int(keep.size),
        "total": int(n),
        "failing_at_rad_s_range": failing,
    }


#: Relative tolerance of "the metric has the same value" in :func:`independent_parameters`.
INDEPENDENCE_RTOL = 1e-9


def independent_parameters(spec, rig, v, worst_x, worst_value) -> tuple:
    """Sample keys (``display_sample`` names) the metric does not depend on near the worst case:
    moving that parameter alone to either end of the box leaves the value unchanged (relative
    ``INDEPENDENCE_RTOL``).  E.g. the steady-state error 100 |1 - T(0)| involves the valve only
    through K_qi (at s = 0 the valve's omega_n and zeta drop out).  Simulation checks are not
    probed (each evaluation is a simulation)."""
    if spec.kind == "simulation" or worst_value is None or not np.isfinite(worst_value):
        return ()
    lo, hi = np.asarray(rig.box.low, dtype=float), np.asarray(rig.box.high, dtype=float)
    base = np.asarray(worst_x, dtype=float).reshape(-1)
    pts = []
    for j in range(base.size):
        for end in (lo[j], hi[j]):
            p = base.copy()
            p[j] = end
            pts.append(p)
    try:
        m = spec(rig, np.asarray(pts), target=v.of, options=dict(v.options))
    except Exception:  # a probe that cannot be evaluated claims nothing
        return ()
    vals = np.asarray(m.values, dtype=float).reshape(base.size, 2)
    ok = np.asarray(m.valid, dtype=bool).reshape(base.size, 2)
    tol = INDEPENDENCE_RTOL * max(1.0, abs(float(worst_value)))
    keys = list(_sampling.display_sample(base))
    return tuple(keys[j] for j in range(base.size)
                 if lo[j] < hi[j] and ok[j].all() and np.all(np.abs(vals[j] - worst_value) <= tol))


def summary_statistics(values, valid, ok) -> dict:
    """Summary of the metric over every evaluated sample (the search point excluded): count,
    invalid and failing counts, min, max, mean, standard deviation and the 1/50/99 % quantiles of
    the valid finite values."""
    v = np.asarray(values, dtype=float)[np.asarray(valid, dtype=bool)]
    v = v[np.isfinite(v)]
    out = {"samples": int(np.size(values)), "invalid": int(np.count_nonzero(~np.asarray(valid, dtype=bool))),
           "failed": int(np.count_nonzero(~np.asarray(ok, dtype=bool)))}
    if v.size:
        q = np.quantile(v, [0.01, 0.5, 0.99])
        out.update({"min": float(v.min()), "max": float(v.max()), "mean": float(v.mean()), "std": float(v.std()),
                    "p01": float(q[0]), "median": float(q[1]), "p99": float(q[2])})
    return out


def evaluate_requirement(rig, req, *, samples: int | None = None, seed: int | None = None,
                         search: Callable | None = None, certify: bool = True,
                         progress: Callable[[int, int], None] | None = None) -> Outcome:
    """Evaluate one (non-decomposition) requirement on ``rig``; never raises for a failing check.

    ``search`` is the worst-case search (default :func:`verification.worst_case.search`);
    ``samples``/``seed`` apply only to analysis requirements (:func:`_overrides_for`);
    ``progress(done, total)`` is called after each chunk of a long evaluation.
    With ``certify`` a frequency-domain requirement also gets a proved interval for its worst value
    over the continuous box (``verification.certify``); a requirement whose sampling passes but
    whose proved worst side does not meet the criterion (or straddles it) fails."""
    search = search or _worst_case.search
    t0 = time.perf_counter()
    v = req.verification
    samples, seed = overrides_for(v, samples, seed)
    scope = _scope_dict(v.scope, samples, seed)
    crit = v.criterion
    unit = crit.unit if crit is not None else None
    base = dict(requirement_id=req.id, title=req.title, check=v.check, target=v.of, scope=scope)
    try:
        spec = get_check(v.check)
        unit = unit or spec.unit
        x, kinds, labels = _draw(rig, scope)
        if len(x) == 0:                 # an empty evaluation domain is an error, never a pass
            raise ValueError("empty evaluation domain: the scope selects no samples")
        values, valid, at, reasons = _evaluate_chunked(spec, rig, x, v, progress)
        sense = crit.sense if crit is not None else "max"
        ok = valid & crit.holds(values) if crit is not None else valid.copy()
        i = _worst_index(values, valid, sense)
        worst = _Point(x[i], values[i], bool(valid[i]), at[i] if at is not None else None,
                       reasons.get(i) if reasons else None, kinds[i], labels[i])
        n_eval, n_fail = len(x), int(np.count_nonzero(~ok))
        cert = None
        if certify:
            cert, found = _certificate_step(spec, rig, v, crit, sense, worst, values[valid], len(x))
            if found is not None and found.ok:
                n_eval += 1
                n_fail += int(not _meets(crit, found))
                worst = worst.worse_of(found, sense)
        if v.scope.worst_case_search and worst.ok and not (cert is not None and cert.certified):
            # a certified requirement needs no local search: its proved interval brackets the worst
            # value and its attained end has just been evaluated
            found, n_search = _search_step(search, spec, rig, v, sense, x, values)
            n_eval += max(n_search, 1)
            n_fail += int(not _meets(crit, found))
            worst = worst.worse_of(found, sense)
        passed = n_fail == 0
        if cert is not None and cert.certified and cert.verdict == "fail" and passed:
            passed = False                  # the proved worst side decides (a straddle fails)
        w_x, w_val, w_ok, w_at, w_reason = worst.x, worst.value, worst.ok, worst.at, worst.reason
        w_source, w_label = worst.source, worst.label
        # an invalid worst sample (its metric undefined, e.g. an unstable loop) has no value: the
        # record and every view say "undefined" with the reason, never a number (nor where it is)
        value = _finite(w_val) if w_ok else None
        margin = crit.margin(value) if (crit is not None and value is not None and w_ok) else None
        shown = display_sample(rig, w_x)
        indep = independent_parameters(spec, rig, v, w_x, w_val) if w_ok else ()
        worst = WorstCase(value=value, margin=_finite(margin), sample=shown,
                          frequency_rad_s=_finite(w_at) if w_ok else None, source=str(w_source),
                          note=str(w_reason) if (w_reason and not w_ok) else "",
                          label=str(w_label), independent_of=indep)
        # a proof contradicted by a value of the run is a defect of the proof machinery: the
        # requirement is an error (never a pass resting on the samples alone), with the reason
        contradicted = cert is not None and cert.reason.startswith(certification.INCONSISTENT)
        verdict = "error" if contradicted else ("pass" if passed else "fail")
        per_sample = _plot_subset(x, kinds, values, valid, ok, at, i)
        stats = summary_statistics(values, valid, ok)
        out = Outcome(**base, verdict=verdict, criterion=_criterion_dict(req, unit), worst_case=worst,
                      samples_evaluated=n_eval, samples_failed=n_fail, message="",
                      per_sample=per_sample, statistics=stats, duration_s=time.perf_counter() - t0,
                      certificate=cert.to_json() if cert is not None else None,
                      certified=bool(cert is not None and cert.certified),
                      certificate_partition=_partition(cert), error=cert.reason if contradicted else None)
        return dataclasses.replace(out, message=_summary.message(out))
    except Exception as exc:  # a broken check must not stop the qualification of the others
        text = f"{type(exc).__name__}: {exc}"
        return Outcome(**base, verdict="error", criterion=_criterion_dict(req, unit), worst_case=None,
                       samples_evaluated=0, samples_failed=0,
                       message=_summary.error_message(req.id, v.check, text), error=text,
                       duration_s=time.perf_counter() - t0)


def _partition(cert) -> tuple:
    p = getattr(cert, "partition", None)
    return tuple(tuple(float(v) for v in c.reshape(-1)) for c in p) if p is not None and len(p) else ()



def effective_requirement(req, samples: int | None, seed: int | None):
    """``req`` with the run's random-count/seed overrides applied to its scope (same rule as
    :func:`evaluate_requirement`)."""
    v = req.verification
    samples, seed = overrides_for(v, samples, seed)
    if v.method == "decomposition" or (samples is None and seed is None):
        return req
    d = _scope_dict(v.scope, samples, seed)
    return req.model_copy(update={"verification": v.model_copy(update={"scope": v.scope.model_copy(update=d)})})


def overrides_for(v, samples: int | None, seed: int | None) -> tuple:
    """(samples, seed) as they apply to a requirement's verification: ``--samples``/``--seed``
    resize/reseed the random part of *analysis* scopes only; simulation (costlier) and inspection
    requirements keep the scope their document states."""
    if v.method != "analysis":
        return None, None
    return samples, seed
