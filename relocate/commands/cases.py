"""``relocate cases SYSTEM``: the reference cases of the system's machine type (S1-S3
of the serial arm, P1-P4 of the parallel machine; relocate.cases) with verdict, max
e_abs of the verification simulation, peak inputs and run time (paper Sec. 4 and 7,
shared/spec/REFERENCE.md)."""

from __future__ import annotations

import json
import sys

from ..defaults import TABLE_KEYS
from ._args import add_kinematics, positive_int

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``cases`` sub-parser to ``subparsers``."""
    p = subparsers.add_parser(
        "cases", help="table of the reference cases S1, S2, ... on a system",
        description="Run the registered reference cases of the system's machine type "
        "(serial: S1 Gamma = 0, classical inversion; S2 geometric Gamma, stable inversion; "
        "S2* the nearest invertible output to it, found by the program; S2-0.97; S3 Gamma "
        "from the swarm. Parallel: P1-P4) and print verdict, max e_abs "
        "of the verification simulation, peak inputs, run time.")
    p.add_argument("system", metavar="SYSTEM", nargs="?", default="serial",
                   help="a preset name (default serial) or a .json/.yaml spec file")
    p.add_argument("--case", action="append", default=None, metavar="NAME",
                   help="run only this case (repeatable; default: all registered)")
    p.add_argument("--modes", type=positive_int, default=None,
                   help="shape functions per elastic part (default: the spec's)")
    p.add_argument("--reduction", choices=("bare", "arm"), default=None,
                   help="bare or arm reduction (default: the spec's)")
    add_kinematics(p)
    p.add_argument("--particles", type=positive_int, default=None,
                   help="swarm size of the optimised cases (default: each case's own, "
                   "S3 100, P2 100)")
    p.add_argument("--iters", type=positive_int, default=None,
                   help="swarm iterations of the optimised cases (default: S3 50, P2 50)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the optimised cases' swarm (default: S3 1, P2 1)")
    p.add_argument("--json", action="store_true",
                   help="print a JSON list of objects with keys " + ", ".join(TABLE_KEYS)
                   + " (plus max_constraint_residual for a machine with loops, status and "
                   "message)")
    p.add_argument("--details", action="store_true",
                   help="with --json: every detail of run_case (solver info, eigenvalues)")
    p.add_argument("--check", action="store_true",
                   help="rerun the long reproductions (the full 100 x 50 swarms of S3 and "
                   "P2, the S2* search, the engine's replays of S3, P1 and P4, P1-P4 on the "
                   "linear kinematics; relocate.cases.check) and "
                   "compare them with the references in relocate/cases/reference/; exit "
                   "code 1 on a mismatch (SYSTEM and the case options are not used)")
    p.add_argument("--entry", action="append", default=None, metavar="NAME",
                   help="with --check: only this entry (repeatable; default: all)")
    p.add_argument("--write-reference", action="store_true",
                   help="with --check: store what was computed as the new references")
    p.set_defaults(func=run)


def run_check(args) -> int:
    """``relocate cases --check``: 0 when every entry matches its reference, 1 on a
    mismatch (each one printed), 2 for an unknown entry or a missing reference."""
    from ..cases.check import check
    from ..report import to_jsonable
    from ..tasks import run_task

    try:
        result = check(args.entry, write=args.write_reference, run_task=run_task,
                       log=None if args.json else lambda line: print(line, file=sys.stderr))
    except (KeyError, FileNotFoundError) as exc:
        print(f"relocate cases --check: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(to_jsonable({"ok": not result.mismatches,
                                      "mismatches": result.mismatches,
                                      "entries": dict(result)}), indent=2))
    else:
        for m in result.mismatches:
            print(f"MISMATCH {m}")
        print(f"{len(result)} entries " + ("written" if args.write_reference else
                                           "match their references" if not result.mismatches
                                           else f"checked, {len(result.mismatches)} "
                                           "mismatch(es)"))
    return 1 if result.mismatches else 0


def run(args) -> int:
    """Run ``relocate cases``; exit code 0 (a case that fails is a row with its status,
    not an error), 2 for an unknown case or system. Every registered case of the
    system's machine type runs (S1-S3 on a tree, P1-P4 on a machine with a loop); an
    optimised case's swarm reports its progress on stderr."""
    from tqdm import tqdm

    from ..cases import cases_for, format_table, get_case, run_cases
    from ..plant import make_plant
    from ..report import to_jsonable

    if args.check:
        return run_check(args)
    plant = make_plant(args.system, args.modes, args.reduction, args.kinematics)
    names = args.case or cases_for(plant.kind)
    for n in names:
        get_case(n)  # KeyError naming the known cases
    bar = None

    def progress(info):
        nonlocal bar
        if bar is None:
            bar = tqdm(total=info.iterations, unit="it", file=sys.stderr, desc="PSO")
        bar.n = info.iteration
        bar.set_postfix(best_f=f"{info.best_cost * 1e3:.4g} mm")
        bar.refresh()
        if info.iteration >= info.iterations:
            bar.close()

    try:
        swarm = {k: v for k, v in (("particles", args.particles),
                                   ("iterations", args.iters), ("seed", args.seed))
                 if v is not None}
        rows = run_cases(plant, names, callback=progress, swarm=swarm or None)
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        keys = (*TABLE_KEYS, *(("max_constraint_residual",) if plant.kind == "loops"
                               else ()), "status", "message")
        if not args.details:
            rows = [{k: r.get(k) for k in keys} for r in rows]
        print(json.dumps(to_jsonable(rows), indent=2))
    else:
        print(format_table(rows))
    return 0
