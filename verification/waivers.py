"""Waivers: recorded, approved deviations from a requirement, as data (YAML).

A waiver file holds one waiver (a mapping) or a list of them::

    requirement: DLS-FRQ-005
    scope:                          # free text, or a structured selector:
      description: the 904 rad/s template region
      frequency_rad_s: [514.8, 1198]    # the worst-case frequency must lie in this band
      max_exceedance: 0.5               # worst value at most this far beyond the limit (criterion unit)
    justification: ...
    approved_by: ...
    date: 2002-01-01                # ISO dates
    expires: 2030-12-31
    source: Nam & Hong 2002, Sec. 3.2   # optional

``apply_waivers(outcomes, waivers, today)`` turns a ``fail`` into ``waived`` when a waiver of that
requirement is in force (not expired, and its selector covers the failure); it never turns anything
into ``pass`` and never touches a pass or an error.  The measured worst case is kept as it was; the
waiver is recorded in ``Outcome.waiver`` with a ``status``:

- ``applied``: the fail became ``waived``;
- ``expired``: ``expires < today``, the outcome stays ``fail``;
- ``out of scope``: the selector does not cover the failure, the outcome stays ``fail``;
- ``unused``: the requirement did not fail (pass or error): nothing to waive.

Only an ``applied`` waiver changes a verdict; reporters show the others as such.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import math
from dataclasses import dataclass
from pathlib import Path

from dlsq.models.errors import InputError, Issue
from dlsq.models.yamlsrc import LineMap, load_yaml

__all__ = ["Waiver", "load_waivers", "apply_waivers", "WAIVER_KEYS", "SCOPE_KEYS", "STATUSES"]

WAIVER_KEYS = ("requirement", "scope", "justification", "approved_by", "date", "expires", "source")
REQUIRED_KEYS = ("requirement", "scope", "justification", "approved_by", "date", "expires")
SCOPE_KEYS = ("description", "frequency_rad_s", "frequency_hz", "max_exceedance")
STATUSES = ("applied", "expired", "out of scope", "unused")


@dataclass(frozen=True)
class Waiver:
    requirement: str
    scope: object                   # str, or a dict with keys from SCOPE_KEYS
    justification: str
    approved_by: str
    date: _dt.date
    expires: _dt.date
    source: str = ""
    file: str = ""
    line: int | None = None

    def expired(self, today: _dt.date) -> bool:
        return self.expires < today

    @property
    def scope_text(self) -> str:
        if isinstance(self.scope, str):
            return self.scope
        parts = []
        s = dict(self.scope)
        if "description" in s:
            parts.append(str(s["description"]))
        if "frequency_rad_s" in s:
            lo, hi = s["frequency_rad_s"]
            parts.append(f"worst-case frequency in [{lo:g}, {hi:g}] rad/s")
        if "frequency_hz" in s:
            lo, hi = s["frequency_hz"]
            parts.append(f"worst-case frequency in [{lo:g}, {hi:g}] Hz")
        if "max_exceedance" in s:
            parts.append(f"worst value at most {s['max_exceedance']:g} beyond the limit")
        return "; ".join(parts)

    def to_dict(self) -> dict:
        return {
            "requirement": self.requirement, "scope": self.scope if isinstance(self.scope, str) else dict(self.scope),
            "scope_text": self.scope_text, "justification": self.justification, "approved_by": self.approved_by,
            "date": self.date.isoformat(), "expires": self.expires.isoformat(), "source": self.source,
            "file": self.file, "line": self.line,
        }


def _date(value, path: str, lines: LineMap, issues: list) -> _dt.date | None:
    if isinstance(value, _dt.datetime):
        return value.date()
    if isinstance(value, _dt.date):
        return value
    if isinstance(value, str):
        try:
            return _dt.date.fromisoformat(value.strip())
        except ValueError:
            pass
    issues.append(Issue(lines.file, lines.line(path), path, "invalid date", value, "an ISO date YYYY-MM-DD"))
    return None


def _text(value, path: str, lines: LineMap, issues: list) -> str | None:
    if not isinstance(value, str) or not value.strip():
        issues.append(Issue(lines.file, lines.line(path), path, "must be a non-empty string", value, "text"))
        return None
    return value.strip()


def _band(value, path: str, lines: LineMap, issues: list):
    ok = (isinstance(value, list) and len(value) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
          and 0 <= value[0] <= value[1])
    if not ok:
        issues.append(Issue(lines.file, lines.line(path), path, "invalid frequency band", value,
                            "[low, high] with 0 <= low <= high"))
        return None
    return (float(value[0]), float(value[1]))


def _scope(value, path: str, lines: LineMap, issues: list):
    if isinstance(value, str):
        return _text(value, path, lines, issues)
    if not isinstance(value, dict) or not value:
        issues.append(Issue(lines.file, lines.line(path), path, "invalid scope", value,
                            f"free text or a mapping with keys from {list(SCOPE_KEYS)}"))
        return None
    out, n0 = {}, len(issues)
    for k, v in value.items():
        p = f"{path}.{k}"
        if k not in SCOPE_KEYS:
            issues.append(Issue(lines.file, lines.line(p), p, "unknown key", k, f"one of {list(SCOPE_KEYS)}"))
        elif k == "description":
            out[k] = _text(v, p, lines, issues)
        elif k in ("frequency_rad_s", "frequency_hz"):
            out[k] = _band(v, p, lines, issues)
        elif k == "max_exceedance":
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                issues.append(Issue(lines.file, lines.line(p), p, "invalid value", v, "a finite number >= 0"))
            else:
                out[k] = float(v)
    return out if len(issues) == n0 else None


def _one(raw, prefix: str, lines: LineMap, issues: list, known_ids) -> Waiver | None:
    def at(k):
        return f"{prefix}.{k}" if prefix else k

    if not isinstance(raw, dict):
        issues.append(Issue(lines.file, lines.line(prefix), prefix or "<root>", "a waiver must be a mapping", raw,
                            f"a mapping with keys {list(WAIVER_KEYS)}"))
        return None
    n0 = len(issues)
    for k in raw:
        if k not in WAIVER_KEYS:
            issues.append(Issue(lines.file, lines.line(at(k)), at(k), "unknown key", k, f"one of {list(WAIVER_KEYS)}"))
    for k in REQUIRED_KEYS:
        if k not in raw:
            issues.append(Issue(lines.file, lines.line(prefix), prefix or "<root>", f"missing field '{k}'", None,
                                f"'{k}' to be given"))
    vals = {}
    for k in ("requirement", "justification", "approved_by"):
        if k in raw:
            vals[k] = _text(raw[k], at(k), lines, issues)
    if "source" in raw:
        vals["source"] = _text(raw["source"], at("source"), lines, issues)
    if "scope" in raw:
        vals["scope"] = _scope(raw["scope"], at("scope"), lines, issues)
    for k in ("date", "expires"):
        if k in raw:
            vals[k] = _date(raw[k], at(k), lines, issues)
    if vals.get("date") and vals.get("expires") and vals["expires"] < vals["date"]:
        issues.append(Issue(lines.file, lines.line(at("expires")), at("expires"), "expires before the approval date",
                            vals["expires"].isoformat(), f"a date on or after {vals['date'].isoformat()}"))
    if known_ids is not None and vals.get("requirement") and vals["requirement"] not in known_ids:
        issues.append(Issue(lines.file, lines.line(at("requirement")), at("requirement"), "unknown requirement ID",
                            vals["requirement"], f"one of {sorted(known_ids)}"))
    if len(issues) != n0:
        return None
    return Waiver(vals["requirement"], vals["scope"], vals["justification"], vals["approved_by"],
                  vals["date"], vals["expires"], vals.get("source", ""), lines.file, lines.line(prefix) or 1)


def load_waivers(paths, requirement_ids=None) -> tuple[Waiver, ...]:
    """Read and validate waiver files; every problem of every file is raised as one
    :class:`models.InputError` (file, line, field, value, expected).  With ``requirement_ids``,
    a waiver naming an unknown requirement is an error."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    known = None if requirement_ids is None else set(requirement_ids)
    issues: list[Issue] = []
    out: list[Waiver] = []
    for p in paths:
        try:
            data, lines = load_yaml(p)
        except InputError as exc:
            issues.extend(exc.issues)
            continue
        if data is None:
            issues.append(Issue(str(p), 1, "<root>", "empty waiver file", None, "a waiver mapping or a list of them"))
            continue
        items = data if isinstance(data, list) else [data]
        for i, raw in enumerate(items):
            w = _one(raw, str(i) if isinstance(data, list) else "", lines, issues, known)
            if w is not None:
                out.append(w)
    if issues:
        raise InputError(issues)
    return tuple(out)


_OPS = {"<": lambda v, l: v < l, "<=": lambda v, l: v <= l, ">": lambda v, l: v > l, ">=": lambda v, l: v >= l}


def _failing_frequencies(outcome) -> list:
    """Frequencies (rad/s) of every failing sample, when the outcome records them per sample."""
    ps = outcome.per_sample or {}
    at, values, valid = ps.get("at_rad_s"), ps.get("values"), ps.get("valid")
    crit = outcome.criterion or {}
    op = _OPS.get(crit.get("op"))
    if at is None or values is None or valid is None or not (len(at) == len(values) == len(valid)):
        return []
    passed = ps.get("passed")
    if passed is None or len(passed) != len(at):
        if op is None:
            return []
        passed = [ok and v is not None and math.isfinite(v) and op(v, crit.get("value"))
                  for v, ok in zip(values, valid)]
    freqs = []
    for f, ok in zip(at, passed):
        failed = not ok
        if failed and f is not None and math.isfinite(f):
            freqs.append(float(f))
    return freqs


def _covers(w: Waiver, outcome) -> tuple[bool, str]:
    """Does the waiver's structured selector cover the failure?  Free text covers the requirement."""
    if isinstance(w.scope, str):
        return True, ""
    s = w.scope
    wc = outcome.worst_case
    if "max_exceedance" in s:
        if wc is None or wc.margin is None:
            return False, "no measured worst value to compare with max_exceedance"
        if -wc.margin > s["max_exceedance"] + 1e-12:
            unit = (outcome.criterion or {}).get("unit") or ""
            return False, (f"exceedance {-wc.margin:.4g} {unit} > max_exceedance {s['max_exceedance']:g} {unit}"
                           .replace("  ", " ").strip())
    for key, factor, unit in (("frequency_rad_s", 1.0, "rad/s"), ("frequency_hz", 2.0 * math.pi, "Hz")):
        if key in s:
            lo, hi = s[key]
            freqs = _failing_frequencies(outcome)
            if wc is not None and wc.frequency_rad_s is not None:
                freqs.append(wc.frequency_rad_s)     # the worst case may come from the search
            if not freqs:
                return False, f"failure has no frequency to compare with {key}"
            bad = [f for f in freqs if not (lo * factor <= f <= hi * factor)]
            if bad:
                return False, f"failing frequency {bad[0] / factor:g} {unit} outside [{lo:g}, {hi:g}] {unit}"
    return True, ""


def apply_waivers(outcomes, waivers, today) -> tuple:
    """Outcomes with waivers applied (see the module docstring).  ``today``: a ``datetime.date``."""
    if isinstance(today, str):
        today = _dt.date.fromisoformat(today)
    by_req: dict[str, list[Waiver]] = {}
    for w in waivers:
        by_req.setdefault(w.requirement, []).append(w)
    out = []
    for o in outcomes:
        ws = by_req.get(o.requirement_id, [])
        if not ws:
            out.append(o)
            continue
        records = []
        applied = None
        for w in ws:
            rec = w.to_dict()
            if o.verdict != "fail":
                rec.update(status="unused", note=f"requirement verdict is {o.verdict}: nothing to waive")
            elif w.expired(today):
                rec.update(status="expired", note=f"expired on {w.expires.isoformat()} (today {today.isoformat()})")
            else:
                ok, why = _covers(w, o)
                if ok and applied is None:
                    rec.update(status="applied", note="")
                    applied = rec
                elif ok:
                    rec.update(status="unused", note="another waiver already applies")
                else:
                    rec.update(status="out of scope", note=why)
            records.append(rec)
        main = applied or records[0]
        main = dict(main, others=[r for r in records if r is not main])
        if applied is not None:
            out.append(dataclasses.replace(o, verdict="waived", waiver=main))
        else:
            out.append(dataclasses.replace(o, waiver=main))
    return tuple(out)
