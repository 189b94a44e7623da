"""sweep.html: one self-contained page for a rig-variant sweep (inline CSS and SVG, no network).

Drawn from the sweep.json document (:func:`dlsq.verification.sweep.output.sweep_document`); it
computes nothing that decides a verdict.  Sections:

1. the run: executor, grid, fixed overrides, rig, requirements, samples/seed, software;
2. a table, one row per variant: its grid values, overall verdict, configuration identity and, per
   requirement, verdict and margin (signed distance to the limit in the criterion's unit, >= 0 passes);
3. per swept parameter, a figure with one panel per requirement: its margin against the parameter
   (one line per combination of the other axes), the zero-margin line dashed;
4. for a 2-D grid, the pass/fail map of the overall verdict (first axis down, second across), each
   cell naming the failing requirements.
"""
from __future__ import annotations

import html
import math

import numpy as np

from .svg_axes import Figure
from .svg_draw import TAB10

__all__ = ["render_sweep_html"]

_CSS = """
body { font-family: system-ui, "DejaVu Sans", Arial, sans-serif; color: #111; margin: 0 auto; max-width: 1200px;
       padding: 1rem 1.5rem 3rem; line-height: 1.4; font-size: 15px; }
h2 { border-bottom: 2px solid #111; padding-bottom: 0.2rem; margin-top: 2rem; }
table { border-collapse: collapse; margin: 0.4rem 0 0.8rem; }
table.grid th, table.grid td { border: 1px solid #bbb; padding: 0.2rem 0.4rem; vertical-align: top; text-align: left; }
table.grid thead th { background: #f0f0f0; }
table.kv th { text-align: left; padding: 0.1rem 1rem 0.1rem 0; white-space: nowrap; }
td.num { text-align: right; white-space: nowrap; font-variant-numeric: tabular-nums; }
code { font-family: "DejaVu Sans Mono", Menlo, Consolas, monospace; font-size: 0.88em; word-break: break-all; }
.muted { color: #555; font-size: 0.9em; }
.v { display: inline-block; min-width: 3.6em; text-align: center; font-weight: 700; font-size: 0.8em;
     padding: 0 0.35em; border-radius: 3px; }
.v-pass, .v-qualified { background: #e3f4e3; border: 1px solid #2e7d32; }
.v-fail, .v-not-qualified { background: #fbe0e0; border: 3px double #b71c1c; }
.v-waived, .v-qualified-with-deviations { background: #fff3cd; border: 2px dashed #8a6d00; }
.v-error { background: #eee0f5; border: 2px dotted #5e2a84; }
td.map-qualified { background: #e3f4e3; } td.map-not-qualified { background: #fbe0e0; }
td.map-error { background: #eee0f5; } td.map-qualified-with-deviations { background: #fff3cd; }
svg.plot { max-width: 100%; height: auto; }
/* print: landscape A4 or US letter, page numbers; the variant table fits the page width (fixed
   layout, cells wrap) instead of losing columns at the edge */
@page { size: landscape; margin: 10mm;
        @bottom-right { content: "page " counter(page) " of " counter(pages); font-size: 8pt; color: #444; } }
@media print {
  body { max-width: none; font-size: 7pt; line-height: 1.2; padding: 0; }
  h2 { font-size: 11pt; break-after: avoid; }
  table.grid { width: 100%; table-layout: fixed; }
  table.grid th, table.grid td { padding: 0.1rem 0.15rem; overflow-wrap: anywhere; }
  td.num { white-space: normal; }
  .v { min-width: 0; font-size: 6.2pt; padding: 0 0.15em; }
  code { font-size: 6.4pt; }
  figure { break-inside: avoid; margin: 0.3rem 0; }
  tr { break-inside: avoid; }
}
"""


def _e(x) -> str:
    return html.escape("" if x is None else str(x))


def _cls(verdict: str) -> str:
    return "v-" + str(verdict).replace(" ", "-")


def _badge(verdict: str) -> str:
    return f'<span class="v {_cls(verdict)}">{_e(verdict)}</span>'


def _g(x, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{float(x):.{digits}g}"


def _req_ids(doc) -> list[str]:
    ids: list[str] = []
    for v in doc["variants"]:
        for rid in v["requirements"]:
            if rid not in ids:
                ids.append(rid)
    return ids


def _run_table(doc) -> str:
    ex = doc["executor"]
    rows = [("executor", ", ".join(f"{k}: {v}" for k, v in ex.items() if v is not None)),
            ("grid", "; ".join(f"{g['key']} = {', '.join(str(v) for v in g['values'])}" for g in doc["grid"])),
            ("fixed --set", ", ".join(doc["fixed_set"]) or "—"),
            ("rig", doc["rig"]), ("requirements", doc["requirements"]),
            ("samples / seed", f"{doc['samples'] if doc['samples'] is not None else 'as in each scope'} / "
                               f"{doc['seed'] if doc['seed'] is not None else 'as in each scope'}"),
            ("waivers", ", ".join(doc["waivers"]) or "—"),
            ("started / finished", f"{doc['started_at']} / {doc['finished_at']} ({doc['duration_s']:.1f} s)"),
            ("software", ", ".join(f"{k} {v}" for k, v in doc["software"].items()))]
    body = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in rows)
    return f'<table class="kv">{body}</table>'


def _variant_table(doc, ids) -> str:
    keys = [g["key"] for g in doc["grid"]]
    head = "".join(f"<th>{_e(k)}</th>" for k in keys) + "<th>overall</th>" + \
        "".join(f"<th>{_e(r)}<br><span class='muted'>margin</span></th>" for r in ids) + "<th>configuration</th>"
    rows = []
    for v in doc["variants"]:
        cells = "".join(f'<td class="num">{_e(v["set_text"].get(k))}</td>' for k in keys)
        cells += f"<td>{_badge(v['overall'])}</td>"
        for rid in ids:
            r = v["requirements"].get(rid)
            if r is None:
                cells += "<td>—</td>"
                continue
            unit = f" {r['unit']}" if r.get("unit") and r.get("margin") is not None else ""
            cells += f'<td class="num">{_badge(r["verdict"])}<br>{_g(r.get("margin"))}{_e(unit)}</td>'
        ident = v["configuration_id"] or ""
        err = f"<br><span class='muted'>{_e(v['error'])}</span>" if v.get("error") else ""
        cells += f'<td><code title="{_e(ident)}">{_e(ident[:12])}</code>{err}</td>'
        rows.append(f"<tr>{cells}</tr>")
    return f'<table class="grid"><thead><tr>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table>'


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _margin_figure(doc, axis_i: int, ids) -> str:
    """One panel per requirement with a criterion: margin vs the axis' values."""
    grid = doc["grid"]
    axis = grid[axis_i]
    ids = [r for r in ids if any(v["requirements"].get(r, {}).get("criterion", {}).get("op")
                                 for v in doc["variants"])]
    if not ids:
        return ""
    ncols = min(4, len(ids))
    nrows = math.ceil(len(ids) / ncols)
    fig = Figure(2.9 * ncols, 2.3 * nrows, f"sweep-margin-{axis_i}")
    axes = fig.subplots(nrows, ncols, left=0.08, right=0.98, bottom=0.14 / nrows + 0.06, top=0.92, wspace=0.38,
                        hspace=0.62)
    numeric = _numeric(axis["values"])
    xs = list(axis["values"]) if numeric else list(range(len(axis["values"])))
    others = [g["key"] for j, g in enumerate(grid) if j != axis_i]
    lines: dict = {}
    for v in doc["variants"]:
        lines.setdefault(tuple(v["set_text"].get(k) for k in others), []).append(v)
    for ax, rid in zip(axes, ids):
        for n, (label, vs) in enumerate(lines.items()):
            by_x = {str(v["set_text"].get(axis["key"])): v for v in vs}
            ys = []
            for t in (str(t) for t in _texts(doc, axis_i)):
                r = by_x.get(t, {}).get("requirements", {}).get(rid) if t in by_x else None
                m = None if r is None else r.get("margin")
                ys.append(np.nan if m is None else float(m))
            name = ", ".join(f"{k.split('.')[-1]}={t}" for k, t in zip(others, label)) or None
            ax.plot(xs, ys, color=TAB10[n % len(TAB10)], lw=1.5, marker="o", ms=3, label=name)
        ax.axhline(0.0, color="#b71c1c", dash="--", lw=0.9)
        unit = next((v["requirements"][rid].get("unit") for v in doc["variants"] if rid in v["requirements"]), "")
        ax.set_title(rid, fontsize=8.5)
        ax.set_ylabel(f"margin [{unit}]" if unit else "margin", fontsize=7.5)
        ax.tick_size = 7.0
        if numeric and min(xs) > 0 and max(xs) / min(xs) >= 8:
            ax.set_xscale("log")
            ax.minor = False
        ax.set_xticks(xs, [str(t) for t in _texts(doc, axis_i)] if numeric else [str(t) for t in axis["values"]])
        ax.set_xlabel(axis["key"].split(".")[-1], fontsize=7.5)
        if others and len(lines) <= 6 and ax is axes[0]:
            ax.legend(fontsize=6)
    for ax in axes[len(ids):]:
        fig.axes.remove(ax)
    return fig.svg()


def _texts(doc, axis_i: int) -> list[str]:
    key = doc["grid"][axis_i]["key"]
    out: list[str] = []
    for v in doc["variants"]:
        t = v["set_text"].get(key)
        if t not in out:
            out.append(t)
    return out


def _pass_fail_map(doc) -> str:
    a, b = doc["grid"][0]["key"], doc["grid"][1]["key"]
    ta, tb = _texts(doc, 0), _texts(doc, 1)
    cell = {(v["set_text"][a], v["set_text"][b]): v for v in doc["variants"]}
    head = f"<th>{_e(a)} \\ {_e(b)}</th>" + "".join(f'<th class="num">{_e(t)}</th>' for t in tb)
    rows = []
    for x in ta:
        tds = []
        for y in tb:
            v = cell.get((x, y))
            if v is None:
                tds.append("<td>—</td>")
                continue
            bad = [rid for rid, r in v["requirements"].items() if r["verdict"] in ("fail", "error")]
            what = ", ".join(bad) if bad else ("error: " + (v["error"] or "") if v["error"] else "all pass")
            tds.append(f'<td class="map-{v["overall"].replace(" ", "-")}">{_badge(v["overall"])}'
                       f'<br><span class="muted">{_e(what)}</span></td>')
        rows.append(f'<tr><th class="num">{_e(x)}</th>{"".join(tds)}</tr>')
    return f'<table class="grid"><thead><tr>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table>'


def render_sweep_html(doc: dict) -> str:
    """The sweep page as one HTML string (no external resource, no script)."""
    ids = _req_ids(doc)
    name = doc.get("rig_name") or doc["rig"]
    parts = [f"<h1>Rig-variant sweep: {_e(name)}</h1>",
             f"<p>{_badge('qualified' if doc['exit_code'] == 0 else 'not qualified')} "
             f"{_e(doc['overall'])}; {len(doc['variants'])} variants "
             f"({', '.join(f'{n} {k}' for k, n in doc['counts'].items())}).</p>",
             "<h2>Run</h2>", _run_table(doc),
             "<h2>Variants</h2>",
             "<p class='muted'>Margin: signed distance of the worst case to the requirement's limit, in the "
             "criterion's unit; a negative margin fails.</p>",
             _variant_table(doc, ids)]
    figures = [(i, _margin_figure(doc, i, ids)) for i in range(len(doc["grid"]))]
    if any(f for _, f in figures):
        parts.append("<h2>Margins against the swept parameters</h2>")
        for i, f in figures:
            if f:
                parts.append(f"<h3>{_e(doc['grid'][i]['key'])}</h3><figure>{f}</figure>")
    if len(doc["grid"]) == 2:
        parts += ["<h2>Pass/fail map</h2>", _pass_fail_map(doc)]
    body = "\n".join(parts)
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>dlsq sweep: {_e(name)}</title><style>{_CSS}</style></head>"
            f"<body>\n{body}\n</body></html>\n")
