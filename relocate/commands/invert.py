"""``relocate invert SYSTEM``: the inverse model (u_d, q_d) of a linearly combined output
along the spec's test trajectory, by classical or stable inversion (paper Sec. 2.2), with
an optional verification simulation (feedforward + joint PID, paper Sec. 4)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ..defaults import (
    FAMILIES,
    MAX_MOVE,
    MOVE_STEP,
    NEAREST_RESOLUTION,
    PID_BANDWIDTH_HZ,
    SCAN_STEP,
    STABLE_TOL,
)
from ._args import add_kinematics, positive_int, with_kinematics

__all__ = ["register", "run", "output_choice", "format_inversion", "format_nearest"]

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
                   help="machines with kinematic loops only: servo-constraints with "
                   "projections (Sec. 6; default for rigid, exact and weights) or coordinate "
                   "transformation on the minimal form (Sec. 5; default for geometric and "
                   "gamma)")
    p.add_argument("--modes", type=positive_int, default=None,
                   help="shape functions per elastic part (default: the spec's)")
    p.add_argument("--reduction", choices=("bare", "arm"), default=None,
                   help="bare: clamped-free modes of each elastic part; arm: eigenmodes of "
                   "the whole arm (default: the spec's)")
    add_kinematics(p)
    p.add_argument("--tol", type=float, default=STABLE_TOL,
                   help=f"BVP tolerance of the stable inversion (default {STABLE_TOL:g})")
    p.add_argument("--dt", type=float, default=1e-3,
                   help="output grid of the inverse model (s, default 0.001)")
    p.add_argument("--simulate", action="store_true",
                   help="run the verification simulation (full model, u_d + joint or car "
                   "PID)")
    p.add_argument("--no-feedback", action="store_true",
                   help="with --simulate: feedforward only, no PID")
    p.add_argument("--bandwidth", type=float, default=None,
                   help=f"joint PID bandwidth in Hz (default {PID_BANDWIDTH_HZ:g}; the "
                   "parallel machine's car PID has fixed gains)")
    p.add_argument("--csv", type=Path, default=None, help="write the time series as CSV")
    p.add_argument("--json", type=Path, default=None, help="write the summary as JSON")
    p.add_argument("--plot", type=Path, default=None,
                   help="plot e_ip, e_op, e_abs over time (mm) into this image file")
    g = p.add_argument_group(
        "nearest invertible output",
        "--nearest-invertible: when the requested output has no inverse by --method along "
        "the whole path, search the stated families for the nearest output that has one "
        "(relocate.plant.nearest): 'scale' (the elastic part Gamma or w times s in (0, 1], "
        "a grid of step --scan-step, then bisection to --resolution) and 'entry' (one "
        "non-zero entry moved by a relative m, |m| <= --max-move, grid --move-step, "
        "bisection to --resolution). The found output is inverted (and with --simulate "
        "verified) and written by --csv/--plot. --json adds the key 'nearest': "
        "requested {value, status, message, verdict, lambda_reached, max_e_inverse_m}, "
        "families {scale|entry: {found, line, value, scale, entry, move, distance "
        "(relative Frobenius norm), bracket, verdict, max_e_inverse_m, trials, "
        "exhausted}}, found (the nearest family's entry), trials (every inversion: line, "
        "t, parameter, distance, status, message, lambda_reached, max_error_m, seconds, "
        "screened), options, seconds")
    g.add_argument("--nearest-invertible", action="store_true",
                   help="search the nearest invertible output (see above)")
    g.add_argument("--resolution", type=float, default=NEAREST_RESOLUTION,
                   help=f"bisection resolution in s or m (default {NEAREST_RESOLUTION:g})")
    g.add_argument("--families", default=",".join(FAMILIES),
                   help=f"comma-separated families to search (default {','.join(FAMILIES)})")
    g.add_argument("--scan-step", type=float, default=SCAN_STEP,
                   help=f"grid step of the scale s (default {SCAN_STEP:g})")
    g.add_argument("--max-move", type=float, default=MAX_MOVE,
                   help=f"largest relative move of one entry (default {MAX_MOVE:g})")
    g.add_argument("--move-step", type=float, default=MOVE_STEP,
                   help=f"grid step of the move m (default {MOVE_STEP:g})")
    g.add_argument("--entries", default=None,
                   help="comma-separated entries the entry family moves, 1-based (21 for "
                   "Gamma_21, 3 for w_3; default every non-zero entry)")
    g.add_argument("--no-screen", action="store_true",
                   help="invert every trial in full: without it, a trial whose decoupling "
                   "matrix turns singular along the quasi-static path is rejected before "
                   "any BVP (stable inversion of a tree without gravity; "
                   "relocate.plant.screen)")
    p.set_defaults(func=run)


def output_choice(choice: str):
    """``--output``: ``rigid``, ``exact``, ``geometric`` or a JSON file with a ``gamma``
    or a ``weights`` entry; ValueError (unreadable file, neither entry) with a one-line
    message. The plant checks the shape."""
    import numpy as np

    from ..outputs import read_output_file

    if choice in ("rigid", "exact", "geometric"):
        return choice
    path = Path(choice)
    if path.suffix != ".json":
        raise ValueError(f"--output must be rigid, exact, geometric or a .json file, not "
                         f"{choice!r}")
    data = read_output_file(path)
    if not isinstance(data, dict) or len({"weights", "gamma"} & set(data)) != 1:
        raise ValueError(f'{choice}: expected an object {{"gamma": [[...], [...]]}} or '
                         '{"weights": [...]}')
    key = "gamma" if "gamma" in data else "weights"
    try:
        value = np.array(data[key], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{choice}: {key} must be numbers") from None
    return {key: value.tolist(), "label": choice}


def _mm(x) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{1e3 * x:.4g} mm"


def _peaks(values, unit) -> str:
    if isinstance(unit, list):  # one (label, unit) per input
        return ", ".join(f"{n} {v:.4g} {u}" for (n, u), v in zip(unit, values, strict=False))
    return ", ".join(f"{unit[0]}{i + 1} {v:.4g} {unit[1]}" for i, v in enumerate(values))


def input_labels(system) -> list[tuple[str, str]]:
    """(label, unit) of each input, from the machine's actuated joints in their order:
    ``T<k>`` (N m) for a revolute joint's torque, ``F<k>`` (N) for a prismatic joint's
    force (the names of the plants' CSV columns)."""
    tree = getattr(system, "tree", system)
    return [("T", "N m") if tree.joints[i].kind == "revolute" else ("F", "N")
            for i in tree.actuated]


def format_inversion(s: dict, inputs: list | None = None) -> str:
    """The text ``relocate invert`` prints for a summary of
    relocate.plant.Plant.invert_with_artifacts (either machine); ``inputs`` the inputs'
    (letter, unit) of input_labels (default: forces for a machine with loops, torques
    otherwise)."""
    loops = s.get("approach") is not None
    unit = ("F", "N") if loops else ("T", "N m")
    if inputs is not None:
        unit = [(f"{n}{k + 1}", u) for k, (n, u) in enumerate(inputs)]
    out = s["output"]
    label = (f"weights {', '.join(f'{w:.4g}' for w in out['weights'])} ({out['frame']})"
             if isinstance(out, dict) and "weights" in out else
             "Gamma (Eq. (34))" if isinstance(out, dict) else out)
    head = (f"{s['system']}: output {label}, {s['approach']} approach, {s['method']} "
            "inversion" if loops else
            f"{s['system']} (modes {s['modes']}, {s['reduction']}), output {label}, "
            f"{s['method']} inversion")
    lines = [head, f"zero dynamics: {s['verdict']} (largest Re = {s['margin']:.4g} 1/s)"]
    if s.get("max_e_inverse_m") is None:
        return "\n".join(lines)
    line = (f"inverse model: max e (Eq. 20) = {_mm(s['max_e_inverse_m'])}, peak u_d = "
            f"{_peaks(s['peak_feedforward'], unit)}")
    if loops:
        line += f", max constraint residual {s['max_constraint_residual_inverse']:.2g} m"
    lines.append(line)
    info = s.get("inversion") or {}
    if s["method"] == "stable":
        b = s.get("bvp", info)
        nodes = b.get("nodes", b.get("mesh_nodes"))
        lines.append(f"BVP: residual {b.get('residual', float('nan')):.2g} (tol "
                     f"{b.get('tol')}), {nodes} mesh nodes")
    else:
        lines.append(f"integration: {info.get('integrator', 'Radau')} rtol "
                     f"{info.get('rtol')}, {info.get('nfev')} evaluations")
    if s.get("max_e_abs_m") is not None:
        sim = s.get("simulation", {})
        pid = "u_d + PID" if sim.get("feedback", True) else "u_d only"
        line = (f"simulation ({pid}): max e_abs {_mm(s['max_e_abs_m'])}, e_ip "
                f"{_mm(s['max_e_ip_m'])}, e_op {_mm(s['max_e_op_m'])}, peak inputs "
                f"{_peaks(s['peak_input'], unit)}")
        if loops:
            line += f", max |c| {s['max_constraint_residual_simulation']:.2g} m"
        elif s.get("feedback_share"):
            line += f", feedback share {max(s['feedback_share']):.2g}"
        lines.append(line)
    return "\n".join(lines)


def run(args) -> int:
    """Run ``relocate invert``; returns the exit code (0 ok, 1 the computation failed, 2
    bad input: an output of the wrong shape, singular decoupling, a trajectory outside
    the workspace; relocate.cli.main prints ValueError/KeyError/FileNotFoundError raised
    here as a one-line error with exit code 2)."""
    from ..plant import make_plant
    from ..report import write_json

    if args.dt <= 0 or args.tol <= 0:
        raise ValueError("--dt and --tol must be positive")
    plant = make_plant(with_kinematics(args.system, getattr(args, "kinematics", None)),
                       args.modes, args.reduction)
    output = output_choice(args.output)
    plant.check_inversion(output, args.method, args.approach, args.dt)
    nearest = None
    if args.nearest_invertible:
        nearest = _nearest(args, plant, output)
        print(format_nearest(nearest.summary()))
        if nearest.found is None:
            if args.json:
                write_json(args.json, {"system": plant.name,
                                       "nearest": nearest.summary()})
            print("relocate: error: no invertible output found along the searched "
                  "families (see the trials above)", file=sys.stderr)
            return EXIT_FAILED
        inv = nearest.found
    else:
        inv = plant.invert(output, args.method, args.approach, tol=args.tol,
                           grid_dt=args.dt)
    sim = None
    if args.simulate and inv.ok:
        sim = plant.simulate(inv, feedback=not args.no_feedback,
                             bandwidth_hz=args.bandwidth)
    summary = {"system": plant.name, **plant.summary(inv, sim)}
    if nearest is not None:
        summary["nearest"] = nearest.summary()
    if args.simulate:  # a prediction says how trustworthy its model is
        summary["fidelity"] = plant.fidelity_note()
    print(format_inversion(summary, input_labels(plant.system)))
    if "fidelity" in summary:
        fid = summary["fidelity"]
        print(f"model: {fid['reduction']} reduction, shape functions {fid['shape_functions']}"
              f", largest frequency error {100 * fid['max_frequency_error']:.3g} % against "
              f"the {fid['reference']}")
        if plant.spec.kinematics != "linear":
            print(f"kinematics: {plant.spec.kinematics} (second-order deformation, "
                  "relocate.model.quadratic)")
    if inv.ok and (sim is None or sim.ok):
        good = sim if sim is not None and sim.ok else None
        if args.csv:
            from ..report import write_csv

            write_csv(args.csv, plant.columns(inv, good))
        if args.plot:
            from ..report import plot_errors

            e_ip, e_op, e_abs, what = plant.errors(inv, good)
            plot_errors(inv.t, e_ip, e_op, e_abs, args.plot,
                        title=f"{plant.name}, {inv.label}, {args.method}: {what}")
    if args.json:
        write_json(args.json, summary)
    if not inv.ok:
        print(f"relocate: error: {args.method} inversion {inv.status}: {inv.message}",
              file=sys.stderr)
        return EXIT_BAD_INPUT if inv.status == "singular_decoupling" else EXIT_FAILED
    if sim is not None and not sim.ok:
        print(f"relocate: error: simulation failed: {sim.message}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _nearest(args, plant, output):
    """The search of --nearest-invertible with the command's options (ValueError for bad
    ones)."""
    from ..plant.nearest import nearest_invertible

    families = tuple(f.strip() for f in args.families.split(",") if f.strip())
    entries = (None if args.entries is None else
               [e.strip() for e in args.entries.split(",") if e.strip()])

    def progress(trial):
        how = " (screened)" if trial.screened else ""
        print(f"  {trial.line} {trial.parameter:.6g}: {trial.status}{how} "
              f"({trial.seconds:.1f} s)", file=sys.stderr, flush=True)

    return nearest_invertible(plant, output, args.method, args.approach,
                              families=families, resolution=args.resolution,
                              scan_step=args.scan_step, max_move=args.max_move,
                              move_step=args.move_step, entries=entries, tol=args.tol,
                              grid_dt=args.dt, screen=not args.no_screen,
                              progress=progress)


def _family_line(f: dict) -> str:
    if not f["found"]:
        more = " (stopped by the trial limit)" if f["exhausted"] else ""
        return f"  {f['family']}: none found ({f['trials']} inversions){more}"
    what = (f"s = {f['scale']:.6g} (not invertible at {f['bracket'][1]:.6g})"
            if f["family"] == "scale" else
            f"{f['line'].split()[0]} moved by {100 * f['move']:+.6g} % (not invertible at "
            f"{100 * f['bracket'][1]:+.6g} %)")
    return (f"  {f['family']}: {what}, distance {f['distance']:.4g}, inverse model max e "
            f"{_mm(f['max_e_inverse_m'])}, {f['verdict']} ({f['trials']} inversions)")


def format_nearest(n: dict) -> str:
    """The text ``relocate invert --nearest-invertible`` prints for
    relocate.plant.nearest.NearestResult.summary."""
    from ..cases.runner import format_value

    req = n["requested"]
    if req["status"] == "ok":
        return (f"requested output: invertible ({req['verdict']}, inverse model max e "
                f"{_mm(req['max_e_inverse_m'])}); it is its own nearest invertible output")
    lam = req.get("lambda_reached")
    reach = f"; the continuation reached {100 * lam:.3g} % of the path" if lam else ""
    lines = [f"requested output: no inverse ({req['status']}{reach}): {req['message']}",
             f"nearest invertible output (families {', '.join(n['options']['families'])}, "
             f"resolution {n['options']['resolution']:g}):"]
    lines += [_family_line(f) for f in n["families"].values()]
    found = n["found"]
    if found is None:
        lines.append("nearest: none found")
    else:
        lines.append(f"nearest: {found['family']} ({found['line']}), distance "
                     f"{found['distance']:.4g}, {n['key']} = "
                     f"{format_value(found['value'])}")
    return "\n".join(lines)
