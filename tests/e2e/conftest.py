"""Fixtures of the dashboard's end-to-end tests: a real ``relocate serve`` on a free
loopback port (the ``Server`` of tests/api/conftest.py), headless Chromium (the system's
``/usr/bin/chromium`` through Playwright, never a downloaded browser) and a page that
records every request it makes.

Without Playwright or Chromium the tests fail under ``CI=true`` (.ci/run installs
Chromium) and are skipped, with the reason, elsewhere.
"""

from __future__ import annotations

import os
from pathlib import Path

import httpx2
import pytest
from e2e_support import Browser, start_server

from api.ui.screenshot import CHROMIUM


def _missing() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "Playwright is not installed (pip install -e '.[test]')"
    if not Path(CHROMIUM).is_file():
        return f"no Chromium at {CHROMIUM} (apt-get install chromium)"
    return None


@pytest.fixture(scope="session")
def playwright():
    """Playwright's sync API for the session; fails under CI, skips elsewhere, when
    Playwright or the system Chromium is missing."""
    reason = _missing()
    if reason:
        if os.environ.get("CI", "").lower() not in ("", "0", "false", "no"):
            pytest.fail(f"{reason}: the dashboard's browser tests must run in CI",
                        pytrace=False)
        pytest.skip(reason)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        yield pw


@pytest.fixture(scope="session")
def server(tmp_path_factory, playwright):
    """One server without a token for the session's tests (killed at the end)."""
    s = start_server(tmp_path_factory.mktemp("e2e-server"))
    yield s
    s.kill()


@pytest.fixture
def api(server):
    """An HTTP client of the session's server."""
    with httpx2.Client(base_url=server.url, timeout=30) as c:
        yield c


@pytest.fixture
def browser(playwright, tmp_path):
    """A Browser of this test; at the end, no request may have left 127.0.0.1 and no
    JavaScript error may have happened."""
    b = Browser(playwright, tmp_path / "profile", viewport={"width": 1200, "height": 900})
    yield b
    b.close()
    assert b.hosts() <= {"127.0.0.1"}, b.hosts()
    assert not b.errors, b.errors
