"""Output relocation by particle swarm optimisation (paper Sec. 3.2, 4, 7).

Built on pyswarms' backend (its ``Swarm`` state, the ``Star`` topology's global best,
``compute_pbest`` and the reflective ``BoundaryHandler``), with the loop owned here, so
that:

- the random state is the optimizer's own ``numpy.random.Generator`` (pyswarms 1.3
  draws from the global ``np.random`` and has no seed, its issue #235): velocity updates
  draw from it, and two jobs in one process never share it;
- the whole swarm (positions, velocities, personal and global bests, the generator's
  state, the history) is checkpointed as JSON after every iteration, with a fingerprint
  of the problem (the caller's ``meta``, the options, the bounds) and relocate's
  version; a run resumed from a checkpoint evaluates only the remaining iterations and
  ends with the same result as an uninterrupted run with the same seed, and a checkpoint
  of another problem or another relocate version is refused (CheckpointMismatch);
- out-of-bounds particles are reflected at the bounds (pyswarms' "random" strategy
  would send all of them to one point);
- a cancel flag is checked between iterations; a callback reports every iteration.

Candidate evaluations go through joblib: the swarm is split into one chunk per worker and
each chunk is evaluated by the batched criterion (relocate.relocation.criterion). The backend
is configuration: ``loky`` (processes), ``threading``, ``sequential``, or ``dask`` (a
scheduler address). Without one, ``default_parallel``: two threads where the evaluator
runs a compiled engine (its loop releases the GIL), else one worker.
"""

from __future__ import annotations

import copy
import hashlib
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
from .workers import ParallelConfig, default_parallel
from .workers import evaluate as _evaluate

__all__ = [
    "SwarmOptions",
    "IterationInfo",
    "OptimizationResult",
    "OptimizationCancelled",
    "ParallelConfig",
    "SwarmState",
    "CheckpointMismatch",
    "fingerprint",
    "default_parallel",
    "load_checkpoint",
    "particle_swarm",
]

#: format of checkpoint.json (2: with the problem's fingerprint and relocate's version)
CHECKPOINT_VERSION = 2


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
    """Outcome of a swarm run.

    ``resumed_from`` is the iteration of the checkpoint the run started from (0: from
    the seed) and ``evaluations`` the criterion evaluations (particles) of this call:
    ``particles x (iterations_run - resumed_from)``."""

    best_cost: float
    best_parameters: np.ndarray
    history: list
    iterations_run: int
    stopped: str
    options: dict
    seconds: float
    version: str = __version__
    extra: dict = field(default_factory=dict)
    resumed_from: int = 0
    evaluations: int = 0


@dataclass
class SwarmState:
    """The whole state of a swarm after ``iteration`` iterations: what a checkpoint
    holds and what a resumed run continues from. ``rng_state`` is the
    ``bit_generator.state`` of the optimizer's generator."""

    iteration: int
    position: np.ndarray
    velocity: np.ndarray
    pbest_pos: np.ndarray
    pbest_cost: np.ndarray
    best_pos: np.ndarray
    best_cost: float
    rng_state: dict
    history: list

    @classmethod
    def of(cls, swarm: Swarm, rng, iteration: int, history: list) -> SwarmState:
        """A copy of a live swarm's state (nothing shared with the running swarm)."""
        return cls(int(iteration), np.array(swarm.position, float),
                   np.array(swarm.velocity, float), np.array(swarm.pbest_pos, float),
                   np.array(swarm.pbest_cost, float), np.array(swarm.best_pos, float),
                   float(swarm.best_cost), copy.deepcopy(rng.bit_generator.state),
                   copy.deepcopy(history))

    def to_json(self) -> dict:
        """The JSON data of the state (floats round-trip exactly through JSON)."""
        return {"iteration": self.iteration, "position": self.position.tolist(),
                "velocity": self.velocity.tolist(), "pbest_pos": self.pbest_pos.tolist(),
                "pbest_cost": self.pbest_cost.tolist(), "best_pos": self.best_pos.tolist(),
                "best_cost": self.best_cost, "rng": self.rng_state, "history": self.history}

    @classmethod
    def from_json(cls, data: dict) -> SwarmState:
        """The state of to_json's data."""
        return cls(int(data["iteration"]), np.array(data["position"], float),
                   np.array(data["velocity"], float), np.array(data["pbest_pos"], float),
                   np.array(data["pbest_cost"], float), np.array(data["best_pos"], float),
                   float(data["best_cost"]), data["rng"], data["history"])


class OptimizationCancelled(Exception):
    """The run was cancelled between iterations; the checkpoint holds its last state,
    which is also ``state`` (a SwarmState, or None when no iteration had run)."""

    def __init__(self, message: str, state: SwarmState | None = None):
        super().__init__(message)
        self.state = state


class CheckpointMismatch(ValueError):
    """A checkpoint that cannot resume this run: written for another problem or options
    (another request), by another relocate version, or in an unknown format."""


def fingerprint(meta: dict, version: str | None = None) -> str:
    """SHA-256 of the canonical JSON of a run's problem description ``meta`` and the
    relocate ``version`` (default: this one): what a checkpoint must match to be
    resumed."""
    version = __version__ if version is None else version
    text = json.dumps({"meta": meta, "version": version}, sort_keys=True,
                      separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def load_checkpoint(path: str | Path, meta: dict | None = None,
                    version: str | None = None) -> SwarmState:
    """The swarm state of the checkpoint ``path``.

    With ``meta`` (the run's problem description, as particle_swarm completes it) the
    checkpoint must have been written for the same problem and by relocate ``version``
    (default: this one): otherwise CheckpointMismatch, with a message saying which and
    what to do. Without ``meta`` only the format is checked."""
    path = Path(path)
    version = __version__ if version is None else version
    try:
        data = json.loads(path.read_text())
    except ValueError as exc:
        raise CheckpointMismatch(f"checkpoint {path} is not JSON ({exc}); delete it to "
                                 "start over") from exc
    if data.get("checkpoint_version") != CHECKPOINT_VERSION:
        raise CheckpointMismatch(
            f"checkpoint {path} has format version {data.get('checkpoint_version')!r}, "
            f"this relocate reads {CHECKPOINT_VERSION}; delete it to start over")
    if meta is not None:
        if data.get("relocate_version") != version:
            raise CheckpointMismatch(
                f"checkpoint {path} was written by relocate {data.get('relocate_version')}"
                f", this is relocate {version}: its run may not continue the same way; "
                "delete it to start over")
        expected = fingerprint(meta, version)
        if data.get("fingerprint") != expected:
            raise CheckpointMismatch(
                f"checkpoint {path} belongs to a different problem or options (another "
                f"request: fingerprint {str(data.get('fingerprint'))[:12]}, this run "
                f"{expected[:12]}); delete it or use another folder")
    return SwarmState.from_json(data["state"])


def _save_checkpoint(path: Path, state: dict):
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(state))
    os.replace(tmp, path)


def _checkpoint_data(state: SwarmState, meta: dict) -> dict:
    return {"checkpoint_version": CHECKPOINT_VERSION, "relocate_version": __version__,
            "fingerprint": fingerprint(meta, __version__), "meta": meta,
            "state": state.to_json()}


def particle_swarm(evaluator: Callable, lower, upper, options: SwarmOptions | None = None, *,
                   parallel: ParallelConfig | None = None,
                   callback: Callable[[IterationInfo], None] | None = None,
                   checkpoint: str | Path | None = None,
                   cancel: Callable[[], bool] | None = None,
                   meta: dict | None = None, bounded: bool = True) -> OptimizationResult:
    """Minimise a batched criterion by particle swarm.

    Parameters
    ----------
    evaluator : picklable callable(positions (P, d)) -> Criterion (with ``cost`` and
        ``reason`` arrays) or a plain cost array (P,); it must be deterministic
    lower, upper : bounds (d,)
    options : SwarmOptions
    parallel : ParallelConfig (default: default_parallel(evaluator))
    callback : called with an IterationInfo after every iteration
    checkpoint : JSON file; written after every iteration; if it exists at the start, the
        run resumes from it and evaluates only the remaining iterations (its fingerprint
        must match: same meta, options and bounds, same relocate version, else
        CheckpointMismatch)
    cancel : polled between iterations; True raises OptimizationCancelled (with the
        swarm's state)
    meta : JSON-able description of the problem (relocate.tasks puts the request in it)
        whose fingerprint is stored in and checked against the checkpoint, so a
        checkpoint cannot resume a different problem
    bounded : where the evaluator has ``bounded_evaluation``, each candidate's cutoff is
        its particle's personal best: it may stop once it cannot beat it (``bounded`` in
        the history's reasons); the bests are the same bits (compute_pbest takes ``<``)

    Returns
    -------
    OptimizationResult
    """
    opt = options or SwarmOptions()
    par = parallel or default_parallel(evaluator)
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
    swarm, rng, k0, history = _start(opt, lb, ub, ckpt, meta)
    stopped = "iterations"
    evaluations, resumed_from = 0, k0
    if k0 > 0 and opt.tol is not None and _stalled(history, opt):
        k0, stopped = opt.iterations, "tolerance"  # it had stopped early: nothing left
    for k in range(k0, opt.iterations):
        if cancel is not None and cancel():
            raise OptimizationCancelled(
                f"cancelled before iteration {k + 1}",
                SwarmState.of(swarm, rng, k, history) if k > 0 else None)
        t_it = time.perf_counter()
        if k > 0:
            # velocity update (our generator) and reflective positions
            r1 = rng.random((opt.particles, d))
            r2 = rng.random((opt.particles, d))
            v = (opt.w * swarm.velocity + opt.c1 * r1 * (swarm.pbest_pos - swarm.position)
                 + opt.c2 * r2 * (swarm.best_pos - swarm.position))
            swarm.velocity = np.clip(v, -vmax, vmax)
            swarm.position = bh(swarm.position + swarm.velocity, (lb, ub))
        cut = (np.array(swarm.pbest_cost, float)
               if bounded and getattr(evaluator, "bounded_evaluation", False) else None)
        res = _evaluate(evaluator, swarm.position, par, cut)
        evaluations += len(swarm.position)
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
            _save_checkpoint(ckpt, _checkpoint_data(SwarmState.of(swarm, rng, k + 1, history),
                                                    meta))
        if callback is not None:
            callback(info)
        if opt.tol is not None and _stalled(history, opt):
            stopped = "tolerance"
            break
    return OptimizationResult(
        best_cost=float(swarm.best_cost), best_parameters=np.asarray(swarm.best_pos, float),
        history=history, iterations_run=len(history), stopped=stopped, options=asdict(opt),
        seconds=time.perf_counter() - t_start, resumed_from=resumed_from,
        evaluations=evaluations)


def _start(opt: SwarmOptions, lb, ub, ckpt, meta):
    """The swarm, generator, first iteration and history to run from: the checkpoint's
    state when there is one (load_checkpoint refuses another request's or version's),
    else the seeded initial positions and velocities."""
    if ckpt is not None and ckpt.exists():
        state = load_checkpoint(ckpt, meta)
        rng = np.random.default_rng()
        rng.bit_generator.state = state.rng_state
        swarm = Swarm(state.position.copy(), state.velocity.copy())
        swarm.pbest_pos = state.pbest_pos.copy()
        swarm.pbest_cost = state.pbest_cost.copy()
        swarm.best_pos = state.best_pos.copy()
        swarm.best_cost = state.best_cost
        return swarm, rng, state.iteration, state.history
    rng = np.random.default_rng(opt.seed)
    d = lb.size
    pos = lb + (ub - lb) * rng.random((opt.particles, d))
    vel = (ub - lb) * 0.1 * rng.uniform(-1.0, 1.0, (opt.particles, d))
    swarm = Swarm(pos, vel)
    swarm.pbest_pos = pos.copy()
    swarm.pbest_cost = np.full(opt.particles, np.inf)
    return swarm, rng, 0, []


def _stalled(history: list, opt: SwarmOptions) -> bool:
    """The early stop of ``tol``: the best f improved by at most tol (relative) over the
    last ``tol_iterations`` iterations."""
    if len(history) <= opt.tol_iterations:
        return False
    old, new = history[-1 - opt.tol_iterations]["best_cost"], history[-1]["best_cost"]
    return old - new <= opt.tol * abs(new)
