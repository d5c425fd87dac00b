"""The README's picture of the dashboard: ``python -m api.ui.screenshot OUT.png``.

Starts ``relocate serve`` on a free loopback port with a store in a temporary folder
(or uses ``--url`` of a running server, with ``--token``), runs one small optimization
(or shows ``--job ID``), opens its job page in headless Chromium (the system's, through
Playwright; nothing is downloaded) and saves a PNG of the page.

Needs ``pip install playwright`` and a Chromium at ``/usr/bin/chromium`` (Debian's
``chromium`` package) or ``$RELOCATE_CHROMIUM``.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

__all__ = ["CHROMIUM", "CHROMIUM_ARGS", "launch", "main"]

#: the browser the dashboard's tests and this script drive
CHROMIUM = os.environ.get("RELOCATE_CHROMIUM", "/usr/bin/chromium")
#: headless, no sandbox (containers run as root), and nothing that calls home
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
#: the job the picture shows
DEMO_JOB = {"kind": "optimize", "system": "serial",
            "options": {"particles": 10, "iterations": 6, "seed": 1}}


def launch(playwright, user_data_dir: str | Path, **context_options):
    """A persistent Chromium context of the system browser in a fresh ``user_data_dir``
    (Playwright's ``launch_persistent_context`` with CHROMIUM and CHROMIUM_ARGS)."""
    return playwright.chromium.launch_persistent_context(
        str(user_data_dir), executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS,
        **context_options)


def _call(url: str, token: str | None, body: dict | None = None) -> dict:
    req = urllib.request.Request(url, data=None if body is None else json.dumps(body).encode(),
                                 headers={"Content-Type": "application/json",
                                          **({"Authorization": f"Bearer {token}"}
                                             if token else {})})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _quantize(path: Path, colors: int) -> None:
    """Rewrite the PNG with a palette of ``colors`` colours (a third of the bytes)."""
    from PIL import Image

    with Image.open(path) as im:
        small = im.convert("RGB").quantize(colors=colors, method=Image.Quantize.FASTOCTREE)
    small.save(path, optimize=True)


def main(argv: list[str] | None = None) -> int:
    """Save a screenshot of a job page; returns the exit code."""
    p = argparse.ArgumentParser(prog="python -m api.ui.screenshot", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", type=Path, help="the PNG to write")
    p.add_argument("--url", help="a running server (default: start one)")
    p.add_argument("--token", default=os.environ.get("RELOCATE_TOKEN"))
    p.add_argument("--job", help="the job to show (default: run a small optimization)")
    p.add_argument("--width", type=int, default=1200)
    p.add_argument("--height", type=int, default=1500)
    p.add_argument("--full-page", action="store_true", help="the whole page, not the window")
    p.add_argument("--colors", type=int, default=256,
                   help="palette size of the PNG (Pillow; 0: keep full colour)")
    args = p.parse_args(argv)
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="relocate-shot-") as tmp:
        proc = None
        url = args.url
        if url is None:
            port = _free_port()
            url = f"http://127.0.0.1:{port}"
            env = {k: v for k, v in os.environ.items() if not k.startswith("RELOCATE_")}
            proc = subprocess.Popen(
                [sys.executable, "-m", "relocate.cli", "serve", "--port", str(port), "--db",
                 str(Path(tmp) / "store" / "jobs.db"), "--log-level", "warning"],
                env={**env, "MPLBACKEND": "Agg"})
            args.token = None
        try:
            deadline = time.monotonic() + 60
            while True:
                try:
                    _call(url + "/health", None)
                    break
                except OSError:
                    if time.monotonic() > deadline or (proc and proc.poll() is not None):
                        raise SystemExit("the server did not start") from None
                    time.sleep(0.2)
            job = args.job or _call(url + "/jobs", args.token, DEMO_JOB)["id"]
            while _call(f"{url}/jobs/{job}", args.token)["status"] in ("queued", "running"):
                time.sleep(0.5)
            with sync_playwright() as pw:
                ctx = launch(pw, Path(tmp) / "profile", viewport={"width": args.width,
                                                                  "height": args.height})
                page = ctx.new_page()
                if args.token:
                    page.add_init_script(f"sessionStorage.setItem('relocate.token', "
                                         f"{json.dumps(args.token)})")
                page.goto(f"{url}/ui#/job/{job}")
                page.wait_for_selector("#sec-errors[data-ready]", timeout=60_000)
                page.wait_for_selector("#params-table", timeout=30_000)
                args.out.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(args.out), full_page=args.full_page)
                ctx.close()
            if args.colors:
                _quantize(args.out, args.colors)
        finally:
            if proc is not None:
                proc.terminate()
                proc.wait(30)
    print(f"{args.out}: {args.out.stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
