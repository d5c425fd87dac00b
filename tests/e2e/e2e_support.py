"""Helpers of the dashboard's end-to-end tests: the server (``Server`` of
tests/api/conftest.py, loaded by path), the browser with its request log, waiting for a
job."""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path
from urllib.parse import urlsplit

from api.ui.screenshot import launch

_spec = importlib.util.spec_from_file_location(
    "relocate_api_test_fixtures", Path(__file__).parents[1] / "api" / "conftest.py")
_fixtures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_fixtures)
Server = _fixtures.Server

#: a job of a few seconds (6 particles x 3 iterations of the serial machine on the
#: paper's model, where so small a swarm already finds minimum-phase outputs; on the
#: default 3 arm modes it finds none, and there are no errors to show)
TINY = {"kind": "optimize", "system": "serial-paper",
        "options": {"particles": 6, "iterations": 3, "seed": 1}}


def start_server(root: Path, env: dict[str, str] | None = None) -> Server:
    """``relocate serve`` (one worker) with its store under ``root``, started."""
    return Server(root / "store" / "jobs.db", workers=1, env=env).start()


def wait_job(api, job_id: str, timeout: float = 90.0) -> dict:
    """The job once it has finished (AssertionError after ``timeout`` s)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = api.get(f"/jobs/{job_id}").json()
        if job["status"] not in ("queued", "running"):
            return job
        time.sleep(0.2)
    raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s")


class Browser:
    """A fresh Chromium profile with one page; ``requests`` lists every URL the
    context asked for, ``errors`` the page's uncaught JavaScript errors."""

    def __init__(self, playwright, profile: Path, **options):
        self.context = launch(playwright, profile, **options)
        self.requests: list[str] = []
        self.errors: list[str] = []
        self.context.on("request", lambda r: self.requests.append(r.url))
        self.page = self.context.pages[0] if self.context.pages else self.context.new_page()
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.set_default_timeout(30_000)

    def hosts(self) -> set[str]:
        """The hosts of every request (about:blank and data: URLs have none)."""
        return {urlsplit(u).hostname for u in self.requests
                if urlsplit(u).scheme in ("http", "https", "ws", "wss")}

    def close(self) -> None:
        self.context.close()
