"""``relocate fidelity SYSTEM``: the fidelity of the modal reduction, locked- and
free-joint natural frequencies of reduced models against the unreduced FE model."""

from __future__ import annotations

import json

from ._args import add_kinematics, positive_int

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``fidelity`` sub-parser to ``subparsers``.

    Parameters
    ----------
    subparsers : the ``argparse`` sub-parsers action of the ``relocate`` parser
    """
    p = subparsers.add_parser(
        "fidelity", help="fidelity of the modal reduction against the unreduced FE model",
        description="Locked- and free-joint natural frequencies at the start of the test "
        "trajectory for 2, 3, 4 and 6 shape functions per elastic part and both reductions "
        "(bare, arm), against the unreduced finite-element model converged in the element "
        "count. Prints a Markdown table.")
    p.add_argument("system", metavar="SYSTEM", nargs="?", default="serial",
                   help="a preset name (default serial) or a .json/.yaml spec file")
    p.add_argument("--json", action="store_true", help="print JSON rows and a summary")
    p.add_argument("--modes", type=positive_int, nargs="+", default=[2, 3, 4, 6],
                   help="shape functions per elastic part to compare (default 2 3 4 6)")
    p.add_argument("--reference-elements", type=positive_int, nargs="+",
                   default=[16, 32, 64],
                   help="element counts of the unreduced model, ascending; the last is the "
                   "reference (default 16 32 64)")
    p.add_argument("--frequencies", type=positive_int, default=4,
                   help="number of lowest locked and free frequencies compared (default 4)")
    p.add_argument("--engine", choices=("exudyn",), default=None,
                   help="also compare bare x 2, arm x MODES and the unreduced model with an "
                   "independent, geometrically exact engine: frequencies up to --f-max and "
                   "the open-loop response to the --feedforward inputs (relocate.verify)")
    p.add_argument("--feedforward", nargs="+", default=[], metavar="LABEL=FILE.csv",
                   help="with --engine: CSVs of `relocate invert --csv` whose inputs drive "
                   "both models")
    p.add_argument("--engine-elements", type=positive_int, default=8,
                   help="with --engine: ANCF elements per elastic part (default 8)")
    p.add_argument("--step", type=float, default=1e-4,
                   help="with --engine: its time step (s, default 1e-4)")
    p.add_argument("--f-max", type=float, default=100.0,
                   help="with --engine: compare frequencies up to this (Hz, default 100)")
    add_kinematics(p, multiple=True)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``relocate fidelity``: print the table of relocate.fidelity.fidelity_table.

    Parameters
    ----------
    args : argparse.Namespace with ``system``, ``json``, ``modes``,
        ``reference_elements``, ``frequencies``

    Returns
    -------
    int, the exit code (0); errors go through relocate.cli.main (exit code 2).
    """
    from ..fidelity import fidelity_markdown, fidelity_summary, fidelity_table
    from ..systems import resolve

    engine = None
    with_engine = bool(getattr(args, "engine", None))
    rows = None
    if not (with_engine and resolve(args.system).loops):  # today's table: trees only
        rows = fidelity_table(args.system, modes_list=tuple(args.modes),
                              reference_elements=tuple(args.reference_elements),
                              n_frequencies=args.frequencies)
    if with_engine:
        from ..report import to_jsonable
        from ..verify.fidelity import engine_fidelity_markdown, run_engine_fidelity

        kin = getattr(args, "kinematics", None) or [resolve(args.system).kinematics]
        engine = run_engine_fidelity(args.system, args.feedforward, args.modes,
                                     args.engine_elements, args.step, args.f_max,
                                     kinematics=kin)
    if args.json:
        out = {} if rows is None else {"rows": rows, "summary": fidelity_summary(rows)}
        if engine is not None:
            out["engine"] = to_jsonable(engine)
        print(json.dumps(out, indent=2))
    else:
        if rows is not None:
            print(fidelity_markdown(rows) + ("\n" if engine is not None else ""))
        if engine is not None:
            print(engine_fidelity_markdown(engine))
    return 0
