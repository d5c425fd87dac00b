"""``relocate nightly``: run the nightly job list, write a dated report, detect
regressions (exit code 1)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = ["register", "nightly"]


def register(subparsers) -> None:
    """Add the ``nightly`` subcommand to the ``relocate`` parser."""
    p = subparsers.add_parser(
        "nightly", help="run the nightly jobs and compare with the previous report",
        description="Run the jobs of a nightly config (in this process, or on a relocate "
        "server with --server), write OUT/<YYYY-MM-DD>/report.md, report.json and the "
        "figures, and compare with the newest earlier report in OUT. Exit code 1 when a "
        "verdict changed, a job failed or f got worse beyond the config's tolerance.")
    p.add_argument("--config", type=Path, required=True, help="nightly YAML config")
    p.add_argument("--out", type=Path, default=Path("reports"),
                   help="reports folder (default: reports/)")
    p.add_argument("--server", default=None,
                   help="URL of a relocate server (default: run in this process)")
    p.add_argument("--token", default=None,
                   help="the server's bearer token (default: $RELOCATE_TOKEN)")
    p.add_argument("--progress", action="store_true",
                   help="progress bars while waiting for the server's jobs")
    p.set_defaults(func=nightly)


def nightly(args: argparse.Namespace) -> int:
    """Run :func:`relocate.nightly.run_nightly` and print its summary; returns 1 on a
    regression or a failed job, 0 otherwise."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    from ..nightly import run_nightly

    token = args.token or os.environ.get("RELOCATE_TOKEN") or None
    outcome = run_nightly(args.config, args.out, server=args.server, token=token,
                          progress=args.progress,
                          log=lambda line: print(line, file=sys.stderr))
    print(outcome.summary())
    return outcome.exit_code
