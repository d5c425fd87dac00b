"""``relocate sensitivity SYSTEM``: the feedforward of an output computed on the nominal
model, replayed on the full model with varied parameters (payload, E, damping, a rigid
part's mass), with or without the joint PID (relocate.sensitivity)."""

from __future__ import annotations

from pathlib import Path

from ..defaults import PID_BANDWIDTH_HZ
from ._args import add_kinematics

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``sensitivity`` sub-parser to ``subparsers``."""
    p = subparsers.add_parser(
        "sensitivity", help="error of a nominal feedforward on varied models",
        description="Compute the inverse model of an output on the nominal model, then "
        "simulate the full model with each varied parameter value under its feedforward "
        "(all members in one batch). Parameters: payload (mass and inertia of the rigid "
        "part carrying the end-effector), E, damping, or BODY.PART (a rigid part's mass, "
        "body by name or index). Several --vary give every combination.")
    p.add_argument("system", metavar="SYSTEM",
                   help="a preset name or a .json/.yaml spec file (a tree's members run "
                   "in one batch, a machine with loops simulates them one by one)")
    p.add_argument("--output", action="append", default=None,
                   metavar="rigid|geometric|FILE.json",
                   help='rigid (Gamma = 0), geometric, or a JSON file {"gamma": [[...]]} '
                   "(e.g. the result.json of relocate optimize); default rigid; given "
                   "more than once, each output is run and plotted (the JSON then has "
                   "'results', one per output)")
    p.add_argument("--method", choices=("classical", "stable"), default="classical")
    p.add_argument("--vary", action="append", required=True, metavar="NAME=LO:HI:N",
                   help="factors of a parameter's nominal value, e.g. payload=0.7:1.3:7")
    p.add_argument("--modes", type=int, default=None, help="shape functions per elastic part")
    p.add_argument("--reduction", choices=("bare", "arm"), default=None)
    add_kinematics(p)
    p.add_argument("--no-feedback", action="store_true", help="feedforward only, no PID")
    p.add_argument("--bandwidth", type=float, default=None, metavar="HZ",
                   help=f"joint PID bandwidth (default {PID_BANDWIDTH_HZ:g} Hz)")
    p.add_argument("--json", type=Path, default=None, help="write the rows as JSON")
    p.add_argument("--plot", type=Path, default=None,
                   help="plot the error against the factor into this image file")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``relocate sensitivity``; returns the exit code (bad input raises ValueError,
    which relocate.cli prints as one line with exit code 2)."""
    from ..plant import make_plant
    from ..report import write_json
    from ..sensitivity import check_ranges, jsonable, plot_sensitivity, sensitivity
    from ..systems.variation import parse_range
    from .invert import output_choice

    ranges = {}
    for text in args.vary:
        name, values = parse_range(text)
        if name in ranges:
            raise ValueError(f"--vary {name} given twice")
        ranges[name] = values
    if args.bandwidth is not None and not args.bandwidth > 0:
        raise ValueError("--bandwidth must be positive")
    plant = make_plant(args.system, args.modes, args.reduction, args.kinematics)
    check_ranges(plant, ranges)
    outputs = [output_choice(c) for c in args.output or ["rigid"]]
    for output in outputs:  # every output checked before the first runs
        plant.check_inversion(output, args.method)
    results = []
    for output in outputs:
        result = sensitivity(plant, output, args.method, ranges=ranges,
                             feedback=not args.no_feedback, bandwidth_hz=args.bandwidth)
        _print(result)
        results.append(result)
    if args.json:
        write_json(args.json, jsonable(results[0]) if len(results) == 1 else
                   {"results": [jsonable(r) for r in results]})
    if args.plot:
        plot_sensitivity(results, args.plot)
    return 0 if all(r["max_e_abs_m"] is not None for res in results
                    for r in res["rows"]) else 1


def _print(result: dict) -> None:
    """The table of one output's sensitivity."""
    pid = "u_d + PID" if result["feedback"] else "u_d only"
    print(f"{result['system']} (modes {result['modes']}, {result['reduction']}), output "
          f"{result['output']}, {result['method']} inversion, {pid}; nominal model: max "
          f"e_abs {1e3 * result['nominal_max_e_abs_m']:.4g} mm")
    names = result["parameters"]
    print("  ".join(f"{n:>10}" for n in names) + "  max e_abs (mm)")
    for r in result["rows"]:
        e = "failed" if r["max_e_abs_m"] is None else f"{1e3 * r['max_e_abs_m']:.4g}"
        print("  ".join(f"{r['factors'][n]:>10.4g}" for n in names) + f"  {e:>14}")
    how = "in one batch" if result["batched"] else "one simulation each (loops)"
    print(f"{len(result['rows'])} members {how}, {result['seconds']:.1f} s")
