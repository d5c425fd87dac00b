"""Jobs as data: validate and run an optimisation or inversion request, writing its
result and artifacts into a folder. Used by the CLI, the job runner of the REST API and
the nightly runs, so that all three do exactly the same thing.

A request is a JSON-able dict (see relocate.jobs.models.JobRequest for the schema):

``kind``
    ``optimize`` (a swarm over the output), ``invert``, ``verify``, ``compare``, ``feedforward``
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
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import __version__, report
from .plant import Plant, make_plant
from .systems import PRESETS

__all__ = ["Cancelled", "PRESET_NAMES", "validate_request", "run_task", "build_problem",
           "plant_of", "robust_objective", "drawing_of", "spec_of", "KINDS"]

PRESET_NAMES = tuple(PRESETS)
#: the kinds of a request
KINDS = ("optimize", "invert", "verify", "compare", "feedforward")


class Cancelled(Exception):
    """The task was cancelled between two iterations (its checkpoint is kept)."""


def plant_of(request: dict) -> Plant:
    """The plant of a request's ``system`` (a preset name or an inline spec) with its
    ``modes`` and ``reduction``; ValueError for an unknown preset (a path is not a
    system here: the API's requests are data)."""
    return make_plant(spec_of(request))


def spec_of(request: dict):
    """A request's ManipulatorSpec (plant_of without building the model)."""
    from .systems import resolve

    system = request.get("system", "serial")
    if isinstance(system, str) and system not in PRESETS:
        raise ValueError(f"unknown preset {system!r}; presets: {', '.join(PRESETS)}")
    return resolve(system, request.get("modes"), request.get("reduction"),
                   kinematics=request.get("kinematics"))


def build_problem(request: dict, plant: Plant | None = None):
    """The objective, bounds and problem description of an ``optimize`` request
    (relocate.plant.Plant.objective) on ``plant`` (default: the request's, built here).
    Returns ``(objective, lower, upper, meta)``. Raises ValueError for a bad request."""
    plant = plant_of(request) if plant is None else plant
    objective, lower, upper, meta = plant.objective(request.get("parameters"),
                                                    request.get("bounds"))
    return robust_objective(plant, objective, meta, request), lower, upper, meta


def robust_objective(plant: Plant, objective, meta: dict, request: dict):
    """``objective``, or with the request's ``robust`` options (ranges, ensemble,
    aggregate, margin, seed, bandwidth_hz; relocate.jobs.models.RobustOptions) the robust
    criterion over the same design space (relocate.relocation.robust.RobustObjective for
    a tree's Gamma, relocate.relocation.robust_weights.RobustWeightsObjective for the
    weights of a machine with loops, whose car PID has fixed gains: ``bandwidth_hz``
    does not apply). ValueError where it does not apply."""
    rb = request.get("robust")
    if request.get("motions"):  # the criterion over a set of motions (docs/workspace.md)
        from .relocation.workspace import workspace_objective

        if rb:
            raise ValueError("motions and robust: one or the other, not both")
        return workspace_objective(plant, objective, request["motions"])
    if not rb:
        return objective
    if plant.kind == "loops" and meta.get("parameters") == "weights":
        from .relocation.robust_weights import RobustWeightsObjective

        return RobustWeightsObjective(plant.spec, objective.lower, objective.upper,
                                      dict(rb["ranges"]), ensemble=rb.get("ensemble"),
                                      seed=int(rb.get("seed") or 0),
                                      aggregate=rb.get("aggregate") or "worst",
                                      margin=float(rb.get("margin") or 0.0),
                                      frame=plant.frame)
    if plant.kind != "tree" or meta.get("parameters") != "gamma":
        raise ValueError("robust applies to the Gamma of a serial manipulator (a tree) "
                         "and to the weights of a machine with loops, not to "
                         f"{meta.get('parameters')!r} of {plant.name!r}")
    if not plant.compiled_criterion:  # its ensemble starts at q_e = 0, errs at the point
        raise ValueError("robust: the ensemble criterion starts every member at rest with "
                         "the beams undeformed and measures the end-effector point: not for "
                         f"{plant.name!r} (gravity, the pose task or a tree without the "
                         "paper's chord angles)")
    from .relocation.robust import RobustObjective

    return RobustObjective(plant.spec, objective.parameterization, dict(rb["ranges"]),
                           ensemble=rb.get("ensemble"), seed=int(rb.get("seed") or 0),
                           aggregate=rb.get("aggregate") or "worst",
                           margin=float(rb.get("margin") or 0.0),
                           bandwidth_hz=float(rb.get("bandwidth_hz") or 5.0))


def validate_request(request: dict) -> Plant:
    """Check a request against its system before it is stored or run: everything that
    can be known without the computation itself. Returns the plant it built, which
    ``run_task(request, ..., plant=plant)`` takes instead of building it again.

    ``optimize``: the search problem is built (system, trajectory, parameterization,
    bounds). ``invert``: the system and its trajectory are built (unsupported topology, a
    trajectory outside the workspace or missing) and the output, method and approach are
    checked against them (relocate.plant.Plant.check_inversion).

    Raises ValueError with a message naming the problem.
    """
    kind = request.get("kind", "optimize")
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r}; use {', '.join(map(repr, KINDS))}")
    if kind == "feedforward":  # the motion's plant: its workspace check, the output's shape
        from .relocation.feedforward import _choice, plant_for

        plant = plant_for(spec_of(request), request.get("trajectory"))
        plant.output(_choice(request.get("output", "geometric")))
        return plant
    if kind == "optimize" and request.get("approach") is not None:
        raise ValueError("approach applies to kind 'invert' only")
    if kind in ("invert", "verify") and request.get("robust"):
        raise ValueError("robust applies to kind 'optimize' only")
    plant = plant_of(request)
    if kind == "optimize":
        build_problem(request, plant)
    elif kind in ("invert", "verify"):
        plant.check_inversion(request.get("output", plant.default_output),
                              request.get("method", "classical"), request.get("approach"),
                              float(request.get("grid_dt", 1e-3)))
        if kind == "verify":
            from .verify.engine import EngineUnavailable, import_exudyn

            try:
                import_exudyn()
            except EngineUnavailable as exc:
                raise ValueError(f"kind 'verify' needs the verification engine: {exc}") \
                    from None
    elif kind == "compare":
        from .baselines.job import validate

        validate(request, plant)
    return plant


def run_task(request: dict, workdir: str | Path, progress: Callable[[dict], None] | None = None,
             should_cancel: Callable[[], bool] | None = None,
             plant: Plant | None = None) -> dict:
    """Run a request, writing ``result.json`` and artifacts into ``workdir``.

    An ``optimize`` task checkpoints its swarm to ``workdir/checkpoint.json`` after every
    iteration and resumes from it when present (a checkpoint of another request or
    relocate version raises relocate.relocation.swarm.CheckpointMismatch, a ValueError); its
    result says where it resumed (``resumed_from``, an iteration, 0 for a fresh run)
    and how many criterion evaluations this call made (``evaluations``). ``progress``
    gets a dict per iteration (iteration, iterations, best_cost, feasible_fraction);
    ``should_cancel`` is polled between iterations and raises Cancelled. Returns the
    result dict; its ``artifacts`` are named relative to ``workdir``. ``plant``: the
    request's plant when the caller has built it (validate_request returns it), else
    built here, once per request.
    """
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    kind = request.get("kind", "optimize")
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r}; use {', '.join(map(repr, KINDS))}")
    if kind == "feedforward":  # the motion's plant, cached by relocate.relocation.feedforward
        from .relocation.feedforward import run_feedforward

        result = run_feedforward(spec_of(request), request, workdir)
        report.write_json(workdir / "result.json", result)
        return result
    plant = plant_of(request) if plant is None else plant
    if kind == "optimize":
        result = _run_optimize(request, workdir, progress, should_cancel, plant)
    elif kind == "invert":
        result = _run_invert(request, workdir, plant)
    elif kind == "verify":
        result = _run_verify(request, workdir, plant)
    else:
        from .baselines.job import run

        result = run(request, workdir, progress, plant)
    report.write_json(workdir / "result.json", result)
    return result


def _run_optimize(request, workdir, progress, should_cancel, plant: Plant) -> dict:
    from .relocation.swarm import (
        OptimizationCancelled,
        ParallelConfig,
        SwarmOptions,
        default_parallel,
        particle_swarm,
    )

    objective, lower, upper, meta = build_problem(request, plant)
    o = dict(request.get("options") or {})
    workers, backend = o.pop("workers", None), o.pop("backend", None)
    # an explicit worker count wins; else both cores on threads where the compiled engine
    # applies (relocate.relocation.workers.default_parallel)
    par = (default_parallel(objective) if workers is None and backend in (None, "threading")
           else ParallelConfig(workers=int(workers or 1), backend=backend or "loky",
                               scheduler=o.pop("scheduler", None)))
    o.pop("scheduler", None)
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
    fields, eigenvalues = plant.optimum_fields(objective, res.best_parameters)
    result = {
        "kind": "optimize",
        "system": plant.name,
        "parameters": meta["parameters"],
        "best_cost": res.best_cost,
        "best_parameters": res.best_parameters.tolist(),
        **fields,
        "history": res.history,
        "iterations_run": res.iterations_run,
        "stopped": res.stopped,
        "options": res.options | {"workers": par.workers, "backend": par.backend},
        "bounds": {"lower": np.asarray(lower).tolist(), "upper": np.asarray(upper).tolist()},
        "criterion": objective.settings | ({"frame": meta["frame"]} if "frame" in meta else {}),
        "seconds": res.seconds,
        "resumed_from": res.resumed_from,
        "evaluations": res.evaluations,
        "version": __version__,
    }
    if getattr(objective, "robust", None):
        result["robust"] = _robust_fields(objective, res.best_parameters)
    result["artifacts"] = _optimize_artifacts(plant, objective, res, eigenvalues, workdir,
                                              fields["verdict"])
    if hasattr(objective, "result_fields"):  # f per motion of the best output
        result["motions"] = objective.result_fields(res.best_parameters)
    result["fidelity"] = plant.fidelity_note()
    result["drawing"] = drawing_of(plant)
    return result


def drawing_of(plant: Plant) -> dict:
    """The desired path and the machine at its start and end (relocate.describe.drawing)
    as JSON data, which the dashboard draws."""
    from .describe import drawing

    # a machine with loops keeps the rigid inverse kinematics beside its servo trajectory
    trajectory = getattr(plant, "rigid_trajectory", plant.trajectory)
    return report.to_jsonable(drawing(plant.system, trajectory, points=120))


def _robust_fields(objective, p) -> dict:
    """The robust criterion's options and, for the best design ``p``, the nominal
    model's error, the aggregate and every member's (m)."""
    crit = objective.evaluate(np.atleast_2d(p))
    members = crit.extra["members"][0]
    return {**objective.robust, "nominal_m": float(crit.extra["nominal"][0]),
            "aggregate_m": float(crit.cost[0]),
            "members_m": [float(e) if np.isfinite(e) else None for e in members]}


def _optimize_artifacts(plant: Plant, objective, res, eigenvalues, workdir,
                        verdict: str) -> list[str]:
    """history.csv, convergence.png, eigenvalues.png and, where the best output's inverse
    model (classical inversion) exists, its end-effector errors: errors.csv (t, e_ip,
    e_op, e_abs in m) and error.png. A best output that is not minimum phase (no
    feasible candidate: the swarm's default value) has no bounded classical inverse, and
    its inversion (seconds of solve_ivp) is not tried."""
    _write_history_csv(workdir / "history.csv", res.history)
    report.plot_convergence(res.history, workdir / "convergence.png")
    report.plot_eigenvalues(eigenvalues, workdir / "eigenvalues.png")
    names = ["history.csv", "convergence.png", "eigenvalues.png"]
    if np.isfinite(res.best_cost) and verdict == "minimum_phase":
        inv = plant.invert(plant.best_output(objective, res.best_parameters), "classical")
        if inv.ok:
            e_ip, e_op, e_abs, _ = plant.errors(inv)
            report.write_csv(workdir / "errors.csv", {"t": inv.t, "e_ip": e_ip,
                                                      "e_op": e_op, "e_abs": e_abs})
            report.plot_errors(inv.t, e_ip, e_op, e_abs, workdir / "error.png",
                               "inverse model, best output (classical inversion)")
            names += ["errors.csv", "error.png"]
    return names


def _write_history_csv(path: Path, history: list):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["iteration", "best_cost_m", "feasible_fraction", "seconds"])
        for h in history:
            w.writerow([h["iteration"], repr(h["best_cost"]), h["feasible_fraction"],
                        h["seconds"]])


def _run_invert(request, workdir, plant: Plant) -> dict:
    t = time.perf_counter()
    tol = request.get("tol")
    out = plant.invert_with_artifacts(
        request.get("output", plant.default_output), request.get("method", "classical"),
        request.get("approach"), simulate=bool(request.get("simulate")),
        csv_path=workdir / "inversion.csv", plot_path=workdir / "error.png",
        errors_path=workdir / "errors.csv",
        tol=None if tol is None else float(tol), grid_dt=float(request.get("grid_dt", 1e-3)))
    # artifacts by their names in the job's folder, never the server's paths
    out["artifacts"] = [Path(a).relative_to(workdir).as_posix() for a in out["artifacts"]]
    out["fidelity"] = plant.fidelity_note()
    out["drawing"] = drawing_of(plant)
    out.setdefault("seconds", time.perf_counter() - t)
    out["version"] = __version__
    return out


def _run_verify(request, workdir, plant: Plant) -> dict:
    """An ``invert`` job with the verification simulation, then its feedforward
    (inversion.csv) replayed in the independent engine (relocate.verify): the result has
    ``verify`` (the engine's summary: ``open_loop``, ``pid``, elements, step) and the
    figures the nightly runs compare, ``engine_open_loop_m`` and ``engine_pid_m`` (max
    e_abs in the engine) and ``engine_gap_m``, the larger of |engine open loop - the
    inverse model's max e| and |engine with PID - the project's simulation|: how far the
    prediction is from the independent model."""
    from .verify.feedforward import read_feedforward
    from .verify.report import verify_feedforward

    out = _run_invert({**request, "simulate": True}, workdir, plant)
    out["kind"] = "verify"
    if out["status"] != "ok":
        return out
    o = {"elements": 8, "step": 1e-4, "feedback": True, "bandwidth_hz": None,
         **(request.get("verify") or {})}
    spec = plant.spec
    ff = read_feedforward(workdir / "inversion.csv", spec)
    bw = o["bandwidth_hz"]
    v = verify_feedforward(spec, ff, elements=int(o["elements"]), step=float(o["step"]),
                           feedback=bool(o["feedback"]),
                           bandwidth_hz=None if bw is None else float(bw),
                           plot_path=workdir / "verify.png")
    v["feedforward"] = "inversion.csv"  # the job folder's name, not the server's path
    report.write_json(workdir / "verify.json", v)
    engine_open = v["open_loop"]["max_e_abs_m"]
    engine_pid = v["pid"]["max_e_abs_m"] if "pid" in v else None
    gaps = [abs(engine_open - out["max_e_inverse_m"])]
    if engine_pid is not None and out.get("max_e_abs_m") is not None:
        gaps.append(abs(engine_pid - out["max_e_abs_m"]))
    out.update(verify=v, engine_open_loop_m=engine_open, engine_pid_m=engine_pid,
               engine_gap_m=max(gaps))
    out["artifacts"] += ["verify.json", "verify.png"]
    return out
