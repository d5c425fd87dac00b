"""The ``compare`` job of relocate.tasks: a request's check and its run (every method's
feedforward CSV, the figure of all and the table's rows)."""

from __future__ import annotations

from pathlib import Path

from ..defaults import OCP_DT, OCP_RATE_WEIGHT

__all__ = ["validate", "run"]


def validate(request: dict, plant) -> None:
    """A ``compare`` request: its plant, the given relocated output's shape, and the
    optional dependencies its methods need (CasADi for ``ocp``, Exudyn for ``engine``)."""
    from .compare import import_collocation

    c = request.get("compare") or {}
    if c.get("relocation"):
        plant.output(c["relocation"])
    try:
        if "ocp" in (c.get("methods") or ["ocp"]):
            import_collocation()
        if c.get("engine"):
            from ..verify.engine import import_exudyn

            import_exudyn()
    except ImportError as exc:
        raise ValueError(f"kind 'compare': {exc}") from None


def run(request: dict, workdir: Path, progress, plant) -> dict:
    """A ``compare`` job (relocate.baselines.compare): every method's feedforward CSV
    (``<method>.csv``), ``compare.png`` (e_abs(t) of all) and the rows in the result
    (relocate.baselines.report.comparison_summary); progress counts the methods."""
    from .compare import METHODS, CompareOptions, run_comparison
    from .ocp import OCPOptions
    from .report import comparison_summary, plot_comparison

    c = request.get("compare") or {}
    o = request.get("options") or {}
    methods = tuple(c.get("methods") or METHODS)
    opts = CompareOptions(
        methods=methods, engine="exudyn" if c.get("engine") else None,
        shaper_modes=int(c.get("shaper_modes") or 2), relocation=c.get("relocation"),
        swarm={k: o[k] for k in ("particles", "iterations", "seed") if k in o} or None,
        ocp=OCPOptions(dt=float(c.get("ocp_dt") or OCP_DT),
                       rate_weight=float(c.get("ocp_rate_weight") or OCP_RATE_WEIGHT)))

    def step(method, row):
        if progress is not None:
            progress({"iteration": methods.index(method) + 1, "iterations": len(methods),
                      "best_cost": None, "feasible_fraction": None})

    runs = run_comparison(plant, opts, workdir, step)
    plot_comparison(runs, workdir / "compare.png", f"{plant.name}: e_abs of every method")
    out = comparison_summary(plant, runs, opts)
    out["artifacts"] = [r.row["csv"] for r in runs if r.row.get("csv")] + ["compare.png"]
    out["fidelity"] = plant.fidelity_note()
    return out
