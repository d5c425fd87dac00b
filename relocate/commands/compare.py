"""``relocate compare SYSTEM``: the feedforward methods users pick instead of output
relocation (rigid computed torque, input shaping, the exact output's stable inversion,
optimal control) beside it, on the same trajectory and in the same verification
(relocate.baselines)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ._args import add_kinematics, positive_int

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``compare`` sub-parser to ``subparsers``.

    Parameters
    ----------
    subparsers : the ``argparse`` sub-parsers action of the ``relocate`` parser
    """
    from ..defaults import COMPARE_METHODS as METHODS
    from ..defaults import OCP_DT, OCP_RATE_WEIGHT, OCP_WARM_DT

    p = subparsers.add_parser(
        "compare", help="compare feedforward methods (rigid, shaping, relocation, exact, "
        "optimal control)",
        description="Run the feedforward methods on the system's test trajectory: rigid "
        "computed torque (rigid), the rigid computed torque of the reference shaped by a "
        "ZV, ZVD or EI shaper (zv, zvd, ei; tuned to the collocated output's lowest "
        "modes), the relocated output (relocation: the swarm's, case S3 or P2, or "
        "--relocation FILE), the stable inversion of the exact output (exact) and the "
        "optimal-control feedforward (ocp: direct collocation, CasADi and IPOPT). Each "
        "is verified by the project's simulation with the joint (car) PID and, with "
        "--engine exudyn, replayed in the independent engine open loop and with the PID.")
    p.add_argument("system", metavar="SYSTEM",
                   help="a preset name (serial, parallel, ...) or a .json/.yaml spec file")
    p.add_argument("--methods", nargs="+", default=list(METHODS), metavar="METHOD",
                   help=f"the methods, in order (default all: {' '.join(METHODS)})")
    p.add_argument("--engine", choices=("exudyn",), default=None,
                   help="also replay every feedforward in the independent engine (needs "
                   "the extra: pip install 'relocate[verify]')")
    p.add_argument("--elements", type=positive_int, default=8,
                   help="the engine's ANCF elements per elastic part (default 8)")
    p.add_argument("--step", type=float, default=1e-4,
                   help="the engine's time step (s, default 1e-4)")
    p.add_argument("--relocation", type=Path, default=None, metavar="FILE.json",
                   help='the relocated output instead of the swarm: {"gamma": [[...]]}, '
                   '{"weights": [...]} or the result.json of relocate optimize (its '
                   "'seconds' are reported as the swarm's time)")
    p.add_argument("--particles", type=positive_int, default=None,
                   help="the relocation swarm's particles (default the case's, 100)")
    p.add_argument("--iters", type=positive_int, default=None,
                   help="the relocation swarm's iterations (default the case's, 50)")
    p.add_argument("--seed", type=int, default=None, help="the swarm's seed (default 1)")
    p.add_argument("--shaper-modes", type=int, choices=(1, 2), default=2,
                   help="modes shaped (default 2: the shapers of both convolved)")
    p.add_argument("--ocp-dt", type=float, default=OCP_DT,
                   help=f"the OCP's collocation interval (s, default {OCP_DT:g})")
    p.add_argument("--ocp-rate-weight", type=float, default=OCP_RATE_WEIGHT,
                   help=f"the OCP's weight on the input rate (default {OCP_RATE_WEIGHT:g})")
    p.add_argument("--ocp-warm-dt", type=float, default=OCP_WARM_DT, metavar="DT",
                   help="solve the OCP first on intervals of DT (s) and start the finer "
                   f"grid from that solution (default {OCP_WARM_DT:g}; 0: from the rigid "
                   "computed torque on the grid itself)")
    p.add_argument("--ocp-refine", type=float, nargs="+", default=None, metavar="DT",
                   help="instead of the comparison: the OCP on each of these intervals "
                   "(s), verified like the methods (convergence under grid refinement)")
    p.add_argument("--modes", type=positive_int, default=None,
                   help="shape functions per elastic part (default: the spec's)")
    p.add_argument("--reduction", choices=("bare", "arm"), default=None,
                   help="modal reduction (default: the spec's)")
    add_kinematics(p)
    p.add_argument("--json", type=Path, default=None, help="write the summary as JSON")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write <method>.csv (the columns of relocate invert --csv), "
                   "compare.json and compare.png (e_abs(t) of every method) into DIR")
    p.set_defaults(func=run)


def _relocation(path):
    """The output and the swarm's seconds of a --relocation file."""
    from ..outputs import read_output_file

    data = read_output_file(path)
    keys = [k for k in ("gamma", "weights") if k in data]
    if not keys:
        raise ValueError(f"{path}: needs 'gamma' or 'weights'")
    seconds = data.get("seconds") if "kind" in data else None
    return {keys[0]: data[keys[0]]}, seconds


def _options(args):
    from ..baselines.compare import CompareOptions, check_methods
    from ..baselines.ocp import OCPOptions

    swarm = {k: v for k, v in (("particles", args.particles), ("iterations", args.iters),
                               ("seed", args.seed)) if v is not None}
    rel, seconds = _relocation(args.relocation) if args.relocation else (None, None)
    return CompareOptions(
        methods=check_methods(args.methods), engine=args.engine,
        engine_elements=args.elements, engine_step=args.step,
        shaper_modes=args.shaper_modes, relocation=rel, relocation_seconds=seconds,
        swarm=swarm or None,
        ocp=OCPOptions(dt=args.ocp_dt, rate_weight=args.ocp_rate_weight,
                       warm_dt=args.ocp_warm_dt or None))


def _progress(method, row):
    e = row.get("max_e_abs_m")
    eng = row.get("engine_open_loop_m")
    print(f"{method}: {row['status']}"
          + ("" if e is None else f", simulation + PID {1e3 * e:.4g} mm")
          + ("" if eng is None else f", engine open loop {1e3 * eng:.4g} mm")
          + f" ({row['compute_seconds']:.1f} s)", flush=True)


def run(args) -> int:
    """Run ``relocate compare``.

    Parameters
    ----------
    args : argparse.Namespace (see register)

    Returns
    -------
    int, the exit code: 0 the comparison ran (a method that failed says so in its row),
    2 bad input.
    """
    from ..baselines.compare import refine_ocp, run_comparison
    from ..baselines.report import comparison_summary, format_table, plot_comparison
    from ..plant import make_plant
    from ..verify.engine import EngineUnavailable

    opts = _options(args)
    if args.ocp_dt <= 0 or args.step <= 0 or args.ocp_warm_dt < 0:
        raise ValueError("--ocp-dt and --step must be positive, --ocp-warm-dt not negative")
    plant = make_plant(str(args.system), args.modes, args.reduction, args.kinematics)
    try:
        if args.ocp_refine:
            runs = refine_ocp(plant, args.ocp_refine, opts, args.out, _progress)
        else:
            runs = run_comparison(plant, opts, args.out, _progress)
    except EngineUnavailable as exc:
        print(f"relocate: error: {exc}", file=sys.stderr)
        return 2
    summary = comparison_summary(plant, runs, opts)
    print()
    print(format_table(summary["rows"]))
    st = summary.get("standing")
    if st:
        print(f"relocation against the OCP: error x{st['error_ratio']:.3g} "
              f"({st['error']}), time for a new motion {st['new_motion_seconds']:.2f} s = "
              f"{st['time_fraction']:.3g} of the OCP's {st['ocp_seconds']:.1f} s")
    if args.out:
        out = Path(args.out)
        plot_comparison(runs, out / "compare.png", f"{plant.name}: e_abs of every method")
        (out / "compare.json").write_text(json.dumps(summary, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2))
    return 0

