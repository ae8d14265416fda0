"""scripts/check_site.py catches what a reader would see broken: a site of hand-made pages,
each with one defect, and a whole page beside them.

Needs Debian's Chromium, as tests/test_viz_browser.py (``STEWART_PIN_NO_BROWSER=1``
skips these tests on a machine that cannot have one).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import pytest
from PIL import Image

if os.environ.get("STEWART_PIN_NO_BROWSER") == "1":
    pytest.skip("STEWART_PIN_NO_BROWSER=1: browser tests skipped", allow_module_level=True)

from scripts import check_site  # noqa: E402

TEXT = "<p>" + "A page a reader can read, with enough words to count as content. " * 2 + "</p>"


def _page(body: str, head: str = "") -> str:
    return (
        '<!DOCTYPE html><html><head><meta charset="utf-8"><link rel="icon" href="data:,">'
        f"{head}</head><body><main><h1>Title</h1>{body}</main></body></html>"
    )


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """index (whole, with an image), and one page per defect."""
    root = tmp_path_factory.mktemp("site")
    png = io.BytesIO()
    Image.new("RGB", (4, 3), (200, 30, 30)).save(png, format="PNG")
    (root / "figure.png").write_bytes(png.getvalue())
    (root / "not-an-image.png").write_text("<html>a 200 answer that is no image</html>")
    pages = {
        "index.html": _page(TEXT + '<img src="figure.png" alt="a figure">'),
        "missing-image/index.html": _page(TEXT + '<img src="../absent.png" alt="gone">'),
        "bad-image/index.html": _page(TEXT + '<img src="../not-an-image.png" alt="bad">'),
        "lazy-missing/index.html": _page(TEXT + '<img loading="lazy" src="../lazy.png">'),
        "js-error/index.html": _page(TEXT + "<script>undefinedFunction();</script>"),
        "late-js-error/index.html": _page(
            TEXT + "<script>setTimeout(() => { throw new Error('late'); }, 50);</script>"
        ),
        "console-error/index.html": _page(TEXT + "<script>console.error('it broke');</script>"),
        "empty/index.html": _page(""),
        "missing-script/index.html": _page(TEXT, '<script src="../absent.js"></script>'),
        "404.html": _page(""),  # skipped: the page of a wrong address
    }
    for name, html in pages.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(html)
    return root


@pytest.fixture(scope="module")
def reports(site):
    return {r.page: r.problems for r in check_site.check_site(site)}


def test_every_page_is_opened_but_the_404_page(site):
    assert sorted(check_site.site_pages(site)) == sorted(
        [
            "",
            "bad-image/",
            "console-error/",
            "empty/",
            "js-error/",
            "late-js-error/",
            "lazy-missing/",
            "missing-image/",
            "missing-script/",
        ]
    )


def test_a_whole_page_passes(reports):
    assert reports["/"] == []


@pytest.mark.parametrize(
    "page, problem",
    [
        ("missing-image/", "broken image: /absent.png"),
        ("bad-image/", "broken image: /not-an-image.png"),
        ("lazy-missing/", "broken image: /lazy.png"),
        ("js-error/", "JavaScript error: ReferenceError: undefinedFunction is not defined"),
        ("late-js-error/", "JavaScript error: Error: late"),
        ("console-error/", "JavaScript console.error: it broke"),
        ("empty/", "empty page: 0 characters of text besides the title"),
        ("missing-script/", "missing file: /absent.js (HTTP 404)"),
    ],
)
def test_each_defect_is_reported_on_its_page(reports, page, problem):
    assert len(reports[page]) == 1, reports[page]
    assert reports[page][0].startswith(problem), reports[page]


def test_the_command_fails_on_a_defect_and_passes_a_whole_site(site, tmp_path, capsys):
    assert check_site.main([str(site)]) == 1
    out = capsys.readouterr().out
    assert "js-error/: JavaScript error" in out and "9 pages" in out
    whole = tmp_path / "whole"
    whole.mkdir()
    (whole / "index.html").write_text(_page(TEXT))
    assert check_site.main([str(whole)]) == 0
    assert "1 pages, no broken image, empty page or JavaScript error" in capsys.readouterr().out


def test_a_folder_without_a_site_is_a_one_line_error(tmp_path, capsys):
    assert check_site.main([str(tmp_path)]) == 2
    assert capsys.readouterr().out.strip() == (
        f"check_site: {tmp_path} is not a built site (no index.html); give --build"
    )
