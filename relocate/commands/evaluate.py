"""``relocate evaluate SYSTEM --output FILE --motions held_out.yaml --json OUT``: the
error of an output on motions it was not chosen on: f = max e(t) per motion beside the
rigid output's, the zero dynamics along each, and the worst, the median and the number
of motions on which each output is non-minimum phase or diverges (docs/workspace.md)."""

from __future__ import annotations

from pathlib import Path

from ._args import add_model

__all__ = ["register", "run"]


def register(sub) -> None:
    """Add the ``evaluate`` subcommand."""
    p = sub.add_parser("evaluate", help="the error of an output on held-out motions",
                       description=__doc__)
    p.add_argument("system", metavar="SYSTEM", help="a preset name or a .json/.yaml spec")
    p.add_argument("--output", required=True, metavar="rigid|geometric|exact|FILE.json",
                   help="the output: a name, or a JSON file with 'gamma' or 'weights'")
    p.add_argument("--motions", required=True, type=Path, metavar="SET.yaml",
                   help="the held-out motions (motions: [...] or random: {...})")
    p.add_argument("--json", type=Path, default=None, help="write the result as JSON")
    p.add_argument("--plot", type=Path, default=None,
                   help="the figure: f per motion, the rigid output's beside it")
    add_model(p)
    p.set_defaults(func=run)


def _mm(x) -> str:
    return "-" if x is None else f"{x * 1e3:.4g} mm"


def run(args) -> int:
    """Evaluate, print a table and the summary, write the JSON and the figure."""
    from ..relocation.evaluate import evaluate_output, plot_evaluation
    from ..report import write_json
    from ..systems import resolve
    from ..systems.motions import load_motions, with_trajectory
    from .invert import output_choice

    spec = resolve(args.system, args.modes, args.reduction, kinematics=args.kinematics)
    motions = load_motions(args.motions)
    if spec.trajectory is None:
        spec = with_trajectory(spec, motions.trajectories()[0])
    out = evaluate_output(spec, output_choice(args.output), motions)
    print(f"{'motion':>6}  {'f':>11}  {'rigid f':>11}  {'Re max (1/s)':>12}  motion")
    for r in out["motions"]:
        f = _mm(r["f_m"]) if r["f_m"] is not None else r["reason"]
        g = _mm(r["rigid_f_m"]) if r["rigid_f_m"] is not None else r["rigid_reason"]
        m = max(x for x in (r["margin"], r["margin_along"]) if x is not None) \
            if r["margin"] is not None else float("nan")
        print(f"{r['motion']:>6}  {f:>11}  {g:>11}  {m:>12.4g}  {r['label']}")
    for name in ("output", "rigid"):
        s = out[f"{name}_summary"]
        print(f"{name}: worst {_mm(s['worst_m'])}, median {_mm(s['median_m'])}, "
              f"{s['ok']}/{out['count']} succeeded, non-minimum phase on "
              f"{s['non_minimum_phase']}, diverged on {s['diverged']}")
    if args.json:
        write_json(args.json, out)
        print(f"written: {args.json}")
    if args.plot:
        plot_evaluation(out, args.plot)
        print(f"written: {args.plot}")
    return 0
