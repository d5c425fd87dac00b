"""Output relocation by particle swarm optimisation (paper Sec. 3.2, 4, 7).

Built on pyswarms' backend (its ``Swarm`` state, the ``Star`` topology's global best,
``compute_pbest`` and the reflective ``BoundaryHandler``), with the loop owned here, so
that:

- the random state is the optimizer's own ``numpy.random.Generator`` (pyswarms 1.3
  draws from the global ``np.random`` and has no seed, its issue #235): velocity updates
  draw from it, and two jobs in one process never share it;
- the whole swarm (positions, velocities, personal and global bests, the generator's
  state, the history) is checkpointed as JSON after every iteration, and a run resumed
  from a checkpoint ends with the same result as an uninterrupted run with the same seed;
- out-of-bounds particles are reflected at the bounds (pyswarms' "random" strategy
  would send all of them to one point);
- a cancel flag is checked between iterations; a callback reports every iteration.

Candidate evaluations go through joblib: the swarm is split into one chunk per worker and
each chunk is evaluated by the batched criterion (relocate.relocation.criterion). The backend is
configuration: ``loky`` (local processes, default), ``threading``, ``sequential``, or
``dask`` (a dask.distributed scheduler address).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from pyswarms.backend.handlers import BoundaryHandler
from pyswarms.backend.operators import compute_pbest
from pyswarms.backend.swarms import Swarm
from pyswarms.backend.topology import Star

from .. import __version__

__all__ = [
    "SwarmOptions",
    "IterationInfo",
    "OptimizationResult",
    "OptimizationCancelled",
    "ParallelConfig",
    "particle_swarm",
]

CHECKPOINT_VERSION = 1


@dataclass(frozen=True)
class SwarmOptions:
    """Particle swarm options.

    ``w``, ``c1``, ``c2`` default to the constriction coefficients of Clerc and Kennedy
    (2002), a standard, convergent choice; ``tol`` (relative improvement of the best f)
    with ``tol_iterations`` stops early when the best value stalls; ``velocity_clamp``
    limits each velocity component to that fraction of the bound width.
    """

    particles: int = 100
    iterations: int = 50
    c1: float = 1.49618
    c2: float = 1.49618
    w: float = 0.7298
    seed: int = 0
    tol: float | None = None
    tol_iterations: int = 10
    velocity_clamp: float = 0.5

    def __post_init__(self):
        if self.particles < 1 or self.iterations < 1:
            raise ValueError("particles and iterations must be >= 1")
        if self.velocity_clamp <= 0:
            raise ValueError("velocity_clamp must be > 0")


@dataclass(frozen=True)
class ParallelConfig:
    """Where candidate evaluations run: ``workers`` chunks evaluated through joblib with
    ``backend`` (``loky``, ``threading``, ``sequential``, ``dask``); ``scheduler`` the
    dask.distributed scheduler address (``tcp://127.0.0.1:8786``) for ``dask``."""

    workers: int = 1
    backend: str = "loky"
    scheduler: str | None = None


@dataclass
class IterationInfo:
    """Reported after every iteration: best f so far (m), its design vector, the share of
    particles that passed both steps of the criterion, and the count of each reason."""

    iteration: int
    iterations: int
    best_cost: float
    best_parameters: list
    feasible_fraction: float
    reasons: dict
    seconds: float


@dataclass
class OptimizationResult:
    """Outcome of a swarm run."""

    best_cost: float
    best_parameters: np.ndarray
    history: list
    iterations_run: int
    stopped: str
    options: dict
    seconds: float
    version: str = __version__
    extra: dict = field(default_factory=dict)


class OptimizationCancelled(Exception):
    """The run was cancelled between iterations; the checkpoint holds its last state."""


def _evaluate(evaluator, positions: np.ndarray, parallel: ParallelConfig):
    """Criterion of every particle, through joblib in ``parallel.workers`` chunks."""
    if parallel.workers <= 1 or parallel.backend == "sequential" or len(positions) < 2:
        return evaluator(positions)
    import joblib

    chunks = np.array_split(positions, min(parallel.workers, len(positions)))
    kw = {}
    if parallel.backend == "dask":
        from dask.distributed import Client  # noqa: F401  (registers joblib's dask backend)

        client = _dask_client(parallel.scheduler)
        kw = {"scheduler_host": client.scheduler.address}
    with joblib.parallel_config(backend=parallel.backend, n_jobs=len(chunks), **kw):
        parts = joblib.Parallel()(joblib.delayed(evaluator)(c) for c in chunks)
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


def _save_checkpoint(path: Path, state: dict):
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(state))
    os.replace(tmp, path)


def _swarm_state(swarm: Swarm, rng, k, history, meta) -> dict:
    return {
        "checkpoint_version": CHECKPOINT_VERSION,
        "iteration": k,
        "position": swarm.position.tolist(),
        "velocity": swarm.velocity.tolist(),
        "pbest_pos": swarm.pbest_pos.tolist(),
        "pbest_cost": swarm.pbest_cost.tolist(),
        "best_pos": np.asarray(swarm.best_pos).tolist(),
        "best_cost": float(swarm.best_cost),
        "rng": rng.bit_generator.state,
        "history": history,
        "meta": meta,
    }


def particle_swarm(evaluator: Callable, lower, upper, options: SwarmOptions | None = None, *,
                   parallel: ParallelConfig | None = None,
                   callback: Callable[[IterationInfo], None] | None = None,
                   checkpoint: str | Path | None = None,
                   cancel: Callable[[], bool] | None = None,
                   meta: dict | None = None) -> OptimizationResult:
    """Minimise a batched criterion by particle swarm.

    Parameters
    ----------
    evaluator : picklable callable(positions (P, d)) -> Criterion (with ``cost`` and
        ``reason`` arrays) or a plain cost array (P,); it must be deterministic
    lower, upper : bounds (d,)
    options : SwarmOptions
    parallel : ParallelConfig (default: one worker, in process)
    callback : called with an IterationInfo after every iteration
    checkpoint : JSON file; written after every iteration; if it exists at the start, the
        run resumes from it (its ``meta`` must match)
    cancel : polled between iterations; True raises OptimizationCancelled
    meta : JSON-able description of the problem stored in (and checked against) the
        checkpoint, so a checkpoint cannot resume a different problem

    Returns
    -------
    OptimizationResult
    """
    opt = options or SwarmOptions()
    par = parallel or ParallelConfig()
    lb, ub = np.asarray(lower, float), np.asarray(upper, float)
    d = lb.size
    if ub.shape != lb.shape or np.any(ub < lb):
        raise ValueError("bounds: lower and upper need the same length and lower <= upper")
    meta = dict(meta or {}, options=asdict(opt), dimensions=d, lower=lb.tolist(),
                upper=ub.tolist())
    meta = json.loads(json.dumps(meta))
    ckpt = Path(checkpoint) if checkpoint else None
    topology = Star()
    bh = BoundaryHandler(strategy="reflective")
    vmax = opt.velocity_clamp * (ub - lb)
    t_start = time.perf_counter()
    if ckpt is not None and ckpt.exists():
        state = json.loads(ckpt.read_text())
        if state.get("checkpoint_version") != CHECKPOINT_VERSION:
            raise ValueError(f"checkpoint {ckpt} has an unknown version")
        if state["meta"] != meta:
            raise ValueError(f"checkpoint {ckpt} belongs to a different problem or options")
        rng = np.random.default_rng()
        rng.bit_generator.state = state["rng"]
        swarm = Swarm(np.array(state["position"]), np.array(state["velocity"]))
        swarm.pbest_pos = np.array(state["pbest_pos"])
        swarm.pbest_cost = np.array(state["pbest_cost"])
        swarm.best_pos = np.array(state["best_pos"])
        swarm.best_cost = float(state["best_cost"])
        k0 = int(state["iteration"])
        history = state["history"]
    else:
        rng = np.random.default_rng(opt.seed)
        pos = lb + (ub - lb) * rng.random((opt.particles, d))
        vel = (ub - lb) * 0.1 * rng.uniform(-1.0, 1.0, (opt.particles, d))
        swarm = Swarm(pos, vel)
        swarm.pbest_pos = pos.copy()
        swarm.pbest_cost = np.full(opt.particles, np.inf)
        k0 = 0
        history = []
    stopped = "iterations"
    for k in range(k0, opt.iterations):
        if cancel is not None and cancel():
            raise OptimizationCancelled(f"cancelled before iteration {k + 1}")
        t_it = time.perf_counter()
        if k > 0:
            # velocity update (our generator) and reflective positions
            r1 = rng.random((opt.particles, d))
            r2 = rng.random((opt.particles, d))
            v = (opt.w * swarm.velocity + opt.c1 * r1 * (swarm.pbest_pos - swarm.position)
                 + opt.c2 * r2 * (swarm.best_pos - swarm.position))
            swarm.velocity = np.clip(v, -vmax, vmax)
            swarm.position = bh(swarm.position + swarm.velocity, (lb, ub))
        res = _evaluate(evaluator, swarm.position, par)
        cost = np.asarray(getattr(res, "cost", res), float)
        reasons = getattr(res, "reason", np.full(len(cost), "ok"))
        swarm.current_cost = cost
        swarm.pbest_pos, swarm.pbest_cost = compute_pbest(swarm)
        if k == 0 and not np.isfinite(swarm.best_cost):
            swarm.best_cost = np.inf
        best_pos, best_cost = topology.compute_gbest(swarm)
        swarm.best_pos, swarm.best_cost = np.asarray(best_pos, float), float(best_cost)
        names, counts = np.unique(np.asarray(reasons, str), return_counts=True)
        info = IterationInfo(
            iteration=k + 1, iterations=opt.iterations, best_cost=float(swarm.best_cost),
            best_parameters=swarm.best_pos.tolist(),
            feasible_fraction=float(np.mean(np.asarray(reasons, str) == "ok")),
            reasons={str(a): int(b) for a, b in zip(names, counts, strict=True)},
            seconds=time.perf_counter() - t_it)
        history.append(asdict(info) | {"seconds": round(info.seconds, 4)})
        if ckpt is not None:
            _save_checkpoint(ckpt, _swarm_state(swarm, rng, k + 1, history, meta))
        if callback is not None:
            callback(info)
        if opt.tol is not None and len(history) > opt.tol_iterations:
            old = history[-1 - opt.tol_iterations]["best_cost"]
            if old - swarm.best_cost <= opt.tol * abs(swarm.best_cost):
                stopped = "tolerance"
                break
    return OptimizationResult(
        best_cost=float(swarm.best_cost), best_parameters=np.asarray(swarm.best_pos, float),
        history=history, iterations_run=len(history), stopped=stopped, options=asdict(opt),
        seconds=time.perf_counter() - t_start)
