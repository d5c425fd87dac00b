"""Benchmark: time per state to evaluate M, k and g of Eq. (1) together
(``FlexibleMultibodySystem.dynamics``) for batches of 1, 100 and 10 000 states.

Run: ``python benchmarks/bench_model.py [--system serial] [--repeat 5]``. Prints the time
per state for each batch size and the ratio (batch 1) / (batch 100) per state (the aim:
at least 20). The batch of 1 is a single state ``(f,)``, as a caller looping over states
one at a time would pass it. Each figure is the best of ``--repeat`` rounds, each round
timing enough calls to last about ``--round-time`` seconds.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

import numpy as np

from relocate.systems import resolve

BATCH_SIZES = (1, 100, 10_000)
AIM = 20.0


def time_per_state(system, batch: int, repeat: int, round_time: float,
                   rng: np.random.Generator) -> float:
    """Best-of-``repeat`` seconds per state of ``system.dynamics`` on ``batch`` states.

    Parameters
    ----------
    system : FlexibleMultibodySystem
    batch : states per call (1: a single unbatched state)
    repeat : timing rounds; the fastest is kept
    round_time : approximate length of one round (s)
    rng : random generator for the states

    Returns
    -------
    float, seconds per state
    """
    q = rng.uniform(-1.0, 1.0, (batch, system.f))
    qd = rng.uniform(-1.0, 1.0, (batch, system.f))
    q[:, system.n_r :] *= 1e-3
    if batch == 1:
        q, qd = q[0], qd[0]
    system.dynamics(q, qd)  # warm up
    t = time.perf_counter()
    system.dynamics(q, qd)
    once = max(time.perf_counter() - t, 1e-7)
    calls = max(1, int(round_time / once))
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(calls):
            system.dynamics(q, qd)
        best = min(best, (time.perf_counter() - t) / calls)
    return best / batch


def main(argv=None) -> int:
    """Run the benchmark and print the results; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", default="serial", help="preset name or spec file")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--round-time", type=float, default=0.2)
    args = parser.parse_args(argv)
    system = resolve(args.system).build()
    rng = np.random.default_rng(0)
    print(f"system {args.system!r}: f = {system.f} (n_r = {system.n_r}, n_e = {system.n_e}); "
          f"numpy {np.__version__}, Python {platform.python_version()}")
    print(f"{'batch':>8} {'time per state (us)':>22} {'states per s':>14}")
    per_state = {}
    for b in BATCH_SIZES:
        per_state[b] = time_per_state(system, b, args.repeat, args.round_time, rng)
        print(f"{b:>8} {per_state[b] * 1e6:>22.3f} {1.0 / per_state[b]:>14.0f}")
    ratio = per_state[1] / per_state[100]
    verdict = "meets" if ratio >= AIM else "misses"
    print(f"ratio (batch 1) / (batch 100) per state: {ratio:.1f} ({verdict} the aim >= {AIM:g})")
    print(f"ratio (batch 1) / (batch 10000) per state: {per_state[1] / per_state[10_000]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
