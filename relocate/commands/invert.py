"""``relocate invert SYSTEM``: the inverse model (u_d, q_d) of a linearly combined output
along the spec's test trajectory, by classical or stable inversion (paper Sec. 2.2), with
an optional verification simulation (feedforward + joint PID, paper Sec. 4)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ..cases import inversion_columns
from ..inversion.classical import classical_inversion
from ..inversion.normal_form import check_gamma
from ..inversion.stable import STABLE_TOL, stable_inversion
from ..kinematics import KinematicTrajectory
from ..outputs import geometric_gamma, read_output_file
from ..report import plot_errors, write_csv, write_json
from ..simulation import path_errors
from ..simulation.tree import PID_BANDWIDTH_HZ, simulate
from ..systems import resolve
from ..zero_dynamics import analyze
from ._args import positive_int

__all__ = ["register", "run", "load_gamma"]

#: exit code for a computation that ran but failed (diverged, solver gave up)
EXIT_FAILED = 1
#: exit code for bad input (argparse uses it too)
EXIT_BAD_INPUT = 2


def register(subparsers) -> None:
    """Add the ``invert`` sub-parser to ``subparsers``."""
    p = subparsers.add_parser(
        "invert", help="inverse model (feedforward u_d, q_d) of an output",
        description="Inverse model of the output y = q_r + Gamma q_e along the spec's test "
        "trajectory: classical inversion (forward integration of the internal dynamics, Eq. "
        "(9)) or stable inversion (two-point BVP with pre- and post-actuation). Prints a "
        "summary; --simulate adds the verification simulation on the full model.")
    p.add_argument("system", metavar="SYSTEM",
                   help="a preset name (e.g. serial, serial-1.27) or a .json/.yaml spec file")
    p.add_argument("--output", required=True, metavar="rigid|exact|geometric|FILE.json",
                   help="rigid: Gamma = 0 (collocated); geometric: Eq. (13)-(16); or a JSON "
                   'file {"gamma": [[...], [...]]}. Parallel manipulator: rigid (w = 0 in '
                   "Eq. (57)), exact (w = 1), geometric (Eq. (34) with the geometric Gamma) "
                   'or a JSON file {"weights": [...]} or {"gamma": [[...], [...]]}')
    p.add_argument("--method", choices=("classical", "stable"), required=True,
                   help="classical (forward integration of Eq. (9) from rest) or stable "
                   "(two-point BVP with pre- and post-actuation)")
    p.add_argument("--approach", choices=("servo", "transform"), default=None,
                   help="parallel manipulator only: servo-constraints with projections (Sec. "
                   "6; default for rigid, exact and weights) or coordinate transformation "
                   "on the minimal form (Sec. 5; default for geometric and gamma)")
    p.add_argument("--modes", type=positive_int, default=None,
                   help="shape functions per elastic part (default: the spec's)")
    p.add_argument("--reduction", choices=("bare", "arm"), default=None,
                   help="bare: clamped-free modes of each elastic part; arm: eigenmodes of "
                   "the whole arm (default: the spec's)")
    p.add_argument("--tol", type=float, default=STABLE_TOL,
                   help=f"BVP tolerance of the stable inversion (default {STABLE_TOL:g})")
    p.add_argument("--dt", type=float, default=1e-3,
                   help="output grid of the inverse model (s, default 0.001)")
    p.add_argument("--simulate", action="store_true",
                   help="run the verification simulation (full model, u_d + joint PID)")
    p.add_argument("--no-feedback", action="store_true",
                   help="with --simulate: feedforward only, no PID")
    p.add_argument("--bandwidth", type=float, default=PID_BANDWIDTH_HZ,
                   help=f"PID bandwidth in Hz (default {PID_BANDWIDTH_HZ:g})")
    p.add_argument("--csv", type=Path, default=None, help="write the time series as CSV")
    p.add_argument("--json", type=Path, default=None, help="write the summary as JSON")
    p.add_argument("--plot", type=Path, default=None,
                   help="plot e_ip, e_op, e_abs over time (mm) into this image file")
    p.set_defaults(func=run)


def load_gamma(choice: str, system) -> tuple[np.ndarray, str]:
    """Gamma for ``--output``: ``rigid``, ``geometric`` or a JSON file with a ``gamma``
    entry; ValueError (wrong shape, unreadable file) with a one-line message."""
    if choice == "rigid":
        return np.zeros((system.n_r, system.n_e)), "rigid (Gamma = 0)"
    if choice == "geometric":
        return geometric_gamma(system), "geometric (Eq. (13)-(16))"
    path = Path(choice)
    if path.suffix != ".json":
        raise ValueError(f"--output must be rigid, geometric or a .json file, not {choice!r}")
    data = read_output_file(path)
    if not isinstance(data, dict) or "gamma" not in data:
        raise ValueError(f'{choice}: expected an object {{"gamma": [[...], [...]]}}')
    try:
        G = np.array(data["gamma"], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{choice}: gamma must be a matrix of numbers") from None
    return check_gamma(system, G), f"{choice}"


def _fmt_mm(x) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{1e3 * x:.4g} mm"


def run(args) -> int:
    """Run ``relocate invert``; returns the exit code (0 ok, 1 the computation failed, 2
    bad input: Gamma of the wrong shape, singular decoupling, trajectory outside the
    workspace; relocate.cli.main prints ValueError/KeyError/FileNotFoundError raised here
    as a one-line error with exit code 2)."""
    spec = resolve(args.system, modes=args.modes, reduction=args.reduction)
    if spec.loops:  # the parallel manipulator (relocate.parallel_cases)
        return _run_parallel(args, spec)
    if args.approach is not None:
        raise ValueError("--approach applies to systems with a kinematic loop (parallel)")
    system = spec.build()
    trajectory = KinematicTrajectory.from_spec(spec, system)
    G, label = load_gamma(args.output, system)
    if args.dt <= 0 or args.tol <= 0:
        raise ValueError("--dt and --tol must be positive")
    T = trajectory.horizon
    t_eval = np.linspace(0.0, T, int(round(T / args.dt)) + 1)
    trajectory(t_eval)  # WorkspaceError (ValueError) before any work
    zd = analyze(system, G, [trajectory.rest("start"), trajectory.rest("end")])
    if args.method == "stable":
        inv = stable_inversion(system, G, trajectory, tol=args.tol, t_eval=t_eval)
    else:
        inv = classical_inversion(system, G, trajectory, t_eval=t_eval)
    summary = {
        "system": spec.name, "modes": spec.modes, "reduction": spec.reduction,
        "output": label, "Gamma": G, "method": args.method, "verdict": zd.verdict,
        "margin": zd.margin, "eigenvalues": zd.eigenvalues, "status": inv.status,
        "message": inv.message, "inversion": inv.info,
    }
    print(f"{spec.name} (modes {spec.modes}, {spec.reduction}), output {label}, "
          f"{args.method} inversion")
    print(f"zero dynamics: {zd.verdict} (largest Re = {zd.margin:.4g} 1/s)")
    if not inv.ok:
        if args.json:
            write_json(args.json, summary)
        print(f"relocate: error: {args.method} inversion {inv.status}: {inv.message}",
              file=sys.stderr)
        return EXIT_BAD_INPUT if inv.status == "singular_decoupling" else EXIT_FAILED
    e_inv = inv.end_effector_error(system, trajectory)
    peak = np.abs(inv.u).max(axis=0)
    summary.update(max_e_inverse_m=float(e_inv.max()), peak_input=peak)
    print(f"inverse model: max e (Eq. 20) = {_fmt_mm(e_inv.max())}, peak u_d = "
          + ", ".join(f"T{i + 1} {v:.4g} N m" for i, v in enumerate(peak)))
    info = inv.info
    if args.method == "stable":
        print(f"BVP: residual {info['residual']:.2g} (tol {info['tol']:g}), "
              f"{info['mesh_nodes']} mesh nodes, {info['continuation_steps']} continuation "
              f"steps, {info['seconds']:.2f} s")
    else:
        print(f"integration: {info.get('integrator')} rtol {info.get('rtol'):g}, "
              f"{info.get('nfev')} evaluations")
    sim = None
    if args.simulate:
        sim = simulate(system, inv, trajectory, feedback=not args.no_feedback,
                       bandwidth_hz=args.bandwidth)
        summary["simulation"] = sim.summary()
        if not sim.ok:
            if args.json:
                write_json(args.json, summary)
            print(f"relocate: error: simulation failed: {sim.message}", file=sys.stderr)
            return EXIT_FAILED
        print(f"simulation ({'u_d + PID' if sim.feedback else 'u_d only'}): max e_abs "
              f"{_fmt_mm(sim.max_e_abs)}, e_ip {_fmt_mm(np.abs(sim.e_ip).max())}, e_op "
              f"{_fmt_mm(np.abs(sim.e_op).max())}, peak torques "
              + ", ".join(f"T{i + 1} {v:.4g} N m" for i, v in
                          enumerate(np.abs(sim.u).max(axis=0)))
              + f", feedback share {np.max(sim.feedback_share):.2g}")
    if args.csv:
        write_csv(args.csv, inversion_columns(system, inv, trajectory, sim))
    if args.json:
        write_json(args.json, summary)
    if args.plot:
        if sim is not None:
            e = (sim.e_ip, sim.e_op, sim.e_abs)
            title = f"{spec.name}, {label}, {args.method}: verification simulation"
        else:
            e = path_errors(trajectory.end_effector(inv.t), inv.end_effector(system),
                            trajectory.path.direction)
            title = f"{spec.name}, {label}, {args.method}: inverse model"
        plot_errors(inv.t, *e, args.plot, title=title)
    return 0


def _run_parallel(args, spec) -> int:
    """``relocate invert parallel``: servo-constraints (Eq. (35)-(57)) or coordinate
    transformation (Eq. (33), (34)) by relocate.parallel_cases; the same exit codes.
    ``--dt``, ``--no-feedback`` and ``--bandwidth`` do not apply (1 ms grid, car PID)."""
    from ..parallel_cases import (
        format_parallel_inversion,
        parallel_output_choice,
        run_parallel_inversion,
    )

    if args.tol <= 0:
        raise ValueError("--tol must be positive")
    summary = run_parallel_inversion(
        parallel_output_choice(args.output), args.method, args.approach, spec=spec,
        simulate=args.simulate, csv_path=args.csv, json_path=args.json,
        plot_path=args.plot, tol=args.tol)
    print(format_parallel_inversion(summary))
    if summary["status"] != "ok":
        print(f"relocate: error: {args.method} inversion {summary['status']}: "
              f"{summary['message']}", file=sys.stderr)
        return EXIT_FAILED
    return 0
