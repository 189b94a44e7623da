"""pytest plugin (entry point ``pytest11: dlsq``): each requirement document is a test item.

Tavern-style: ``pytest_collect_file`` -> :class:`RequirementFile` ``.collect()`` ->
:class:`RequirementItem` ``.runtest()``.  A failing requirement is a failing test whose report is
the domain message (ID, worst value, limit, worst sample), not a traceback of the suite's
internals; ``user_properties`` carry ``id``, ``value``, ``limit``, ``unit`` and ``verdict`` so
pytest's own ``--junitxml`` records them as ``<properties>``.

Requirement items are collected only when asked, so a plain ``pytest`` stays the project's own
test suite:

- ``pytest --qualify`` adds the requirement folder (``--qualify-requirements``, default
  ``<rootdir>/requirements`` when it exists, else the shipped set) to what is collected; ``--qualify-rig`` and
  ``--qualify-samples`` / ``--qualify-seed`` choose the rig and the random samples;
- ``pytest requirements/`` (or a file in it) given explicitly collects those documents.

The engine runs once per session and folder (cached); each item looks its outcome up.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from dlsq.models.errors import InputError

__all__ = ["RequirementFile", "RequirementItem", "RequirementFailure"]

_CACHE = pytest.StashKey[dict]()


def pytest_addoption(parser):
    g = parser.getgroup("dlsq", "DLS qualification (requirements as test items)")
    g.addoption("--qualify", action="store_true", default=False,
                help="also collect every requirement document as a test item and qualify the rig")
    g.addoption("--qualify-rig", default="nam-hong-2002", metavar="NAME|PATH",
                help="rig to qualify (default nam-hong-2002)")
    g.addoption("--qualify-samples", type=int, default=None, metavar="N",
                help="random samples per requirement (overrides the documents' scopes)")
    g.addoption("--qualify-seed", type=int, default=None, metavar="S",
                help="seed of the random samples (overrides the documents' scopes)")
    g.addoption("--qualify-requirements", default=None, metavar="DIR",
                help="requirement folder for --qualify (default: <rootdir>/requirements when it exists, "
                "else the shipped set)")


def _folder(config) -> Path:
    from .requirements import default_requirements_dir

    given = config.getoption("qualify_requirements")
    return Path(given).resolve() if given else default_requirements_dir(Path(str(config.rootpath)))[0]


def _arg_paths(config) -> list[Path]:
    base = Path(config.invocation_params.dir)
    return [(base / a.split("::")[0]).resolve() for a in config.args]


def pytest_configure(config):
    config.stash[_CACHE] = {}
    if config.getoption("qualify"):
        folder = _folder(config)
        if not any(folder == a or folder.is_relative_to(a) for a in _arg_paths(config)):
            config.args.append(str(folder))


def _wanted(file_path: Path, config) -> bool:
    """A YAML file directly in a requirement folder (one named ``requirements``, or the
    ``--qualify-requirements`` folder) that was asked for: ``--qualify``, or the file or its folder
    given on the command line."""
    if file_path.suffix not in (".yaml", ".yml"):
        return False
    p = file_path.resolve()
    folder = p.parent
    if folder.name != "requirements" and folder != _folder(config):
        return False
    if config.getoption("qualify") and folder == _folder(config):
        return True
    return any(a in (p, folder) for a in _arg_paths(config))


def pytest_collect_file(file_path: Path, parent):
    if _wanted(file_path, parent.config):
        return RequirementFile.from_parent(parent, path=file_path)
    return None


def _requirement_set(config, folder: Path):
    from .requirements import load_requirements

    cache = config.stash[_CACHE]
    key = ("requirements", folder)
    if key not in cache:
        try:
            cache[key] = load_requirements(folder)
        except InputError as exc:
            cache[key] = exc
    if isinstance(cache[key], InputError):
        raise cache[key]
    return cache[key]


def _selected(session, reqs, folder: Path):
    """The collected requirements of ``folder`` plus every descendant of a collected
    decomposition (its verdict needs them), as a RequirementSet in the set's order."""
    from .requirements import RequirementSet

    wanted = {it.requirement.id for it in session.items
              if isinstance(it, RequirementItem) and it.path.resolve().parent == folder}
    stack = list(wanted)
    while stack:
        for child in reqs.children(stack.pop()):
            if child.id not in wanted:
                wanted.add(child.id)
                stack.append(child.id)
    keep = tuple(r for r in reqs if r.id in wanted)
    files = {p: h for p, h in reqs.files.items() if Path(p).stem in wanted}
    named = {r.verification.data.file for r in keep if getattr(r.verification, "data", None) is not None}
    data = {p: h for p, h in getattr(reqs, "data_files", {}).items() if p in named}
    return RequirementSet(keep, files, {i: reqs.locations[i] for i in wanted if i in reqs.locations}, data)


def _qualification(config, session, folder: Path):
    """Run the engine once per session and folder; the same result (or input error) for every item."""
    from dlsq.models import load_rig

    from .engine import qualify

    cache = config.stash[_CACHE]
    key = ("qualification", folder)
    if key not in cache:
        try:
            reqs = _selected(session, _requirement_set(config, folder), folder)
            rig = load_rig(config.getoption("qualify_rig"))
            cache[key] = qualify(rig, reqs, samples=config.getoption("qualify_samples"),
                                 seed=config.getoption("qualify_seed"),
                                 command_line=["pytest", *config.invocation_params.args],
                                 collect_evidence=False)
        except InputError as exc:
            cache[key] = exc
    if isinstance(cache[key], InputError):
        raise cache[key]
    return cache[key]


class RequirementFailure(Exception):
    """A requirement that is not met (verdict fail or error); carries its Outcome."""

    def __init__(self, outcome):
        super().__init__(outcome.message)
        self.outcome = outcome


class RequirementFile(pytest.File):
    """One requirement document; validated together with its folder (links need the others)."""

    def collect(self):
        reqs = _requirement_set(self.config, self.path.resolve().parent)
        rid = self.path.stem
        if rid in reqs.by_id:
            yield RequirementItem.from_parent(self, name=rid, requirement=reqs.by_id[rid])

    def repr_failure(self, excinfo):
        if isinstance(excinfo.value, InputError):
            return f"bad requirement input:\n{excinfo.value}"
        return super().repr_failure(excinfo)


class RequirementItem(pytest.Item):
    def __init__(self, *, requirement, **kwargs):
        super().__init__(**kwargs)
        self.requirement = requirement
        self.outcome = None

    def runtest(self):
        q = _qualification(self.config, self.session, self.path.resolve().parent)
        outcome = next(o for o in q.outcomes if o.requirement_id == self.requirement.id)
        self.outcome = outcome
        wc = outcome.worst_case
        self.user_properties += [
            ("id", outcome.requirement_id),
            ("verdict", outcome.verdict),
            ("value", "" if wc is None or wc.value is None else f"{wc.value:.6g}"),
            ("limit", "" if outcome.criterion.get("value") is None else f"{outcome.criterion['value']:g}"),
            ("op", outcome.criterion.get("op") or ""),
            ("unit", outcome.criterion.get("unit") or ""),
            ("configuration_id", q.configuration_id),
            ("fingerprint", outcome.fingerprint),
        ]
        if outcome.verdict in ("fail", "error"):
            raise RequirementFailure(outcome)

    def repr_failure(self, excinfo, style=None):
        exc = excinfo.value
        if isinstance(exc, RequirementFailure):
            o = exc.outcome
            lines = [o.message]
            if o.worst_case is not None and o.worst_case.note:
                lines.append(f"note: {o.worst_case.note}")
            if o.error:
                lines.append(f"error: {o.error}")
            lines.append(f"requirement: {self.requirement.text}")
            return "\n".join(lines)
        if isinstance(exc, InputError):
            return f"bad qualification input:\n{exc}"
        return super().repr_failure(excinfo, style=style)

    def reportinfo(self):
        return self.path, 0, f"requirement {self.requirement.id}: {self.requirement.title}"
