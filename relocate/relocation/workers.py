"""Where a swarm's candidate evaluations run (relocate.relocation.swarm): in process, or
through joblib in one chunk per worker, on threads (the compiled engines release the
GIL), loky processes or a dask.distributed cluster; with bounded evaluation's cutoffs
split with the chunks."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

__all__ = ["ParallelConfig", "default_parallel", "evaluate"]


@dataclass(frozen=True)
class ParallelConfig:
    """Where candidate evaluations run: ``workers`` chunks evaluated through joblib with
    ``backend`` (``loky``, ``threading``, ``sequential``, ``dask``); ``scheduler`` the
    dask.distributed scheduler address (``tcp://127.0.0.1:8786``) for ``dask``."""

    workers: int = 1
    backend: str = "loky"
    scheduler: str | None = None


def default_parallel(evaluator) -> ParallelConfig:
    """Both cores (at most 2 threads) where ``evaluator.compiled_engine`` (the compiled,
    GIL-free criterion applies), else one worker in process."""
    if getattr(evaluator, "compiled_engine", False):
        return ParallelConfig(workers=min(2, os.cpu_count() or 1), backend="threading")
    return ParallelConfig()


def evaluate(evaluator, positions: np.ndarray, parallel: ParallelConfig, cutoff=None):
    """Criterion of every particle, through joblib in ``parallel.workers`` chunks; with
    ``cutoff`` (P,), bounded evaluation (particle_swarm)."""
    if parallel.workers <= 1 or parallel.backend == "sequential" or len(positions) < 2:
        return evaluator(positions) if cutoff is None else evaluator(positions, cutoff=cutoff)
    import joblib

    n = min(parallel.workers, len(positions))
    chunks = np.array_split(positions, n)
    kws = [{}] * n if cutoff is None else [{"cutoff": u} for u in np.array_split(cutoff, n)]
    kw = {}
    if parallel.backend == "dask":
        from dask.distributed import Client  # noqa: F401  (registers joblib's dask backend)

        client = _dask_client(parallel.scheduler)
        kw = {"scheduler_host": client.scheduler.address}
    with joblib.parallel_config(backend=parallel.backend, n_jobs=len(chunks), **kw):
        parts = joblib.Parallel()(joblib.delayed(evaluator)(c, **ckw)
                                  for c, ckw in zip(chunks, kws, strict=True))
    return _concat(parts)


_DASK_CLIENTS: dict = {}


def _dask_client(address):
    from dask.distributed import Client

    if not address:
        raise ValueError("the dask backend needs a scheduler address")
    c = _DASK_CLIENTS.get(address)
    if c is None or c.status != "running":
        c = _DASK_CLIENTS[address] = Client(address, set_as_default=False)
    return c


def _concat(parts):
    first = parts[0]
    if isinstance(first, np.ndarray):
        return np.concatenate(parts)
    return type(first).concatenate(parts)
