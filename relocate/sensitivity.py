"""How fragile a feedforward is: the inverse model of an output is computed on the
nominal model, and the full model with each varied parameter value (a varied spec,
relocate.systems.variation) is simulated under it, with or without the joint PID. All
members run in one batch (relocate.simulation.ensemble.simulate_rows).

    >>> from relocate.plant import make_plant
    >>> from relocate.sensitivity import sensitivity
    >>> plant = make_plant("serial", modes=3, reduction="arm")
    >>> out = sensitivity(plant, "rigid", ranges={"payload": [0.8, 1.0, 1.2]})
    >>> [round(1e3 * r["max_e_abs_m"], 1) for r in out["rows"]]   # mm, joint PID 5 Hz
    [124.9, 128.2, 130.8]
"""

from __future__ import annotations

import time

import numpy as np

from .plant import Plant
from .report import _save, to_jsonable
from .simulation.ensemble import EnsembleResult, Feedforwards, simulate_rows
from .simulation.tree import PID_BANDWIDTH_HZ
from .systems.variation import check_name, factor_grid, vary_many

__all__ = ["sensitivity", "member_systems", "plot_sensitivity", "check_ranges", "jsonable"]


def check_ranges(plant: Plant, ranges: dict) -> dict:
    """The ranges (name -> factors) validated against the plant's spec: known names, at
    least one finite factor >= 0 each (and every varied spec valid). ValueError
    otherwise; returns name -> float array."""
    if not ranges:
        raise ValueError("give at least one parameter to vary (--vary NAME=LO:HI:N)")
    out = {}
    for name, values in ranges.items():
        check_name(plant.spec, name)
        v = np.atleast_1d(np.asarray(values, float))
        if v.size == 0 or not np.all(np.isfinite(v)) or np.any(v < 0):
            raise ValueError(f"parameter {name!r}: factors must be finite and >= 0")
        out[name] = v
    for combo in factor_grid(out):
        vary_many(plant.spec, combo)  # a factor the spec refuses (E = 0) fails here
    return out


def member_systems(plant: Plant, combos: list[dict]):
    """The built models of the varied specs ``combos`` (name -> factor each)."""
    return [vary_many(plant.spec, c).build() for c in combos]


def sensitivity(plant: Plant, output="rigid", method: str = "classical", *, ranges: dict,
                feedback: bool = True, bandwidth_hz: float | None = None,
                record: bool = False) -> dict:
    """The end-effector error of the nominal feedforward of ``output`` (by ``method``)
    on every combination of the factors ``ranges`` (name -> factors), simulated with
    (``feedback``) or without the joint PID at ``bandwidth_hz`` (default 5 Hz).

    Returns a dict: ``system``, ``output``, ``method``, ``feedback``, ``bandwidth_hz``,
    ``parameters`` (the names), ``nominal_max_e_abs_m`` (the unvaried model in the same
    batch), ``rows`` (per combination: ``factor`` (the first parameter's), ``factors``,
    ``max_e_abs_m`` (None where the simulation failed), ``status``), ``seconds``; with
    ``record`` also ``t`` and per row ``e_abs`` (arrays, not JSON). ValueError for an
    unknown parameter, a bad range or a failed nominal inversion. A tree's members run in
    one batch (relocate.simulation.ensemble; ``batched`` true); a machine with loops
    simulates them one by one with its car PID (no ``bandwidth_hz``)."""
    t_start = time.perf_counter()
    ranges = check_ranges(plant, ranges)
    if plant.kind != "tree" and bandwidth_hz is not None:
        raise ValueError("the car PID of a machine with loops has fixed gains "
                         "(relocate.simulation.loops.CarPID); no bandwidth applies")
    plant.check_inversion(output, method)
    inverse = plant.invert(output, method)
    if not inverse.ok:
        raise ValueError(f"the nominal {method} inversion of {inverse.label!r} failed "
                         f"({inverse.status}): {inverse.message}")
    combos = factor_grid(ranges)
    if plant.kind == "tree":
        bw = PID_BANDWIDTH_HZ if bandwidth_hz is None else float(bandwidth_hz)
        if not bw > 0:
            raise ValueError("the PID bandwidth must be positive")
        systems = [plant.system, *member_systems(plant, combos)]
        res = simulate_rows(systems, Feedforwards.of([inverse]), np.arange(len(systems)),
                            np.zeros(len(systems), int), plant.trajectory,
                            feedback=feedback, bandwidth_hz=bw, record=record)
    else:
        bw = None
        res = _loop_members(plant, inverse, combos, feedback, record)
    first = next(iter(ranges))
    rows = []
    for i, combo in enumerate(combos, start=1):
        e = res.max_e_abs[i]
        rows.append({"factor": combo[first], "factors": combo,
                     "max_e_abs_m": float(e) if np.isfinite(e) else None,
                     "status": res.status[i]})
        if record:
            rows[-1]["e_abs"] = res.e_abs[i]
    out = {"system": plant.name, "modes": plant.spec.modes,
           "reduction": plant.spec.reduction, "output": inverse.label,
           "Gamma": inverse.output.get("gamma"), "method": method, "feedback": bool(feedback),
           "bandwidth_hz": bw if feedback else None, "parameters": list(ranges),
           "nominal_max_e_abs_m": float(res.max_e_abs[0]), "rows": rows,
           "batched": plant.kind == "tree",
           "seconds": time.perf_counter() - t_start}
    if record:
        out["t"] = res.t
        out["nominal_e_abs"] = res.e_abs[0]
    return out


def _loop_members(plant: Plant, inverse, combos, feedback: bool, record: bool):
    """The members of a machine with loops, one verification simulation each
    (relocate.simulation.loops, the car PID): the batched ensemble covers trees only.
    The nominal model first, as in the batch."""
    t = np.asarray(inverse.t, float)
    sims = [plant.simulate(inverse, feedback=feedback)]
    for combo in combos:
        varied = type(plant)(vary_many(plant.spec, combo), frame=plant.frame)
        sims.append(varied.simulate(inverse, feedback=feedback))
    e = np.array([s.max_e_abs if s.ok else np.nan for s in sims])
    status = np.array(["ok" if s.ok else "diverged" for s in sims])
    e_abs = np.stack([s.e_abs for s in sims]) if record else None
    return EnsembleResult(t, e, status, e_abs, 0)


def plot_sensitivity(results, path, title: str | None = None):
    """Error (mm) against the first parameter's factor, one line per output (``results``
    one result of ``sensitivity`` or a list) and per combination of the other
    parameters, each output's nominal-model error as a dotted line. Returns the path."""
    from matplotlib.figure import Figure

    results = [results] if isinstance(results, dict) else list(results)
    fig = Figure(figsize=(6.5, 4.0), layout="constrained")
    ax = fig.add_subplot()
    for result in results:
        names = result["parameters"]
        lines: dict = {}
        for r in result["rows"]:
            lines.setdefault(tuple((n, r["factors"][n]) for n in names[1:]), []).append(r)
        for key, rows in lines.items():
            x = [r["factor"] for r in rows]
            y = [np.nan if r["max_e_abs_m"] is None else 1e3 * r["max_e_abs_m"] for r in rows]
            label = ", ".join([str(result["output"])] + [f"{n} x{v:g}" for n, v in key])
            (ln,) = ax.plot(x, y, "o-", label=label)
        ax.axhline(1e3 * result["nominal_max_e_abs_m"], ls=":", c=ln.get_color())
    first = results[0]
    ax.set_xlabel(f"{first['parameters'][0]} factor")
    ax.set_ylabel("max |e| (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(title or f"{first['system']}, nominal feedforward, "
                 f"{'u_d + PID' if first['feedback'] else 'u_d only'}")
    return _save(fig, path)


def jsonable(result: dict) -> dict:
    """The result without its time series (for JSON)."""
    out = {k: v for k, v in result.items() if k not in ("t", "nominal_e_abs")}
    out["rows"] = [{k: v for k, v in r.items() if k != "e_abs"} for r in result["rows"]]
    return to_jsonable(out)

