"""The compile time of README command 1's kernels from an empty numba cache.

``python benchmarks/bench_compile.py [--trees <tree> ...] [--rounds N] [--command ...]``

Per tree (default: this checkout) and round, in a new process with its own PYTHONPATH
and a new, empty ``NUMBA_CACHE_DIR``: ``relocate optimize serial --particles 100
--iters 1 --seed 1`` (README command 1 with one iteration: the same kernels, since the
first iteration compiles everything the swarm and its artifacts use), with numba's
compile events recorded (as relocate.commands.compile does: the seconds of each outermost
compile, what it compiles on the way included, and the signatures each dispatcher
compiled). One JSON object: per run the tree, the load average before it, the wall and
user CPU seconds of the process, the seconds spent compiling (the outermost compiles)
and the kernels'; the trees in turn (old, new, old, new, ...) so that both see the same
load. On a shared machine the user CPU seconds carry better than the wall seconds (a
compile is one thread), though they too grow with the load.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMAND = ["optimize", "serial", "--particles", "100", "--iters", "1", "--seed", "1"]

_CHILD = """
import json, sys, time
from numba.core import event
from relocate.cli import main
class Recorder(event.Listener):  # as relocate.commands.compile's, for any tree
    def __init__(self):
        self.starts, self.seconds, self.signatures = [], {}, {}
    def on_start(self, ev):
        self.starts.append(time.perf_counter())
    def on_end(self, ev):
        f = ev.data["dispatcher"].py_func
        name = f"{f.__module__}.{f.__qualname__}"
        dt = time.perf_counter() - self.starts.pop()
        self.signatures[name] = self.signatures.get(name, 0) + 1
        if not self.starts:
            self.seconds[name] = self.seconds.get(name, 0.0) + dt
rec = Recorder()
event.register("numba:compile", rec)
t0 = time.perf_counter()
main(sys.argv[1:])
wall = time.perf_counter() - t0
print("BENCH_COMPILE " + json.dumps({"command_s": wall, "kernels": rec.seconds,
                                     "signatures": rec.signatures}))
"""


def run(tree: str, command: list[str]) -> dict:
    """One run of ``command`` on ``tree`` from an empty cache."""
    load = os.getloadavg()[0]
    start = time.strftime("%H:%M:%S", time.gmtime())
    with tempfile.TemporaryDirectory(prefix="bench-compile-") as tmp:
        env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()),
                   NUMBA_CACHE_DIR=str(Path(tmp) / "numba"))
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-c", _CHILD, *command, "--out",
                              str(Path(tmp) / "out")], env=env, capture_output=True,
                             text=True, check=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("BENCH_COMPILE ")][-1]
    rec = json.loads(line.split(" ", 1)[1])
    kernels = dict(sorted(rec["kernels"].items(), key=lambda kv: -kv[1]))
    return {"tree": tree, "utc": start,
            "load_1min": round(load, 2), "wall_s": round(wall, 1),
            "user_cpu_s": round(after.ru_utime - before.ru_utime, 1),
            "compile_s": round(sum(kernels.values()), 1),
            "kernels": {k: round(v, 1) for k, v in kernels.items()},
            "signatures": rec["signatures"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trees", nargs="+", default=[str(Path(__file__).resolve().parents[1])])
    ap.add_argument("--rounds", type=int, default=1)
    args = ap.parse_args(argv)
    runs = [run(tree, COMMAND) for _ in range(args.rounds) for tree in args.trees]
    print(json.dumps({"command": "relocate " + " ".join(COMMAND), "runs": runs}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
