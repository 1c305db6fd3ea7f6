"""Build the docs site and load every page in headless Chromium: report images that did not load, requests that
failed and broken links.

    python ci/check_site.py [--site DIR] [--no-build] [--screenshots DIR]

Builds the site (``mkdocs build --strict``) into ``--site`` (default: a temporary folder), serves it on
localhost and opens each page in headless Chromium (``chromium``, ``chromium-headless-shell`` or
``chromium-browser``, the OS package). The server adds a small script to every page it serves that, once the
page has loaded, lists the page's images that did not load; Chromium prints the page's DOM, which carries the
list. Every request the server could not answer (a missing image, stylesheet or script) is a failure of the
page that asked for it. Links are checked in the built HTML: every relative ``href`` and ``src`` must name a
file of the site, and every ``#anchor`` an ``id`` on its page. ``--screenshots DIR`` also writes one PNG per
page (1280 px wide). Exit status: 0 all good; 1 a failed image, request or link (each printed on its own line);
2 no Chromium found or the build failed.
"""

from __future__ import annotations

import argparse
import functools
import html.parser
import http.server
import json
import shutil
import subprocess
import sys
import tempfile
import threading
import urllib.parse
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BROWSERS = ("chromium", "chromium-headless-shell", "chromium-browser", "google-chrome")
MARK = "site-check-report"
PROBE = (
    "<script>window.addEventListener('load', function () {"
    "var bad = Array.from(document.images).filter(function (i) { return !(i.complete && i.naturalWidth > 0); })"
    ".map(function (i) { return i.getAttribute('src'); });"
    f"var pre = document.createElement('pre'); pre.id = '{MARK}';"
    "pre.textContent = JSON.stringify({images: document.images.length, broken: bad});"
    "document.body.appendChild(pre); });</script>"
)


class Links(html.parser.HTMLParser):
    """The ids, the relative link targets and the image sources of one HTML page."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if a.get("id"):
            self.ids.add(str(a["id"]))
        for key in ("href", "src"):
            value = a.get(key)
            if value and not urllib.parse.urlsplit(value).scheme and not value.startswith("//"):
                self.links.append(value)


def parse(page: Path) -> Links:
    links = Links()
    links.feed(page.read_text(encoding="utf-8"))
    return links


def broken_links(site: Path) -> list[str]:
    """Every relative link of the site's pages that names no file, or an anchor that its page lacks."""
    pages = {p: parse(p) for p in site.rglob("*.html")}
    problems = []
    for page, links in pages.items():
        for link in links.links:
            parts = urllib.parse.urlsplit(link)
            path = urllib.parse.unquote(parts.path)
            base = site if path.startswith("/") else page.parent  # 404.html links from the site's root
            target = (base / path.lstrip("/")).resolve() if path else page
            if target.is_dir():
                target = target / "index.html"
            if not target.is_file():
                problems.append(f"{page.relative_to(site)}: broken link {link}")
            elif parts.fragment and target.suffix == ".html":
                ids = pages[target].ids if target in pages else parse(target).ids
                if parts.fragment not in ids:
                    problems.append(f"{page.relative_to(site)}: missing anchor {link}")
    return problems


class Handler(http.server.SimpleHTTPRequestHandler):
    """Serves the site, adds the image probe to each page and records every request it cannot answer."""

    failed: list[str] = []

    def log_message(self, format: str, *args: object) -> None:  # noqa: A002  (the base class's name)
        pass

    def send_error(self, code: int, message: str | None = None, explain: str | None = None) -> None:
        referer = self.headers.get("Referer", "")
        self.failed.append(f"{urllib.parse.urlsplit(referer).path or '?'}: {code} for {self.path}")
        super().send_error(code, message, explain)

    def do_GET(self) -> None:
        path = Path(self.translate_path(self.path))
        if path.is_dir():
            path = path / "index.html"
        if path.suffix != ".html" or not path.is_file():
            return super().do_GET()
        body = path.read_text(encoding="utf-8").replace("</body>", PROBE + "</body>").encode()
        self.send_response(200)
        self.send_header("Content-Type", "text/html; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)


def browser() -> str | None:
    for name in BROWSERS:
        found = shutil.which(name)
        if found:
            return found
    return None


def load(chromium: str, url: str, screenshot: Path | None) -> dict:
    """The probe's report for one page (``{"images": n, "broken": [src, ...]}``), after Chromium loaded it."""
    flags = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars"]
    flags += ["--virtual-time-budget=10000", "--window-size=1280,1600"]
    out = subprocess.run([*flags, "--dump-dom", url], capture_output=True, text=True, timeout=120)
    if screenshot is not None:
        subprocess.run([*flags, f"--screenshot={screenshot}", url], capture_output=True, timeout=120)
    start = out.stdout.find(f'<pre id="{MARK}">')
    if start < 0:
        return {"images": 0, "broken": [], "error": f"no report (Chromium exit {out.returncode})"}
    text = out.stdout[start:].split(">", 1)[1].split("</pre>", 1)[0]
    return json.loads(html.unescape(text))


def main(argv: list[str] | None = None) -> int:
    args_ = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    args_.add_argument("--site", type=Path, default=None, help="the site folder (default: a temporary one)")
    args_.add_argument("--no-build", action="store_true", help="check --site as it is")
    args_.add_argument("--screenshots", type=Path, default=None, help="write one PNG per page here")
    args = args_.parse_args(argv)
    chromium = browser()
    if chromium is None:
        print(f"check_site: no Chromium found ({', '.join(BROWSERS)}): apt-get install chromium", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        site = (args.site or Path(tmp) / "site").resolve()
        if not args.no_build:
            build = subprocess.run(["mkdocs", "build", "--strict", "--site-dir", str(site)], cwd=ROOT)
            if build.returncode != 0:
                return 2
        problems = broken_links(site)
        server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Handler, directory=str(site)))
        threading.Thread(target=server.serve_forever, daemon=True).start()
        base = f"http://127.0.0.1:{server.server_address[1]}/"
        if args.screenshots:
            args.screenshots.mkdir(parents=True, exist_ok=True)
        pages = sorted(p.relative_to(site) for p in site.rglob("index.html"))
        images = 0
        for page in pages:
            name = page.parent.as_posix() if page.parent != Path(".") else "home"
            shot = args.screenshots / (name.replace("/", "_") + ".png") if args.screenshots else None
            report = load(chromium, base + page.parent.as_posix() + "/", shot)
            images += report["images"]
            problems += [f"{page.parent}/: image did not load: {src}" for src in report["broken"]]
            if "error" in report:
                problems.append(f"{page.parent}/: {report['error']}")
        server.shutdown()
        problems += Handler.failed
    for line in problems:
        print(line)
    print(f"check_site: {len(pages)} pages, {images} images, {len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
