"""``dlsq report`` and ``dlsq export``: the report and the requirement exchange, from the record alone.

    dlsq report RESULTS [--out DIR] [--pdf]     report.html (and report.pdf) from a results.json
    dlsq export RESULTS --reqif FILE            the requirement set with verdicts and trace links as ReqIF

RESULTS is a results.json or an output folder holding one.  ``dlsq qualify`` renders its report
through :func:`render_record` too, so the report re-rendered from its results.json equals the
run's own outside the run-information block.  Also here: ``dlsq qualify --document FILE``
(document control, :mod:`verification.document_control`).
"""
from __future__ import annotations

import hashlib
import sys
from pathlib import Path

from dlsq.models.errors import InputError

__all__ = ["add_parsers", "render_record", "load_document_option"]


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
    rp.set_defaults(func=_cmd_report)

    ex = sub.add_parser("export", help="export the requirement set with verdicts and trace links (ReqIF)")
    ex.add_argument("results", metavar="RESULTS", help="results.json or the output folder holding it")
    ex.add_argument("--reqif", required=True, metavar="FILE", help="ReqIF 1.2 file to write (.reqif)")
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


def _cmd_report(args, argv) -> int:
    from dlsq.verification.record.diff import load_results

    src = _results_path(args.results)
    record = load_results(args.results)
    out = _out_folder(args.out, src.parent)
    sha = hashlib.sha256(src.read_bytes()).hexdigest()
    html = render_record(record, rendered_from=f"{src.name} (SHA-256 {sha})").encode("utf-8")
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

    from dlsq.verification.record.diff import load_results

    record = load_results(args.results)
    target = Path(args.reqif)
    if target.is_dir() or not target.parent.is_dir():
        raise InputError.single(target, None, "--reqif", "cannot write a file here", str(target),
                                "a file path in an existing folder")
    text = reqif_document(record)
    try:
        target.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError.single(target, None, "--reqif", f"could not write: {exc.strerror or exc}", str(target),
                                "a writable file path") from None
    n = len(record.get("requirements") or ())
    print(f"wrote {n} requirement(s) with verdicts and trace links to {target} (ReqIF 1.2)")
    return 0
