"""The PDF a reviewer signs: every column's content is in its text, no table is wider than the
page, a running header and page numbers on every page, the package list in the appendix."""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from verify.report import write_report

weasyprint = pytest.importorskip("weasyprint", reason="the PDF needs taskvet[report-pdf]")


def _pdftotext(pdf: Path, *options: str) -> str:
    exe = shutil.which("pdftotext")
    if exe is None:
        pytest.skip("pdftotext is not installed (apt-get install poppler-utils)")
    return subprocess.run([exe, *options, str(pdf), "-"], capture_output=True, text=True,
                          timeout=120, check=True).stdout


@pytest.fixture(scope="module")
def pdf_of_buggy(
    buggy: tuple[Path, Path, dict[str, Any]], tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, dict[str, Any]]:
    _, out, data = buggy
    copy = tmp_path_factory.mktemp("pdf") / "report"
    shutil.copytree(out, copy)
    write_report(data, copy, pdf=True)
    return copy, data


def _squash(text: str) -> str:
    """Text without white space or hyphens: pdftotext joins a word broken across lines and
    drops a hyphen it takes for a hyphenation."""
    return "".join(text.split()).replace("-", "")


def test_pdf_text_has_every_column(pdf_of_buggy: tuple[Path, dict[str, Any]]) -> None:
    out, data = pdf_of_buggy
    text = _squash(_pdftotext(out / "report.pdf"))
    for row in data["traceability"]["rows"]:  # the matrix's evidence column, not clipped
        for cell in (row["hazard"], row["property"] or "", row["verdict"], row["evidence"]):
            assert _squash(str(cell)) in text, cell
    assert data["fuzzing"]["violations"]
    for v in data["fuzzing"]["violations"]:  # the fuzz table's reproduce column
        assert _squash(v["command"]) in text, v["command"]
    for h in data["hazards"]:
        assert _squash(h["residual_risk"]) in text
    for block in ("preparedby", "reviewedby", "approvedby"):
        assert block in text


def test_pdf_pages_have_a_header_numbers_and_the_appendix_last(
    pdf_of_buggy: tuple[Path, dict[str, Any]],
) -> None:
    out, data = pdf_of_buggy
    pages = _pdftotext(out / "report.pdf", "-layout").split("\f")
    pages = [p for p in pages if p.strip()]
    n = len(pages)
    header = f"{data['document']['id']} rev. {data['document']['revision']}"
    for k, page in enumerate(pages, start=1):
        assert header in page and f"page {k} of {n}" in page, k
    first_package = next(iter(data["reproducibility"]["dependencies"]))
    where = [k for k, p in enumerate(pages) if "Appendix: installed packages" in p]
    assert where and where[0] > n // 2  # the package list is at the end, not on pages 2-3
    assert all(first_package not in p.split() for p in pages[:3])


def _boxes(box: Any) -> Iterator[Any]:
    yield box
    for child in getattr(box, "children", []) or []:
        yield from _boxes(child)


def test_no_table_is_wider_than_the_page(pdf_of_buggy: tuple[Path, dict[str, Any]]) -> None:
    out, _ = pdf_of_buggy
    html = (out / "index.html").read_text()
    document = weasyprint.HTML(string=html, base_url=str(out)).render()
    tables = 0
    for number, page in enumerate(document.pages, start=1):
        box = page._page_box
        right = box.margin_width() - box.margin_right
        for b in _boxes(box):
            if type(b).__name__ == "TableBox":
                tables += 1
                assert b.position_x + b.margin_width() <= right + 0.5, (number, b.element_tag)
    assert tables > 10
