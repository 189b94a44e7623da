"""Input errors that name the file, the line, the field, the value and what was expected.

Every loader in the suite raises :class:`InputError` (never a bare ``KeyError`` or a pydantic
traceback); the CLI turns it into a message on stderr and exit code 2.
"""
from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Issue", "InputError"]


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

    def format(self) -> str:
        where = f"{self.file}:{self.line}" if self.line else f"{self.file}"
        text = f"{where}: {self.field}: {self.message}"
        if self.value is not None:
            text += f" (got {self.value!r})"
        if self.expected:
            text += f"; expected {self.expected}"
        return text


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
