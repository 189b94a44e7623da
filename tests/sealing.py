"""Test-fixture helpers that edit a results.json on disk -- and, only where a test says so, re-seal
it (recompute ``record_digest`` over the edited content, as a forger or a record-building tool
would).  ``dlsq qualify`` seals a record once; nothing in the suite itself re-seals an edited one."""
from __future__ import annotations

import json
from pathlib import Path

from dlsq.output import json_text
from dlsq.verification.record.seal import reseal

__all__ = ["read_record", "write_record", "edit_record", "requirement"]


def read_record(path) -> dict:
    p = Path(path)
    return json.loads((p / "results.json" if p.is_dir() else p).read_text(encoding="utf-8"))


def write_record(path, doc: dict, *, reseal_it: bool) -> Path:
    """Write ``doc`` as results.json at ``path`` (file or folder); ``reseal_it``: with its digest
    recomputed over ``doc`` (a record that passes the digest check), else as given."""
    p = Path(path)
    p = p / "results.json" if p.is_dir() else p
    p.write_text(json_text(reseal(doc) if reseal_it else doc) + "\n", encoding="utf-8")
    return p


def edit_record(src, dst, edit, *, reseal_it: bool = False) -> Path:
    """Copy the record at ``src`` to the folder ``dst`` with ``edit(doc)`` applied (in place), the
    old digest kept (``reseal_it=False``: an edit after writing) or recomputed."""
    doc = read_record(src)
    edit(doc)
    Path(dst).mkdir(parents=True, exist_ok=True)
    return write_record(Path(dst) / "results.json", doc, reseal_it=reseal_it)


def requirement(doc: dict, rid: str) -> dict:
    return next(r for r in doc["requirements"] if r["id"] == rid)
