"""The loop closure and servo-constraints on the inversion and simulation paths: the
compiled evaluation (relocate.inversion.servo_evaluation, minimal_compiled) against the
array reference in the same run, as a ratio.

Timed: ``evaluate`` of the servo-constraint inverse model (Eq. (54), (56): what every
right-hand side of the classical inversion's Radau, the BVP and the feedforward grid
ask) on Radau-sized batches (2 n_e + 1 states at one time, in time order along the
path), and ``reduce`` of the minimal form (Eq. (26)-(33): every right-hand side of the
verification simulation). Each side is repeated for >= 2 s, best of 3; the load
average is printed beside the result.

    python benchmarks/bench_loop_closure.py [--machine parallel|parallel-linear|five_bar]
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np
from timing import best_time  # benchmarks/timing.py (the script's folder is on sys.path)

from relocate.inversion.minimal_compiled import compiled_minimal
from relocate.inversion.servo_evaluation import compiled_inversion
from relocate.plant.loops import LoopPlant
from relocate.systems import load_spec, preset

ROOT = Path(__file__).resolve().parents[1]


def _plant(name):
    if name == "five_bar":
        return LoopPlant(load_spec(ROOT / "examples" / "five_bar.yaml"))
    kin = "linear" if name == "parallel-linear" else "quadratic"
    return LoopPlant(preset("parallel").with_options(kinematics=kin))


def run(name):
    plant = _plant(name)
    inv = plant.family.inverse(np.zeros(plant.n_weights))
    fast = compiled_inversion(inv)
    n = inv.n_i
    rng = np.random.default_rng(1)
    ts = np.linspace(0.3, 1.2, 10)
    batches = [(np.full(2 * n + 1, t),
                rng.normal(0.0, 1e-4, (2 * n + 1, 2 * n)) * np.r_[np.ones(n), 30 * np.ones(n)])
               for t in ts]

    def servo(engine):
        return lambda: [engine.evaluate(t, x) for t, x in batches]

    mc = plant.minimal
    fm = compiled_minimal(mc)
    q = plant.rigid_trajectory.configuration(ts)
    if q.shape[1] < plant.system.f:
        q = np.concatenate([q, np.zeros((len(ts), plant.system.f - q.shape[1]))], axis=1)
    qi = mc.independent_of(q)
    qi = np.repeat(qi, 2 * mc.f + 3, axis=0)
    qi[:, mc.n_r:] += rng.normal(0.0, 1e-4, (qi.shape[0], mc.n_e))
    rows = np.split(qi, len(ts))

    def minimal(engine):
        return lambda: [engine.reduce(r, np.zeros_like(r)) for r in rows]

    servo(fast)(), minimal(fm)()  # compile (numba's cache) before timing
    out = {"machine": name, "load_before": os.getloadavg()[0]}
    for key, make, a, b in (("servo_evaluate", servo, inv, fast),
                            ("minimal_reduce", minimal, mc, fm)):
        ta, tb = best_time(make(a)), best_time(make(b))
        out[key] = {"array_s": ta, "compiled_s": tb, "speedup": ta / tb}
    out["load_after"] = os.getloadavg()[0]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--machine", action="append",
                    choices=["parallel", "parallel-linear", "five_bar"])
    args = ap.parse_args()
    for name in args.machine or ["parallel", "five_bar"]:
        print(json.dumps(run(name)))


if __name__ == "__main__":
    main()
