"""sweep.json and sweep.csv: the machine-readable record of a sweep.

``sweep.json``::

    {"schema_version", "overall", "exit_code", "executor": {"kind": "local"|"dask", ...},
     "grid": [{"key", "values"}], "fixed_set": [...], "rig", "rig_name", "requirements", "samples", "seed",
     "waivers", "software", "started_at", "finished_at", "duration_s", "counts",
     "variants": [{"index", "set": {key: value}, "set_text", "configuration_id", "overall",
                   "exit_code", "counts", "tally" (the words qualify prints), "duration_s", "error",
                   "requirements": {id: {"verdict", "worst_value", "margin", "unit", "criterion", "error"}}}]}

``sweep.csv`` is the same per-requirement data in long form, one row per variant and requirement:
``variant, <grid keys...>, configuration_id, overall, requirement, verdict, worst_value, margin, unit,
error``
(a variant that raised has one row with requirement empty and verdict ``error``).
"""
from __future__ import annotations

import csv
import io

from dlsq.verification.record import json_safe
from dlsq.verification.sweep import SWEEP_SCHEMA_VERSION

__all__ = ["sweep_document", "sweep_csv", "sweep_exit_code", "SWEEP_FILES"]

#: The files a sweep writes (``--out`` holds only these).
SWEEP_FILES = frozenset({"sweep.json", "sweep.csv", "sweep.html"})


def sweep_exit_code(variants) -> int:
    """0 when every variant is qualified (possibly with deviations), else 1."""
    return 0 if all(v["exit_code"] == 0 and v["error"] is None for v in variants) else 1


def sweep_document(*, variants, axes, executor: dict, rig: str, rig_name: str | None = None,
                   requirements: str, fixed_sets=(), samples=None, seed=None, waivers=(), software: dict,
                   started_at: str, finished_at: str, duration_s: float) -> dict:
    overall = {}
    for v in variants:
        overall[v["overall"]] = overall.get(v["overall"], 0) + 1
    code = sweep_exit_code(variants)
    return json_safe({
        "schema_version": SWEEP_SCHEMA_VERSION,
        "overall": "every variant qualified" if code == 0 else "some variant not qualified",
        "exit_code": code,
        "executor": executor,
        "grid": [{"key": a.key, "values": list(a.values)} for a in axes],
        "fixed_set": list(fixed_sets),
        "rig": rig, "rig_name": rig_name, "requirements": requirements, "samples": samples, "seed": seed,
        "waivers": list(waivers), "software": software,
        "started_at": started_at, "finished_at": finished_at, "duration_s": round(duration_s, 3),
        "counts": overall,
        "variants": list(variants),
    })


def _num(x) -> str:
    return "" if x is None else repr(float(x))


def sweep_csv(doc: dict) -> str:
    keys = [g["key"] for g in doc["grid"]]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["variant", *keys, "configuration_id", "overall", "requirement", "verdict", "worst_value",
                "margin", "unit", "error"])
    for v in doc["variants"]:
        head = [v["index"], *[v["set_text"].get(k, "") for k in keys], v["configuration_id"] or "", v["overall"]]
        if not v["requirements"]:
            w.writerow([*head, "", "error", "", "", "", v["error"] or ""])
        for rid, r in v["requirements"].items():
            w.writerow([*head, rid, r["verdict"], _num(r["worst_value"]), _num(r["margin"]), r["unit"] or "",
                        r.get("error") or ""])
    return buf.getvalue()
