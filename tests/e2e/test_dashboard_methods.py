"""The dashboard's methods view (#/methods/<id>): a compare job's feedforward methods side
by side, one row each with the numbers of the job's result, and their e_abs(t) in one
chart (headless Chromium, a real ``relocate serve``)."""

from __future__ import annotations

import pytest
from e2e_support import wait_job

pytestmark = pytest.mark.slow

#: three methods of a few seconds each on the serial machine (no OCP, no swarm)
COMPARE = {"kind": "compare", "system": "serial",
           "compare": {"methods": ["rigid", "zv", "zvd"]}}


def _mm(x: float) -> str:
    """The view's rendering of a length in m (app.js ``mm``: 4 significant digits)."""
    return f"{float(f'{1e3 * x:.4g}'):g} mm"


def test_the_methods_view_shows_the_methods_side_by_side(server, api, browser):
    job_id = api.post("/jobs", json=COMPARE).json()["id"]
    job = wait_job(api, job_id, timeout=300)
    assert job["status"] == "succeeded", job
    rows = api.get(f"/jobs/{job_id}/result").json()["rows"]
    page = browser.page
    page.goto(f"{server.url}/ui#/job/{job_id}")
    page.click("#methods-link")
    page.wait_for_url(f"**#/methods/{job_id}")
    page.wait_for_selector("#methods-table tbody tr")
    # one row per method, in the job's order, each with its own numbers
    body = page.locator("#methods-table tbody tr")
    assert [body.nth(i).get_attribute("data-method") for i in range(body.count())] == \
        ["rigid", "zv", "zvd"]
    head = page.locator("#methods-table thead th").all_inner_texts()
    assert head[:3] == ["method", "what", "simulation + PID"]
    for r in rows:
        cells = page.locator(f'#methods-table tr[data-method="{r["method"]}"] td')
        texts = cells.all_inner_texts()
        assert texts[1] == _mm(r["max_e_abs_m"]), (r["method"], texts)
        assert texts[-1] == "ok"
    # the shapers cut the rigid computed torque's error (docs/compare.md) and add time
    err = {r["method"]: r["max_e_abs_m"] for r in rows}
    assert err["zvd"] < err["zv"] < err["rigid"]
    added = page.locator('#methods-table tr[data-method="zvd"] td').nth(5).inner_text()
    assert float(added) > 0.5
    # no OCP and no relocation here: the standing says what it needs
    assert "needs both methods" in page.locator("#main").inner_text()
    # one chart, one line per method
    page.wait_for_selector("#methods-errors svg")
    for m in ("rigid", "zv", "zvd"):
        assert page.locator(f'#methods-errors [data-series="{m}"] polyline').count() == 1
    assert int(page.get_attribute("#methods-errors svg", "data-points")) > 100
