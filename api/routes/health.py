"""``GET /health``: liveness of the service (no token needed)."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel, Field

import relocate
from relocate.jobs import JobStatus

from ..deps import RunnerDep, StoreDep

__all__ = ["router", "Health"]

router = APIRouter(tags=["health"])


class Health(BaseModel):
    """State of the service."""

    status: str = Field("ok", description="always 'ok' when the service answers")
    version: str = Field(description="relocate version")
    schema_version: int = Field(description="version of the job store's schema")
    workers: int = Field(description="jobs that may run at once")
    running: int = Field(description="jobs running now")
    queued: int = Field(description="jobs waiting")


@router.get("/health", response_model=Health, summary="Liveness and queue state")
def health(store: StoreDep, runner: RunnerDep) -> Health:
    """Is the service up?

    Answers without a token (for load balancers and the container's HEALTHCHECK), with
    the relocate version, the schema version of the job store, the configured worker
    count and the numbers of running and queued jobs.
    """
    _, running = store.list(JobStatus.running, limit=0)
    _, queued = store.list(JobStatus.queued, limit=0)
    return Health(version=relocate.__version__, schema_version=store.schema_version,
                  workers=runner.concurrency, running=running, queued=queued)
