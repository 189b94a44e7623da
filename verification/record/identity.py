"""Configuration identity of a qualification run: what decides a verdict, hashed.

- :func:`configuration_id`: SHA-256 (hex) over the canonical JSON of the run's *configuration*:
  the content (SHA-256) and file name of every input file by role (rig, requirement, waiver,
  measured data, other), every ``--set`` override, the sample-count and seed overrides, and the
  software versions.  Timestamps, timings, the command line's output folder and file locations
  are not part of it, so the same inputs give the same ID wherever and whenever they are run,
  and any change of an input gives another.
- :func:`input_versions`: the version state of each input file (``tracked-clean``, ``modified``,
  ``untracked``, ``outside any repository``) from ``git`` in the file's own folder; the run is
  *dirty* when any input is not ``tracked-clean``.
- :func:`fingerprint`: SHA-256 over a requirement's normalised content (its text with white space
  collapsed, its criterion, its whole verification block and its ``derived_from`` links), so a
  reworded text or a changed limit is seen even when the ID stays the same, while re-flowing the
  YAML (folded vs literal text, key order, an option spelled out at its default) is not.

Nothing here decides a verdict; the functions read files only through ``git``.
"""
from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path

__all__ = ["configuration_id", "configuration_payload", "input_versions", "run_is_dirty", "fingerprint",
           "git_state", "relpath", "VERSION_STATES", "CLEAN"]

CLEAN = "tracked-clean"
#: The version states of an input file.
VERSION_STATES = (CLEAN, "modified", "untracked", "outside any repository")


def _canonical(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, default=str).encode()


def configuration_payload(*, inputs: dict, roles: dict, overrides, samples, seed, software: dict) -> dict:
    """The data :func:`configuration_id` hashes (also written to results.json for audit).

    ``inputs``: path -> SHA-256; ``roles``: path -> role (``rig``, ``requirement``, ``waiver``,
    ``data``, ``input``).  Files are identified by role, file name and content, not by where they
    lie, so running from another folder keeps the ID."""
    files = sorted([roles.get(p, "input"), Path(p).name, sha] for p, sha in inputs.items())
    return {"files": files, "overrides": [[str(k), v] for k, v in overrides],
            "samples": samples, "seed": seed, "software": dict(sorted(software.items()))}


def configuration_id(payload: dict) -> str:
    """SHA-256 hex digest of the canonical JSON of :func:`configuration_payload`."""
    return hashlib.sha256(_canonical(payload)).hexdigest()


# ---------------------------------------------------------------------------------------------
# version state


def _git(folder: Path, *args) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(folder), *args], capture_output=True, text=True, timeout=20)


def _states_in_repo(root: Path, files: list[Path]) -> dict:
    """path -> state for files inside the work tree ``root`` (two git calls per repository)."""
    rel = [str(f.relative_to(root)) for f in files]
    tracked = _git(root, "ls-files", "-z", "--", *rel)
    status = _git(root, "status", "--porcelain=v1", "-z", "--untracked-files=all", "--", *rel)
    if tracked.returncode != 0 or status.returncode != 0:
        return {}
    known = set(filter(None, tracked.stdout.split("\0")))
    changed = {}
    for entry in filter(None, status.stdout.split("\0")):
        if len(entry) > 3 and entry[2] == " ":
            changed[entry[3:]] = entry[:2]
    out = {}
    for f, r in zip(files, rel):
        if r not in known:
            out[f] = "untracked"
        elif r in changed:
            out[f] = "modified"
        else:
            out[f] = CLEAN
    return out


def input_versions(paths) -> dict:
    """``{path: {"state", "repository", "commit"}}`` for each input path (as given).

    ``state`` is one of :data:`VERSION_STATES`; ``repository``/``commit`` are the work tree's top
    folder and HEAD (``None`` outside a repository).  Without a usable ``git`` every file is
    "outside any repository"; never raises."""
    out = {str(p): {"state": VERSION_STATES[3], "repository": None, "commit": None} for p in paths}
    tops: dict[Path, Path | None] = {}
    by_root: dict[Path, list[tuple[str, Path]]] = {}
    try:
        for p in paths:
            f = Path(p).resolve()
            if f.parent not in tops:
                top = _git(f.parent, "rev-parse", "--show-toplevel")
                ok = top.returncode == 0 and top.stdout.strip()
                tops[f.parent] = Path(top.stdout.strip()).resolve() if ok else None
            if tops[f.parent] is not None:
                by_root.setdefault(tops[f.parent], []).append((str(p), f))
        for root, items in by_root.items():
            head = _git(root, "rev-parse", "HEAD")
            commit = head.stdout.strip() if head.returncode == 0 else None
            states = _states_in_repo(root, [f for _, f in items]) if commit else {}
            for key, f in items:     # a repository without commits tracks nothing yet
                out[key] = {"state": states.get(f, "untracked"), "repository": str(root), "commit": commit}
    except (OSError, subprocess.SubprocessError):
        pass                         # no usable git: what is known so far stands
    return out


def run_is_dirty(versions: dict) -> bool:
    """A run is dirty when any input is not tracked-clean."""
    return any(v.get("state") != CLEAN for v in versions.values())


def git_state(folder: Path) -> dict:
    """Version state of the git work tree holding ``folder``: {'commit', 'dirty', 'state'}.

    ``state`` is "clean", "dirty" or "not under version control"; never an error.  The
    per-file state of the inputs is :func:`input_versions`."""
    outside = {"commit": None, "dirty": None, "state": "not under version control"}
    try:
        head = _git(folder, "rev-parse", "HEAD")
        if head.returncode != 0:
            return outside
        status = _git(folder, "status", "--porcelain", "--untracked-files=no")
        dirty = bool(status.stdout.strip()) if status.returncode == 0 else None
        return {"commit": head.stdout.strip(), "dirty": dirty,
                "state": "dirty" if dirty else "clean" if dirty is not None else "unknown"}
    except (OSError, subprocess.SubprocessError):
        return outside


def relpath(p) -> str:
    """``p`` relative to the working folder when under it, else absolute."""
    p = Path(p).resolve()
    try:
        return str(p.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


# ---------------------------------------------------------------------------------------------
# requirement fingerprint


def _plain(x):
    if hasattr(x, "model_dump"):
        return _plain(x.model_dump())
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return x
    if isinstance(x, (int, float)):
        return float(x)            # 5 and 5.0 are the same limit
    if hasattr(x, "__dict__") and not isinstance(x, type):
        return {k: _plain(v) for k, v in vars(x).items() if not k.startswith("_")}
    return str(x)


def fingerprint(req) -> str:
    """SHA-256 hex over the requirement's normalised text, criterion, verification block and links."""
    v = _plain(getattr(req, "verification", None)) or {}
    content = {
        "text": " ".join(str(getattr(req, "text", "")).split()),
        "criterion": v.get("criterion") if isinstance(v, dict) else None,
        "verification": v,
        "links": sorted(str(p) for p in (getattr(req, "derived_from", ()) or ())),
    }
    return hashlib.sha256(_canonical(content)).hexdigest()
