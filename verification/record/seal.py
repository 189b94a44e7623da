"""The seal of a qualification record: ``record_digest``, and what a reader checks before it
renders, exports or compares a results.json.

**Canonical form** (the contract; README.md, "Record digest").  The digest is the SHA-256 (hex,
lower case) of the record's canonical JSON text, without the ``record_digest`` key itself (and
``record_signature``, the optional signature of the digest: ``dlsq.signing``)::

    body = {k: v for k, v in record.items() if k not in ("record_digest", "record_signature")}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    record_digest = hashlib.sha256(text.encode("ascii")).hexdigest()

i.e. keys sorted (by code point) at every level, no white space, every non-ASCII character as a
``\\uXXXX`` escape, numbers as Python's ``json`` writes them (an integer in decimal; a float as
``float.__repr__``, the shortest text that reads back as the same double: ``0.1``, ``2.0``,
``1e-07``), no NaN or infinity (results.json has none).  The text is a function of the parsed
content alone: the file's layout (indentation, key order, the final newline) is not part of it,
so an auditor recomputes the digest from ``json.load`` of the file with the lines above.  A key
given twice in one object is refused when a record is read (parsers disagree on which one counts).

:func:`load_record` is how ``dlsq report``, ``dlsq export``, ``dlsq diff`` and ``dlsq qualify
--baseline`` read a record: the structure checks of ``diff.load_results``, then the digest
(a record without one is refused unless ``unverified``), then :mod:`verification.record.crosscheck`
(each verdict against its worst value, criterion, certificate, waiver and children).  Any
problem is an :class:`InputError` naming the file (exit code 2).
"""
from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

from dlsq.models.errors import InputError

__all__ = ["DIGEST_KEY", "SIGNATURE_KEY", "SEAL_KEYS", "canonical_text", "record_digest", "place_digest", "reseal",
           "check_digest", "load_record", "VERIFIED", "UNSEALED", "TAMPERED", "UNVERIFIED_MARK"]

#: The record's own digest (a top-level key of results.json, right after ``configuration_id``).
DIGEST_KEY = "record_digest"
#: The signature of the digest (``dlsq qualify --sign``, ``dlsq.signing``), right after it.
SIGNATURE_KEY = "record_signature"
#: The keys that are not part of the canonical text: the seal itself.
SEAL_KEYS = frozenset({DIGEST_KEY, SIGNATURE_KEY})
#: :func:`check_digest`'s results.
VERIFIED, UNSEALED = "verified", "unsealed"
#: :func:`load_record`'s state of a record whose digest does not match (only with ``tampered=True``:
#: ``dlsq verify`` re-derives such a record to show what was changed).
TAMPERED = "tampered"
#: How a rendering of a record without a digest (``--unverified``) is marked.
UNVERIFIED_MARK = "UNVERIFIED RECORD"

_HEX64 = re.compile(r"[0-9a-f]{64}")


def canonical_text(record: dict) -> str:
    """The canonical JSON text of ``record`` without its ``record_digest`` and ``record_signature``
    (module docstring)."""
    body = {k: v for k, v in record.items() if k not in SEAL_KEYS} if SEAL_KEYS & record.keys() else record
    return json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def record_digest(record: dict) -> str:
    """SHA-256 (hex) of :func:`canonical_text`."""
    return hashlib.sha256(canonical_text(record).encode("ascii")).hexdigest()


def place_digest(record: dict, digest: str) -> dict:
    """A new dict: ``record`` with ``record_digest`` = ``digest`` placed right after
    ``configuration_id`` (first when the record has none); other keys keep their order."""
    out: dict = {}
    if "configuration_id" in record:
        out["configuration_id"] = record["configuration_id"]
    out[DIGEST_KEY] = digest
    if SIGNATURE_KEY in record:
        out[SIGNATURE_KEY] = record[SIGNATURE_KEY]
    for k, v in record.items():
        if k not in out:
            out[k] = v
    return out


def reseal(record: dict) -> dict:
    """``record`` with its digest recomputed over its present content.  What ``dlsq qualify``
    writes is sealed once; this is for tools and test fixtures that build a record themselves."""
    return place_digest(record, record_digest(record))


def _duplicate_keys(text: str) -> tuple[list[str], object]:
    """(keys given twice in one object of the JSON ``text``, each once; the parsed document)."""
    seen: list[str] = []

    def hook(pairs):
        keys = [k for k, _ in pairs]
        if len(keys) != len(set(keys)):
            found: set = set()
            for k in keys:
                if k in found and k not in seen:
                    seen.append(k)
                found.add(k)
        return dict(pairs)

    def constant(name):
        raise _NonFinite(name)

    doc = json.loads(text, object_pairs_hook=hook, parse_constant=constant)
    return seen, doc


class _NonFinite(ValueError):
    """NaN or Infinity in a record (never written by dlsq: JSON has neither)."""


def check_digest(doc: dict, path) -> str:
    """:data:`VERIFIED` when ``doc``'s ``record_digest`` matches its content, :data:`UNSEALED`
    when it has none; raises ``InputError`` for a digest that does not match (the record was edited
    after it was written) or is not a SHA-256 hex digest."""
    if DIGEST_KEY not in doc:
        return UNSEALED
    given = doc[DIGEST_KEY]
    if not (isinstance(given, str) and _HEX64.fullmatch(given)):
        raise InputError.single(path, None, DIGEST_KEY, "not a SHA-256 digest", given,
                                "64 lower-case hex digits, as dlsq qualify writes them")
    actual = record_digest(doc)
    if actual != given:
        raise InputError.single(
            path, None, DIGEST_KEY,
            "the record's digest does not match its content: the file was edited after dlsq qualify wrote it",
            f"recorded {given}, content {actual}",
            "the record exactly as dlsq qualify wrote it (re-run dlsq qualify, or dlsq verify to re-derive it)")
    return VERIFIED


def load_record(path, *, unverified: bool = False, option: str | None = "--unverified",
                cross: bool = True, tampered: bool = False) -> tuple[dict, str]:
    """(the results.json document at ``path`` -- the file or the output folder holding it --,
    :data:`VERIFIED` or :data:`UNSEALED`), after the structure checks, the digest and the
    cross-check.  A record without a digest is refused unless ``unverified`` (the caller then marks
    what it writes as :data:`UNVERIFIED_MARK`; ``option``: the flag that accepts it, named in the
    message, or None where there is none); a digest that does not match, a key given twice and
    an inconsistent record are refused always (``cross=False``: not cross-checked; ``dlsq verify``
    lists the inconsistencies and re-derives; ``tampered=True``: a digest that does not match gives
    the state :data:`TAMPERED` instead, for ``dlsq verify`` to re-derive).  Raises ``InputError``."""
    from dlsq.verification.record.crosscheck import cross_check
    from dlsq.verification.record.diff import load_results

    doc = load_results(path)
    p = Path(path)
    p = p / "results.json" if p.is_dir() else p
    try:
        twice, again = _duplicate_keys(p.read_text(encoding="utf-8"))
    except _NonFinite as exc:
        raise InputError.single(p, None, "<json>", "a non-finite number (not JSON, never written by dlsq)", str(exc),
                                "finite numbers only (null where a value is undefined)") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:   # read a moment ago: changed under us
        raise InputError.single(p, None, "<file>", f"cannot be read: {exc}", None, "a readable UTF-8 file") from None
    if again != doc:                   # the digest is checked on what the structure checks saw
        raise InputError.single(p, None, "<file>", "changed while it was being read", None,
                                "a record no other process is writing")
    if twice:
        raise InputError.single(p, None, twice[0], "a key given twice in one object (readers disagree on "
                                "which one counts)", ", ".join(twice[:5]), "each key once, as dlsq qualify writes it")
    try:
        state = check_digest(doc, p)
    except InputError as exc:
        if not (tampered and exc.issues[0].message.startswith("the record's digest does not match")):
            raise
        state = TAMPERED
    if state == UNSEALED and not unverified:
        raise InputError.single(
            p, None, DIGEST_KEY, "the record has no digest (written by a dlsq that did not seal its records "
            "yet, or the field was removed): its content cannot be verified", None,
            "a record written by dlsq qualify with a record_digest, or " + (
                f"{option} to accept it (the output is then marked {UNVERIFIED_MARK})" if option else
                "a baseline re-created by this dlsq (dlsq diff --unverified compares an old one, marked "
                f"{UNVERIFIED_MARK})"))
    if cross:
        cross_check(doc, p)
    return doc, state
