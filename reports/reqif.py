"""The requirement set with verdicts and trace links as ReqIF 1.2 (``dlsq export --reqif FILE``).

ReqIF (OMG ReqIF 1.2, namespace ``http://www.omg.org/spec/ReqIF/20110401/reqif.xsd``) is the
exchange format requirement tools import (DOORS, Polarion, StrictDoc).  Written from the record
(results.json) alone with the standard library; ``tests/test_reqif.py`` parses the file back
with the ``reqif`` package and validates it against the schema that package ships.

Content: one SPEC-OBJECT per requirement (type "dlsq requirement") with string attributes
``ReqIF.ForeignID`` (the requirement ID), ``ReqIF.Name`` (title), ``ReqIF.Text`` (the "shall"
text), source, rationale, method (with certified / sampled), check, criterion, verdict (the word
the console and the report show: PASS, INFO, FAIL, WAIVED, ERROR), worst value, margin, fingerprint
and configuration ID; the header's COMMENT gives the overall verdict and the record's tally; one
SPEC-RELATION "derived from" per trace link
(source: the derived requirement, target: its parent); one SPECIFICATION holding the hierarchy
(each requirement under its first parent).  Deterministic: LAST-CHANGE and CREATION-TIME are the
run's finish time from the record, identifiers are derived from the requirement IDs.
"""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET

from .record_view import method_text, num

__all__ = ["reqif_document", "REQIF_NS", "ATTRIBUTES"]

REQIF_NS = "http://www.omg.org/spec/ReqIF/20110401/reqif.xsd"
#: (identifier, long name) of the requirement attributes, in order
ATTRIBUTES = (
    ("attr-foreign-id", "ReqIF.ForeignID"), ("attr-name", "ReqIF.Name"), ("attr-text", "ReqIF.Text"),
    ("attr-source", "Source"), ("attr-rationale", "Rationale"), ("attr-method", "Verification method"),
    ("attr-check", "Check"), ("attr-criterion", "Criterion"), ("attr-verdict", "Verdict"),
    ("attr-worst", "Worst value"), ("attr-margin", "Margin"), ("attr-fingerprint", "Fingerprint"),
    ("attr-configuration", "Configuration ID"),
)


def _ident(prefix: str, rid: str) -> str:
    """An xsd:ID (an NCName) from a requirement ID."""
    return f"{prefix}-" + re.sub(r"[^A-Za-z0-9_.-]", "_", str(rid))


def _el(parent, tag: str, text: str | None = None, **attrs):
    e = ET.SubElement(parent, tag, {k.replace("_", "-"): v for k, v in attrs.items()})
    if text is not None:
        e.text = text
    return e


def _ref(parent, wrapper: str, tag: str, target: str):
    _el(_el(parent, wrapper), tag, target)


def _timestamp(record: dict) -> str:
    conf = record.get("configuration") or {}
    stamp = conf.get("finished_at") or conf.get("started_at") or "1970-01-01T00:00:00Z"
    return str(stamp)


def _values(rec: dict, e: dict, method: str) -> dict:
    crit = e.get("criterion") or {}
    unit = crit.get("unit") or ""
    wc = e.get("worst_case") or {}
    check = e.get("check") if method != "decomposition" else "decomposition (worst verdict of its children)"
    return {
        "attr-foreign-id": e["id"], "attr-name": e.get("title") or "", "attr-text": e.get("text") or "",
        "attr-source": e.get("source") or "", "attr-rationale": e.get("rationale") or "",
        "attr-method": method_text(e, method), "attr-check": f"{check} of {e.get('of')}" if e.get("of") else
        str(check or ""),
        "attr-criterion": (f"{crit.get('op')} {num(crit.get('value'), 12)} {unit}".strip()
                           if crit.get("op") is not None else "informative"),
        "attr-verdict": str(e.get("word") or (e.get("verdict") or "").upper()),
        "attr-worst": f"{num(wc.get('value'), 12)} {unit}".strip() if wc.get("value") is not None else "",
        "attr-margin": f"{num(wc.get('margin'), 12)} {unit}".strip() if wc.get("margin") is not None else "",
        "attr-fingerprint": e.get("fingerprint") or "",
        "attr-configuration": str(rec.get("configuration_id") or ""),
    }


def reqif_document(record: dict) -> str:
    """The ReqIF XML text of the record's requirement set (see the module docstring)."""
    ET.register_namespace("", REQIF_NS)
    stamp = _timestamp(record)
    entries = list(record.get("requirements") or ())
    rows = {r["id"]: r for r in (record.get("traceability") or {}).get("rows") or ()}
    root = ET.Element(f"{{{REQIF_NS}}}REQ-IF")
    ns = f"{{{REQIF_NS}}}"

    def el(parent, tag, text=None, **attrs):
        return _el(parent, ns + tag, text, **attrs)

    def ref(parent, wrapper, tag, target):
        _ref(parent, ns + wrapper, ns + tag, target)

    rs = record.get("requirement_set") or {}
    doc = record.get("document") or {}
    title = doc.get("title") or rs.get("name") or "dlsq requirement set"
    header = el(el(root, "THE-HEADER"), "REQ-IF-HEADER", IDENTIFIER="header")
    tally = (record.get("tally") or {}).get("text")
    el(header, "COMMENT", f"dlsq qualification record, configuration ID {record.get('configuration_id') or '-'}; "
       f"overall: {record.get('overall') or '-'}" + (f"; tally: {tally}" if tally else ""))
    el(header, "CREATION-TIME", stamp)
    el(header, "REQ-IF-TOOL-ID", "dlsq")
    el(header, "REQ-IF-VERSION", "1.0")
    el(header, "SOURCE-TOOL-ID", f"dlsq {(record.get('software') or {}).get('dlsq', '')}".strip())
    el(header, "TITLE", str(title))

    content = el(el(root, "CORE-CONTENT"), "REQ-IF-CONTENT")
    types = el(content, "DATATYPES")
    el(types, "DATATYPE-DEFINITION-STRING", IDENTIFIER="dt-string", LAST_CHANGE=stamp, LONG_NAME="text",
       MAX_LENGTH="1000000")
    spec_types = el(content, "SPEC-TYPES")
    ot = el(spec_types, "SPEC-OBJECT-TYPE", IDENTIFIER="type-requirement", LAST_CHANGE=stamp,
            LONG_NAME="dlsq requirement")
    atts = el(ot, "SPEC-ATTRIBUTES")
    for ident, name in ATTRIBUTES:
        d = el(atts, "ATTRIBUTE-DEFINITION-STRING", IDENTIFIER=ident, LAST_CHANGE=stamp, LONG_NAME=name)
        ref(d, "TYPE", "DATATYPE-DEFINITION-STRING-REF", "dt-string")
    el(spec_types, "SPEC-RELATION-TYPE", IDENTIFIER="type-derived-from", LAST_CHANGE=stamp, LONG_NAME="derived from")
    el(spec_types, "SPECIFICATION-TYPE", IDENTIFIER="type-specification", LAST_CHANGE=stamp,
       LONG_NAME="requirement set")

    objects = el(content, "SPEC-OBJECTS")
    parents: dict[str, list[str]] = {}
    for e in entries:
        rid = e["id"]
        row = rows.get(rid) or {}
        method = row.get("method") or e.get("method") or ""
        so = el(objects, "SPEC-OBJECT", IDENTIFIER=_ident("req", rid), LAST_CHANGE=stamp, LONG_NAME=rid)
        vals = el(so, "VALUES")
        for ident, value in _values(record, e, method).items():
            v = el(vals, "ATTRIBUTE-VALUE-STRING", THE_VALUE=str(value))
            ref(v, "DEFINITION", "ATTRIBUTE-DEFINITION-STRING-REF", ident)
        ref(so, "TYPE", "SPEC-OBJECT-TYPE-REF", "type-requirement")
        parents[rid] = [str(p) for p in e.get("derived_from") or ()]
    known = set(parents)
    relations = el(content, "SPEC-RELATIONS")
    for rid, ps in parents.items():
        for p in ps:
            if p not in known:
                continue
            r = el(relations, "SPEC-RELATION", IDENTIFIER=_ident("rel", f"{rid}--{p}"), LAST_CHANGE=stamp)
            ref(r, "SOURCE", "SPEC-OBJECT-REF", _ident("req", rid))
            ref(r, "TARGET", "SPEC-OBJECT-REF", _ident("req", p))
            ref(r, "TYPE", "SPEC-RELATION-TYPE-REF", "type-derived-from")
    specs = el(content, "SPECIFICATIONS")
    spec = el(specs, "SPECIFICATION", IDENTIFIER="spec-requirements", LAST_CHANGE=stamp, LONG_NAME=str(title))
    ref(spec, "TYPE", "SPECIFICATION-TYPE-REF", "type-specification")
    children: dict[str, list[str]] = {rid: [] for rid in parents}
    roots = []
    for rid, ps in parents.items():
        first = next((p for p in ps if p in known and p != rid), None)
        (children[first] if first is not None else roots).append(rid)
    placed: set = set()

    def place(parent_el, rid):
        if rid in placed:              # a cycle in the links cannot nest forever
            return
        placed.add(rid)
        h = el(parent_el, "SPEC-HIERARCHY", IDENTIFIER=_ident("h", rid), LAST_CHANGE=stamp)
        ref(h, "OBJECT", "SPEC-OBJECT-REF", _ident("req", rid))
        if children[rid]:
            kids = el(h, "CHILDREN")
            for c in children[rid]:
                place(kids, c)

    top = el(spec, "CHILDREN")
    for rid in roots + [r for r in parents if r not in roots]:
        place(top, rid)
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
