"""The qualification report: one self-contained HTML file (inline CSS and SVG, no network).

``render_html(record)`` turns a results.json document (the record, ``Qualification.to_json()``)
into HTML; ``dlsq qualify`` and ``dlsq report RESULTS`` both render through it, so a report
re-rendered from an archived results.json equals the run's own outside the run-information
block.  It decides nothing: verdicts, worst cases and margins come from the record, plot data
from its ``evidence``, the traceability matrix, coverage, check definitions and verdict words
from its ``traceability``, document control from its ``document``, the changes since a baseline
from its ``baseline``.  Nothing under ``reports/`` imports ``dlsq.verification``
(tests/test_identity.py and reports/ruff.toml check that).  Jinja2 autoescaping is on, so any
text from an input file (a requirement title, a waiver justification) is shown as text, never run.

Reproducible: the same record gives the same bytes, except the one run-information block
(``<div id="run-information">``: timestamps, evaluation date, command line, timings).
"""
from __future__ import annotations

import functools
import json
import math
from pathlib import Path

from jinja2 import Environment, FileSystemLoader, StrictUndefined
from markupsafe import Markup

from dlsq.forked import Forked

from .changes import baseline_view
from .record_view import (
    anchor,
    configuration_view,
    document_view,
    figure_keys_for,
    inputs_view,
    num,
    plain_text,
    pytest_node_id,
    requirement_views,
    rig_view,
    summary_view,
    tally_view,
    proof_view,
)

__all__ = ["render_html", "prepare", "as_record", "figure_keys_for", "pytest_node_id", "FIGURES", "figure_texts",
           "LEGACY_REFERENCES", "record_references", "RUN_INFO_START", "RUN_INFO_END", "css_string"]

_TEMPLATES = Path(__file__).resolve().parent / "templates"
_TWO_PI = 2.0 * math.pi

#: Shared evidence figures: key -> (title, caption), in the order they are numbered.  The rig's
#: source's numbers enter through the placeholders of :func:`figure_texts` (``{ref}``, ``{box}``,
#: ``{bounds}``, ``{template}``): a rig that declares no ``references`` cites none.
FIGURES = {
    "bode": ("Closed-loop Bode magnitude{ref}",
             "|T(jω)| in dB of the 8 extreme valve cases (vertices of the {box} box; colour and line style "
             "per vertex), the grey hatched envelope (min/max) over the seeded random samples, and the "
             "tracking bounds T_L (dashed) and T_U (solid){bounds}, with the bandwidth requirement's limit "
             "(dash-dot) at its -3 dB level (dotted) and the worst bandwidth (star). Bottom axis Hz, top axis "
             "rad/s. Panel (b), on its own scale so a small violation shows: how far |T| lies outside "
             "T_L..T_U (dB, positive outside), the tracking requirement's limit (dash-dot), the end of its "
             "judged band (dotted) and its recorded worst case (star)."),
    "nichols": ("Nichols chart of the loop L = G P{ref}",
                "Phase (deg) and magnitude (dB) of L(jω) for the 8 vertices and the nominal plant (thick), "
                "with the 2 dB M-circle (hatched): points inside have |L/(1+L)| > 2 dB. "
                "{template}+ marks the critical point (-180 deg, 0 dB). Thick "
                "segments: the gain-margin limit (L must cross -180 deg below it) and the phase-margin "
                "limit (L must cross 0 dB to the right of it), when those requirements are in the set."),
    "step": ("Force step responses{ref}",
             "Unit-step responses of T = F L/(1+L) (force normalised by the commanded force) of the 8 vertices, "
             "the envelope over the seeded random samples (grey hatched), and the step responses of T_L "
             "(dashed) and T_U (solid), with the overshoot limit (dash-dot) and the worst overshoot (dotted), "
             "the settling band (shaded) and the worst settling time (dotted)."),
    "integrated_simulation": ("Aircraft-integrated simulation{ref}",
                              "Time histories of the integrated pitch-axis simulation (as provided by "
                              "models.integrated.simulation_evidence), one row per signal; shaded: the n_z "
                              "settling band and (c) the peak replication-error tolerance around the "
                              "demanded moment, dash-dot: the settling-time limit. The RMS-error, spread "
                              "and travel-following limits are single numbers, not lines: their values "
                              "are in the requirement sections."),
    "qft": ("QFT templates and bounds{ref}",
            "Plant templates and bounds on the Nichols plane (as provided by models.qft.qft_evidence)."),
}


#: The references a record written before results.json's ``rig.references`` is rendered with (such
#: records come from the shipped rigs' era, whose captions always cited the paper), so an old
#: record renders as it did; tests/test_words.py keeps it equal to the shipped rigs' declaration.
LEGACY_REFERENCES = {
    "source": "Nam & Hong 2002",
    "figures": {"bode": "Fig. 7", "nichols": "Fig. 6", "step": "Fig. 8", "integrated_simulation": "Fig. 9",
                "qft": "Sec. 3.2"},
    "equations": {"uncertainty_box": "Eq. 7", "tracking_bounds": "Eq. 9", "templates": "Sec. 3.2"},
}


def record_references(rec: dict) -> dict | None:
    """The rig's references of a record (``rig.references``; None: the rig declares none), or
    :data:`LEGACY_REFERENCES` for a record written before that field."""
    rig = rec.get("rig") or {}
    return rig.get("references") if "references" in rig else LEGACY_REFERENCES


def figure_texts(references: dict | None) -> dict:
    """key -> (title, caption) of :data:`FIGURES` for a rig with these ``references`` (the
    record's ``rig.references``: its source's figure and equation numbers, models.references).
    Without them (a user's own rig) no figure or equation number of a publication is cited."""
    refs = references if isinstance(references, dict) else {}
    figs, eqs = refs.get("figures") or {}, refs.get("equations") or {}
    box, bounds, template = eqs.get("uncertainty_box"), eqs.get("tracking_bounds"), eqs.get("templates")
    fill = {"box": box or "uncertainty", "bounds": f" of {bounds}" if bounds else "",
            "template": (f"Open circles: the vertices at 904 rad/s, the template the paper reports as slightly "
                         f"penetrating the circle ({template}). " if template else
                         "Open circles: the vertices at the template frequency of the legend. ")}
    return {k: (title.format(ref=f" (paper {figs[k]})" if figs.get(k) else ""), caption.format(**fill))
            for k, (title, caption) in FIGURES.items()}


#: The run-information block (timestamps, timings, command line): the only part of the report that
#: differs between two runs of the same configuration.
RUN_INFO_START = '<div id="run-information">'
RUN_INFO_END = "</div><!-- run-information -->"


def _scatter_svgs(rec: dict, views: list, plots) -> dict:
    """rid -> the scatter figure's SVG (a str; None and "rid:error" if it failed), plain strings:
    :func:`_context` draws them in a forked child (``dlsq.forked``) and marks them safe."""
    per = (rec.get("evidence") or {}).get("requirements") or {}
    by_id = {v["id"]: v for v in views}
    out = {}
    for rid, data in per.items():
        wc = (by_id.get(rid) or {}).get("worst_case") or {}
        worst = None
        if wc.get("value") is not None:
            worst = dict(wc.get("sample") or {})
            if "flow_gain_in3_s_mA" in worst and "flow_gain" not in worst:
                worst["flow_gain"] = worst["flow_gain_in3_s_mA"]
            if "natural_frequency" in worst and "natural_frequency_hz" not in worst:
                worst["natural_frequency_hz"] = worst["natural_frequency"] / _TWO_PI
            worst["value"] = wc.get("value")
        try:
            out[rid] = str(plots.scatter_figure(rid, data, worst))
        except Exception as exc:  # a plot problem must not lose the report; say so where it belongs
            out[rid] = None
            out[f"{rid}:error"] = f"{type(exc).__name__}: {exc}"
    return out


def _measured_svgs(rec: dict) -> dict:
    """Fig. 5-style figures of the measured-data requirements (``reports.measured_plot``)."""
    from .measured_plot import measured_figure

    out = {}
    for rid, data in ((rec.get("evidence") or {}).get("measured") or {}).items():
        try:
            out[rid] = Markup(measured_figure(rid, data))
        except Exception as exc:  # a plot problem must not lose the report; say so where it belongs
            out[rid] = None
            out[f"{rid}:error"] = f"{type(exc).__name__}: {exc}"
        out[f"{rid}:data"] = data
    return out


def _limits(views: list) -> dict:
    """check name -> [{id, op, value, unit, options}] of the requirements: the limits the figures draw."""
    out: dict = {}
    for v in views:
        c = v["criterion"] or {}
        if v["check"]:
            out.setdefault(v["check"], []).append({"id": v["id"], "op": c.get("op"), "value": c.get("value"),
                                                   "unit": c.get("unit") or "", "options": v["options_raw"],
                                                   "worst": v["worst_case"] or {}})
    return out


def _shared_figures(ev: dict, limits: dict, plots, wanted, refs: dict | None = None) -> tuple[dict, list]:
    """The shared figures in ``wanted`` (the keys the set's requirements use) that the evidence
    holds data for; ``refs``: the record's ``rig.references``."""
    figs, problems = {}, []
    makers = {"bode": (("closed_loop", "frequency"), lambda e, lim: plots.bode_figure(e, lim, refs)),
              "nichols": (("nichols",), lambda e, lim: plots.nichols_figure(e, lim, refs)),
              "step": (("step",), plots.step_figure)}
    for key, (needs, fn) in makers.items():
        if key in wanted and all(n in ev for n in needs):
            try:
                figs[key] = Markup(fn(ev, limits))
            except Exception as exc:
                problems.append(f"figure {key}: {type(exc).__name__}: {exc}")
    from . import system_plots

    for key, fn in (("integrated_simulation", lambda d: system_plots.integrated_figure(d, limits)),
                    ("qft", system_plots.qft_figure)):
        if key in wanted and isinstance(ev.get(key), dict):
            try:
                s = fn(ev[key])
            except Exception as exc:
                problems.append(f"figure {key}: {type(exc).__name__}: {exc}")
                continue
            if s:
                figs[key] = Markup(s)
    return figs, problems


def _partition_svg(views: list):
    """(requirement id, SVG) of the certified requirement with the most partition cells, or None."""
    best = max((v for v in views if v["certified"] and v["partition"]), key=lambda v: len(v["partition"]),
               default=None)
    if best is None:
        return None
    from .certificate_plot import partition_figure

    try:
        worst = best["certificate_raw"].get("worst_sample")
        return best["id"], Markup(partition_figure(best["id"], best["partition"], worst))
    except Exception as exc:  # a plot problem must not lose the report
        return best["id"], Markup(f'<p class="warning">Partition not drawn: {type(exc).__name__}</p>')


def _integrated_table(ev: dict) -> list:
    """Per-case replication errors of the integrated simulation, when it reports them."""
    rows = []
    for c in (ev.get("integrated_simulation") or {}).get("cases", []) or []:
        if isinstance(c, dict) and ("replication_peak_error_pct" in c or "replication_rms_error_pct" in c):
            label = str(c.get("label", "")) + (" (coupled loop unstable: no value)" if c.get("stable") is False else "")
            rows.append((label, num(c.get("replication_peak_error_pct")), num(c.get("replication_rms_error_pct"))))
    return rows


def _traceability(rec: dict, views: list) -> dict:
    """The matrix rows (the views, indented by the record's depth) and the record's coverage."""
    trace = rec.get("traceability") or {}
    depth = {r["id"]: r.get("depth", 0) for r in trace.get("rows") or ()}
    by_id = {v["id"]: v for v in views}
    cov = trace.get("coverage") or {}
    return {
        "present": bool(trace),
        "rows": [{"depth": depth.get(v["id"], 0), **v} for v in views],
        "orphans": [(c["name"], c.get("summary", "")) for c in cov.get("orphan_checks", ())],
        "unverified": [(by_id[u["id"]], u["reason"]) for u in cov.get("unverified", ()) if u["id"] in by_id],
        "decomposed": [by_id[d["id"]] for d in cov.get("decomposed", ()) if d["id"] in by_id],
        "verified": cov.get("verified"), "total": cov.get("requirements"),
        "legend": [(k, (v or {}).get("word", k.upper()), (v or {}).get("meaning", ""))
                   for k, v in (trace.get("verdicts") or {}).items()],
    }


def _consistency(rec: dict) -> list:
    rows = []
    for f in rec.get("consistency") or ():
        ev = f.get("evidence") or {}
        implied = f.get("implied")
        rows.append({
            "derived": str(f.get("derived") or ""), "parent": str(f.get("parent") or ""),
            # "encodes": the other requirement is a sibling the derived one stands for, not its parent
            "relation_text": "its parent" if f.get("relation") == "derived_from" else "a sibling it encodes",
            "implied": implied, "status": ("implies" if implied is True else
                                           "does not imply" if implied is False else "undetermined"),
            "system": str(ev.get("system") or ""), "metric": str(ev.get("metric") or ""),
            "value": num(ev.get("value")), "unit": str(ev.get("unit") or ""),
            "note": " ".join(str(x) for x in (f.get("relation"), f.get("basis"), f.get("note") or f.get("message"))
                             if x),
        })
    return rows


def as_record(record) -> dict:
    """The results.json document of ``record``: a dict as read from results.json, or an object
    with ``to_json()`` (a ``Qualification``), serialised and read back exactly as the file is."""
    if isinstance(record, dict):
        return record
    return json.loads(json.dumps(record.to_json(), allow_nan=False))


def _context(rec: dict, rendered_from: str | None) -> dict:
    from . import plots

    ev = rec.get("evidence") or {}
    views = requirement_views(rec, set(FIGURES))
    # a shared figure is drawn only when a requirement of the set uses it (its check's declaration)
    wanted = {k for v in views for k in v["figures"]}
    refs = record_references(rec)
    texts = figure_texts(refs)
    # the per-requirement figures drawn by a forked child while this process draws the shared ones
    scatter_job = Forked(lambda: _scatter_svgs(rec, views, plots))
    try:
        figs, problems = _shared_figures(ev, _limits(views), plots, wanted, refs)
    except BaseException:
        scatter_job.cancel()
        raise
    scatters = {k: (Markup(v) if isinstance(v, str) and not k.endswith(":error") else v)
                for k, v in scatter_job.result().items()}
    for v in views:
        v["figures"] = [k for k in v["figures"] if k in figs]
    number = {k: i + 1 for i, k in enumerate(k for k in FIGURES if k in figs)}
    used_by = {k: [v["id"] for v in views if k in v["figures"]] for k in figs}
    overall = str(rec.get("overall") or "—")
    doc = document_view(rec)
    return {
        "overall": overall, "overall_class": overall.replace(" ", "-"),
        "rig": rig_view(rec), "tally": tally_view(rec), "config_id": rec.get("configuration_id") or "—",
        "proof": proof_view(rec),
        "dirty": bool(rec.get("dirty", True)), "baseline": baseline_view(rec.get("baseline")),
        "run_info": (RUN_INFO_START, RUN_INFO_END), "rendered_from": rendered_from,
        "requirements": views, "figures": [(k, number[k], texts[k][0], texts[k][1], figs[k], used_by[k])
                                           for k in FIGURES if k in figs],
        "figure_number": number, "figure_title": {k: texts[k][0] for k in FIGURES},
        "references_source": str((refs or {}).get("source") or "") if isinstance(refs, dict) else "",
        "scatters": scatters, "measured": _measured_svgs(rec),
        "trace": _traceability(rec, views), "consistency": _consistency(rec),
        "configuration": configuration_view(rec), "inputs": inputs_view(rec),
        "software": [(k, plain_text(v) if v is not None else "not installed")
                     for k, v in sorted((rec.get("software") or {}).items())],
        "deviations": [v for v in views if v["waiver"]],
        "random_plan": ev.get("random_samples") or {}, "integrated_rows": _integrated_table(ev),
        "integrated_meta": {k: str(v) for k, v in (ev.get("integrated_simulation") or {}).items()
                            if k in ("figure", "variant", "command_g", "notes")},
        "evidence_notes": list(ev.get("notes") or []) + problems,
        "num": num, "partition": _partition_svg(views), "document": doc,
        "page_label": css_string(f"{doc['number']} rev. {doc['revision']}" if doc else "UNCONTROLLED COPY"),
        "summary": summary_view(rec, views),
    }


def css_string(text: str) -> Markup:
    """``text`` as a quoted CSS string (every character but letters, digits, space and ``-._``
    escaped): safe inside the page's ``<style>`` element."""
    out = "".join(ch if ch.isascii() and (ch.isalnum() or ch in " -._") else f"\\{ord(ch):x} " for ch in str(text))
    return Markup(f'"{out}"')


@functools.lru_cache(maxsize=1)
def _environment() -> Environment:
    """The one Jinja environment (its compiled templates are kept for the next report)."""
    env = Environment(loader=FileSystemLoader(str(_TEMPLATES)), autoescape=True, undefined=StrictUndefined,
                      trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    env.filters["anchor"] = anchor
    return env


def prepare() -> None:
    """Compile the report's template now (e.g. while a qualification's workers compute), so that
    :func:`render_html` finds it compiled."""
    _environment().get_template("report.html.j2")


def render_html(record, *, rendered_from: str | None = None) -> str:
    """The report of ``record`` (a results.json document, or a ``Qualification``: see
    :func:`as_record`) as one self-contained HTML document (see the module docstring).

    ``rendered_from``: said in the run-information block when the report is re-rendered from an
    archived record (``dlsq report``); None for the report written by the run itself."""
    rec = as_record(record)
    env = _environment()
    css = Markup((_TEMPLATES / "report.css").read_text(encoding="utf-8"))
    return env.get_template("report.html.j2").render(css=css, **_context(rec, rendered_from))
