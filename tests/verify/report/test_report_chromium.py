"""The report page in a real headless Chromium (Debian's ``chromium``, driven by Playwright).

It renders, a full-page screenshot is taken and is not blank, every image loads (the inline GIF
and SVG data URIs as well as the inline SVG plots), no table or cell is cut off, the page asks
for nothing over the network, and the console stays free of errors. Nothing is skipped: without
Chromium the test fails and says how to install it.
"""

from __future__ import annotations

import io
import shutil
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _browse(page_path: Path, tmp_path: Path) -> dict[str, Any]:
    if not Path(CHROMIUM).exists():
        pytest.fail(
            f"{CHROMIUM} is missing: the report page must be tested in a real browser; "
            "install it with 'apt-get install -y chromium' (.ci/run does)"
        )
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.fail("playwright is missing: pip install -c constraints.txt -e '.[dev]'")
    console: list[tuple[str, str]] = []
    errors: list[str] = []
    requests: list[str] = []
    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            str(tmp_path / "profile"),  # --user-data-dir
            executable_path=CHROMIUM,
            headless=True,
            args=FLAGS,
            viewport={"width": 1280, "height": 900},
        )
        try:
            page = ctx.new_page()
            page.on("console", lambda m: console.append((m.type, m.text)))
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("requestfailed", lambda r: errors.append(f"request failed: {r.url}"))

            def route(r: Any) -> None:
                url = r.request.url
                if not url.startswith(("file:", "data:")):
                    requests.append(url)
                    r.abort()
                else:
                    r.continue_()

            page.route("**/*", route)
            page.goto(page_path.resolve().as_uri(), wait_until="load")
            images = page.evaluate(
                "() => Array.from(document.images).map(i => ({alt: i.alt, complete: i.complete,"
                " w: i.naturalWidth, h: i.naturalHeight, src: i.src.slice(0, 22)}))"
            )
            svgs = page.evaluate(
                "() => Array.from(document.querySelectorAll('svg')).map(s => {"
                " const b = s.getBoundingClientRect(); return [b.width, b.height]; })"
            )
            # a table or cell wider than the page or its column cuts off its content
            clipped = page.evaluate(
                "() => { const vw = document.documentElement.clientWidth; const out = [];"
                " for (const t of document.querySelectorAll('table')) {"
                "  if (t.getBoundingClientRect().right > vw + 0.5)"
                "   out.push('table: ' + t.rows[0].innerText.slice(0, 60)); }"
                " for (const c of document.querySelectorAll('td, th')) {"
                "  if (c.scrollWidth > c.clientWidth + 1) out.push('cell: ' + c.innerText); }"
                " return out; }"
            )
            title = page.title()
            banner = page.evaluate(
                "() => getComputedStyle(document.querySelector('.verdict')).backgroundColor"
            )
            shot = page.screenshot(full_page=True, path=str(tmp_path / "page.png"))
        finally:
            ctx.close()
    return {"console": console, "errors": errors, "requests": requests, "images": images,
            "svgs": svgs, "title": title, "shot": shot, "banner": banner, "clipped": clipped}


def _not_blank(png: bytes) -> None:
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    assert img.width >= 1000 and img.height > 3000, img.size
    small = img.resize((img.width // 8, img.height // 8))
    colours = small.getcolors(maxcolors=1 << 20)
    assert colours is not None and len(colours) > 50, "the screenshot is (nearly) one colour"
    histogram = img.convert("L").histogram()
    dark = sum(histogram[:128])
    assert dark > 0.002 * sum(histogram), "no text or drawing on the page"


def _check(result: dict[str, Any], min_images: int) -> None:
    assert result["errors"] == []
    assert [m for m in result["console"] if m[0] in ("error", "warning")] == []
    assert result["requests"] == []  # self-contained: nothing fetched
    assert result["clipped"] == []  # every column shows in full (the fuzz "reproduce" one)
    assert len(result["images"]) >= min_images
    for im in result["images"]:
        assert im["complete"] and im["w"] > 0 and im["h"] > 0, im
    assert result["svgs"] and all(w > 0 and h > 0 for w, h in result["svgs"])
    _not_blank(result["shot"])


def test_seeded_bug_page_renders_in_chromium(
    buggy: tuple[Path, Path, dict[str, Any]], tmp_path: Path
) -> None:
    _, out, data = buggy
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)  # the page must not need its artifacts folder: it is inline
    shutil.rmtree(copy / "artifacts")
    result = _browse(copy / "index.html", tmp_path)
    runs = [r for r in data["replay"]["runs"] if r["status"] == "run"]
    _check(result, min_images=2 * len(runs))  # a GIF and a timeline per replay
    assert result["title"] == "Safety report: pick_and_place"
    gifs = [im for im in result["images"] if im["src"].startswith("data:image/gif")]
    assert len(gifs) == len(runs)
    # the diagram, a timeline per counterexample and witness, the replay timelines
    timelines = sum(1 for p in data["properties"] + data["builtin"] if p["counterexample"])
    assert len(result["svgs"]) >= 1 + timelines


def test_bundled_page_with_perception_renders_in_chromium(
    bundled: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    out, data = bundled
    assert data["perception"]["status"] == "run"
    result = _browse(out / "index.html", tmp_path)
    _check(result, min_images=4)
    assert len(result["svgs"]) >= 3  # diagram, reliability diagram, confusion matrix, ...


def test_a_passing_report_with_open_items_shows_an_amber_banner_in_chromium(
    tmp_path: Path,
) -> None:
    """The banner's colour as the browser computes it from the stylesheet: a report whose
    verdict passes while anomalies are open and evidence is missing is not green."""
    from automaton import load
    from verify.report import build_report, write_report

    out = tmp_path / "r"
    data = build_report(load(Path(__file__).with_name("tiny.yaml")), out, fuzz_budget=0,
                        mutants=False)
    write_report(data, out)
    assert data["summary"]["verdict"] == "pass" and data["anomalies"] and data["not_run"]
    result = _browse(out / "index.html", tmp_path)
    assert result["banner"] == "rgb(255, 243, 224)"  # .verdict-open, not .verdict-pass's green
