"""Parameters with provenance, and the issue collector that validates YAML input against them.

One validation path for every YAML input (rigs, their optional sections, waivers): a
:class:`IssueCollector` gathers every problem of a file as an :class:`Issue` (file, line, field,
value, what was expected) and the caller raises them together as one :class:`InputError`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .errors import Issue
from .units import DIMENSIONS, convert
from .yamlsrc import LineMap

__all__ = ["Parameter", "IssueCollector", "parameter"]


@dataclass(frozen=True)
class Parameter:
    """One rig parameter with its provenance.  ``value``/``low``/``high`` are internal units."""

    name: str
    dimension: str
    unit: str
    source: str
    given: Any
    value: float | None = None
    low: float | None = None
    high: float | None = None

    @property
    def uncertain(self) -> bool:
        return self.low is not None


class IssueCollector:
    """Collects every problem of one YAML file as :class:`Issue` records (file, line, field, value,
    expected) so that all of them are reported together."""

    def __init__(self, lines: LineMap):
        self.lines = lines
        self.issues: list[Issue] = []

    def err(self, path: str, message: str, value=None, expected=None) -> None:
        self.issues.append(Issue(self.lines.file, self.lines.line(path), path, message, value, expected))

    def number(self, raw, path: str, positive=False, nonnegative=False):
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            self.err(path, "must be a number", raw, "a finite number")
            return None
        v = float(raw)
        if not math.isfinite(v):
            self.err(path, "must be finite", raw, "a finite number (not NaN or infinity)")
            return None
        if positive and v <= 0:
            self.err(path, "must be positive", raw, "a number > 0")
            return None
        if nonnegative and v < 0:
            self.err(path, "must not be negative", raw, "a number >= 0")
            return None
        return v

    def keys(self, raw, path: str, allowed: set, required: set = frozenset()) -> bool:
        if not isinstance(raw, dict):
            self.err(path, "must be a mapping", raw, f"a mapping with keys {sorted(allowed)}")
            return False
        for k in raw:
            if k not in allowed:
                self.err(f"{path}.{k}" if path else str(k), "unknown key", k, f"one of {sorted(allowed)}")
        for k in sorted(required - set(raw)):
            self.err(path or "<root>", f"missing field '{k}'", None, f"'{k}' to be given")
        return True


def parameter(ctx: IssueCollector, raw, path: str, dimension: str, uncertain: bool,
               signed: bool = False) -> Parameter | None:
    """One ``{value|range, unit, source}`` entry; ``signed`` admits negative values."""
    vkey = "range" if uncertain else "value"
    if not ctx.keys(raw, path, {vkey, "unit", "source"}, {vkey, "unit", "source"}):
        return None
    ok = True
    unit = raw.get("unit")
    if unit is not None and not isinstance(unit, str):
        unit = str(unit)
    if unit is not None and unit not in DIMENSIONS[dimension]:
        ctx.err(f"{path}.unit", "unknown unit", unit, f"a {dimension} unit: {', '.join(sorted(DIMENSIONS[dimension]))}")
        ok = False
    source = raw.get("source")
    if source is not None and (not isinstance(source, str) or not source.strip()):
        ctx.err(f"{path}.source", "must be a non-empty string", source,
                "a paper equation, catalogue or 'assumption: why'")
        ok = False
    if vkey not in raw or unit is None or source is None:
        return None
    if uncertain:
        rng = raw["range"]
        if not isinstance(rng, list) or len(rng) != 2:
            ctx.err(f"{path}.range", "must be a list [low, high]", rng, "two numbers")
            return None
        lo = ctx.number(rng[0], f"{path}.range.0")
        hi = ctx.number(rng[1], f"{path}.range.1")
        if lo is None or hi is None or not ok:
            return None
        if lo > hi:
            ctx.err(f"{path}.range", "inverted range (low > high)", rng, "[low, high] with low <= high")
            return None
        if dimension != "dimensionless" and lo <= 0:
            ctx.err(f"{path}.range", "must be positive", rng, "0 < low <= high")
            return None
        if dimension == "dimensionless" and lo <= 0:
            ctx.err(f"{path}.range", "damping must be positive", rng, "0 < low <= high")
            return None
        return Parameter(path, dimension, unit, source, rng, low=convert(lo, unit, dimension),
                         high=convert(hi, unit, dimension))
    v = ctx.number(raw["value"], f"{path}.value", nonnegative=not signed)
    if v is None or not ok:
        return None
    return Parameter(path, dimension, unit, source, raw["value"], value=convert(v, unit, dimension))
