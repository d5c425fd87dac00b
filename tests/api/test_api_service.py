"""End to end: ``relocate serve`` (uvicorn) on a free loopback port running the REAL
computation (relocate.tasks.run_task), driven through relocate.client and plain HTTP.

Jobs are small (8-12 particles, 3-6 iterations) so the whole file runs in well under
a few minutes."""

from __future__ import annotations

import datetime as dt
import json
import shutil
import sqlite3
import subprocess
import sys
import time

import httpx2
import pytest

from relocate.client import ApiError, Client

SMALL = {"kind": "optimize", "system": "serial",
         "options": {"particles": 12, "iterations": 4, "seed": 3}}

pytestmark = pytest.mark.slow


def wait_until(predicate, timeout=120.0, step=0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    raise AssertionError("condition not reached in time")


def test_client_submit_watch_result_artifacts(real_tasks, server_factory, tmp_path, capsys):
    server = server_factory()
    with Client(server.url) as api:
        assert api.health()["status"] == "ok"
        job_id = api.submit(SMALL)
        events = list(api.events(job_id, interval=0.05))
        job = api.wait(job_id, progress=True, timeout=120)
        bar = capsys.readouterr().err
        assert job["status"] == "succeeded", job
        assert job["progress"]["iteration"] == job["progress"]["iterations"] == 4
        assert "4/4" in bar  # the tqdm bar reached the end

        assert events[-1][0] == "end" and events[-1][1]["status"] == "succeeded"
        seen = [e[1]["progress"]["iteration"] for e in events]
        assert seen == sorted(seen) and seen[-1] == 4

        result = api.result(job_id)
        assert isinstance(result["best_cost"], float) and result["best_parameters"]
        assert job["progress"]["best_cost"] == pytest.approx(result["best_cost"])

        names = {a["name"]: a for a in api.artifacts(job_id)}
        assert "history.csv" in names and "result.json" in names
        pngs = [n for n in names if n.endswith(".png")]
        assert pngs, names
        csv = api.artifact(job_id, "history.csv", tmp_path)
        assert csv.read_text().strip() and csv == tmp_path / "history.csv"
        png = api.artifact(job_id, pngs[0], tmp_path / "figure.png")
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert json.loads(api.artifact(job_id, "result.json", tmp_path).read_text())[
            "best_cost"] == result["best_cost"]

        assert job_id in [j["id"] for j in api.list(status="succeeded")]
        with pytest.raises(ApiError) as err:
            api.cancel(job_id)
        assert err.value.status == 409 and "already succeeded" in err.value.message
        with pytest.raises(ApiError) as err:
            api.artifact(job_id, "..%2Fjobs.db", tmp_path / "x")
        assert err.value.status == 404
        api.delete(job_id)
        with pytest.raises(ApiError) as err:
            api.get(job_id)
        assert err.value.status == 404 and job_id in err.value.message


def test_sigkill_restart_resumes_with_the_same_result(real_tasks, server_factory, tmp_path):
    """SIGKILL of the server while a job runs, restart on the same database: the job
    resumes from its swarm checkpoint, evaluates only the iterations after it (a restart
    from scratch would evaluate all 6) and ends with the result of an uninterrupted run
    of the same request and seed (a second, identical job that was still queued at the
    kill and so runs from scratch after the restart)."""
    db = tmp_path / "store" / "jobs.db"
    request = {**SMALL, "options": {"particles": 10, "iterations": 6, "seed": 11}}
    server = server_factory(db=db, workers=1)
    with Client(server.url) as api:
        interrupted = api.submit(request)
        uninterrupted = api.submit(request)  # queued behind it (one worker)

        def mid_run():
            job = api.get(interrupted)
            return job["status"] == "running" and 1 <= job["progress"]["iteration"] < 5

        wait_until(mid_run, step=0.02)
        checkpoint = db.parent / interrupted / "checkpoint.json"
        wait_until(checkpoint.exists, timeout=30, step=0.02)
        before = api.get(interrupted)["progress"]["iteration"]
    server.kill()

    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    states = dict(con.execute("SELECT id, status FROM jobs"))
    con.close()
    assert states == {interrupted: "running", uninterrupted: "queued"}
    at_kill = json.loads(checkpoint.read_text())["state"]["iteration"]
    assert 1 <= at_kill < 6

    server = server_factory(db=db, workers=1)
    with Client(server.url) as api:
        first = api.wait(interrupted, progress=False, timeout=180)
        second = api.wait(uninterrupted, progress=False, timeout=180)
        assert first["status"] == second["status"] == "succeeded", (first, second)
        assert first["attempts"] == 2 and second["attempts"] == 1
        assert before <= at_kill
        a, b = api.result(interrupted), api.result(uninterrupted)
    assert (a["resumed_from"], a["evaluations"]) == (at_kill, (6 - at_kill) * 10)
    assert (b["resumed_from"], b["evaluations"]) == (0, 60)
    assert a["history"][:at_kill] == json.loads(checkpoint.read_text())["state"][
        "history"][:at_kill]
    assert a["best_cost"] == b["best_cost"]
    assert a["best_parameters"] == b["best_parameters"]
    if "gamma" in a:
        assert a["gamma"] == b["gamma"]


def test_bad_input_gets_a_4xx_naming_the_problem(real_tasks, server_factory):
    server = server_factory(workers=0)
    post = lambda body, **kw: httpx2.post(server.url + "/jobs", timeout=30, **kw)  # noqa: E731
    cases = [
        (post(None, content=b'{"system": "serial",', headers={"content-type":
                                                                "application/json"}),
         ["malformed JSON"]),
        (post(None, json={"options": {"particles": "twelve"}}), ["options.particles"]),
        (post(None, json={"system": "no-such-arm"}), ["no-such-arm"]),
        (post(None, json={"options": {"particles": -5}}), ["options.particles", "1"]),
        (post(None, json={"kind": "invert", "output": {"gamma": [[0.1, 0.2, 0.3]]}}),
         ["Gamma has shape (1, 3)"]),
        (post(None, json={"bounds": {"lower": [0.0], "upper": [1.0]}}), ["bounds need"]),
        (post(None, json={"simulate": 0}), ["simulate", "boolean"]),
        (post(None, json={"options": {"particles": 1000, "iterations": 1000}}),
         ["particles x iterations", "limit"]),
        (post(None, json={"modes": 99}), ["modes"]),
        (post(None, json={"kind": "invert", "system": _three_arm_chain()}),
         ["as many joint coordinates as equations", "n_r = 3"]),
        (post(None, json={"kind": "invert", "system": _serial_with(trajectory=None)}),
         ["has no trajectory"]),
        (post(None, json={"kind": "invert", "system": _serial_with(trajectory={
            "start": [0.15, -0.45], "end": [3.0, -0.45]})}), ["outside the workspace"]),
        (post(None, json={"kind": "invert", "system": "parallel",
                          "output": {"weights": [0.5, 0.5]}}), ["output.weights", "6"]),
        (post(None, json={"kind": "invert", "system": "serial", "approach": "servo"}),
         ["approach applies to systems with a kinematic loop"]),
        (post(None, content=json.dumps({"system": _serial_with(material={  # Infinity
            "E": float("inf")})}), headers={"content-type": "application/json"}),
         ["system.material.E", "finite number"]),
        (post(None, content=b"[" + b"1," * 600_000 + b"1]",
              headers={"content-type": "application/json"}), ["exceeds the limit", "bytes"]),
        (httpx2.get(server.url + "/jobs", params={"status": "done"}), ["status"]),
        (httpx2.get(server.url + "/jobs/0123/artifacts/x.csv"), ["no job with id"]),
    ]
    for response, words in cases:
        assert 400 <= response.status_code < 500, response.text
        assert response.status_code != 500
        body = response.json()
        assert isinstance(body["detail"], str)
        for w in words:
            assert w.lower() in body["detail"].lower(), (w, body)


def _serial_with(**fields):
    from relocate.systems import preset

    return {**preset("serial").model_dump(mode="json"), **fields}


def _three_arm_chain():
    spec = _serial_with()
    third = json.loads(json.dumps(spec["bodies"][1]))
    third["name"], third["joint"]["parent"], third["joint"]["at"] = "arm3", "arm2", 0.2
    spec["bodies"].append(third)
    spec["end_effector"] = {"body": "arm3"}
    return spec


def test_invert_jobs_that_can_run_are_accepted(real_tasks, server_factory):
    """The counterparts of the refused inversions: a parallel inversion with its
    approach, and an inversion with options a swarm limit would refuse."""
    server = server_factory(workers=0, env={"RELOCATE_MAX_EVALUATIONS": "10"})
    for body in [{"kind": "invert", "system": "parallel", "output": "rigid",
                  "approach": "transform", "method": "stable"},
                 {"kind": "invert", "system": "serial", "output": "rigid",
                  "options": {"particles": 100, "iterations": 50}}]:
        r = httpx2.post(server.url + "/jobs", json=body, timeout=60)
        assert r.status_code == 202, r.text
        stored = httpx2.get(server.url + r.headers["location"], timeout=30).json()
        assert stored["request"]["approach"] == body.get("approach")
    r = httpx2.post(server.url + "/jobs", json={"options": {"particles": 4,
                                                            "iterations": 4}}, timeout=30)
    assert r.status_code == 422 and "limit of 10" in r.json()["detail"]


def test_token_401_without_200_with(real_tasks, server_factory):
    server = server_factory(workers=0, env={"RELOCATE_TOKEN": "n1ght-0wl"})
    assert httpx2.get(server.url + "/health").status_code == 200
    for path in ("/jobs", "/systems", "/jobs/abc", "/openapi.json"):
        expected = 200 if path == "/openapi.json" else 401
        assert httpx2.get(server.url + path).status_code == expected, path
    r = httpx2.post(server.url + "/jobs", json=SMALL)
    assert r.status_code == 401 and r.json()["detail"] == "missing bearer token"
    with pytest.raises(ApiError) as err:
        Client(server.url, token="wrong").list()
    assert err.value.status == 401 and "invalid bearer token" in err.value.message
    with Client(server.url, token="n1ght-0wl") as api:
        assert api.list() == []
        job_id = api.submit(SMALL)
        assert api.get(job_id)["status"] == "queued"
        assert len(api.systems()) >= 1


def test_concurrency_one_second_job_waits_queued(real_tasks, server_factory):
    server = server_factory(workers=1)
    small = {**SMALL, "options": {"particles": 8, "iterations": 3, "seed": 1}}
    with Client(server.url) as api:
        a, b = api.submit(small), api.submit(small)
        wait_until(lambda: api.get(a)["status"] != "queued", step=0.02)
        states = []  # (status of a, status of b) from one snapshot of the store
        while True:
            jobs = {j["id"]: j["status"] for j in api.list()}
            if jobs[a] != "running":
                break
            states.append(jobs[b])
            time.sleep(0.02)
        assert states and set(states) == {"queued"}
        job_a = api.wait(a, progress=False, timeout=120)
        job_b = api.wait(b, progress=False, timeout=120)
    assert job_a["status"] == job_b["status"] == "succeeded"
    assert job_b["started_at"] >= job_a["finished_at"]


def test_nightly_against_a_server_detects_a_planted_regression(real_tasks, server_factory,
                                                               tmp_path):
    server = server_factory(workers=1)
    config = tmp_path / "nightly.yaml"
    config.write_text(
        "tolerance: 0.05\n"
        "jobs:\n"
        "  - name: serial-small\n"
        "    request: {kind: optimize, system: serial,\n"
        "              options: {particles: 8, iterations: 3, seed: 2}}\n")
    out = tmp_path / "reports"
    command = [sys.executable, "-m", "relocate.cli", "nightly", "--config", str(config),
               "--out", str(out), "--server", server.url]
    first = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stdout + first.stderr
    assert "no previous report" in first.stdout and "no regression" in first.stdout
    today = out / dt.date.today().isoformat()
    report = json.loads((today / "report.json").read_text())
    job = report["jobs"][0]
    assert job["status"] == "succeeded" and job["cost"] > 0 and job["figures"]
    assert (today / "report.md").read_text().count("![") == len(job["figures"])
    for fig in job["figures"]:
        assert (today / fig).read_bytes()[:4] == b"\x89PNG"

    # plant an earlier report that was better and had another verdict
    planted = out / "2000-01-01"
    shutil.copytree(today, planted)
    old = json.loads((planted / "report.json").read_text())
    old["date"] = "2000-01-01"
    old["jobs"][0]["metrics"]["best_cost"] = job["metrics"]["best_cost"] / 2
    old["jobs"][0]["verdict"] = "planted-verdict"
    (planted / "report.json").write_text(json.dumps(old))
    shutil.rmtree(today)

    second = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert second.returncode == 1, second.stdout + second.stderr
    assert "REGRESSION: serial-small: verdict changed from 'planted-verdict'" in second.stdout
    assert "REGRESSION: serial-small: best_cost = " in second.stdout
    assert "is worse than" in second.stdout
    report = json.loads((today / "report.json").read_text())
    assert report["previous"]["date"] == "2000-01-01" and len(report["regressions"]) == 2
    assert "regression" in (today / "report.md").read_text()


def test_nightly_in_process_writes_a_dated_report(real_tasks, tmp_path):
    from relocate.nightly import NightlyConfig, run_nightly

    config = NightlyConfig.model_validate({"jobs": [
        {"name": "tiny", "request": {"system": "serial",
                                     "options": {"particles": 8, "iterations": 3, "seed": 4}}},
        {"name": "broken", "request": {"system": "no-such-arm"}},
    ]})
    outcome = run_nightly(config, tmp_path, date=dt.date(2031, 5, 6))
    assert outcome.folder == tmp_path / "2031-05-06"
    tiny, broken = outcome.report["jobs"]
    assert tiny["status"] == "succeeded" and tiny["cost"] > 0 and tiny["verdict"]
    assert broken["status"] == "failed" and "no-such-arm" in broken["error"]
    assert outcome.exit_code == 1 and outcome.failures and not outcome.regressions
    assert (outcome.folder / "tiny" / "history.csv").is_file()
    assert "| tiny | succeeded |" in (outcome.folder / "report.md").read_text()
