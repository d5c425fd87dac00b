"""Benchmark: the service under load and faults. A real ``relocate serve`` (uvicorn, the
SQLite store, the runner, the real computation) with ``--workers`` job workers gets
``--jobs`` identical seeded small optimizations from ``--clients`` client threads; while
they run, the server is SIGKILLed ``--kills`` times (each time with a job past its first
checkpoint, spread evenly over the run) and restarted on the same store.

Run: ``python benchmarks/bench_service.py [--jobs 500] [--kills 10] [--workers 2]``.
Prints the figures: wall time, throughput, time the server was down, jobs interrupted
and resumed, and the checks: lost jobs (submitted but not succeeded, or missing from the
store), duplicates (jobs the store recorded as finished more than once) and distinct
results (1 when every job, resumed or not, gave the same result). Exits with 1 if a job
was lost or duplicated or the results differ.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx2

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``relocate serve`` in a subprocess (this checkout's relocate)."""

    def __init__(self, db: Path, workers: int, log: Path):
        self.db, self.workers, self.log = db, workers, log
        env = {k: v for k, v in os.environ.items() if not k.startswith("RELOCATE_")}
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH"))
                                            if p)
        self.env = {**env, "MPLBACKEND": "Agg"}
        self.proc: subprocess.Popen | None = None
        self.url = ""

    def start(self, timeout: float = 120.0) -> float:
        """Start and wait for /health; returns the seconds it took."""
        t0 = time.monotonic()
        port = free_port()
        self.url = f"http://127.0.0.1:{port}"
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "relocate.cli", "serve", "--port", str(port),
                 "--db", str(self.db), "--workers", str(self.workers),
                 "--log-level", "warning"], env=self.env, stdout=log,
                stderr=subprocess.STDOUT, cwd=ROOT)
        while time.monotonic() - t0 < timeout:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the server exited with {self.proc.returncode}; see "
                                   f"{self.log}")
            try:
                if httpx2.get(self.url + "/health", timeout=2).status_code == 200:
                    return time.monotonic() - t0
            except httpx2.HTTPError:
                pass
            time.sleep(0.05)
        self.kill()
        raise RuntimeError(f"the server did not answer in {timeout} s; see {self.log}")

    def kill(self) -> None:
        """SIGKILL, and wait for the process to be gone."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(30)


def comparable(result: dict) -> str:
    """A result without what legitimately differs between runs of one request (wall
    times; where an attempt resumed and how many evaluations it made), as JSON text."""
    out = {k: v for k, v in result.items()
           if k not in ("seconds", "resumed_from", "evaluations")}
    out["history"] = [{k: v for k, v in h.items() if k != "seconds"}
                      for h in result.get("history", [])]
    return json.dumps(out, sort_keys=True)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures; returns the exit code."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--jobs", type=int, default=500)
    p.add_argument("--kills", type=int, default=10)
    p.add_argument("--workers", type=int, default=2, help="jobs running at once")
    p.add_argument("--clients", type=int, default=6, help="client threads submitting")
    p.add_argument("--particles", type=int, default=6)
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--dir", type=Path, default=None,
                   help="folder of the store and the server log (default: a temporary one)")
    args = p.parse_args(argv)
    if args.iterations < 2:
        p.error("--iterations must be >= 2 (a kill must find a job past a checkpoint)")
    folder = args.dir or Path(tempfile.mkdtemp(prefix="relocate-bench-service-"))
    folder.mkdir(parents=True, exist_ok=True)
    request = {"kind": "optimize", "system": "serial",
               "options": {"particles": args.particles, "iterations": args.iterations,
                           "seed": args.seed}}
    server = Server(folder / "jobs.db", args.workers, folder / "server.log")
    print(f"relocate service benchmark: {args.jobs} jobs {json.dumps(request)}, "
          f"{args.workers} workers, {args.clients} client threads, {args.kills} SIGKILLs; "
          f"store {server.db}")
    print(f"python {platform.python_version()}, {platform.machine()}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at the start")
    server.start()
    t0 = time.monotonic()
    ids: list[str] = []
    lock = threading.Lock()
    share = [args.jobs // args.clients + (k < args.jobs % args.clients)
             for k in range(args.clients)]

    def client(n: int) -> None:
        with httpx2.Client(base_url=server.url, timeout=60) as http:
            for _ in range(n):
                r = http.post("/jobs", json=request)
                r.raise_for_status()
                with lock:
                    ids.append(r.json()["id"])

    with ThreadPoolExecutor(args.clients) as pool:
        list(pool.map(client, share))
    t_submitted = time.monotonic() - t0

    def jobs() -> list[dict]:
        out, offset = [], 0
        while True:
            page = httpx2.get(server.url + "/jobs", params={"limit": 500, "offset": offset},
                              timeout=60).json()
            out += page["items"]
            offset += len(page["items"])
            if offset >= page["total"] or not page["items"]:
                return out

    down, interrupted = 0.0, set()
    for k in range(args.kills):
        target = (k + 1) * args.jobs // (args.kills + 1)
        while True:
            items = jobs()
            done = sum(j["status"] == "succeeded" for j in items)
            mid = [j["id"] for j in items if j["status"] == "running"
                   and 1 <= j["progress"]["iteration"] < args.iterations]
            if done >= target and mid:
                break
            time.sleep(0.02)
        t_kill = time.monotonic()
        server.kill()
        interrupted |= set(mid)
        server.start()
        down += time.monotonic() - t_kill
        print(f"  kill {k + 1}: after {done} of {args.jobs} jobs, "
              f"{len(mid)} job(s) mid-run; up again in {time.monotonic() - t_kill:.1f} s",
              flush=True)
    while True:
        items = jobs()
        if all(j["status"] in ("succeeded", "failed", "cancelled") for j in items):
            break
        time.sleep(0.2)
    wall = time.monotonic() - t0
    with httpx2.Client(base_url=server.url, timeout=60) as http:
        results = {i: http.get(f"/jobs/{i}/result").json() for i in ids
                   if http.get(f"/jobs/{i}").json()["status"] == "succeeded"}
    server.kill()

    con = sqlite3.connect(server.db)
    rows = {r[0]: r[1:] for r in con.execute(
        "SELECT id, status, completions, crashes, attempts FROM jobs")}
    con.close()
    lost = [i for i in ids if i not in rows or rows[i][0] != "succeeded"]
    duplicates = [i for i, r in rows.items() if r[1] > 1]
    extra = set(rows) - set(ids)
    distinct = len({comparable(r) for r in results.values()})
    resumed = sum(r.get("resumed_from", 0) > 0 for r in results.values())
    crashed = sum(r[2] > 0 for r in rows.values())
    some = next(iter(results.values()), {})
    print(f"jobs submitted              {len(ids)} (in {t_submitted:.1f} s)")
    print(f"wall time                   {wall:.1f} s (submission to the last job's end)")
    print(f"throughput                  {len(results) / wall * 60:.1f} jobs/min "
          f"({wall / max(len(results), 1):.2f} s per job with {args.workers} workers)")
    print(f"server down                 {down:.1f} s in all ({args.kills} restarts, "
          f"{down / max(args.kills, 1):.1f} s each)")
    print(f"jobs interrupted by a kill  {crashed} ({len(interrupted)} seen mid-run), "
          f"resumed from a checkpoint {resumed}")
    print(f"attempts                    {sum(r[3] for r in rows.values())} for "
          f"{len(rows)} jobs")
    print(f"lost                        {len(lost)}")
    print(f"duplicates                  {len(duplicates)}")
    print(f"jobs not submitted          {len(extra)}")
    print(f"distinct results            {distinct} (best f = {some.get('best_cost')!r} m, "
          f"{some.get('verdict')})")
    ok = not lost and not duplicates and not extra and distinct == 1
    print("OK" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
