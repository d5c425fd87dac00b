"""Faults against a real server (uvicorn in a subprocess, the real store and runner): a
job that kills its own server ends failed after the crash limit, and a load of identical
jobs survives two SIGKILLs of the server with nothing lost, nothing completed twice and
identical results."""

from __future__ import annotations

import signal
import sqlite3
import sys
import textwrap
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx2
import pytest

from relocate.jobs.store import DEFAULT_MAX_CRASHES

pytestmark = pytest.mark.slow

#: a server whose task SIGKILLs the process running it (the server itself: jobs run in
#: worker threads), writing the pid of each attempt first
KILLER = textwrap.dedent("""
    import argparse, os, signal, time
    from pathlib import Path

    import uvicorn

    from api.app import create_app
    from api.settings import Settings


    def kill_own_process(request, workdir, progress=None, should_cancel=None):
        with open(Path(workdir) / "attempts.txt", "a") as fh:
            fh.write(f"{os.getpid()}\\n")
        # the runner can start the job before the server has answered the POST that
        # queued it: let the 202 go out first, then die
        time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGKILL)


    p = argparse.ArgumentParser()
    p.add_argument("command")
    for name in ("--host", "--port", "--db", "--workers", "--log-level"):
        p.add_argument(name)
    a = p.parse_args()
    app = create_app(Settings(db=a.db, workers=int(a.workers)), task=kill_own_process)
    uvicorn.run(app, host=a.host, port=int(a.port), log_level=a.log_level)
""")

#: small, and with a feasible optimum (f = 2.7 mm on the paper's model, where so small a
#: swarm finds one; on the default 3 arm modes it does not), so that identical results
#: mean identical designs rather than the default value of an all-infeasible swarm
SMALL = {"kind": "optimize", "system": "serial-paper",
         "options": {"particles": 6, "iterations": 3, "seed": 1}}


def test_a_job_that_kills_its_server_ends_failed_after_the_crash_limit(server_factory,
                                                                        tmp_path):
    """The task SIGKILLs its own process. The restarted server runs it again until it
    has crashed the server DEFAULT_MAX_CRASHES (3) times; the next start fails it with
    the reason, and the server then stays up."""
    script = tmp_path / "killer_server.py"
    script.write_text(KILLER)
    server = server_factory(command=[sys.executable, str(script)])  # empty queue: up
    r = httpx2.post(server.url + "/jobs", json=SMALL, timeout=30)
    assert r.status_code == 202, r.text
    job_id = r.json()["id"]
    for _ in range(DEFAULT_MAX_CRASHES):
        assert server.proc.wait(60) == -signal.SIGKILL
        if _ < DEFAULT_MAX_CRASHES - 1:
            server.launch()  # recovers the job, runs it, dies again
    server.start()  # the third crash is counted: the job fails, the server stays up
    job = httpx2.get(f"{server.url}/jobs/{job_id}", timeout=30).json()
    assert job["status"] == "failed", job
    assert (job["attempts"], job["crashes"]) == (3, 3)
    assert job["error"] == ("the server died while running this job in 3 attempts (the "
                            "limit is 3 crashes): it is not run again; the server log has "
                            "its last messages")
    pids = (server.db.parent / job_id / "attempts.txt").read_text().split()
    assert len(pids) == len(set(pids)) == 3  # three attempts, in three processes
    time.sleep(1.0)
    assert server.proc.poll() is None  # not run a fourth time
    assert httpx2.get(server.url + "/health", timeout=10).json()["queued"] == 0


def _comparable(result: dict) -> dict:
    """A result without what legitimately differs between runs of one request: wall
    times, and where a run resumed and how many evaluations that attempt made."""
    out = {k: v for k, v in result.items()
           if k not in ("seconds", "resumed_from", "evaluations")}
    out["history"] = [{k: v for k, v in h.items() if k != "seconds"}
                      for h in result["history"]]
    return out


def test_load_with_two_sigkills_loses_nothing_and_completes_each_job_once(server_factory,
                                                                           tmp_path):
    """24 identical seeded jobs from 6 client threads on a server with 2 workers; the
    server is SIGKILLed twice while jobs run (each time with a job mid-run, past its
    first checkpoint) and restarted on the same store. Every submitted job succeeds,
    none is lost, the store records one completion per job, and all 24 results are
    identical (the resumed ones included)."""
    server = server_factory(workers=2)
    ids, lock = [], threading.Lock()

    def client(k):
        with httpx2.Client(base_url=server.url, timeout=60) as http:
            for _ in range(4):
                r = http.post("/jobs", json=SMALL)
                assert r.status_code == 202, r.text
                with lock:
                    ids.append(r.json()["id"])

    with ThreadPoolExecutor(6) as pool:
        list(pool.map(client, range(6)))
    assert len(ids) == len(set(ids)) == 24

    def jobs():
        return httpx2.get(server.url + "/jobs", params={"limit": 500}, timeout=30).json()

    def kill_mid_run(done_before: int):
        """SIGKILL once at least ``done_before`` jobs succeeded and a job is running past
        its first iteration (so a checkpoint exists to resume from)."""
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            items = jobs()["items"]
            done = sum(j["status"] == "succeeded" for j in items)
            mid = [j for j in items if j["status"] == "running"
                   and j["progress"]["iteration"] >= 1]
            if done >= done_before and mid:
                server.kill()
                return [j["id"] for j in mid]
            time.sleep(0.02)
        raise AssertionError("no job was running mid-way")

    interrupted = kill_mid_run(2)
    server.start()
    interrupted += kill_mid_run(10)
    server.start()
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        items = jobs()["items"]
        if all(j["status"] in ("succeeded", "failed", "cancelled") for j in items):
            break
        time.sleep(0.1)
    assert sorted(j["id"] for j in items) == sorted(ids)  # none lost, none added
    assert {j["status"] for j in items} == {"succeeded"}, [j["error"] for j in items]
    con = sqlite3.connect(server.db)
    completions = dict(con.execute("SELECT id, completions FROM jobs"))
    crashes = dict(con.execute("SELECT id, crashes FROM jobs"))
    con.close()
    assert completions == dict.fromkeys(ids, 1)  # none ran to completion twice
    crashed = {i for i in ids if crashes[i] >= 1}
    assert crashed & set(interrupted) and sum(crashes.values()) >= 2
    with httpx2.Client(base_url=server.url, timeout=30) as http:
        results = {i: http.get(f"/jobs/{i}/result").json() for i in ids}
    resumed = [i for i in ids if results[i]["resumed_from"] > 0]
    assert resumed and set(resumed) <= crashed  # real resumes, of crashed jobs only
    reference = _comparable(results[ids[0]])
    assert reference["best_cost"] < 0.01 and reference["verdict"] == "minimum_phase"
    assert all(_comparable(r) == reference for r in results.values())
