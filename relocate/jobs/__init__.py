"""Jobs: the request model, the durable SQLite store and the runner.

A job is a :class:`JobRequest` (data only) kept by a :class:`JobStore` (one SQLite file
in WAL mode with a versioned schema) and executed by a :class:`Runner` (a bounded number
of worker threads calling :func:`relocate.tasks.run_task` in the job's own folder). The
REST API (``api``) and the nightly runs (``relocate.nightly``) are built on these.
"""

from .models import (
    FINISHED,
    Artifact,
    ErrorResponse,
    JobCreated,
    JobInfo,
    JobList,
    JobProgress,
    JobRequest,
    JobStatus,
    SwarmOptions,
)
from .runner import Runner, StoreLocked
from .store import MIGRATIONS, SCHEMA_VERSION, JobNotFound, JobStateError, JobStore

__all__ = [
    "FINISHED",
    "Artifact",
    "ErrorResponse",
    "JobCreated",
    "JobInfo",
    "JobList",
    "JobProgress",
    "JobRequest",
    "JobStatus",
    "SwarmOptions",
    "Runner",
    "StoreLocked",
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "JobNotFound",
    "JobStateError",
    "JobStore",
]
