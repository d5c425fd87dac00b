"""The whole verification of one feedforward: open loop and PID runs, the project's
prediction beside them, and the JSON / CSV / figure artifacts (``relocate verify``)."""

from __future__ import annotations

from ..report import write_csv, write_json
from .engine import DEFAULT_ELEMENTS, DEFAULT_STEP, import_exudyn
from .output import plot_verification
from .replay import default_gains, error_summary, predicted_errors, replay

__all__ = ["verify_feedforward"]


def verify_feedforward(spec, ff, *, elements: int = DEFAULT_ELEMENTS,
                       step: float = DEFAULT_STEP, feedback: bool = True,
                       bandwidth_hz=None, kp=None, kd=None, ki=None, predicted_from=None,
                       json_path=None, csv_path=None, plot_path=None) -> dict:
    """Replay a feedforward open loop and (optionally) with the PID, in the engine.

    Parameters
    ----------
    spec : ManipulatorSpec
    ff : Feedforward (relocate.verify.feedforward.read_feedforward)
    elements, step : ANCF elements per elastic part, time step (s)
    feedback : also run with the PID
    bandwidth_hz, kp, kd, ki : the PID (relocate.verify.replay.default_gains)
    predicted_from : optional second Feedforward with the project's simulation columns
    json_path, csv_path, plot_path : artifacts to write (None: not written)

    Returns
    -------
    dict: ``engine``, ``engine_version``, ``elements``, ``step``, ``system``,
    ``feedforward``, ``open_loop`` and ``pid`` (each ``max_e_abs_m``, ``max_e_ip_m``,
    ``max_e_op_m``, ``max_loop_residual_m``, ``status``, ``seconds``; ``pid`` also
    ``gains``), ``predicted`` (the project's own figure and its source, or None).
    """
    exu = import_exudyn()
    runs = {"open_loop": replay(spec, ff, gains=None, elements=elements, step=step)}
    gains = None
    if feedback:
        gains = default_gains(spec, ff.q[0], bandwidth_hz, kp, kd, ki)
        runs["pid"] = replay(spec, ff, gains=gains, elements=elements, step=step)
    label, pred = predicted_errors(ff, predicted_from, spec)
    summary = {"engine": "exudyn", "engine_version": exu.__version__, "elements": elements,
               "step": step, "system": spec.name, "feedforward": ff.path,
               "predicted": None if pred is None else {"source": label,
                                                       **error_summary(*pred)}}
    for key, r in runs.items():
        summary[key] = {k: v for k, v in r.items() if k not in ("series", "info")}
        summary[key]["integrator"] = r["info"].get("integrator")
    if json_path:
        write_json(json_path, summary)
    if csv_path:
        cols = {"t": ff.t, "x_d": ff.r_d[:, 0], "y_d": ff.r_d[:, 1]}
        n = min(r["series"]["t"].size for r in runs.values() if r["series"] is not None) \
            if all(r["series"] is not None for r in runs.values()) else 0
        if n:
            cols = {k: v[:n] for k, v in cols.items()}
            for key, r in runs.items():
                sfx = "ol" if key == "open_loop" else "pid"
                for c in ("x", "y", "e_ip", "e_op", "e_abs"):
                    cols[f"{c}_{sfx}"] = r["series"][c][:n]
            if pred is not None:
                for c, v in zip(("e_ip", "e_op", "e_abs"), pred, strict=True):
                    cols[f"{c}_project"] = v[:n]
            write_csv(csv_path, cols)
    if plot_path:
        curves = []
        if pred is not None:
            curves.append((label, ff.t, pred))
        for key, r in runs.items():
            if r["series"] is not None:
                s = r["series"]
                curves.append((f"exudyn, {'open loop' if key == 'open_loop' else 'PID'}",
                               s["t"], (s["e_ip"], s["e_op"], s["e_abs"])))
        plot_verification(curves, plot_path,
                          f"{spec.name}: {ff.path} in exudyn ({elements} elements, "
                          f"step {step:g} s)")
    return summary
