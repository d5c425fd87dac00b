"""Jobs as data: validate and run an optimisation or inversion request, writing its
result and artifacts into a folder. Used by the CLI, the job runner of the REST API and
the nightly runs, so that all three do exactly the same thing.

A request is a JSON-able dict (see relocate.jobs.models.JobRequest for the schema):

``kind``
    ``optimize`` (particle swarm over the output) or ``invert`` (one output, one method)
``system``
    a preset name or an inline manipulator spec (dict)
``modes``, ``reduction``
    overrides of the spec's shape functions per elastic part and reduction
``parameters``
    ``gamma`` (entries of Gamma) or ``weights`` (weights w of Eq. (57))
``bounds``
    ``{"relative": 0.2}`` around the base, or ``{"lower": [...], "upper": [...]}``
``output``, ``method``, ``approach``, ``simulate``
    for ``invert``: ``rigid`` | ``geometric`` | ``exact`` | ``{"gamma": [[...]]}`` |
    ``{"weights": [...]}``, ``classical`` | ``stable``, for a parallel manipulator
    ``servo`` | ``transform`` (default: by the output), and whether to run the
    verification simulation
``options``
    swarm options (particles, iterations, c1, c2, w, seed, tol, tol_iterations,
    velocity_clamp, workers)

The CLI (``relocate optimize``) also passes ``options.backend`` and
``options.scheduler`` (joblib's backend, a dask scheduler address); the REST API's
request model does not have them.
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import __version__
from .systems import PRESETS, ManipulatorSpec, resolve

__all__ = ["Cancelled", "PRESET_NAMES", "validate_request", "run_task", "build_problem"]

PRESET_NAMES = tuple(PRESETS)


class Cancelled(Exception):
    """The task was cancelled between two iterations (its checkpoint is kept)."""


def _spec_of(request: dict) -> ManipulatorSpec:
    system = request.get("system", "serial")
    if isinstance(system, str) and system not in PRESETS:
        raise ValueError(f"unknown preset {system!r}; presets: {', '.join(PRESETS)}")
    return resolve(system, modes=request.get("modes"), reduction=request.get("reduction"))


def build_problem(request: dict):
    """The objective, bounds and problem description of an ``optimize`` request.

    Returns ``(objective, lower, upper, meta)``. Raises ValueError for a bad request.
    """
    from .outputs import gamma_mask, geometric_gamma
    from .relocation.criterion import GammaParameterization, SerialObjective

    spec = _spec_of(request)
    parameters = request.get("parameters", "gamma")
    if spec.loops:  # parallel manipulator: the weights of Eq. (57), relocate.relocation.weights
        from .relocation.weights import build_weights_problem

        return build_weights_problem(spec, request)
    if parameters != "gamma":
        raise ValueError(f"parameters {parameters!r} are not available for system "
                         f"{spec.name!r}; use 'gamma'")
    system = spec.build()
    base = geometric_gamma(system)
    mask = gamma_mask(system)
    bounds = request.get("bounds") or {"relative": 0.2}
    if "relative" in bounds:
        frac = float(bounds["relative"])
        if not 0 < frac < 10:
            raise ValueError("bounds.relative must be in (0, 10)")
        param = GammaParameterization.relative(base, mask, frac)
    else:
        param = GammaParameterization.absolute(base, mask, bounds.get("lower"),
                                               bounds.get("upper"))
    objective = SerialObjective(spec, param)
    meta = {"system": spec.model_dump(mode="json"), "parameters": parameters,
            "base": base.tolist(), "mask": mask.tolist()}
    return objective, param.lower, param.upper, meta


def _output_gamma(request: dict, system):
    from .outputs import geometric_gamma

    out = request.get("output", "geometric")
    if out == "rigid":
        return np.zeros((system.n_r, system.n_e))
    if out == "geometric":
        return geometric_gamma(system)
    if isinstance(out, dict) and "gamma" in out:
        from .inversion.normal_form import check_gamma

        G = check_gamma(system, out["gamma"])
        if G.ndim != 2:
            raise ValueError("output.gamma must be one matrix")
        return G
    raise ValueError(f"output {out!r}: use 'rigid', 'geometric' or {{'gamma': [[...]]}}")


def _check_serial_inversion(request: dict, spec: ManipulatorSpec) -> None:
    """What ``relocate invert`` checks before any work, for a tree system: the system
    builds, it is a two-arm chain with a trajectory (Eq. (10)), the trajectory stays in
    the workspace on the output grid, and the output (Gamma) has the system's shape."""
    from .trajectory import serial_output_trajectory

    if request.get("approach") is not None:
        raise ValueError("approach applies to systems with a kinematic loop (parallel)")
    system = spec.build()
    trajectory = serial_output_trajectory(system, spec)
    _output_gamma(request, system)
    dt = float(request.get("grid_dt", 1e-3))
    T = trajectory.horizon
    trajectory(np.linspace(0.0, T, int(round(T / dt)) + 1))  # WorkspaceError


def _check_parallel_inversion(request: dict, spec: ManipulatorSpec) -> None:
    """What ``relocate invert parallel`` checks before any work: the machine, its
    trajectories (inverse kinematics), the output (weights or Gamma of the right
    length / shape) and the approach."""
    from .parallel_cases import ParallelProblem, _resolve_output

    problem = ParallelProblem.build(spec)
    _resolve_output(problem, request.get("output", "rigid"), request.get("approach"))


def validate_request(request: dict) -> None:
    """Check a request against its system before it is stored or run: everything that
    can be known without the computation itself.

    ``optimize``: the search problem is built (system, trajectory, parameterization,
    bounds). ``invert``: the system and its trajectory are built and the output is
    checked against them (unsupported topology, a trajectory outside the workspace or
    missing, a Gamma or weights of the wrong shape, an ``approach`` for a tree system).

    Raises ValueError with a message naming the problem.
    """
    kind = request.get("kind", "optimize")
    if kind == "optimize":
        if request.get("approach") is not None:
            raise ValueError("approach applies to kind 'invert' only")
        build_problem(request)
    elif kind == "invert":
        spec = _spec_of(request)
        if request.get("method", "classical") not in ("classical", "stable"):
            raise ValueError("method must be 'classical' or 'stable'")
        if spec.loops:
            _check_parallel_inversion(request, spec)
        else:
            _check_serial_inversion(request, spec)
    else:
        raise ValueError(f"unknown kind {kind!r}; use 'optimize' or 'invert'")


def run_task(request: dict, workdir: str | Path, progress: Callable[[dict], None] | None = None,
             should_cancel: Callable[[], bool] | None = None) -> dict:
    """Run a request, writing ``result.json`` and artifacts into ``workdir``.

    An ``optimize`` task checkpoints its swarm to ``workdir/checkpoint.json`` after every
    iteration and resumes from it when present (a checkpoint of another request or
    relocate version raises relocate.relocation.swarm.CheckpointMismatch, a ValueError); its
    result says where it resumed (``resumed_from``, an iteration, 0 for a fresh run)
    and how many criterion evaluations this call made (``evaluations``). ``progress``
    gets a dict per iteration (iteration, iterations, best_cost, feasible_fraction);
    ``should_cancel`` is polled between iterations and raises Cancelled. Returns the
    result dict.
    """
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    kind = request.get("kind", "optimize")
    if kind == "optimize":
        result = _run_optimize(request, workdir, progress, should_cancel)
    elif kind == "invert":
        result = _run_invert(request, workdir)
    else:
        raise ValueError(f"unknown kind {kind!r}; use 'optimize' or 'invert'")
    (workdir / "result.json").write_text(json.dumps(result, indent=2))
    return result


def _run_optimize(request, workdir, progress, should_cancel) -> dict:
    from .relocation.swarm import (
        OptimizationCancelled,
        ParallelConfig,
        SwarmOptions,
        particle_swarm,
    )
    from .zero_dynamics import analyze

    objective, lower, upper, meta = build_problem(request)
    o = dict(request.get("options") or {})
    par = ParallelConfig(workers=int(o.pop("workers", 1) or 1),
                         backend=o.pop("backend", "loky") or "loky",
                         scheduler=o.pop("scheduler", None))
    opts = SwarmOptions(**{k: v for k, v in o.items() if v is not None})

    def cb(info):
        if progress is not None:
            progress({"iteration": info.iteration, "iterations": info.iterations,
                      "best_cost": info.best_cost, "feasible_fraction": info.feasible_fraction})

    # the request is part of the checkpoint's fingerprint: another request's checkpoint
    # in this folder is refused (relocate.relocation.swarm.CheckpointMismatch), never resumed
    meta = {**meta, "request": request}
    try:
        res = particle_swarm(objective, lower, upper, opts, parallel=par, callback=cb,
                             checkpoint=workdir / "checkpoint.json", cancel=should_cancel,
                             meta=meta)
    except OptimizationCancelled as exc:
        raise Cancelled(str(exc)) from exc
    resume = {"resumed_from": res.resumed_from, "evaluations": res.evaluations}
    if hasattr(objective, "optimize_result"):  # weights (relocate.relocation.weights)
        return objective.optimize_result(res, workdir, lower, upper, par) | resume
    system, tr = objective.system, objective.trajectory
    G = objective.parameterization.gammas(res.best_parameters)[0]
    outputs = np.stack([tr.rest("start"), tr.rest("end")])
    zd = analyze(system, G, outputs)
    zg = analyze(system, objective.geometric, outputs)
    result = {
        "kind": "optimize",
        "system": objective.spec.name,
        "best_cost": res.best_cost,
        "best_parameters": res.best_parameters.tolist(),
        "gamma": G.tolist(),
        "gamma_geometric": objective.geometric.tolist(),
        "verdict": zd.verdict,
        "margin": zd.margin,
        "eigenvalues": [[float(z.real), float(z.imag)] for z in zd.eigenvalues[0]],
        "eigenvalues_geometric": [[float(z.real), float(z.imag)] for z in zg.eigenvalues[0]],
        "history": res.history,
        "iterations_run": res.iterations_run,
        "stopped": res.stopped,
        "options": res.options | {"workers": par.workers, "backend": par.backend},
        "bounds": {"lower": np.asarray(lower).tolist(), "upper": np.asarray(upper).tolist()},
        "criterion": objective.settings,
        "seconds": res.seconds,
        **resume,
        "version": __version__,
    }
    _write_history_csv(workdir / "history.csv", res.history)
    _optimize_figures(workdir, objective, G, res.history, zd, zg)
    return result


def _write_history_csv(path: Path, history: list):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["iteration", "best_cost_m", "feasible_fraction", "seconds"])
        for h in history:
            w.writerow([h["iteration"], repr(h["best_cost"]), h["feasible_fraction"],
                        h["seconds"]])


def _errors_along_path(trajectory, t, r):
    e = trajectory.end_effector(t) - r
    d = trajectory.path.direction
    n = np.array([-d[1], d[0]])
    return e @ d, e @ n, np.linalg.norm(e, axis=1)


def _optimize_figures(workdir, objective, G, history, zd, zg):
    from . import report
    from .inversion.classical import classical_inversion

    report.plot_convergence(history, workdir / "convergence.png")
    report.plot_eigenvalues({"optimized": zd.eigenvalues[0], "geometric": zg.eigenvalues[0]},
                            workdir / "eigenvalues.png")
    inv = classical_inversion(objective.system, G, objective.trajectory)
    if inv.ok:
        e_ip, e_op, e_abs = _errors_along_path(objective.trajectory, inv.t,
                                               inv.end_effector(objective.system))
        report.plot_errors(inv.t, e_ip, e_op, e_abs, workdir / "error.png",
                           "inverse model, best output (classical inversion)")


def _run_invert(request, workdir) -> dict:
    t = time.perf_counter()
    spec = _spec_of(request)
    if spec.loops:
        from .parallel_cases import run_parallel_inversion

        out = run_parallel_inversion(
            request.get("output", "rigid"), request.get("method", "classical"),
            request.get("approach"), spec=spec, simulate=bool(request.get("simulate")),
            csv_path=workdir / "inversion.csv", plot_path=workdir / "error.png")
        # artifacts by their names in the job's folder, never the server's paths
        out["artifacts"] = [Path(a).relative_to(workdir).as_posix()
                            for a in out.get("artifacts", [])]
    else:
        from .cases import run_inversion_request

        out = run_inversion_request(request, workdir)
    out.setdefault("seconds", time.perf_counter() - t)
    out["version"] = __version__
    return out
