"""``relocate fidelity SYSTEM``: the fidelity of the modal reduction, locked- and
free-joint natural frequencies of reduced models against the unreduced FE model."""

from __future__ import annotations

import json

from ..fidelity import fidelity_markdown, fidelity_summary, fidelity_table
from ._args import positive_int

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
    rows = fidelity_table(args.system, modes_list=tuple(args.modes),
                          reference_elements=tuple(args.reference_elements),
                          n_frequencies=args.frequencies)
    if args.json:
        print(json.dumps({"rows": rows, "summary": fidelity_summary(rows)}, indent=2))
    else:
        print(fidelity_markdown(rows))
    return 0
