"""Benchmark: time per state to evaluate M, k and g of Eq. (1) together
(``FlexibleMultibodySystem.dynamics``, the compiled kernel) for batches of 1, 100 and
10 000 states, beside the array-code reference of the same recursion
(``_dynamics_numpy``) in the same run.

Run: ``python benchmarks/bench_model.py [--system serial] [--kinematics linear] [--repeat
5]``. Prints the time per state for each batch size and both implementations, the ratio
(batch 1) / (batch 100) per state of the compiled kernel (the aim: at least 20) and the
ratio array reference / compiled per batch size. The batch of 1 is a single state
``(f,)``, as a caller looping over states one at a time would pass it. Each figure is the
best of ``--repeat`` rounds, each round timing enough calls to last about ``--round-time``
seconds.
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
                   rng: np.random.Generator, method: str = "dynamics") -> float:
    """Best-of-``repeat`` seconds per state of ``system.<method>`` on ``batch`` states.

    Parameters
    ----------
    system : FlexibleMultibodySystem
    batch : states per call (1: a single unbatched state)
    repeat : timing rounds; the fastest is kept
    round_time : approximate length of one round (s)
    rng : random generator for the states
    method : ``dynamics`` (compiled) or ``_dynamics_numpy`` (array reference)

    Returns
    -------
    float, seconds per state
    """
    q = rng.uniform(-1.0, 1.0, (batch, system.f))
    qd = rng.uniform(-1.0, 1.0, (batch, system.f))
    q[:, system.n_r :] *= 1e-3
    if batch == 1:
        q, qd = q[0], qd[0]
    fn = getattr(system, method)
    fn(q, qd)  # warm up (and compile)
    t = time.perf_counter()
    fn(q, qd)
    once = max(time.perf_counter() - t, 1e-7)
    calls = max(1, int(round_time / once))
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(calls):
            fn(q, qd)
        best = min(best, (time.perf_counter() - t) / calls)
    return best / batch


def main(argv=None) -> int:
    """Run the benchmark and print the results; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", default="serial", help="preset name or spec file")
    parser.add_argument("--kinematics", choices=("linear", "quadratic"), default=None,
                        help="deformation kinematics (default: the spec's)")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--round-time", type=float, default=0.2)
    args = parser.parse_args(argv)
    system = resolve(args.system, kinematics=args.kinematics).build()
    rng = np.random.default_rng(0)
    print(f"system {args.system!r}: f = {system.f} (n_r = {system.n_r}, n_e = {system.n_e}); "
          f"numpy {np.__version__}, Python {platform.python_version()}")
    print(f"{'batch':>8} {'compiled (us/state)':>20} {'states per s':>14} "
          f"{'array ref. (us/state)':>22} {'ref./compiled':>14}")
    per_state = {}
    for b in BATCH_SIZES:
        per_state[b] = time_per_state(system, b, args.repeat, args.round_time, rng)
        ref = time_per_state(system, b, args.repeat, args.round_time, rng, "_dynamics_numpy")
        print(f"{b:>8} {per_state[b] * 1e6:>20.3f} {1.0 / per_state[b]:>14.0f} "
              f"{ref * 1e6:>22.3f} {ref / per_state[b]:>14.1f}")
    ratio = per_state[1] / per_state[100]
    verdict = "meets" if ratio >= AIM else "misses"
    print(f"ratio (batch 1) / (batch 100) per state: {ratio:.1f} ({verdict} the aim >= {AIM:g})")
    print(f"ratio (batch 1) / (batch 10000) per state: {per_state[1] / per_state[10_000]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
