"""Document control of the qualification report: ``dlsq qualify --document FILE``.

A YAML file, validated like every other input (``models.validation``: every problem with file,
line, field, value and what was expected; exit code 2)::

    title: Force-loop qualification of the DLS rig           # required
    document_number: DLS-QR-0001                              # required
    revision: B                                               # required
    applicability:                                            # required: what this document covers
      rig_build: DLS rig, serial 002, QFT controller rev 3
      requirement_baseline: requirements @ tag v1.2
      software: dlsq 0.1
    prepared: {name: A. Engineer, date: 2026-12-01, role: test engineer}   # required
    reviewed: {name: B. Reviewer, date: 2026-12-03}                      # optional (warning if absent)
    approved: {name: C. Approver, date: 2026-12-04}                      # optional (warning if absent)
    distribution: [Programme office, Certification authority]           # optional
    notes: free text                                                    # optional

``applicability`` is a mapping of short labels to text (or one text).  The loaded document is
plain JSON data (:func:`load_document`), recorded in results.json under ``document``; the file
is an input of the run, so its content enters the configuration ID.  Without it the report says
"uncontrolled copy" on its first page.
"""
from __future__ import annotations

from pathlib import Path

from dlsq.models.errors import InputError
from dlsq.models.validation import open_input

__all__ = ["load_document", "DOCUMENT_KEYS", "REQUIRED_KEYS", "SIGNATURE_KEYS"]

DOCUMENT_KEYS = ("title", "document_number", "revision", "applicability", "prepared", "reviewed", "approved",
                 "distribution", "notes")
REQUIRED_KEYS = ("title", "document_number", "revision", "applicability", "prepared")
SIGNATURE_KEYS = ("name", "date", "role")
_ROLES = ("prepared", "reviewed", "approved")


def _text(ctx, raw, path, expected="text"):
    """A non-empty string; numbers (a revision 2, a document number 1001) are taken as text."""
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        return str(raw)
    return ctx.text(raw, path, expected)


def _signature(ctx, raw, path) -> dict | None:
    if not ctx.keys(raw, path, set(SIGNATURE_KEYS), {"name", "date"}):
        return None
    name = _text(ctx, raw.get("name"), f"{path}.name", "the person's name") if "name" in raw else None
    date = ctx.date(raw.get("date"), f"{path}.date") if "date" in raw else None
    role = _text(ctx, raw.get("role"), f"{path}.role", "the person's role") if "role" in raw else None
    if name is None or date is None:
        return None
    out = {"name": name, "date": date.isoformat()}
    if role:
        out["role"] = role
    return out


def load_document(path, *, warnings: list | None = None) -> dict:
    """The document-control file at ``path`` as plain data (see the module docstring).

    Raises :class:`InputError` with every problem of the file; warnings (no reviewer, no approver,
    a signature dated before the preparation) go to ``warnings``."""
    p = Path(path)
    if not p.is_file():
        raise InputError.single(p, None, "--document", "file not found", str(path),
                                "a document-control YAML file (title, document_number, revision, ...)")
    data, ctx = open_input(p)
    out: dict = {}
    if ctx.keys(data, "", set(DOCUMENT_KEYS), set(REQUIRED_KEYS)):
        for key in ("title", "document_number", "revision"):
            if key in data:
                v = _text(ctx, data[key], key)
                if v is not None:
                    out[key] = v
        if "applicability" in data:
            raw = data["applicability"]
            if isinstance(raw, dict) and raw:
                items = {}
                for k, v in raw.items():
                    t = _text(ctx, v, f"applicability.{k}", "a text saying what is covered")
                    if t is not None:
                        items[str(k)] = t
                out["applicability"] = items
            elif isinstance(raw, str) and raw.strip():
                out["applicability"] = {"scope": raw.strip()}
            else:
                ctx.err("applicability", "must be a non-empty mapping or text", raw,
                        "e.g. {rig_build: ..., requirement_baseline: ..., software: ...}")
        for role in _ROLES:
            if role in data:
                sig = _signature(ctx, data[role], role)
                if sig is not None:
                    out[role] = sig
            elif role != "prepared":
                ctx.warn("<root>", f"no '{role}' signature: the report shows it as not {role}", None,
                         f"{role}: {{name: ..., date: YYYY-MM-DD}}", line=1)
        prepared = out.get("prepared", {}).get("date")
        for role in ("reviewed", "approved"):
            d = out.get(role, {}).get("date")
            if prepared and d and d < prepared:
                ctx.warn(f"{role}.date", f"{role} before the document was prepared", d,
                         f"a date on or after {prepared}")
        if "distribution" in data:
            raw = data["distribution"]
            if isinstance(raw, str) and raw.strip():
                raw = [raw]
            if isinstance(raw, list) and raw:
                dist = [_text(ctx, v, f"distribution.{i}", "a recipient") for i, v in enumerate(raw)]
                out["distribution"] = [d for d in dist if d is not None]
            else:
                ctx.err("distribution", "must be a non-empty list of recipients", raw, "a list of names")
        if "notes" in data:
            v = _text(ctx, data["notes"], "notes")
            if v is not None:
                out["notes"] = v
    found = ctx.finish()
    if warnings is not None:
        warnings.extend(found)
    out["file"] = str(path)
    return out
