"""Fixtures of the service tests: a small real task for the in-process queue tests, an
in-process app, and real uvicorn servers on free loopback ports (started as
subprocesses of ``relocate serve``, always killed at the end)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx2
import numpy as np
import pytest

from relocate.jobs import JobStore

#: requests small enough for the API tests (the real task, 8-12 particles, 3-6 iterations)
SMALL = {"kind": "optimize", "system": "serial",
         "options": {"particles": 12, "iterations": 4, "seed": 3}}


class SmallCancelled(Exception):
    """The small task's cancellation."""


@pytest.fixture
def store(tmp_path):
    """A fresh job store in the test's temporary folder, closed afterwards."""
    s = JobStore(tmp_path / "jobs.db")
    yield s
    s.close()


def random_search(request, workdir, progress=None, should_cancel=None, delay=0.02):
    """A small real task with the contract of relocate.tasks.run_task: a seeded random
    search minimizing |x - 1|^2 over ``particles`` candidates per iteration, with a
    checkpoint (``workdir/checkpoint.json``) after every iteration from which it resumes;
    every iteration it computes is appended to ``workdir/computed.txt`` (so a test can
    tell a resume from a restart).

    ``request["options"]["fail"]`` makes it raise (``"value"``: ValueError, else
    RuntimeError) at iteration 1; ``request["options"]["delay"]`` slows iterations down.
    """
    opts = request.get("options", {})
    n_iter, n_part = int(opts.get("iterations", 5)), int(opts.get("particles", 4))
    delay = float(opts.get("delay", delay))
    ckpt = Path(workdir) / "checkpoint.json"
    rng = np.random.default_rng(int(opts.get("seed", 0)))
    start, best, history = 0, np.inf, []
    if ckpt.exists():
        state = json.loads(ckpt.read_text())
        start, best, history = state["iteration"], state["best"], state["history"]
        rng.bit_generator.state = state["rng"]
    for k in range(start, n_iter):
        if should_cancel is not None and should_cancel():
            raise SmallCancelled(f"cancelled at iteration {k}")
        if opts.get("fail") and k == 1:
            raise (ValueError if opts["fail"] == "value" else RuntimeError)("planted failure")
        x = rng.uniform(-2, 2, (n_part, 3))
        best = min(best, float(((x - 1.0) ** 2).sum(axis=1).min()))
        history.append(best)
        with open(Path(workdir) / "computed.txt", "a") as fh:  # what each call computed
            fh.write(f"{k + 1}\n")
        time.sleep(delay)
        ckpt.write_text(json.dumps({"iteration": k + 1, "best": best, "history": history,
                                    "rng": rng.bit_generator.state}))
        if progress is not None:
            progress({"iteration": k + 1, "iterations": n_iter, "best_cost": best,
                      "feasible_fraction": 1.0})
    (Path(workdir) / "history.csv").write_text(
        "iteration,best_cost\n" + "".join(f"{i + 1},{f}\n" for i, f in enumerate(history)))
    result = {"best_cost": best, "best_parameters": [1.0, 1.0, 1.0], "verdict": "stable",
              "history": history}
    (Path(workdir) / "result.json").write_text(json.dumps(result))
    return result


def small_validate(request):
    """The small task's cheap check (the contract of relocate.tasks.validate_request)."""
    if isinstance(request.get("system"), str) and request["system"] not in ("serial",):
        raise ValueError(f"unknown preset {request['system']!r}")


@pytest.fixture
def small_task():
    """The small real task (see random_search)."""
    return random_search


def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: the checkout these tests belong to: the servers they start import it, not another
#: installed copy of relocate
ROOT = Path(__file__).resolve().parents[2]


class Server:
    """``relocate serve`` in a subprocess on a free loopback port.

    ``command`` replaces ``python -m relocate.cli`` (a script taking the same ``serve``
    arguments, e.g. one that builds the app with a task of its own)."""

    def __init__(self, db: Path, workers: int = 1, env: dict[str, str] | None = None,
                 log: Path | None = None, command: list[str] | None = None):
        self.db, self.workers = Path(db), workers
        base = {k: v for k, v in os.environ.items() if not k.startswith("RELOCATE_")}
        path = os.pathsep.join(p for p in (str(ROOT), base.get("PYTHONPATH")) if p)
        self.env = {**base, "MPLBACKEND": "Agg", "PYTHONPATH": path, **(env or {})}
        self.log = log or self.db.parent / "server.log"
        self.command = command or [sys.executable, "-m", "relocate.cli"]
        self.proc: subprocess.Popen | None = None
        self.url = ""

    def launch(self) -> Server:
        """Start the process on a new free port, without waiting for it."""
        self._close_log()
        port = free_port()
        self.url = f"http://127.0.0.1:{port}"
        self.log.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log, "ab")  # noqa: SIM115 - closed by kill() / stop()
        self.proc = subprocess.Popen(
            [*self.command, "serve", "--host", "127.0.0.1",
             "--port", str(port), "--db", str(self.db), "--workers", str(self.workers),
             "--log-level", "warning"],
            env=self.env, stdout=self._log, stderr=subprocess.STDOUT, cwd=ROOT)
        return self

    def start(self, timeout: float = 60.0) -> Server:
        """Start and wait until /health answers."""
        self.launch()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n"
                                   + self.log.read_text(errors="replace")[-3000:])
            try:
                if httpx2.get(self.url + "/health", timeout=2).status_code == 200:
                    return self
            except httpx2.HTTPError:
                pass
            time.sleep(0.1)
        self.kill()
        raise RuntimeError("server did not answer /health in time:\n"
                           + self.log.read_text(errors="replace")[-3000:])

    def kill(self) -> None:
        """SIGKILL (no cleanup at all), and wait for the process to be gone."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(30)
        self._close_log()

    def stop(self) -> None:
        """SIGTERM (graceful), SIGKILL after 30 s."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.kill()
        self._close_log()

    def _close_log(self) -> None:
        if getattr(self, "_log", None) is not None:
            self._log.close()
            self._log = None


@pytest.fixture
def server_factory(tmp_path):
    """``make(db=None, workers=1, env=None, command=None) -> Server`` (started); every
    server is killed at the end of the test."""
    servers: list[Server] = []

    def make(db: Path | None = None, workers: int = 1, env: dict[str, str] | None = None,
             command: list[str] | None = None):
        s = Server(db or tmp_path / "store" / "jobs.db", workers, env, command=command)
        servers.append(s)
        return s.start()

    yield make
    for s in servers:
        s.kill()


@pytest.fixture(scope="module")
def real_tasks():
    """relocate.tasks (the real computation) for the end-to-end tests: a plain import, so
    that an import error fails them instead of skipping them."""
    import relocate.tasks

    return relocate.tasks
