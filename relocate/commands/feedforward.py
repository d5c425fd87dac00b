"""``relocate feedforward SYSTEM --output FILE --trajectory FILE --csv OUT``: the
feedforward of a chosen output along a new motion, on demand (no swarm): u_d, q_d and
qd_d at ``--rate``, the predicted end-effector error and the zero-dynamics verdict along
the motion. The columns and units are those of docs/service.md, "Feedforward export
columns"."""

from __future__ import annotations

import json
from pathlib import Path

from ._args import add_model

__all__ = ["register", "run"]


def register(sub) -> None:
    """Add the ``feedforward`` subcommand."""
    p = sub.add_parser("feedforward", help="the feedforward of an output along a new motion",
                       description=__doc__)
    p.add_argument("system", metavar="SYSTEM", help="a preset name or a .json/.yaml spec")
    p.add_argument("--output", required=True, metavar="rigid|geometric|exact|FILE.json",
                   help="the output: a name, or a JSON file with 'gamma' or 'weights' "
                   "(an optimize run's result.json)")
    p.add_argument("--trajectory", default=None, metavar="FILE",
                   help="a YAML/JSON trajectory of any kind (or a spec file with one); "
                   "default: the system's own")
    p.add_argument("--rate", type=float, default=1000.0,
                   help="samples per second of the exported grid (Hz, default 1000)")
    p.add_argument("--csv", type=Path, default=None, help="write the columns as CSV")
    p.add_argument("--json", type=Path, default=None,
                   help="write the JSON form (summary, units, data)")
    add_model(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Compute, write, print a summary; exit 1 when the inversion did not succeed."""
    from ..relocation.feedforward import feedforward
    from ..report import write_csv
    from ..systems import resolve
    from ..systems.motions import load_trajectory
    from .invert import output_choice

    spec = resolve(args.system, args.modes, args.reduction, kinematics=args.kinematics)
    trajectory = None if args.trajectory is None else load_trajectory(args.trajectory)
    ff = feedforward(spec, output_choice(args.output), trajectory, rate=args.rate)
    s = ff.summary
    zd = s["zero_dynamics"]
    print(f"{s['system']}, {s['output']}: {s['status']}"
          + (f" ({s['message']})" if s["message"] else "")
          + f"; zero dynamics along the motion {zd['verdict']} (largest Re {zd['margin']:.4g}"
          f" 1/s at t = {zd['worst_t']:.3g} s)")
    if not ff.ok:
        return 1
    print(f"{s['samples']} samples at {s['rate_hz']:g} Hz, predicted max e = "
          f"{s['max_e_inverse_m'] * 1e3:.4g} mm, peak u_d = "
          f"{json.dumps([round(v, 4) for v in s['peak_feedforward']])}, {s['engine']}, "
          f"{s['seconds']:.2f} s")
    if args.csv:
        write_csv(args.csv, ff.columns)
        print(f"written: {args.csv}")
    if args.json:
        ff.write_json(args.json)
        print(f"written: {args.json}")
    return 0
