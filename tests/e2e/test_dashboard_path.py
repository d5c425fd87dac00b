"""The dashboard draws a job's path: an inversion of a user's spec along an arc, uploaded
through the form, shows the desired path and the machine at its start and end on one
scale (headless Chromium, a real ``relocate serve``)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from relocate.systems import load_spec

pytestmark = pytest.mark.slow
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_the_job_page_draws_the_path_and_the_machine(server, api, browser, tmp_path):
    spec = load_spec(EXAMPLES / "two_link_arc.yaml").model_dump(mode="json")
    (tmp_path / "arc.json").write_text(json.dumps(spec))
    page = browser.page
    page.goto(f"{server.url}/ui#/submit")
    page.check("#src-upload")
    page.select_option("#in-kind", "invert")
    page.select_option("#in-output", "rigid")
    page.set_input_files("#in-system-upload", str(tmp_path / "arc.json"))
    page.click("#submit")
    page.wait_for_url(re.compile(r"#/job/[0-9a-f]{32}$"))
    job_id = page.url.rsplit("/", 1)[1]
    page.wait_for_selector("#job-status .st-succeeded", timeout=60_000)
    page.wait_for_selector("#path-chart svg", timeout=30_000)
    drawing = api.get(f"/jobs/{job_id}/result").json()["drawing"]
    assert page.get_attribute("#path-chart svg", "data-points") == "120"
    # one polyline for the path and one per body at the start and at the end
    bodies = len(drawing["start"])
    assert page.locator("#path-chart polyline").count() == 1 + 2 * bodies
    pts = page.get_attribute('#path-chart [data-series="path"] polyline', "points").split()
    xy = np.array([[float(v) for v in p.split(",")] for p in pts])
    # one scale for x and y: the arc's quarter circle is as wide as it is high on screen
    assert np.ptp(xy[:, 0]) == pytest.approx(np.ptp(xy[:, 1]), rel=0.02)
