"""Parameters with provenance, and the issue collector that validates YAML input against them.

Validation goes through :class:`dlsq.models.validation.IssueCollector` (re-exported here), the one
path every input file takes (requirements, rigs, waivers, measured data): every problem of a file is
an :class:`Issue` (file, line, field, value, what was expected, error or warning) and the errors are
raised together as one :class:`InputError`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .units import DIMENSIONS, convert
from .validation import IssueCollector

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
    elif isinstance(source, str) and source.strip().lower().rstrip(":").strip() == "assumption":
        ctx.warn(f"{path}.source", "assumption without its reason", source,
                 "'assumption: why' with the physical reason and bound")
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
