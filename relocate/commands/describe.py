"""``relocate describe SYSTEM``: masses, modal data, natural frequencies at the start of
the test trajectory (joints locked and free) and the geometric Gamma of a manipulator."""

from __future__ import annotations

import json

from ..describe import describe
from ..systems import resolve
from ._args import positive_int

__all__ = ["register", "run", "format_description"]


def register(subparsers) -> None:
    """Add the ``describe`` sub-parser to ``subparsers``.

    Parameters
    ----------
    subparsers : the ``argparse`` sub-parsers action of the ``relocate`` parser
    """
    p = subparsers.add_parser(
        "describe", help="masses, modal data, natural frequencies and geometric Gamma",
        description="Describe a manipulator model: masses, shape functions (frequency, tip "
        "values Phi and Psi), natural frequencies at the start of the test trajectory with "
        "the joints locked and free, and the geometric Gamma of Eqs. (13)-(16).")
    p.add_argument("system", metavar="SYSTEM",
                   help="a preset name (e.g. serial, serial-1.27) or a .json/.yaml spec file")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("--modes", type=positive_int, default=None,
                   help="shape functions per elastic part (default: the spec's)")
    p.add_argument("--reduction", choices=("bare", "arm"), default=None,
                   help="bare: clamped-free modes of each bare elastic part (the paper's); "
                   "arm: eigenmodes of the whole arm (default: the spec's)")
    p.add_argument("--elements", type=positive_int, default=None,
                   help="finite elements per elastic part (default: the spec's)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``relocate describe``.

    Parameters
    ----------
    args : argparse.Namespace with ``system``, ``json``, ``modes``, ``reduction``,
        ``elements``

    Returns
    -------
    int, the exit code (0). A bad spec raises SpecError (a ValueError), an unknown preset
    KeyError, a missing file FileNotFoundError: relocate.cli.main prints them on stderr
    and exits with code 2.
    """
    spec = resolve(args.system, modes=args.modes, reduction=args.reduction,
                   elements=args.elements)
    result = describe(spec)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(format_description(result))
    return 0


def _vec(values, fmt="{:.4g}") -> str:
    return ", ".join(fmt.format(v) for v in values)


def format_description(d: dict) -> str:
    """The human-readable text of a describe() result.

    Parameters
    ----------
    d : the dict returned by relocate.describe.describe

    Returns
    -------
    str: masses, shape functions (frequency, tip values Phi and Psi), the start
    configuration, the locked and free natural frequencies and the geometric Gamma.
    """
    c = d["coordinates"]
    lines = [
        f"{d['name']}: {d['modes']} shape function(s) per elastic part ({d['reduction']} "
        f"reduction), {d['elements']} element(s) per elastic part; f = {c['f']} "
        f"(n_r = {c['n_r']}, n_e = {c['n_e']})",
        "",
        "Masses (kg): " + ", ".join(f"{k} {v:.4f}" for k, v in d["masses"].items())
        + f"; total {d['total_mass']:.4f}",
        "",
        "Shape functions:",
        f"  {'body':<12} {'mode':>4} {'f (Hz)':>10} {'Phi':>10} {'Psi':>10}  tip values at",
    ]
    for b in d["bodies"]:
        for m in b["modes"]:
            lines.append(f"  {b['name']:<12} {m['index']:>4} {m['frequency_hz']:>10.3f} "
                         f"{m['Phi_tip']:>10.4f} {m['Psi_tip']:>10.4f}  {b['tip_values_at']}")
    s = d["start_configuration"]
    lines += ["", "Start configuration: q_r = [" + _vec(s["q_r"], "{:.5f}") + "] rad, q_e = 0"
              f" ({s['source']})"]
    if "trajectory_start" in s:
        lines.append("  trajectory start (m): (" + _vec(s["trajectory_start"]) + "); model "
                     "end-effector there: (" + _vec(s["end_effector"]) + ")")
    lines += [
        "",
        "Natural frequencies (Hz) at the start configuration:",
        "  joints locked: " + _vec(d["frequencies_locked_hz"], "{:.3f}"),
        "  joints free:   " + _vec(d["frequencies_free_hz"], "{:.3f}"),
        "",
    ]
    if d["gamma_geometric"] is None:
        lines.append(f"Geometric Gamma: not defined ({d.get('gamma_geometric_note', '')})")
    else:
        lines.append("Geometric Gamma (Eqs. (13)-(16)):")
        for row in d["gamma_geometric"]:
            lines.append("  [" + " ".join(f"{v:9.3f}" for v in row) + " ]")
        lines.append(f"  det(H M^-1 B) at the start, over the collocated output's: "
                     f"{d['decoupling_ratio_geometric']:.3e} (0: no relative degree 2)")
    return "\n".join(lines)
