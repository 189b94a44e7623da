"""Traceability of a qualification: the matrix, the coverage and the check definitions.

:func:`build` turns the requirement set and its outcomes into plain data stored in the record
(``Qualification.traceability``, results.json ``traceability``), so that a reader of results.json
and the report see the same coverage, and the report asks nothing of the check registry:

- ``rows``: one per requirement in set order (parents first) with its depth in the derivation
  graph (longest path from a system requirement), parents (and whether they are in the set),
  children, method, check, target, the check's kind, whether the check is registered, the verdict
  (``unverified`` when the record has no outcome for it), its word and the one-line summary;
- ``coverage``: requirements verified by decomposition (and by which children), unverified
  requirements with the reason (no executable check, unregistered check, decomposition without
  children, no outcome), orphan checks (registered, used by no requirement), and the counts;
- ``checks``: name -> definition, first line, unit, kind and targets of every check the set uses;
- ``verdicts``: verdict (and ``informative``) -> word and meaning (:mod:`verification.record.summary`).
"""
from __future__ import annotations

from dlsq.verification.catalog import all_checks
from dlsq.verification.record.summary import VERDICT_MEANINGS, VERDICT_WORDS, outcome_word, word

__all__ = ["build", "MAX_DEPTH"]

#: Indentation levels shown in the matrix (deeper links are drawn at this depth).
MAX_DEPTH = 4


def _depths(ids: list, parents: dict) -> dict:
    depth: dict = {}

    def d(rid, stack=()):
        if rid in depth:
            return depth[rid]
        if rid in stack:                   # a cycle (the loader rejects them): stop, do not recurse
            return 0
        known = [p for p in parents[rid] if p in parents]
        depth[rid] = 0 if not known else 1 + max(d(p, stack + (rid,)) for p in known)
        return depth[rid]

    return {rid: d(rid) for rid in ids}


def build(requirements, outcomes, checks: dict | None = None) -> dict:
    """The traceability block of the record (see the module docstring); plain JSON data.

    ``checks``: name -> ``CheckSpec`` (default: every registered check)."""
    checks = all_checks() if checks is None else checks
    reqs = list(requirements)
    by_outcome = {o.requirement_id: o for o in outcomes}
    ids = [str(r.id) for r in reqs]
    parents = {str(r.id): [str(p) for p in (getattr(r, "derived_from", ()) or ())] for r in reqs}
    children = {rid: [c for c in ids if rid in parents[c]] for rid in ids}
    depth = _depths(ids, parents)
    rows, decomposed, unverified = [], [], []
    used: set = set()
    for r in reqs:
        rid = str(r.id)
        v = r.verification
        method, check, target = v.method, getattr(v, "check", None), getattr(v, "of", None)
        spec = checks.get(check) if check and method != "decomposition" else None
        o = by_outcome.get(rid)
        verdict = o.verdict if o is not None else "unverified"
        if method == "decomposition":
            verified_by = "decomposition (its children)"
            if children[rid]:
                decomposed.append({"id": rid, "children": list(children[rid])})
            else:
                unverified.append({"id": rid, "reason": "decomposition requirement without children"})
        elif not check:
            verified_by = f"{method}: no check"
            unverified.append({"id": rid, "reason": "no executable check"})
        else:
            used.add(check)
            verified_by = f"{method}: {check}"
            if spec is None:
                unverified.append({"id": rid, "reason": f"check '{check}' is not registered"})
            elif o is None:
                unverified.append({"id": rid, "reason": "no outcome in the record"})
        rows.append({
            "id": rid, "title": str(r.title), "depth": min(depth[rid], MAX_DEPTH),
            "parents": [{"id": p, "known": p in parents} for p in parents[rid]],
            "children": list(children[rid]), "method": method, "check": check, "target": target,
            "kind": getattr(spec, "kind", None), "check_known": spec is not None, "verified_by": verified_by,
            # the report's shared figures for it, from the check's declaration (register(figures=))
            "figures": list(spec.figures_for(target)) if spec is not None else [],
            "verdict": verdict, "verdict_word": outcome_word(o) if o is not None else word(verdict),
            "summary": o.message if o is not None else "",
        })
    orphans = [{"name": name, "summary": spec.summary} for name, spec in checks.items() if name not in used]
    return {
        "verdicts": {k: {"word": w, "meaning": VERDICT_MEANINGS[k]} for k, w in VERDICT_WORDS.items()},
        "rows": rows,
        "coverage": {"decomposed": decomposed, "unverified": unverified, "orphan_checks": orphans,
                     "requirements": len(rows), "verified": len(rows) - len(unverified)},
        "checks": {name: {"definition": spec.definition, "summary": spec.summary, "unit": spec.unit,
                          "kind": spec.kind, "targets": list(spec.targets)}
                   for name, spec in sorted(checks.items()) if name in used},
    }
