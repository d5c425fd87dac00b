"""Dependencies of the routes, as ``Annotated`` aliases: the settings, the job store,
the runner, and the bearer-token check."""

from __future__ import annotations

import json
import secrets
from typing import Annotated

from fastapi import Body, Depends, HTTPException, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from pydantic import BaseModel, ValidationError

from relocate.jobs import JobRequest, JobStore, Runner

from .settings import Settings

__all__ = ["SettingsDep", "StoreDep", "RunnerDep", "require_token", "TokenDep",
           "strict_json", "JobRequestDep"]


def get_settings(request: Request) -> Settings:
    """The settings the application was created with."""
    return request.app.state.settings


def get_store(request: Request) -> JobStore:
    """The job store of the running application."""
    return request.app.state.store


def get_runner(request: Request) -> Runner:
    """The job runner of the running application."""
    return request.app.state.runner


_bearer = HTTPBearer(auto_error=False, description="the token of RELOCATE_TOKEN")


def require_token(
    settings: Annotated[Settings, Depends(get_settings)],
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """Check ``Authorization: Bearer <token>`` when the service has a token (401 else).

    The comparison takes constant time, so the answer's timing tells nothing about the
    token."""
    if settings.token is None:
        return
    expected = settings.token.get_secret_value().encode()
    given = credentials.credentials.encode() if credentials else b""
    if credentials is None or not secrets.compare_digest(given, expected):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "missing bearer token" if credentials is None else "invalid bearer token",
            headers={"WWW-Authenticate": "Bearer"})


async def strict_json(request: Request, model: type[BaseModel]) -> BaseModel:
    """The request body validated as ``model`` in pydantic's strict JSON mode.

    FastAPI's own validation converts loosely (``"12"`` to 12, ``0`` to False); a JSON
    API should answer such values with 422, so bodies are validated again strictly
    (JSON numbers for numbers, ``true``/``false`` for booleans; lists for tuples)."""
    body = await request.body()
    try:
        return model.model_validate_json(body, strict=True)
    except ValidationError as exc:
        try:  # the document, so that the error paths are those of the input
            data = json.loads(body)
        except ValueError:
            data = None
        raise RequestValidationError(
            [{**e, "loc": ("body", *e["loc"])} for e in exc.errors(include_url=False)],
            body=data) from exc


_SMALLEST_JOB = {"kind": "optimize", "system": "serial",
                 "options": {"particles": 12, "iterations": 4, "seed": 3}}


async def strict_job_request(
    request: Request,
    job: Annotated[JobRequest, Body(openapi_examples={
        "smallest": {"summary": "the smallest optimization", "value": _SMALLEST_JOB}})],
) -> JobRequest:
    """The submitted JobRequest, validated strictly (see strict_json)."""
    return await strict_json(request, JobRequest)


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[JobStore, Depends(get_store)]
RunnerDep = Annotated[Runner, Depends(get_runner)]
TokenDep = Depends(require_token)
JobRequestDep = Annotated[JobRequest, Depends(strict_job_request)]
