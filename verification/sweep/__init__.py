"""Rig-variant sweeps: qualify every combination of ``--grid`` values as its own variant.

``dlsq sweep --grid KEY=v1,v2,... [--grid KEY2=...]`` forms the Cartesian product of the grid axes.
Each variant is qualified exactly as ``dlsq qualify --set KEY=v ...`` would qualify it: the rig is
loaded with the variant's overrides (after any fixed ``--set``), the requirement set and waivers are
loaded from the same files, and :func:`dlsq.verification.engine.qualify` is called with the same
samples, seed and waivers.  The one difference is ``collect_evidence=False``: the report's plot
data and the consistency findings decide no verdict and are not kept per variant.

Validation happens before any computation: every grid key and value is applied to the rig file for
every combination (a cheap YAML parse), and any problem is an :class:`InputError` naming the
offending ``--grid`` (exit code 2).

Executors (:mod:`dlsq.verification.sweep.executor`) run :func:`run_variant` on a local process pool or
on Dask distributed; each variant returns only its small summary (:func:`summarise`), never the
per-sample arrays, so the parent's memory does not grow with the samples.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from dlsq.models.errors import InputError, Issue
from dlsq.models.rig import load_rig, parse_override

__all__ = ["GridAxis", "VariantSpec", "parse_grid", "build_variants", "validate_variants", "run_variant",
           "summarise", "variant_identity", "error_summary", "SWEEP_SCHEMA_VERSION"]

#: Bumped when a field of sweep.json changes meaning (additions keep the version).
SWEEP_SCHEMA_VERSION = 1


@dataclass(frozen=True)
class GridAxis:
    """One ``--grid KEY=v1,v2,...``: the dotted rig path and its values as typed (text) and parsed."""

    key: str
    texts: tuple
    values: tuple
    given: str


@dataclass(frozen=True)
class VariantSpec:
    """Everything a worker needs to qualify one variant (picklable, paths absolute)."""

    index: int
    sets: tuple                        # (("load_actuator.rod_stiffness", "200000"), ...) the grid values
    rig: str
    requirements: str
    fixed_sets: tuple = ()             # the sweep's own --set overrides, applied first
    samples: int | None = None
    seed: int | None = None
    waivers: tuple = ()
    extra: dict = field(default_factory=dict)

    @property
    def overrides(self) -> tuple:
        return tuple(self.fixed_sets) + tuple(f"{k}={v}" for k, v in self.sets)

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.sets)


def _grid_error(given: str, message: str, value, expected: str) -> InputError:
    return InputError.single("--grid", None, given, message, value, expected)


def parse_grid(texts, fixed_sets=()) -> list[GridAxis]:
    """``["load_actuator.rod_stiffness=5e4,1e5"]`` -> axes; every problem named by its ``--grid``.

    Values are comma separated and read as ``--set`` values are (YAML scalars, ``2e-4`` as a
    number).  Keys must be distinct and not also fixed by ``--set``; values within an axis distinct.
    """
    axes: list[GridAxis] = []
    issues: list[Issue] = []
    fixed_keys = {s.partition("=")[0].strip() for s in fixed_sets}
    for given in texts:
        try:
            if "=" not in given:
                raise _grid_error(given, "must look like KEY=v1,v2,...", given,
                                  "e.g. --grid load_actuator.rod_stiffness=50000,100000")
            key, _, vals = given.partition("=")
            key = key.strip()
            if not key or any(not p for p in key.split(".")):
                raise _grid_error(given, "empty key or empty part of the dotted key", key,
                                  "a dotted rig path such as load_actuator.rod_stiffness")
            texts_ = tuple(v.strip() for v in vals.split(","))
            if not vals.strip() or any(t == "" for t in texts_):
                raise _grid_error(given, "empty value in the list", vals, "comma-separated values, none empty")
            if len(set(texts_)) != len(texts_):
                raise _grid_error(given, "a value is repeated", vals, "distinct values")
            if any(a.key == key for a in axes):
                raise _grid_error(given, "key given by two --grid options", key, "each key in one --grid")
            if key in fixed_keys:
                raise _grid_error(given, "key is also fixed by --set", key, "a key either swept or set, not both")
            values = tuple(parse_override(f"{key}={t}")[1] for t in texts_)
            axes.append(GridAxis(key, texts_, values, given))
        except InputError as exc:
            issues += exc.issues
    if not texts:
        issues.append(Issue("--grid", None, "--grid", "no grid given", None, "at least one --grid KEY=v1,v2,..."))
    if issues:
        raise InputError(issues)
    return axes


def build_variants(axes, *, rig, requirements, fixed_sets=(), samples=None, seed=None, waivers=()) -> list[VariantSpec]:
    """The Cartesian product of the axes (first axis slowest), one :class:`VariantSpec` each."""
    combos = itertools.product(*[[(a.key, t) for t in a.texts] for a in axes])
    return [VariantSpec(index=i, sets=tuple(c), rig=str(rig), requirements=str(requirements),
                        fixed_sets=tuple(fixed_sets), samples=samples, seed=seed, waivers=tuple(waivers))
            for i, c in enumerate(combos)]


def _rig_issues(rig: str, overrides) -> list[Issue]:
    try:
        load_rig(rig, overrides=tuple(overrides))
    except InputError as exc:
        return list(exc.issues)
    return []


def validate_variants(specs, axes) -> None:
    """Load the rig with every variant's overrides (no computation); raise one :class:`InputError`
    whose issues name the ``--grid`` (and value) that makes the rig invalid.

    A failing variant is blamed on each of its grid values that is invalid on its own; when every
    value is valid alone, the combination is named."""
    by_key = {a.key: a for a in axes}
    issues: list[Issue] = []
    seen: set = set()
    alone: dict = {}
    for spec in specs:
        found = _rig_issues(spec.rig, spec.overrides)
        if not found:
            continue
        blamed = False
        for k, v in spec.sets:
            if (k, v) not in alone:
                alone[(k, v)] = _rig_issues(spec.rig, (*spec.fixed_sets, f"{k}={v}"))
            for iss in alone[(k, v)]:
                blamed = True
                sig = (k, iss.message) if iss.file == "--set" else (k, v, iss.message)
                if sig not in seen:
                    seen.add(sig)
                    if iss.file == "--set":          # the dotted path itself is wrong
                        what, where = f"key {k}", ""
                    else:
                        what = f"value {v!r} of {k}"
                        where = f" ({iss.file}:{iss.line}: {iss.field})" if iss.line else f" ({iss.file}: {iss.field})"
                    issues.append(Issue("--grid", None, by_key[k].given, f"{what}: {iss.message}{where}",
                                        iss.value, iss.expected))
        if not blamed:
            iss = found[0]
            where = f"{iss.file}:{iss.line}" if iss.line else iss.file
            issues.append(Issue("--grid", None, " ".join(by_key[k].given for k, _ in spec.sets),
                                f"the combination {spec.label}: {iss.message} ({where}: {iss.field})",
                                iss.value, iss.expected))
    if issues:
        raise InputError(issues)


def variant_identity(q) -> str:
    """Configuration identity of a variant's qualification.

    The record's own ``configuration_id`` (``verification.identity``: the ID ``dlsq qualify --set``
    reports for the same inputs) when it carries one; else the SHA-256 of the
    canonical JSON of what determines the result: the input files' SHA-256 (rig, requirements,
    waivers), the rig overrides, the sample count and seed, and the software versions."""
    own = getattr(q, "configuration_id", None) or (q.configuration or {}).get("configuration_id")
    if own:
        return str(own)
    conf = q.configuration or {}
    payload = {"inputs": dict(sorted((q.inputs or {}).items())),
               "rig_overrides": conf.get("rig_overrides"), "samples": conf.get("samples"),
               "seed": conf.get("seed"), "software": dict(sorted((q.software or {}).items()))}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


def summarise(q, spec: VariantSpec, duration_s: float) -> dict:
    """The variant's sweep.json entry: its ``set`` values, identity, overall verdict and, per
    requirement id, verdict, worst value, margin and unit."""
    reqs = {}
    for o in q.outcomes:
        wc = o.worst_case
        reqs[o.requirement_id] = {
            "verdict": o.verdict,
            "worst_value": None if wc is None else wc.value,
            "margin": None if wc is None else wc.margin,
            "unit": (o.criterion or {}).get("unit"),
            "criterion": dict(o.criterion or {}),
            "error": o.error,
        }
    return {"index": spec.index, "set": {k: parse_override(f"{k}={v}")[1] for k, v in spec.sets},
            "set_text": dict(spec.sets), "configuration_id": variant_identity(q), "overall": q.overall,
            "exit_code": q.exit_code, "counts": q.counts(), "tally": q.tally(), "duration_s": round(duration_s, 3),
            "error": None, "requirements": reqs}


def error_summary(spec: VariantSpec, error: str, duration_s: float = 0.0) -> dict:
    """The sweep.json entry of a variant whose qualification raised (the other variants go on)."""
    return {"index": spec.index, "set": {k: parse_override(f"{k}={v}")[1] for k, v in spec.sets},
            "set_text": dict(spec.sets), "configuration_id": None, "overall": "error", "exit_code": 1,
            "counts": {}, "tally": None, "duration_s": round(duration_s, 3), "error": error, "requirements": {}}


def run_variant(spec: VariantSpec) -> dict:
    """Qualify one variant as ``dlsq qualify --set ...`` would; return :func:`summarise`'s dict.

    Runs in a worker process (top-level, picklable).  Loads its own inputs, so nothing large is
    sent to the worker; returns the summary only."""
    from dlsq.verification.engine import qualify
    from dlsq.verification.requirements import load_requirements
    from dlsq.verification.requirements.waivers import load_waivers

    t0 = time.perf_counter()
    rig = load_rig(spec.rig, overrides=spec.overrides)
    reqs = load_requirements(Path(spec.requirements))
    waivers = load_waivers(list(spec.waivers), requirement_ids=reqs.ids) if spec.waivers else ()
    extra = {w: hashlib.sha256(Path(w).read_bytes()).hexdigest() for w in spec.waivers}
    cmd = ["dlsq", "qualify", "--rig", spec.rig, "--requirements", spec.requirements,
           *[a for s in spec.overrides for a in ("--set", s)]]
    if spec.samples is not None:
        cmd += ["--samples", str(spec.samples)]
    if spec.seed is not None:
        cmd += ["--seed", str(spec.seed)]
    q = qualify(rig, reqs, samples=spec.samples, seed=spec.seed, waivers=waivers, command_line=cmd,
                extra_inputs=extra, collect_evidence=False)
    return summarise(q, spec, time.perf_counter() - t0)
