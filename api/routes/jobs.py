"""``/jobs``: submit, list, follow, cancel and delete jobs; fetch results and artifacts."""

from __future__ import annotations

import asyncio
import json
import mimetypes
import re
import time
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, StreamingResponse

from relocate.jobs import (
    FINISHED,
    Artifact,
    JobCreated,
    JobInfo,
    JobList,
    JobNotFound,
    JobStatus,
)
from relocate.jobs.models import JobDeleted, JobResult
from relocate.systems import SpecError
from relocate.tasks import validate_request

from ..deps import JobRequestDep, RunnerDep, SettingsDep, StoreDep, TokenDep
from ..settings import LimitExceeded
from . import error_responses

__all__ = ["router", "ARTIFACT_NAME", "artifact_path"]

router = APIRouter(prefix="/jobs", tags=["jobs"], dependencies=[TokenDep],
                   responses=error_responses(401, 422))

#: an artifact is a plain file name of the job's folder: no separators, no leading dot
ARTIFACT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")
#: the kinds of file a job folder serves
ARTIFACT_SUFFIXES = {".csv", ".png", ".json", ".txt", ".md", ".svg", ".pdf"}


def _validate_request(data: dict, validate) -> None:
    """Run the task's own checks on a request; a ValueError (SpecError, LimitExceeded,
    a pydantic ValidationError) is the client's input: 422 with its message. Anything
    else propagates: our bug, answered with a 500 and an error id (api.app)."""
    if validate is None:
        validate = validate_request
    try:
        validate(data)
    except (SpecError, LimitExceeded):
        raise  # their own handlers name the field
    except ValueError as exc:
        raise HTTPException(422, str(exc) or type(exc).__name__) from exc


def _link(operation: str, description: str) -> dict:
    return {"operationId": operation, "parameters": {"job_id": "$response.body#/id"},
            "description": description}


_SUBMITTED = {202: {"description": "the job is stored and queued", "links": {
    "GetJob": _link("get_job", "the job's state and progress"),
    "JobEvents": _link("job_events", "follow the job's progress"),
    "GetResult": _link("get_result", "the job's result once it succeeded"),
    "ListArtifacts": _link("list_artifacts", "the job's files"),
    "CancelJob": _link("cancel_job", "cancel the job"),
    "DeleteJob": _link("delete_job", "delete the job once it finished"),
}}}


@router.post("", status_code=202, response_model=JobCreated, summary="Submit a job",
             responses={**_SUBMITTED, **error_responses(422)})
def submit_job(
    job: JobRequestDep, request: Request, response: Response, settings: SettingsDep,
    store: StoreDep, runner: RunnerDep,
) -> JobCreated:
    """Queue an optimization or an inversion.

    The request is checked before it is stored: its types and ranges, every number
    finite (422 naming the field's path), the service's limits for its kind (swarm
    size and particles x iterations for ``optimize``; modes, finite elements and
    horizon for every kind: 422 naming the limit), and the task's own checks, which
    build what the job needs (an unknown preset, bounds of the wrong length; for an
    inversion the system and its trajectory: an unsupported topology, a trajectory
    outside the workspace or missing, a Gamma or weights of the wrong shape, an
    ``approach`` for a tree system: 422 with the reason). The stored request is the
    canonical JSON of the validated one, and that is what runs. A stored job is
    durable: it runs even if the server restarts before it starts.

    Answers 202 with the job id and its URL, also in the ``Location`` header; follow it
    with ``GET /jobs/{id}`` or ``GET /jobs/{id}/events``.
    """
    settings.check_job(job)
    data = job.model_dump(mode="json")
    _validate_request(data, request.app.state.validate)
    info = store.submit(data, kind=job.kind)
    runner.notify()
    location = f"{request.scope.get('root_path', '')}/jobs/{info.id}"
    response.headers["Location"] = location
    return JobCreated(id=info.id, status=info.status, location=location)


@router.get("", response_model=JobList, summary="List jobs")
def list_jobs(
    store: StoreDep,
    status: Annotated[JobStatus | None, Query(description="only jobs in this state")] = None,
    limit: Annotated[int, Query(ge=1, le=500, description="page size")] = 50,
    offset: Annotated[int, Query(ge=0, le=10**9, description="jobs to skip")] = 0,
) -> JobList:
    """A page of jobs, newest first, optionally only those in one state.

    ``total`` is the number of jobs matching the filter, so ``offset + limit < total``
    means there is a next page.
    """
    items, total = store.list(status, limit=limit, offset=offset)
    return JobList(items=items, total=total, limit=limit, offset=offset)


@router.get("/{job_id}", response_model=JobInfo, summary="Get a job",
            responses=error_responses(404))
def get_job(job_id: str, store: StoreDep) -> JobInfo:
    """A job's state: status (``queued``, ``running``, ``succeeded``, ``failed``,
    ``cancelled``), progress (iteration k of N and the best criterion value f so far),
    timestamps (UTC), the error message of a failed job, and the stored request."""
    return store.get(job_id)


@router.get("/{job_id}/result", response_model=JobResult, summary="Get a job's result",
            responses=error_responses(404, 409))
def get_result(job_id: str, store: StoreDep) -> JobResult:
    """The result JSON of a succeeded job (the content of its ``result.json``).

    For an optimization it carries the best criterion value ``best_cost`` (m), the design
    ``best_parameters``, Gamma, the eigenvalues of the zero dynamics and their verdict,
    the convergence history and the options used. A job that has not succeeded answers
    409 with its state (and the error of a failed job).
    """
    return JobResult.model_validate(store.result(job_id))


def artifact_path(folder: Path, name: str) -> Path:
    """The file ``name`` of a job's ``folder``, or an HTTPException.

    Only plain file names (letters, digits, ``.``, ``_``, ``-``; no separators, no
    leading dot) with a served suffix that resolve to a regular file directly inside the
    folder are answered: nothing outside the job's folder can be reached."""
    if not ARTIFACT_NAME.fullmatch(name) or ".." in name:
        raise HTTPException(422, f"artifact name {name!r} is not a plain file name "
                                 "(letters, digits, '.', '_', '-')")
    if Path(name).suffix.lower() not in ARTIFACT_SUFFIXES:
        raise HTTPException(404, f"no artifact {name!r}: served kinds are "
                                 f"{', '.join(sorted(ARTIFACT_SUFFIXES))}")
    folder = folder.resolve()
    path = folder / name
    if path.is_symlink() or not path.is_file() or path.resolve().parent != folder:
        raise HTTPException(404, f"no artifact {name!r} in this job")
    return path


def _artifacts(folder: Path) -> list[Artifact]:
    if not folder.is_dir():
        return []
    out = []
    for p in sorted(folder.iterdir()):
        if (p.is_file() and not p.is_symlink() and ARTIFACT_NAME.fullmatch(p.name)
                and p.suffix.lower() in ARTIFACT_SUFFIXES):
            out.append(Artifact(name=p.name, size=p.stat().st_size,
                                media_type=_media_type(p)))
    return out


def _media_type(path: Path) -> str:
    if path.suffix.lower() == ".md":
        return "text/markdown"
    return mimetypes.guess_type(path.name)[0] or "application/octet-stream"


_ARTIFACT_LINKS = {200: {"description": "the job's files", "links": {"GetArtifact": {
    "operationId": "get_artifact", "description": "download the first file",
    "parameters": {"job_id": "$request.path.job_id", "name": "$response.body#/0/name"}}}}}


@router.get("/{job_id}/artifacts", response_model=list[Artifact],
            summary="List a job's artifacts",
            responses={**_ARTIFACT_LINKS, **error_responses(404)})
def list_artifacts(job_id: str, store: StoreDep) -> list[Artifact]:
    """The files of a job's folder that can be downloaded: the result JSON, the
    convergence history (CSV) and the figures (PNG)."""
    store.get(job_id)
    return _artifacts(store.folder(job_id))


_ARTIFACT_TYPES = {t: {"schema": {"type": "string", "format": "binary"}}
                   for t in ("text/csv", "image/png", "text/plain", "text/markdown",
                             "image/svg+xml", "application/pdf")}
_ARTIFACT_TYPES["application/json"] = {"schema": {}}  # result.json, checkpoint.json: any


@router.get("/{job_id}/artifacts/{name}", response_class=FileResponse, response_model=None,
            summary="Download an artifact",
            responses={200: {"description": "the file", "content": _ARTIFACT_TYPES},
                       **error_responses(404, 422)})
def get_artifact(job_id: str, name: str, store: StoreDep) -> FileResponse:
    """One file of a job's folder (see ``GET /jobs/{id}/artifacts``), e.g.
    ``history.csv`` or ``convergence.png``.

    The name must be a plain file name of that folder (422 otherwise); names that would
    leave the folder (``..``, separators, links) cannot be used.
    """
    store.get(job_id)
    path = artifact_path(store.folder(job_id), name)
    return FileResponse(path, media_type=_media_type(path), filename=path.name)


@router.post("/{job_id}/cancel", status_code=202, response_model=JobInfo,
             summary="Cancel a job", responses=error_responses(404, 409))
def cancel_job(job_id: str, store: StoreDep, runner: RunnerDep) -> JobInfo:
    """Cancel a queued or running job.

    A queued job is cancelled at once; a running one stops at its next iteration (the
    answer shows ``cancel_requested``; the status becomes ``cancelled`` shortly after).
    A finished job answers 409.
    """
    info = store.request_cancel(job_id)
    runner.cancel(job_id)
    return info


@router.delete("/{job_id}", response_model=JobDeleted, summary="Delete a finished job",
               responses=error_responses(404, 409))
def delete_job(job_id: str, store: StoreDep) -> JobDeleted:
    """Delete a finished job (succeeded, failed or cancelled) with its folder of
    artifacts. A queued or running job answers 409: cancel it first."""
    store.delete(job_id)
    return JobDeleted(id=job_id)


def _sse(event: str, data: dict) -> bytes:
    return f"event: {event}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n".encode()


#: one server-sent event (the shape OpenAPI 3.2 gives event streams)
_SSE_EVENT = {"type": "object", "required": ["event", "data"], "properties": {
    "event": {"type": "string", "enum": ["progress", "end", "deleted", "timeout"]},
    "data": {"type": "string", "description": "JSON: the job as in GET /jobs/{id}"},
    "id": {"type": "string"},
    "retry": {"type": "integer", "minimum": 0},
}}

_EVENTS_DOC = {
    200: {"description": "a text/event-stream of `progress` events (the job's JSON) "
                         "until one `end` event with the finished job (or `timeout`: "
                         "reconnect)",
          "content": {"text/event-stream": {"schema": _SSE_EVENT}}},
    **error_responses(404),
}


@router.get("/{job_id}/events", response_class=StreamingResponse, response_model=None,
            summary="Follow a job (server-sent events)", responses=_EVENTS_DOC)
async def job_events(
    job_id: str, request: Request, store: StoreDep, settings: SettingsDep,
    interval: Annotated[float, Query(ge=0.05, le=10, description="s between looks")] = 0.25,
    heartbeat: Annotated[float, Query(ge=1, le=300, description="s between keep-alive "
                                                                  "comments")] = 15.0,
) -> StreamingResponse:
    """Server-sent events with the job's progress, for live clients.

    The stream sends a ``progress`` event (data: the job as in ``GET /jobs/{id}``) at
    the start and whenever the job's status or progress changes, a comment line as
    keep-alive when nothing changes, and ends with one ``end`` event once the job has
    finished (or ``deleted`` if it was deleted meanwhile). A stream longer than the
    server's limit (``RELOCATE_EVENTS_MAX_SECONDS``) ends with a ``timeout`` event: the
    job goes on, reconnect to follow it further.
    """
    first = await run_in_threadpool(store.get, job_id)
    limit = settings.events_max_seconds

    async def stream():
        info, last = first, None
        start = beat = time.monotonic()
        while True:
            payload = info.model_dump(mode="json")
            state = (payload["status"], json.dumps(payload["progress"]),
                     payload["cancel_requested"])
            if info.status in FINISHED:
                yield _sse("end", payload)
                return
            if time.monotonic() - start > limit:
                yield _sse("timeout", payload)
                return
            if state != last:
                yield _sse("progress", payload)
                last, beat = state, time.monotonic()
            elif time.monotonic() - beat > heartbeat:
                yield b": keep-alive\n\n"
                beat = time.monotonic()
            await asyncio.sleep(interval)
            try:
                info = await run_in_threadpool(store.get, job_id)
            except JobNotFound:
                yield _sse("deleted", {"id": job_id, "status": "deleted"})
                return

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})
