"""junit.xml: one ``<testcase>`` per requirement, so CI dashboards show the qualification.

The suite's ``<properties>`` carry the ``configuration_id`` (verification.identity), whether the
run is ``dirty`` (an input not tracked-clean), the rig, overall verdict, the ``tally`` (the words
the console and the report show, ``summary.tally_counts``), git commit, seed and samples.  Each test
case carries ``<properties>`` ``id``, ``value`` (worst value), ``limit``, ``op``, ``unit``,
``margin``, ``verdict``, ``word`` (the shown word: INFO for a passing informative requirement) and
``worst_sample``; the suite's ``tests``/``failures``/``errors`` count test cases, as JUnit does;
a ``fail`` is a ``<failure>`` and an ``error`` an ``<error>`` whose message is the outcome's
one-line message.  A ``waived`` requirement is not a failure (the contract: exit code 0) and says
so in its properties and ``<system-out>``.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

from .summary import outcome_word

__all__ = ["junit_xml"]


def _text(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, dict):
        return ", ".join(f"{k}={_text(x)}" for k, x in v.items())
    return str(v)


def _properties(parent, props: dict) -> None:
    el = ET.SubElement(parent, "properties")
    for k, v in props.items():
        ET.SubElement(el, "property", name=k, value=_text(v))


def _set_properties(block: dict) -> dict:
    """The requirement set qualified (verification.requirement_set): name, count, fingerprint, the
    rig's declared set, partial / synthetic and the words of the overall line."""
    from dlsq.verification.requirements.requirement_set import qualifiers

    d = block.get("declared") or {}
    return {"requirement_set": block.get("name"), "requirement_set_count": block.get("count"),
            "requirement_set_fingerprint": block.get("fingerprint"),
            "declared_requirement_set": d.get("source") if d else "none declared by the rig",
            "declared_requirement_count": d.get("count"),
            "partial": "yes" if block.get("partial") else "no",
            "synthetic": "yes" if block.get("synthetic") else "no",
            "overall_qualifiers": "; ".join(qualifiers(block))}


def junit_xml(qualification) -> str:
    """The JUnit XML document (str) of a :class:`verification.record.Qualification`."""
    q = qualification
    counts = q.counts()
    total_time = sum(o.duration_s for o in q.outcomes)
    rig_name = getattr(q.rig, "name", "") or ""
    root = ET.Element("testsuites", name="dlsq", tests=str(len(q.outcomes)), failures=str(counts["fail"]),
                      errors=str(counts["error"]), time=f"{total_time:.3f}")
    suite = ET.SubElement(root, "testsuite", name=f"dlsq qualification of {rig_name}",
                          tests=str(len(q.outcomes)), failures=str(counts["fail"]), errors=str(counts["error"]),
                          skipped="0", time=f"{total_time:.3f}",
                          timestamp=str(q.configuration.get("started_at", "")))
    _properties(suite, {"configuration_id": q.configuration_id, "dirty": "yes" if q.dirty else "no",
                        "rig": rig_name, "overall": q.overall, "tally": q.tally()["text"],
                        "git_commit": q.configuration.get("git_commit"),
                        "seed": q.configuration.get("seed"), "samples": q.configuration.get("samples"),
                        **_set_properties(getattr(q, "requirement_set", None) or {})})
    for o in q.outcomes:
        family = "-".join(o.requirement_id.split("-")[:2])
        case = ET.SubElement(suite, "testcase", classname=f"requirements.{family}",
                             name=f"{o.requirement_id} {o.title}", time=f"{o.duration_s:.3f}")
        wc = o.worst_case
        props = {
            "id": o.requirement_id,
            "verdict": o.verdict,
            "word": outcome_word(o),
            "check": o.check,
            "value": None if wc is None else wc.value,
            "limit": o.criterion.get("value"),
            "op": o.criterion.get("op"),
            "unit": o.criterion.get("unit"),
            "margin": None if wc is None else wc.margin,
            "worst_sample": None if wc is None else wc.sample,
            "samples_evaluated": o.samples_evaluated,
            "samples_failed": o.samples_failed,
            "fingerprint": o.fingerprint,
            "configuration_id": q.configuration_id,
        }
        if o.waiver is not None:
            props["waiver_status"] = o.waiver.get("status")
        _properties(case, props)
        if o.verdict == "fail":
            f = ET.SubElement(case, "failure", message=o.message, type="requirement not met")
            f.text = o.message + ("" if wc is None or not wc.note else f"\n{wc.note}")
        elif o.verdict == "error":
            e = ET.SubElement(case, "error", message=o.message, type="check error")
            e.text = o.error or o.message
        elif o.verdict == "waived":
            out = ET.SubElement(case, "system-out")
            out.text = f"{o.message}\nwaived: {_text(o.waiver)}"
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
