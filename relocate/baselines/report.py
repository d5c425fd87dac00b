"""The comparison as a table, a figure and a JSON summary (``relocate compare``, the
``compare`` job)."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .. import __version__
from ..report import to_jsonable

__all__ = ["format_table", "plot_comparison", "comparison_summary", "standing", "FLOOR_MM"]

#: the figure's floor (mm): errors below a nanometre (at rest) are drawn at it
FLOOR_MM = 1e-6


def _mm(x, digits: int = 4) -> str:
    return "-" if x is None else f"{1e3 * x:.{digits}g}"


def format_table(rows: list[dict]) -> str:
    """A plain-text table of the rows (relocate.baselines.compare.ROW_KEYS): max e_abs in
    the project's simulation with the PID and in the engine (open loop, PID) in mm, the
    feedforward's peak inputs, the time added to the motion, the pre- and post-actuation
    (s), the compute time (s) and the status; then the notes (messages, the relocation's
    swarm and inversion times, the OCP's grid and IPOPT's status)."""
    head = ("method", "sim+PID [mm]", "engine open [mm]", "engine PID [mm]", "peak inputs",
            "added [s]", "pre/post [s]", "compute [s]", "status")
    lines = []
    for r in rows:
        peak = "-" if r.get("peak_input") is None else ", ".join(f"{v:.3g}" for v in
                                                                 r["peak_input"])
        act = r.get("actuation_s")
        act = "-" if act is None else f"{max(0.0, -act[0]):.3g} / {max(0.0, act[1]):.3g}"
        lines.append((r["method"], _mm(r.get("max_e_abs_m")), _mm(r.get("engine_open_loop_m")),
                      _mm(r.get("engine_pid_m")), peak, f"{r.get('time_added_s', 0.0):.3g}",
                      act, f"{r['compute_seconds']:.1f}", r["status"]))
    widths = [max(len(h), *(len(x[i]) for x in lines)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [fmt.format(*head), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*x) for x in lines]
    notes = [f"{r['method']}: {r['label']}" + (f"; {r['message']}" if r.get("message") else "")
             for r in rows]
    for r in rows:
        if r["method"] == "relocation" and r.get("inversion_seconds") is not None:
            sw = r.get("swarm_seconds")
            notes.append("relocation: " + ("" if sw is None else f"swarm {sw:.1f} s, ")
                         + f"one inversion for a new motion {r['inversion_seconds']:.2f} s")
        if r.get("ocp"):
            o = r["ocp"]
            notes.append(f"ocp: {o['intervals']} intervals of {o['dt']:g} s, "
                         f"{o['transcription']}; {o['variables']} variables; IPOPT "
                         f"{o['return_status']} after {o['iterations']} iterations; "
                         f"dynamics residual {o['dynamics_residual']:.2g}")
        if r.get("shaper"):
            s = r["shaper"]
            notes.append(f"{r['method']}: {len(s['amplitudes'])} impulses over "
                         f"{s['times_s'][-1]:.4g} s")
    return "\n".join(out + [""] + notes)


def plot_comparison(runs, path, title: str | None = None):
    """e_abs(t) of every method in the project's simulation with the PID (solid) and, if
    it ran, in the engine open loop (dashed), on a log scale (mm, from FLOOR_MM)."""
    fig = Figure(figsize=(8.0, 4.8), layout="constrained")
    ax = fig.add_subplot()
    colors = ["k", "C0", "C1", "C2", "C3", "C4", "C5", "C6"]
    for i, run in enumerate(runs):
        c = colors[i % len(colors)]
        sim = run.simulation
        if sim is not None and sim.ok:
            ax.semilogy(sim.t, np.maximum(1e3 * sim.e_abs, FLOOR_MM), color=c, lw=1.1,
                        label=f"{run.method}, simulation + PID")
        ser = (run.engine or {}).get("open_loop")
        if ser is not None:
            ax.semilogy(ser["t"], np.maximum(1e3 * np.asarray(ser["e_abs"]), FLOOR_MM),
                        color=c, lw=0.9, ls="--", label=f"{run.method}, engine open loop")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(r"$e_{abs}$ [mm]")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(loc="best", fontsize=7, ncol=2)
    if title:
        ax.set_title(title)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=150)
    return path


def standing(rows: list[dict]) -> dict | None:
    """Where relocation stands against the OCP: its verified error as a multiple of the
    OCP's (engine open loop when it ran, else the project's simulation with the PID) and
    its time for a new motion (one inversion) as a fraction of the OCP's compute time."""
    by = {r["method"]: r for r in rows}
    rel, ocp = by.get("relocation"), by.get("ocp")
    if not rel or not ocp or rel["status"] != "ok" or ocp["status"] != "ok":
        return None
    key = "engine_open_loop_m" if rel.get("engine_open_loop_m") and \
        ocp.get("engine_open_loop_m") else "max_e_abs_m"
    return {"error": key, "error_ratio": rel[key] / ocp[key],
            "new_motion_seconds": rel["inversion_seconds"],
            "ocp_seconds": ocp["compute_seconds"],
            "time_fraction": rel["inversion_seconds"] / ocp["compute_seconds"]}


def comparison_summary(plant, runs, options) -> dict:
    """The JSON of a comparison: system, kinematics, horizon, options, the rows and the
    standing of relocation against the OCP."""
    rows = [r.row for r in runs]
    return to_jsonable({
        "kind": "compare", "system": plant.name, "kinematics": plant.spec.kinematics,
        "horizon_s": float(plant.trajectory.horizon),
        "methods": [r.method for r in runs], "rows": rows, "standing": standing(rows),
        "options": {"engine": options.engine, "engine_elements": options.engine_elements,
                    "engine_step": options.engine_step,
                    "shaper_modes": options.shaper_modes,
                    "relocation": options.relocation, "swarm": options.swarm,
                    "ocp": options.ocp.to_dict()},
        "version": __version__})
