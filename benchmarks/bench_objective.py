"""Speed of the two-step criterion: the engines against a per-candidate ``solve_ivp``
loop, measured in one run on both machines.

For each machine (serial: the Gamma criterion, relocate.relocation.criterion, whose
step 2 runs in compiled code, relocate.inversion.classical_compiled; parallel: the
weights criterion of Eq. (57), relocate.relocation.weights, whose step 2 runs in
compiled code, relocate.inversion.servo_compiled) on the same step-1-feasible
candidates:

``ratio``
    throughput of the engine (its default tolerances) over a per-candidate ``solve_ivp``
    loop at the *same* rtol and atol (``reference_method``: RK45, the engine's own
    Dormand-Prince 5(4); parallel: ServoConstraintInversion.classical of Eq. (54));
``ratio_dop853`` (serial)
    the same against the classical inversion's default method DOP853 at the same rtol;
``ratio_radau`` (parallel)
    the same against Radau, the servo inversion's default method (plant.invert);
``ratio_tight``
    the engine over the loop at a tight tolerance (rtol 1e-8, the cases' setting):
    this ratio includes the looser tolerance, the others do not;
``agreement``, ``agreement_tight``
    the largest relative difference of f between the engine and each loop.

Each side is timed for at least 2 s per round, best of 3 rounds (benchmarks/timing.py).
``--swarm`` adds the wall and CPU time of the serial system's full 100 x 50
optimisation (seed 1) with 1 worker and with 2 workers (loky processes and threads;
the compiled kernel releases the GIL). ``--reduction`` and ``--modes`` choose the serial
model (default: the preset ``serial``), ``--kinematics`` the deformation kinematics of
both machines (``quadratic``: the compiled engines on relocate.model._quadratic_kernels).

``--weights-swarm`` adds the same for the parallel machine's weights swarm (100 x 50,
seed 1, 1 worker and 2 threads); ``--no-serial`` and ``--no-parallel`` skip a machine's
ratios.

Usage: ``python benchmarks/bench_objective.py [--json] [--swarm] [--weights-swarm]
[--candidates N] [--reduction arm --modes 3] [--kinematics quadratic] [--no-serial]
[--no-parallel]``.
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
from relocate.relocation.weights import ServoFamily, WeightsObjective  # noqa: E402
from relocate.systems import preset  # noqa: E402
from relocate.systems.presets import serial_spec  # noqa: E402
from relocate.zero_dynamics import batch_margins, servo_batch_margins  # noqa: E402

TIGHT_RTOL, TIGHT_ATOL = 1e-8, 1e-11
#: the engines' largest step (s), relocate.integrate.integrate_batch's h_max
H_MAX = 0.02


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


def _compare(engine, loops, meta):
    """Time the engine and the loops (name -> callable) and compare their f on the
    candidates all of them accept; keys ``<name>_s``, ``ratio<suffix>`` and
    ``agreement<suffix>`` with suffix "" for the first loop, "_<name>" for the others."""
    crit = engine()
    fs = {name: np.array(loop()) for name, loop in loops.items()}
    ok = crit.feasible.copy()
    for f in fs.values():
        ok &= np.isfinite(f)
    t_e = best_time(engine)
    out = meta | {"candidates": int(crit.cost.size), "compared": int(ok.sum()),
                  "engine_s": t_e, "rhs_calls": int(crit.nfev)}
    for i, (name, loop) in enumerate(loops.items()):
        suffix = "" if i == 0 else f"_{name}"
        t = best_time(loop)
        f = fs[name]
        out[f"reference{suffix}_s"] = t
        out[f"ratio{suffix}"] = t / t_e
        out[f"agreement{suffix}"] = float(np.max(np.abs(crit.cost[ok] - f[ok]) / f[ok]))
    return out


def serial_objective(reduction=None, modes=None, kinematics=None):
    if reduction is None and modes is None:
        spec = preset("serial")
    else:
        kw = {k: v for k, v in (("reduction", reduction), ("modes", modes)) if v is not None}
        spec = serial_spec(**kw)
    if kinematics is not None:
        spec = spec.with_options(kinematics=kinematics)
    return SerialObjective(spec)


def serial_ratio(n: int, rng, obj) -> dict:
    p = feasible_gammas(obj, n, rng)
    rtol, atol = obj.settings["rtol"], obj.settings["atol"]
    obj.evaluate(p[:2])  # compile and warm up

    def loop(rt, at, method):
        def run():
            f = []
            for x in p:
                r = classical_inversion(obj.system, obj.parameterization.gammas(x)[0],
                                        obj.trajectory, rtol=rt, atol=at, method=method)
                f.append(r.end_effector_error(obj.system, obj.trajectory).max()
                         if r.ok else np.nan)
            return f
        return run

    return _compare(lambda: obj.evaluate(p),
                    {"matched": loop(rtol, atol, "RK45"), "dop853": loop(rtol, atol, "DOP853"),
                     "tight": loop(TIGHT_RTOL, TIGHT_ATOL, "DOP853")},
                    {"system": {"reduction": obj.spec.reduction, "modes": obj.spec.modes,
                                "kinematics": obj.spec.kinematics, "f_e": obj.system.n_e},
                     "engine": "compiled Dormand-Prince 5(4)", "engine_rtol": rtol,
                     "engine_atol": atol, "reference_rtol": rtol, "reference_atol": atol,
                     "reference_method": "RK45", "reference_dop853_rtol": rtol,
                     "reference_tight_rtol": TIGHT_RTOL, "reference_tight_method": "DOP853"})


def parallel_spec(kinematics=None):
    """The parallel preset, with the deformation kinematics ``kinematics`` if given."""
    spec = preset("parallel")
    return spec if kinematics is None else spec.with_options(kinematics=kinematics)


def parallel_ratio(n: int, rng, kinematics=None) -> dict:
    spec = parallel_spec(kinematics)
    obj = WeightsObjective(spec)
    plant = LoopPlant(spec)
    family = ServoFamily(obj.system, obj.trajectory)
    w = feasible_weights(obj, n, rng)
    rtol, atol = obj.settings["rtol"], obj.settings["atol"]
    obj.evaluate(w[:1])  # compiled and warm

    def own(rt, at):  # the engine's method, Dormand-Prince 5(4), per candidate
        # with the engine's largest step (integrate_batch's h_max): without it RK45 grows
        # its step tenfold per step through the rest phase and lands in the motion with
        # h ~ 1 s, where Newton fails on the wild stage states
        def run():
            f = []
            for x in w:
                r = family.inverse(x).classical(method="RK45", rtol=rt, atol=at,
                                                max_step=H_MAX)
                f.append(float(np.max(r.e_abs)) if r.ok else np.nan)
            return f
        return run

    def radau(rt, at):  # the servo inversion's stiff method (plant.invert)
        def run():
            f = []
            for x in w:
                r = plant.invert({"weights": x.tolist()}, "classical", "servo", rtol=rt,
                                 atol=at)
                f.append(r.max_error if r.ok else np.nan)
            return f
        return run

    return _compare(lambda: obj.evaluate(w),
                    {"matched": own(rtol, atol), "radau": radau(rtol, atol),
                     "tight": radau(TIGHT_RTOL, 1e-10)},
                    {"engine": "compiled Dormand-Prince 5(4) (servo_compiled)",
                     "engine_rtol": rtol, "engine_atol": atol, "reference_rtol": rtol,
                     "reference_atol": atol, "reference_method": "RK45",
                     "reference_max_step": H_MAX, "reference_radau_rtol": rtol,
                     "reference_tight_rtol": TIGHT_RTOL, "reference_tight_method": "Radau",
                     "kinematics": spec.kinematics})


def _timed_swarm(obj, opts, parallel=None):
    lo, hi = obj.bounds
    t, c = time.perf_counter(), time.process_time()
    r = particle_swarm(obj, lo, hi, opts, parallel=parallel)
    return r, time.perf_counter() - t, time.process_time() - c


def swarm_times(obj, iterations: int = 50) -> dict:
    """The full optimisation with 1 worker, 2 loky workers and 2 threads (wall and CPU
    time of this process; a loky run's CPU time is its workers', not counted here)."""
    opts = SwarmOptions(particles=100, iterations=iterations, seed=1)
    obj.evaluate(obj.bounds[0][None])  # compiled and warm
    r1, t1, c1 = _timed_swarm(obj, opts)
    r2, t2, _ = _timed_swarm(obj, opts, ParallelConfig(workers=2, backend="loky"))
    r3, t3, c3 = _timed_swarm(obj, opts, ParallelConfig(workers=2, backend="threading"))
    same = all(abs(r.best_cost - r1.best_cost) <= 1e-12 * r1.best_cost for r in (r2, r3))
    return {"particles": 100, "iterations": iterations, "one_worker_s": t1,
            "one_worker_cpu_s": c1, "two_loky_workers_s": t2, "two_threads_s": t3,
            "two_threads_cpu_s": c3, "speedup_loky": t1 / t2, "speedup_threads": t1 / t3,
            "best_f_m": r1.best_cost, "same_result": bool(same)}


def weights_swarm_times(iterations: int = 50, kinematics=None) -> dict:
    """The parallel machine's weights swarm (100 x ``iterations``, seed 1, the bounds
    [-1, 1] of case P2) with 1 worker and with 2 threads (the compiled loop releases
    the GIL); wall and CPU time of this process."""
    obj = WeightsObjective(parallel_spec(kinematics))
    opts = SwarmOptions(particles=100, iterations=iterations, seed=1)
    obj.evaluate(np.zeros((1, obj.dimensions)))  # compiled and warm
    r1, t1, c1 = _timed_swarm(obj, opts)
    r2, t2, c2 = _timed_swarm(obj, opts, ParallelConfig(workers=2, backend="threading"))
    return {"particles": 100, "iterations": iterations, "one_worker_s": t1,
            "one_worker_cpu_s": c1, "two_threads_s": t2, "two_threads_cpu_s": c2,
            "speedup_threads": t1 / t2, "best_f_m": r1.best_cost,
            "best_weights": [float(v) for v in r1.best_parameters],
            "same_result": bool(r2.best_cost == r1.best_cost
                                and np.array_equal(r2.best_parameters,
                                                   r1.best_parameters))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--swarm", action="store_true",
                    help="also time the serial full optimisation with 1 and 2 workers")
    ap.add_argument("--candidates", type=int, default=20,
                    help="serial candidates (the parallel machine takes a quarter)")
    ap.add_argument("--reduction", choices=("bare", "arm"), default=None)
    ap.add_argument("--modes", type=int, default=None, help="shape functions per part")
    ap.add_argument("--kinematics", choices=("linear", "quadratic"), default=None,
                    help="deformation kinematics of both machines' models (default: the "
                    "spec's)")
    ap.add_argument("--no-parallel", action="store_true", help="skip the parallel machine")
    ap.add_argument("--weights-swarm", action="store_true",
                    help="also time the parallel machine's weights swarm, 100 x 50, with 1 "
                         "worker and 2 threads")
    ap.add_argument("--no-serial", action="store_true", help="skip the serial machine")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    obj = serial_objective(args.reduction, args.modes, args.kinematics)
    out = {}
    if not args.no_serial:
        out["serial"] = serial_ratio(args.candidates, rng, obj)
    if not args.no_parallel:
        out["parallel"] = parallel_ratio(max(2, args.candidates // 4), rng, args.kinematics)
    if args.swarm:
        out["swarm"] = swarm_times(obj)
    if args.weights_swarm:
        out["weights_swarm"] = weights_swarm_times(kinematics=args.kinematics)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    for name in ("serial", "parallel"):
        if name not in out:
            continue
        r = out[name]
        print(f"{name}: {r['candidates']} step-1-feasible candidates, engine "
              f"{r['engine']} (rtol {r['engine_rtol']:g}): "
              f"{r['candidates'] / r['engine_s']:.2f} candidates/s")
        for key, label in (("", f"{r['reference_method']}, rtol {r['reference_rtol']:g}"),
                           ("_dop853", f"DOP853, rtol {r.get('reference_dop853_rtol', 0):g}"),
                           ("_radau", f"Radau, rtol {r.get('reference_radau_rtol', 0):g}"),
                           ("_tight", f"{r['reference_tight_method']}, rtol "
                                      f"{r['reference_tight_rtol']:g}")):
            if f"ratio{key}" in r:
                print(f"  solve_ivp loop {label}: {r['candidates'] / r[f'reference{key}_s']:.2f} "
                      f"candidates/s, ratio {r[f'ratio{key}']:.1f}, f agrees to "
                      f"{r[f'agreement{key}']:.1e}")
    if args.swarm:
        s = out["swarm"]
        print(f"serial full optimisation 100 x {s['iterations']}: 1 worker "
              f"{s['one_worker_s']:.1f} s (CPU {s['one_worker_cpu_s']:.1f} s), 2 loky "
              f"workers {s['two_loky_workers_s']:.1f} s (x{s['speedup_loky']:.2f}), 2 threads "
              f"{s['two_threads_s']:.1f} s (x{s['speedup_threads']:.2f}), best f = "
              f"{s['best_f_m'] * 1e3:.4f} mm, same result: {s['same_result']}")
    if args.weights_swarm:
        s = out["weights_swarm"]
        print(f"parallel weights swarm 100 x {s['iterations']}: 1 worker "
              f"{s['one_worker_s']:.1f} s (CPU {s['one_worker_cpu_s']:.1f} s), 2 threads "
              f"{s['two_threads_s']:.1f} s (CPU {s['two_threads_cpu_s']:.1f} s, "
              f"x{s['speedup_threads']:.2f}), best f = {s['best_f_m'] * 1e3:.4f} mm, "
              f"same result: {s['same_result']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
