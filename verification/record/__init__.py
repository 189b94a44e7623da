"""The qualification record: the one immutable object every reporter reads.

``Qualification.to_json()`` is the ``results.json`` contract (README.md, "results.json"):
``rig``, ``inputs`` (path -> SHA-256), ``software`` (package versions), ``requirements`` (a list of
``{id, title, verdict, check, criterion {op, value, unit}, worst_case {value, margin, sample},
samples_evaluated}``), ``vertices`` (the 8 extreme cases with L and T coefficients), plus
``configuration_id`` (first key), ``proof_coverage`` (requirement ID -> ``{kind, reason,
decomposition}``: proved / exact / simulation / sampled) and its counts ``proof_summary``,
``input_versions``, ``dirty``, ``identity``, ``traceability``,
``evidence``, ``consistency``, ``configuration``, ``input_paths`` (each input relative to its
repository), ``document`` (document control, or null) and, under ``--baseline``, ``baseline``.
``dlsq report`` renders report.html from this document alone.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from dlsq.models.units import internal_unit

from . import summary as _summary

__all__ = ["VERDICTS", "OVERRIDE_SOURCE", "WorstCase", "Outcome", "Qualification", "json_safe",
           "RESULTS_SCHEMA_VERSION", "input_paths"]

#: Bumped when a field of results.json changes meaning (additions keep the version).
RESULTS_SCHEMA_VERSION = 1


def json_safe(obj):
    """Plain JSON data: dataclasses/pydantic models to dicts, tuples to lists, numpy scalars and
    arrays to Python numbers and lists, and NaN or infinity to ``None`` (JSON has no NaN)."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        if isinstance(obj, (list, tuple)) and obj and set(map(type, obj)) == {float} and all(map(math.isfinite, obj)):
            return list(obj)       # a series of finite floats (plot evidence): already plain, one pass
        return [json_safe(v) for v in obj]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: json_safe(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if hasattr(obj, "model_dump"):
        return json_safe(obj.model_dump())
    if hasattr(obj, "tolist"):          # numpy arrays and scalars
        return json_safe(obj.tolist())
    if hasattr(obj, "item"):
        return json_safe(obj.item())
    if hasattr(obj, "isoformat"):
        return obj.isoformat()
    return str(obj)

def input_paths(input_versions: dict) -> dict:
    """Input path (as given to the run) -> the same file relative to its repository's top folder
    (``input_versions[path]["repository"]``); paths outside any repository are kept as given.
    Relative paths are resolved against the current folder: call it in the process that ran."""
    import os

    out = {}
    for path, v in (input_versions or {}).items():
        repo = (v or {}).get("repository")
        shown = str(path)
        if repo:
            rel = os.path.relpath(os.path.realpath(path), os.path.realpath(repo))
            if not rel.startswith(".."):
                shown = rel.replace(os.sep, "/")
        out[str(path)] = shown
    return out


VERDICTS = ("pass", "fail", "waived", "error")
#: The provenance of a parameter set on the command line.
OVERRIDE_SOURCE = "command line `--set`"


def _check_kind(req) -> str:
    """The kind of a requirement's check (``verification.catalog``), "" if none or unknown."""
    check = getattr(req.verification, "check", None)
    if not check:
        return ""
    from dlsq.verification.catalog import all_checks

    spec = all_checks().get(check)
    return getattr(spec, "kind", "") if spec is not None else ""


def _parameter_path(override_path: str) -> str:
    """``load_actuator.rod_stiffness.value`` and ``load_actuator.rod_stiffness`` name one parameter."""
    for tail in (".value", ".range"):
        if override_path.endswith(tail):
            return override_path[: -len(tail)]
    return override_path


@dataclass(frozen=True)
class WorstCase:
    value: float | None             # the metric at the worst sample (None if no valid sample)
    margin: float | None            # signed distance to the limit in the criterion's unit; >= 0 passes
    sample: dict                    # verification.sampling.display_sample: {"flow_gain_in3_s_mA": ..,
                                    #   "natural_frequency_hz": .., "damping": ..}
    frequency_rad_s: float | None = None
    source: str = ""                # "vertices" | "random" | "grid" | "nominal" | "search"
    note: str = ""                  # e.g. "closed loop unstable: rightmost pole +70.3 rad/s"
    label: str = ""                 # which sample: a vertex label ("Kq-/wn-/z+"), "random #12", ...
    #: sample keys the metric does not depend on (same value with that parameter at either end of
    #: the box, engine.independent_parameters): their values in ``sample`` are incidental
    independent_of: tuple = ()


@dataclass(frozen=True)
class Outcome:
    requirement_id: str
    title: str
    verdict: str                    # one of VERDICTS
    check: str
    target: str                     # the requirement's verification.of
    criterion: dict                 # {"op": ">=", "value": 35.0, "unit": "Hz"}
    worst_case: WorstCase | None
    samples_evaluated: int
    samples_failed: int
    scope: dict                     # what was evaluated: nominal/vertices/grid/random(N, seed)/search
    message: str                    # one line: ID, worst value, limit, worst sample
    # {"columns": SAMPLE_COLUMNS, "samples": (n,3) list in internal units, "values", "valid",
    #  "passed", "at_rad_s": per-sample lists (None for a non-finite value)}; search point excluded
    per_sample: dict = field(default_factory=dict)
    waiver: dict | None = None      # the waiver that turned a fail into "waived"
    error: str | None = None        # for verdict "error": what went wrong
    duration_s: float = 0.0
    fingerprint: str = ""           # SHA-256 of the requirement's normalised content (verification.identity)
    # verification.certify: {method, lower, upper, tolerance, cells, nodes, band_rad_s, verdict,
    #  reason, worst_sample, kind ("box" | "exact")} or None (not attempted); certified: the
    #  interval is proved and within its tolerance.  The partition (cells as (K_qi lo, hi, w_n lo,
    #  hi, zeta lo, hi), internal units) is written to results.json as ``certificate_partition``
    #  (the report draws it).
    certificate: dict | None = None
    certified: bool = False
    certificate_partition: tuple = field(default=(), repr=False, compare=False)
    #: summary of the metric over every evaluated sample (engine.summary_statistics)
    statistics: dict = field(default_factory=dict)

    def to_json(self, *, per_sample: bool = False) -> dict:
        """The ``requirements`` entry of results.json (per-sample arrays only on request)."""
        wc = self.worst_case
        out = {
            "id": self.requirement_id,
            "title": self.title,
            "verdict": self.verdict,
            "check": self.check,
            "of": self.target,
            "criterion": dict(self.criterion),
            "worst_case": None if wc is None else {
                "value": wc.value, "margin": wc.margin, "sample": dict(wc.sample),
                "frequency_rad_s": wc.frequency_rad_s, "source": wc.source, "note": wc.note,
                "label": wc.label,
                "independent_of": list(wc.independent_of),
            },
            "samples_evaluated": self.samples_evaluated,
            "samples_failed": self.samples_failed,
            "scope": dict(self.scope),
            "message": self.message,
            "waiver": self.waiver,
            "error": self.error,
            "duration_s": self.duration_s,
            "fingerprint": self.fingerprint,
            "certificate_partition": [list(c) for c in self.certificate_partition],
            "certificate": self.certificate,
            "certified": self.certified,
            "statistics": dict(self.statistics),
            # a check with no limit: measured and shown, PASS only in that its metric is defined
            "informative": _summary.is_informative(self),
            # the word every view shows for it (verification.record.summary.VERDICT_WORDS) and its key
            "word": _summary.outcome_word(self), "word_key": _summary.word_key(self),
        }
        if per_sample:
            out["per_sample"] = self.per_sample
        return json_safe(out)


@dataclass(frozen=True)
class Qualification:
    rig: Any                        # models.Rig
    requirements: tuple             # the loaded requirement objects, in document order
    outcomes: tuple                 # tuple[Outcome, ...], same order
    inputs: dict                    # path -> SHA-256 of every input file (rig, requirements, waivers)
    software: dict                  # package -> version (python, numpy, scipy, control, ...)
    configuration: dict             # command line, seed, samples, git commit and dirty flag, started_at
    vertices: list                  # [{label, parameters, open_loop {num, den}, closed_loop {num, den}}]
    evidence: dict = field(default_factory=dict)     # plot data (see verification.evidence)
    consistency: list = field(default_factory=list)  # requirement-consistency findings (issue 6)
    # SHA-256 over everything that decides a verdict (verification.identity.configuration_id) and
    # the data it was computed from
    configuration_id: str = ""
    identity: dict = field(default_factory=dict)
    # path -> {"state": tracked-clean | modified | untracked | outside any repository, "repository", "commit"}
    input_versions: dict = field(default_factory=dict)
    #: document control (``dlsq qualify --document FILE``, verification.document_control): title,
    #: number, revision, applicability, prepared/reviewed/approved, distribution; None: uncontrolled
    document: dict | None = None
    # verification.traceability.build: matrix rows, coverage, check definitions, verdict words
    traceability: dict = field(default_factory=dict)
    baseline: dict | None = None    # verification.diff.compare(baseline, this run) under --baseline
    #: what was qualified against the rig's declared set (verification.requirement_set.describe):
    #: name, path, count, fingerprint, declared, partial, of_declared, synthetic, ...
    requirement_set: dict = field(default_factory=dict)

    @property
    def partial(self) -> bool:
        """The rig declares a requirement set and not all of it was qualified as declared."""
        return bool(self.requirement_set.get("partial"))

    @property
    def synthetic(self) -> bool:
        """Some evidence comes from measured data marked synthetic."""
        return bool(self.requirement_set.get("synthetic"))

    @property
    def dirty(self) -> bool:
        """Any input not tracked-clean (unknown version state counts as dirty)."""
        return any(v.get("state") != "tracked-clean" for v in self.input_versions.values()) \
            if self.input_versions else True

    @property
    def overall(self) -> str:
        """'qualified' | 'qualified with deviations' | 'not qualified'."""
        verdicts = {o.verdict for o in self.outcomes}
        if verdicts & {"fail", "error"}:
            return "not qualified"
        if "waived" in verdicts:
            return "qualified with deviations"
        return "qualified"

    @property
    def exit_code(self) -> int:
        return 1 if self.overall == "not qualified" else 0

    def counts(self) -> dict:
        """Outcomes per verdict (decompositions included, informative requirements as pass): the
        record's ``counts``; the views show :meth:`tally`."""
        return {v: sum(o.verdict == v for o in self.outcomes) for v in VERDICTS}

    def tally(self) -> dict:
        """The tally every view shows (``summary.tally_counts``): requirements and decompositions
        counted apart, by their words, and the text."""
        return _summary.tally_counts(self.outcomes)

    def proof_coverage(self) -> dict:
        """The record's ``proof_coverage`` (``summary.proof_coverage``): requirement ID ->
        ``{kind, reason, decomposition}``, kind one of ``summary.PROOF_KINDS``.  A requirement is
        *simulation* when its method is ``simulation`` or its check's kind is; a decomposition's
        children are the requirements derived from it (as the engine resolves its verdict)."""
        reqs = tuple(self.requirements)
        children = {r.id: [c.id for c in reqs if r.id in tuple(getattr(c, "derived_from", ()) or ())]
                    for r in reqs if r.verification.method == "decomposition"}
        simulation = {r.id for r in reqs if r.verification.method == "simulation" or _check_kind(r) == "simulation"}
        return _summary.proof_coverage(self.outcomes, children, simulation,
                                       bool(self.configuration.get("certificates", True)))

    def provenance(self) -> list:
        """The rig's parameters with their provenance, one dict each: ``name, unit, given, source,
        value, low, high, internal_unit, overridden`` (``given`` in ``unit``, as the file gives it;
        ``value``/``low``/``high`` converted to ``internal_unit``); a parameter set by ``--set`` has
        ``overridden`` True, the overriding value as ``given``, :data:`OVERRIDE_SOURCE` as
        ``source`` and the file's value and source as ``file_value`` / ``file_source``."""
        rig = self.rig
        if rig is None:
            return []
        set_to = {_parameter_path(k): v for k, v in getattr(rig, "overrides", ())}
        in_file = {_parameter_path(k): v for k, v in getattr(rig, "override_file_values", ())}
        rows = []
        for p in getattr(rig, "parameters", ()):
            row = {"name": p.name, "unit": p.unit, "given": p.given, "source": p.source,
                   "value": p.value, "low": p.low, "high": p.high, "internal_unit": internal_unit(p.dimension),
                   "overridden": p.name in set_to}
            if row["overridden"]:
                row.update(source=OVERRIDE_SOURCE, file_value=in_file.get(p.name), file_source=p.source)
            rows.append(row)
        return rows

    def _rig_json(self) -> dict:
        rig = self.rig
        if rig is None:
            return {}
        params = self.provenance()
        out = {"name": getattr(rig, "name", None), "title": getattr(rig, "title", None),
               "description": getattr(rig, "description", None), "file": getattr(rig, "file", None),
               "sha256": getattr(rig, "sha256", None),
               "nominal": getattr(rig, "nominal_kind", None),
               "overrides": [list(o) for o in getattr(rig, "overrides", ())],
               "parameters": params}
        refs = getattr(rig, "references", None)
        # the rig's source and its numbering of the report's figures and cited equations (the
        # captions cite them only when the rig declares them: models.references)
        out["references"] = refs.to_json() if refs is not None else None
        for key in ("controller", "prefilter", "lower_bound", "upper_bound"):
            tf = getattr(rig, key, None)
            out[key] = None if tf is None else {"name": tf.name, "source": tf.source,
                                                "num": list(tf.num), "den": list(tf.den)}
        return out

    def _requirement_json(self, req) -> dict:
        v = req.verification
        return {"text": req.text, "source": req.source, "rationale": req.rationale,
                "derived_from": list(req.derived_from), "method": v.method, "options": dict(v.options)}

    def to_json(self, *, outputs: dict | None = None, per_sample: bool = False) -> dict:
        """The results.json contract; JSON-safe (no NaN: ``null``).

        ``outputs``: name -> SHA-256 of the files written beside results.json (e.g. report.html).
        """
        reqs = {r.id: r for r in self.requirements}
        coverage = self.proof_coverage()
        entries = []
        for o in self.outcomes:
            entry = o.to_json(per_sample=per_sample)
            if o.requirement_id in reqs:
                entry.update(json_safe(self._requirement_json(reqs[o.requirement_id])))
            entries.append(entry)
        out = {
            "configuration_id": self.configuration_id,
            "schema_version": RESULTS_SCHEMA_VERSION,
            "overall": self.overall,
            "exit_code": self.exit_code,
            "counts": self.counts(),
            "tally": self.tally(),
            "proof_coverage": coverage,
            "proof_summary": _summary.proof_summary(coverage),
            "rig": self._rig_json(),
            "inputs": dict(self.inputs),
            "input_versions": dict(self.input_versions),
            "input_paths": input_paths(self.input_versions),
            "document": self.document,
            "dirty": self.dirty,
            "identity": dict(self.identity),
            "software": dict(self.software),
            "configuration": dict(self.configuration),
            "requirements": entries,
            "vertices": list(self.vertices),
            "consistency": list(self.consistency),
            "traceability": dict(self.traceability),
            "evidence": dict(self.evidence),
            "outputs": dict(outputs or {}),
            "requirement_set": dict(self.requirement_set),
        }
        if self.baseline is not None:
            out["baseline"] = dict(self.baseline)
        return json_safe(out)
