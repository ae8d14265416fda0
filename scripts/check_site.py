"""The documentation site as a person sees it: every page opened in headless Chromium.

``mkdocs build --strict`` checks the sources (links, references, docstrings); it does not
see the pages as a browser draws them. This script serves a built site on 127.0.0.1,
opens every page in Debian's Chromium (:class:`viz.headless.HeadlessChromium`) and fails
on

* a broken image: an ``<img>`` of the site that does not decode (missing or not an image),
  or any file of the site that a page requests and the server does not have;
* an empty page: less than ``--min-text-chars`` characters of text in the page's main
  content besides its first heading;
* a JavaScript error: an uncaught exception or a ``console.error`` in the page.

Images from other hosts are listed and not judged (the check runs without a network).

Run: ``python scripts/check_site.py SITE_DIR`` (a built site, e.g. ``mkdocs build
--site-dir SITE_DIR``) or ``python scripts/check_site.py --build`` (builds the site into
a temporary folder first). Exit code 0: every page is whole; 1: a problem (one line per
problem, naming the page); 2: bad input (no such site, no Chromium).
"""

from __future__ import annotations

import argparse
import functools
import http.server
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from viz.headless import BrowserError, HeadlessChromium, find_chromium  # noqa: E402

MIN_TEXT_CHARS = 40
"""Fewest characters of main-content text, first heading aside, of a page that is not empty."""
SETTLE_S = 0.3
"""Wait after a page's load event for its late scripts (s)."""
SKIPPED_PAGES = ("404.html",)
"""Pages a reader reaches only by a wrong address (mkdocs' own 404 page)."""

# main content: Material's article, else <main>, else the body; the text of its first
# heading left out; the images of the whole page, each decoded (lazy ones made eager)
_PAGE_PROBE = """(async () => {
  const main = document.querySelector('.md-content article')
    || document.querySelector('main') || document.body;
  let text = main ? main.innerText.trim() : '';
  const h1 = main ? main.querySelector('h1') : null;
  if (h1) text = text.replace(h1.innerText.trim(), '').trim();
  const images = await Promise.all(Array.from(document.images).map(async (img) => {
    img.loading = 'eager';
    let ok = true;
    try { await img.decode(); } catch (e) { ok = false; }
    return {src: img.currentSrc || img.src, ok: ok && img.naturalWidth > 0};
  }));
  return {text_chars: text.length, images: images, origin: location.origin};
})()"""


@dataclass
class PageReport:
    """What one page showed: its problems and the off-site images not judged."""

    page: str
    problems: list[str] = field(default_factory=list)
    off_site_images: list[str] = field(default_factory=list)


def site_pages(site_dir: Path) -> list[str]:
    """The site's pages as paths below its root ('' for the home page, 'guide/env/')."""
    pages = []
    for html in sorted(site_dir.rglob("*.html")):
        rel = html.relative_to(site_dir).as_posix()
        if rel in SKIPPED_PAGES:
            continue
        pages.append(rel[: -len("index.html")] if rel.endswith("index.html") else rel)
    return pages


class _Handler(http.server.SimpleHTTPRequestHandler):
    """Serves the site and remembers each request it could not answer (4xx, 5xx)."""

    failures: list[tuple[str, int, str]]  # set per server: (path, status, referring page)

    def log_message(self, format: str, *args: object) -> None:  # noqa: A002 (the base's name)
        """Quiet: the failures are kept, the rest is noise."""

    def send_response(self, code: int, message: str | None = None) -> None:
        if code >= 400:
            self.failures.append((self.path, code, self.headers.get("Referer", "")))
        super().send_response(code, message)


@contextmanager
def serve(site_dir: Path) -> Iterator[tuple[str, list[tuple[str, int, str]]]]:
    """Serve ``site_dir`` on 127.0.0.1 (a free port): (base URL, the failed requests)."""
    failures: list[tuple[str, int, str]] = []
    handler = type("Handler", (_Handler,), {"failures": failures})
    server = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(handler, directory=str(site_dir))
    )
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/", failures
    finally:
        server.shutdown()
        server.server_close()
        thread.join()


def _js_errors(events: list[dict]) -> list[str]:
    """The uncaught exceptions and console errors among DevTools events."""
    errors = []
    for event in events:
        params = event.get("params", {})
        if event.get("method") == "Runtime.exceptionThrown":
            details = params.get("exceptionDetails", {})
            text = details.get("exception", {}).get("description") or details.get("text", "")
            errors.append(f"JavaScript error: {text.splitlines()[0] if text else details}")
        elif event.get("method") == "Runtime.consoleAPICalled" and params.get("type") == "error":
            args = " ".join(str(a.get("value", a.get("description"))) for a in params["args"])
            errors.append(f"JavaScript console.error: {args[:300]}")
    return errors


def check_page(
    browser: HeadlessChromium, base_url: str, page: str, min_text_chars: int = MIN_TEXT_CHARS
) -> PageReport:
    """Open ``page`` (a path below ``base_url``) and report what a reader would see wrong."""
    report = PageReport(page or "/")
    start = len(browser.events)
    try:
        browser.open(base_url + page)
    except BrowserError as exc:
        report.problems.append(f"does not load: {exc}")
        return report
    time.sleep(SETTLE_S)
    probe = browser.evaluate(_PAGE_PROBE)  # also reads the events that came meanwhile
    report.problems.extend(_js_errors(browser.events[start:]))
    if probe["text_chars"] < min_text_chars:
        report.problems.append(
            f"empty page: {probe['text_chars']} characters of text besides the title "
            f"(at least {min_text_chars})"
        )
    for image in probe["images"]:
        if not image["src"].startswith(probe["origin"] + "/"):
            report.off_site_images.append(image["src"])
        elif not image["ok"]:
            report.problems.append(f"broken image: {image['src'][len(probe['origin']) :]}")
    return report


def check_site(
    site_dir: Path, min_text_chars: int = MIN_TEXT_CHARS, chromium: str | None = None
) -> list[PageReport]:
    """Every page of the built ``site_dir`` in one headless Chromium; a report per page
    (files the pages requested and the site lacks are problems of the requesting page)."""
    pages = site_pages(site_dir)
    with serve(site_dir) as (base_url, failures), HeadlessChromium(chromium) as browser:
        reports = [check_page(browser, base_url, page, min_text_chars) for page in pages]
    by_url = {base_url + r.page.lstrip("/"): r for r in reports}
    for path, status, referer in failures:
        report = by_url.get(referer)
        line = f"missing file: {urlsplit(path).path} (HTTP {status})"
        if report is None:
            reports.append(PageReport(referer or "(no page)", [line]))
        elif not any(urlsplit(path).path in p for p in report.problems):
            report.problems.append(line)
    return reports


def build_site(site_dir: Path) -> None:
    """``mkdocs build --strict`` of this repository into ``site_dir``."""
    subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "--site-dir", site_dir],
        cwd=REPO,
        check=True,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("site_dir", nargs="?", type=Path, help="a built site (mkdocs build)")
    parser.add_argument("--build", action="store_true", help="build the site first")
    parser.add_argument("--min-text-chars", type=int, default=MIN_TEXT_CHARS)
    args = parser.parse_args(argv)
    if args.min_text_chars < 0:
        print(f"check_site: --min-text-chars must be >= 0, got {args.min_text_chars}")
        return 2
    if find_chromium() is None:
        print("check_site: no Chromium (install Debian's 'chromium' or set $CHROMIUM)")
        return 2
    with tempfile.TemporaryDirectory(prefix="stewart-site-") as tmp:
        site_dir = args.site_dir
        if args.build:
            site_dir = site_dir or Path(tmp) / "site"
            build_site(site_dir)
        if site_dir is None or not (site_dir / "index.html").is_file():
            print(f"check_site: {site_dir} is not a built site (no index.html); give --build")
            return 2
        t0 = time.perf_counter()
        try:
            reports = check_site(site_dir, args.min_text_chars)
        except BrowserError as exc:
            print(f"check_site: {exc}")
            return 2
        wall_s = time.perf_counter() - t0
    problems = [(r.page, p) for r in reports for p in r.problems]
    for page, problem in problems:
        print(f"{page}: {problem}")
    off_site = sorted({src for r in reports for src in r.off_site_images})
    if off_site:
        print(f"not judged (off-site images, no network): {', '.join(off_site)}")
    pages = sum(1 for r in reports if r.page != "(no page)")
    if problems:
        print(f"check_site: {len(problems)} problem(s) on {pages} pages ({wall_s:.1f} s)")
        return 1
    print(
        f"check_site: {pages} pages, no broken image, empty page or JavaScript error "
        f"({wall_s:.1f} s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
