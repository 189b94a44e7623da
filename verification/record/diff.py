"""``dlsq diff OLD NEW``: what changed between two qualification records (results.json).

:func:`compare` takes two results.json documents and returns plain data (results.json's
``baseline`` block under ``dlsq qualify --baseline``, ``dlsq diff --json``):

- per requirement: the verdict change (``pass -> fail``), the worst value and margin before and
  after, whether its content changed (``fingerprint``) and how (text, criterion, links,
  verification block), and requirements added or removed;
- the evidence behind each requirement, before and after (samples evaluated, the recorded scope,
  certified or not), and which requirements now rest on less of it (``evidence_reduced``);
- every changed rig parameter, compared in one unit (the internal unit the record states;
  a value only restated in another unit is said to be unchanged), and the controller, pre-filter
  and tracking bounds by their coefficients; the requirement set (name, count, fingerprint,
  partial); ``--set`` overrides, input files, software versions, and whether the
  ``configuration_id`` changed;
- ``regressions``: a verdict got worse (pass < waived < fail < error), a requirement disappeared,
  a requirement was added with verdict fail or error, or -- only with ``margin_tolerance`` -- a
  margin shrank by more than the tolerance (in the criterion's unit); ``exit_code`` is 1 when
  there is any, else 0.

:func:`load_results` reads a results.json or an output folder holding one; any problem is an
:class:`InputError` naming the file, the line and the field (exit code 2).
"""
from __future__ import annotations

import json
from pathlib import Path

from dlsq.models.errors import InputError, Issue

from dlsq.verification.record.diff_text import TRANSFER_FUNCTIONS, format_text, same_number

__all__ = ["load_results", "compare", "format_text", "VERDICT_ORDER"]

#: How bad a verdict is: a higher number is worse.
VERDICT_ORDER = {"pass": 0, "waived": 1, "fail": 2, "error": 3}


def load_results(path) -> dict:
    """A results.json document (``path`` is the file or the output folder holding it)."""
    p = Path(path)
    if p.is_dir():
        p = p / "results.json"
    if not p.is_file():
        raise InputError.single(p, None, "<file>", "no results.json here", str(path),
                                "a results.json file or a dlsq output folder holding one")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError.single(p, exc.lineno, "<json>", f"not valid JSON: {exc.msg}", None,
                                "a results.json written by dlsq qualify") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError.single(p, None, "<file>", f"cannot be read: {exc}", None, "a readable UTF-8 file") from None
    issues = []
    if not isinstance(doc, dict):
        raise InputError.single(p, 1, "<root>", "must be a JSON object", type(doc).__name__,
                                "a results.json written by dlsq qualify")
    reqs = doc.get("requirements")
    if not isinstance(reqs, list):
        issues.append(Issue(str(p), None, "requirements", "missing or not a list", type(reqs).__name__,
                            "a list of requirement results"))
    else:
        for i, r in enumerate(reqs):
            if not isinstance(r, dict) or not isinstance(r.get("id"), str):
                issues.append(Issue(str(p), None, f"requirements.{i}.id", "missing requirement ID", None,
                                    "a string ID"))
            elif r.get("verdict") not in VERDICT_ORDER:
                issues.append(Issue(str(p), None, f"requirements.{i}.verdict", "unknown verdict", r.get("verdict"),
                                    f"one of {', '.join(VERDICT_ORDER)}"))
    if issues:
        raise InputError(issues)
    return doc


def _wc(r: dict, key: str):
    wc = r.get("worst_case") or {}
    return wc.get(key)


def _delta(a, b):
    return b - a if isinstance(a, (int, float)) and isinstance(b, (int, float)) else None


def _crit_text(c) -> str:
    if not c or c.get("op") is None:
        return "informative"
    return f"{c['op']} {c['value']:g} {c.get('unit') or ''}".rstrip()


def _content_changes(a: dict, b: dict) -> list:
    """Which parts of a requirement's content differ (as far as the records show them)."""
    out = []
    if " ".join(str(a.get("text", "")).split()) != " ".join(str(b.get("text", "")).split()):
        out.append("text reworded")
    if (a.get("criterion") or {}) != (b.get("criterion") or {}):
        out.append(f"criterion {_crit_text(a.get('criterion'))} -> {_crit_text(b.get('criterion'))}")
    if sorted(a.get("derived_from") or []) != sorted(b.get("derived_from") or []):
        out.append(f"links {a.get('derived_from') or []} -> {b.get('derived_from') or []}")
    for key in ("method", "check", "of", "options"):
        if a.get(key) != b.get(key):
            out.append(f"{key} {a.get(key)!r} -> {b.get(key)!r}")
    # the recorded scope is the one evaluated (--samples/--seed applied): only the fingerprint tells
    # whether the document's own scope changed
    if not out and a.get("fingerprint") and a.get("fingerprint") != b.get("fingerprint"):
        out.append("verification block changed")
    return out


def _requirement(rid: str, a: dict | None, b: dict | None, tol: float | None) -> dict:
    entry = {"id": rid, "title": (b or a).get("title", ""), "unit": ((b or a).get("criterion") or {}).get("unit")}
    if a is None or b is None:
        r = b if a is None else a
        entry.update(change="added" if a is None else "removed", verdict={"old": a and a["verdict"],
                     "new": b and b["verdict"]}, verdict_change=None, content_changed=None, content=[],
                     value={"old": _wc(a or {}, "value"), "new": _wc(b or {}, "value")},
                     margin={"old": _wc(a or {}, "margin"), "new": _wc(b or {}, "margin")},
                     fingerprint={"old": (a or {}).get("fingerprint"), "new": (b or {}).get("fingerprint")},
                     evidence=[], evidence_reduced=False)
        worse = a is not None or VERDICT_ORDER[r["verdict"]] >= VERDICT_ORDER["fail"]
        entry.update(worse=worse, regression=(f"{rid}: removed (was {a['verdict']})" if b is None else
                                              f"{rid}: new requirement, verdict {b['verdict']}" if worse else None))
        return entry
    va, vb = a["verdict"], b["verdict"]
    fa, fb = a.get("fingerprint"), b.get("fingerprint")
    content = _content_changes(a, b)
    changed_content = (fa != fb) if (fa and fb) else (bool(content) if content else None)
    m_old, m_new = _wc(a, "margin"), _wc(b, "margin")
    dm = _delta(m_old, m_new)
    evidence = _evidence_changes(a, b)
    entry.update(verdict={"old": va, "new": vb}, verdict_change=f"{va} -> {vb}" if va != vb else None,
                 evidence=evidence, evidence_reduced=any(e["reduced"] for e in evidence),
                 value={"old": _wc(a, "value"), "new": _wc(b, "value"),
                        "delta": _delta(_wc(a, "value"), _wc(b, "value"))},
                 margin={"old": m_old, "new": m_new, "delta": dm},
                 fingerprint={"old": fa, "new": fb}, content_changed=changed_content,
                 content=content if changed_content or (changed_content is None and content) else [])
    reasons = []
    if VERDICT_ORDER[vb] > VERDICT_ORDER[va]:
        reasons.append(f"{rid}: verdict {va} -> {vb}")
    if tol is not None and dm is not None and -dm > tol:
        reasons.append(f"{rid}: margin shrank by {-dm:.4g} {entry['unit'] or ''} (tolerance {tol:g})")
    moved = (va != vb or changed_content or (entry["value"]["delta"] not in (None, 0, 0.0))
             or dm not in (None, 0, 0.0) or bool(evidence))
    entry.update(change="changed" if moved else "unchanged", worse=bool(reasons), regression="; ".join(reasons) or None)
    return entry


def _parameters(doc: dict) -> dict:
    return {p.get("name"): p for p in ((doc.get("rig") or {}).get("parameters") or []) if isinstance(p, dict)}


def _internal(p: dict):
    """A parameter row's value in its internal unit: a number, or [low, high] for a range."""
    if p.get("low") is not None or p.get("high") is not None:
        return [p.get("low"), p.get("high")]
    return p.get("value")


def _parameter_change(name: str, x: dict, y: dict) -> dict | None:
    """How one parameter changed, compared in one unit: the internal one (``internal_unit`` of
    the record; a record without it is compared as given when both give the same unit)."""
    unit_x, unit_y = x.get("internal_unit"), y.get("internal_unit")
    given = (x.get("given"), x.get("unit")) != (y.get("given"), y.get("unit"))
    source = x.get("source") != y.get("source")
    if unit_x is not None and unit_x == unit_y:
        old, new, unit = _internal(x), _internal(y), unit_x
        comparable = True
    elif x.get("unit") == y.get("unit"):
        old, new, unit = x.get("given"), y.get("given"), y.get("unit")
        comparable = True
    else:                              # old records, different units: no common unit to state
        old, new, unit = f"{x.get('given')} {x.get('unit')}", f"{y.get('given')} {y.get('unit')}", None
        comparable = False
    value_changed = not same_number(old, new) if comparable else True
    if not (value_changed or given or source):
        return None
    out = {"name": name, "old": old, "new": new, "unit": unit, "value_changed": value_changed,
           "old_source": x.get("source"), "new_source": y.get("source"), "change": "changed"}
    if given:
        out["given"] = {"old": [x.get("given"), x.get("unit")], "new": [y.get("given"), y.get("unit")]}
    return out


def _rig_changes(a: dict, b: dict) -> list:
    """Every rig parameter that changed: the parameters with provenance, then the controller, the
    pre-filter and the tracking bounds (transfer-function coefficients)."""
    pa, pb = _parameters(a), _parameters(b)
    out = []
    for name in sorted(set(pa) | set(pb), key=str):
        x, y = pa.get(name), pb.get(name)
        if x is None or y is None:
            r = x if y is None else y
            unit = r.get("internal_unit") or r.get("unit")
            value = _internal(r) if r.get("internal_unit") else r.get("given")
            out.append({"name": name, "old": None if x is None else value, "new": None if y is None else value,
                        "unit": unit, "value_changed": True, "change": "added" if x is None else "removed"})
            continue
        change = _parameter_change(name, x, y)
        if change is not None:
            out.append(change)
    rig_a, rig_b = a.get("rig") or {}, b.get("rig") or {}
    for key in TRANSFER_FUNCTIONS:
        x, y = rig_a.get(key), rig_b.get(key)
        if x == y:
            continue
        x, y = x or {}, y or {}
        changed = [k for k in ("num", "den") if not same_number(list(x.get(k) or []), list(y.get(k) or []))]
        entry = {"name": key, "old": {k: x.get(k) for k in ("num", "den")} if x else None,
                 "new": {k: y.get(k) for k in ("num", "den")} if y else None, "unit": "descending powers of s (rad/s)",
                 "value_changed": bool(changed) or not x or not y, "coefficients": changed,
                 "old_source": x.get("source"), "new_source": y.get("source"),
                 "change": "added" if not x else "removed" if not y else "changed"}
        if entry["value_changed"] or entry["old_source"] != entry["new_source"]:
            out.append(entry)
    return out


def _evidence_changes(a: dict, b: dict) -> list:
    """How much evidence a requirement rests on, before and after: the samples evaluated, the
    recorded scope (--samples/--seed applied) and whether its worst value is certified."""
    out = []
    na, nb = a.get("samples_evaluated"), b.get("samples_evaluated")
    if isinstance(na, int) and isinstance(nb, int) and na != nb:
        out.append({"field": "samples_evaluated", "old": na, "new": nb, "reduced": nb < na})
    if (a.get("scope") or {}) != (b.get("scope") or {}):
        out.append({"field": "scope", "old": a.get("scope"), "new": b.get("scope"),
                    "reduced": _scope_reduced(a.get("scope") or {}, b.get("scope") or {})})
    ca, cb = a.get("certified"), b.get("certified")
    if isinstance(ca, bool) and isinstance(cb, bool) and ca != cb:
        out.append({"field": "certified", "old": ca, "new": cb, "reduced": ca and not cb})
    return out


def _scope_reduced(a: dict, b: dict) -> bool:
    """Whether scope ``b`` evaluates less than ``a``: fewer random or grid samples, or a part
    (nominal, vertices, worst-case search) dropped."""
    for k in ("random", "grid"):
        if isinstance(a.get(k), int) and isinstance(b.get(k), int) and b[k] < a[k]:
            return True
    return any(a.get(k) is True and b.get(k) is not True for k in ("nominal", "vertices", "worst_case_search"))


def _set_changes(a: dict, b: dict) -> dict | None:
    """The requirement set qualified, before and after (name, count, fingerprint, complete or
    partial), when any of it changed."""
    sa, sb = a.get("requirement_set") or {}, b.get("requirement_set") or {}
    keys = ("name", "path", "count", "fingerprint", "partial", "of_declared")
    if all(sa.get(k) == sb.get(k) for k in keys):
        return None
    return {"old": {k: sa.get(k) for k in keys}, "new": {k: sb.get(k) for k in keys},
            "reduced": bool(sb.get("partial")) and not sa.get("partial")
            or (isinstance(sa.get("count"), int) and isinstance(sb.get("count"), int) and sb["count"] < sa["count"])}


def _mapping_changes(a: dict, b: dict) -> dict:
    a, b = dict(a or {}), dict(b or {})
    return {"added": sorted(set(b) - set(a)), "removed": sorted(set(a) - set(b)),
            "changed": sorted(k for k in set(a) & set(b) if a[k] != b[k])}


def compare(old: dict, new: dict, *, margin_tolerance: float | None = None) -> dict:
    """What changed from ``old`` to ``new`` (two results.json documents); see the module docstring."""
    ra = {r["id"]: r for r in old.get("requirements", [])}
    rb = {r["id"]: r for r in new.get("requirements", [])}
    order = [r["id"] for r in new.get("requirements", [])] + [i for i in ra if i not in rb]
    reqs = [_requirement(i, ra.get(i), rb.get(i), margin_tolerance) for i in order]
    soft_a, soft_b = old.get("software") or {}, new.get("software") or {}
    ov_a = (old.get("rig") or {}).get("overrides") or []
    ov_b = (new.get("rig") or {}).get("overrides") or []
    regressions = [r["regression"] for r in reqs if r["regression"]]
    return {
        "old": {"configuration_id": old.get("configuration_id"), "overall": old.get("overall"),
                "rig": (old.get("rig") or {}).get("name")},
        "new": {"configuration_id": new.get("configuration_id"), "overall": new.get("overall"),
                "rig": (new.get("rig") or {}).get("name")},
        "configuration_id_changed": old.get("configuration_id") != new.get("configuration_id"),
        "margin_tolerance": margin_tolerance,
        "requirements": reqs,
        "changed": [r["id"] for r in reqs if r["change"] != "unchanged"],
        "rig_parameters": _rig_changes(old, new),
        "requirement_set": _set_changes(old, new),
        "evidence_reduced": [r["id"] for r in reqs if r.get("evidence_reduced")],
        "rig_overrides": None if ov_a == ov_b else {"old": ov_a, "new": ov_b},
        "inputs": _mapping_changes(old.get("inputs"), new.get("inputs")),
        "software": [{"name": k, "old": soft_a.get(k), "new": soft_b.get(k)}
                     for k in sorted(set(soft_a) | set(soft_b)) if soft_a.get(k) != soft_b.get(k)],
        "regressions": regressions,
        "worse": bool(regressions),
        "exit_code": 1 if regressions else 0,
    }

