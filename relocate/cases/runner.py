"""Run a reference case (relocate.cases) on a plant: the output (the swarm's optimum for
``optimized`` cases), the inverse model, the verification simulation and the summary of
their numbers; the same code for every machine type (relocate.plant)."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from ..defaults import TABLE_KEYS
from ..plant import Plant, TreePlant, make_plant
from ..plant.base import INVERSE_DT
from ..relocation.swarm import ParallelConfig, SwarmOptions, particle_swarm
from ..trajectory import StraightLine
from . import CASES, cases_for, get_case

__all__ = ["CaseRun", "solve_case", "run_case", "run_cases", "scaled_path", "format_table",
           "format_value", "TABLE_KEYS"]


_DEFAULT_SYSTEM = {"tree": "serial", "loops": "parallel"}


@dataclass
class CaseRun:
    """A case's inverse model (relocate.plant.Inverse), verification simulation, summary
    (what run_case returns) and, for an ``optimized`` case, the swarm's result."""

    name: str
    inverse: object
    simulation: object
    summary: dict
    optimization: object = None


def scaled_path(trajectory, scale: float):
    """The trajectory along the first ``scale`` of its straight path (same start, timing
    and horizon); the inverse kinematics is solved again along the shorter path."""
    if scale == 1.0:
        return trajectory
    p = trajectory.path
    start = np.asarray(p.start, float)
    end = start + scale * (np.asarray(p.end, float) - start)
    return dataclasses.replace(trajectory, path=StraightLine(tuple(start), tuple(end), p.t0,
                                                             p.tf))


def _scaled(output: dict, scale: float) -> dict:
    """The output with its elastic part (Gamma or the weights) scaled by ``scale``."""
    if scale == 1.0:
        return output
    return {k: (np.asarray(v, float) * scale).tolist() if k in ("gamma", "weights") else v
            for k, v in output.items()}


def _optimize(plant: Plant, case, swarm: dict | None, callback):
    """The swarm of an ``optimized`` case: the best output and the swarm's result."""
    o = dict(case.swarm) | dict(swarm or {})
    chosen = dict(o)
    par = ParallelConfig(workers=int(o.pop("workers", 1) or 1),
                         backend=o.pop("backend", "loky") or "loky")
    objective, lower, upper, meta = plant.objective(case.parameters)
    res = particle_swarm(objective, lower, upper, SwarmOptions(**o), parallel=par,
                         callback=callback, meta=meta)
    info = {"best_cost_m": float(res.best_cost), "iterations_run": res.iterations_run,
            "seconds": res.seconds, "swarm": chosen,
            "history": [{k: h[k] for k in ("iteration", "best_cost", "feasible_fraction",
                                            "seconds")} for h in res.history]}
    return plant.best_output(objective, res.best_parameters), res, info


def solve_case(name: str, plant: Plant | None = None, *, simulate: bool = True,
               swarm: dict | None = None, output=None, callback=None, tol: float | None = None,
               grid_dt: float = INVERSE_DT, sim_rtol: float | None = None,
               bandwidth_hz: float | None = None, feedback: bool = True) -> CaseRun:
    """Run case ``name`` on ``plant`` (default: the preset of the case's machine type).

    Parameters
    ----------
    name : a registered case (relocate.cases.CASES)
    plant : relocate.plant.Plant of the case's machine type
    simulate : run the verification simulation
    swarm : options of an ``optimized`` case's swarm that override the case's own
        (particles, iterations, seed, workers, ...)
    output : an ``optimized`` case only: skip the swarm and use this output
    callback : the swarm's per-iteration callback (relocate.relocation.swarm.IterationInfo)
    tol, grid_dt : BVP tolerance and output grid of the inverse model
    sim_rtol, bandwidth_hz, feedback : the verification simulation (None: the plant's
        defaults)

    Returns
    -------
    CaseRun; its ``summary`` has TABLE_KEYS (``case``, ``verdict``, ``max_e_abs_m`` of the
    verification simulation, ``peak_input``, ``seconds`` of the whole case including the
    swarm), ``status``, ``message``, the plant's summary keys and ``output`` (the case's
    label), ``title``, ``paper``; an ``optimized`` case adds ``optimization`` and, for
    weights, ``weights``.
    """
    t_start = time.perf_counter()
    case = get_case(name)
    if plant is None:
        plant = make_plant(_DEFAULT_SYSTEM[case.machine])
    if plant.kind != case.machine:
        raise ValueError(f"case {name!r} is a case of a {case.machine} machine; system "
                         f"{plant.name!r} is a {plant.kind} machine (cases: "
                         f"{', '.join(cases_for(plant.kind))})")
    if case.path_scale != 1.0:
        plant = TreePlant(plant.spec, scaled_path(plant.trajectory, case.path_scale))
    opt, extra = None, {}
    if case.output == "optimized":
        if output is None:
            output, opt, extra["optimization"] = _optimize(plant, case, swarm, callback)
        if "weights" in output:
            extra["weights"] = list(output["weights"])
    else:
        output = plant.output(case.output)[0]
    if case.nearest:
        inv, extra["nearest"] = _nearest(plant, _scaled(output, case.scale), case, tol,
                                         grid_dt)
    else:
        inv = plant.invert(_scaled(output, case.scale), case.method, case.approach, tol=tol,
                           grid_dt=grid_dt)
    sim = None
    if simulate and inv.ok:
        sim = plant.simulate(inv, feedback=feedback, bandwidth_hz=bandwidth_hz, rtol=sim_rtol)
    summary = {"case": name, **plant.summary(inv, sim), "output": case.label or case.output,
               "title": case.title, "paper": case.paper, **extra}
    if case.nearest and extra["nearest"]["found"] is None:
        summary["message"] = ("no invertible output found along the searched families; "
                              f"the requested output: {summary['message']}")
    summary["seconds"] = time.perf_counter() - t_start
    return CaseRun(name, inv, sim, summary, opt)


def format_value(value) -> str:
    """Gamma or the weights on one line, 4 significant digits."""
    a = np.asarray(value, float)

    def row(r):
        return "[" + ", ".join(f"{v:.4g}" for v in r) + "]"

    return row(a) if a.ndim == 1 else "[" + ", ".join(row(r) for r in a) + "]"


def _nearest_note(n: dict) -> str:
    """One line on a nearest-invertible search: every family's find and its distance."""
    parts = []
    for f in n["families"].values():
        if not f["found"]:
            parts.append(f"{f['family']}: none found")
        elif f["family"] == "scale":
            parts.append(f"scale s = {f['scale']:.6g} (distance {f['distance']:.3g})")
        else:
            parts.append(f"{f['line'].split()[0]} moved by {100 * f['move']:+.6g} % "
                         f"(distance {f['distance']:.3g})")
    if n["found"] is None:
        return "nearest invertible output: none found; " + "; ".join(parts)
    if n["found"]["family"] is None:
        return "the requested output is invertible"
    return (f"nearest invertible output: {n['found']['family']} "
            f"{n['key']} = {format_value(n['found']['value'])}; " + "; ".join(parts))


def _nearest(plant: Plant, output, case, tol, grid_dt):
    """A ``nearest`` case's inverse: the nearest invertible output's (the requested
    output's when none was found) and the search's summary."""
    from ..plant.nearest import nearest_invertible

    res = nearest_invertible(plant, output, case.method, case.approach, tol=tol,
                             grid_dt=grid_dt)
    return (res.found if res.found is not None else res.requested), res.summary()


def run_case(name: str, system=None, modes: int | None = None,
             reduction: str | None = None, kinematics: str | None = None,
             **kwargs) -> dict:
    """The summary of case ``name`` (see solve_case) on ``system`` (a preset name, spec
    file, spec dict or ManipulatorSpec; default the case's preset) with the shape
    functions, the reduction and the deformation kinematics (``linear``, ``quadratic``)
    overridden if given."""
    case = get_case(name)
    plant = make_plant(_DEFAULT_SYSTEM[case.machine] if system is None else system, modes,
                       reduction, kinematics)
    return solve_case(name, plant, **kwargs).summary


def run_cases(plant: Plant, names=None, **kwargs) -> list[dict]:
    """Summaries of several cases (default every registered case of the plant's machine
    type) on one plant."""
    names = list(names or cases_for(plant.kind))
    for n in names:
        if n not in CASES:
            raise KeyError(f"unknown case {n!r}; cases: {', '.join(CASES)}")
    return [solve_case(n, plant, **kwargs).summary for n in names]


def format_table(rows: list[dict]) -> str:
    """A plain-text table of case summaries (one line per case, then the notes): verdict,
    max e_abs, peak inputs, the largest constraint residual (machines with loops),
    seconds and status."""
    with_c = any("max_constraint_residual" in r for r in rows)
    head = ("case", "verdict", "max e_abs [mm]", "peak input", *(("max |c| [m]",) if with_c
                                                                else ()), "seconds", "status")
    lines = []
    for r in rows:
        peak = ("-" if r.get("peak_input") is None
                else ", ".join(f"{v:.3g}" for v in r["peak_input"]))
        e = r.get("max_e_abs_m")
        cells = [r["case"], r["verdict"], "-" if e is None else f"{1e3 * e:.4g}", peak]
        if with_c:
            res = r.get("max_constraint_residual")
            cells.append("-" if res is None else f"{res:.2g}")
        lines.append((*cells, f"{r['seconds']:.1f}", r["status"]))
    widths = [max(len(h), *(len(x[i]) for x in lines)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [fmt.format(*head), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*x) for x in lines]
    notes = [f"{r['case']}: {r['message']}" for r in rows if r.get("message")]
    notes += [f"{r['case']}: weights {', '.join(f'{w:.4g}' for w in r['weights'])}"
              for r in rows if r.get("weights")]
    notes += [f"{r['case']}: {_nearest_note(r['nearest'])}" for r in rows
              if r.get("nearest")]
    return "\n".join(out + ([""] + notes if notes else []))
