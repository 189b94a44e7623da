"""``dlsq report`` and ``dlsq export``: the report and the requirement exchange, from the record alone.

    dlsq report RESULTS [--out DIR] [--pdf]     report.html (and report.pdf) from a results.json
    dlsq export RESULTS --reqif FILE            the requirement set with verdicts and trace links as ReqIF

RESULTS is a results.json or an output folder holding one; it is read through
:func:`verification.record.seal.load_record` (its digest must match its content and its verdicts
must follow from its evidence, else exit 2 and nothing is written; a record without a digest needs
``--unverified``, and what is written from it is marked UNVERIFIED RECORD).  ``dlsq qualify`` renders its report
through :func:`render_record` too, so the report re-rendered from its results.json equals the
run's own outside the run-information block.  Also here: ``dlsq qualify --document FILE``
(document control, :mod:`verification.document_control`).
"""
from __future__ import annotations

import hashlib
import sys
from pathlib import Path

from dlsq.models.errors import InputError

__all__ = ["add_parsers", "render_record", "load_document_option", "mark_unverified_html", "mark_unverified_reqif",
           "UNVERIFIED_HELP", "PUBLIC_KEY_HELP", "load_checked", "load_records", "add_record_options",
           "unverified_note"]

#: ``--unverified`` of report, export and diff
UNVERIFIED_HELP = ("accept a results.json without a record digest (written before dlsq recorded one): its "
                   "content cannot be verified, and what is written from it is marked UNVERIFIED RECORD "
                   "(a digest that does not match its content is refused regardless)")
#: ``--public-key`` of report, export, diff and verify
PUBLIC_KEY_HELP = ("also require the record's Ed25519 signature (dlsq qualify --sign) to verify with this "
                   "public key (PEM; needs dlsq[sign]); refused otherwise")
_WHY_UNVERIFIED = ("results.json has no record digest (dlsq report --unverified): nothing shows that its content "
                   "is what dlsq qualify wrote; verdicts and values below are unverified")


def mark_unverified_html(html: str) -> str:
    """report.html marked UNVERIFIED RECORD: in its title and as a banner at the top of its body."""
    from dlsq.verification.record.seal import UNVERIFIED_MARK

    html = html.replace("<title>", f"<title>{UNVERIFIED_MARK}: ", 1)
    banner = (f'<div class="unverified-record" role="alert" style="border:3px solid #b00020;color:#b00020;'
              f'padding:0.5em 1em;margin:0 0 1em;font-weight:bold">{UNVERIFIED_MARK}: {_WHY_UNVERIFIED}</div>\n')
    at = html.find("<body>")
    if at < 0:                         # never an unmarked rendering
        return banner + html
    at += len("<body>")
    return html[:at] + "\n" + banner + html[at:].lstrip("\n")


def mark_unverified_reqif(text: str) -> str:
    """The ReqIF document marked UNVERIFIED RECORD: in its header's comment and title."""
    from dlsq.verification.record.seal import UNVERIFIED_MARK

    note = f"{UNVERIFIED_MARK} (results.json without a record digest, exported with --unverified): "
    marked = text.replace("<COMMENT>", f"<COMMENT>{note}", 1).replace("<TITLE>", f"<TITLE>{UNVERIFIED_MARK}: ", 1)
    if marked == text:                 # never an unmarked export
        head, sep, rest = text.partition("?>")
        marked = f"{head}{sep}\n<!-- {note.strip()} -->{rest}" if sep else f"<!-- {note.strip()} -->\n{text}"
    return marked


def render_record(record: dict, *, rendered_from: str | None = None) -> str:
    """report.html of a results.json document, exactly as read back from the file."""
    from dlsq.output import read_back
    from dlsq.reports import render_html

    return render_html(read_back(record), rendered_from=rendered_from)


def load_document_option(path, issues: list, warnings: list) -> tuple[dict | None, dict]:
    """``--document FILE`` for ``dlsq qualify``: (the document-control data or None, the extra
    input {path: SHA-256} through which its content enters the configuration ID)."""
    if path is None:
        return None, {}
    from dlsq.verification.record.document_control import load_document
    from dlsq.verification.record.identity import relpath

    try:
        doc = load_document(path, warnings=warnings)
    except InputError as exc:
        issues += exc.issues
        return None, {}
    doc["file"] = relpath(path)
    return doc, {str(path): hashlib.sha256(Path(path).read_bytes()).hexdigest()}


def add_parsers(sub) -> None:
    rp = sub.add_parser("report", help="render report.html from a results.json (or an output folder) alone")
    rp.add_argument("results", metavar="RESULTS", help="results.json or the output folder holding it")
    rp.add_argument("--out", default=None, metavar="DIR",
                    help="output folder (default: the folder of RESULTS)")
    rp.add_argument("--pdf", action="store_true",
                    help="also print report.pdf with headless Chromium (when installed)")
    add_record_options(rp)
    rp.set_defaults(func=_cmd_report)

    ex = sub.add_parser("export", help="export the requirement set with verdicts and trace links (ReqIF)")
    ex.add_argument("results", metavar="RESULTS", help="results.json or the output folder holding it")
    ex.add_argument("--reqif", required=True, metavar="FILE", help="ReqIF 1.2 file to write (.reqif)")
    add_record_options(ex)
    ex.set_defaults(func=_cmd_export)


def _results_path(given: str) -> Path:
    p = Path(given)
    return p / "results.json" if p.is_dir() else p


def _write_file(path: Path, data: bytes) -> None:
    """Write one file atomically (temporary file beside it, then rename); other files stay."""
    import os
    import tempfile

    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.tmp-", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _out_folder(given: str | None, default: Path) -> Path:
    out = Path(given) if given is not None else default
    if out.exists() and not out.is_dir():
        raise InputError.single("--out", None, "--out", "output path exists and is not a folder", str(out),
                                "a folder (created if missing)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError.single("--out", None, "--out", f"cannot create the folder: {exc.strerror or exc}",
                                str(out), "a folder in a writable place") from None
    return out


def add_record_options(parser) -> None:
    """``--unverified`` and ``--public-key`` of the commands that read a record."""
    parser.add_argument("--unverified", action="store_true", help=UNVERIFIED_HELP)
    parser.add_argument("--public-key", default=None, metavar="PUB", help=PUBLIC_KEY_HELP)


def load_records(paths, args, command: str) -> tuple[list, list]:
    """(the records at ``paths``, read as :func:`load_checked` reads one, every problem of every
    path in one ``InputError``; the paths of those without a digest, warned about on stderr)."""
    from dlsq.verification.record.seal import UNSEALED

    issues, docs, unsealed = [], [], []
    for given in paths:
        try:
            doc, state = load_checked(args, results=given)
            docs.append(doc)
            if state == UNSEALED:
                unsealed.append(given)
        except InputError as exc:
            issues += exc.issues
    if issues:
        raise InputError(issues)
    for given in unsealed:
        _warn_unverified(command, given)
    return docs, unsealed


def unverified_note(unsealed: list) -> str:
    """The first line of a text output from records without a digest ('' when there are none)."""
    from dlsq.verification.record.seal import UNVERIFIED_MARK

    return f"{UNVERIFIED_MARK}: {', '.join(map(str, unsealed))} without a record digest\n" if unsealed else ""


def load_checked(args, *, results=None, **kw) -> tuple[dict, str]:
    """``seal.load_record`` of ``results`` (default ``args.results``) and, with
    ``args.public_key``, its signature."""
    from dlsq.verification.record.seal import load_record

    results = args.results if results is None else results
    record, state = load_record(results, unverified=args.unverified, **kw)
    if getattr(args, "public_key", None) is not None:
        from dlsq.signing import check_signature

        check_signature(record, _results_path(results), args.public_key)
    return record, state


def _warn_unverified(command: str, path) -> None:
    from dlsq.verification.record.seal import UNVERIFIED_MARK

    print(f"dlsq {command}: warning: {path}: no record digest; its content cannot be verified (--unverified): "
          f"the output is marked {UNVERIFIED_MARK}", file=sys.stderr)


def _cmd_report(args, argv) -> int:
    from dlsq.verification.record.seal import UNSEALED, UNVERIFIED_MARK

    src = _results_path(args.results)
    record, state = load_checked(args)
    out = _out_folder(args.out, src.parent)
    sha = hashlib.sha256(src.read_bytes()).hexdigest()
    seal = (f"{UNVERIFIED_MARK}, no record digest" if state == UNSEALED
            else f"record digest {record['record_digest']} verified")
    html = render_record(record, rendered_from=f"{src.name} (SHA-256 {sha}; {seal})")
    if state == UNSEALED:
        _warn_unverified("report", src)
        html = mark_unverified_html(html)
    html = html.encode("utf-8")
    try:
        _write_file(out / "report.html", html)
    except OSError as exc:
        raise InputError.single(out / "report.html", None, "--out", f"could not write: {exc.strerror or exc}",
                                str(out), "a writable folder") from None
    names = ["report.html"]
    if args.pdf:
        from dlsq.reports.pdf import PdfUnavailable, print_pdf

        try:
            print_pdf(out / "report.html", out / "report.pdf")
            names.append("report.pdf")
        except PdfUnavailable as exc:
            print(f"wrote report.html to {out}")
            print(f"dlsq report: --pdf: {exc}", file=sys.stderr)
            return 2
    print(f"wrote {', '.join(names)} to {out}")
    return 0


def _cmd_export(args, argv) -> int:
    from dlsq.reports.reqif import reqif_document

    from dlsq.verification.record.seal import UNSEALED

    record, state = load_checked(args)
    target = Path(args.reqif)
    if target.is_dir() or not target.parent.is_dir():
        raise InputError.single(target, None, "--reqif", "cannot write a file here", str(target),
                                "a file path in an existing folder")
    text = reqif_document(record)
    if state == UNSEALED:
        _warn_unverified("export", _results_path(args.results))
        text = mark_unverified_reqif(text)
    try:
        target.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError.single(target, None, "--reqif", f"could not write: {exc.strerror or exc}", str(target),
                                "a writable file path") from None
    n = len(record.get("requirements") or ())
    print(f"wrote {n} requirement(s) with verdicts and trace links to {target} (ReqIF 1.2)")
    return 0
