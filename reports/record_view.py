"""The report's view of a results.json document: plain data for the template.

Everything here reads the record (``Qualification.to_json()``, the results.json contract) and
nothing else; it imports nothing of ``dlsq.verification`` (tests/test_identity.py and
reports/ruff.toml check that).
Numbers are formatted here (no ``None``, ``null`` or ``[]`` reaches the page).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

__all__ = ["num", "anchor", "plain_text", "pytest_node_id", "figure_keys_for", "requirement_views", "tally_view",
           "configuration_view", "rig_view", "inputs_view", "method_text", "summary_view", "document_view",
           "VERDICT_ORDER", "proof_view", "PROOF_LEGEND"]

_TWO_PI = 2.0 * math.pi
#: verdict order of the counts of a record written before its ``tally``
VERDICT_ORDER = ("pass", "fail", "waived", "error")

# Which shared figures show the evidence for a check.  The record says it: each traceability row's
# ``figures``, from the check's declaration (``register(figures=)``).  These tables serve only records
# written before that field (by name, then by kind/target); a meta-test in tests/ keeps them
# equal to the declarations, so an old record renders as it did.
_BY_CHECK = {
    "bandwidth": ("bode",), "steady_state_error": ("bode", "step"), "tracking_envelope": ("bode",),
    "gain_margin": ("nichols",), "phase_margin": ("nichols",), "m_circle_peak": ("nichols",),
    "stability": ("nichols",), "overshoot": ("step",), "settling_time": ("step",),
}
_BY_KIND = {"time": ("step",), "simulation": ("integrated_simulation",), "design": ("qft",)}
_BY_TARGET = {"closed_loop": ("bode",), "open_loop": ("nichols",), "complementary": ("nichols",),
              "sensitivity": ("bode",), "integrated_simulation": ("integrated_simulation",),
              "nominal_loop": ("nichols", "qft")}


def num(x, digits: int = 4) -> str:
    """A number for the page: 4 significant digits; ``—`` for missing or non-finite values."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        if not math.isfinite(float(x)):
            return "—"
        return f"{float(x):.{digits}g}"
    return str(x)


def plain_text(v) -> str:
    """Any record value as words: ``None`` -> ``—``, ``[]`` -> ``none``, booleans yes/no, lists
    comma-separated, mappings ``key: value``."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return num(v, 6)
    if isinstance(v, str):
        return v or "—"
    if isinstance(v, (list, tuple)):
        return ", ".join(plain_text(x) for x in v) if v else "none"
    if isinstance(v, dict):
        return "; ".join(f"{k}: {plain_text(x)}" for k, x in v.items()) if v else "none"
    return str(v)


def anchor(rid: str) -> str:
    return "req-" + re.sub(r"[^A-Za-z0-9_-]", "-", str(rid))


def pytest_node_id(rid: str, inputs: dict) -> str:
    """``requirements/<ID>.yaml::<ID>`` with the path recorded in ``inputs`` when there is one."""
    for path in sorted(inputs or {}):
        if Path(path).name in (f"{rid}.yaml", f"{rid}.yml"):
            return f"{path}::{rid}"
    return f"requirements/{rid}.yaml::{rid}"


def figure_keys_for(check: str | None, target: str | None, kind: str | None) -> tuple:
    """Figure keys for a record without the traceability rows' ``figures`` (see ``_BY_CHECK``)."""
    keys = list(_BY_CHECK.get(check or "", ()))
    if not keys:
        keys = list(_BY_KIND.get(kind or "", ())) or list(_BY_TARGET.get(target or "", ()))
    return tuple(dict.fromkeys(keys))


def _figures(row: dict, check, target, kind) -> tuple:
    """The requirement's figure keys: the record's (traceability row ``figures``), else, for a record
    written before that field, :func:`figure_keys_for`."""
    if isinstance(row.get("figures"), list):
        return tuple(row["figures"])
    return figure_keys_for(check, target, kind)


def _kv_text(d) -> str:
    if not isinstance(d, dict):
        return "" if d is None else str(d)
    return "; ".join(f"{k}: {plain_text(v)}" for k, v in d.items())


def method_text(entry: dict | None, method: str) -> str:
    """The method column: analysis / test / simulation / inspection / decomposition, and for an
    analysis whether its worst value is certified over the continuous box or only sampled."""
    if method == "decomposition":
        return "decomposition"
    if entry is None:
        return f"{method} (not evaluated)"
    cert = entry.get("certificate") or {}
    if entry.get("certified"):
        return f"{method}, decided exactly" if cert.get("kind") == "exact" else f"{method}, certified"
    if method == "analysis" and cert.get("nodes"):
        return f"{method}, sampled (certificate not proved)"
    return f"{method}, sampled"


def _worst_rows(wc) -> list:
    if not wc:
        return []
    rows = []
    for k, v in (wc.get("sample") or {}).items():
        label, unit = {"flow_gain": ("flow gain K_qi", "in^3/s/mA"),
                       "flow_gain_in3_s_mA": ("flow gain K_qi", "in^3/s/mA"),
                       "natural_frequency_hz": ("natural frequency ω_n", "Hz"),
                       "natural_frequency": ("natural frequency ω_n", "rad/s"),
                       "damping": ("damping ζ", "")}.get(k, (k, ""))
        text = f"{num(v, 6)} {unit}".strip()
        if k == "natural_frequency_hz" and isinstance(v, (int, float)):
            text += f" ({num(v * _TWO_PI, 6)} rad/s)"
        elif k == "natural_frequency" and isinstance(v, (int, float)):
            text += f" ({num(v / _TWO_PI, 6)} Hz)"
        rows.append((label, text))
    f = wc.get("frequency_rad_s")
    if f is not None:
        rows.append(("at frequency", f"{num(f / _TWO_PI, 5)} Hz ({num(f, 5)} rad/s)"))
    if wc.get("source"):
        rows.append(("found by", str(wc["source"])))
    if wc.get("note"):
        rows.append(("note", str(wc["note"])))
    return rows


def _certificate_view(entry: dict, unit: str) -> dict | None:
    c = entry.get("certificate")
    if not c:
        return None
    lo, hi = c.get("lower"), c.get("upper")
    interval = f"[{num(lo, 6)}, {num(hi, 6)}] {unit}".strip() if lo is not None and hi is not None else "—"
    return {"certified": bool(entry.get("certified")), "interval": interval, "method": c.get("method", ""),
            "cells": c.get("cells", 0), "nodes": c.get("nodes", 0), "tolerance": num(c.get("tolerance")),
            "reason": c.get("reason", ""), "kind": c.get("kind", "box")}


def _waiver_view(w, paths: dict | None = None) -> dict | None:
    if not w:
        return None
    paths = paths or {}
    return {
        "status": w.get("status", "applied"), "note": w.get("note", ""), "requirement": w.get("requirement", ""),
        "scope": w.get("scope_text") or (w.get("scope") if isinstance(w.get("scope"), str)
                                         else _kv_text(w.get("scope"))),
        "justification": w.get("justification", ""), "approved_by": w.get("approved_by", ""),
        "date": w.get("date", ""), "expires": w.get("expires", ""), "source": w.get("source", ""),
        "file": _shown_path(w.get("file", ""), paths), "line": w.get("line"),
        "others": [_waiver_view(o, paths) for o in w.get("others", []) or []],
    }


def _shown_path(path: str, paths: dict) -> str:
    """An input path as the record's ``input_paths`` shows it (relative to its repository); only
    the record decides (no look at the file system: the same record, the same page)."""
    return paths.get(path, path) if path else ""


def words(rec: dict) -> dict:
    """verdict -> word, from the record's traceability block."""
    return {k: (v or {}).get("word", k.upper()) for k, v in ((rec.get("traceability") or {}).get("verdicts")
                                                              or {}).items()}


def requirement_views(rec: dict, figures_present: set) -> list:
    """One dict per requirement, in document order (the traceability rows' order)."""
    trace = rec.get("traceability") or {}
    entries = {e["id"]: e for e in rec.get("requirements") or ()}
    rows = {r["id"]: r for r in trace.get("rows") or ()}
    order = list(rows) or list(entries)
    order += [rid for rid in entries if rid not in rows]
    checks = trace.get("checks") or {}
    w = words(rec)
    ev = rec.get("evidence") or {}
    per_req_ev, measured_ev = ev.get("requirements") or {}, ev.get("measured") or {}
    paths = rec.get("input_paths") or {}
    inputs = {paths.get(k, k): v for k, v in (rec.get("inputs") or {}).items()}   # repository-relative
    parents_of = {rid: [p["id"] if isinstance(p, dict) else p for p in (rows.get(rid) or {}).get("parents", ())]
                  or list((entries.get(rid) or {}).get("derived_from") or ()) for rid in order}
    known = set(order)
    out = []
    for rid in order:
        e, row = entries.get(rid), rows.get(rid, {})
        method = row.get("method") or (e or {}).get("method") or ""
        check = row.get("check") if row else (e or {}).get("check")
        if method == "decomposition":
            check = None
        target = row.get("target") if row else (e or {}).get("of")
        spec = checks.get(check) if row.get("check_known") else None
        kind = row.get("kind")
        e = e or {}
        wc = e.get("worst_case")
        crit = e.get("criterion") or {}
        unit = crit.get("unit") or (spec or {}).get("unit") or ""
        limit = (f"{crit.get('op')} {num(crit.get('value'))} {unit}".strip()
                 if crit.get("op") is not None else ("—" if method == "decomposition" else "informative"))
        value = (wc or {}).get("value")
        margin = (wc or {}).get("margin")
        verdict = e.get("verdict") or row.get("verdict") or "none"
        parents = parents_of[rid]
        children = [c for c in order if rid in parents_of[c]]
        out.append({
            "id": rid, "anchor": anchor(rid), "title": str(e.get("title") or row.get("title") or ""),
            "text": str(e.get("text") or ""), "source": str(e.get("source") or ""),
            "rationale": str(e.get("rationale") or ""),
            "parents": [(p, anchor(p), p in known) for p in parents],
            "children": [(c, anchor(c)) for c in children],
            "method": method, "method_text": method_text(e or None, method) if e else method_text(None, method),
            "check": check, "target": target, "kind": kind,
            "definition": (spec or {}).get("definition", "") or "", "check_known": bool(row.get("check_known")),
            "fingerprint": str(e.get("fingerprint") or ""),
            "scope": _kv_text(e.get("scope")), "options": _kv_text(e.get("options") or {}),
            "verdict": verdict, "word_key": str(e.get("word_key") or verdict),
            "verdict_text": str(e.get("word") or row.get("verdict_word")
                                or w.get(verdict, "—" if verdict == "none" else verdict.upper())),
            "value": f"{num(value)} {unit}".strip() if value is not None else "—",
            "limit": limit, "criterion": crit,
            "margin": f"{num(margin)} {unit}".strip() if margin is not None else "—",
            "samples_evaluated": e.get("samples_evaluated", 0), "samples_failed": e.get("samples_failed", 0),
            "message": str(e.get("message") or ""), "error": e.get("error"),
            "duration": num(e.get("duration_s"), 3) if e else "—",
            "worst_rows": _worst_rows(wc), "worst_case": wc,
            "certificate": _certificate_view(e, unit), "certified": bool(e.get("certified")),
            "partition": e.get("certificate_partition") or [],
            "certificate_raw": dict(e.get("certificate") or {}), "options_raw": dict(e.get("options") or {}),
            "waiver": _waiver_view(e.get("waiver"), rec.get("input_paths")),
            "figures": [k for k in _figures(row, check, target, kind) if k in figures_present],
            "has_scatter": rid in per_req_ev and rid not in measured_ev,
            "pytest_id": pytest_node_id(rid, inputs),
            "pytest_path": pytest_node_id(rid, inputs).rsplit("::", 1)[0],
            "is_root": not parents,
        })
    return out


def tally_view(rec: dict) -> dict:
    """The record's tally (``tally``: requirements and decompositions counted apart, by their words,
    and its text) as ``{"requirements": [(key, word, n)], "decompositions": [...], "text"}``; a record
    written before the tally shows its ``counts`` by verdict, with no text."""
    w = words(rec)
    t = rec.get("tally")
    if isinstance(t, dict) and isinstance(t.get("requirements"), dict):
        def rows(d):
            return [(k, w.get(k, str(k).upper()), n) for k, n in (d or {}).items() if n]
        return {"requirements": rows(t["requirements"]), "decompositions": rows(t.get("decompositions")),
                "text": str(t.get("text") or "")}
    c = dict(rec.get("counts") or {})
    if not c:
        for e in rec.get("requirements") or ():
            c[e.get("verdict")] = c.get(e.get("verdict"), 0) + 1
    keys = list(VERDICT_ORDER) + [k for k in c if k not in VERDICT_ORDER]
    return {"requirements": [(k, w.get(k, str(k).upper()), c.get(k, 0)) for k in keys], "decompositions": [],
            "text": ""}


#: the meaning of each proof kind (the record's ``proof_coverage``), for the table's legend
PROOF_LEGEND = (("proved", "certified over the continuous uncertainty box"),
                ("exact", "parameter-free (one value of the rig): decided exactly, beyond rounding"),
                ("simulation", "simulation evidence at the scope's samples, no proof"),
                ("sampled", "sampled (and searched) only, for the reason given"))


def proof_view(rec: dict) -> dict:
    """The record's ``proof_coverage`` and ``proof_summary`` as ``{"rows": [(id, kind, reason,
    decomposition)], "text", "proved_text", "legend"}``, in the record's order; a record written
    before them has no rows and no text."""
    cov = rec.get("proof_coverage") or {}
    summ = rec.get("proof_summary") or {}
    rows = [(str(rid), str(e.get("kind") or ""), str(e.get("reason") or ""), bool(e.get("decomposition")))
            for rid, e in cov.items() if isinstance(e, dict)]
    return {"rows": rows, "text": str(summ.get("text") or ""), "proved_text": str(summ.get("proved_text") or ""),
            "legend": PROOF_LEGEND}


_RUN_KEYS = ("started_at", "finished_at", "today", "command_line")
_LABELS = {"samples": "--samples override", "seed": "--seed override", "rig_overrides": "--set overrides",
           "waivers": "waiver records given", "certificates": "certificates attempted",
           "warnings": "run warnings", "input_warnings": "input warnings", "git_state": "git state"}


def _warning_text(w) -> str:
    if isinstance(w, dict):
        where = ":".join(str(x) for x in (w.get("file"), w.get("line")) if x not in (None, ""))
        return f"{where} {w.get('field') or ''}: {w.get('message') or ''}".strip()
    return plain_text(w)


def configuration_view(rec: dict) -> dict:
    conf = dict(rec.get("configuration") or {})
    run = {k: conf.pop(k, None) for k in _RUN_KEYS}
    cmd = run.pop("command_line")
    git = {k: conf.pop(k) for k in list(conf) if k.startswith("git_") and k != "git_state"}
    other = []
    for k, v in sorted(conf.items()):
        if k in ("warnings", "input_warnings"):
            text = "; ".join(_warning_text(x) for x in v) if v else "none"
        elif k == "rig_overrides":
            text = ", ".join(f"{a}={b}" for a, b in v) if v else "none"
        elif k in ("samples", "seed") and v is None:
            text = "not set (each requirement's own scope)"
        else:
            text = plain_text(v)
        other.append((_LABELS.get(k, k.replace("_", " ")), text))
    cmd_text = " ".join(str(c) for c in cmd) if isinstance(cmd, (list, tuple)) else (cmd or "—")
    return {"stamps": {k: (v or "—") for k, v in run.items()}, "command_line": cmd_text,
            "git_commit": git.get("git_commit") or "unknown",
            "git": [(k.replace("_", " "), plain_text(v)) for k, v in git.items()], "other": other}


def _given(v) -> str:
    return "[" + ", ".join(num(x, 6) for x in v) + "]" if isinstance(v, list) else plain_text(v)


def rig_view(rec: dict) -> dict:
    rig = rec.get("rig") or {}
    paths = rec.get("input_paths") or {}
    params = [{"name": p.get("name"), "given": _given(p.get("given")), "unit": p.get("unit") or "",
               "source": p.get("source") or "", "overridden": bool(p.get("overridden")),
               "file_value": _given(p.get("file_value")), "file_source": p.get("file_source", "")}
              for p in rig.get("parameters") or ()]
    file = str(rig.get("file") or "")
    shown = next((paths[k] for k in paths if file and (k == file or file.endswith("/" + k))), None)
    if shown is None and file:
        shown = next((paths[k] for k in paths if Path(k).name == Path(file).name), Path(file).name)
    return {"name": str(rig.get("name") or ""), "title": str(rig.get("title") or ""),
            "description": str(rig.get("description") or ""), "file": shown or "—",
            "sha256": str(rig.get("sha256") or ""), "parameters": params,
            "overrides": [f"{k}={v}" for k, v in (rig.get("overrides") or ())]}


def inputs_view(rec: dict) -> list:
    versions = rec.get("input_versions") or {}
    paths = rec.get("input_paths") or {}
    return [(paths.get(p, p), sha, (versions.get(p) or {}).get("state", "unknown"))
            for p, sha in sorted((rec.get("inputs") or {}).items(), key=lambda kv: (paths.get(kv[0], kv[0]),))]


def summary_view(rec: dict, views: list) -> dict:
    """What was qualified: rig, requirement set, software, method counts."""
    rs = rec.get("requirement_set") or {}
    n = rs.get("count", len(views))
    complete = (not rs["partial"]) if isinstance(rs.get("partial"), bool) else rs.get("complete")
    declared = rs.get("declared") if isinstance(rs.get("declared"), dict) else None
    if declared and declared.get("error"):
        declared_text = str(declared["error"])
    elif declared:
        declared_text = (f"{declared.get('source') or declared.get('path') or '—'}: "
                         f"{declared.get('count', '—')} requirements, fingerprint {declared.get('fingerprint') or '—'}"
                         + (f"; {rs['of_declared']} of them qualified as declared" if rs.get("of_declared") is not None
                            else ""))
    else:
        declared_text = ""
    software = rec.get("software") or {}
    methods: dict = {}
    for v in views:
        methods[v["method_text"]] = methods.get(v["method_text"], 0) + 1
    return {
        "set_name": rs.get("name") or "—", "set_path": rs.get("path") or "", "set_count": n,
        "set_fingerprint": rs.get("fingerprint") or "", "set_recorded": bool(rs),
        "set_complete": ("complete" if complete is True else "PARTIAL" if complete is False else "not recorded"),
        "set_synthetic": bool(rs.get("synthetic")),
        "set_declared": declared_text, "set_words": [str(w) for w in rs.get("words") or ()],
        "set_outside": list(rs.get("outside_declared") or ()), "set_changed": list(rs.get("changed") or ()),
        "set_synthetic_ids": list(rs.get("synthetic_requirements") or ()),
        "software": ", ".join(f"{k} {v}" for k, v in software.items() if k in ("dlsq", "python", "numpy", "scipy",
                                                                               "control")) or "—",
        "methods": sorted(methods.items()),
    }


def document_view(rec: dict) -> dict | None:
    d = rec.get("document")
    if not d:
        return None
    app = d.get("applicability") or {}
    return {"title": d.get("title", ""), "number": d.get("document_number", ""), "revision": d.get("revision", ""),
            "applicability": [(str(k).replace("_", " "), v) for k, v in app.items()],
            "signatures": [(role, d.get(role)) for role in ("prepared", "reviewed", "approved")],
            "distribution": list(d.get("distribution") or ()), "notes": d.get("notes", ""),
            "file": (rec.get("input_paths") or {}).get(d.get("file", ""), d.get("file", ""))}
