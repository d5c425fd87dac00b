"""Speed of the two-step criterion: the batched engine against a per-candidate
``solve_ivp`` loop, measured in one run on both machines.

For each machine (serial: the Gamma criterion, relocate.relocation.criterion; parallel: the weights
criterion of Eq. (57), relocate.relocation.weights) on the same step-1-feasible
candidates:

``ratio``
    throughput of the batched engine (its default tolerances) over a per-candidate
    ``solve_ivp`` loop at the *same* rtol and atol (serial: DOP853, the classical
    inversion's method; parallel: Radau, the servo inversion's method, Eq. (54));
``ratio_tight``
    the same engine over the loop at a tight tolerance (rtol 1e-8, the cases' setting):
    this ratio includes the looser tolerance, the first does not;
``agreement``, ``agreement_tight``
    the largest relative difference of f between the engine and each loop.

Each side is timed for at least 2 s per round, best of 3 rounds (benchmarks/timing.py).
``--swarm`` adds the wall time of the serial preset's full 100 x 50 optimisation with 1
and 2 workers.

Usage: ``python benchmarks/bench_objective.py [--json] [--swarm] [--candidates N]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import best_time  # noqa: E402

from relocate.inversion.classical import classical_inversion  # noqa: E402
from relocate.plant import LoopPlant  # noqa: E402
from relocate.relocation.criterion import SerialObjective  # noqa: E402
from relocate.relocation.swarm import ParallelConfig, SwarmOptions, particle_swarm  # noqa: E402
from relocate.relocation.weights import WeightsObjective  # noqa: E402
from relocate.systems import preset  # noqa: E402
from relocate.zero_dynamics import batch_margins, servo_batch_margins  # noqa: E402

TIGHT_RTOL, TIGHT_ATOL = 1e-8, 1e-11


def feasible_gammas(objective, n, rng):
    """n design vectors of the serial criterion that pass step 1 (uniform in the box)."""
    lo, hi = objective.bounds
    tr = objective.trajectory
    rest = np.stack([tr.rest("start"), tr.rest("end")])
    out = []
    while len(out) < n:
        p = lo + (hi - lo) * rng.random((200, lo.size))
        m, _ = batch_margins(objective.system, objective.parameterization.gammas(p), rest)
        out.extend(p[m < 0])
    return np.array(out[:n])


def feasible_weights(objective, n, rng):
    """n weight vectors that pass step 1, drawn in [-0.6, 0.6] (where most are feasible)."""
    out = []
    while len(out) < n:
        w = rng.uniform(-0.6, 0.6, (4 * n, objective.dimensions))
        margin, _ = servo_batch_margins(objective.inverse, w)
        out.extend(w[margin < 0])
    return np.array(out[:n])


def _compare(engine, loop_matched, loop_tight, meta):
    """Time the three sides and compare their f on the candidates all three accept."""
    crit = engine()
    f_m, f_t = np.array(loop_matched()), np.array(loop_tight())
    ok = crit.feasible & np.isfinite(f_m) & np.isfinite(f_t)
    t_e = best_time(engine)
    t_m = best_time(loop_matched)
    t_t = best_time(loop_tight)
    return meta | {
        "candidates": int(len(f_m)), "compared": int(ok.sum()),
        "engine_s": t_e, "reference_s": t_m, "reference_tight_s": t_t,
        "ratio": t_m / t_e, "ratio_tight": t_t / t_e,
        "agreement": float(np.max(np.abs(crit.cost[ok] - f_m[ok]) / f_m[ok])),
        "agreement_tight": float(np.max(np.abs(crit.cost[ok] - f_t[ok]) / f_t[ok])),
        "rhs_calls": int(crit.nfev),
    }


def serial_ratio(n: int, rng) -> dict:
    obj = SerialObjective(preset("serial"))
    p = feasible_gammas(obj, n, rng)
    rtol, atol = obj.settings["rtol"], obj.settings["atol"]
    obj.evaluate(p[:2])  # compile and warm up

    def loop(rt, at):
        def run():
            f = []
            for x in p:
                r = classical_inversion(obj.system, obj.parameterization.gammas(x)[0],
                                        obj.trajectory, rtol=rt, atol=at)
                f.append(r.end_effector_error(obj.system, obj.trajectory).max()
                         if r.ok else np.nan)
            return f
        return run

    return _compare(lambda: obj.evaluate(p), loop(rtol, atol), loop(TIGHT_RTOL, TIGHT_ATOL),
                    {"engine_rtol": rtol, "engine_atol": atol, "reference_rtol": rtol,
                     "reference_atol": atol, "reference_method": "DOP853",
                     "reference_tight_rtol": TIGHT_RTOL})


def parallel_ratio(n: int, rng) -> dict:
    spec = preset("parallel")
    obj = WeightsObjective(spec)
    plant = LoopPlant(spec)
    w = feasible_weights(obj, n, rng)
    rtol, atol = obj.settings["rtol"], obj.settings["atol"]
    obj.evaluate(w[:1])  # warm up

    def loop(rt, at):
        def run():
            f = []
            for x in w:
                r = plant.invert({"weights": x.tolist()}, "classical", "servo", rtol=rt,
                                 atol=at)
                f.append(r.max_error if r.ok else np.nan)
            return f
        return run

    return _compare(lambda: obj.evaluate(w), loop(rtol, atol), loop(TIGHT_RTOL, 1e-10),
                    {"engine_rtol": rtol, "engine_atol": atol, "reference_rtol": rtol,
                     "reference_atol": atol, "reference_method": "Radau",
                     "reference_tight_rtol": TIGHT_RTOL})


def swarm_times(iterations: int = 50) -> dict:
    obj = SerialObjective(preset("serial"))
    lo, hi = obj.bounds
    opts = SwarmOptions(particles=100, iterations=iterations, seed=1)
    t = time.perf_counter()
    r1 = particle_swarm(obj, lo, hi, opts)
    t1 = time.perf_counter() - t
    t = time.perf_counter()
    r2 = particle_swarm(obj, lo, hi, opts, parallel=ParallelConfig(workers=2, backend="loky"))
    t2 = time.perf_counter() - t
    return {"particles": 100, "iterations": iterations, "one_worker_s": t1,
            "two_workers_s": t2, "speedup": t1 / t2, "best_f_m": r1.best_cost,
            "same_result": bool(abs(r2.best_cost - r1.best_cost) <= 1e-9 * r1.best_cost)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--swarm", action="store_true",
                    help="also time the serial full optimisation with 1 and 2 workers")
    ap.add_argument("--candidates", type=int, default=20,
                    help="serial candidates (the parallel machine takes a quarter)")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    out = {"serial": serial_ratio(args.candidates, rng),
           "parallel": parallel_ratio(max(2, args.candidates // 4), rng)}
    if args.swarm:
        out["swarm"] = swarm_times()
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    for name in ("serial", "parallel"):
        r = out[name]
        print(f"{name}: {r['candidates']} step-1-feasible candidates")
        print(f"  batched engine (rtol {r['engine_rtol']:g}):            "
              f"{r['candidates'] / r['engine_s']:8.2f} candidates/s")
        print(f"  solve_ivp loop, {r['reference_method']} rtol {r['reference_rtol']:g} "
              f"(matched): {r['candidates'] / r['reference_s']:8.2f} candidates/s  "
              f"ratio {r['ratio']:.1f}, f agrees to {r['agreement']:.1e}")
        print(f"  solve_ivp loop, {r['reference_method']} rtol {r['reference_tight_rtol']:g} "
              f"(tight):   {r['candidates'] / r['reference_tight_s']:8.2f} candidates/s  "
              f"ratio {r['ratio_tight']:.1f}, f agrees to {r['agreement_tight']:.1e}")
    if args.swarm:
        s = out["swarm"]
        print(f"serial full optimisation 100 x {s['iterations']}: 1 worker "
              f"{s['one_worker_s']:.1f} s, 2 workers {s['two_workers_s']:.1f} s "
              f"(speed-up {s['speedup']:.2f}), best f = "
              f"{s['best_f_m'] * 1e3:.4f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
