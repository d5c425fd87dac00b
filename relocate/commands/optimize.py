"""``relocate optimize SYSTEM``: output relocation by particle swarm (paper Sec. 3.2).

Writes result.json, history.csv and figures (convergence.png, error.png,
eigenvalues.png) into ``--out``; resumes from ``--out/checkpoint.json`` when it exists.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ._args import add_kinematics

__all__ = ["register", "run", "robust_options", "around_bounds"]


def register(sub):
    """Add the ``optimize`` subcommand."""
    p = sub.add_parser("optimize", help="search the output Gamma by particle swarm",
                       description=__doc__)
    p.add_argument("system", help="preset name (serial, serial-1.27, ...) or a spec file")
    p.add_argument("--particles", type=int, default=100)
    p.add_argument("--iters", type=int, default=50, help="iterations (default 50)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--c1", type=float, default=None)
    p.add_argument("--c2", type=float, default=None)
    p.add_argument("--w", type=float, default=None)
    p.add_argument("--tol", type=float, default=None,
                   help="stop when the best f improves by less than tol (relative) in 10 "
                   "iterations")
    p.add_argument("--bounds", type=float, default=None,
                   help="relative bounds around the base (default: 0.2 = +/-20 %% around the "
                   "geometric Gamma; weights: [-1, 1])")
    p.add_argument("--around", default=None, metavar="FILE.json",
                   help="search around this output's Gamma (a JSON file with a 'gamma', "
                   "e.g. another run's result.json) instead of the geometric one: explicit "
                   "bounds +/- --bounds (default 0.1) of its entries")
    p.add_argument("--parameters", choices=("gamma", "weights"), default="gamma")
    p.add_argument("--modes", type=int, default=None, help="shape functions per elastic part")
    p.add_argument("--reduction", choices=("bare", "arm"), default=None)
    add_kinematics(p)
    p.add_argument("--workers", type=int, default=None,
                   help="joblib workers (default: 2 threads where the compiled engine "
                   "applies, else 1)")
    p.add_argument("--backend", choices=("loky", "threading", "sequential", "dask"),
                   default=None, help="joblib backend of --workers (default loky)")
    p.add_argument("--scheduler", default=None, help="dask.distributed scheduler address")
    p.add_argument("--robust", default=None, metavar="NAME=W[,NAME=W...]",
                   help="the robust criterion: score by the error of the nominal "
                   "feedforward on an ensemble of machines with NAME (payload, E, damping, "
                   "BODY.PART) within +/-W (relative), e.g. payload=0.2,E=0.05; joint PID")
    p.add_argument("--ensemble", type=int, default=None, metavar="K",
                   help="with --robust: members (default 2^n + 1: the corners and the "
                   "centre; another K: the centre and a seeded Latin hypercube)")
    p.add_argument("--aggregate", choices=("worst", "mean"), default=None,
                   help="with --robust: over the members (default worst)")
    p.add_argument("--margin", type=float, default=None, metavar="SIGMA",
                   help="with --robust: step 1 requires the zero dynamics' largest real "
                   "part <= -SIGMA (1/s; default 0)")
    p.add_argument("--motions", type=Path, default=None, metavar="SET.yaml",
                   help="the criterion over a set of motions (motions: [...] or random: "
                   "{count, box, duration, seed}; aggregate: worst | mean), "
                   "docs/workspace.md")
    p.add_argument("--out", type=Path, default=Path("out/optimize"),
                   help="output folder (default out/optimize)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def around_bounds(args) -> dict:
    """``--around FILE.json``: explicit bounds around the file's output: +/- ``--bounds``
    (default 0.1, relative) of the design entries of its Gamma (the geometric Gamma's
    non-zero entries); for the weights of a machine with loops, w +/- ``--bounds``
    (absolute) within the paper's [-1, 1]."""
    import numpy as np

    from ..plant import make_plant
    from .invert import output_choice

    frac = 0.1 if args.bounds is None else args.bounds
    if not 0 < frac < 10:
        raise ValueError("--bounds must be in (0, 10)")
    plant = make_plant(args.system, args.modes, args.reduction)
    choice = output_choice(args.around)
    if plant.kind == "loops":
        if not isinstance(choice, dict) or "weights" not in choice:
            raise ValueError("--around on a machine with loops needs a JSON file with "
                             "'weights' (e.g. a weights run's result.json)")
        w = np.asarray(choice["weights"], float)
        if w.shape != (plant.n_weights,) or not np.all(np.isfinite(w)):
            raise ValueError(f"--around: 'weights' must be {plant.n_weights} finite numbers")
        return {"lower": np.clip(w - frac, -1, 1).tolist(),
                "upper": np.clip(w + frac, -1, 1).tolist()}
    if args.parameters != "gamma":
        raise ValueError("--around applies to --parameters gamma")
    objective = plant.objective("gamma")[0]
    G = plant.gamma(output_choice(args.around))
    p = objective.parameterization.parameters(G)
    lo, hi = p * (1 - frac), p * (1 + frac)
    return {"lower": np.minimum(lo, hi).tolist(), "upper": np.maximum(lo, hi).tolist()}


def robust_options(args) -> dict | None:
    """The ``robust`` entry of the request from --robust, --ensemble, --aggregate and
    --margin, validated (relocate.jobs.models.RobustOptions); ValueError with one line."""
    from pydantic import ValidationError

    from ..jobs.models import RobustOptions

    if args.robust is None:
        if any(v is not None for v in (args.ensemble, args.aggregate, args.margin)):
            raise ValueError("--ensemble, --aggregate and --margin need --robust")
        return None
    ranges = {}
    for item in args.robust.split(","):
        name, eq, width = item.partition("=")
        try:
            ranges[name.strip()] = float(width)
        except ValueError:
            eq = ""
        if not eq or not name.strip():
            raise ValueError(f"--robust {args.robust!r}: write NAME=W[,NAME=W...], e.g. "
                             "payload=0.2,E=0.05")
    data = {"ranges": ranges, "ensemble": args.ensemble,
            "aggregate": args.aggregate or "worst", "margin": args.margin or 0.0,
            "seed": args.seed}
    try:
        return RobustOptions.model_validate(data).model_dump(mode="json")
    except ValidationError as exc:
        e = exc.errors()[0]
        where = ".".join(str(x) for x in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        raise ValueError(f"--robust: {where + ': ' if where else ''}{msg}") from None


def run(args) -> int:
    """Run the optimisation and print a summary; returns the exit code."""
    from tqdm import tqdm

    from ..systems import PRESETS, resolve
    from ..tasks import run_task, validate_request

    # a spec file is read here and goes into the request as data (run_task takes preset
    # names or inline specs only: the API must not open paths)
    system = (args.system if args.system in PRESETS
              else resolve(args.system).model_dump(mode="json"))
    request = {
        "kind": "optimize", "system": system, "modes": args.modes,
        "reduction": args.reduction, "kinematics": args.kinematics,
        "parameters": args.parameters,
        "bounds": (around_bounds(args) if args.around else
                   None if args.bounds is None else {"relative": args.bounds}),
        "options": {"particles": args.particles, "iterations": args.iters, "seed": args.seed,
                    "c1": args.c1, "c2": args.c2, "w": args.w, "tol": args.tol,
                    "workers": args.workers, "backend": args.backend,
                    "scheduler": args.scheduler},
    }
    if args.motions is not None:
        from ..systems.motions import load_motions

        request["motions"] = load_motions(args.motions).model_dump(mode="json")
        if isinstance(system, dict) and system.get("trajectory") is None:
            system["trajectory"] = load_motions(args.motions).trajectories()[0].model_dump(
                mode="json")
    robust = robust_options(args)
    if robust is not None:  # absent otherwise: the request (and its checkpoint) as before
        request["robust"] = robust
    plant = validate_request(request)  # built once: run_task takes it
    bar = None if args.quiet else tqdm(total=args.iters, unit="it", file=sys.stderr,
                                       desc="PSO")

    def progress(p):
        if bar is not None:
            bar.n = p["iteration"]
            bar.set_postfix(best_f=f"{p['best_cost'] * 1e3:.4g} mm",
                            feasible=f"{p['feasible_fraction']:.0%}")
            bar.refresh()

    try:  # no should_cancel: Ctrl-C is a KeyboardInterrupt (relocate.cli, exit 130)
        result = run_task(request, args.out, progress=progress, plant=plant)
    finally:
        if bar is not None:
            bar.close()
    print(f"best f = {result['best_cost'] * 1e3:.4f} mm ({result['verdict']}, largest Re of the "
          f"zero dynamics {result['margin']:.4g} 1/s) after {result['iterations_run']} "
          f"iterations, {result['seconds']:.1f} s")
    if "weights" in result:  # the parallel manipulator's Eq. (57)
        print(f"weights ({result['frame']} frame) =",
              json.dumps([round(x, 4) for x in result["weights"]]))
    else:
        print("Gamma =", json.dumps([[round(x, 4) for x in row] for row in result["gamma"]]))
    if "robust" in result:
        rb = result["robust"]
        print(f"robust ({rb['aggregate']} of {rb['ensemble']} members, margin "
              f"{rb['margin']:g} 1/s): aggregate {rb['aggregate_m'] * 1e3:.4f} mm, nominal "
              f"model {rb['nominal_m'] * 1e3:.4f} mm")
    if "motions" in result:
        ms = result["motions"]
        print(f"motions: {ms['count']}, worst f {ms['worst_m'] * 1e3:.4f} mm, mean "
              f"{ms['mean_m'] * 1e3:.4f} mm" if ms["worst_m"] is not None else
              f"motions: {ms['count']}, the best output fails on some: {ms['reasons']}")
    print(f"written: {args.out}/result.json, " + ", ".join(result.get("artifacts", [])))
    return 0
