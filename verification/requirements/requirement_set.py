"""What a qualification qualified: the requirement set, measured against the set the rig declares.

A rig file declares its requirement set with ``requirements:`` (``models.rig``): ``shipped`` (the
Nam & Hong (2002) set, ``dlsq.paper_requirements``; the shipped rigs say so) or a folder relative
to the rig file.  Rule for a user rig: declare the folder of its requirements; a rig that declares
none is qualified against whatever set is given, and every record says "the rig declares no
requirement set".

:func:`describe` gives the ``requirement_set`` block of results.json (also in the JUnit suite
properties, the report's summary and the CLI's overall line):

- ``name``, ``path``, ``count``, ``fingerprint``: the set qualified; the fingerprint is a SHA-256
  over the sorted ``ID:fingerprint`` lines of its requirements (``verification.identity.fingerprint``),
  so two sets with the same documents have the same fingerprint wherever they lie;
- ``declared``: the rig's set (``source``, ``path``, ``count``, ``fingerprint``), ``None`` when the rig
  declares none, or ``{"source", "error"}`` when it cannot be read;
- ``partial``: the rig declares a set and not every requirement of it was qualified with the
  content the rig's set gives it (``of_declared`` of ``declared.count`` were); ``outside_declared``
  and ``changed`` list the IDs not in the rig's set and those whose content differs from it;
- ``synthetic``: some evidence comes from measured data marked ``synthetic: true``
  (``verification.data``); ``synthetic_requirements`` names them;
- ``words``: the qualifiers of the overall verdict, from :func:`qualifiers`.

The words on the overall line come from :func:`qualifiers` (``partial: 2 of the rig's 16
requirements``, ``synthetic data: DLS-VAL-001``).
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

from dlsq.verification.record import identity as _identity

__all__ = ["set_fingerprint", "describe", "qualifiers", "set_text", "declared_folder"]


def set_fingerprint(requirements) -> str:
    """SHA-256 hex over the sorted ``ID:fingerprint`` lines of the requirements."""
    lines = sorted(f"{r.id}:{_identity.fingerprint(r)}" for r in requirements)
    return hashlib.sha256("\n".join(lines).encode("utf-8")).hexdigest()


def declared_folder(rig) -> Path | None:
    """The folder of the requirement set ``rig`` declares (None: it declares none)."""
    from dlsq.models.rig import SHIPPED_SET

    declared = getattr(rig, "requirements", None)
    if declared is None:
        return None
    if declared == SHIPPED_SET:
        from dlsq.verification.requirements.loader import SHIPPED_REQUIREMENTS_DIR

        return SHIPPED_REQUIREMENTS_DIR
    return Path(declared)


def _set_path(requirements) -> str | None:
    files = [str(Path(p).resolve()) for p in dict(getattr(requirements, "files", {}) or {})]
    if not files:
        return None
    common = os.path.commonpath([os.path.dirname(f) for f in files])
    return _identity.relpath(common)


def describe(rig, requirements, *, declared_set=None) -> dict:
    """The ``requirement_set`` record (module docstring).  ``declared_set``: the rig's set when the
    caller has it loaded already (else it is loaded from the rig's declaration)."""
    from dlsq.models.errors import InputError
    from dlsq.models.rig import SHIPPED_SET

    reqs = tuple(requirements)
    path = _set_path(requirements)
    out: dict = {"name": path or "(requirements given in memory)", "path": path, "count": len(reqs),
                 "fingerprint": set_fingerprint(reqs), "declared": None, "partial": False,
                 "of_declared": None, "outside_declared": [], "changed": []}
    folder = declared_folder(rig)
    if folder is not None:
        source = SHIPPED_SET if getattr(rig, "requirements", None) == SHIPPED_SET else _identity.relpath(folder)
        try:
            if declared_set is None:
                from dlsq.verification.requirements.loader import load_requirements

                declared_set = load_requirements(folder)
        except InputError as exc:
            out["declared"] = {"source": source, "path": _identity.relpath(folder),
                               "error": f"the rig's requirement set cannot be read: {exc.issues[0].format()}"}
            out["partial"] = True      # the whole of the rig's set cannot be confirmed
        else:
            theirs = {r.id: _identity.fingerprint(r) for r in declared_set}
            mine = {r.id: _identity.fingerprint(r) for r in reqs}
            same = [i for i in theirs if mine.get(i) == theirs[i]]
            out["declared"] = {"source": source, "path": _identity.relpath(folder), "count": len(theirs),
                               "fingerprint": set_fingerprint(tuple(declared_set))}
            out["of_declared"] = len(same)
            out["partial"] = len(same) < len(theirs)
            out["outside_declared"] = sorted(set(mine) - set(theirs))
            out["changed"] = sorted(i for i in mine if i in theirs and mine[i] != theirs[i])
    synthetic = sorted(r.id for r in reqs
                       if getattr(getattr(r.verification, "data", None), "synthetic", False))
    out["synthetic"] = bool(synthetic)
    out["synthetic_requirements"] = synthetic
    out["words"] = qualifiers(out)       # what the overall verdict says with it (overall line, report, JUnit)
    return out


def qualifiers(block: dict | None) -> list[str]:
    """The words the overall verdict carries: ``partial: k of the rig's N requirements``,
    ``synthetic data: IDs``, or that the rig declares no set / cannot be read."""
    if not block:
        return []
    words = []
    d = block.get("declared")
    if d is None:
        words.append("the rig declares no requirement set")
    elif "error" in d:
        words.append("partial: the rig's requirement set cannot be read")
    elif block.get("partial"):
        words.append(f"partial: {block['of_declared']} of the rig's {d['count']} requirements")
    else:
        words.append(f"complete: all {d['count']} of the rig's requirements")
    extra = block.get("outside_declared") or []
    if d is not None and "error" not in d and extra:
        words.append(f"{len(extra)} not in the rig's set")
    if block.get("synthetic"):
        words.append(f"synthetic data: {', '.join(block.get('synthetic_requirements') or [])}")
    return words


def set_text(block: dict | None) -> str:
    """``requirement set NAME (n requirements, fingerprint 12 hex)``."""
    if not block:
        return ""
    n = block.get("count", 0)
    return (f"requirement set {block.get('name')} ({n} requirement{'s' if n != 1 else ''}, "
            f"fingerprint {str(block.get('fingerprint', ''))[:12]})")
