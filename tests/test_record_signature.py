"""Signed records (``dlsq qualify --sign KEY``, ``--public-key PUB``): a signature by a key the
writer holds, checked against a public key the reader holds (dlsq.signing)."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("cryptography")
from cryptography.hazmat.primitives import serialization  # noqa: E402
from cryptography.hazmat.primitives.asymmetric import ed25519  # noqa: E402

from dlsq.cli import main  # noqa: E402
from dlsq.output import json_text  # noqa: E402
from dlsq.verification.record.seal import record_digest  # noqa: E402

from sealing import edit_record, read_record, requirement  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _keys(folder: Path, name: str) -> tuple[Path, Path]:
    key = ed25519.Ed25519PrivateKey.generate()
    private, public = folder / f"{name}.pem", folder / f"{name}.pub.pem"
    private.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                          serialization.NoEncryption()))
    public.write_bytes(key.public_key().public_bytes(serialization.Encoding.PEM,
                                                     serialization.PublicFormat.SubjectPublicKeyInfo))
    return private, public


@pytest.fixture(scope="module")
def signed(tmp_path_factory):
    """(signed output folder, its private and public key files, another public key)."""
    base = tmp_path_factory.mktemp("signed")
    reqs = base / "reqs"
    reqs.mkdir()
    for rid in ("DLS-FRQ-003", "DLS-FRQ-006"):       # alone in their folder: without the parent link
        text = (ROOT / "requirements" / f"{rid}.yaml").read_text(encoding="utf-8")
        (reqs / f"{rid}.yaml").write_text(text.replace("derived_from: [DLS-SYS-001]\n", ""), encoding="utf-8")
    private, public = _keys(base, "writer")
    _, other = _keys(base, "other")
    out = base / "out"
    assert main(["qualify", "--requirements", str(reqs), "--samples", "4", "--out", str(out), "--quiet",
                 "--sign", str(private)]) == 1
    return out, private, public, other


@pytest.mark.slow
def test_signed_record_layout_and_signature(signed):
    out, _, public, _ = signed
    text = (out / "results.json").read_text(encoding="utf-8")
    doc = json.loads(text)
    assert list(doc)[:3] == ["configuration_id", "record_digest", "record_signature"]
    assert text == json_text(doc) + "\n"                        # laid out as the writer lays out any record
    assert record_digest(doc) == doc["record_digest"]          # the signature is not part of the digest
    sig = doc["record_signature"]
    assert sig["algorithm"] == "Ed25519" and sig["signed"] == "record_digest"
    key = serialization.load_pem_public_key(public.read_bytes())
    key.verify(bytes.fromhex(sig["value"]), doc["record_digest"].encode("ascii"))   # the documented check
    assert sig["public_key"] == key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw).hex()


@pytest.mark.slow
def test_signed_record_verifies_with_the_writers_key(signed, tmp_path, capsys):
    out, _, public, _ = signed
    assert main(["report", str(out), "--out", str(tmp_path / "r"), "--public-key", str(public)]) == 0
    assert main(["export", str(out), "--reqif", str(tmp_path / "x.reqif"), "--public-key", str(public)]) == 0
    assert main(["diff", str(out), str(out), "--public-key", str(public)]) == 0
    assert main(["verify", str(out), "--quiet", "--public-key", str(public)]) == 0
    assert "RE-DERIVED" in capsys.readouterr().out
    assert main(["report", str(out), "--out", str(tmp_path / "r2")]) == 0        # no key asked: digest only


def test_other_key_resealed_forgery_and_unsigned_record_are_refused(signed, tmp_path, capsys):
    out, _, public, other = signed
    assert main(["report", str(out), "--out", str(tmp_path / "r"), "--public-key", str(other)]) == 2
    err = capsys.readouterr().err
    assert f"record_signature: the signature does not verify with {other} (signed by another key" in err
    assert not (tmp_path / "r").exists()

    def harmless(doc):                 # a consistent edit, re-sealed: only the signature can tell
        requirement(doc, "DLS-FRQ-003")["title"] += " (edited)"

    forged = edit_record(out, tmp_path / "forged", harmless, reseal_it=True)
    assert main(["report", str(forged), "--out", str(tmp_path / "o")]) == 0        # the digest alone passes
    assert main(["diff", str(out), str(forged), "--public-key", str(public)]) == 2
    assert "by this key, but over other content" in capsys.readouterr().err
    assert main(["verify", str(forged), "--quiet", "--public-key", str(public)]) == 2

    def unsign(doc):
        del doc["record_signature"]

    unsigned = edit_record(out, tmp_path / "unsigned", unsign)
    assert read_record(unsigned)["record_digest"] == read_record(out)["record_digest"]   # still sealed
    assert main(["export", str(unsigned), "--reqif", str(tmp_path / "x.reqif"), "--public-key", str(public)]) == 2
    assert "record_signature: the record is not signed" in capsys.readouterr().err
    assert not (tmp_path / "x.reqif").exists()


def test_bad_signing_key_is_refused_before_any_work(signed, tmp_path, capsys):
    _, _, public, _ = signed
    out = tmp_path / "out"
    assert main(["qualify", "--out", str(out), "--sign", str(public), "--quiet"]) == 2     # a public key
    assert "--sign: not an unencrypted PEM private key" in capsys.readouterr().err and not out.exists()
    assert main(["qualify", "--out", str(out), "--sign", str(tmp_path / "none.pem"), "--quiet"]) == 2
    assert "cannot be read" in capsys.readouterr().err and not out.exists()
    garbage = tmp_path / "garbage.pem"
    shutil.copy(ROOT / "README.md", garbage)
    assert main(["report", str(tmp_path), "--public-key", str(garbage)]) == 2   # no results.json here either
