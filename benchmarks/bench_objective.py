"""Speed of the two-step criterion and of a full optimisation (issue 4).

Prints, measured in one run on this machine:

(a) candidates per second of the per-candidate reference path: scipy ``solve_ivp``
    (DOP853, rtol 1e-8) for each candidate in a Python loop (relocate.inversion.classical);
(b) candidates per second of the batched engine (relocate.objective), their ratio, and
    the largest relative difference of f between the two on the feasible candidates;
(c) the wall time of a full 100-particle, 50-iteration optimisation;
(d) the speed-up of 2 joblib (loky) workers over 1 on the same optimisation problem.

Usage: ``python benchmarks/bench_objective.py [--quick]`` (``--quick``: 10 iterations
in (c) and (d), for a smoke run).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from relocate.inversion.classical import classical_inversion
from relocate.objective import SerialObjective
from relocate.optimize import ParallelConfig, SwarmOptions, particle_swarm
from relocate.systems import preset
from relocate.zero_dynamics import batch_margins


def feasible_swarm(objective, n, rng):
    """n design vectors that pass step 1 (drawn uniformly in the +/-20 % box)."""
    lo, hi = objective.bounds
    tr = objective.trajectory
    rest = np.stack([tr.rest("start"), tr.rest("end")])
    out = []
    while len(out) < n:
        p = lo + (hi - lo) * rng.random((200, lo.size))
        m, _ = batch_margins(objective.system, objective.parameterization.gammas(p), rest)
        out.extend(p[m < 0])
    return np.array(out[:n])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--candidates", type=int, default=20)
    args = ap.parse_args()
    iters = 10 if args.quick else 50
    obj = SerialObjective(preset("serial"))
    rng = np.random.default_rng(0)
    p = feasible_swarm(obj, args.candidates, rng)
    print(f"system serial, {args.candidates} step-1-feasible candidates, horizon "
          f"{obj.trajectory.horizon} s, e(t) on a {obj.settings['grid_dt'] * 1e3:g} ms grid")

    t = time.perf_counter()
    f_ref = []
    for x in p:
        r = classical_inversion(obj.system, obj.parameterization.gammas(x)[0], obj.trajectory,
                                rtol=1e-8)
        f_ref.append(r.end_effector_error(obj.system, obj.trajectory).max() if r.ok else np.nan)
    t_ref = time.perf_counter() - t
    f_ref = np.array(f_ref)

    obj.evaluate(p[:2])  # warm-up
    t = time.perf_counter()
    crit = obj.evaluate(p)
    t_bat = time.perf_counter() - t
    ok = crit.feasible & np.isfinite(f_ref)
    rel = np.max(np.abs(crit.cost[ok] - f_ref[ok]) / f_ref[ok])
    print(f"(a) reference (solve_ivp DOP853 rtol 1e-8, loop): {len(p) / t_ref:8.2f} "
          f"candidates/s ({t_ref:.1f} s)")
    print(f"(b) batched engine (RK45 per-candidate control, rtol {obj.settings['rtol']:g}): "
          f"{len(p) / t_bat:8.2f} candidates/s ({t_bat:.2f} s)")
    print(f"    {crit.nfev} right-hand-side calls of the whole batch, "
          f"{t_bat / crit.nfev * 1e3:.3f} ms of the evaluation per call (RK45: 6 calls per "
          f"step attempt, so the stiffest candidate took about {crit.nfev // 6} attempts)")
    print(f"    ratio batched / reference: {t_ref / t_bat:.1f}")
    print(f"    largest relative difference of f on {ok.sum()} feasible candidates: {rel:.2e}")

    lo, hi = obj.bounds
    opts = SwarmOptions(particles=100, iterations=iters, seed=1)
    t = time.perf_counter()
    r1 = particle_swarm(obj, lo, hi, opts)
    t1 = time.perf_counter() - t
    print(f"(c) full optimisation, 100 particles x {iters} iterations, 1 worker: {t1:.1f} s, "
          f"best f = {r1.best_cost * 1e3:.4f} mm")
    t = time.perf_counter()
    r2 = particle_swarm(obj, lo, hi, opts, parallel=ParallelConfig(workers=2, backend="loky"))
    t2 = time.perf_counter() - t
    same = "same result" if abs(r2.best_cost - r1.best_cost) <= 1e-9 * r1.best_cost else \
        f"DIFFERENT result {r2.best_cost}"
    print(f"(d) 2 loky workers: {t2:.1f} s, speed-up over 1 worker {t1 / t2:.2f} ({same})")


if __name__ == "__main__":
    main()
