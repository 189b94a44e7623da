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

- ``pytest PATH`` where PATH is a folder holding requirement documents (recognised by content, at
  any depth) collects and qualifies exactly those documents as one set; a requirement file given
  alone is collected with its own folder as its set;
- ``pytest --qualify`` qualifies the paths given that hold requirements; with none (or with
  ``--qualify-requirements DIR``) it adds that folder (default ``<rootdir>/requirements`` when it
  exists, else the shipped set);
- the rig is ``--qualify-rig`` when given (a name, looked up in ./models/rigs first, or a path);
  else the rig that declares the set's folder (``requirements:`` in a rig file beside the
  folder, in ./models/rigs or in the installed package); else nam-hong-2002;
  ``--qualify-samples`` / ``--qualify-seed`` choose the random samples.

Each requirement is evaluated once per session (cached by set and ID).
"""
from __future__ import annotations

from pathlib import Path

import pytest

from dlsq.input_limits import is_yaml_name
from dlsq.models.errors import InputError

from dlsq.verification.record import identity as _identity

__all__ = ["RequirementFile", "RequirementItem", "RequirementFailure"]

_CACHE = pytest.StashKey[dict]()


def pytest_addoption(parser):
    g = parser.getgroup("dlsq", "DLS qualification (requirements as test items)")
    g.addoption("--qualify", action="store_true", default=False,
                help="also collect every requirement document as a test item and qualify the rig")
    g.addoption("--qualify-rig", default=None, metavar="NAME|PATH",
                help="rig to qualify (default: the rig that declares the requirement folder as its set "
                "(requirements: in the rig file), else nam-hong-2002)")
    g.addoption("--qualify-samples", type=int, default=None, metavar="N",
                help="random samples per requirement (overrides the documents' scopes)")
    g.addoption("--qualify-seed", type=int, default=None, metavar="S",
                help="seed of the random samples (overrides the documents' scopes)")
    g.addoption("--qualify-requirements", default=None, metavar="DIR",
                help="requirement folder for --qualify (default: <rootdir>/requirements when it exists, "
                "else the shipped set)")


def _folder(config) -> Path:
    from dlsq.verification.requirements import default_requirements_dir

    given = config.getoption("qualify_requirements")
    return Path(given).resolve() if given else default_requirements_dir(Path(str(config.rootpath)))[0]


def _arg_paths(config) -> list[Path]:
    """The paths given on the command line (not pytest's ``testpaths`` or the invocation folder)."""
    if getattr(config, "args_source", None) not in (None, pytest.Config.ArgsSource.ARGS):
        return []
    base = Path(config.invocation_params.dir)
    return [(base / a.split("::")[0]).resolve() for a in config.args]


def _is_requirement_doc(path: Path) -> bool:
    """A YAML file whose content is a requirement document (``verification`` or ``id`` + ``title``);
    a file that cannot be read counts (its collection error then says why)."""
    from dlsq.models.yamlsrc import load_yaml

    try:
        data, _ = load_yaml(path)
    except InputError:
        return True
    return (isinstance(data, dict) and "rig" not in data
            and ("verification" in data or ("id" in data and "title" in data)))


def _holds_requirements(folder: Path) -> bool:
    from dlsq.models.validation import yaml_files

    return any(_is_requirement_doc(f) for f in yaml_files(folder)[0])


def _roots(config) -> dict:
    """{requirement-set root folder: None (every requirement file under it) or {files given}}.

    A folder given to pytest that holds requirement documents (at any depth) is a set: its files
    are collected and qualified as one set.  A requirement file given alone is collected with its
    folder as its set.  ``--qualify`` adds ``--qualify-requirements`` (default ``<rootdir>/requirements``
    or the shipped set) when that was named, or when no path given holds requirements."""
    stash = config.stash[_CACHE]
    if "roots" in stash:
        return stash["roots"]
    roots: dict = {}
    for a in _arg_paths(config):
        if a.is_dir() and _holds_requirements(a):
            roots[a] = None
        elif a.is_file() and is_yaml_name(a.name) and _is_requirement_doc(a):
            if roots.get(a.parent, ()) is not None:
                roots.setdefault(a.parent, set()).add(a)
    if config.getoption("qualify") and (config.getoption("qualify_requirements") or not roots):
        roots[_folder(config)] = None
    stash["roots"] = roots
    return roots


def _root_of(config, file_path: Path) -> Path | None:
    """The set ``file_path`` belongs to: the deepest root folder holding it (None: not collected)."""
    p = file_path.resolve()
    best = None
    for root, only in _roots(config).items():
        inside = p.is_relative_to(root) if only is None else p in only
        if inside and (best is None or len(root.parts) > len(best.parts)):
            best = root
    return best


def pytest_configure(config):
    config.stash[_CACHE] = {}
    if config.getoption("qualify"):
        folder = _folder(config)
        if folder in _roots(config) and not any(folder == a or folder.is_relative_to(a) for a in _arg_paths(config)):
            config.args.append(str(folder))


def _wanted(file_path: Path, config) -> bool:
    """A requirement document (by content) inside a requirement set that was asked for: a folder
    given on the command line that holds requirements, a file given, or ``--qualify``."""
    if not is_yaml_name(file_path.name):
        return False
    return _root_of(config, file_path) is not None and _is_requirement_doc(file_path)


def pytest_collect_file(file_path: Path, parent):
    if _wanted(file_path, parent.config):
        return RequirementFile.from_parent(parent, path=file_path)
    return None


def _load_tolerant(folder: Path):
    """(RequirementSet of the sound documents, {resolved path: [issues]} of the broken ones).

    Every requirement document under ``folder`` (recursively) is read.  Broken files are set aside
    and the rest reloaded with the broken files' IDs admitted as link targets, until no new file
    breaks."""
    from dlsq.models.validation import yaml_files

    from dlsq.verification.requirements import load_requirements

    found, unreadable = yaml_files(folder)
    files = [f for f in found if _is_requirement_doc(f)]
    broken: dict[Path, list] = {}
    for issue in unreadable:
        broken[Path(issue.file).resolve()] = [issue]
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
                from dlsq.verification.requirements import RequirementSet

                return RequirementSet((), {}, {}), broken
            broken.update(new)


def _requirement_set(config, folder: Path):
    cache = config.stash[_CACHE]
    key = ("requirements", folder)
    if key not in cache:
        cache[key] = _load_tolerant(folder)
    return cache[key]


def _declaring_rig(folder: Path, invocation_dir: Path):
    """The rig file whose ``requirements:`` declares ``folder`` as its set: rig files in the folder's
    parent, in ./models/rigs of the invocation folder and in the installed package (first by path)."""
    from dlsq.models.rig import RIGS_DIR, WORKING_TREE_RIGS, load_rig
    from dlsq.models.yamlsrc import load_yaml

    from dlsq.verification.requirements.requirement_set import declared_folder

    candidates = sorted(folder.parent.glob("*.yaml")) + sorted((invocation_dir / WORKING_TREE_RIGS).glob("*.yaml")) \
        + sorted(RIGS_DIR.glob("*.yaml"))
    for f in candidates:
        try:
            data, _ = load_yaml(f)
            if not (isinstance(data, dict) and "rig" in data and data.get("requirements")):
                continue
            rig = load_rig(f)
        except InputError:
            continue
        d = declared_folder(rig)
        if d is not None and Path(d).resolve() == folder.resolve():
            return rig
    return None


def _rig(config, folder: Path | None = None):
    """``--qualify-rig`` when given; else the rig that declares ``folder`` as its requirement set
    (``requirements:`` in the rig file); else nam-hong-2002."""
    from dlsq.models import load_rig

    cache = config.stash[_CACHE]
    key = ("rig", folder)
    if key not in cache:
        try:
            given = config.getoption("qualify_rig")
            rig = None
            if given is None and folder is not None:
                rig = _declaring_rig(folder, Path(config.invocation_params.dir))
            cache[key] = rig if rig is not None else load_rig(given or "nam-hong-2002")
        except InputError as exc:
            cache[key] = exc
    if isinstance(cache[key], InputError):
        raise cache[key]
    return cache[key]


def _outcome(config, folder: Path, rid: str):
    """The outcome of requirement ``rid`` of ``folder``, evaluated once per session (a
    decomposition: the worst verdict of its children's outcomes, evaluating any not yet run)."""
    from dlsq.verification.engine import decomposition_outcome, evaluate_requirement

    cache = config.stash[_CACHE]
    key = ("outcome", folder, rid)
    if key not in cache:
        reqs, _ = _requirement_set(config, folder)
        req = reqs.by_id[rid]
        if req.verification.method == "decomposition":
            kids = [_outcome(config, folder, c.id) for c in reqs.children(rid)]
            cache[key] = decomposition_outcome(req, kids)
        else:
            cache[key] = evaluate_requirement(_rig(config, folder), req, samples=config.getoption("qualify_samples"),
                                              seed=config.getoption("qualify_seed"))
    return cache[key]


def _configuration_id(config, folder: Path) -> str:
    """The configuration ID (:mod:`verification.identity`) of this session's qualification of
    ``folder``: the rig file, the folder's sound requirement files and their measured data,
    ``--qualify-samples``/``--qualify-seed`` and the software versions."""
    from dlsq.verification.engine import software_versions

    cache = config.stash[_CACHE]
    key = ("configuration_id", folder)
    if key not in cache:
        rig = _rig(config, folder)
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

    @property
    def root(self) -> Path:
        return _root_of(self.config, self.path) or self.path.resolve().parent

    def collect(self):
        reqs, broken = _requirement_set(self.config, self.root)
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
        root = self.parent.root if isinstance(self.parent, RequirementFile) else self.path.resolve().parent
        outcome = _outcome(self.config, root, self.requirement.id)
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
            ("configuration_id", _configuration_id(self.config, root)),
            ("requirement_set", str(root)),
            ("rig", str(getattr(_rig(self.config, root), "file", "") or "")),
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
