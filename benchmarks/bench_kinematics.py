"""The swarm criteria's cost on the quadratic kinematics against the linear one, in the
same run: the serial machine's Gamma criterion and the parallel machine's weights
criterion (their compiled engines, relocate.inversion.classical_compiled and
servo_compiled), each on the same step-1-feasible candidates of its preset built with
``kinematics: linear`` and ``quadratic``.

Reported per machine and kinematics: seconds per candidate (each side timed for at least
2 s per round, best of 3 rounds, benchmarks/timing.py), right-hand sides per batch and
microseconds per right-hand side; and the ratio quadratic / linear of the time per
candidate. The candidates are those of benchmarks/bench_objective.py (seed 0): 20 of the
serial box around the geometric Gamma, 20 weight vectors in [-0.6, 0.6].

Usage: ``python benchmarks/bench_kinematics.py [--json] [--candidates N]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_objective import feasible_gammas, feasible_weights  # noqa: E402
from timing import best_time  # noqa: E402

from relocate.plant import make_plant  # noqa: E402
from relocate.relocation.weights import WeightsObjective  # noqa: E402


def _objective(machine: str, kinematics: str):
    plant = make_plant(machine, kinematics=kinematics)
    if machine == "serial":
        return plant.objective()[0]
    return WeightsObjective(plant.spec)


def measure(n: int = 20) -> dict:
    """Time per candidate of each machine's criterion on both kinematics (module
    docstring)."""
    out = {}
    for machine, draw in (("serial", feasible_gammas), ("parallel", feasible_weights)):
        rows = {}
        candidates = None
        for kinematics in ("linear", "quadratic"):
            obj = _objective(machine, kinematics)
            if candidates is None:  # the same candidates for both models
                candidates = draw(obj, n, np.random.default_rng(0))
            crit = obj.evaluate(candidates)  # compiled and warm
            seconds = best_time(lambda obj=obj, c=candidates: obj.evaluate(c))
            names, counts = np.unique(crit.reason, return_counts=True)
            rows[kinematics] = {"s_per_candidate": seconds / n, "rhs": int(crit.nfev),
                                "us_per_rhs": 1e6 * seconds / max(int(crit.nfev), 1),
                                "reasons": {str(k): int(v) for k, v in
                                            zip(names, counts, strict=True)}}
        rows["ratio"] = rows["quadratic"]["s_per_candidate"] / rows["linear"]["s_per_candidate"]
        out[machine] = rows
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print JSON")
    ap.add_argument("--candidates", type=int, default=20, help="candidates per machine")
    args = ap.parse_args(argv)
    out = measure(args.candidates)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    for machine, rows in out.items():
        for kin in ("linear", "quadratic"):
            r = rows[kin]
            print(f"{machine} {kin}: {1e3 * r['s_per_candidate']:.2f} ms per candidate, "
                  f"{r['us_per_rhs']:.2f} us per right-hand side ({r['rhs']}), "
                  f"{r['reasons']}")
        print(f"{machine}: quadratic / linear = {rows['ratio']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
