"""Benchmark: the workspace criterion (relocate.relocation.workspace) with the motions of
a candidate in the one compiled loop (members over (candidate, motion) pairs) against the
motion-by-motion path (``engine="sequential"``: one batched compiled call per motion,
with all the candidates still feasible), on the same designs; both give the same values
to the bit (tests/test_workspace.py).

The serial preset (its default model, the quadratic kinematics) on the 20 training
motions of examples/motions_serial.yaml; designs: ``--candidates`` Gammas within 1 % of
0.9 x the geometric one (all minimum phase over the box: every motion integrated), and
as many drawn uniformly in the swarm's bounds (most end at step 1, as in a swarm's first
iterations). Each side is timed for at least ``--seconds`` per round, the sides
interleaved round after round, the best of ``--rounds``; one thread.

Then a swarm (``--particles`` x ``--iters`` in the box of 0.9 x the geometric Gamma
+/- 4 %) as ``relocate optimize --motions`` runs it: over the compiled loop (its
default: two threads, each particle's personal best as its cutoff) and over the
sequential path (one worker, no cutoff); the same best to the bit, timed the same way.

Run: ``python benchmarks/bench_workspace.py [--candidates 8] [--rounds 3] [--seconds 2]
[--particles 8] [--iters 5]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _round(fn, seconds: float) -> float:
    """Seconds per call of fn over one round of at least ``seconds``."""
    calls, t0 = 0, time.perf_counter()
    while True:
        fn()
        calls += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            return elapsed / calls


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--candidates", type=int, default=8)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--motions", type=Path, default=ROOT / "examples" / "motions_serial.yaml")
    p.add_argument("--particles", type=int, default=8)
    p.add_argument("--iters", type=int, default=5)
    args = p.parse_args(argv)
    from relocate.plant import make_plant
    from relocate.relocation.workspace import WorkspaceObjective
    from relocate.systems.motions import load_motions

    plant = make_plant("serial")
    objective, lo, hi, _ = plant.objective()
    motions = load_motions(args.motions)
    sides = {e: WorkspaceObjective(plant.spec, motions, objective, engine=e)
             for e in ("compiled", "sequential")}
    rng = np.random.default_rng(1)
    p0 = objective.parameterization.parameters(0.9 * plant.geometric())
    designs = {"feasible": p0 * (1 + 0.02 * (rng.random((args.candidates, p0.size)) - 0.5)),
               "uniform": lo + (hi - lo) * rng.random((args.candidates, p0.size))}
    print(f"serial preset, {plant.system.f} coordinates ({plant.system.n_e} elastic), "
          f"{len(motions)} motions ({args.motions.name}), aggregate {motions.aggregate}")
    for name, X in designs.items():
        a, b = (sides[e].evaluate(X) for e in sides)  # warm (compile, problems)
        assert np.array_equal(a.cost, b.cost), "the two paths differ"
        ok = int(np.sum(a.reason == "ok"))
        best = {e: float("inf") for e in sides}
        for _ in range(args.rounds):
            for e, ws in sides.items():
                best[e] = min(best[e], _round(lambda ws=ws, X=X: ws.evaluate(X), args.seconds))
        print(f"{name}: {len(X)} candidates ({ok} feasible on every motion): compiled "
              f"{best['compiled'] * 1e3:.1f} ms, sequential {best['sequential'] * 1e3:.1f} ms"
              f" per evaluation; ratio {best['sequential'] / best['compiled']:.2f}")
    from relocate.relocation.swarm import SwarmOptions, particle_swarm

    box = (np.minimum(0.96 * p0, 1.04 * p0), np.maximum(0.96 * p0, 1.04 * p0))
    opts = SwarmOptions(particles=args.particles, iterations=args.iters, seed=1)
    runs = {e: (lambda ws=ws: particle_swarm(ws, *box, opts)) for e, ws in sides.items()}
    a, b = (run() for run in runs.values())
    assert a.best_cost == b.best_cost, "the two swarms differ"
    bounded = sum(h["reasons"].get("bounded", 0) for h in a.history)
    best = {e: float("inf") for e in sides}
    for _ in range(args.rounds):
        for e, run in runs.items():
            best[e] = min(best[e], _round(run, args.seconds))
    print(f"swarm {args.particles} x {args.iters} (best f {a.best_cost * 1e3:.4f} mm on both; "
          f"{bounded} of {a.evaluations} candidates bounded): compiled loop (2 threads, "
          f"bounded) {best['compiled']:.2f} s, sequential (1 worker) {best['sequential']:.2f}"
          f" s; ratio {best['sequential'] / best['compiled']:.2f}")
    print(f"\n{platform.node()}, {platform.processor() or platform.machine()}, python "
          f"{platform.python_version()}, load average {os.getloadavg()[0]:.2f} "
          f"(1 min), {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
