"""The application in-process (Starlette's TestClient) with the small real task of
conftest.py: authentication, limits, error answers, artifact path safety, SSE, paging,
cancel and delete. The end-to-end tests against uvicorn and the real computation are in
test_api_service.py."""

from __future__ import annotations

import copy
import json
import logging
import os
import re
import time
import traceback

import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from api.settings import Settings
from relocate.jobs import JobRequest
from relocate.jobs.store import canonical_json
from relocate.systems import preset

SMALL = {"kind": "optimize", "system": "serial",
         "options": {"particles": 12, "iterations": 4, "seed": 3}}


@pytest.fixture
def make_client(tmp_path, small_task):
    clients = []

    def make_real(task=None, validate=None, **settings):
        app = create_app(Settings(db=tmp_path / "jobs.db", **settings),
                         task=task or small_task, validate=validate or _validate)
        client = TestClient(app, raise_server_exceptions=False)
        client.__enter__()
        clients.append(client)
        return client

    yield make_real
    for c in clients:
        c.__exit__(None, None, None)


def _validate(request):
    if isinstance(request.get("system"), str) and request["system"] != "serial":
        raise ValueError(f"unknown preset {request['system']!r}; presets: serial")


@pytest.fixture
def client(make_client):
    return make_client()


def wait_status(client, job_id, states=("succeeded", "failed", "cancelled"), timeout=10):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = client.get(f"/jobs/{job_id}").json()
        if job["status"] in states:
            return job
        time.sleep(0.02)
    raise AssertionError(f"job {job_id} still {job['status']}")


def test_submit_follow_result_artifacts(client):
    r = client.post("/jobs", json=SMALL)
    assert r.status_code == 202, r.text
    job_id = r.json()["id"]
    assert r.headers["location"] == f"/jobs/{job_id}" == r.json()["location"]
    job = wait_status(client, job_id)
    assert job["status"] == "succeeded"
    assert job["progress"]["iteration"] == job["progress"]["iterations"] == 4
    assert job["created_at"] <= job["started_at"] <= job["finished_at"]
    result = client.get(f"/jobs/{job_id}/result").json()
    assert {"best_cost", "best_parameters"} <= result.keys()
    names = [a["name"] for a in client.get(f"/jobs/{job_id}/artifacts").json()]
    assert "history.csv" in names and "result.json" in names
    csv = client.get(f"/jobs/{job_id}/artifacts/history.csv")
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    assert csv.text.startswith("iteration,best_cost")


def test_events_stream_progress_until_the_end(client):
    job_id = client.post("/jobs", json={**SMALL, "options": {"iterations": 6}}).json()["id"]
    events = []
    with client.stream("GET", f"/jobs/{job_id}/events", params={"interval": 0.05}) as s:
        assert s.headers["content-type"].startswith("text/event-stream")
        event = None
        for line in s.iter_lines():
            if line.startswith("event:"):
                event = line.split(":", 1)[1].strip()
            elif line.startswith("data:"):
                events.append((event, json.loads(line.split(":", 1)[1])))
    kinds = [e for e, _ in events]
    assert kinds[-1] == "end" and set(kinds[:-1]) == {"progress"}
    assert events[-1][1]["status"] == "succeeded"
    iterations = [d["progress"]["iteration"] for _, d in events]
    assert iterations == sorted(iterations) and iterations[-1] == 6


def test_token_401_without_200_with(make_client):
    c = make_client(token="s3cret")
    assert c.get("/health").status_code == 200  # no token needed
    for method, path in [("GET", "/jobs"), ("GET", "/systems"), ("POST", "/jobs"),
                         ("GET", "/jobs/x"), ("GET", "/jobs/x/events"),
                         ("GET", "/jobs/x/artifacts/history.csv")]:
        r = c.request(method, path, json=SMALL if method == "POST" else None)
        assert r.status_code == 401, (method, path, r.text)
        assert r.json()["detail"] == "missing bearer token"
        assert r.headers["www-authenticate"] == "Bearer"
    r = c.post("/jobs", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 401  # the token is checked before the body is looked at
    assert c.get("/no/such/path").status_code == 401
    assert c.get("/openapi.json").status_code == 200 and c.get("/docs").status_code == 200
    r = c.get("/jobs", headers={"Authorization": "Bearer wrong"})
    assert r.status_code == 401 and r.json()["detail"] == "invalid bearer token"
    ok = {"Authorization": "Bearer s3cret"}
    assert c.get("/jobs", headers=ok).status_code == 200
    assert c.post("/jobs", json=SMALL, headers=ok).status_code == 202


@pytest.mark.parametrize("body, status, words", [
    (b"{not json", 422, ["malformed JSON", "position"]),
    (b'{"options": {"particles": "many"}}', 422, ["options.particles", "integer"]),
    (b'{"options": {"particles": -3}}', 422, ["options.particles", "greater than or equal"]),
    (b'{"system": "nope"}', 422, ["unknown preset", "nope"]),
    (b'{"kind": "dance"}', 422, ["kind"]),
    (b'{"colour": "red"}', 422, ["colour", "Extra inputs"]),
    (b'{"options": {"particles": 1000, "iterations": 1000}}', 422,
     ["particles x iterations", "limit of 20000"]),
    (b'{"options": {"particles": 5000, "iterations": 1}}', 422, ["limit of 1000"]),
    (b'{"modes": 40}', 422, ["modes"]),
    (b'[1, 2]', 422, ["body"]),
])
def test_bad_input_is_a_4xx_naming_the_problem(client, body, status, words):
    r = client.post("/jobs", content=body, headers={"content-type": "application/json"})
    assert r.status_code == status, r.text
    detail = r.json()["detail"]
    for w in words:
        assert w in detail, (w, detail)


def test_job_size_limits_from_settings(make_client):
    c = make_client(max_evaluations=30, max_horizon=1.0)
    r = c.post("/jobs", json={"options": {"particles": 8, "iterations": 4}})
    assert r.status_code == 422 and "32 exceeds the limit of 30" in r.json()["detail"]
    r = c.post("/jobs", json={"options": {"particles": 2, "iterations": 2}})
    assert r.status_code == 422 and "horizon 1.6 s exceeds the limit of 1.0 s" in r.text
    spec = preset("serial").model_dump(mode="json")
    spec["modes"] = 30
    r = c.post("/jobs", json={"system": spec, "options": {"particles": 2, "iterations": 2}})
    assert r.status_code == 422 and "limit of 12" in r.json()["detail"]


def test_robust_jobs_count_their_ensemble_members(make_client):
    """The robust criterion simulates every ensemble member: payload and E give the
    corners and the centre, 5 members, so 4 x 2 particles x iterations are 40 evaluations
    against a limit of 30 (a bad parameter name is the task's validation's:
    tests/test_robust.py)."""
    c = make_client(max_evaluations=30)
    r = c.post("/jobs", json={"options": {"particles": 4, "iterations": 2},
                              "robust": {"ranges": {"payload": 0.2, "E": 0.05}}})
    assert r.status_code == 422
    assert "x ensemble members = 4 x 2 x 5 = 40 exceeds the limit of 30" in r.json()["detail"]
    r = c.post("/jobs", json={"options": {"particles": 2, "iterations": 3},
                              "robust": {"ranges": {"payload": 0.2, "E": 0.05}}})
    assert r.status_code == 202, r.text  # 2 x 3 x 5 = 30


def test_request_size_limit(make_client):
    c = make_client(max_body_bytes=2048)
    big = json.dumps({**SMALL, "bounds": {"lower": [0.0] * 500, "upper": [1.0] * 500}})
    r = c.post("/jobs", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert "exceeds the limit of 2048 bytes" in r.json()["detail"]

    def chunks():  # no Content-Length: counted while read
        for _ in range(10):
            yield b" " * 1000
    r = c.post("/jobs", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 422 and "limit of 2048 bytes" in r.json()["detail"]


def test_our_own_errors_are_500s_with_an_error_id_in_the_log(make_client, caplog):
    """A bug of ours during validation (a ZeroDivisionError) is a 500, not the client's
    422; the answer carries an error id and no traceback, and the log has the traceback
    under that id."""
    planted = [ZeroDivisionError("boom in our code")]

    def broken_validate(request):
        raise planted[0]

    c = make_client(validate=broken_validate)
    with caplog.at_level(logging.ERROR, logger="relocate.api"):
        r = c.post("/jobs", json=SMALL)
    assert r.status_code == 500, r.text
    body = r.json()
    error_id = body["error_id"]
    assert re.fullmatch(r"[0-9a-f]{12}", error_id)
    assert body["detail"] == (f"internal error (ZeroDivisionError), error id {error_id}; "
                              "the server log has the details")
    assert "boom in our code" not in r.text and "Traceback" not in r.text
    logged = [rec for rec in caplog.records if error_id in rec.getMessage()]
    assert len(logged) == 1 and logged[0].exc_info is not None
    assert "boom in our code" in "".join(traceback.format_exception(*logged[0].exc_info))
    assert c.get("/jobs").json()["total"] == 0  # nothing was stored

    planted[0] = ValueError("output.gamma has the wrong shape")  # the client's input
    r = c.post("/jobs", json=SMALL)
    assert r.status_code == 422 and r.json()["detail"] == "output.gamma has the wrong shape"

    @c.app.get("/explode")
    def explode():
        raise RuntimeError("secret internals")

    r = c.get("/explode")
    assert r.status_code == 500 and "secret internals" not in r.text
    assert r.json()["detail"].startswith("internal error (RuntimeError), error id ")


def _spec_with(path, value):
    spec = preset("serial").model_dump(mode="json")
    node = spec
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return spec


NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize("body, loc", [
    ({"system": _spec_with(("bodies", 0, "joint", "angle"), NAN)},
     "body.system.bodies.0.joint.angle"),
    ({"system": _spec_with(("bodies", 0, "parts", 0, "mass"), INF)},
     "body.system.bodies.0.parts.0.mass"),
    ({"system": _spec_with(("bodies", 0, "joint", "at"), [0.0, -INF])},
     "body.system.bodies.0.joint.at.1"),
    ({"system": _spec_with(("trajectory", "end"), [NAN, -0.45])},
     "body.system.trajectory.end.0"),
    ({"system": _spec_with(("material", "damping"), INF)}, "body.system.material.damping"),
    ({"options": {"tol": INF}}, "body.options.tol"),
    ({"options": {"c1": NAN}}, "body.options.c1"),
    ({"bounds": {"lower": [0.0, NAN], "upper": [1.0, 1.0]}}, "body.bounds.lower.1"),
    ({"bounds": {"relative": INF}}, "body.bounds.relative"),
    ({"kind": "invert", "output": {"gamma": [[0.0, 1.0], [NAN, 0.0]]}},
     "body.output.gamma.1.0"),
    ({"kind": "invert", "output": {"weights": [0.5, -INF]}}, "body.output.weights.1"),
])
def test_non_finite_numbers_are_refused_at_their_field(client, body, loc):
    """NaN and +/-Inf (which JSON readers accept as NaN / Infinity) in a spec, the
    options, the bounds or an output are a 422 naming the field's path in the input."""
    r = client.post("/jobs", content=json.dumps(body),  # json.dumps writes NaN, Infinity
                    headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    errors = r.json()["errors"]
    assert [e["loc"] for e in errors] == [loc], errors
    assert errors[0]["msg"] == "Input should be a finite number"
    assert loc in r.json()["detail"]


def test_validate_refuses_an_infinite_mass(client):
    spec = _spec_with(("bodies", 0, "parts", 0, "mass"), INF)
    r = client.post("/systems/validate", content=json.dumps(spec),
                    headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert r.json()["errors"] == [{"loc": "bodies.0.parts.0.mass",
                                   "msg": "Input should be a finite number"}]


def test_the_stored_request_is_the_validated_one_byte_for_byte(make_client, small_task):
    """What runs is what was validated: the store keeps the canonical JSON of the
    validated request, and the task receives exactly that (floats bit for bit)."""
    seen = []

    def recording(request, workdir, progress=None, should_cancel=None):
        seen.append(request)
        return small_task(request, workdir, progress, should_cancel)

    c = make_client(task=recording)
    spec = _spec_with(("bodies", 0, "joint", "angle"), -1.5707963267948966)
    spec["bodies"][0]["parts"][0]["mass"] = 0.1 + 0.2  # 0.30000000000000004
    spec["material"]["damping"] = 5e-324  # the smallest subnormal
    body = {"system": spec, "bounds": {"lower": [-1e-300] * 6, "upper": [1e300] * 6},
            "options": {"particles": 2, "iterations": 2, "seed": 1}}
    text = json.dumps(body)
    r = c.post("/jobs", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 202, r.text
    job_id = r.json()["id"]
    assert wait_status(c, job_id)["status"] == "succeeded"
    validated = JobRequest.model_validate_json(text, strict=True)
    store = c.app.state.store
    assert store.request_text(job_id) == canonical_json(validated.model_dump(mode="json"))
    assert seen == [validated.model_dump(mode="json")]
    ran = seen[0]["system"]
    assert ran["bodies"][0]["parts"][0]["mass"] == 0.30000000000000004
    assert ran["material"]["damping"] == 5e-324
    assert JobRequest.model_validate(seen[0]) == validated


def test_the_store_refuses_to_rewrite_non_finite_numbers(store):
    with pytest.raises(ValueError, match="not JSON data"):
        store.submit({"kind": "optimize", "options": {"tol": float("nan")}})
    with pytest.raises(ValueError, match="not JSON data"):
        store.submit({"kind": "optimize", "bounds": {"lower": {1.0}}})
    assert store.list()[1] == 0


def test_swarm_limits_apply_to_optimize_only(make_client):
    """An invert job has no swarm: a tight max_evaluations refuses optimize jobs but not
    inversions (whose options the computation does not read)."""
    c = make_client(workers=0, max_evaluations=30, max_particles=5)
    r = c.post("/jobs", json={"kind": "optimize", "options": {"particles": 8,
                                                             "iterations": 4}})
    assert r.status_code == 422 and "limit of 5" in r.json()["detail"]
    r = c.post("/jobs", json={"kind": "invert", "output": "rigid"})
    assert r.status_code == 202, r.text  # the default options: 100 x 50
    r = c.post("/jobs", json={"kind": "invert", "output": "rigid",
                              "options": {"particles": 1000, "iterations": 1000}})
    assert r.status_code == 202, r.text


def test_unknown_endpoint_and_method(client):
    r = client.get("/nowhere")
    assert r.status_code == 404 and r.json()["detail"] == "no such endpoint: /nowhere"
    r = client.put("/jobs")
    assert r.status_code == 405 and "PUT" in r.json()["detail"]


def test_artifact_names_cannot_escape_the_job_folder(client, tmp_path):
    job_id = client.post("/jobs", json=SMALL).json()["id"]
    wait_status(client, job_id)
    folder = tmp_path / job_id
    (tmp_path / "secret.txt").write_text("top secret")
    os.symlink(tmp_path / "secret.txt", folder / "link.txt")
    (folder / ".hidden.txt").write_text("x")
    for name, status in [("..%2Fjobs.db", 404), ("%2e%2e%2fsecret.txt", 404),
                         ("link.txt", 404), (".hidden.txt", 422),
                         ("a..b.csv", 422), ("jobs.db", 404), ("missing.png", 404),
                         ("%2Fetc%2Fpasswd", 404), ("~root.txt", 422)]:
        r = client.get(f"/jobs/{job_id}/artifacts/{name}")
        assert r.status_code == status, (name, r.status_code, r.text)
        assert "top secret" not in r.text
        assert r.headers["content-type"].startswith("application/json")
    listed = [a["name"] for a in client.get(f"/jobs/{job_id}/artifacts").json()]
    assert "link.txt" not in listed and ".hidden.txt" not in listed
    r = client.get(f"/jobs/{job_id}/artifacts/..%2F..%2F{job_id}%2Fresult.json")
    assert r.status_code == 404


def test_listing_filter_and_paging(make_client):
    c = make_client(workers=0)  # jobs stay queued
    ids = [c.post("/jobs", json=SMALL).json()["id"] for _ in range(5)]
    page = c.get("/jobs", params={"limit": 2, "offset": 1}).json()
    assert page["total"] == 5 and [j["id"] for j in page["items"]] == ids[::-1][1:3]
    c.post(f"/jobs/{ids[0]}/cancel")
    assert c.get("/jobs", params={"status": "cancelled"}).json()["total"] == 1
    assert c.get("/jobs", params={"status": "queued"}).json()["total"] == 4
    r = c.get("/jobs", params={"status": "sleeping"})
    assert r.status_code == 422 and "status" in r.json()["detail"]
    assert c.get("/jobs", params={"limit": 0}).status_code == 422


def test_cancel_and_delete_rules(make_client):
    c = make_client(workers=0)
    job_id = c.post("/jobs", json=SMALL).json()["id"]
    r = c.delete(f"/jobs/{job_id}")
    assert r.status_code == 409 and "cancel it first" in r.json()["detail"]
    r = c.get(f"/jobs/{job_id}/result")
    assert r.status_code == 409 and "queued" in r.json()["detail"]
    r = c.post(f"/jobs/{job_id}/cancel")
    assert r.status_code == 202 and r.json()["status"] == "cancelled"
    r = c.post(f"/jobs/{job_id}/cancel")
    assert r.status_code == 409 and "already cancelled" in r.json()["detail"]
    assert c.delete(f"/jobs/{job_id}").json() == {"id": job_id, "deleted": True}
    assert c.get(f"/jobs/{job_id}").status_code == 404
    assert c.post("/jobs/nope/cancel").status_code == 404
    assert "no job with id 'nope'" in c.get("/jobs/nope/events").json()["detail"]


def test_cancel_a_running_job_and_delete_its_folder(client, tmp_path):
    long_job = {**SMALL, "options": {"particles": 2, "iterations": 500}}
    job_id = client.post("/jobs", json=long_job).json()["id"]
    wait_status(client, job_id, states=("running",))
    r = client.post(f"/jobs/{job_id}/cancel")
    assert r.status_code == 202 and r.json()["cancel_requested"]
    job = wait_status(client, job_id)
    assert job["status"] == "cancelled" and job["progress"]["iteration"] < 500
    assert (tmp_path / job_id).is_dir()
    assert client.delete(f"/jobs/{job_id}").status_code == 200
    assert not (tmp_path / job_id).exists()


def test_failed_job_reports_its_error(make_client):
    def failing(request, workdir, progress=None, should_cancel=None):
        raise RuntimeError("planted failure")

    c = make_client(task=failing)
    job_id = c.post("/jobs", json=SMALL).json()["id"]
    job = wait_status(c, job_id)
    assert job["status"] == "failed" and job["error"] == "RuntimeError: planted failure"
    r = c.get(f"/jobs/{job_id}/result")
    assert r.status_code == 409 and "planted failure" in r.json()["detail"]
    r = c.post("/jobs", json={**SMALL, "options": {"fail": "value"}})
    assert r.status_code == 422 and "options.fail" in r.json()["detail"]


def test_systems_list_and_validate(client):
    systems = client.get("/systems").json()
    assert "serial" in [s["name"] for s in systems]
    serial = next(s for s in systems if s["name"] == "serial")
    assert serial["derived"]["total_mass"] == pytest.approx(2.019, rel=1e-3)
    spec = copy.deepcopy(serial["spec"])
    r = client.post("/systems/validate", json=spec)
    assert r.status_code == 200 and r.json()["valid"]
    assert r.json()["derived"]["coordinates"]["n_e"] == 6  # 3 arm modes x 2 arms
    spec["bodies"][0]["parts"][1]["end"] = 0.01
    spec["material"]["E"] = -1
    r = client.post("/systems/validate", json=spec)
    assert r.status_code == 422
    locs = {e["loc"] for e in r.json()["errors"]}
    assert "material.E" in locs and any(loc.startswith("bodies.0.parts") for loc in locs)
    r = client.post("/systems/validate", json={**serial["spec"], "modes": 40})
    assert r.status_code == 422 and "limit of 12" in r.json()["detail"]


def test_openapi_documents_every_endpoint(client):
    schema = client.get("/openapi.json").json()
    ops = [(p, m, op) for p, item in schema["paths"].items() for m, op in item.items()]
    assert len(ops) == 12
    for path, method, op in ops:
        assert op.get("summary") and op.get("description"), (method, path)
    assert "HTTPValidationError" not in schema["components"]["schemas"]


def test_event_streams_end_at_the_server_limit(make_client, tmp_path):
    c = make_client(workers=0, events_max_seconds=0.3)
    job_id = c.post("/jobs", json=SMALL).json()["id"]
    with c.stream("GET", f"/jobs/{job_id}/events", params={"interval": 0.05}) as s:
        lines = [line for line in s.iter_lines() if line.startswith("event:")]
    assert lines == ["event: progress", "event: timeout"]


def test_client_reopens_a_stream_closed_at_the_limit(make_client):
    from relocate.client import Client

    c = make_client(events_max_seconds=0.2)
    api = Client("http://testserver")
    api._http = c  # the in-process app behind the client's calls
    job_id = api.submit(SMALL, options={"particles": 2, "iterations": 30})
    events = list(api.events(job_id, interval=0.05))
    assert events[-1][0] == "end" and events[-1][1]["status"] == "succeeded"
    assert {e for e, _ in events[:-1]} == {"progress"}
    assert api.wait(job_id, progress=False)["progress"]["iteration"] == 30
