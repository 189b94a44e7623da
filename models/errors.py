"""Input errors that name the file, the line, the field, the value and what was expected.

Every loader in the suite raises :class:`InputError` (never a bare ``KeyError`` or a pydantic
traceback); the CLI turns it into a message on stderr and exit code 2.
"""
from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Issue", "InputError", "SEVERITIES"]

#: Grades of an :class:`Issue`: an ``error`` stops the run (exit code 2); a ``warning`` is
#: reported and recorded (results.json ``configuration.input_warnings``) and the input is used.
SEVERITIES = ("error", "warning")


@dataclass(frozen=True)
class Issue:
    """One graded problem found in an input file."""

    file: str
    line: int | None
    field: str
    message: str
    value: object = None
    expected: str | None = None
    severity: str = "error"  # error | warning
    #: where the value really came from when that is not the file, e.g. the command-line
    #: override ``--set load_actuator.rod_stiffness=abc`` applied to a rig file
    origin: str | None = None

    def format(self) -> str:
        if self.origin:
            text = f"{self.origin}: {self.message}"
        else:
            where = f"{self.file}:{self.line}" if self.line else f"{self.file}"
            # a command-line option is both the "file" and the field (--rig, --out): name it once
            text = f"{where}: {self.message}" if where == self.field else f"{where}: {self.field}: {self.message}"
        if self.value is not None and not self.origin:
            text += f" (got {self.value!r})"
        if self.expected:
            text += f"; expected {self.expected}"
        if self.origin:
            text += f" (field {self.field} of {self.file})"
        if self.severity == "warning":
            text = f"warning: {text}"
        return text

    def to_json(self) -> dict:
        """A JSON record: file, line, field, message, value (as text when not plain), expected,
        severity, origin."""
        v = self.value
        if not (v is None or isinstance(v, (bool, int, float, str))):
            v = repr(v)
        return {"file": self.file, "line": self.line, "field": self.field, "message": self.message,
                "value": v, "expected": self.expected, "severity": self.severity, "origin": self.origin}


@dataclass
class InputError(Exception):
    """Bad input: one or more :class:`Issue` s. Exit code 2 at the CLI."""

    issues: list[Issue] = field(default_factory=list)

    def __post_init__(self) -> None:
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return "\n".join(i.format() for i in self.issues)

    @classmethod
    def single(cls, file, line, field_, message, value=None, expected=None) -> "InputError":
        return cls([Issue(str(file), line, field_, message, value, expected)])
