"""``relocate describe SYSTEM``: masses, modal data, natural frequencies at the start of
the test trajectory (joints locked and free) and the geometric Gamma of a manipulator."""

from __future__ import annotations

import json
from pathlib import Path

from ._args import add_kinematics, positive_int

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
    add_kinematics(p)
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                   help="draw the desired end-effector path and the machine at the start "
                   "and the end of its motion (and, under gravity, deflected at rest) into "
                   "this image file")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``relocate describe``.

    Parameters
    ----------
    args : argparse.Namespace with ``system``, ``json``, ``modes``, ``reduction``,
        ``elements``, ``kinematics``, ``plot``

    Returns
    -------
    int, the exit code (0). A bad spec raises SpecError (a ValueError), an unknown preset
    KeyError, a missing file FileNotFoundError: relocate.cli.main prints them on stderr
    and exits with code 2.
    """
    from ..describe import describe
    from ..systems import resolve

    spec = resolve(args.system, modes=args.modes, reduction=args.reduction,
                   elements=args.elements, kinematics=getattr(args, "kinematics", None))
    result = describe(spec)
    if args.plot is not None:
        _plot(spec, args.plot)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(format_description(result))
    return 0


def _plot(spec, path) -> None:
    """``--plot``: the path and the machine (relocate.describe.drawing)."""
    import numpy as np

    from ..describe import drawing
    from ..inversion.equilibrium import has_gravity, rest_state
    from ..kinematics import KinematicTrajectory

    if spec.trajectory is None:
        raise ValueError("--plot draws the trajectory: the spec has none")
    system = spec.build()
    traj = KinematicTrajectory.from_spec(spec, system)
    rest = None
    if not spec.loops and has_gravity(system):
        rest = rest_state(system, np.zeros((system.n_r, system.n_e)), traj.rest("start"))[0]
    plot_drawing(drawing(system, traj, rest=rest), path,
                 f"{spec.name}: task {spec.task}, trajectory {spec.trajectory.kind}")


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
    if "loops" in d:
        lines += ["Loops (cut joints): " + "; ".join(
            f"{lp['name']}: {lp['body_a']} at {lp['x_a']:g} m = {lp['body_b']} at "
            f"{lp['x_b']:g} m" for lp in d["loops"]) + f"; frequencies {d['frequencies_note']}",
            f"Weights of the output: {d['weights']['n']} (frame {d['weights']['frame']}), "
            "|J_e| columns " + _vec(d["weights"]["phi"]) + " m", ""]
    if "trajectory" in d:
        tr = d["trajectory"]
        lines += [f"Task {d['task']}, trajectory {tr['kind']} from t0 = {tr['t0']:g} s to "
                  f"tf = {tr['tf']:g} s (horizon {tr['horizon']:g} s); {tr['checked']}:",
                  "  q_r at the start [" + _vec(tr["q_r_start"], "{:.5f}") + "], at the end ["
                  + _vec(tr["q_r_end"], "{:.5f}") + "]", ""]
    if "gravity" in d:
        g = d["gravity"]
        lines += [f"Gravity ({_vec(g['vector'])}) m/s^2: at rest at the start (Gamma = 0) the "
                  f"end-effector deflects {1e3 * g['static_deflection_m']:.4g} mm, held by "
                  "u = [" + _vec(g["holding_input"]) + "]", ""]
    if d["gamma_geometric"] is None:
        lines.append(f"Geometric Gamma: not defined ({d.get('gamma_geometric_note', '')})")
    else:
        lines.append("Geometric Gamma (Eqs. (13)-(16)):" if d.get("task", "end_effector")
                     != "pose" else "Geometric Gamma of the pose (at the start):")
        for row in d["gamma_geometric"]:
            lines.append("  [" + " ".join(f"{v:9.3f}" for v in row) + " ]")
        if d.get("decoupling_ratio_geometric") is not None:
            lines.append(f"  det(H M^-1 B) at the start, over the collocated output's: "
                         f"{d['decoupling_ratio_geometric']:.3e} (0: no relative degree 2)")
        mp = d.get("minimum_phase_scale")
        if mp is not None:
            lines.append("  s x geometric is minimum phase at the start and end for every s "
                         "<= 1" if mp["scale"] is None else
                         f"  s x geometric turns non-minimum phase at s = {mp['scale']:.4f} "
                         f"(largest Re {mp['margins'][0]:.3g} to {mp['margins'][1]:.3g} 1/s "
                         "across it)")
    return "\n".join(lines)


def plot_drawing(d: dict, path, title: str = ""):
    """The desired path and the machine at its start and end (drawing) in one figure,
    equal scales (matplotlib's object API, no pyplot state); returns the Path."""
    from pathlib import Path

    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 5.6), layout="constrained")
    ax = fig.subplots()
    ax.plot(d["path"]["x"], d["path"]["y"], "-", lw=2.0, color="C0",
            label="desired end-effector path")
    styles = (("start", "-", "C1", "machine at the start"),
              ("end", "--", "C2", "machine at the end"),
              ("rest", ":", "C3", "at rest under gravity, deflected (start)"))
    for key, ls, color, label in styles:
        for i, body in enumerate(d.get(key) or []):
            ax.plot(body["x"], body["y"], ls, lw=2.5 if key != "rest" else 1.5,
                    color=color, marker="o" if key != "rest" else None, ms=4,
                    markevery=[0], label=label if i == 0 else None)
    ax.plot(d["path"]["x"][:1], d["path"]["y"][:1], "s", color="C0", ms=6)
    ax.plot(d["path"]["x"][-1:], d["path"]["y"][-1:], "D", color="C0", ms=6)
    ax.plot([0.0], [0.0], "k+", ms=10)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8, loc="best")
    if title:
        ax.set_title(title, fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path
