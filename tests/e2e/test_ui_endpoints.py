"""The dashboard's server side in process (no browser): which paths are open without
the token, the static files, and the read-only JSON the pages are drawn from (list
filters, sort and paging, the job view, series of repeated requests, thinning of e(t))."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from api.settings import Settings
from api.ui import PUBLIC_PATHS, data
from relocate.jobs import JobStatus, JobStore

REQ = {"kind": "optimize", "system": "serial", "options": {"particles": 6, "iterations": 3}}


def _never(request, workdir, progress=None, should_cancel=None):
    raise AssertionError("no job runs in these tests (workers=0)")


@pytest.fixture
def client(tmp_path):
    app = create_app(Settings(db=tmp_path / "jobs.db", token="t0k", workers=0),
                     task=_never, validate=lambda request: None)
    with TestClient(app) as c:
        yield c


def test_only_the_page_and_its_static_files_are_open(client):
    for path in sorted(PUBLIC_PATHS):
        r = client.get(path)
        assert r.status_code == 200, path
    assert "default-src 'self'" in client.get("/ui").headers["content-security-policy"]
    assert client.get("/ui/static/app.js").headers["content-type"].startswith("text/javascript")
    for path in ("/ui/api/jobs", "/ui/api/series", "/ui/static/index.html",
                 "/ui/static/../app.py", "/ui/api/jobs/x/view"):
        assert client.get(path).status_code == 401, path
    auth = {"Authorization": "Bearer t0k"}
    assert client.get("/ui/static/index.html", headers=auth).status_code == 404
    assert client.get("/ui/static/data.py", headers=auth).status_code == 404
    assert client.get("/ui/api/jobs/nope/view", headers=auth).status_code == 404
    # the dashboard's routes stay out of the service's OpenAPI description
    assert not [p for p in client.get("/openapi.json").json()["paths"] if p.startswith("/ui")]


def _finished(store, request, best, verdict="minimum_phase", history=None):
    info = store.submit(request)
    store.claim_next()
    store.set_progress(info.id, {"iteration": 3, "iterations": 3, "best_cost": best})
    store.finish(info.id, JobStatus.succeeded,
                 {"best_cost": best, "verdict": verdict, "history": history or [],
                  "best_parameters": [1.0, 2.0], "gamma": [[1.0, 0.0], [0.0, 2.0]],
                  "gamma_geometric": [[1.1, 0.0], [0.0, 1.9]],
                  "bounds": {"lower": [0.9, 1.5], "upper": [1.3, 2.3]}})
    return info.id


def test_list_filters_sorts_and_pages(tmp_path):
    store = JobStore(tmp_path / "jobs.db")
    try:
        a = _finished(store, REQ, 0.003)
        b = _finished(store, {**REQ, "system": "parallel"}, 0.001, "non_minimum_phase")
        c = _finished(store, REQ, 0.002)
        queued = store.submit(REQ).id
        page = data.list_jobs(store, sort="best_cost")
        assert [j["id"] for j in page["items"]] == [b, c, a, queued]  # no value: last
        assert page["systems"] == ["parallel", "serial"] and page["total"] == 4
        assert page["items"][0]["verdict"] == "non_minimum_phase"
        assert page["items"][0]["system"] == "parallel"
        desc = data.list_jobs(store, sort="best_cost", descending=True)
        assert [j["id"] for j in desc["items"]][:3] == [a, c, b]
        serial = data.list_jobs(store, system="serial", status=JobStatus.succeeded)
        assert {j["id"] for j in serial["items"]} == {a, c} and serial["total"] == 2
        second = data.list_jobs(store, limit=2, offset=2)
        assert [j["id"] for j in second["items"]] == [b, a] and second["total"] == 4
        with pytest.raises(ValueError):
            data.list_jobs(store, sort="name")
    finally:
        store.close()


def test_view_and_series(tmp_path):
    store = JobStore(tmp_path / "jobs.db")
    try:
        hist = [{"iteration": k, "best_cost": 10.0 / k, "feasible_fraction": 0.5}
                for k in (1, 2, 3)]
        first = _finished(store, REQ, 0.003, history=hist)
        again = _finished(store, REQ, 0.0025)
        _finished(store, {**REQ, "options": {"particles": 7, "iterations": 3}}, 0.004)
        view = data.job_view(store, first)
        assert [h["iteration"] for h in view["history"]] == [1, 2, 3]
        rows = view["parameters"]
        assert [r["name"] for r in rows] == ["Gamma[1,1]", "Gamma[2,2]"]
        assert rows[1] == {"name": "Gamma[2,2]", "value": 2.0, "reference": 1.9,
                           "lower": 1.5, "upper": 2.3}
        series = data.series(store)
        assert len(series) == 1  # the one request that ran twice
        assert [p["id"] for p in series[0]["points"]] == [first, again]
        assert [p["best_cost"] for p in series[0]["points"]] == [0.003, 0.0025]
        with pytest.raises(data.ErrorsUnavailable, match="queued"):
            data.end_effector_errors(store, store.submit(REQ).id)
    finally:
        store.close()


def test_thinning_keeps_the_ends_and_each_extreme():
    n = 1601
    t = [i / 1000 for i in range(n)]
    spike = [0.0] * n
    spike[777] = -5.0
    cols = data._thin({"t": t, "e_abs": spike})
    assert len(cols["t"]) <= data.MAX_POINTS + 2
    assert cols["t"][0] == 0.0 and cols["t"][-1] == t[-1]
    assert min(cols["e_abs"]) == -5.0 and t[777] in cols["t"]
