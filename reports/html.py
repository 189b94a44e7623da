"""The qualification report: one self-contained HTML file (inline CSS and SVG, no network).

``render_html(q)`` turns a :class:`verification.record.Qualification` into HTML.  It decides
nothing: verdicts, worst cases and margins come from the record, plot data from
``q.evidence`` (``verification.evidence.collect``), the traceability matrix, coverage, check
definitions and verdict words from ``q.traceability`` (``verification.traceability.build``), the
configuration ID and input version states from the record, the changes since a baseline from
``q.baseline``.  It imports nothing of ``dlsq.verification`` but the record module (a test
checks that).  Jinja2 autoescaping is on, so any text from an input file (a requirement title, a
waiver justification) is shown as text, never run.

Reproducible: the same record gives the same bytes, except the one run-information block
(``<div id="run-information">``: timestamps, evaluation date, command line, timings).
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

from jinja2 import Environment, FileSystemLoader, StrictUndefined
from markupsafe import Markup

from dlsq.verification.record import VERDICTS

from .changes import baseline_view

__all__ = ["render_html", "figure_keys_for", "pytest_node_id", "FIGURES", "RUN_INFO_START", "RUN_INFO_END"]

_TEMPLATES = Path(__file__).resolve().parent / "templates"
_TWO_PI = 2.0 * math.pi

#: Shared evidence figures: key -> (number, title, caption).
FIGURES = {
    "bode": ("Closed-loop Bode magnitude (paper Fig. 7)",
             "|T(jω)| in dB of the 8 extreme valve cases (vertices of the Eq. 7 box; colour and line style "
             "per vertex), the grey hatched envelope (min/max) over the seeded random samples, and the "
             "tracking bounds T_L (dashed) and T_U (solid) of Eq. 9. Bottom axis Hz, top axis rad/s; "
             "dotted line: 200 Hz."),
    "nichols": ("Nichols chart of the loop L = G P (paper Fig. 6)",
                "Phase (deg) and magnitude (dB) of L(jω) for the 8 vertices and the nominal plant (thick), "
                "with the 2 dB M-circle (hatched): points inside have |L/(1+L)| > 2 dB. "
                "Open circles: the vertices at 904 rad/s, the template the paper reports as slightly "
                "penetrating the circle (Sec. 3.2). + marks the critical point (-180 deg, 0 dB)."),
    "step": ("Force step responses (paper Fig. 8)",
             "Unit-step responses of T = F L/(1+L) (force normalised by the commanded force) of the 8 vertices, "
             "the envelope over the seeded random samples (grey hatched), and the step responses of T_L "
             "(dashed) and T_U (solid)."),
    "integrated_simulation": ("Aircraft-integrated simulation (paper Fig. 9)",
                              "Time histories of the integrated pitch-axis simulation (as provided by "
                              "models.integrated.simulation_evidence), one row per signal."),
    "qft": ("QFT templates and bounds (paper Sec. 3.2)",
            "Plant templates and bounds on the Nichols plane (as provided by models.qft.qft_evidence)."),
}

# which shared figures show the evidence for a check (by name, then by kind/target)
_BY_CHECK = {
    "bandwidth": ("bode",), "steady_state_error": ("bode", "step"), "tracking_envelope": ("bode",),
    "gain_margin": ("nichols",), "phase_margin": ("nichols",), "m_circle_peak": ("nichols",),
    "stability": ("nichols",), "overshoot": ("step",), "settling_time": ("step",),
}
_BY_KIND = {"time": ("step",), "simulation": ("integrated_simulation",), "design": ("qft",)}
_BY_TARGET = {"closed_loop": ("bode",), "open_loop": ("nichols",), "complementary": ("nichols",),
              "sensitivity": ("bode",), "integrated_simulation": ("integrated_simulation",),
              "nominal_loop": ("nichols", "qft")}

#: The run-information block (timestamps, timings, command line): the only part of the report that
#: differs between two runs of the same configuration.
RUN_INFO_START = '<div id="run-information">'
RUN_INFO_END = "</div><!-- run-information -->"
_RUN_KEYS = ("started_at", "finished_at", "today", "command_line")


# ---------------------------------------------------------------------------------------------
# small helpers


def _g(obj, name, default=None):
    if obj is None:
        return default
    if isinstance(obj, dict):
        return obj.get(name, default)
    return getattr(obj, name, default)


def _num(x, digits: int = 4) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, (int, float)):
        if not math.isfinite(float(x)):
            return "—"
        return f"{float(x):.{digits}g}"
    return str(x)


def _plain(x):
    """Scopes, options and criteria as plain JSON-able data (pydantic models included)."""
    if hasattr(x, "model_dump"):
        return x.model_dump()
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if hasattr(x, "__dict__") and not isinstance(x, type):   # e.g. a requirement object's scope
        return {k: _plain(v) for k, v in vars(x).items() if not k.startswith("_")}
    return x


def _kv_text(d) -> str:
    d = _plain(d)
    if not isinstance(d, dict):
        return "" if d is None else str(d)
    return ", ".join(f"{k}: {json.dumps(v, sort_keys=True, default=str)}" for k, v in d.items())


def pytest_node_id(rid: str, inputs: dict) -> str:
    """``requirements/<ID>.yaml::<ID>`` with the path recorded in ``inputs`` when there is one."""
    for path in sorted(inputs or {}):
        if Path(path).name in (f"{rid}.yaml", f"{rid}.yml"):
            return f"{path}::{rid}"
    return f"requirements/{rid}.yaml::{rid}"


def figure_keys_for(check: str | None, target: str | None, kind: str | None) -> tuple:
    keys = list(_BY_CHECK.get(check or "", ()))
    if not keys:
        keys = list(_BY_KIND.get(kind or "", ())) or list(_BY_TARGET.get(target or "", ()))
    return tuple(dict.fromkeys(keys))


def _anchor(rid: str) -> str:
    return "req-" + re.sub(r"[^A-Za-z0-9_-]", "-", str(rid))


# ---------------------------------------------------------------------------------------------
# view model


def _worst_rows(wc) -> list:
    if wc is None:
        return []
    rows = []
    for k, v in (_g(wc, "sample") or {}).items():
        label, unit = {"flow_gain": ("flow gain K_qi", "in^3/s/mA"),
                       "flow_gain_in3_s_mA": ("flow gain K_qi", "in^3/s/mA"),
                       "natural_frequency_hz": ("natural frequency ω_n", "Hz"),
                       "natural_frequency": ("natural frequency ω_n", "rad/s"),
                       "damping": ("damping ζ", "")}.get(k, (k, ""))
        text = f"{_num(v, 6)} {unit}".strip()
        if k == "natural_frequency_hz" and isinstance(v, (int, float)):
            text += f" ({_num(v * _TWO_PI, 6)} rad/s)"
        elif k == "natural_frequency" and isinstance(v, (int, float)):
            text += f" ({_num(v / _TWO_PI, 6)} Hz)"
        rows.append((label, text))
    f = _g(wc, "frequency_rad_s")
    if f is not None:
        rows.append(("at frequency", f"{_num(f / _TWO_PI, 5)} Hz ({_num(f, 5)} rad/s)"))
    if _g(wc, "source"):
        rows.append(("found by", str(_g(wc, "source"))))
    if _g(wc, "note"):
        rows.append(("note", str(_g(wc, "note"))))
    return rows


def _certificate_view(o, unit: str) -> dict | None:
    """The requirement's certificate (``verification.certify``) for the report, or None."""
    c = _g(o, "certificate")
    if not c:
        return None
    lo, hi = c.get("lower"), c.get("upper")
    interval = f"[{_num(lo, 6)}, {_num(hi, 6)}] {unit}".strip() if lo is not None and hi is not None else "—"
    return {"certified": bool(_g(o, "certified")), "interval": interval, "method": c.get("method", ""),
            "cells": c.get("cells", 0), "nodes": c.get("nodes", 0), "tolerance": _num(c.get("tolerance")),
            "reason": c.get("reason", "")}


def _partition_svg(q):
    """(requirement id, SVG) of the certified requirement with the most partition cells, or None."""
    best = max((o for o in (q.outcomes or ()) if _g(o, "certified") and _g(o, "certificate_partition")),
               key=lambda o: len(o.certificate_partition), default=None)
    if best is None:
        return None
    from .certificate_plot import partition_figure

    try:
        return best.requirement_id, Markup(partition_figure(best.requirement_id, best.certificate_partition,
                                                            best.certificate.get("worst_sample")))
    except Exception as exc:  # a plot problem must not lose the report
        return best.requirement_id, Markup(f'<p class="warning">Partition not drawn: {type(exc).__name__}</p>')


def _waiver_view(w) -> dict | None:
    if not w:
        return None
    status = w.get("status", "applied")
    return {
        "status": status, "note": w.get("note", ""), "requirement": w.get("requirement", ""),
        "scope": w.get("scope_text") or (w.get("scope") if isinstance(w.get("scope"), str)
                                         else _kv_text(w.get("scope"))),
        "justification": w.get("justification", ""), "approved_by": w.get("approved_by", ""),
        "date": w.get("date", ""), "expires": w.get("expires", ""), "source": w.get("source", ""),
        "file": w.get("file", ""), "line": w.get("line"),
        "others": [_waiver_view(o) for o in w.get("others", []) or []],
    }


def _words(q) -> dict:
    """verdict -> word, from the record's traceability block."""
    return {k: _g(v, "word", k.upper()) for k, v in ((q.traceability or {}).get("verdicts") or {}).items()}


def _requirement_views(q, figures_present: set) -> list:
    trace = q.traceability or {}
    rows = {r["id"]: r for r in trace.get("rows", ()) or ()}
    checks = trace.get("checks", {}) or {}
    words = _words(q)
    reqs = list(q.requirements or ())
    outcomes = {o.requirement_id: o for o in (q.outcomes or ())}
    ids = [str(_g(r, "id")) for r in reqs]
    known = set(ids)
    children = {rid: [c for c, r in zip(ids, reqs) if rid in tuple(_g(r, "derived_from", ()) or ())] for rid in ids}
    per_req_ev = (q.evidence or {}).get("requirements", {}) or {}
    measured_ev = (q.evidence or {}).get("measured", {}) or {}
    out = []
    for rid, r in zip(ids, reqs):
        ver = _g(r, "verification")
        method = _g(ver, "method", "")
        check = _g(ver, "check")
        target = _g(ver, "of")
        crit = _plain(_g(ver, "criterion"))
        o = outcomes.get(rid)
        row = rows.get(rid, {})
        spec = checks.get(check) if row.get("check_known") else None
        kind = row.get("kind")
        wc = _g(o, "worst_case")
        ocrit = _g(o, "criterion") or crit or {}
        unit = _g(ocrit, "unit") or _g(spec, "unit") or ""
        limit = (f"{_g(ocrit, 'op')} {_num(_g(ocrit, 'value'))} {unit}".strip()
                 if _g(ocrit, "op") is not None else ("—" if method == "decomposition" else "informative"))
        value = _g(wc, "value")
        fig_keys = [k for k in figure_keys_for(check, target, kind) if k in figures_present]
        parents = list(_g(r, "derived_from", ()) or ())
        verdict = _g(o, "verdict") if o is not None else row.get("verdict", "none")
        out.append({
            "id": rid, "anchor": _anchor(rid), "title": str(_g(r, "title", "")),
            "text": str(_g(r, "text", "")), "source": str(_g(r, "source", "")),
            "rationale": str(_g(r, "rationale", "") or ""),
            "parents": [(p, _anchor(p), p in known) for p in parents],
            "children": [(c, _anchor(c)) for c in children[rid]],
            "method": method, "check": check, "target": target, "kind": kind,
            "definition": _g(spec, "definition", "") or "",
            "check_known": bool(row.get("check_known")),
            "fingerprint": str(_g(o, "fingerprint", "") or ""),
            "scope": _kv_text(_g(o, "scope") or _g(ver, "scope")),
            "options": _kv_text(_g(ver, "options") or {}),
            "verdict": verdict, "verdict_text": words.get(verdict, "—" if verdict == "none" else verdict.upper()),
            "value": (f"{_num(value)} {unit}".strip() if value is not None else "—"),
            "limit": limit,
            "margin": (f"{_num(_g(wc, 'margin'))} {unit}".strip() if _g(wc, "margin") is not None else "—"),
            "samples_evaluated": _g(o, "samples_evaluated", 0) if o is not None else 0,
            "samples_failed": _g(o, "samples_failed", 0) if o is not None else 0,
            "message": str(_g(o, "message", "") or ""), "error": _g(o, "error"),
            "duration": _num(_g(o, "duration_s"), 3) if o is not None else "—",
            "worst_rows": _worst_rows(wc),
            "certificate": _certificate_view(o, unit),
            "waiver": _waiver_view(_g(o, "waiver")),
            "figures": fig_keys,
            "has_scatter": rid in per_req_ev and rid not in measured_ev,   # measured: one value for the box
            "pytest_id": pytest_node_id(rid, q.inputs),
            "pytest_path": pytest_node_id(rid, q.inputs).rsplit("::", 1)[0],
            "is_root": not parents,
        })
    return out


def _scatter_svgs(q, plots) -> dict:
    per = (q.evidence or {}).get("requirements", {}) or {}
    outcomes = {o.requirement_id: o for o in (q.outcomes or ())}
    out = {}
    for rid, data in per.items():
        wc = _g(outcomes.get(rid), "worst_case")
        worst = None
        if wc is not None and _g(wc, "value") is not None:
            worst = dict(_g(wc, "sample") or {})
            if "flow_gain_in3_s_mA" in worst and "flow_gain" not in worst:
                worst["flow_gain"] = worst["flow_gain_in3_s_mA"]
            if "natural_frequency" in worst and "natural_frequency_hz" not in worst:
                worst["natural_frequency_hz"] = worst["natural_frequency"] / _TWO_PI
            worst["value"] = _g(wc, "value")
        try:
            out[rid] = Markup(plots.scatter_figure(rid, data, worst))
        except Exception as exc:  # a plot problem must not lose the report; say so where it belongs
            out[rid] = None
            out[f"{rid}:error"] = f"{type(exc).__name__}: {exc}"
    return out


def _measured_svgs(q) -> dict:
    """Fig. 5-style figures of the measured-data requirements (``reports.measured_plot``)."""
    from .measured_plot import measured_figure

    out = {}
    for rid, data in ((q.evidence or {}).get("measured", {}) or {}).items():
        try:
            out[rid] = Markup(measured_figure(rid, data))
        except Exception as exc:  # a plot problem must not lose the report; say so where it belongs
            out[rid] = None
            out[f"{rid}:error"] = f"{type(exc).__name__}: {exc}"
        out[f"{rid}:data"] = data
    return out


def _shared_figures(q, plots) -> tuple[dict, list]:
    ev = q.evidence or {}
    figs, problems = {}, []
    makers = {"bode": (("closed_loop", "frequency"), plots.bode_figure),
              "nichols": (("nichols",), plots.nichols_figure),
              "step": (("step",), plots.step_figure)}
    for key, (needs, fn) in makers.items():
        if all(n in ev for n in needs):
            try:
                figs[key] = Markup(fn(ev))
            except Exception as exc:
                problems.append(f"figure {key}: {type(exc).__name__}: {exc}")
    for key, fn in (("integrated_simulation", plots.integrated_figure), ("qft", plots.qft_figure)):
        if isinstance(ev.get(key), dict):
            try:
                s = fn(ev[key])
            except Exception as exc:
                problems.append(f"figure {key}: {type(exc).__name__}: {exc}")
                continue
            if s:
                figs[key] = Markup(s)
    return figs, problems


def _integrated_table(ev: dict) -> list:
    """Per-case replication errors of the integrated simulation, when it reports them."""
    rows = []
    for c in (ev.get("integrated_simulation") or {}).get("cases", []) or []:
        if isinstance(c, dict) and ("replication_peak_error_pct" in c or "replication_rms_error_pct" in c):
            rows.append((str(c.get("label", "")), _num(c.get("replication_peak_error_pct")),
                         _num(c.get("replication_rms_error_pct"))))
    return rows


def _traceability(q, views: list) -> dict:
    """The matrix rows (the views, indented by the record's depth) and the record's coverage."""
    trace = q.traceability or {}
    depth = {r["id"]: r.get("depth", 0) for r in trace.get("rows", ()) or ()}
    by_id = {v["id"]: v for v in views}
    cov = trace.get("coverage") or {}
    return {
        "present": bool(trace),
        "rows": [{"depth": depth.get(v["id"], 0), **v} for v in views],
        "orphans": [(c["name"], c.get("summary", "")) for c in cov.get("orphan_checks", ())],
        "unverified": [(by_id[u["id"]], u["reason"]) for u in cov.get("unverified", ()) if u["id"] in by_id],
        "decomposed": [by_id[d["id"]] for d in cov.get("decomposed", ()) if d["id"] in by_id],
        "verified": cov.get("verified"), "total": cov.get("requirements"),
        "legend": [(k, _g(v, "word", k.upper()), _g(v, "meaning", ""))
                   for k, v in (trace.get("verdicts") or {}).items()],
    }


def _consistency(q) -> list:
    rows = []
    for f in q.consistency or ():
        ev = _g(f, "evidence") or {}
        implied = _g(f, "implied")
        rows.append({
            "derived": str(_g(f, "derived", "")), "parent": str(_g(f, "parent", "")),
            # "encodes": the other requirement is a sibling the derived one stands for, not its parent
            "relation_text": "its parent" if _g(f, "relation") == "derived_from" else "a sibling it encodes",
            "implied": implied, "status": ("implies" if implied is True else
                                           "does not imply" if implied is False else "undetermined"),
            "system": str(_g(ev, "system", "") or ""), "metric": str(_g(ev, "metric", "") or ""),
            "value": _num(_g(ev, "value")), "unit": str(_g(ev, "unit", "") or ""),
            "note": " ".join(str(x) for x in (_g(f, "relation"), _g(f, "basis"), _g(f, "note") or _g(f, "message"))
                             if x),
        })
    return rows


def _counts(q) -> list:
    words = _words(q)
    counts = {k: 0 for k in VERDICTS}
    for o in q.outcomes or ():
        counts[o.verdict] = counts.get(o.verdict, 0) + 1
    return [(k, words.get(k, k.upper()), n) for k, n in counts.items()]


def _configuration(q) -> dict:
    conf = dict(q.configuration or {})
    run = {k: conf.pop(k, None) for k in _RUN_KEYS}
    cmd = run.pop("command_line")
    git = {k: conf.pop(k) for k in list(conf) if k.startswith("git_")}
    other = [(k, json.dumps(_plain(v), sort_keys=True, default=str)) for k, v in sorted(conf.items())]
    cmd_text = " ".join(str(c) for c in cmd) if isinstance(cmd, (list, tuple)) else (cmd or "—")
    return {"stamps": run, "command_line": cmd_text, "git": git, "other": other}


def _given(v) -> str:
    return "[" + ", ".join(_num(x, 6) for x in v) + "]" if isinstance(v, list) else str(v)


def _rig_view(q) -> dict:
    rig = q.rig
    params = []
    for p in q.provenance():
        params.append({"name": p["name"], "given": _given(p["given"]), "unit": p["unit"], "source": p["source"],
                       "overridden": p["overridden"], "file_value": _given(p.get("file_value")),
                       "file_source": p.get("file_source", "")})
    return {"name": str(_g(rig, "name", "")), "title": str(_g(rig, "title", "")),
            "description": str(_g(rig, "description", "")), "file": str(_g(rig, "file", "")),
            "sha256": str(_g(rig, "sha256", "")), "parameters": params,
            "overrides": [f"{k}={v}" for k, v in (_g(rig, "overrides", ()) or ())]}


def _inputs(q) -> list:
    versions = q.input_versions or {}
    return [(path, sha, _g(versions.get(path), "state", "unknown")) for path, sha in sorted((q.inputs or {}).items())]


def _context(q) -> dict:
    from . import plots

    figs, problems = _shared_figures(q, plots)
    views = _requirement_views(q, set(figs))
    number = {k: i + 1 for i, k in enumerate(k for k in FIGURES if k in figs)}
    used_by = {k: [v["id"] for v in views if k in v["figures"]] for k in figs}
    scatters = _scatter_svgs(q, plots)
    deviations = [v for v in views if v["waiver"]]
    ev = q.evidence or {}
    return {
        "q": q, "overall": q.overall, "overall_class": q.overall.replace(" ", "-"),
        "rig": _rig_view(q), "counts": _counts(q), "config_id": q.configuration_id or "—",
        "dirty": q.dirty, "baseline": baseline_view(q), "run_info": (RUN_INFO_START, RUN_INFO_END),
        "requirements": views, "figures": [(k, number[k], FIGURES[k][0], FIGURES[k][1], figs[k], used_by[k])
                                           for k in FIGURES if k in figs],
        "figure_number": number, "figure_title": {k: FIGURES[k][0] for k in FIGURES},
        "scatters": scatters, "measured": _measured_svgs(q), "trace": _traceability(q, views),
        "consistency": _consistency(q),
        "configuration": _configuration(q), "inputs": _inputs(q),
        "software": sorted((q.software or {}).items()), "deviations": deviations,
        "random_plan": ev.get("random_samples") or {}, "integrated_rows": _integrated_table(ev),
        "integrated_meta": {k: str(v) for k, v in (ev.get("integrated_simulation") or {}).items()
                            if k in ("figure", "variant", "command_g", "notes")},
        "evidence_notes": list(ev.get("notes") or []) + problems,
        "num": _num, "partition": _partition_svg(q),
    }


def _environment() -> Environment:
    env = Environment(loader=FileSystemLoader(str(_TEMPLATES)), autoescape=True, undefined=StrictUndefined,
                      trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    env.filters["anchor"] = _anchor
    return env


def render_html(q) -> str:
    """The report of ``q`` as one self-contained HTML document (see the module docstring)."""
    env = _environment()
    css = Markup((_TEMPLATES / "report.css").read_text(encoding="utf-8"))
    return env.get_template("report.html.j2").render(css=css, **_context(q))
