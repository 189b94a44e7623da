"""The report's "Changes since baseline" view of the record's ``baseline`` block.

The block is computed by ``dlsq.verification.record.diff.compare`` (under ``dlsq qualify --baseline``)
and stored in the record; this module only puts it into words for the template.
"""
from __future__ import annotations

import math
import re

__all__ = ["baseline_view", "change_text"]


def _num(x) -> str:
    if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(float(x)):
        return f"{float(x):.4g}"
    return "—" if x is None else str(x)


def _anchor(rid: str) -> str:
    return "req-" + re.sub(r"[^A-Za-z0-9_-]", "-", str(rid))


def change_text(r: dict) -> str:
    """One changed requirement of the baseline block, in words."""
    unit = r.get("unit") or ""
    if r["change"] == "added":
        return f"added (verdict {r['verdict']['new']})"
    if r["change"] == "removed":
        return f"removed (was {r['verdict']['old']})"
    parts = []
    if r.get("verdict_change"):
        parts.append(f"verdict {r['verdict_change']}")
    for key, label in (("value", "worst value"), ("margin", "margin")):
        d = r.get(key) or {}
        if d.get("delta") not in (None, 0, 0.0):
            parts.append(f"{label} {_num(d.get('old'))} → {_num(d.get('new'))} {unit}".rstrip())
    if r.get("content_changed"):
        parts.append("content changed (fingerprint)" + (f": {'; '.join(r['content'])}" if r.get("content") else ""))
    return "; ".join(parts) or "changed"


def baseline_view(b) -> dict | None:
    """The template's data for the section (from the record's ``baseline`` block), or None."""
    if not b:
        return None
    rows = [{"id": r["id"], "anchor": _anchor(r["id"]), "worse": bool(r.get("worse")), "how": change_text(r),
             "in_run": r["change"] != "removed"} for r in b.get("requirements", ()) if r.get("change") != "unchanged"]
    return {"file": str(b.get("file", "")), "old_id": b.get("old", {}).get("configuration_id") or "—",
            "id_changed": bool(b.get("configuration_id_changed")), "rows": rows,
            "regressions": list(b.get("regressions", ())), "parameters": list(b.get("rig_parameters", ())),
            "overrides": b.get("rig_overrides"), "inputs": b.get("inputs") or {},
            "software": list(b.get("software", ()))}
