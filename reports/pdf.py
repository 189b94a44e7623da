"""Printing a report (or sweep.html) to PDF with headless Chromium (``dlsq report --pdf``).

The page's own print stylesheet decides the layout (page size from the printer settings, A4 or US
letter; page numbers and the document number in the margin boxes).  No network: the page is a
local file with no external resources, and Chromium runs with background networking disabled.
"""
from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

__all__ = ["PdfUnavailable", "chromium", "print_pdf", "CHROMIUM_FLAGS"]

#: headless, sandbox-free (containers), no network of its own
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-quic", "--no-first-run", "--disable-component-update", "--disable-sync",
                  "--no-pdf-header-footer")


class PdfUnavailable(RuntimeError):
    """No usable headless browser, or it produced no PDF."""


def chromium() -> str | None:
    """The Chromium (or Chrome) executable on PATH, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        exe = shutil.which(name)
        if exe:
            return exe
    return None


def print_pdf(html_path, pdf_path, *, timeout: float = 180.0) -> Path:
    """Print the local page ``html_path`` to ``pdf_path``; raises :class:`PdfUnavailable`."""
    exe = chromium()
    if exe is None:
        raise PdfUnavailable("no headless Chromium found (install Debian's `chromium` package, "
                             "or print report.html from any browser)")
    src, dst = Path(html_path).resolve(), Path(pdf_path).resolve()
    with tempfile.TemporaryDirectory(prefix="dlsq-chromium-") as profile, \
            open(Path(profile) / "chromium.log", "w") as log:
        try:
            subprocess.run([exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}/p", f"--print-to-pdf={dst}",
                            src.as_uri()], stdout=log, stderr=subprocess.STDOUT, timeout=timeout, check=False)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise PdfUnavailable(f"{exe} failed: {exc}") from None
        if not dst.is_file() or dst.read_bytes()[:5] != b"%PDF-":
            log.flush()
            tail = (Path(profile) / "chromium.log").read_text(errors="replace")[-500:]
            raise PdfUnavailable(f"{exe} wrote no PDF: {tail.strip() or 'no output'}")
    return dst
