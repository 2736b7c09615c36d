"""Headless Chromium for browser tests: Debian's ``chromium`` driven by Playwright's Python API.

Playwright's own browser download cannot work here; the project's bootstrap installs Debian's chromium
(``ros2_ws/bootstrap.sh``). Where it could not, `chromium_or_skip` skips the test with the reason.
"""
from __future__ import annotations

import contextlib
import os
import shutil
from typing import Iterator

import pytest

CANDIDATES = ("chromium", "chromium-browser", "google-chrome")


def chromium_path() -> str | None:
    env = os.environ.get("GT_CHROMIUM")
    if env and os.access(env, os.X_OK):
        return env
    for name in CANDIDATES:
        p = shutil.which(name)
        if p:
            return p
    return None


def chromium_or_skip() -> str:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError as exc:  # pragma: no cover - the lock pins playwright
        pytest.skip(f"Playwright is not installed ({exc}); run `make bootstrap`")
    path = chromium_path()
    if path is None:
        pytest.skip("no Chromium on this machine: the bootstrap could not install Debian's `chromium` "
                    "(apt-get install chromium), so the browser test cannot run here")
    return path


@contextlib.contextmanager
def browser_page(path: str, width: int = 1500, height: int = 1100) -> Iterator[object]:
    """A Playwright page in headless Chromium; closed on exit."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=path, args=["--no-sandbox", "--headless=new",
                                                           "--disable-gpu", "--disable-dev-shm-usage"])
        try:
            page = b.new_page(viewport={"width": width, "height": height})
            yield page
        finally:
            b.close()


def rows(page, source: str) -> int:
    """Rows the page's Bokeh ColumnDataSource ``source`` holds (the browser side of the data)."""
    return int(page.evaluate(f"() => Bokeh.documents[0].get_model_by_name('{source}').data.t.length"))


def newest_t(page, source: str) -> float:
    """The newest time stamp the page's source ``source`` holds (-inf if empty)."""
    return float(page.evaluate(f"() => {{ const t = Bokeh.documents[0].get_model_by_name('{source}').data.t; "
                               "return t.length ? Math.max(...t) : -Infinity; }"))


def wait_page_ready(page, timeout_ms: int = 30000) -> None:
    page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                           "Bokeh.documents[0].get_model_by_name('src_signals') !== null", timeout=timeout_ms)
