"""Timing for the benchmarks: each side of a ratio timed for at least ``min_seconds``
per round, the best of ``repeats`` rounds (this machine is noisy: a slow round is
another process, not the code)."""

from __future__ import annotations

import time
from collections.abc import Callable


def best_time(fn: Callable[[], object], *, min_seconds: float = 2.0, repeats: int = 3) -> float:
    """Seconds per call of ``fn()``: in each of ``repeats`` rounds ``fn`` is called until
    the round has lasted ``min_seconds``; the fastest round's time per call is returned."""
    best = float("inf")
    for _ in range(repeats):
        calls, t0 = 0, time.perf_counter()
        while True:
            fn()
            calls += 1
            elapsed = time.perf_counter() - t0
            if elapsed >= min_seconds:
                break
        best = min(best, elapsed / calls)
    return best
