"""The documentation site in Chromium, served over HTTP as a reader would host it: no console errors on
the home page, a tutorial and an API page, the tutorial's figures load, and search finds a function."""

from __future__ import annotations

import functools
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

import pytest


class _Quiet(SimpleHTTPRequestHandler):
    def log_message(self, *args: object) -> None:  # no request log on the test output
        pass


@pytest.fixture(scope="module")
def served(site):
    folder, _ = site
    handler = functools.partial(_Quiet, directory=str(folder))
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()


def _open(browser, url):
    page = browser.new_page()
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("requestfailed", lambda r: errors.append(f"failed: {r.url}"))
    page.goto(url, wait_until="load")
    return page, errors


@pytest.mark.parametrize(
    "path", ["index.html", "tutorials/t1_world_and_sensors.html", "api/xfuzzy.html", "method.html", "formats.html"]
)
def test_pages_open_without_console_errors(browser, served, path):
    page, errors = _open(browser, f"{served}/{path}")
    page.wait_for_timeout(300)
    assert "xfuzzy" in page.title()
    if path.startswith("tutorials/"):
        widths = page.eval_on_selector_all(".jupyter-wrapper img", "els => els.map(e => e.naturalWidth)")
        assert widths and all(w > 0 for w in widths), widths
    page.close()
    assert errors == [], errors


def test_search_finds_a_function(browser, served):
    page, errors = _open(browser, f"{served}/index.html")
    page.fill("input.md-search__input", "write_model_card")  # the header's search box (desktop width)
    page.wait_for_selector(".md-search-result__item", timeout=10_000)
    assert "write_model_card" in page.inner_text(".md-search-result")
    page.close()
    assert errors == [], errors
