"""``relocate serve``: run the optimization service (FastAPI under uvicorn)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

__all__ = ["register", "serve"]


def register(subparsers) -> None:
    """Add the ``serve`` subcommand to the ``relocate`` parser."""
    p = subparsers.add_parser(
        "serve", help="run the REST service (job store, runner, API)",
        description="Run the optimization service: the REST API (OpenAPI at /docs), the "
        "durable job store and the job runner. Settings not given here come from the "
        "environment (RELOCATE_TOKEN, RELOCATE_DB, RELOCATE_WORKERS, RELOCATE_MAX_*).")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default: 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="port (default: 8000)")
    p.add_argument("--db", type=Path, default=None,
                   help="SQLite job store; job folders go beside it "
                        "(default: $RELOCATE_DB or ./relocate-jobs/jobs.db)")
    p.add_argument("--workers", type=int, default=None,
                   help="jobs running at once (default: $RELOCATE_WORKERS or 1)")
    p.add_argument("--log-level", default="info",
                   choices=["critical", "error", "warning", "info", "debug"],
                   help="uvicorn's log level (default: info)")
    p.set_defaults(func=serve)


def serve(args: argparse.Namespace) -> int:
    """Start uvicorn with :func:`api.app.create_app`; returns when the server stops.

    SIGINT / SIGTERM stop it gracefully: running jobs are asked to stop at their next
    iteration and go back to the queue, from which the next start resumes them."""
    os.environ.setdefault("MPLBACKEND", "Agg")  # figures are written by worker threads
    import uvicorn

    from api.app import create_app
    from api.settings import Settings

    overrides = {}
    if args.db is not None:
        overrides["db"] = args.db
    if args.workers is not None:
        if args.workers < 0:
            raise ValueError(f"--workers must be >= 0, not {args.workers}")
        overrides["workers"] = args.workers
    settings = Settings(**overrides)
    app = create_app(settings)
    uvicorn.run(app, host=args.host, port=args.port, log_level=args.log_level,
                timeout_graceful_shutdown=30)
    return 0
