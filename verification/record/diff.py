"""``dlsq diff OLD NEW``: what changed between two qualification records (results.json).

:func:`compare` takes two results.json documents and returns plain data (results.json's
``baseline`` block under ``dlsq qualify --baseline``, ``dlsq diff --json``):

- per requirement: the verdict change (``pass -> fail``), the worst value and margin before and
  after, whether its content changed (``fingerprint``) and how (text, criterion, links,
  verification block), and requirements added or removed;
- the changed rig parameters (given value or source), ``--set`` overrides, input files, software
  versions, and whether the ``configuration_id`` changed;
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

from dlsq.verification.record.summary import word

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
                     fingerprint={"old": (a or {}).get("fingerprint"), "new": (b or {}).get("fingerprint")})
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
    entry.update(verdict={"old": va, "new": vb}, verdict_change=f"{va} -> {vb}" if va != vb else None,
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
    moved = va != vb or changed_content or (entry["value"]["delta"] not in (None, 0, 0.0)) or dm not in (None, 0, 0.0)
    entry.update(change="changed" if moved else "unchanged", worse=bool(reasons), regression="; ".join(reasons) or None)
    return entry


def _parameters(doc: dict) -> dict:
    return {p.get("name"): p for p in ((doc.get("rig") or {}).get("parameters") or []) if isinstance(p, dict)}


def _rig_changes(a: dict, b: dict) -> list:
    pa, pb = _parameters(a), _parameters(b)
    out = []
    for name in sorted(set(pa) | set(pb), key=str):
        x, y = pa.get(name), pb.get(name)
        if x is None or y is None:
            out.append({"name": name, "old": None if x is None else x.get("given"),
                        "new": None if y is None else y.get("given"), "change": "added" if x is None else "removed"})
            continue
        if (x.get("given"), x.get("source"), x.get("unit")) != (y.get("given"), y.get("source"), y.get("unit")):
            out.append({"name": name, "old": x.get("given"), "new": y.get("given"), "unit": y.get("unit"),
                        "old_source": x.get("source"), "new_source": y.get("source"), "change": "changed"})
    return out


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
        "rig_overrides": None if ov_a == ov_b else {"old": ov_a, "new": ov_b},
        "inputs": _mapping_changes(old.get("inputs"), new.get("inputs")),
        "software": [{"name": k, "old": soft_a.get(k), "new": soft_b.get(k)}
                     for k in sorted(set(soft_a) | set(soft_b)) if soft_a.get(k) != soft_b.get(k)],
        "regressions": regressions,
        "worse": bool(regressions),
        "exit_code": 1 if regressions else 0,
    }


def _n(x, unit=None) -> str:
    if x is None:
        return "—"
    text = f"{x:.4g}" if isinstance(x, float) else str(x)
    return f"{text} {unit}" if unit else text


def _requirement_line(r: dict) -> str:
    unit = r.get("unit")
    if r["change"] == "added":
        return f"  + {r['id']:<12} added ({word(r['verdict']['new'])}, worst {_n(r['value']['new'], unit)})"
    if r["change"] == "removed":
        return f"  - {r['id']:<12} removed (was {word(r['verdict']['old'])})"
    parts = []
    if r["verdict_change"]:
        parts.append(r["verdict_change"])
    if r["value"].get("delta") not in (None, 0, 0.0):
        parts.append(f"worst {_n(r['value']['old'], unit)} -> {_n(r['value']['new'], unit)}")
    if r["margin"].get("delta") not in (None, 0, 0.0):
        parts.append(f"margin {_n(r['margin']['old'], unit)} -> {_n(r['margin']['new'], unit)}")
    if r["content_changed"]:
        fp = r["fingerprint"]
        how = f": {', '.join(r['content'])}" if r["content"] else ""
        parts.append(f"content changed (fingerprint {str(fp['old'])[:12]} -> {str(fp['new'])[:12]}){how}")
    mark = "!" if r["worse"] else "~"
    return f"  {mark} {r['id']:<12} " + "; ".join(parts)


def format_text(d: dict, old_name: str = "OLD", new_name: str = "NEW") -> str:
    """The human-readable diff (``dlsq diff`` without ``--json``)."""
    cid_a, cid_b = d["old"]["configuration_id"] or "—", d["new"]["configuration_id"] or "—"
    lines = [f"dlsq diff: {old_name} -> {new_name}"]
    if d["configuration_id_changed"]:
        lines.append(f"configuration_id: {cid_a} -> {cid_b}")
    else:
        lines.append(f"configuration_id: {cid_b} (unchanged)")
    lines.append(f"overall: {d['old']['overall']} -> {d['new']['overall']}")
    changed = [r for r in d["requirements"] if r["change"] != "unchanged"]
    lines.append(f"requirements: {len(changed)} changed of {len(d['requirements'])}")
    lines += [_requirement_line(r) for r in changed]
    if d["rig_parameters"]:
        lines.append("rig parameters:")
        for p in d["rig_parameters"]:
            src = "" if p.get("old_source") == p.get("new_source") else f" (source {p.get('old_source')!r} -> " \
                f"{p.get('new_source')!r})"
            lines.append(f"  {p['name']}: {p['old']} -> {p['new']}{(' ' + p['unit']) if p.get('unit') else ''}{src}")
    if d["rig_overrides"]:
        lines.append(f"--set overrides: {d['rig_overrides']['old']} -> {d['rig_overrides']['new']}")
    ins = d["inputs"]
    for k in ("added", "removed", "changed"):
        if ins[k]:
            lines.append(f"input files {k}: {', '.join(ins[k])}")
    for s in d["software"]:
        lines.append(f"software {s['name']}: {s['old']} -> {s['new']}")
    if d["regressions"]:
        lines.append(f"WORSE: {len(d['regressions'])} regression(s): " + "; ".join(d["regressions"]))
    else:
        lines.append("nothing got worse")
    return "\n".join(lines)
