"""How the serial optimisation's time grows with the swarm and with the model.

Runs the full particle swarm (``--iterations`` iterations, seed 1, 1 worker) of the
serial machine for swarms of 25, 100 and 400 particles (``--reduction``, ``--modes``:
default the preset's arm 3), and with 100 particles for 2, 3 and 6 shape functions per
part; reports wall time, CPU time of the process (on a shared machine the wall time
includes waiting for a core), best f, feasible candidates and the integrator's steps.
From the swarm series' CPU time per feasible candidate it predicts the largest swarm
whose optimisation fits in ``--budget`` seconds (60) and then runs that swarm to check.
Writes a figure (``--out``, default bench_growth.png; not part of the repository) and
prints one JSON object.

Usage: ``python benchmarks/bench_growth.py [--iterations 50] [--out bench_growth.png]``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import relocate.relocation.criterion as criterion
from relocate.relocation.criterion import SerialObjective
from relocate.relocation.swarm import SwarmOptions, particle_swarm
from relocate.systems.presets import serial_spec


def run(reduction: str, modes: int, particles: int, iterations: int,
        kinematics: str = "quadratic") -> dict:
    """One optimisation with its times and the integrator's work."""
    obj = SerialObjective(serial_spec(modes=modes, reduction=reduction,
                                      kinematics=kinematics))
    lo, hi = obj.bounds
    obj.evaluate(lo[None])  # compile and warm up
    steps = []
    inner = criterion.integrate_internal

    def counted(*args, **kwargs):
        out = inner(*args, **kwargs)
        steps.append(out[2])
        return out

    criterion.integrate_internal = counted
    try:
        t, c = time.perf_counter(), time.process_time()
        r = particle_swarm(obj, lo, hi, SwarmOptions(particles=particles,
                                                     iterations=iterations, seed=1))
        wall, cpu = time.perf_counter() - t, time.process_time() - c
    finally:
        criterion.integrate_internal = inner
    ns = np.concatenate(steps) if steps else np.zeros(0, int)
    return {"reduction": reduction, "modes": modes, "f_e": int(obj.system.n_e),
            "particles": particles, "iterations": iterations, "wall_s": wall, "cpu_s": cpu,
            "best_f_m": r.best_cost, "integrated": int(ns.size),
            "median_steps": float(np.median(ns)) if ns.size else 0.0,
            "cpu_per_integrated_ms": 1e3 * cpu / max(ns.size, 1)}


def figure(out, swarm, shapes, largest, budget):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    n = [r["particles"] for r in swarm]
    a.loglog(n, [r["wall_s"] for r in swarm], "o-", label="wall")
    a.loglog(n, [r["cpu_s"] for r in swarm], "s-", label="CPU")
    if largest:
        a.loglog([largest["particles"]], [largest["cpu_s"]], "r*", ms=12,
                 label=f"largest predicted within {budget:g} s CPU (run)")
    a.axhline(budget, color="grey", ls=":")
    ticks = n + ([largest["particles"]] if largest else [])
    a.set_xticks(ticks, [str(t) for t in ticks])
    a.minorticks_off()
    a.set_yticks([2, 5, 10, 20, 50, 100], ["2", "5", "10", "20", "50", "100"])
    a.set_xlabel("particles")
    a.set_ylabel("s")
    a.set_title(f"swarm size ({swarm[0]['reduction']}, {swarm[0]['modes']} per part)")
    a.legend()
    m = [r["modes"] for r in shapes]
    b.plot(m, [r["wall_s"] for r in shapes], "o-", label="wall")
    b.plot(m, [r["cpu_s"] for r in shapes], "s-", label="CPU")
    for r in shapes:
        if r["best_f_m"] >= criterion.DEFAULT_COST:
            b.annotate("no feasible candidate\n(step_limit)", (r["modes"], r["cpu_s"]),
                       textcoords="offset points", xytext=(-60, 10), fontsize=8)
    b.set_xticks(m)
    b.set_xlabel("shape functions per part")
    b.set_ylabel("s")
    b.set_title(f"100 particles, {shapes[0]['reduction']} reduction")
    b.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reduction", choices=("bare", "arm"), default="arm")
    ap.add_argument("--modes", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--kinematics", choices=("linear", "quadratic"), default="quadratic",
                    help="deformation kinematics (default the preset's, quadratic)")
    ap.add_argument("--budget", type=float, default=60.0)
    ap.add_argument("--out", default="bench_growth.png")
    ap.add_argument("--replot", help="only draw the figure from this JSON output")
    args = ap.parse_args(argv)
    if args.replot:
        with open(args.replot) as fh:
            d = json.load(fh)
        figure(args.out, d["swarm"], d["shape_functions"], d["largest"], d["budget_s"])
        return 0
    it = args.iterations
    kin = args.kinematics
    swarm = [run(args.reduction, args.modes, n, it, kin) for n in (25, 100, 400)]
    shapes = [run(args.reduction, m, 100, it, kin) for m in (2, 3, 6)]
    # CPU time grows with the integrated (step-1-feasible) candidates; per particle the
    # largest swarm's rate is the one that applies near the budget
    per_particle = swarm[-1]["cpu_s"] / swarm[-1]["particles"]
    n_max = int(args.budget / per_particle // 25 * 25)
    largest = run(args.reduction, args.modes, n_max, it, kin) if n_max > 0 else None
    figure(args.out, swarm, shapes, largest, args.budget)
    print(json.dumps({"swarm": swarm, "shape_functions": shapes, "largest": largest,
                      "budget_s": args.budget, "figure": args.out}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
