"""Routers of the service, one per resource: health, systems, jobs."""

from __future__ import annotations

from typing import Any

from relocate.jobs.models import ErrorResponse

__all__ = ["error_responses"]

_WHY = {
    401: "missing or wrong bearer token",
    404: "no such job or artifact",
    409: "the job is not in a state that allows this",
    422: "invalid request (malformed JSON, wrong types, unknown preset, a limit exceeded)",
}


def error_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` for the error codes of a route (all ErrorResponse JSON)."""
    return {code: {"model": ErrorResponse, "description": _WHY[code]} for code in codes}
