"""The compiled engines alone on step-1-feasible candidates of the default presets (12
Gamma candidates of ``serial``, 4 weight vectors of ``parallel``), on both deformation
kinematics: seconds of one ``evaluate`` (each timed for at least 2 s per round, best of
3 rounds: benchmarks/timing.py), right-hand-side calls and the costs' bits, as one JSON
object per tree.

``PYTHONPATH=<tree> python benchmarks/bench_engines.py``
    the tree on PYTHONPATH (the candidates are picked by this file's
    benchmarks/bench_objective.py with that tree's step 1);
``python benchmarks/bench_engines.py --compare <old tree> <new tree> [<tree> ...] [--rounds 3]``
    a before/after in one run: the trees in turn (old, new, ..., old, new, ...), each
    in a new process with its own PYTHONPATH and NUMBA_CACHE_DIR (in the temporary
    directory, warmed by a first untimed run), then a table of every run with the load
    average before it, each tree's best, its ratio to the first tree's, and whether all
    trees' right-hand-side calls and cost bits agree.
``--cases serial-quadratic parallel-quadratic`` (with or without ``--compare``)
    only these engines (default all four).
``--dynamics`` (with or without ``--compare``)
    instead of the engines, the dynamics kernel alone (``system.dynamics``: the frame
    recursion and the body matrices) of the ``serial`` preset with linear kinematics: ns
    per state on a batch of 2000 states (the same timing), and a checksum of M.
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

HERE = Path(__file__).resolve().parent
CASES = [(m, k) for k in ("linear", "quadratic") for m in ("serial", "parallel")]


def measure(min_seconds: float, repeats: int, cases=None) -> dict:
    """The engines of the tree on sys.path, per machine and kinematics (``cases``: the
    names ``machine-kinematics`` to run, default all)."""
    import numpy as np

    sys.path.insert(0, str(HERE))
    from bench_objective import feasible_gammas, feasible_weights
    from timing import best_time

    from relocate.relocation.criterion import SerialObjective
    from relocate.relocation.weights import WeightsObjective
    from relocate.systems import preset

    picks = {"serial": (SerialObjective, feasible_gammas, 12),
             "parallel": (WeightsObjective, feasible_weights, 4)}
    out = {}
    for machine, kinematics in CASES:
        if cases and f"{machine}-{kinematics}" not in cases:
            continue
        Obj, pick, n = picks[machine]
        obj = Obj(preset(machine).with_options(kinematics=kinematics))
        p = pick(obj, n, np.random.default_rng(0))
        c = obj.evaluate(p)  # compiled and warm
        out[f"{machine}-{kinematics}"] = {
            "best_s": best_time(lambda o=obj, x=p: o.evaluate(x), min_seconds=min_seconds,
                                repeats=repeats),
            "nfev": int(c.nfev), "cost": [float(v).hex() for v in c.cost]}
    return out


def measure_dynamics(min_seconds: float, repeats: int) -> dict:
    """The dynamics kernel of the tree on sys.path (module docstring)."""
    import numpy as np

    sys.path.insert(0, str(HERE))
    from timing import best_time

    from relocate.systems import resolve

    out = {}
    for kinematics in ("linear",):
        s = resolve("serial", kinematics=kinematics).build()
        rng = np.random.default_rng(0)
        q, qd = rng.uniform(-1, 1, (2, 2000, s.f))
        q[:, s.n_r:] *= 1e-3
        M = s.dynamics(q, qd)[0]
        t = best_time(lambda s=s, q=q, qd=qd: s.dynamics(q, qd), min_seconds=min_seconds,
                      repeats=repeats)
        out[f"serial-{kinematics}"] = {"best_s": t / 2000 * 1e9, "nfev": 0,
                                       "cost": [float(np.sum(M)).hex()]}
    return out


def _cache(tree: Path) -> str:
    """The tree's own numba cache (another tree's would give wrong timings)."""
    return os.path.join(tempfile.gettempdir(), "numba-bench" + str(tree).replace(os.sep, "-"))


def _run(tree: Path, min_seconds: float, repeats: int, dynamics: bool = False,
         cases=None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree),
               NUMBA_CACHE_DIR=_cache(tree))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--min-seconds", str(min_seconds),
           "--repeats", str(repeats)] + (["--dynamics"] if dynamics else []) + (
               ["--cases", *cases] if cases else [])
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.splitlines()[-1])


def compare(trees: list[Path], rounds: int, min_seconds: float, repeats: int,
            dynamics: bool = False, cases=None) -> dict:
    """Rounds of the trees in turn (module docstring); ``trees[0]`` is the reference."""
    for tree in trees:  # compile into each tree's cache, untimed
        _run(tree, 0.0, 1, dynamics, cases)
    runs = []
    for r in range(rounds):
        for tree in trees:
            load = os.getloadavg()
            t0 = time.strftime("%H:%M:%S", time.gmtime())
            res = _run(tree, min_seconds, repeats, dynamics, cases)
            runs.append({"round": r, "tree": str(tree), "utc": t0, "load": load,
                         "result": res})
    summary = {}
    for key in runs[0]["result"]:
        best = {str(t): min(x["result"][key]["best_s"] for x in runs if x["tree"] == str(t))
                for t in trees}
        ref = best[str(trees[0])]
        summary[key] = {"best_s": best, "ratio": {t: v / ref for t, v in best.items()},
                        "nfev": runs[0]["result"][key]["nfev"]} | {
            f"same_{f}": len({json.dumps(x["result"][key][f]) for x in runs}) == 1
            for f in ("nfev", "cost")}
    return {"trees": [str(t) for t in trees], "dynamics": dynamics, "runs": runs,
            "summary": summary}


def _table(out: dict) -> str:
    keys = list(out["summary"])
    unit, fmt = ("ns per state", ".0f") if out["dynamics"] else ("s", ".4f")
    lines = ["| run | UTC | load (1 min) | " + " | ".join(keys) + f" ({unit}) |",
             "| --- | --- | --- |" + " --- |" * len(keys)]
    for x in out["runs"]:
        lines.append(f"| {x['tree']} | {x['utc']} | {x['load'][0]:.2f} | "
                     + " | ".join(f"{x['result'][k]['best_s']:{fmt}}" for k in keys) + " |")
    s = out["summary"]
    for t in out["trees"]:
        lines.append(f"| best {t} | | | "
                     + " | ".join(f"{s[k]['best_s'][t]:{fmt}}" for k in keys) + " |")
    for t in out["trees"][1:]:
        lines.append(f"| best {t} / best {out['trees'][0]} | | | "
                     + " | ".join(f"{s[k]['ratio'][t]:.3f}" for k in keys) + " |")
    lines.append("| same nfev and cost (or M) bits in all runs | | | "
                 + " | ".join(str(s[k]["same_nfev"] and s[k]["same_cost"]) for k in keys)
                 + " |")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--compare", nargs="+", type=Path, metavar="TREE",
                    help="trees to compare, the first the reference")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--min-seconds", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--dynamics", action="store_true",
                    help="the dynamics kernel alone instead of the engines")
    ap.add_argument("--cases", nargs="+", choices=[f"{m}-{k}" for m, k in CASES],
                    help="only these engines (default all four)")
    args = ap.parse_args(argv)
    if args.compare is None:
        print(json.dumps(measure_dynamics(args.min_seconds, args.repeats) if args.dynamics
                         else measure(args.min_seconds, args.repeats, args.cases)))
        return
    out = compare([p.resolve() for p in args.compare], args.rounds, args.min_seconds,
                  args.repeats, args.dynamics, args.cases)
    print(_table(out))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
