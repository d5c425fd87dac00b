"""``relocate cases SYSTEM``: the reference cases S1, S2 (and any registered later, e.g.
S3 from the optimizer) with verdict, max e_abs of the verification simulation, peak
torques and run time (paper Sec. 4, shared/spec/REFERENCE.md sec. 1)."""

from __future__ import annotations

import json

from ..cases import CASES, run_case
from ..report import to_jsonable
from ._args import positive_int

__all__ = ["register", "run", "format_table", "TABLE_KEYS"]

#: keys of every row of ``--json``
TABLE_KEYS = ("case", "verdict", "max_e_abs_m", "peak_input", "seconds")


def register(subparsers) -> None:
    """Add the ``cases`` sub-parser to ``subparsers``."""
    p = subparsers.add_parser(
        "cases", help="table of the reference cases S1, S2, ... on a system",
        description="Run the registered reference cases (S1: Gamma = 0, classical "
        "inversion; S2: geometric Gamma, stable inversion; ...) on a serial system and "
        "print verdict, max e_abs of the verification simulation, peak torques, run time.")
    p.add_argument("system", metavar="SYSTEM", nargs="?", default="serial",
                   help="a preset name (default serial) or a .json/.yaml spec file")
    p.add_argument("--case", action="append", default=None, metavar="NAME",
                   help="run only this case (repeatable; default: all registered)")
    p.add_argument("--modes", type=positive_int, default=None,
                   help="shape functions per elastic part (default: the spec's)")
    p.add_argument("--reduction", choices=("bare", "arm"), default=None,
                   help="bare or arm reduction (default: the spec's)")
    p.add_argument("--json", action="store_true",
                   help="print a JSON list of objects with keys " + ", ".join(TABLE_KEYS)
                   + " (plus status and message)")
    p.add_argument("--details", action="store_true",
                   help="with --json: every detail of run_case (solver info, eigenvalues)")
    p.set_defaults(func=run)


def _mm(x) -> str:
    return "-" if x is None else f"{1e3 * x:.4g}"


def format_table(rows: list[dict]) -> str:
    """A plain-text table of run_case results (one line per case, then the notes)."""
    head = ("case", "verdict", "max e_abs [mm]", "peak T [N m]", "seconds", "status")
    lines = []
    for r in rows:
        peak = ("-" if r.get("peak_input") is None
                else ", ".join(f"{v:.3g}" for v in r["peak_input"]))
        lines.append((r["case"], r["verdict"], _mm(r.get("max_e_abs_m")), peak,
                      f"{r['seconds']:.1f}", r["status"]))
    widths = [max(len(h), *(len(x[i]) for x in lines)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [fmt.format(*head), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*x) for x in lines]
    notes = [f"{r['case']}: {r['message']}" for r in rows if r.get("message")]
    return "\n".join(out + ([""] + notes if notes else []))


def run(args) -> int:
    """Run ``relocate cases``; exit code 0 (a case that fails is a row with its status,
    not an error), 2 for an unknown case or system."""
    from ..systems import resolve

    spec = resolve(args.system, modes=args.modes, reduction=args.reduction)
    if spec.loops:  # the parallel manipulator: cases P1-P4 (relocate.parallel_cases)
        return _run_parallel(args, spec)
    names = args.case or list(CASES)
    for n in names:
        if n not in CASES:
            raise KeyError(f"unknown case {n!r}; cases: {', '.join(CASES)}")
    rows = [run_case(n, args.system, modes=args.modes, reduction=args.reduction)
            for n in names]
    if args.json:
        if not args.details:
            rows = [{k: r.get(k) for k in (*TABLE_KEYS, "status", "message")} for r in rows]
        print(json.dumps(to_jsonable(rows), indent=2))
    else:
        print(format_table(rows))
    return 0


def _run_parallel(args, spec) -> int:
    """``relocate cases parallel``: P1-P4 (relocate.parallel_cases); ``--json`` rows have
    TABLE_KEYS plus ``max_constraint_residual`` (and status, message). P2 runs the
    particle swarm (a few minutes); its progress goes to stderr."""
    import sys

    from tqdm import tqdm

    from ..parallel_cases import (
        PARALLEL_CASES,
        ParallelProblem,
        format_parallel_table,
        run_parallel_cases,
    )
    from ..parallel_cases import TABLE_KEYS as PARALLEL_KEYS

    names = args.case or list(PARALLEL_CASES)
    for n in names:
        if n not in PARALLEL_CASES:
            raise KeyError(f"unknown case {n!r}; cases: {', '.join(PARALLEL_CASES)}")
    bar = None

    def progress(info):
        nonlocal bar
        if bar is None:
            bar = tqdm(total=info.iterations, unit="it", file=sys.stderr, desc="P2 PSO")
        bar.n = info.iteration
        bar.set_postfix(best_f=f"{info.best_cost * 1e3:.4g} mm")
        bar.refresh()
        if info.iteration >= info.iterations:
            bar.close()

    try:
        rows = run_parallel_cases(names, ParallelProblem.build(spec), callback=progress)
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        if not args.details:
            rows = [{k: r.get(k) for k in (*PARALLEL_KEYS, "status", "message")}
                    for r in rows]
        print(json.dumps(to_jsonable(rows), indent=2))
    else:
        print(format_parallel_table(rows))
    return 0
