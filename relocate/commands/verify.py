"""``relocate verify SYSTEM --feedforward FILE.csv``: replay a feedforward in an
independent, geometrically exact engine (Exudyn) and report the end-effector errors,
open loop and with the joint (or car) PID (relocate.verify)."""

from __future__ import annotations

import sys
from pathlib import Path

from ._args import positive_int

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``verify`` sub-parser to ``subparsers``.

    Parameters
    ----------
    subparsers : the ``argparse`` sub-parsers action of the ``relocate`` parser
    """
    p = subparsers.add_parser(
        "verify", help="replay a feedforward in an independent engine (Exudyn)",
        description="Replay the feedforward of a CSV written by `relocate invert --csv` "
        "(inputs, joint references, desired path) in a geometrically exact model of the "
        "same spec built in Exudyn (ANCF cable elements for the elastic parts, rigid "
        "bodies, joints, loop joints, the same Kelvin-Voigt damping). Reports e_ip, e_op "
        "and e_abs open loop and with the joint (or car) PID. Needs the extra: "
        "pip install 'relocate[verify]'.")
    p.add_argument("system", metavar="SYSTEM",
                   help="a preset name (serial, parallel, ...) or a .json/.yaml spec file")
    p.add_argument("--feedforward", required=True, type=Path, metavar="FILE.csv",
                   help="the CSV of `relocate invert ... --csv`")
    p.add_argument("--engine", choices=("exudyn",), default="exudyn",
                   help="the independent engine (default exudyn)")
    p.add_argument("--elements", type=positive_int, default=8,
                   help="ANCF cable elements per elastic part (default 8)")
    p.add_argument("--step", type=float, default=1e-4,
                   help="time step of the generalized-alpha integration (s, default 1e-4)")
    p.add_argument("--no-feedback", action="store_true",
                   help="open loop only (no PID run)")
    p.add_argument("--bandwidth", type=float, nargs="+", default=None, metavar="HZ",
                   help="PID bandwidth (Hz), one value (full-matrix design Kp = w^2 J, "
                   "Kd = 2 w J, Ki = 0.1 w Kp, J = M_rr at the start) or one per actuated "
                   "joint (diagonal design); default: the project's 5 Hz for joints, the "
                   "project's car PID for cars")
    p.add_argument("--kp", type=float, nargs="+", default=None,
                   help="diagonal proportional gains (one value or one per actuated joint)")
    p.add_argument("--kd", type=float, nargs="+", default=None,
                   help="diagonal derivative gains (with --kp)")
    p.add_argument("--ki", type=float, nargs="+", default=None,
                   help="diagonal integral gains (with --kp; default 0)")
    p.add_argument("--predicted", type=Path, default=None, metavar="FILE.csv",
                   help="a CSV of the same case with the project's simulation columns "
                   "(`relocate invert --simulate --csv`) for the plot, when --feedforward "
                   "has none")
    p.add_argument("--json", type=Path, default=None, help="write the summary as JSON")
    p.add_argument("--csv", type=Path, default=None,
                   help="write the engine's end-effector and errors as CSV")
    p.add_argument("--plot", type=Path, default=None,
                   help="plot the engine's errors over the project's prediction (mm)")
    p.add_argument("--kinematics", choices=("linear", "quadratic"), nargs="+", default=None,
                   help="also drive the project's model with each of these deformation "
                   "kinematics open loop by the CSV's inputs and print the largest distance "
                   "of its end-effector from the engine's (trees only; one more open-loop "
                   "engine run)")
    p.set_defaults(func=run)


def _mm(x) -> str:
    return "-" if x is None else f"{1e3 * x:.4g} mm"


def run(args) -> int:
    """Run ``relocate verify``.

    Parameters
    ----------
    args : argparse.Namespace (see register)

    Returns
    -------
    int, the exit code: 0 ok, 1 an engine run failed, 2 bad input (via relocate.cli).
    """
    from ..systems import resolve
    from ..verify.engine import EngineUnavailable
    from ..verify.feedforward import read_feedforward
    from ..verify.report import verify_feedforward

    if args.step <= 0:
        raise ValueError("--step must be positive")
    spec = resolve(args.system)
    ff = read_feedforward(args.feedforward, spec)
    other = read_feedforward(args.predicted, spec) if args.predicted else None
    try:
        summary = verify_feedforward(
            spec, ff, elements=args.elements, step=args.step, feedback=not args.no_feedback,
            bandwidth_hz=args.bandwidth, kp=args.kp, kd=args.kd, ki=args.ki,
            predicted_from=other, json_path=args.json, csv_path=args.csv,
            plot_path=args.plot)
    except EngineUnavailable as exc:
        print(f"relocate: error: {exc}", file=sys.stderr)
        return 2
    print(f"{spec.name}: {args.feedforward} replayed in exudyn "
          f"{summary['engine_version']} ({args.elements} ANCF elements per elastic part, "
          f"step {args.step:g} s)")
    if summary.get("predicted"):
        p = summary["predicted"]
        print(f"project's prediction ({p['source']}): max e_abs {_mm(p['max_e_abs_m'])}")
    failed = False
    for key, label in (("open_loop", "open loop"), ("pid", "with PID")):
        r = summary.get(key)
        if r is None:
            continue
        if r["status"] != "ok":
            failed = True
            print(f"engine, {label}: {r['status']}: {r['message']}")
            continue
        if r.get("static_start") and key == "open_loop":
            print(f"static start under gravity (the engine's equilibrium with the joints held "
                  f"at the CSV's start): the end-effector deflects "
                  f"{_mm(r['static_start']['deflection_m'])}")
        print(f"engine, {label}: max e_abs {_mm(r['max_e_abs_m'])}, e_ip "
              f"{_mm(r['max_e_ip_m'])}, e_op {_mm(r['max_e_op_m'])}"
              + (f", loop residual {r['max_loop_residual_m']:.2g} m" if spec.loops else "")
              + f" ({r['seconds']:.1f} s)")
    if summary.get("pid"):
        print(f"PID: {summary['pid']['gains']['label']}")
    if getattr(args, "kinematics", None):
        from ..verify.fidelity import response_gaps

        gaps = response_gaps(spec, ff, args.kinematics, args.elements, args.step)
        for kin in args.kinematics:
            x = gaps[kin]
            print(f"project's model, {kin} kinematics, open loop: " + (
                f"max e_abs {_mm(x['max_e_abs_m'])}, largest distance from the engine "
                f"{_mm(x['max_diff_m'])}" if x["status"] == "ok" else x["status"]))
        if args.json:  # the summary gets the gaps
            import json

            data = json.loads(Path(args.json).read_text())
            data["kinematics_gaps"] = gaps
            Path(args.json).write_text(json.dumps(data, indent=2))
    return 1 if failed else 0
