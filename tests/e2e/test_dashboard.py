"""The dashboard in a real browser (headless Chromium, Playwright) against a real
``relocate serve`` with the real computation: submit through the form and follow the
job to its end, the convergence plot's points, cancel, validation errors by field, the
token page, and that nothing is fetched from anywhere but the server."""

from __future__ import annotations

import json
import re
import time

import httpx2
import pytest
from e2e_support import TINY, Browser, start_server, wait_job
from playwright.sync_api import expect

pytestmark = pytest.mark.slow


def test_submit_through_the_form_and_follow_to_the_end(server, api, browser, tmp_path):
    page = browser.page
    page.goto(f"{server.url}/ui#/submit")
    page.select_option("#in-kind", "optimize")
    page.wait_for_selector('#in-system-preset option[value="serial-paper"]',
                           state="attached")
    page.select_option("#in-system-preset", "serial-paper")  # see e2e_support.TINY
    page.fill("#in-options-particles", "6")
    page.fill("#in-options-iterations", "8")  # long enough to be seen running
    page.fill("#in-options-seed", "1")
    page.click("#submit")
    page.wait_for_url(re.compile(r"#/job/[0-9a-f]{32}$"))
    job_id = page.url.rsplit("/", 1)[1]
    # the page follows the job live: record what it shows until it says succeeded
    seen, deadline = [], time.monotonic() + 90
    while time.monotonic() < deadline:
        text = page.text_content("#job-status") or ""
        progress = page.get_attribute("#job-progress .prog", "data-iteration")
        seen.append((text.split()[0] if text else "", progress))
        if text.startswith("succeeded"):
            break
        time.sleep(0.1)
    assert seen[-1][0] == "succeeded", seen[-5:]
    running = [p for s, p in seen if s == "running"]
    assert running, seen[:5]  # it was watched while running,
    assert len(set(running)) >= 2, running  # and its progress moved on the page
    bar = page.locator("#job-progress progress")
    assert bar.get_attribute("value") == bar.get_attribute("max") == "8"
    assert page.text_content("#job-progress .prog-text") == "8 / 8"

    result = api.get(f"/jobs/{job_id}/result").json()
    assert len(result["history"]) == result["iterations_run"] == 8
    page.wait_for_selector("#params-table")
    points = page.locator("#convergence circle.pt, #convergence rect.pt, #convergence path.pt")
    assert points.count() == len(result["history"]) == 8
    assert page.get_attribute("#convergence svg", "data-points") == "8"
    # the design table: one row per optimized entry, the value the result holds
    rows = page.locator("#params-table tbody tr")
    assert rows.count() == len(result["best_parameters"])
    first = float(rows.nth(0).locator("td").nth(0).text_content())
    assert first == pytest.approx(result["best_parameters"][0], rel=1e-4)
    # the errors are recomputed from the stored Gamma: their largest e_abs is best f
    page.wait_for_selector("#errors svg", timeout=60_000)
    errors = api.get(f"/ui/api/jobs/{job_id}/errors").json()
    assert errors["max"]["e_abs"] == pytest.approx(result["best_cost"], rel=1e-6)
    assert page.locator("#errors .series").count() == 3
    page.screenshot(path=str(tmp_path / "job.png"), full_page=True)
    # and the list shows it finished with its best f and verdict
    page.goto(f"{server.url}/ui#/jobs")
    row = page.locator(f"tr[data-id='{job_id}']")
    row.wait_for()
    assert row.get_attribute("data-status") == "succeeded"
    assert f"{result['best_cost'] * 1000:.4g}" in row.text_content()
    assert result["verdict"].replace("_", " ") in row.text_content()


def test_cancel_a_running_job(server, api, browser):
    big = {**TINY, "options": {"particles": 40, "iterations": 200, "seed": 2}}
    job_id = api.post("/jobs", json=big).json()["id"]
    page = browser.page
    # the list follows the running job: its progress bar moves without a reload
    page.goto(f"{server.url}/ui#/jobs")
    row = page.locator(f"tr[data-id='{job_id}']")
    expect(row).to_have_attribute("data-status", "running", timeout=60_000)
    expect(row.locator(".prog")).not_to_have_attribute("data-iteration", "0", timeout=60_000)
    assert row.locator(".prog").get_attribute("data-iterations") == "200"
    # keyboard: the focus stays on the row's link across the live refreshes
    row.locator("a").focus()
    updated = page.text_content("main .status")
    expect(page.locator("main .status")).not_to_have_text(updated)
    assert page.evaluate("document.activeElement.dataset.key") == f"link-{job_id}"
    page.keyboard.press("Enter")
    page.wait_for_url(f"**/ui#/job/{job_id}")
    # the convergence plot grows while the job runs
    page.wait_for_selector("#job-status .st-running")
    plot = page.locator("#convergence svg")
    expect(plot).to_have_attribute("data-points", re.compile(r"^[1-9]\d*$"))
    shown = int(plot.get_attribute("data-points"))
    expect(plot).not_to_have_attribute("data-points", str(shown), timeout=60_000)
    page.click("#cancel")
    page.wait_for_selector("#job-status .st-cancelled", timeout=60_000)
    job = api.get(f"/jobs/{job_id}").json()
    assert job["status"] == "cancelled" and job["cancel_requested"]
    assert 0 < job["progress"]["iteration"] < 200
    assert page.locator("#cancel").count() == 0  # no cancel button for a finished job


def test_validation_errors_are_shown_beside_their_field(server, api, browser):
    page = browser.page
    before = api.get("/jobs").json()["total"]
    page.goto(f"{server.url}/ui#/submit")
    page.fill("#in-options-particles", "0")
    page.click("#submit")
    slot = page.locator("#err-in-options-particles")
    slot.wait_for()
    assert "greater than or equal to 1" in slot.text_content()
    assert page.get_attribute("#in-options-particles", "aria-invalid") == "true"
    assert page.locator("#err-in-options-iterations").text_content() == ""
    assert "422" in page.text_content("#form-error")
    # a limit of the service names the options as a whole: shown on their fieldset
    page.fill("#in-options-particles", "1000")
    page.fill("#in-options-iterations", "1000")
    page.click("#submit")
    expect(page.locator("#err-options")).to_contain_text("exceeds the limit of 20000")
    assert page.text_content("#err-in-options-particles") == ""
    # a field inside a union (bounds: relative or lower/upper) is found by its own name
    page.fill("#in-options-iterations", "4")
    page.fill("#in-bounds-relative", "-1")
    page.click("#submit")
    expect(page.locator("#err-in-bounds-relative")).to_contain_text("greater than 0")
    assert api.get("/jobs").json()["total"] == before  # nothing was stored


def test_upload_a_spec_and_invert(server, api, browser, tmp_path):
    spec = next(s for s in api.get("/systems").json() if s["name"] == "serial")["spec"]
    bad = {**spec, "material": {**spec["material"], "E": -1.0}}
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    (tmp_path / "arm.json").write_text(json.dumps({**spec, "name": "my-arm"}))
    page = browser.page
    page.goto(f"{server.url}/ui#/submit")
    page.check("#src-upload")
    page.select_option("#in-kind", "invert")
    page.select_option("#in-output", "rigid")
    page.set_input_files("#in-system-upload", str(tmp_path / "bad.json"))
    page.click("#submit")
    slot = page.locator("#err-system")  # beside the system, with the path inside it
    expect(slot).to_have_text("material.E: Input should be greater than 0")
    page.set_input_files("#in-system-upload", str(tmp_path / "arm.json"))
    page.click("#submit")
    page.wait_for_url(re.compile(r"#/job/[0-9a-f]{32}$"))
    job_id = page.url.rsplit("/", 1)[1]
    page.wait_for_selector("#job-status .st-succeeded", timeout=60_000)
    page.wait_for_selector("#errors svg", timeout=30_000)
    assert "errors.csv" in page.text_content("#errors")
    result = api.get(f"/jobs/{job_id}/result").json()
    errors = api.get(f"/ui/api/jobs/{job_id}/errors").json()
    # e_abs from the CSV's end-effector columns is the task's own largest error
    assert errors["max"]["e_abs"] == pytest.approx(result["max_e_inverse_m"], rel=1e-6)
    assert "my-arm" in page.text_content("#main")


def test_the_token_page_refuses_a_wrong_token(playwright, tmp_path):
    s = start_server(tmp_path / "tok", env={"RELOCATE_TOKEN": "e2e-secret"})
    b = Browser(playwright, tmp_path / "profile")
    try:
        page = b.page
        page.goto(f"{s.url}/ui")
        page.wait_for_selector("#token")
        assert "needs its token" in page.text_content("#login-title")
        page.fill("#token", "wrong-token")
        page.press("#token", "Enter")
        expect(page.locator("#login-error")).to_contain_text("refused")
        assert "invalid bearer token" in page.text_content("#login-error")
        assert page.locator("#jobs-table").count() == 0
        page.fill("#token", "e2e-secret")
        page.click("button[type=submit]")
        page.wait_for_selector("#jobs-table")
        assert page.evaluate("sessionStorage.getItem('relocate.token')") == "e2e-secret"
        # the page's API calls carry the token; without it the API stays closed
        assert httpx2.get(f"{s.url}/ui/api/jobs").status_code == 401
        page.reload()
        page.wait_for_selector("#jobs-table")  # remembered for the tab
        # a server that stops answering: the list says so, it does not keep "loading"
        s.kill()
        page.select_option("#f-status", "failed")
        expect(page.locator("main .status.error")).to_contain_text("cannot reach the server")
        expect(page.locator("main .status.error")).to_contain_text("retrying in")
    finally:
        b.close()
        s.kill()
    assert b.hosts() == {"127.0.0.1"}, b.hosts()
    assert not b.errors, b.errors


def test_every_view_loads_only_from_the_server(server, api, browser, tmp_path):
    ids = [api.post("/jobs", json=TINY).json()["id"] for _ in range(2)]
    for job_id in ids:
        assert wait_job(api, job_id)["status"] == "succeeded"
    page = browser.page
    page.goto(f"{server.url}/ui")
    page.wait_for_selector(f"tr[data-id='{ids[0]}']")
    # keyboard: a view starts with its heading focused, Tab goes on to the filters
    assert page.evaluate("document.activeElement.tagName") == "H1"
    page.keyboard.press("Tab")
    assert page.evaluate("document.activeElement.id") == "f-status"
    # sort by best f and filter by status
    page.click("#sort-best")
    page.wait_for_selector("#th-best[aria-sort=ascending]")
    page.select_option("#f-status", "succeeded")
    expect(page.locator("#jobs-table tbody tr:not([data-status=succeeded])")).to_have_count(0)
    for job_id in ids:
        page.check(f"tr[data-id='{job_id}'] input[type=checkbox]")
    page.click("#compare-selected")
    page.wait_for_selector("#compare-table")
    assert page.locator("#compare-convergence .series").count() == 2
    page.wait_for_selector("#compare-errors .series")
    assert page.locator("#compare-errors .series").count() == 2
    # the same request twice: a series of repeated runs
    page.wait_for_selector("#series-0 svg")
    assert page.get_attribute("#series-0 svg", "data-points") == "2"
    page.goto(f"{server.url}/ui#/jobs")
    page.focus(f"tr[data-id='{ids[0]}'] a")
    page.keyboard.press("Enter")  # the job's page, by keyboard
    page.wait_for_url(f"**/ui#/job/{ids[0]}")
    page.wait_for_selector("#eigenvalues svg")
    assert page.locator("#eigenvalues .series").count() == 2  # optimum and geometric
    assert page.locator("#eigenvalues .axis0").count() == 1  # the imaginary axis
    # a narrow window: the list becomes cards, nothing scrolls sideways
    page.set_viewport_size({"width": 380, "height": 800})
    page.goto(f"{server.url}/ui#/jobs")
    page.wait_for_selector(f"tr[data-id='{ids[0]}']")
    assert page.evaluate("document.documentElement.scrollWidth") <= 380
    page.screenshot(path=str(tmp_path / "narrow.png"), full_page=True)
    assert browser.hosts() == {"127.0.0.1"}, browser.hosts()
