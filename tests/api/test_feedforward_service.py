"""Feedforward on demand through the service: a ``feedforward`` job submitted by
relocate.client.Client.feedforward to a real server, its CSV and JSON export (columns
and units of docs/service.md), the dashboard's view of the motion and its errors, and
the refusal of a motion outside the workspace with its time and point."""

from __future__ import annotations

import csv
import importlib.util
import io
import json
from pathlib import Path

import httpx2
import numpy as np
import pytest

from relocate.client import ApiError, Client
from relocate.plant import make_plant

_spec = importlib.util.spec_from_file_location("_api_fixtures",
                                               Path(__file__).with_name("conftest.py"))
_fixtures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_fixtures)
Server = _fixtures.Server

MOTION = {"kind": "line", "start": [0.20, -0.40], "end": [0.32, -0.50], "t0": 0.2,
          "tf": 1.2, "horizon": 1.6}


@pytest.fixture(scope="module")
def server(real_tasks, tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("feedforward") / "jobs.db", workers=1).start()
    yield s
    s.kill()


@pytest.fixture(scope="module")
def gamma():
    """A minimum-phase output of the serial preset: 0.9 x its geometric Gamma."""
    return (0.9 * make_plant("serial").geometric()).tolist()


def test_feedforward_job_exports_the_motion_at_the_rate(server, gamma, tmp_path):
    with Client(server.url) as api:
        r = api.feedforward("serial", {"gamma": gamma}, MOTION, rate=500)
        assert r["status"] == "ok" and r["engine"] == "compiled"
        assert r["samples"] == 801 and r["rate_hz"] == 500
        assert r["zero_dynamics"]["verdict"] == "minimum_phase"
        assert 0 < r["max_e_inverse_m"] < 0.01
        assert r["units"]["T1"] == "N m" and r["units"]["alpha_dot"] == "rad/s"
        assert {"feedforward.csv", "feedforward.json", "errors.csv"} <= set(r["artifacts"])
        path = api.artifact(r["job"], "feedforward.csv", tmp_path)
        rows = list(csv.reader(io.StringIO(path.read_text())))
        assert rows[0][:7] == ["t", "T1", "T2", "alpha", "beta", "alpha_dot", "beta_dot"]
        t = np.array([float(x[0]) for x in rows[1:]])
        np.testing.assert_allclose(np.diff(t), 1 / 500, rtol=1e-9)
        data = json.loads(api.artifact(r["job"], "feedforward.json", tmp_path).read_text())
        assert data["units"]["t"] == "s" and len(data["data"]["T1"]) == 801
        # at rest before t0, at the motion's end after tf
        assert data["data"]["T1"][0] == 0 and data["data"]["e"][0] < 1e-12
        np.testing.assert_allclose([data["data"]["x_d"][-1], data["data"]["y_d"][-1]],
                                   MOTION["end"], atol=1e-12)
        view = httpx2.get(f"{server.url}/ui/api/jobs/{r['job']}/view", timeout=30).json()
        path_xy = np.stack([view["drawing"]["path"]["x"], view["drawing"]["path"]["y"]], 1)
        np.testing.assert_allclose(path_xy[[0, -1]], [MOTION["start"], MOTION["end"]],
                                   atol=1e-9)
        e = httpx2.get(f"{server.url}/ui/api/jobs/{r['job']}/errors", timeout=30).json()
        assert abs(e["max"]["e_abs"] - r["max_e_inverse_m"]) < 1e-12


def test_a_motion_outside_the_workspace_is_refused_with_time_and_point(server, gamma):
    far = {**MOTION, "end": [0.70, -0.50]}  # beyond the arm's reach of 0.6385 m
    with Client(server.url) as api, pytest.raises(ApiError) as err:
        api.feedforward("serial", {"gamma": gamma}, far)
    assert err.value.status == 422
    assert "outside the workspace" in err.value.message and "t = " in err.value.message


def test_a_diverging_output_is_a_result_with_its_reason(server):
    with Client(server.url) as api:
        r = api.feedforward("serial", "geometric", MOTION)
    assert r["status"] == "diverged" and "t = " in r["message"]
    assert r["zero_dynamics"]["verdict"] == "non_minimum_phase"
    assert "feedforward.csv" not in r["artifacts"]
