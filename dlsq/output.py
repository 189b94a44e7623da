"""Atomic writing of the output folder (``--out``): all files appear together or not at all.

The files are written into a fresh temporary folder beside the target, then swapped in with
renames, so a failed run leaves no partial output and never half-overwrites a previous report.
Linux has no portable atomic exchange of two directories; the two renames below are each atomic
and a failure between them restores the previous folder.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

from dlsq.models.errors import InputError

__all__ = ["write_output", "check_output_dir", "sha256_bytes", "OUTPUT_FILES", "json_text", "json_text_awaiting",
           "AwaitedJson", "read_back"]

#: The files a qualification writes; a target folder holding anything else is not replaced.
OUTPUT_FILES = frozenset({"results.json", "junit.xml", "report.html"})


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


#: one-line encoder of scalars and flat arrays (the C encoder: ``indent`` would select the slow
#: pure-Python one for the whole document)
_LINE = json.JSONEncoder(allow_nan=False, separators=(", ", ": "))
_NESTED = (dict, list, tuple)


def json_text(obj, indent: int = 2) -> str:
    """``obj`` as JSON (no NaN/inf: ValueError), objects and nested arrays indented ``indent`` per
    level, each array of scalars on one line.  ``json.loads`` of it equals ``obj`` (keys in order);
    only the layout differs from ``json.dumps(obj, indent=indent)``, at a tenth of its cost on a
    results.json of a few MB (most of which is flat arrays of plot evidence)."""
    out: list[str] = []

    def emit(o, level: int) -> None:
        if isinstance(o, dict):
            if not o:
                out.append("{}")
                return
            if not all(isinstance(k, str) for k in o):
                # json's own key conversion (numbers, booleans, None) for the rare non-string key
                o = json.loads(_LINE.encode(o))
            pad = "\n" + " " * (indent * (level + 1))
            out.append("{")
            for j, (k, v) in enumerate(o.items()):
                out.append(("," if j else "") + pad + _LINE.encode(k) + ": ")
                emit(v, level + 1)
            out.append("\n" + " " * (indent * level) + "}")
        elif isinstance(o, (list, tuple)):
            if not any(isinstance(v, _NESTED) for v in o):
                out.append(_LINE.encode(o))
                return
            pad = "\n" + " " * (indent * (level + 1))
            out.append("[")
            for j, v in enumerate(o):
                out.append(("," if j else "") + pad)
                emit(v, level + 1)
            out.append("\n" + " " * (indent * level) + "]")
        else:
            out.append(_LINE.encode(o))

    emit(obj, 0)
    return "".join(out)


class _NotPlain(Exception):
    """A value :func:`read_back` does not copy itself (the JSON round trip decides it)."""


_SCALARS = frozenset({str, int, float, bool, type(None)})
_FLOATS = frozenset({float})


def _plain_copy(o):
    t = type(o)
    if t is dict:
        out = {}
        for k, v in o.items():
            if type(k) is not str:
                raise _NotPlain
            out[k] = _plain_copy(v)
        return out
    if t is list or t is tuple:
        kinds = set(map(type, o))
        if kinds == _FLOATS:                           # a flat float array, the bulk of a record
            if not math.isfinite(sum(o)):              # a NaN or inf (or an overflowing sum): decided below
                raise _NotPlain
            return list(o)
        if kinds <= _SCALARS:
            if float in kinds and not all(math.isfinite(x) for x in o if type(x) is float):
                raise _NotPlain
            return list(o)
        return [_plain_copy(v) for v in o]
    if t is float:
        if not math.isfinite(o):
            raise _NotPlain
        return o
    if t in _SCALARS:
        return o
    if isinstance(o, float):                           # numpy.float64: JSON writes float's own repr
        v = float(float.__repr__(o))
        if not math.isfinite(v):
            raise _NotPlain
        return v
    raise _NotPlain


def read_back(obj):
    """``json.loads(json.dumps(obj, allow_nan=False))``: what reading ``obj`` back from its JSON file
    gives (tuples as lists, every container a new one), without writing and parsing the text where
    the result is the same: containers of plain ``str``/``int``/``float``/``bool``/``None`` with
    string keys and finite floats are copied directly (float text round-trips exactly; a float
    subclass such as ``numpy.float64`` becomes the float its repr reads back as).  Anything else (a
    non-string key, a NaN or inf, another subclass, a cycle) takes the round trip itself, with its
    result or its error."""
    try:
        return _plain_copy(obj)
    except (_NotPlain, RecursionError):
        return json.loads(json.dumps(obj, allow_nan=False))


#: the stand-in for an output's SHA-256 while its content is being made (:func:`json_text_awaiting`)
_AWAITED = "0" * 64
#: the stand-in for the record's own digest (``record_digest``) until the output's SHA-256 is known
_DIGEST_AWAITED = "record-digest-pending-" + "-" * 42


def json_text_awaiting(record: dict, name: str) -> "AwaitedJson":
    """Start encoding ``record`` while this process makes the output ``name`` (the report, whose
    own SHA-256 the record then carries): a forked child encodes the record with a stand-in for
    that SHA-256 and for the record's own digest, and its canonical text (``verification.record.
    seal``, of the record as read back from its JSON) with the same stand-in; then it waits.
    :meth:`AwaitedJson.finish` sends it the SHA-256 (through a pipe), the child puts it in the
    stand-in's one place in each text, hashes the canonical text and puts that ``record_digest``
    in its own stand-in's place (right after ``configuration_id``), and sends back the finished
    text: the serial part is a few milliseconds and the canonical text never crosses the pipe.
    The same text as ``json_text`` of the finished, sealed record; where fork is unavailable, the
    child fails or a stand-in is not found exactly once, ``finish`` encodes the finished record
    itself.  ``record`` must not change until ``finish`` (but for the digest it sets)."""
    return AwaitedJson(record, name)


def _texts(staged: dict) -> tuple[str, str]:
    """(results.json's text with the digest stand-in, the canonical text the digest is taken of)."""
    from dlsq.verification.record.seal import canonical_text, place_digest

    return json_text(place_digest(staged, _DIGEST_AWAITED)), canonical_text(read_back(staged))


def _prepared(staged: dict):
    """What :func:`_sealed` needs once the output's SHA-256 is known, computed before it is: the
    text cut at its two stand-ins, and the SHA-256 of the canonical text up to its stand-in (with
    the rest), so that only the rest is hashed then.  None where a stand-in is not found exactly
    once (then the caller encodes the record itself)."""
    text, canonical = _texts(staged)
    data = canonical.encode("ascii")
    stand_in = _LINE.encode(_AWAITED).encode("ascii")
    at = data.find(stand_in)
    if at < 0 or data.find(stand_in, at + 1) >= 0:
        return None
    head = hashlib.sha256(memoryview(data)[:at])
    tail = memoryview(data)[at + len(stand_in):]
    marks = {_LINE.encode(_AWAITED): "sha", _LINE.encode(_DIGEST_AWAITED): "digest"}
    if any(text.count(m) != 1 for m in marks):
        return head, tail, None
    cuts = sorted((text.index(m), m) for m in marks)
    pieces, pos = [], 0
    for i, m in cuts:
        pieces += [text[pos:i], marks[m]]
        pos = i + len(m)
    pieces.append(text[pos:])
    return head, tail, pieces


def _sealed(prepared, sha: str) -> tuple[str | None, str | None]:
    """(the finished text or None, the record's digest or None) from :func:`_prepared`."""
    if prepared is None:
        return None, None
    head, tail, pieces = prepared
    value = _LINE.encode(sha)
    h = head.copy()
    h.update(value.encode("ascii"))
    h.update(tail)
    digest = h.hexdigest()
    if pieces is None:
        return None, digest
    fill = {"sha": value, "digest": _LINE.encode(digest)}
    return "".join(fill.get(p, p) if i % 2 else p for i, p in enumerate(pieces)), digest


def _receive(read_end: int, write_end: int) -> str:
    """In the child: the line the parent sends (its SHA-256); EOFError when it sends none."""
    os.close(write_end)                               # EOF once the parent closes its end
    data = b""
    while not data.endswith(b"\n"):
        chunk = os.read(read_end, 256)
        if not chunk:
            raise EOFError("the output's SHA-256 was not sent")
        data += chunk
    return data[:-1].decode("ascii")


class AwaitedJson:
    """See :func:`json_text_awaiting`; :meth:`cancel` ends the child when the output is not made.
    After :meth:`finish`, ``digest`` is the record's ``record_digest``."""

    def __init__(self, record: dict, name: str):
        from dlsq.forked import Forked

        self.record, self.name = record, name
        self.digest: str | None = None
        self._sha: str | None = None
        staged = dict(record)
        staged["outputs"] = {**record.get("outputs", {}), name: _AWAITED}
        parent = os.getpid()
        self._pipe = os.pipe()
        r, w = self._pipe

        def job():
            if os.getpid() == parent:                 # computed here (no fork, a failed child)
                return _sealed(_prepared(staged), self._sha)
            prepared = _prepared(staged)              # in the child, while the parent renders
            return _sealed(prepared, _receive(r, w))  # then the report's SHA-256 is awaited

        self._job = Forked(job)

    def finish(self, sha: str) -> str:
        """``json_text`` of the sealed record with ``record["outputs"][name] = sha`` (set on the
        record; the digest is ``self.digest``, not set on it)."""
        from dlsq.verification.record.seal import canonical_text, place_digest

        self._sha = sha
        r, w = self._pipe
        try:
            os.write(w, sha.encode("ascii") + b"\n")  # a few bytes: never blocks, even if the child died
        finally:
            os.close(w)
        try:
            text, digest = self._job.result()
        finally:
            os.close(r)
        self.record["outputs"] = {**self.record.get("outputs", {}), self.name: sha}
        if digest is None:
            digest = sha256_bytes(canonical_text(read_back(self.record)).encode("ascii"))
        self.digest = digest
        return text if text is not None else json_text(place_digest(self.record, digest))

    def cancel(self) -> None:
        r, w = self._pipe
        os.close(w)                                   # the waiting child reads EOF and leaves
        self._job.cancel()
        os.close(r)


def _as_bytes(content) -> bytes:
    return content.encode("utf-8") if isinstance(content, str) else bytes(content)


def _bad(message: str, value, expected: str = "a folder (created if missing) in a writable place") -> InputError:
    return InputError.single("--out", None, "--out", message, str(value), expected)


def check_output_dir(out_dir, allowed=OUTPUT_FILES) -> Path:
    """Refuse, before any computation, an ``--out`` that :func:`write_output` could not fill.

    The target must be a folder or creatable: not an existing file, not below a file, its nearest
    existing ancestor a folder where a folder can really be created (probed with a temporary
    folder, removed again: this catches read-only mounts, ``/proc`` and permissions even for
    root), and an existing target must hold only :data:`OUTPUT_FILES`.  Raises ``InputError``."""
    out = Path(out_dir)
    if not str(out_dir).strip():
        raise _bad("empty output path", out_dir)
    if out.exists() and not out.is_dir():
        raise _bad("output path exists and is not a folder", out)
    anc = out.absolute()
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise _bad(f"output path is inside a file ({anc} is not a folder)", out)
    if out.exists():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in allowed)
        if foreign:
            raise InputError.single("--out", None, "--out", "output folder holds other files; not replacing it",
                                    f"{out} ({', '.join(foreign[:5])})",
                                    f"an empty folder or one holding only {', '.join(sorted(allowed))}")
        anc = out.absolute().parent       # the swap renames the target inside its parent
    try:
        probe = tempfile.mkdtemp(prefix=".dlsq-probe-", dir=anc)
        os.rmdir(probe)
    except OSError as exc:
        raise _bad(f"cannot create the output folder in {anc}: {exc.strerror or exc}", out) from None
    return out


def write_output(out_dir, files: dict, allowed=OUTPUT_FILES) -> Path:
    """Write ``files`` (name -> str or bytes) as the whole content of ``out_dir``, atomically.

    Refuses (``InputError``) to replace an existing folder that holds files other than ``allowed``
    (default :data:`OUTPUT_FILES`; a sweep passes its own), so ``--out .`` cannot wipe a source tree.
    """
    out = Path(out_dir)
    if out.exists():
        if not out.is_dir():
            raise InputError.single("--out", None, "--out", "output path exists and is not a folder", str(out),
                                    "a folder (created if missing)")
        foreign = sorted(p.name for p in out.iterdir() if p.name not in allowed)
        if foreign:
            raise InputError.single("--out", None, "--out", "output folder holds other files; not replacing it",
                                    f"{out} ({', '.join(foreign[:5])})",
                                    f"an empty folder or one holding only {', '.join(sorted(allowed))}")
    parent = out.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=parent))
    try:
        for name, content in files.items():
            with open(tmp / name, "wb") as fh:
                fh.write(_as_bytes(content))
                fh.flush()
                os.fsync(fh.fileno())
        os.chmod(tmp, 0o755)
        old = None
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=parent))
            old.rmdir()
            os.rename(out, old)
        try:
            os.rename(tmp, out)
        except OSError:
            if old is not None:
                os.rename(old, out)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return out
