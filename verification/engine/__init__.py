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
import importlib.metadata as metadata
import platform
from pathlib import Path
from typing import Any, Callable, Iterable

import dlsq
from dlsq.models.servo_valve import SAMPLE_COLUMNS
from dlsq.verification import cache as _cache
from dlsq.verification import consistency as _consistency
from dlsq.verification import evidence as _evidence
from dlsq.verification import worst_case as _worst_case
from dlsq.verification.engine import parallel as _parallel
from dlsq.verification.engine import requirement
from dlsq.verification.engine.requirement import (CHUNK_SAMPLES, INDEPENDENCE_RTOL, PLOT_SAMPLES, SEARCH_STARTS,
                                                  display_sample, effective_requirement, evaluate_requirement,
                                                  independent_parameters, summary_statistics)
from dlsq.verification.record import Outcome, Qualification
from dlsq.verification.record import identity as _identity
from dlsq.verification.record import summary as _summary
from dlsq.verification.record import traceability as _traceability
from dlsq.verification.record.identity import git_state

__all__ = ["qualify", "evaluate_requirement", "vertex_records", "software_versions", "git_state",
           "SEARCH_STARTS", "VERDICT_RANK", "CHUNK_SAMPLES", "PLOT_SAMPLES", "summary_statistics",
           "decomposition_outcome", "independent_parameters", "INDEPENDENCE_RTOL", "effective_requirement",
           "requirement"]
# (the names from ``engine.requirement`` are re-exported: ``dlsq.verification.engine`` is the API)

#: Severity of verdicts, for "worst of children".
VERDICT_RANK = {"pass": 0, "waived": 1, "fail": 2, "error": 3}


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


def decomposition_outcome(req, children: list) -> Outcome:
    """A decomposition requirement's outcome: the worst verdict of its children's outcomes
    (error > fail > waived > pass; no children: error)."""
    return _decomposition(req, children)


# ---------------------------------------------------------------------------------------------
# the record

def vertex_records(rig) -> list[dict]:
    """The 8 extreme cases with L and T as coefficients (descending powers of s, s in rad/s)."""
    vx = rig.box.vertices()
    labels = rig.box.vertex_labels()
    loops = rig.loops(vx)
    out = []
    for i, label in enumerate(labels):
        params = display_sample(rig, vx[i])
        params_internal = {name: float(vx[i, j]) for j, name in enumerate(SAMPLE_COLUMNS)}
        out.append({
            "label": label,
            "parameters": params,
            "parameters_internal": params_internal,   # in^3/s/mA, rad/s, 1
            "open_loop": {"num": loops.open_num[i].tolist(), "den": loops.open_den[i].tolist()},
            "closed_loop": {"num": loops.closed_num[i].tolist(), "den": loops.closed_den[i].tolist()},
        })
    return out


#: record key -> distribution name of the packages whose versions are recorded
_DISTRIBUTIONS = {"numpy": "numpy", "scipy": "scipy", "control": "control", "pydantic": "pydantic",
                  "yaml": "PyYAML", "jinja2": "Jinja2", "mpmath": "mpmath", "flint": "python-flint"}


def software_versions() -> dict:
    """Versions of Python, the numerical stack and dlsq, from the installed packages' metadata
    (importing python-control just to read a version string costs seconds).  The runtime
    dependencies that compute or render the record: mpmath (clustered roots) and python-flint
    (the certificates' ball arithmetic) are among them; matplotlib is not (the report's figures
    are written as SVG directly)."""
    out = {"python": platform.python_version()}
    for key, dist in _DISTRIBUTIONS.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = "not installed"
    out["dlsq"] = dlsq.__version__
    return out


def _inputs_of(rig, requirements, waivers, extra_inputs) -> tuple[dict, dict]:
    """(path -> SHA-256, path -> role) of every file the run's verdicts rest on: the rig, the
    requirement documents, their measured data, the waivers and any further input."""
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
        if _relpath(path) not in inputs:   # a file the engine read itself keeps the hash of the bytes it read
            add(path, sha, "waiver" if _relpath(path) in waiver_files else "input")
    return inputs, roles


def _run_facts(rig, requirements, inputs) -> tuple[dict, dict, dict]:
    """(software versions, the inputs' version states, the git state of the input folder): package
    metadata and git subprocesses, independent of the evaluation (a parallel run gathers them in
    the calling process while its workers compute)."""
    return (software_versions(), _identity.input_versions(list(inputs)),
            git_state(_input_folder(rig, requirements)))


def _input_folder(rig, requirements) -> Path:
    """The folder whose version state is recorded: the requirement set's, else the rig file's."""
    files = list(dict(getattr(requirements, "files", {}) or {}))
    if files:
        return Path(files[0]).resolve().parent
    if getattr(rig, "file", None):
        return Path(rig.file).resolve().parent
    return Path.cwd()


_relpath = _identity.relpath


def _same_as_declared(rig, requirements):
    """``requirements`` when it is the rig's declared set read from the very same files (the
    declared folder holds exactly its files, byte for byte: reading it again gives the same set),
    else None (``describe`` then reads the declared set itself)."""
    import hashlib

    from dlsq.models.validation import yaml_files
    from dlsq.verification.requirements.requirement_set import declared_folder

    folder = declared_folder(rig)
    files = dict(getattr(requirements, "files", {}) or {})
    if folder is None or not files or not Path(folder).is_dir():
        return None
    try:
        found, unreadable = yaml_files(folder)
        if unreadable:
            return None
        current = {str(p.resolve()): hashlib.sha256(p.read_bytes()).hexdigest() for p in found}
    except OSError:
        return None
    return requirements if current == {str(Path(p).resolve()): sha for p, sha in files.items()} else None


def _summary_of(o: Outcome) -> Outcome:
    """The outcome with its final one-line message (after waivers changed verdicts)."""
    if o.check == "decomposition":
        return o
    if o.verdict == "error":
        return dataclasses.replace(o, message=_summary.error_message(o.requirement_id, o.check, o.error))
    return dataclasses.replace(o, message=_summary.message(o))


def _one_blas_thread(fn):
    """Run ``fn`` with one BLAS thread, as every ``--jobs`` worker runs (``parallel._init_worker``):
    a BLAS's threads split its sums differently, so a part computed in this process with the
    library's default threads and the same part computed by a worker differed by ~1e-9 (the
    nonlinear simulation's worst values, measured in fresh processes).  The record must be the same
    for any ``jobs`` (``dlsq verify`` compares it exactly).  ``threadpoolctl`` limits the libraries
    already loaded; the environment variables, set for the call and restored after it, limit those
    loaded during it (scipy's own OpenBLAS is loaded by the first scipy import; it keeps the one
    thread it started with)."""
    import functools
    import os

    names = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from threadpoolctl import threadpool_limits

        before = {k: os.environ.get(k) for k in names}
        os.environ.update({k: "1" for k in names})
        try:
            with threadpool_limits(limits=1):
                return fn(*args, **kwargs)
        finally:
            for k, v in before.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v

    return wrapper


@_one_blas_thread
def qualify(rig, requirements, *, samples: int | None = None, seed: int | None = None, waivers=(),
            today=None, progress: Callable[[int, int, str], None] | None = None,
            command_line: Iterable[str] | None = None, extra_inputs: dict | None = None,
            collect_evidence: bool = True, search: Callable | None = None,
            collect: Callable | None = None, analyse: Callable | None = None,
            certify: bool = True, jobs: int = 1,
            chunk_progress: Callable[[str, int, int], None] | None = None,
            input_warnings: Iterable = (), idle: Callable[[], Any] | None = None) -> Qualification:
    """Qualify ``rig`` against ``requirements`` (a :class:`RequirementSet` or requirements in order).

    ``samples``/``seed`` override every scope's random count and seed; ``waivers`` are passed to
    ``verification.waivers.apply_waivers`` with ``today`` (default: today, UTC);
    ``progress(i, n, requirement_id)`` is called before each requirement (i from 1);
    ``chunk_progress(requirement_id, done, total)`` is called after each chunk of samples of a
    long evaluation (more than :data:`CHUNK_SAMPLES` samples);
    ``input_warnings`` (``Issue`` records from the loaders) are recorded in
    ``configuration.input_warnings``;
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
    ``jobs`` > 1 evaluates the requirements, the rig-only evidence and the consistency analysis in
    that many forked worker processes (:mod:`verification.engine.parallel`); the record is the same
    (``progress`` is then called as each requirement finishes, in the order they finish), and
    ``idle()``, if given, once in this process while the workers compute: work the caller needs
    after the run (the CLI prepares the report's template); it decides nothing and what it raises
    is ignored.  The software versions and the inputs' version and git states are gathered then
    too (after the run where it runs in one process).
    """
    search = search or _worst_case.search
    collect = collect or _evidence.collect
    analyse = analyse or _consistency.analyse
    started = _dt.datetime.now(_dt.timezone.utc)
    reqs = tuple(requirements)
    n = len(reqs)
    if n == 0:                         # an empty set would read "qualified": never a pass
        raise ValueError("qualify: no requirements to evaluate (an empty requirement set is never a pass)")
    jobs = int(jobs)
    if jobs < 1:
        raise ValueError(f"qualify: jobs must be at least 1. Found: {jobs}")
    waivers = tuple(waivers)
    inputs, roles = _inputs_of(rig, requirements, waivers, extra_inputs)
    facts: dict = {}                   # the run's software and version facts, gathered while workers compute

    def meanwhile():                   # what it raises is met again after the run (run() ignores it)
        try:
            facts["run"] = _run_facts(rig, requirements, inputs)
        finally:
            if idle is not None:
                idle()

    outcomes: dict[str, Outcome] = {}
    early: dict = {}                   # evidence producers / consistency computed by the workers
    with _cache.run_cache():           # closed-loop poles / step responses shared by the checks
        if jobs > 1 and _parallel.fork_available():
            outcomes, early = _parallel.evaluate(rig, reqs, jobs, progress, chunk_progress, collect_evidence,
                                                 collect is _evidence.collect, analyse, meanwhile, samples=samples,
                                                 seed=seed, search=search, certify=certify)
        else:
            for k, req in enumerate(reqs):
                if progress is not None:
                    progress(k + 1, n, req.id)
                if req.verification.method != "decomposition":
                    step = None if chunk_progress is None else (lambda d, t, rid=req.id: chunk_progress(rid, d, t))
                    outcomes[req.id] = evaluate_requirement(rig, req, samples=samples, seed=seed, search=search,
                                                            certify=certify, progress=step)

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
        from dlsq.verification.requirements.waivers import apply_waivers

        today = today or started.date()
        ordered = list(apply_waivers(tuple(ordered), waivers, today))
        outcomes = decompose({o.requirement_id: o for o in ordered})
        ordered = [outcomes[r.id] for r in reqs]
    prints = {r.id: _identity.fingerprint(r) for r in reqs}
    ordered = tuple(dataclasses.replace(_summary_of(o), fingerprint=prints.get(o.requirement_id, ""))
                    for o in ordered)

    software, versions, git = facts.get("run") or _run_facts(rig, requirements, inputs)
    overrides = [[k, v] for k, v in getattr(rig, "overrides", ())]
    payload = _identity.configuration_payload(inputs=inputs, roles=roles, overrides=overrides, samples=samples,
                                              seed=seed, software=software)
    configuration = {
        "command_line": list(command_line) if command_line is not None else None,
        "samples": samples,
        "seed": seed,
        "rig_overrides": overrides,
        "waivers": len(waivers),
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
            effective = tuple(effective_requirement(r, samples, seed) for r in reqs)
            if "producers" in early:     # the rig-only producers ran in the workers
                # the rig-only series too, unless that part raised (collect then meets the error itself)
                done = early.get("evidence")
                base = done.result if done is not None and done.error is None else None
                evidence = collect(rig, effective, ordered, producers=early["producers"], base=base)
            else:
                evidence = collect(rig, effective, ordered)
        except Exception as exc:  # plot data decides no verdict: record the failure, keep the verdicts
            warnings.append(f"evidence not collected: {type(exc).__name__}: {exc}")
            evidence = {"error": warnings[-1]}
    if collect_evidence:
        try:
            consistency = list(early["analyse"].value()) if "analyse" in early else list(analyse(rig, reqs))
        except Exception as exc:  # findings inform the reader, they decide no verdict
            warnings.append(f"consistency not analysed: {type(exc).__name__}: {exc}")
            consistency = [{"error": warnings[-1]}]
    configuration["warnings"] = warnings
    configuration["input_warnings"] = [i.to_json() if hasattr(i, "to_json") else dict(i) for i in input_warnings]
    try:
        from dlsq.verification.requirements.requirement_set import describe as _describe_set

        set_block = _describe_set(rig, requirements, declared_set=_same_as_declared(rig, requirements))
    except Exception as exc:  # never claims a whole set it could not compare
        set_block = {"error": f"requirement set not described: {type(exc).__name__}: {exc}", "partial": True,
                     "count": n, "declared": {"error": str(exc)}}
    finished = _dt.datetime.now(_dt.timezone.utc)
    configuration["finished_at"] = finished.isoformat(timespec="seconds").replace("+00:00", "Z")
    return Qualification(rig=rig, requirements=reqs, outcomes=ordered, inputs=inputs,
                         software=software, configuration=configuration,
                         vertices=vertex_records(rig), evidence=evidence, consistency=consistency,
                         configuration_id=_identity.configuration_id(payload), identity=payload,
                         input_versions=versions, traceability=_traceability.build(reqs, ordered),
                         requirement_set=set_block)
