"""The human-readable form of :func:`dlsq.verification.record.diff.compare`'s data (``dlsq diff``
without ``--json``): one line per changed requirement, the requirement set, every changed rig
parameter in one unit, and what got worse."""
from __future__ import annotations

from dlsq.verification.record.summary import word

__all__ = ["format_text", "same_number", "TRANSFER_FUNCTIONS"]

#: The rig's transfer functions in the record (``rig.<key>``: name, source, num, den).
TRANSFER_FUNCTIONS = ("controller", "prefilter", "lower_bound", "upper_bound")


def same_number(a, b) -> bool:
    """Equal to 12 significant digits (a unit conversion and back moves the last bits)."""
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same_number(x, y) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return a == b or abs(a - b) <= 1e-12 * max(abs(a), abs(b))
    return a == b


def _n(x, unit=None) -> str:
    if x is None:
        return "—"
    text = f"{x:.4g}" if isinstance(x, float) else str(x)
    return f"{text} {unit}" if unit else text


def _evidence_text(e: dict) -> str:
    label = {"samples_evaluated": "samples", "scope": "scope", "certified": "certified"}[e["field"]]
    if e["field"] == "scope":
        a, b = e["old"] or {}, e["new"] or {}
        keys = [k for k in (*a, *(k for k in b if k not in a)) if a.get(k) != b.get(k)]
        text = "scope " + ", ".join(f"{k} {a.get(k, '—')} -> {b.get(k, '—')}" for k in keys)
    else:
        text = f"{label} {e['old']} -> {e['new']}"
    return text + (" (less evidence)" if e["reduced"] else "")


def _value_text(v, unit) -> str:
    if isinstance(v, list):
        text = "[" + ", ".join(f"{x:.6g}" if isinstance(x, float) else str(x) for x in v) + "]"
    elif isinstance(v, float):
        text = f"{v:.6g}"
    else:
        text = str(v)
    return f"{text} {unit}" if unit else text


def _static_gain(tf) -> float | None:
    """num(0)/den(0) of a recorded transfer function (None when den(0) = 0 or not recorded)."""
    num, den = list((tf or {}).get("num") or []), list((tf or {}).get("den") or [])
    if not num or not den or not all(isinstance(x, (int, float)) for x in (num[-1], den[-1])) or den[-1] == 0:
        return None
    return num[-1] / den[-1]


def _scale(a, b) -> float | None:
    """k when every coefficient of ``b`` is k times that of ``a`` (to 12 digits), else None."""
    if not a or not b or len(a) != len(b) or not all(isinstance(x, (int, float)) for x in (*a, *b)):
        return None
    ratios = {(y / x) for x, y in zip(a, b) if x != 0}
    if not ratios or any((x == 0) != (y == 0) for x, y in zip(a, b)):
        return None
    k = next(iter(ratios))
    return k if all(same_number(r, k) for r in ratios) else None


def _parameter_line(p: dict) -> str:
    src = "" if p.get("old_source") == p.get("new_source") else \
        f" (source {p.get('old_source')!r} -> {p.get('new_source')!r})"
    if p["name"] in TRANSFER_FUNCTIONS and p["change"] == "changed":
        parts = []
        ga, gb = _static_gain(p["old"]), _static_gain(p["new"])
        if ga is not None and gb is not None and not same_number(ga, gb):
            parts.append(f"static gain {ga:.6g} -> {gb:.6g}")
        for k in p.get("coefficients") or ():
            k_scale = _scale(p["old"][k], p["new"][k])
            parts.append(f"{k} x {k_scale:.6g} (every coefficient)" if k_scale is not None
                         else f"{k} {p['old'][k]} -> {p['new'][k]}")
        return f"  {p['name']}: {'; '.join(parts) or 'coefficients unchanged'}{src}"
    unit = p.get("unit")
    if p["change"] != "changed":
        return f"  {p['name']}: {p['change']} ({_value_text(p['new'] if p['change'] == 'added' else p['old'], unit)})"
    if not p.get("value_changed"):
        g = p.get("given") or {}
        restated = f" (restated: {g['old'][0]} {g['old'][1]} -> {g['new'][0]} {g['new'][1]})" if g else ""
        return f"  {p['name']}: value unchanged, {_value_text(p['new'], unit)}{restated}{src}"
    given = ""
    if p.get("given") and p["given"]["old"][1] != p["given"]["new"][1]:
        g = p["given"]
        given = f" (given {g['old'][0]} {g['old'][1]} -> {g['new'][0]} {g['new'][1]})"
    if unit is None:
        return f"  {p['name']}: {p['old']} -> {p['new']} (units differ; no common unit recorded){src}"
    return f"  {p['name']}: {_value_text(p['old'], None)} -> {_value_text(p['new'], unit)}{given}{src}"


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
    for e in r.get("evidence") or ():
        parts.append(_evidence_text(e))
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
    if d.get("requirement_set"):
        rs = d["requirement_set"]
        o, n = rs["old"], rs["new"]

        def _set(x):
            return (f"{x.get('name')} ({x.get('count')} requirements, fingerprint {str(x.get('fingerprint'))[:12]}"
                    f"{', partial' if x.get('partial') else ''})")
        lines.append(f"requirement set: {_set(o)} -> {_set(n)}{' (less in scope)' if rs['reduced'] else ''}")
    if d["rig_parameters"]:
        lines.append("rig parameters:")
        lines += [_parameter_line(p) for p in d["rig_parameters"]]
    if d["rig_overrides"]:
        lines.append(f"--set overrides: {d['rig_overrides']['old']} -> {d['rig_overrides']['new']}")
    ins = d["inputs"]
    for k in ("added", "removed", "changed"):
        if ins[k]:
            lines.append(f"input files {k}: {', '.join(ins[k])}")
    for s in d["software"]:
        lines.append(f"software {s['name']}: {s['old']} -> {s['new']}")
    if d.get("evidence_reduced"):
        lines.append(f"less evidence: {', '.join(d['evidence_reduced'])} (fewer samples, a narrower scope or no "
                     "longer certified)")
    if d["regressions"]:
        lines.append(f"WORSE: {len(d['regressions'])} regression(s): " + "; ".join(d["regressions"]))
    else:
        lines.append("nothing got worse")
    return "\n".join(lines)
