"""pytest plugin (entry point ``pytest11: dlsq``): each requirement document is a test item.

Tavern-style: ``pytest_collect_file`` -> :class:`RequirementFile` ``.collect()`` ->
:class:`RequirementItem` ``.runtest()``.  A failing requirement is a failing test whose report is
the domain message (ID, worst value, limit, worst sample), not a traceback of the suite's
internals; ``user_properties`` carry ``id``, ``verdict``, ``value``, ``limit``, ``op``, ``unit``,
``margin``, ``worst_sample`` and ``samples_evaluated`` so pytest's own ``--junitxml`` records
them as ``<properties>``.

Each file is its own collector: a broken document is a collection error of that file alone (its
folder's other documents are still collected and run; links to the broken one are not blamed
on them).  Each item evaluates its own requirement when it runs
(``verification.engine.evaluate_requirement``), so the JUnit times are real per-requirement
times; decomposition items run after their descendants and take the worst of their verdicts.

Requirement items are collected only when asked, so a plain ``pytest`` stays the project's own
test suite:

- ``pytest --qualify`` adds the requirement folder (``--qualify-requirements``, default
  ``<rootdir>/requirements`` when it exists, else the shipped set) to what is collected; ``--qualify-rig`` and
  ``--qualify-samples`` / ``--qualify-seed`` choose the rig and the random samples;
- ``pytest requirements/`` (or a file in it) given explicitly collects those documents.

Each requirement is evaluated once per session (cached by folder and ID).
"""
from __future__ import annotations

from pathlib import Path

import pytest

from dlsq.models.errors import InputError

from . import identity as _identity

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


def _load_tolerant(folder: Path):
    """(RequirementSet of the sound documents, {resolved path: [issues]} of the broken ones).

    Broken files are set aside and the rest reloaded with the broken files' IDs admitted as
    link targets, until no new file breaks."""
    from .requirements import load_requirements

    files = sorted(list(folder.glob("*.yaml")) + list(folder.glob("*.yml")))
    broken: dict[Path, list] = {}
    while True:
        keep = [f for f in files if f.resolve() not in broken]
        try:
            return load_requirements(keep, external_ids=[f.stem for f in broken]), broken
        except InputError as exc:
            by_file: dict[Path, list] = {}
            for issue in exc.issues:
                by_file.setdefault(Path(issue.file).resolve(), []).append(issue)
            new = {f: i for f, i in by_file.items() if f in {k.resolve() for k in keep}}
            if not new or not keep:    # issues not tied to a file: every file shares them
                for f in keep:
                    broken[f.resolve()] = list(exc.issues)
                from .requirements import RequirementSet

                return RequirementSet((), {}, {}), broken
            broken.update(new)


def _requirement_set(config, folder: Path):
    cache = config.stash[_CACHE]
    key = ("requirements", folder)
    if key not in cache:
        cache[key] = _load_tolerant(folder)
    return cache[key]


def _rig(config):
    from dlsq.models import load_rig

    cache = config.stash[_CACHE]
    if "rig" not in cache:
        try:
            cache["rig"] = load_rig(config.getoption("qualify_rig"))
        except InputError as exc:
            cache["rig"] = exc
    if isinstance(cache["rig"], InputError):
        raise cache["rig"]
    return cache["rig"]


def _outcome(config, folder: Path, rid: str):
    """The outcome of requirement ``rid`` of ``folder``, evaluated once per session (a
    decomposition: the worst verdict of its children's outcomes, evaluating any not yet run)."""
    from .engine import decomposition_outcome, evaluate_requirement

    cache = config.stash[_CACHE]
    key = ("outcome", folder, rid)
    if key not in cache:
        reqs, _ = _requirement_set(config, folder)
        req = reqs.by_id[rid]
        if req.verification.method == "decomposition":
            kids = [_outcome(config, folder, c.id) for c in reqs.children(rid)]
            cache[key] = decomposition_outcome(req, kids)
        else:
            cache[key] = evaluate_requirement(_rig(config), req, samples=config.getoption("qualify_samples"),
                                              seed=config.getoption("qualify_seed"))
    return cache[key]


def _configuration_id(config, folder: Path) -> str:
    """The configuration ID (:mod:`verification.identity`) of this session's qualification of
    ``folder``: the rig file, the folder's sound requirement files and their measured data,
    ``--qualify-samples``/``--qualify-seed`` and the software versions."""
    from .engine import software_versions

    cache = config.stash[_CACHE]
    key = ("configuration_id", folder)
    if key not in cache:
        rig = _rig(config)
        reqs, _ = _requirement_set(config, folder)
        inputs, roles = {}, {}
        for path, sha, role in ([(rig.file, rig.sha256, "rig")] if getattr(rig, "file", None) else []) + \
                [(p, h, "requirement") for p, h in reqs.files.items()] + \
                [(p, h, "data") for p, h in getattr(reqs, "data_files", {}).items()]:
            inputs[_identity.relpath(path)] = sha
            roles[_identity.relpath(path)] = role
        payload = _identity.configuration_payload(
            inputs=inputs, roles=roles, overrides=[], samples=config.getoption("qualify_samples"),
            seed=config.getoption("qualify_seed"), software=software_versions())
        cache[key] = _identity.configuration_id(payload)
    return cache[key]


def pytest_collection_modifyitems(session, config, items):
    """Decomposition items after every other requirement item, so that each item's time is its
    own evaluation (a decomposition only combines its children's outcomes)."""
    def is_decomposition(it):
        return isinstance(it, RequirementItem) and it.requirement.verification.method == "decomposition"

    items[:] = [it for it in items if not is_decomposition(it)] + [it for it in items if is_decomposition(it)]


class RequirementFailure(Exception):
    """A requirement that is not met (verdict fail or error); carries its Outcome."""

    def __init__(self, outcome):
        super().__init__(outcome.message)
        self.outcome = outcome


class RequirementFile(pytest.File):
    """One requirement document; validated with its folder (links need the others), failing alone."""

    def collect(self):
        reqs, broken = _requirement_set(self.config, self.path.resolve().parent)
        mine = broken.get(self.path.resolve())
        if mine:
            raise InputError(mine)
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
        outcome = _outcome(self.config, self.path.resolve().parent, self.requirement.id)
        self.outcome = outcome
        wc = outcome.worst_case
        sample = "" if wc is None else ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}"
                                                 for k, v in wc.sample.items())
        self.user_properties += [
            ("id", outcome.requirement_id),
            ("verdict", outcome.verdict),
            ("value", "" if wc is None or wc.value is None else f"{wc.value:.6g}"),
            ("limit", "" if outcome.criterion.get("value") is None else f"{outcome.criterion['value']:g}"),
            ("op", outcome.criterion.get("op") or ""),
            ("unit", outcome.criterion.get("unit") or ""),
            ("margin", "" if wc is None or wc.margin is None else f"{wc.margin:.6g}"),
            ("worst_sample", sample),
            ("samples_evaluated", str(outcome.samples_evaluated)),
            ("configuration_id", _configuration_id(self.config, self.path.resolve().parent)),
            ("fingerprint", _identity.fingerprint(self.requirement)),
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
