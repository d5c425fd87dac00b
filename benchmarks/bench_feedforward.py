"""Benchmark: a feedforward on demand through the service, once the server is warm. A
real ``relocate serve`` (uvicorn, the SQLite store, the runner, the real computation)
gets one warm-up ``feedforward`` request for the default serial preset, then
``--requests`` requests of new 1.6 s motions (rest-to-rest lines, 1 s of motion from
t0 = 0.2 s, analysed to 1.6 s; end points drawn in a box of the workspace) at ``--rate``
Hz, each through relocate.client.Client.feedforward: submit, wait, result. Prints the
answer time of each (the client's wall time from submit to result) and their median
and largest, and the server's own ``seconds`` of the computation.

Run: ``python benchmarks/bench_feedforward.py [--requests 10] [--rate 1000]``. The
output is 0.9 x the preset's geometric Gamma (minimum phase along these motions), or
``--output FILE.json``. Exits with 1 if a request did not succeed.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_service import Server  # noqa: E402  (the benchmarks' real server)

from relocate.client import Client  # noqa: E402


def motions(n: int, seed: int) -> list[dict]:
    """n new 1.6 s lines of the serial preset's workspace."""
    import numpy as np

    rng = np.random.default_rng(seed)
    lo, hi = np.array([0.12, -0.50]), np.array([0.36, -0.35])
    ends = lo + (hi - lo) * rng.random((n, 2, 2))
    return [{"kind": "line", "start": a.tolist(), "end": b.tolist(), "t0": 0.2, "tf": 1.2,
             "horizon": 1.6} for a, b in ends]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--requests", type=int, default=10)
    p.add_argument("--rate", type=float, default=1000.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--output", type=Path, default=None)
    args = p.parse_args(argv)
    if args.output is not None:
        data = json.loads(args.output.read_text())
        output = {"gamma": data["gamma"]}
    else:
        from relocate.plant import make_plant

        output = {"gamma": (0.9 * make_plant("serial").geometric()).tolist()}
    folder = Path(tempfile.mkdtemp(prefix="bench-feedforward-"))
    server = Server(folder / "jobs.db", 1, folder / "server.log")
    started = server.start()
    bad = 0
    try:
        with Client(server.url, timeout=120) as api:
            t0 = time.perf_counter()
            warm = api.feedforward("serial", output, rate=args.rate, timeout=600)
            print(f"server up in {started:.1f} s; warm-up request {time.perf_counter() - t0:.2f}"
                  f" s ({warm['status']}, server {warm['seconds']:.2f} s)")
            answers, computed = [], []
            for i, m in enumerate(motions(args.requests, args.seed)):
                t0 = time.perf_counter()
                r = api.feedforward("serial", output, m, rate=args.rate, timeout=600)
                answers.append(time.perf_counter() - t0)
                computed.append(r["seconds"])
                bad += r["status"] != "ok"
                print(f"request {i + 1}: {answers[-1]:.3f} s (server {r['seconds']:.3f} s, "
                      f"{r['samples']} samples, {r['status']}, e_max "
                      f"{(r['max_e_inverse_m'] or float('nan')) * 1e3:.3g} mm)")
    finally:
        server.kill()
    print(f"\n{platform.node()}, {platform.processor() or platform.machine()}, python "
          f"{platform.python_version()}")
    print(f"answer time over {len(answers)} warm requests: median "
          f"{statistics.median(answers):.3f} s, largest {max(answers):.3f} s; the "
          f"computation (server's seconds): median {statistics.median(computed):.3f} s")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
