"""Ed25519 signatures of qualification records: ``dlsq qualify --sign KEY`` and ``--public-key PUB``
of ``dlsq report``, ``export``, ``diff`` and ``verify`` (optional: ``pip install "dlsq[sign]"``,
the ``cryptography`` package).

The digest (``record_digest``) shows a record was not edited after it was written -- by anyone
who can run ``dlsq``, a forger included, who can re-seal an edited record.  A signature shows who
wrote it: ``record_signature`` holds the Ed25519 signature, by a key the writer holds, of the 64
ASCII characters of ``record_digest``::

    "record_signature": {"algorithm": "Ed25519", "signed": "record_digest",
                         "public_key": "<32 bytes, hex>", "value": "<64 bytes, hex>"}

It is not part of the canonical text the digest is taken of (``verification.record.seal``).  The
embedded public key only says which key signed; a reader trusts a record when the signature
verifies with a public key *it* holds (``--public-key PUB``: a PEM file, e.g. ``openssl pkey -in
key.pem -pubout``), so a forger's own key is refused.  Keys are PEM files: an unencrypted PKCS#8
Ed25519 private key (``openssl genpkey -algorithm ed25519 -out key.pem``) and its
SubjectPublicKeyInfo public key.
"""
from __future__ import annotations

from pathlib import Path

from dlsq.models.errors import InputError
from dlsq.verification.record.seal import SIGNATURE_KEY   # results.json's key, right after record_digest

__all__ = ["SIGNATURE_KEY", "sign_option", "sign_text", "load_private_key", "load_public_key", "signature_block",
           "insert_signature", "check_signature"]

_INSTALL = 'the cryptography package: pip install "dlsq[sign]"'


def _serialization(option: str, path):
    try:
        from cryptography.hazmat.primitives import serialization
        from cryptography.hazmat.primitives.asymmetric import ed25519
    except ImportError:
        raise InputError.single(option, None, option, "signatures need the cryptography package, which is not "
                                "installed", str(path), _INSTALL) from None
    return serialization, ed25519


def _pem(option: str, path) -> bytes:
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise InputError.single(path, None, option, f"cannot be read: {exc.strerror or exc}", str(path),
                                "a readable PEM key file") from None
    if len(data) > 64 * 1024:
        raise InputError.single(path, None, option, "too large for a key file", f"{len(data)} bytes",
                                "a PEM key file of a few hundred bytes")
    return data


def sign_option(path, issues: list):
    """``dlsq qualify --sign KEY``: the private key, or None without the option; a problem is
    added to ``issues`` (reported with the other input problems, before any computation)."""
    if path is None:
        return None
    try:
        return load_private_key(path)
    except InputError as exc:
        issues += exc.issues
        return None


def sign_text(text: str, digest: str, key) -> str:
    """results.json's ``text`` signed with ``key`` (unchanged when ``key`` is None)."""
    return text if key is None else insert_signature(text, digest, signature_block(key, digest))


def load_private_key(path, option: str = "--sign"):
    """The Ed25519 private key of the PEM file ``path`` (``InputError`` naming it otherwise)."""
    serialization, ed25519 = _serialization(option, path)
    try:
        key = serialization.load_pem_private_key(_pem(option, path), password=None)
    except (ValueError, TypeError) as exc:
        raise InputError.single(path, None, option, f"not an unencrypted PEM private key ({exc})", None,
                                "an Ed25519 private key, e.g. from openssl genpkey -algorithm ed25519") from None
    if not isinstance(key, ed25519.Ed25519PrivateKey):
        raise InputError.single(path, None, option, f"not an Ed25519 key ({type(key).__name__})", None,
                                "an Ed25519 private key") from None
    return key


def load_public_key(path, option: str = "--public-key"):
    """The Ed25519 public key of the PEM file ``path`` (``InputError`` naming it otherwise)."""
    serialization, ed25519 = _serialization(option, path)
    try:
        key = serialization.load_pem_public_key(_pem(option, path))
    except (ValueError, TypeError) as exc:
        raise InputError.single(path, None, option, f"not a PEM public key ({exc})", None,
                                "an Ed25519 public key, e.g. from openssl pkey -in key.pem -pubout") from None
    if not isinstance(key, ed25519.Ed25519PublicKey):
        raise InputError.single(path, None, option, f"not an Ed25519 key ({type(key).__name__})", None,
                                "an Ed25519 public key") from None
    return key


def _raw(public_key) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return public_key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)


def signature_block(private_key, digest: str) -> dict:
    """``record_signature`` of the record whose ``record_digest`` is ``digest``."""
    return {"algorithm": "Ed25519", "signed": "record_digest", "public_key": _raw(private_key.public_key()).hex(),
            "value": private_key.sign(digest.encode("ascii")).hex()}


def insert_signature(text: str, digest: str, block: dict) -> str:
    """results.json's ``text`` (as ``output.json_text`` lays it out) with ``record_signature`` =
    ``block`` right after its ``record_digest``: the text ``json_text`` gives the signed record."""
    import json

    from dlsq.output import json_text

    inner = json_text({SIGNATURE_KEY: block})[2:-2]          # the key's lines, indented one level
    anchor = f'"record_digest": {json.dumps(digest)}'
    if text.count(anchor) != 1:
        raise ValueError("the record's digest is not found exactly once in its text")
    return text.replace(anchor, f"{anchor},\n{inner}", 1)


def check_signature(doc: dict, path, public_key_file) -> str:
    """Raise ``InputError`` unless ``doc`` carries an Ed25519 signature of its ``record_digest``
    that verifies with the public key of ``public_key_file``; returns that key (hex)."""
    from cryptography.exceptions import InvalidSignature

    key = load_public_key(public_key_file)
    block = doc.get(SIGNATURE_KEY)
    trusted = _raw(key).hex()
    if not isinstance(block, dict):
        raise InputError.single(path, None, SIGNATURE_KEY, "the record is not signed", None,
                                f"a record written by dlsq qualify --sign with the key of {public_key_file}")
    value, digest = block.get("value"), doc.get("record_digest")
    try:
        key.verify(bytes.fromhex(str(value)), str(digest).encode("ascii"))
    except (InvalidSignature, ValueError):
        who = block.get("public_key")
        by = "by another key" if who != trusted else "by this key, but over other content"
        raise InputError.single(path, None, SIGNATURE_KEY, f"the signature does not verify with {public_key_file} "
                                f"(signed {by}: re-sealed or forged after signing)", who,
                                f"a record signed with the private key of {public_key_file} (public key {trusted})"
                                ) from None
    return trusted
