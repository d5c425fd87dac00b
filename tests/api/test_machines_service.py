"""Your own machine through the service: an inline spec of each new kind (the single
link's joints task, gravity, the pose, waypoints, samples as inline arrays) validated by
POST /systems/validate, run as jobs by a real server through the Python client, the
dashboard's view with the path drawing, and the bad specs' 4xx answers naming their
field."""

from __future__ import annotations

import copy
import importlib.util
from pathlib import Path

import httpx2
import numpy as np
import pytest

from relocate.client import ApiError, Client
from relocate.systems import load_spec

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
# the Server of this folder's conftest.py (a plain import would find tests/conftest.py
# when both folders are collected)
_spec = importlib.util.spec_from_file_location("_api_fixtures",
                                               Path(__file__).with_name("conftest.py"))
_fixtures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_fixtures)
Server = _fixtures.Server


@pytest.fixture(scope="module")
def server(real_tasks, tmp_path_factory):
    """One real server (two workers) for the module's tests."""
    s = Server(tmp_path_factory.mktemp("machines") / "jobs.db", workers=2).start()
    yield s
    s.kill()


def inline(name):
    """An example as the API takes it: data, the samples inline (no file)."""
    return load_spec(EXAMPLES / f"{name}.yaml").model_dump(mode="json")


def test_validate_describes_the_task_the_path_and_gravity(server):
    post = lambda body: httpx2.post(server.url + "/systems/validate", json=body,  # noqa: E731
                                    timeout=60)
    r = post(inline("vertical_two_link"))
    assert r.status_code == 200, r.text
    d = r.json()["derived"]
    assert d["task"] == "end_effector" and d["trajectory"]["kind"] == "line"
    assert d["gravity"]["static_deflection_m"] > 1e-3
    assert 0.9 < d["minimum_phase_scale"]["scale"] < 0.95
    r = post(inline("two_link_samples"))
    assert r.status_code == 200 and r.json()["spec"]["trajectory"]["kind"] == "samples"
    bad = inline("two_link_samples")
    bad["trajectory"]["csv"] = "/etc/passwd"  # the API takes data, never a path
    r = post(bad)
    assert r.status_code == 422 and "trajectory.csv" in r.text
    far = inline("pick_and_place")
    far["trajectory"]["points"][1] = [0.7, -0.3]
    r = post(far)
    assert r.status_code == 422 and "outside the workspace" in r.json()["detail"]


def test_jobs_of_the_new_machines_through_the_client(server):
    """Inversions of the joints task, the pose and inline samples, and a small swarm on
    the single link, submitted through relocate.client.Client to a real server; the
    results carry the path drawing the dashboard shows (its view answers with it)."""
    jobs = {}
    with Client(server.url) as api:
        for name in ("single_link", "three_link_pose", "two_link_samples"):
            jobs[name] = api.submit({"kind": "invert", "system": inline(name),
                                     "output": "rigid", "method": "classical"})
        jobs["swarm"] = api.submit({"kind": "optimize", "system": inline("single_link"),
                                    "options": {"particles": 6, "iterations": 2, "seed": 1}})
        for name, job_id in jobs.items():
            job = api.wait(job_id, progress=False, timeout=600)
            assert job["status"] == "succeeded", (name, job)
            result = api.result(job_id)
            d = result["drawing"]
            assert len(d["path"]["x"]) == 120 and len(d["start"]) == len(d["end"]) >= 1
            if name != "swarm":
                assert result["status"] == "ok" and result["max_e_inverse_m"] > 0
        assert api.result(jobs["three_link_pose"])["task"] == "pose"
        assert "max_e_phi_inverse_rad" in api.result(jobs["three_link_pose"])
        swarm = api.result(jobs["swarm"])
        assert swarm["best_cost"] < api.result(jobs["single_link"])["max_e_inverse_m"]
    view = httpx2.get(f"{server.url}/ui/api/jobs/{jobs['two_link_samples']}/view",
                      timeout=30).json()
    path = np.stack([view["drawing"]["path"]["x"], view["drawing"]["path"]["y"]], 1)
    np.testing.assert_allclose(path[[0, -1]], [[0.12, -0.40], [0.30, -0.40]], atol=1e-9)


@pytest.mark.parametrize("change, status, words", [
    (lambda d: d.update(task="end_effector"), 422, ["system.task", "2 coordinates for 1"]),
    (lambda d: d["trajectory"].update(end=[0.8, 0.1]), 422, ["system.trajectory.end"]),
    (lambda d: d["trajectory"].update(kind="samples", t=[0.2, 0.3], points=[[0.0], [0.5]]),
     422, ["trajectory.points", "not at rest"]),
])
def test_bad_inline_specs_get_a_4xx_naming_the_field(server, change, status, words):
    data = copy.deepcopy(inline("single_link"))
    change(data)
    if data["trajectory"]["kind"] == "samples":  # moving at both ends
        data["trajectory"] = {"kind": "samples", "t": [0.2, 0.3, 0.4, 0.5],
                              "points": [[0.0], [0.3], [0.6], [0.9]], "horizon": 2.0}
    with Client(server.url) as api:
        with pytest.raises(ApiError) as err:
            api.submit({"kind": "invert", "system": data, "output": "rigid"})
    assert err.value.status == status
    for w in words:
        assert w in err.value.message, err.value.message
