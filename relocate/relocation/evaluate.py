"""Held-out evaluation: the criterion's f of one output on every motion of a set it was
not chosen on, beside the rigid output's (Gamma = 0, or w = 0), with the zero dynamics
along each motion (docs/workspace.md).

Per motion: step 1 at its start and end (Eq. (19)) and step 2's f = max_t e(t) (Eq. (20),
(21)) by the same single-motion criterion the swarm uses (relocate.relocation.workspace),
and for a tree the largest real part of the zero dynamics frozen at rest at ZD_NODES
configurations along the motion (relocate.relocation.feedforward.motion_zero_dynamics's
nodes).
"""

from __future__ import annotations

import numpy as np

from ..report import to_jsonable
from ..zero_dynamics import batch_margins
from .feedforward import ZD_NODES, _choice, plant_for
from .workspace import WorkspaceObjective

__all__ = ["evaluate_output", "plot_evaluation"]


def _motion_label(tr) -> str:
    if tr.kind in ("line", "joint"):
        return (f"{tr.kind} ({', '.join(f'{v:.3f}' for v in tr.start)}) -> "
                f"({', '.join(f'{v:.3f}' for v in tr.end)})")
    return tr.kind


def evaluate_output(spec, output, motions) -> dict:
    """f of ``output`` (a choice or a result JSON's dict) and of the rigid output on
    every motion of ``motions`` (a MotionSet or its dict): per motion ``f_m``,
    ``reason``, ``margin`` (start and end, 1/s), ``margin_along`` (tree: along the
    motion) and ``rigid_f_m``, ``rigid_reason``; and for both outputs ``worst_m``,
    ``median_m`` (over the motions where the inversion succeeded; None when one failed,
    the worst then being unbounded), ``non_minimum_phase`` (motions where step 1 or the
    zero dynamics along the motion fail) and ``diverged`` (motions where the
    integration did)."""
    plant = plant_for(spec)
    objective = plant.objective()[0]
    ws = WorkspaceObjective(plant.spec, motions, objective)
    desc = plant.output(_choice(output))[0]
    rigid = plant.output("rigid")[0]
    key = "weights" if ws.kind == "weights" else "gamma"
    X = np.stack([np.asarray(desc[key], float), np.asarray(rigid[key], float)])
    cost, reason, margin = ws.outputs(X)
    along = np.full((2, len(ws)), np.nan)
    if ws.kind == "gamma":
        for k, tr in enumerate(ws.trajectories):
            tz = np.linspace(tr.t0, tr.tf, ZD_NODES)
            along[:, k] = batch_margins(ws.system, X, tr(tz)[0])[0]
    rows = []
    for k, tr in enumerate(ws.motion_set.trajectories()):
        rows.append({"motion": k + 1, "label": _motion_label(tr),
                     "f_m": cost[0, k] if reason[0, k] == "ok" else None,
                     "reason": reason[0, k], "margin": margin[0, k],
                     "margin_along": along[0, k],
                     "rigid_f_m": cost[1, k] if reason[1, k] == "ok" else None,
                     "rigid_reason": reason[1, k]})
    out = {"system": plant.name, "output": desc, "count": len(ws), "motions": rows}
    for name, i in (("output", 0), ("rigid", 1)):
        ok = reason[i] == "ok"
        nmp = (reason[i] == "unstable_zero_dynamics") | (along[i] >= 0)
        div = np.isin(reason[i], ("diverged", "step_limit", "singular_decoupling"))
        out[name + "_summary"] = {
            "worst_m": float(cost[i].max()) if ok.all() else None,
            "median_m": float(np.median(cost[i])) if ok.all() else None,
            "worst_ok_m": float(cost[i][ok].max()) if ok.any() else None,
            "ok": int(ok.sum()), "non_minimum_phase": int(nmp.sum()),
            "diverged": int(div.sum())}
    return to_jsonable(out)


def plot_evaluation(result: dict, path, title: str = "") -> None:
    """f per motion of the output and of the rigid output beside it (mm, log scale);
    a motion where an output fails is marked at the top with its reason's letter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["motions"]
    k = np.arange(1, len(rows) + 1)
    fig, ax = plt.subplots(figsize=(max(6, 0.35 * len(rows) + 2), 3.6))
    for off, key, why, label in ((-0.18, "f_m", "reason", "output"),
                                 (0.18, "rigid_f_m", "rigid_reason", "rigid output")):
        f = np.array([np.nan if r[key] is None else 1e3 * r[key] for r in rows])
        bars = ax.bar(k + off, np.nan_to_num(f, nan=0.0), width=0.36, label=label)
        top = np.nanmax(f) if np.isfinite(f).any() else 1.0
        for x, r in zip(k, rows, strict=True):
            if r[key] is None:
                ax.text(x + off, top, r[why][0].upper(), ha="center", va="bottom",
                        color=bars.patches[0].get_facecolor())
    ax.set_yscale("log")
    ax.set_xlabel("motion")
    ax.set_ylabel("f = max e(t) (mm)")
    ax.set_xticks(k)
    ax.legend(loc="best")
    ax.set_title(title or f"{result['system']}: f per held-out motion "
                 "(U: unstable zero dynamics, D: diverged)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
