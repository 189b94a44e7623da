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
from dlsq.models.validation import IssueCollector, open_input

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


def _scope(ctx: IssueCollector, value, path: str):
    if isinstance(value, str):
        return ctx.text(value, path)
    if not isinstance(value, dict) or not value:
        ctx.err(path, "invalid scope", value, f"free text or a mapping with keys from {list(SCOPE_KEYS)}")
        return None
    out, n0 = {}, len(ctx.errors)
    for k, v in value.items():
        p = f"{path}.{k}"
        if k not in SCOPE_KEYS:
            ctx.err(p, "unknown key", k, f"one of {list(SCOPE_KEYS)}")
        elif k == "description":
            out[k] = ctx.text(v, p)
        elif k in ("frequency_rad_s", "frequency_hz"):
            out[k] = ctx.band(v, p)
        elif k == "max_exceedance":
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                ctx.err(p, "invalid value", v, "a finite number >= 0")
            else:
                out[k] = float(v)
    return out if len(ctx.errors) == n0 else None


def _one(ctx: IssueCollector, raw, prefix: str, known_ids, today: _dt.date | None) -> Waiver | None:
    def at(k):
        return f"{prefix}.{k}" if prefix else k

    if not isinstance(raw, dict):
        ctx.err(prefix or "<root>", "a waiver must be a mapping", raw, f"a mapping with keys {list(WAIVER_KEYS)}")
        return None
    n0 = len(ctx.errors)
    for k in raw:
        if k not in WAIVER_KEYS:
            ctx.err(at(k), "unknown key", k, f"one of {list(WAIVER_KEYS)}")
    for k in REQUIRED_KEYS:
        if k not in raw:
            ctx.err(prefix or "<root>", f"missing field '{k}'", None, f"'{k}' to be given", line=ctx.lines.line(prefix))
    vals = {}
    for k in ("requirement", "justification", "approved_by"):
        if k in raw:
            vals[k] = ctx.text(raw[k], at(k))
    if "source" in raw:
        vals["source"] = ctx.text(raw["source"], at("source"))
    if "scope" in raw:
        vals["scope"] = _scope(ctx, raw["scope"], at("scope"))
    for k in ("date", "expires"):
        if k in raw:
            vals[k] = ctx.date(raw[k], at(k))
    if vals.get("date") and vals.get("expires") and vals["expires"] < vals["date"]:
        ctx.err(at("expires"), "expires before the approval date", vals["expires"].isoformat(),
                f"a date on or after {vals['date'].isoformat()}")
    if known_ids is not None and vals.get("requirement") and vals["requirement"] not in known_ids:
        ctx.err(at("requirement"), "unknown requirement ID", vals["requirement"], f"one of {sorted(known_ids)}")
    if len(ctx.errors) != n0:
        return None
    if today is not None and vals["expires"] < today:
        ctx.warn(at("expires"), "waiver has expired: it will not turn a failure into 'waived'",
                 vals["expires"].isoformat(), f"an expiry on or after today ({today.isoformat()}), or renew it")
    return Waiver(vals["requirement"], vals["scope"], vals["justification"], vals["approved_by"],
                  vals["date"], vals["expires"], vals.get("source", ""), ctx.file, ctx.lines.line(prefix) or 1)


def load_waivers(paths, requirement_ids=None, *, warnings: list | None = None,
                 today: _dt.date | None = None) -> tuple[Waiver, ...]:
    """Read and validate waiver files; every problem of every file is raised as one
    :class:`models.InputError` (file, line, field, value, expected).  With ``requirement_ids``,
    a waiver naming an unknown requirement is an error.  Warnings (a waiver already expired on
    ``today``) are appended to ``warnings`` when given."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    known = None if requirement_ids is None else set(requirement_ids)
    issues: list[Issue] = []
    found: list[Issue] = []
    out: list[Waiver] = []
    seen: dict = {}
    for p in paths:
        real = Path(p).resolve() if Path(p).exists() else Path(p)
        if real in seen:               # the same waivers twice would be counted twice: refuse
            issues.append(Issue(str(p), None, "--waivers", f"waiver file given twice (also as {seen[real]})",
                                str(p), "each waiver file once"))
            continue
        seen[real] = str(p)
        try:
            data, ctx = open_input(p)
        except InputError as exc:
            issues.extend(exc.issues)
            continue
        if data is None:
            ctx.err("<root>", "empty waiver file", None, "a waiver mapping or a list of them", line=1)
        else:
            items = data if isinstance(data, list) else [data]
            for i, raw in enumerate(items):
                w = _one(ctx, raw, str(i) if isinstance(data, list) else "", known, today)
                if w is not None:
                    out.append(w)
        issues.extend(ctx.errors)
        found.extend(ctx.warnings)
    if issues:
        raise InputError(issues)
    if warnings is not None:
        warnings.extend(found)
    return tuple(out)


_OPS = {"<": lambda v, l: v < l, "<=": lambda v, l: v <= l, ">": lambda v, l: v > l, ">=": lambda v, l: v >= l}


def _failing_frequencies(outcome) -> list:
    """Frequencies (rad/s) of every failing sample, when the outcome records them per sample."""
    ps = outcome.per_sample or {}
    if ps.get("failing_at_rad_s_range"):      # the engine's extremes over every failing sample
        return [float(f) for f in ps["failing_at_rad_s_range"]]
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
