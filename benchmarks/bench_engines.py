"""The compiled engines alone on step-1-feasible candidates of the default presets (12
Gamma candidates of ``serial``, 4 weight vectors of ``parallel``, quadratic
kinematics): seconds of one ``evaluate`` (best of 3), right-hand-side calls and the
costs' bits, as one JSON object. For a before/after in one run, run it against two
trees one after the other:

``PYTHONPATH=<tree> python benchmarks/bench_engines.py [<tree>]``

(``<tree>``: whose benchmarks/bench_objective.py picks the candidates; default this
file's).
"""

import json
import sys
import time
from pathlib import Path

import numpy as np

root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1]
sys.path.insert(0, str(root / "benchmarks"))
from bench_objective import feasible_gammas, feasible_weights  # noqa: E402

from relocate.relocation.criterion import SerialObjective  # noqa: E402
from relocate.relocation.weights import WeightsObjective  # noqa: E402
from relocate.systems import preset  # noqa: E402

out = {}
for name, Obj, pick, n in (("serial", SerialObjective, feasible_gammas, 12),
                           ("parallel", WeightsObjective, feasible_weights, 4)):
    obj = Obj(preset(name))
    p = pick(obj, n, np.random.default_rng(0))
    obj.evaluate(p[:1])  # compiled and warm
    ts = []
    for _ in range(3):
        t = time.perf_counter()
        c = obj.evaluate(p)
        ts.append(time.perf_counter() - t)
    out[name] = {"best_s": min(ts), "all_s": ts, "nfev": int(c.nfev),
                 "cost": [float(v).hex() for v in c.cost]}
print(json.dumps(out))
