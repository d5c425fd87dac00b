"""Benchmark: what a user waits for around the computation (issue 27).

- ``relocate --help`` in a fresh interpreter (goal <= 1 s);
- a small swarm through ``relocate optimize`` in a fresh interpreter: its wall time, the
  swarm's own time (``seconds`` of result.json) and the rest (imports, set-up, the
  artifacts);
- the artifacts' three figures (convergence, eigenvalues, errors) in this process;
- with ``--s2-star``: the nearest-invertible search of case S2* on the default model,
  with the failure screen and (``--no-screen`` too) without it (minutes).

Run: ``python benchmarks/bench_cli.py [--particles 2] [--iters 1] [--s2-star]
[--no-screen] [--json]``. Times are wall clock on this machine, best of ``--repeats``
for the subprocess figures; a loaded machine shows in the load average it prints.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(argv) -> float:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "relocate.cli", *argv], check=True, env=env,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def help_seconds(repeats: int) -> float:
    """Best wall time of ``relocate --help`` in a fresh interpreter."""
    return min(_run(["--help"]) for _ in range(repeats))


def optimize_seconds(particles: int, iters: int) -> dict:
    """Wall time of ``relocate optimize serial`` and its swarm's own time."""
    with tempfile.TemporaryDirectory() as d:
        wall = _run(["optimize", "serial", "--particles", str(particles), "--iters",
                     str(iters), "--seed", "1", "--quiet", "--out", d])
        result = json.loads((Path(d) / "result.json").read_text())
    return {"wall_s": wall, "swarm_s": result["seconds"],
            "outside_swarm_s": wall - result["seconds"], "artifacts": result["artifacts"]}


def figure_seconds() -> dict:
    """Seconds of each of the optimize artifacts' figures (report is imported first)."""
    import numpy as np

    from relocate import report

    hist = [{"best_cost": 1e-3 * (1 + 1 / (i + 1))} for i in range(50)]
    ev = {"optimized": np.array([-1 + 30j, -1 - 30j, -5 + 100j]),
          "geometric": np.array([2 + 10j, 2 - 10j])}
    t = np.linspace(0.0, 3.0, 3001)
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for name, fn in (
                ("convergence", lambda: report.plot_convergence(hist, f"{d}/c.png")),
                ("eigenvalues", lambda: report.plot_eigenvalues(ev, f"{d}/e.png")),
                ("errors", lambda: report.plot_errors(t, 1e-4 * np.sin(t), 1e-4 * np.cos(t),
                                                      1e-4 * np.ones_like(t), f"{d}/r.png",
                                                      "errors"))):
            t0 = time.perf_counter()
            fn()
            out[name] = time.perf_counter() - t0
    out["three"] = sum(out.values())
    return out


def s2_star_seconds(screen: bool) -> dict:
    """The S2* search on the default model (both families, stable inversion)."""
    from relocate.plant import make_plant
    from relocate.plant.nearest import nearest_invertible

    plant = make_plant("serial")
    t0 = time.perf_counter()
    res = nearest_invertible(plant, "geometric", "stable", screen=screen)
    s = res.summary()
    failing = [t for t in s["trials"] if t["status"] != "ok"]
    return {"screen": screen, "seconds": time.perf_counter() - t0,
            "requested_s": res.requested.seconds, "trials": len(s["trials"]),
            "screened": sum(t["screened"] for t in s["trials"]),
            "failing_trials_s": sum(t["seconds"] for t in failing),
            "ok_trials_s": sum(t["seconds"] for t in s["trials"] if t["status"] == "ok"),
            "found": s["found"] and {k: s["found"][k] for k in ("line", "distance")}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=2)
    ap.add_argument("--iters", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--s2-star", action="store_true")
    ap.add_argument("--no-screen", action="store_true", help="with --s2-star: also without "
                    "the failure screen")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    out = {"load_average": os.getloadavg(), "help_s": help_seconds(args.repeats),
           "optimize": optimize_seconds(args.particles, args.iters),
           "figures_s": figure_seconds()}
    if args.s2_star:
        out["s2_star"] = [s2_star_seconds(True)]
        if args.no_screen:
            out["s2_star"].append(s2_star_seconds(False))
    print(json.dumps(out, indent=2) if args.json else
          "\n".join(f"{k}: {v}" for k, v in out.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
