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
``--swarm`` adds the serial system's full 100 x 50 optimisation (seed 1) and
``--weights-swarm`` the parallel machine's weights swarm (bounds [-1, 1] of case P2),
each with 1 worker unbounded and bounded (relocate.relocation.swarm's bounded
evaluation: the share of right-hand-side calls it saves, the same result), 2 threads
(the default where the compiled engine applies: its loop releases the GIL) and, serial
only, 2 loky processes; the 1-worker run's share of time outside the criterion; every
wall time also as a multiple of that machine's ``solve_ivp`` loop (``reference_s``, the
same run: the machines differ, the multiples less). ``--compile`` adds each kernel
group's compile time from an empty cache (``relocate compile --json`` in a new process
with a new NUMBA_CACHE_DIR). ``--reduction`` and ``--modes`` choose the serial
model (default: the preset ``serial``), ``--kinematics`` the deformation kinematics of
both machines; ``--no-serial`` and ``--no-parallel`` skip a machine's ratios (and so
its multiples), ``--iterations`` the swarms' iterations.

Usage: ``python benchmarks/bench_objective.py [--json] [--swarm] [--weights-swarm]
[--compile] [--candidates N] [--iterations N] [--reduction arm --modes 3]
[--kinematics quadratic] [--no-serial] [--no-parallel]``.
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


class _Counted:
    """The evaluator ``obj`` with its right-hand-side calls and its seconds inside the
    criterion summed (thread-safe: list appends), for the bounded fraction and the swarm's
    time outside its engine."""

    def __init__(self, obj):
        self.obj, self.calls = obj, []
        self.bounded_evaluation = getattr(obj, "bounded_evaluation", False)
        self.compiled_engine = getattr(obj, "compiled_engine", False)

    def __call__(self, p, cutoff=None):
        t = time.perf_counter()
        c = self.obj(p) if cutoff is None else self.obj(p, cutoff=cutoff)
        self.calls.append((c.nfev, time.perf_counter() - t))
        return c


def _timed_swarm(obj, opts, parallel=None, bounded=True):
    lo, hi = obj.bounds
    ev = _Counted(obj)
    t, c = time.perf_counter(), time.process_time()
    r = particle_swarm(ev, lo, hi, opts, parallel=parallel, bounded=bounded)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    r.nfev = sum(n for n, _ in ev.calls)
    r.engine_s = sum(s for _, s in ev.calls)
    return r, wall, cpu


def _same(r, ref) -> bool:
    return bool(r.best_cost == ref.best_cost
                and np.array_equal(r.best_parameters, ref.best_parameters))


def swarm_report(obj, reference_s=None, iterations: int = 50, loky: bool = True) -> dict:
    """The full optimisation (100 x ``iterations``, seed 1) with 1 worker unbounded and
    bounded, 2 threads (bounded; the default, relocate.relocation.workers), and 2 loky
    processes (``loky``): wall and CPU time of this process (a loky run's CPU time is its
    workers', not counted), the share of the right-hand-side calls that bounded
    evaluation saves, the 1-worker run's time outside the criterion, and each wall time
    as a multiple of ``reference_s`` (the solve_ivp loop's seconds on the machine's
    candidates, measured in the same run)."""
    opts = SwarmOptions(particles=100, iterations=iterations, seed=1)
    obj.evaluate(obj.bounds[0][None])  # compiled and warm
    r0, t0, c0 = _timed_swarm(obj, opts, ParallelConfig(workers=1), bounded=False)
    r1, t1, c1 = _timed_swarm(obj, opts, ParallelConfig(workers=1))
    r2, t2, c2 = _timed_swarm(obj, opts, ParallelConfig(workers=2, backend="threading"))
    out = {"particles": 100, "iterations": iterations, "one_worker_unbounded_s": t0,
           "one_worker_s": t1, "one_worker_cpu_s": c1, "two_threads_s": t2,
           "two_threads_cpu_s": c2, "speedup_threads": t1 / t2,
           "rhs_calls_unbounded": r0.nfev, "rhs_calls_bounded": r1.nfev,
           "bounded_saved_fraction": 1.0 - r1.nfev / r0.nfev,
           "bounded_speedup": t0 / t1, "outside_engine_fraction": 1.0 - r1.engine_s / t1,
           "best_f_m": r1.best_cost, "best_parameters": [float(v) for v in r1.best_parameters]}
    same = [_same(r, r0) for r in (r1, r2)]
    if loky:
        r3, t3, _ = _timed_swarm(obj, opts, ParallelConfig(workers=2, backend="loky"))
        out |= {"two_loky_workers_s": t3, "speedup_loky": t1 / t3}
        same.append(_same(r3, r0))
    out["same_result"] = all(same)
    if reference_s:
        out["reference_loop_s"] = reference_s
        for k in [k for k in out if k.endswith("_s") and "cpu" not in k and
                  k != "reference_loop_s"]:
            out[k.removesuffix("_s") + "_x_reference"] = out[k] / reference_s
    return out


def swarm_times(obj, reference_s=None, iterations: int = 50) -> dict:
    """The serial machine's Gamma swarm (swarm_report)."""
    return swarm_report(obj, reference_s, iterations)


def weights_swarm_times(iterations: int = 50, kinematics=None, reference_s=None) -> dict:
    """The parallel machine's weights swarm (100 x ``iterations``, seed 1, the bounds
    [-1, 1] of case P2): swarm_report without loky."""
    obj = WeightsObjective(parallel_spec(kinematics))
    obj.evaluate(np.zeros((1, obj.dimensions)))  # compiled and warm
    return swarm_report(obj, reference_s, iterations, loky=False)


def compile_times(groups=("serial", "quadratic", "loops")) -> dict:
    """``relocate compile --json`` in a new process with an empty numba cache
    (NUMBA_CACHE_DIR a new folder): the seconds per kernel group (in this order: a group
    after another reuses the kernels they share) and the process's wall time."""
    import os
    import subprocess
    import tempfile

    out = {}
    for gs in ([g] for g in groups):  # each group alone from an empty cache
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            t = time.perf_counter()
            res = subprocess.run([sys.executable, "-m", "relocate.cli", "compile", "--json",
                                  *gs], env=env, capture_output=True, text=True, check=True)
            out[gs[0]] = {"compile_s": json.loads(res.stdout)["seconds"][gs[0]],
                          "process_s": time.perf_counter() - t}
    return out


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
    ap.add_argument("--compile", action="store_true",
                    help="also time each kernel group's compilation from an empty cache")
    ap.add_argument("--iterations", type=int, default=50, help="swarm iterations")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    obj = serial_objective(args.reduction, args.modes, args.kinematics)
    out = {}
    if not args.no_serial:
        out["serial"] = serial_ratio(args.candidates, rng, obj)
    if not args.no_parallel:
        out["parallel"] = parallel_ratio(max(2, args.candidates // 4), rng, args.kinematics)
    ref = {m: out[m]["reference_s"] for m in ("serial", "parallel") if m in out}
    if args.swarm:
        out["swarm"] = swarm_times(obj, ref.get("serial"), args.iterations)
    if args.weights_swarm:
        out["weights_swarm"] = weights_swarm_times(args.iterations, args.kinematics,
                                                   ref.get("parallel"))
    if args.compile:
        out["compile"] = compile_times()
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
