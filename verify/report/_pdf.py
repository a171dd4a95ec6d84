"""``report.pdf``: the page printed by WeasyPrint (``pip install 'taskvet[report-pdf]'``).

WeasyPrint is imported here only; the page it prints is ``index.html`` itself (every image is
inline, so no file is fetched).
"""

from __future__ import annotations

import importlib
from pathlib import Path

from automaton.errors import TaskvetError


class PDFError(TaskvetError):
    """The PDF cannot be written; the message says what to install."""


def require_weasyprint() -> None:
    """Raise :class:`PDFError` unless WeasyPrint and its system libraries load."""
    try:
        importlib.import_module("weasyprint")
    except ImportError as exc:
        raise PDFError(
            f"taskvet: error: --pdf needs WeasyPrint ({exc}); install it with "
            "pip install 'taskvet[report-pdf]' (and Pango: apt-get install libpango-1.0-0 "
            "libpangoft2-1.0-0)"
        ) from None
    except OSError as exc:  # the package is there but a system library is missing
        raise PDFError(
            f"taskvet: error: --pdf: WeasyPrint cannot load its libraries ({exc}); "
            "apt-get install libpango-1.0-0 libpangoft2-1.0-0"
        ) from None


def write_pdf(html: str, base: Path, target: Path) -> None:
    """Print ``html`` (the report page) to ``target``."""
    require_weasyprint()
    weasyprint = importlib.import_module("weasyprint")
    weasyprint.HTML(string=html, base_url=str(base)).write_pdf(str(target))
