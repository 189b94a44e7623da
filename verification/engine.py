"""The qualification engine: requirements x rig -> :class:`verification.record.Qualification`.

For each requirement (in the set's parent-before-child order):

1. ``verification.sampling.scope_samples(rig, scope)`` gives the points of the uncertainty box the
   requirement's scope asks for (nominal, vertices, grid, seeded random); ``samples``/``seed``
   passed to :func:`qualify` override the scope's random count and seed;
2. the registered check computes its metric for all of them at once;
3. each sample is compared with the criterion; an invalid sample (``Metric.valid`` False) fails
   whatever its value.  The worst sample is an invalid one if there is one, else the smallest value
   (for ``>=``, ``>``) or the largest (for ``<=``, ``<``);
4. with ``worst_case_search`` a bounded local search (``verification.worst_case.search``) starts
   from the k worst samples and the worse of the two worst cases is kept;
5. a check that raises gives verdict ``error`` with its message; the run goes on.

``decomposition`` requirements have no check: their verdict is the worst of their children's
(error > fail > waived > pass), computed after the waivers are applied.  Nothing here reads or
writes files except the version/git probes recorded in ``configuration``.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import platform
import time
from pathlib import Path
from typing import Callable, Iterable

import control
import jinja2
import matplotlib
import numpy as np
import pydantic
import scipy
import yaml

import dlsq

from dlsq.models.servo_valve import SAMPLE_COLUMNS

from . import cache as _cache
from . import certify as certification
from . import consistency as _consistency
from . import evidence as _evidence
from . import identity as _identity
from . import sampling as _sampling
from . import summary as _summary
from . import traceability as _traceability
from . import worst_case as _worst_case
from .identity import git_state
from .record import Outcome, Qualification, WorstCase
from .catalog import get_check

__all__ = ["qualify", "evaluate_requirement", "vertex_records", "software_versions", "git_state",
           "SEARCH_STARTS", "VERDICT_RANK"]

#: How many of the worst samples seed the worst-case search.
SEARCH_STARTS = 3
#: Severity of verdicts, for "worst of children".
VERDICT_RANK = {"pass": 0, "waived": 1, "fail": 2, "error": 3}


# ---------------------------------------------------------------------------------------------
# adaptors to the sampling / search modules


def _scope_dict(scope, samples: int | None, seed: int | None) -> dict:
    """The scope as a dict with the command-line overrides applied.

    ``samples`` replaces the random count only of scopes that already draw random samples: a
    nominal-only or vertices-only scope stays what its requirement says."""
    d = scope.model_dump() if hasattr(scope, "model_dump") else dict(scope)
    if samples is not None and d.get("random"):
        d["random"] = int(samples)
    if seed is not None:
        d["seed"] = int(seed)
    return d


def _draw(rig, scope: dict):
    """(samples (n, 3), kind per sample, label per sample) for a scope (``sampling.SampleSet``)."""
    res = _sampling.scope_samples(rig, scope)
    x = np.atleast_2d(np.asarray(res.samples, dtype=float))
    return x, list(res.kinds), list(res.sources)


def _display(rig, sample) -> dict:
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


def _certify(spec, rig, v, crit, value, ok, sample, at):
    """The requirement's certificate (``verification.certify``), seeded with the sampled worst case."""
    incumbent = (value, sample, at) if ok and value is not None else None
    return certification.certify(rig, spec, target=v.of, options=dict(v.options), criterion=crit,
                                 incumbent=incumbent)


def evaluate_requirement(rig, req, *, samples: int | None = None, seed: int | None = None,
                         search: Callable | None = None, certify: bool = True) -> Outcome:
    """Evaluate one (non-decomposition) requirement on ``rig``; never raises for a failing check.

    ``search`` is the worst-case search (default :func:`verification.worst_case.search`).
    With ``certify`` a frequency-domain requirement also gets a proved interval for its worst value
    over the continuous box (``verification.certify``); a requirement whose sampling passes but
    whose proved worst side does not meet the criterion (or straddles it) fails."""
    search = search or _worst_case.search
    t0 = time.perf_counter()
    v = req.verification
    scope = _scope_dict(v.scope, _samples_for(v, samples), seed)
    crit = v.criterion
    unit = crit.unit if crit is not None else None
    base = dict(requirement_id=req.id, title=req.title, check=v.check, target=v.of, scope=scope)
    try:
        spec = get_check(v.check)
        unit = unit or spec.unit
        x, kinds, labels = _draw(rig, scope)
        data = {"data": v.data} if getattr(v, "data", None) is not None else {}
        metric = spec(rig, x, target=v.of, options=dict(v.options), **data)
        values, valid = metric.values, metric.valid
        if len(values) != len(x):
            raise ValueError(f"check {v.check!r} returned {len(values)} values for {len(x)} samples")
        at = metric.at_rad_s
        reasons = metric.reasons
        sense = crit.sense if crit is not None else "max"
        ok = valid & crit.holds(values) if crit is not None else valid.copy()
        i = _worst_index(values, valid, sense)
        w_x, w_val, w_ok = x[i], values[i], bool(valid[i])
        w_at = at[i] if at is not None else None
        w_reason = reasons[i] if reasons is not None else None
        w_source, w_label = kinds[i], labels[i]
        n_eval, n_fail = len(x), int(np.count_nonzero(~ok))
        if v.scope.worst_case_search and w_ok:
            order = np.argsort(values if sense == "min" else -values, kind="stable")
            starts = x[order[:SEARCH_STARTS]]
            sx, n_search = _search(search, spec, rig, target=v.of, options=dict(v.options), sense=sense, starts=starts)
            # re-evaluate the point found, so the verdict rests on the check itself
            m2 = spec(rig, sx[None, :], target=v.of, options=dict(v.options))
            s_val, s_ok = float(m2.values[0]), bool(m2.valid[0])
            n_eval += max(n_search, 1)
            s_pass = s_ok and (bool(crit.holds([s_val])[0]) if crit is not None else True)
            if not s_pass:
                n_fail += 1
            if _is_worse(s_val, s_ok, w_val, w_ok, sense):
                w_x, w_val, w_ok, w_source, w_label = sx, s_val, s_ok, "search", "worst-case search"
                w_at = m2.at_rad_s[0] if m2.at_rad_s is not None else None
                w_reason = m2.reasons[0] if m2.reasons is not None else None
        passed = n_fail == 0
        value = _finite(w_val)
        cert = _certify(spec, rig, v, crit, value, w_ok, w_x, _finite(w_at)) if certify else None
        if cert is not None and cert.certified and cert.verdict == "fail" and passed:
            passed = False                  # the proved worst side decides (a straddle fails)
        margin = crit.margin(value) if (crit is not None and value is not None and w_ok) else None
        shown = _display(rig, w_x)
        worst = WorstCase(value=value, margin=_finite(margin), sample=shown, frequency_rad_s=_finite(w_at),
                          source=str(w_source), note=str(w_reason) if (w_reason and not w_ok) else "",
                          label=str(w_label))
        verdict = "pass" if passed else "fail"
        per_sample = {
            "columns": list(SAMPLE_COLUMNS),
            "samples": x.tolist(),
            "values": [_finite(a) for a in values],
            "valid": [bool(a) for a in valid],
            "passed": [bool(a) for a in ok],
            "at_rad_s": [_finite(a) for a in at] if at is not None else None,
        }
        out = Outcome(**base, verdict=verdict, criterion=_criterion_dict(req, unit), worst_case=worst,
                      samples_evaluated=n_eval, samples_failed=n_fail, message="",
                      per_sample=per_sample, duration_s=time.perf_counter() - t0,
                      certificate=cert.to_json() if cert is not None else None,
                      certified=bool(cert is not None and cert.certified),
                      certificate_partition=_partition(cert))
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


def _decomposition(req, children: list[Outcome]) -> Outcome:
    if not children:
        verdict = "error"
    else:
        verdict = max((o.verdict for o in children), key=VERDICT_RANK.__getitem__)
    return Outcome(
        requirement_id=req.id, title=req.title, verdict=verdict, check="decomposition", target="",
        criterion={"op": None, "value": None, "unit": None}, worst_case=None,
        samples_evaluated=sum(o.samples_evaluated for o in children),
        samples_failed=sum(o.samples_failed for o in children),
        scope={"children": [o.requirement_id for o in children]},
        message=_summary.decomposition_message(req.id, verdict, children),
    )


# ---------------------------------------------------------------------------------------------
# the record


def _effective(req, samples: int | None, seed: int | None):
    """``req`` with the run's random-count/seed overrides applied to its scope (same rule as
    :func:`evaluate_requirement`)."""
    v = req.verification
    if v.method == "decomposition" or (samples is None and seed is None):
        return req
    d = _scope_dict(v.scope, _samples_for(v, samples), seed)
    return req.model_copy(update={"verification": v.model_copy(update={"scope": v.scope.model_copy(update=d)})})


def _samples_for(v, samples: int | None) -> int | None:
    # --samples sizes the analysis scopes; a simulation keeps its own (costlier) sample count
    return samples if v.method != "simulation" else None


def vertex_records(rig) -> list[dict]:
    """The 8 extreme cases with L and T as coefficients (descending powers of s, s in rad/s)."""
    vx = rig.box.vertices()
    labels = rig.box.vertex_labels()
    loops = rig.loops(vx)
    out = []
    for i, label in enumerate(labels):
        params = _display(rig, vx[i])
        params_internal = {name: float(vx[i, j]) for j, name in enumerate(SAMPLE_COLUMNS)}
        out.append({
            "label": label,
            "parameters": params,
            "parameters_internal": params_internal,   # in^3/s/mA, rad/s, 1
            "open_loop": {"num": loops.open_num[i].tolist(), "den": loops.open_den[i].tolist()},
            "closed_loop": {"num": loops.closed_num[i].tolist(), "den": loops.closed_den[i].tolist()},
        })
    return out


def software_versions() -> dict:
    """Versions of Python, the numerical stack and dlsq (each package's own ``__version__``)."""
    return {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "control": control.__version__, "pydantic": pydantic.__version__, "yaml": yaml.__version__,
            "jinja2": jinja2.__version__, "matplotlib": matplotlib.__version__, "dlsq": dlsq.__version__}


def _input_folder(rig, requirements) -> Path:
    """The folder whose version state is recorded: the requirement set's, else the rig file's."""
    files = list(dict(getattr(requirements, "files", {}) or {}))
    if files:
        return Path(files[0]).resolve().parent
    if getattr(rig, "file", None):
        return Path(rig.file).resolve().parent
    return Path.cwd()


_relpath = _identity.relpath


def _summary_of(o: Outcome) -> Outcome:
    """The outcome with its final one-line message (after waivers changed verdicts)."""
    if o.check == "decomposition":
        return o
    if o.verdict == "error":
        return dataclasses.replace(o, message=_summary.error_message(o.requirement_id, o.check, o.error))
    return dataclasses.replace(o, message=_summary.message(o))


def qualify(rig, requirements, *, samples: int | None = None, seed: int | None = None, waivers=(),
            today=None, progress: Callable[[int, int, str], None] | None = None,
            command_line: Iterable[str] | None = None, extra_inputs: dict | None = None,
            collect_evidence: bool = True, search: Callable | None = None,
            collect: Callable | None = None, analyse: Callable | None = None,
            certify: bool = True) -> Qualification:
    """Qualify ``rig`` against ``requirements`` (a :class:`RequirementSet` or requirements in order).

    ``samples``/``seed`` override every scope's random count and seed; ``waivers`` are passed to
    ``verification.waivers.apply_waivers`` with ``today`` (default: today, UTC);
    ``progress(i, n, requirement_id)`` is called before each requirement (i from 1);
    ``extra_inputs`` adds path -> SHA-256 entries (waiver files, any other file a verdict rests on)
    to ``inputs``; measured-data files named by the requirements go in ``requirements.data_files``
    (path -> SHA-256, on the :class:`RequirementSet`).  Every entry of ``inputs`` enters the
    ``configuration_id`` (:mod:`verification.identity`) with the ``--set`` overrides, ``samples``,
    ``seed`` and the software versions, and has its version state in ``input_versions``;
    ``collect_evidence=False`` skips the report's plot data and the consistency findings (the
    pytest plugin, which renders no report); they decide no verdict.
    ``search``, ``collect`` and ``analyse`` are the worst-case search, the evidence collector and
    the consistency analysis (defaults: :func:`verification.worst_case.search`,
    :func:`verification.evidence.collect`, :func:`verification.consistency.analyse`).
    ``certify=False`` skips the certificates (``verification.certify``): verdicts then rest on
    sampling and search alone.
    """
    search = search or _worst_case.search
    collect = collect or _evidence.collect
    analyse = analyse or _consistency.analyse
    started = _dt.datetime.now(_dt.timezone.utc)
    reqs = tuple(requirements)
    n = len(reqs)
    outcomes: dict[str, Outcome] = {}
    with _cache.run_cache():           # closed-loop poles / step responses shared by the checks
        for k, req in enumerate(reqs):
            if progress is not None:
                progress(k + 1, n, req.id)
            if req.verification.method != "decomposition":
                outcomes[req.id] = evaluate_requirement(rig, req, samples=samples, seed=seed, search=search,
                                                        certify=certify)

    def children(rid):
        return [r for r in reqs if rid in r.derived_from]

    def decompose(current: dict) -> dict:
        out = dict(current)
        for req in reversed(reqs):     # children come after parents: resolve bottom-up
            if req.verification.method == "decomposition":
                own = out.get(req.id)
                if own is not None and own.verdict == "waived":
                    continue           # waived directly: keep the waiver (an expired, out-of-scope
                                       # or unused waiver record does not freeze the verdict)
                out[req.id] = _decomposition(req, [out[c.id] for c in children(req.id) if c.id in out])
        return out

    outcomes = decompose(outcomes)
    ordered = [outcomes[r.id] for r in reqs]
    if waivers:
        from .waivers import apply_waivers

        today = today or started.date()
        ordered = list(apply_waivers(tuple(ordered), waivers, today))
        outcomes = decompose({o.requirement_id: o for o in ordered})
        ordered = [outcomes[r.id] for r in reqs]
    prints = {r.id: _identity.fingerprint(r) for r in reqs}
    ordered = tuple(dataclasses.replace(_summary_of(o), fingerprint=prints.get(o.requirement_id, ""))
                    for o in ordered)

    inputs, roles = {}, {}

    def add(path, sha, role):
        inputs[_relpath(path)] = sha
        roles[_relpath(path)] = role

    if getattr(rig, "file", None):
        add(rig.file, rig.sha256, "rig")
    for path, sha in dict(getattr(requirements, "files", {}) or {}).items():
        add(path, sha, "requirement")
    # measured-data files the requirements read (RequirementSet.data_files: path -> SHA-256)
    for path, sha in dict(getattr(requirements, "data_files", {}) or {}).items():
        add(path, sha, "data")
    waiver_files = {_relpath(w.file) for w in waivers if getattr(w, "file", "")}
    for path, sha in dict(extra_inputs or {}).items():
        add(path, sha, "waiver" if _relpath(path) in waiver_files else "input")
    software = software_versions()
    overrides = [[k, v] for k, v in getattr(rig, "overrides", ())]
    payload = _identity.configuration_payload(inputs=inputs, roles=roles, overrides=overrides, samples=samples,
                                              seed=seed, software=software)
    versions = _identity.input_versions(list(inputs))
    git = git_state(_input_folder(rig, requirements))
    configuration = {
        "command_line": list(command_line) if command_line is not None else None,
        "samples": samples,
        "seed": seed,
        "rig_overrides": overrides,
        "waivers": len(tuple(waivers)),
        "certificates": bool(certify),
        "today": str(today) if today else None,
        "started_at": started.isoformat(timespec="seconds").replace("+00:00", "Z"),
        "git_commit": git["commit"],
        # the run is dirty when any input file is not tracked-clean (input_versions has the detail)
        "git_dirty": _identity.run_is_dirty(versions),
        "git_state": git["state"],
    }
    evidence: dict = {}
    consistency: list = []
    warnings: list[str] = []
    if collect_evidence:
        try:
            # the documents as evaluated: --samples/--seed overrides applied to their scopes
            evidence = collect(rig, tuple(_effective(r, samples, seed) for r in reqs), ordered)
        except Exception as exc:  # plot data decides no verdict: record the failure, keep the verdicts
            warnings.append(f"evidence not collected: {type(exc).__name__}: {exc}")
            evidence = {"error": warnings[-1]}
    if collect_evidence:
        try:
            consistency = list(analyse(rig, reqs))
        except Exception as exc:  # findings inform the reader, they decide no verdict
            warnings.append(f"consistency not analysed: {type(exc).__name__}: {exc}")
            consistency = [{"error": warnings[-1]}]
    configuration["warnings"] = warnings
    finished = _dt.datetime.now(_dt.timezone.utc)
    configuration["finished_at"] = finished.isoformat(timespec="seconds").replace("+00:00", "Z")
    return Qualification(rig=rig, requirements=reqs, outcomes=ordered, inputs=inputs,
                         software=software, configuration=configuration,
                         vertices=vertex_records(rig), evidence=evidence, consistency=consistency,
                         configuration_id=_identity.configuration_id(payload), identity=payload,
                         input_versions=versions, traceability=_traceability.build(reqs, ordered))
