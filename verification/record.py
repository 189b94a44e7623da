"""The qualification record: the one immutable object every reporter reads.

``Qualification.to_json()`` is the ``results.json`` contract of ``../shared/DESIGN.md``:
``rig``, ``inputs`` (path -> SHA-256), ``software`` (package versions), ``requirements`` (a list of
``{id, title, verdict, check, criterion {op, value, unit}, worst_case {value, margin, sample},
samples_evaluated}``), ``vertices`` (the 8 extreme cases with L and T coefficients), plus
``evidence``, ``consistency`` and ``configuration``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["VERDICTS", "WorstCase", "Outcome", "Qualification"]

VERDICTS = ("pass", "fail", "waived", "error")


@dataclass(frozen=True)
class WorstCase:
    value: float | None             # the metric at the worst sample (None if no valid sample)
    margin: float | None            # signed distance to the limit in the criterion's unit; >= 0 passes
    sample: dict                    # {"flow_gain": .., "natural_frequency_hz": .., "damping": ..}
    frequency_rad_s: float | None = None
    source: str = ""                # "vertices" | "random" | "grid" | "nominal" | "search"
    note: str = ""                  # e.g. "closed loop unstable: rightmost pole +70.3 rad/s"


@dataclass(frozen=True)
class Outcome:
    requirement_id: str
    title: str
    verdict: str                    # one of VERDICTS
    check: str
    target: str                     # the requirement's verification.of
    criterion: dict                 # {"op": ">=", "value": 35.0, "unit": "Hz"}
    worst_case: WorstCase | None
    samples_evaluated: int
    samples_failed: int
    scope: dict                     # what was evaluated: nominal/vertices/grid/random(N, seed)/search
    message: str                    # one line: ID, worst value, limit, worst sample
    per_sample: dict = field(default_factory=dict)   # {"samples": (n,3) list, "values": [...], "valid": [...]}
    waiver: dict | None = None      # the waiver that turned a fail into "waived"
    error: str | None = None        # for verdict "error": what went wrong
    duration_s: float = 0.0


@dataclass(frozen=True)
class Qualification:
    rig: Any                        # models.Rig
    requirements: tuple             # the loaded requirement objects, in document order
    outcomes: tuple                 # tuple[Outcome, ...], same order
    inputs: dict                    # path -> SHA-256 of every input file (rig, requirements, waivers)
    software: dict                  # package -> version (python, numpy, scipy, control, ...)
    configuration: dict             # command line, seed, samples, git commit and dirty flag, started_at
    vertices: list                  # [{label, parameters, open_loop {num, den}, closed_loop {num, den}}]
    evidence: dict = field(default_factory=dict)     # plot data (see verification.evidence)
    consistency: list = field(default_factory=list)  # requirement-consistency findings (issue 6)

    @property
    def overall(self) -> str:
        """'qualified' | 'qualified with deviations' | 'not qualified'."""
        verdicts = {o.verdict for o in self.outcomes}
        if verdicts & {"fail", "error"}:
            return "not qualified"
        if "waived" in verdicts:
            return "qualified with deviations"
        return "qualified"

    @property
    def exit_code(self) -> int:
        return 1 if self.overall == "not qualified" else 0
