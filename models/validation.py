"""One validation path for every input file: graded issues collected per file.

Requirement documents, rig files, waivers and measured-data files are all checked the same way:
an :class:`IssueCollector` records every problem of a file as an :class:`~dlsq.models.errors.Issue`
(file, line, field, value, what was expected, severity ``error`` or ``warning``), and
:meth:`IssueCollector.finish` raises the errors together as one
:class:`~dlsq.models.errors.InputError` (exit code 2 at the command line) or hands back the
warnings, which the caller passes to its ``warnings`` sink (the CLI prints them and records them
in results.json under ``configuration.input_warnings``).

A new loader (e.g. measured data) is written as::

    data, ctx = open_input(path)                  # unreadable / malformed YAML: InputError at once
    if ctx.keys(data, "", {"id", "samples"}, {"id", "samples"}):
        rate = ctx.number(data.get("rate_hz"), "rate_hz", positive=True)
        if rate is not None and rate < 100:
            ctx.warn("rate_hz", "coarse sampling", rate, ">= 100 Hz for the 200 Hz band")
    warnings.extend(ctx.finish())                 # raises InputError if any error was recorded

Only plain data checks live here; what a field means is the loader's business.
"""
from __future__ import annotations

import datetime as _dt
import math
from pathlib import Path
from typing import Iterable

from dlsq.input_limits import SKIPPED_FOLDERS, YAML_SUFFIXES, is_yaml_name   # one definition of both

from .errors import SEVERITIES, InputError, Issue
from .yamlsrc import LineMap, load_yaml

__all__ = ["IssueCollector", "open_input", "issues_json", "split_issues", "SEVERITIES", "yaml_files", "real_path",
           "YAML_SUFFIXES", "is_yaml_name", "COMPANION_FILES"]

#: Files of an input folder that are not inputs and are passed over without a word: the shipped
#: requirement set's package marker and its published JSON Schema (``requirements/schema.json``).
#: Any other file that is not YAML is named in an "ignored" warning.
COMPANION_FILES = ("__init__.py", "schema.json")


def split_issues(issues: Iterable[Issue]) -> tuple[list[Issue], list[Issue]]:
    """(errors, warnings) of ``issues``."""
    errors, warnings = [], []
    for i in issues:
        (warnings if i.severity == "warning" else errors).append(i)
    return errors, warnings


def issues_json(issues: Iterable[Issue]) -> list[dict]:
    """Issues as JSON records (the ``configuration.input_warnings`` entries of results.json)."""
    return [i.to_json() for i in issues]


class IssueCollector:
    """Collects every problem of one input file (see the module docstring)."""

    def __init__(self, lines: LineMap | None = None, *, file: str | None = None):
        self.lines = lines if lines is not None else LineMap(str(file or "<input>"), {"": 1})
        self.issues: list[Issue] = []

    @property
    def file(self) -> str:
        return self.lines.file

    # -- recording -----------------------------------------------------------------------------

    def _line(self, path, line):
        return line if line is not None else self.lines.line(path)

    def err(self, path: str, message: str, value=None, expected=None, *, line: int | None = None) -> None:
        """Record an error at the dotted field ``path``."""
        self.issues.append(Issue(self.file, self._line(path, line), path, message, value, expected, "error"))

    def warn(self, path: str, message: str, value=None, expected=None, *, line: int | None = None) -> None:
        """Record a warning (reported and recorded; the input is still used)."""
        self.issues.append(Issue(self.file, self._line(path, line), path, message, value, expected, "warning"))

    def extend(self, issues: Iterable[Issue]) -> None:
        self.issues.extend(issues)

    @property
    def errors(self) -> list[Issue]:
        return [i for i in self.issues if i.severity != "warning"]

    @property
    def warnings(self) -> list[Issue]:
        return [i for i in self.issues if i.severity == "warning"]

    def finish(self) -> list[Issue]:
        """Raise :class:`InputError` with every error; else return the warnings."""
        if self.errors:
            raise InputError(self.errors)
        return self.warnings

    # -- typed fields --------------------------------------------------------------------------

    def number(self, raw, path: str, positive=False, nonnegative=False):
        """A finite real number (int or float, not bool); None (and an error) otherwise."""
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
        """``raw`` is a mapping whose keys are in ``allowed`` and include ``required``."""
        if not isinstance(raw, dict):
            self.err(path or "<root>", "must be a mapping", raw, f"a mapping with keys {sorted(allowed)}")
            return False
        for k in raw:
            if k not in allowed:
                self.err(f"{path}.{k}" if path else str(k), "unknown key", k, f"one of {sorted(allowed)}")
        for k in sorted(set(required) - set(raw)):
            self.err(path or "<root>", f"missing field '{k}'", None, f"'{k}' to be given")
        return True

    def text(self, raw, path: str, expected: str = "text") -> str | None:
        """A non-empty string (stripped)."""
        if not isinstance(raw, str) or not raw.strip():
            self.err(path, "must be a non-empty string", raw, expected)
            return None
        return raw.strip()

    def date(self, raw, path: str) -> _dt.date | None:
        """An ISO date (YAML dates, or strings YYYY-MM-DD)."""
        if isinstance(raw, _dt.datetime):
            return raw.date()
        if isinstance(raw, _dt.date):
            return raw
        if isinstance(raw, str):
            try:
                return _dt.date.fromisoformat(raw.strip())
            except ValueError:
                pass
        self.err(path, "invalid date", raw, "an ISO date YYYY-MM-DD")
        return None

    def band(self, raw, path: str, what: str = "frequency band") -> tuple[float, float] | None:
        """``[low, high]`` with 0 <= low <= high, finite."""
        ok = (isinstance(raw, list) and len(raw) == 2
              and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in raw)
              and 0 <= raw[0] <= raw[1])
        if not ok:
            self.err(path, f"invalid {what}", raw, "[low, high] with 0 <= low <= high")
            return None
        return (float(raw[0]), float(raw[1]))

    def choice(self, raw, path: str, choices: Iterable, what: str = "value"):
        """One of ``choices``."""
        choices = tuple(choices)
        if raw not in choices:
            self.err(path, f"unknown {what}", raw, f"one of {list(choices)}")
            return None
        return raw


def open_input(path) -> tuple[object, IssueCollector]:
    """Read a YAML input file with line numbers; (data, a collector for its issues).

    An unreadable file or malformed YAML raises :class:`InputError` at once (nothing to check)."""
    data, lines = load_yaml(Path(path))
    return data, IssueCollector(lines)


def real_path(path) -> Path:
    """The absolute path with symbolic links resolved as far as they go (never raises on a link loop
    or a dangling link, unlike ``Path.resolve`` on some Python versions)."""
    import os

    return Path(os.path.realpath(path))


def yaml_files(folder, ignored: list | None = None) -> tuple[list[Path], list[Issue]]:
    """Every ``*.yaml`` / ``*.yml`` file (extension in any letter case: ``X.YAML``, ``X.Yml``) in
    ``folder`` and, recursively, its subfolders (folders :data:`SKIPPED_FOLDERS` -- version-control
    metadata, ``__pycache__`` -- are skipped; hidden folders are read), sorted by path; and an
    issue for each entry that cannot be read as one: a dangling symbolic link, a symbolic-link
    loop (a link to a folder above it, or a link cycle).  Symbolic links to folders are followed
    once.

    ``ignored``: when given, a warning is appended to it for every other file of the folder (not
    YAML, not one of :data:`COMPANION_FILES`), so nothing in an input folder is passed over
    silently."""
    import os

    root = Path(folder)
    files: list[Path] = []
    issues: list[Issue] = []
    seen: set = set()

    def walk(d: Path) -> None:
        try:
            real = d.resolve(strict=True)
        except (OSError, RuntimeError):
            issues.append(Issue(str(d), None, "<folder>", "symbolic-link loop", str(d),
                                "a folder, or a link to one that does not lead back to itself"))
            return
        if real in seen:
            issues.append(Issue(str(d), None, "<folder>", "symbolic-link loop: the folder is already read through "
                                "another path", str(real), "each folder reachable once"))
            return
        seen.add(real)
        try:
            entries = sorted(os.scandir(d), key=lambda e: e.name)
        except OSError as exc:
            issues.append(Issue(str(d), None, "<folder>", f"cannot read folder: {exc.strerror or exc}", str(d)))
            return
        for e in entries:
            p = Path(e.path)
            if e.is_symlink():
                try:
                    target = p.resolve(strict=True)
                except FileNotFoundError:
                    if is_yaml_name(p.name) or not p.suffix:
                        issues.append(Issue(str(p), None, "<file>", "dangling symbolic link",
                                            os.readlink(p), "a link to an existing file or folder"))
                    continue
                except (OSError, RuntimeError):
                    issues.append(Issue(str(p), None, "<file>", "symbolic-link loop", os.readlink(p),
                                        "a link that resolves to a file or folder"))
                    continue
                if target.is_dir():
                    walk(p)
                elif is_yaml_name(p.name):
                    files.append(p)
                else:
                    skip(p)
            elif e.is_dir():
                if e.name not in SKIPPED_FOLDERS:
                    walk(p)
            elif is_yaml_name(p.name) and e.is_file():
                files.append(p)
            else:
                skip(p)

    def skip(p: Path) -> None:
        if ignored is not None and p.name not in COMPANION_FILES:
            ignored.append(Issue(str(p), None, "<file>", "not a YAML file: ignored", p.name,
                                 "a YAML document (.yaml or .yml, any letter case): nothing else in an input "
                                 "folder is read", severity="warning"))

    walk(root)
    return sorted(files), issues
