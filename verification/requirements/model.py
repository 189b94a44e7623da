"""Requirement documents as data: the frozen, strict pydantic models and the loaded set.

One YAML file per requirement, the file name is the ID (as Doorstop).  The models are frozen,
strict and ``extra="forbid"`` (a misspelled key is an error, never ignored); a
:class:`Criterion` is ``metric op limit`` with its margin (metric - limit for ``>``/``>=``,
limit - metric for ``<``/``<=``; >= 0 passes).  Loading and validation:
:mod:`dlsq.verification.requirements.loader`; the JSON Schema: :mod:`dlsq.verification.requirements.schema`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Annotated, Any, Literal, Mapping

from pydantic import BaseModel, ConfigDict, Field

from dlsq.models.units import DIMENSIONS

from dlsq.verification.measured_data import MeasuredData

__all__ = ["Criterion", "Scope", "Verification", "Requirement", "RequirementSet", "METHODS", "OPERATORS",
           "ID_PATTERN", "KNOWN_UNITS", "MAX_RANDOM_SAMPLES"]

#: Upper limit of a scope's ``random`` count (and of ``dlsq qualify --samples``).
MAX_RANDOM_SAMPLES = 1_000_000
METHODS = ("analysis", "simulation", "inspection", "decomposition", "test")
OPERATORS = ("<", "<=", ">", ">=")
ID_PATTERN = r"^[A-Z][A-Z0-9]*(-[A-Z0-9]+)+$"
#: Units a criterion may be stated in (besides the units of the registered checks).
KNOWN_UNITS = frozenset({u for table in DIMENSIONS.values() for u in table}
                        | {"dB", "deg", "%", "s", "ms", "Hz", "rad/s", "1", "lbf", "in"})

_STRICT = ConfigDict(strict=True, frozen=True, extra="forbid")
_Text = Annotated[str, Field(min_length=1)]


class Criterion(BaseModel):
    """``value op limit``: the metric of every sample must satisfy it."""

    model_config = _STRICT
    op: Literal["<", "<=", ">", ">="] = Field(description="comparison of the metric with the limit")
    value: float = Field(allow_inf_nan=False, description="the limit, in `unit`")
    unit: _Text = Field(description="must equal the registered check's unit")

    @property
    def sense(self) -> str:
        """'min' when small metric values are the bad ones (>=, >), else 'max'."""
        return "min" if self.op in (">", ">=") else "max"

    def holds(self, values):
        import numpy as np

        v = np.asarray(values, dtype=float)
        with np.errstate(invalid="ignore"):
            return {"<": v < self.value, "<=": v <= self.value,
                    ">": v > self.value, ">=": v >= self.value}[self.op]

    def margin(self, value: float) -> float:
        """Signed distance to the limit in the criterion's unit; >= 0 passes (for < and >, 0 fails)."""
        return value - self.value if self.op in (">", ">=") else self.value - value

    def text(self) -> str:
        return f"{self.op} {self.value:g} {self.unit}"


class Scope(BaseModel):
    """Which points of the uncertainty box are evaluated."""

    model_config = _STRICT
    nominal: bool = Field(True, description="the rig's nominal plant")
    vertices: bool = Field(True, description="the 8 extreme cases of Eq. 7")
    grid: int = Field(0, ge=0, le=50, description="points per axis of a full grid (0: none)")
    random: int = Field(0, ge=0, le=MAX_RANDOM_SAMPLES, description="number of seeded uniform random samples")
    seed: int = Field(0, ge=0, description="seed of the random samples (recorded in results.json)")
    worst_case_search: bool = Field(False, description="bounded local search from the worst samples")


class Verification(BaseModel):
    """How a requirement is verified.  ``decomposition``: the worst verdict of its children;
    ``test``: a check against measured rig data named in ``data`` (``verification.measured_data``)."""

    model_config = _STRICT
    method: Literal["analysis", "simulation", "inspection", "decomposition", "test"]
    check: str | None = Field(None, description="a registered check")
    of: str | None = Field(None, description="what the check is applied to (one of the check's targets)")
    criterion: Criterion | None = None
    data: MeasuredData | None = Field(None, description="measured data of a 'test' (file relative to the "
                                                        "requirement file; the loader resolves it)")
    scope: Scope = Field(default_factory=Scope)
    options: Annotated[dict[str, Any], Field(strict=False)] = Field(
        default_factory=dict, description="options declared by the check (defaults filled in by the loader)")


class Requirement(BaseModel):
    """One requirement document (``requirements/<id>.yaml``)."""

    model_config = _STRICT
    id: str = Field(pattern=ID_PATTERN, description="equals the file name without .yaml")
    title: _Text
    text: _Text = Field(description="the 'shall' statement")
    source: _Text = Field(description="where the requirement comes from (paper section, standard)")
    rationale: str = ""
    derived_from: Annotated[tuple[str, ...], Field(strict=False)] = Field(
        (), description="IDs of the parent requirements")
    verification: Verification

    @property
    def informative(self) -> bool:
        """An inspection with a check but no criterion: measured and shown, not judged on a limit."""
        return self.verification.method == "inspection" and self.verification.criterion is None


@dataclass(frozen=True)
class RequirementSet:
    """Loaded, validated requirements in a parent-before-child order."""

    requirements: tuple                       # tuple[Requirement, ...]
    files: Mapping[str, str]                  # path -> SHA-256 of every requirement file
    locations: Mapping[str, str] = field(default_factory=dict)   # id -> path
    data_files: Mapping[str, str] = field(default_factory=dict)  # path -> SHA-256 of measured data files

    @property
    def input_files(self) -> Mapping[str, str]:
        """Every file the set was read from (requirement documents and measured data): path -> SHA-256.
        The one hook for anything that identifies a qualification by its inputs."""
        return MappingProxyType({**dict(self.files), **dict(self.data_files)})

    def __iter__(self):
        return iter(self.requirements)

    def __len__(self) -> int:
        return len(self.requirements)

    def __getitem__(self, i):
        return self.requirements[i]

    @property
    def by_id(self) -> Mapping[str, Requirement]:
        return MappingProxyType({r.id: r for r in self.requirements})

    @property
    def ids(self) -> tuple:
        return tuple(r.id for r in self.requirements)

    def children(self, requirement_id: str) -> tuple:
        """Requirements whose ``derived_from`` names ``requirement_id``, in set order."""
        return tuple(r for r in self.requirements if requirement_id in r.derived_from)
