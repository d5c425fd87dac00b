"""The FastAPI application of the optimization service: ``create_app()``.

The app owns a :class:`~relocate.jobs.JobStore` and a :class:`~relocate.jobs.Runner`
for its lifetime (opened and started at startup, stopped at shutdown). Every error is
answered as JSON ``{"detail": message, "errors": [{"loc", "msg"}]}``. Only the client's
input is a 4xx (a ValueError, pydantic ValidationError or SpecError raised while checking
it); any other exception is our bug and gives a 500 with its type and an ``error_id``,
never a traceback: that goes to the log, under the same id.
"""

from __future__ import annotations

import json
import logging
import secrets
import uuid
from collections.abc import Callable
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

import relocate
from relocate.jobs import JobNotFound, JobStateError, JobStore, Runner
from relocate.jobs.runner import TaskFunction
from relocate.systems import SpecError
from relocate.systems.loading import input_path, split_cross_ref

from . import ui
from .routes import health, jobs, systems
from .settings import LimitExceeded, Settings

__all__ = ["create_app", "DESCRIPTION", "OPEN_PATHS"]

log = logging.getLogger("relocate.api")

DESCRIPTION = """\
Design feedforward control of flexible manipulators: submit an optimization of the
system output (Gamma or weights) or an inversion, follow its progress, fetch the result
and its figures. Jobs are kept in a durable store and survive restarts.

When the server has a token (`RELOCATE_TOKEN`), send `Authorization: Bearer <token>`
with every request but `GET /health`.
"""


def _error(status_code: int, detail: str, errors: list[dict[str, str]] | None = None,
           headers: dict[str, str] | None = None) -> JSONResponse:
    body: dict[str, Any] = {"detail": detail}
    if errors is not None:
        body["errors"] = errors
    return JSONResponse(body, status_code=status_code, headers=headers)


def _loc(parts) -> str:
    return ".".join(str(p) for p in parts) or "(root)"


async def _validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = []
    for e in exc.errors():
        parts = tuple(e.get("loc", ()))
        if parts[:1] == ("body",) and exc.body is not None:  # the input's own path
            path = input_path(parts[1:], exc.body, e.get("type"))
            loc = f"body.{path}" if path else "body"
        else:
            loc = _loc(parts)
        loc, msg = split_cross_ref(loc, str(e.get("msg", "invalid")))
        if e.get("type") == "json_invalid":
            parts = tuple(e.get("loc", ()))
            where = f" at position {parts[-1]}" if len(parts) > 1 else ""
            reason = (e.get("ctx") or {}).get("error", "")
            loc = "body"
            msg = f"malformed JSON{where}{': ' + str(reason) if reason else ''}"
        errors.append({"loc": loc, "msg": msg})
    head = "; ".join(f"{e['loc']}: {e['msg']}" for e in errors[:3])
    more = f" (and {len(errors) - 3} more)" if len(errors) > 3 else ""
    return _error(422, f"invalid request: {head}{more}", errors)


async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    detail = exc.detail if isinstance(exc.detail, str) else json.dumps(exc.detail)
    if exc.status_code == 400 and detail == "There was an error parsing the body":
        return _error(422, "malformed request body: not JSON text (UTF-8)",
                      [{"loc": "body", "msg": "not JSON text (UTF-8)"}])
    if exc.status_code == 404 and detail == "Not Found":
        detail = f"no such endpoint: {request.url.path}"
    headers = dict(getattr(exc, "headers", None) or {})
    if exc.status_code == 405:
        allowed = _allowed_methods(request)
        headers["Allow"] = ", ".join(allowed)
        detail = (f"method {request.method} is not allowed on {request.url.path}; "
                  f"allowed: {', '.join(allowed)}")
    return _error(exc.status_code, detail, headers=headers or None)


def _allowed_methods(request: Request) -> list[str]:
    """Every method of every route matching the request's path (Starlette's own Allow
    header names only those of the first route that matched)."""
    methods: set[str] = set()
    scope = {**request.scope, "method": "__none__"}
    for route in request.app.router.routes:
        if route.matches(scope)[0] != Match.NONE and getattr(route, "methods", None):
            methods |= set(route.methods)
    if "GET" in methods:
        methods.add("HEAD")
    return sorted(methods)


async def _not_found(request: Request, exc: JobNotFound) -> JSONResponse:
    return _error(404, str(exc))


async def _state_error(request: Request, exc: JobStateError) -> JSONResponse:
    return _error(409, str(exc))


async def _limit_error(request: Request, exc: LimitExceeded) -> JSONResponse:
    return _error(422, f"{exc.loc}: {exc}", [{"loc": exc.loc, "msg": str(exc)}])


async def _spec_error(request: Request, exc: SpecError) -> JSONResponse:
    errors = [{"loc": loc, "msg": msg} for loc, msg in exc.errors]
    head = "; ".join(f"{e['loc']}: {e['msg']}" for e in errors[:3])
    return _error(422, f"invalid manipulator spec: {head}", errors)


def new_error_id() -> str:
    """A short random id tying a 500 answer to its traceback in the server log."""
    return uuid.uuid4().hex[:12]


async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    """A bug of ours, not the client's: 500 with an error id; the traceback goes to the
    log under the same id (never to the client)."""
    error_id = new_error_id()
    log.error("error id %s: unhandled %s on %s %s", error_id, type(exc).__name__,
              request.method, request.url.path, exc_info=exc)
    body = {"detail": f"internal error ({type(exc).__name__}), error id {error_id}; the "
                      "server log has the details", "error_id": error_id}
    return JSONResponse(body, status_code=500)


class BodyLimitMiddleware:
    """Refuse request bodies larger than ``max_bytes`` with a 422 naming the limit.

    The body is read (at most ``max_bytes + 1`` bytes of it) before the application sees
    it, whether or not the client announced its length."""

    def __init__(self, app: ASGIApp, max_bytes: int):
        self.app = app
        self.max_bytes = int(max_bytes)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope.get("headers") or []).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.max_bytes:
            await self._refuse(scope, receive, send, int(declared))
            return
        chunks, size, more = [], 0, True
        while more:
            message = await receive()
            if message["type"] != "http.request":  # disconnected
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                await self._refuse(scope, receive, send, None)
                return
            chunks.append(chunk)
            more = message.get("more_body", False)
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _refuse(self, scope: Scope, receive: Receive, send: Send,
                      size: int | None) -> None:
        got = f"of {size} bytes " if size is not None else ""
        response = _error(
            422,
            f"request body {got}exceeds the limit of {self.max_bytes} bytes",
            [{"loc": "body", "msg": f"larger than {self.max_bytes} bytes"}])
        await response(scope, receive, send)


#: paths open without the token: liveness, and the API description with its viewers
OPEN_PATHS = frozenset({"/health", "/openapi.json", "/docs", "/docs/oauth2-redirect",
                        "/redoc"}) | ui.PUBLIC_PATHS  # the dashboard asks for the token


class TokenMiddleware:
    """Answer 401 to every request without ``Authorization: Bearer <token>``, except on
    OPEN_PATHS, before anything else looks at it (routing, body parsing): without the
    token a client learns nothing, not even whether a path exists or a body is valid.
    The routes check the token again (``api.deps.require_token``), which also documents
    the scheme in OpenAPI."""

    def __init__(self, app: ASGIApp, token: str):
        self.app = app
        self.expected = f"Bearer {token}".encode()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["path"] in OPEN_PATHS:
            await self.app(scope, receive, send)
            return
        given = dict(scope.get("headers") or []).get(b"authorization")
        if given is not None and secrets.compare_digest(given, self.expected):
            await self.app(scope, receive, send)
            return
        response = _error(401, "missing bearer token" if given is None
                          else "invalid bearer token", headers={"WWW-Authenticate": "Bearer"})
        await response(scope, receive, send)


def create_app(settings: Settings | None = None, task: TaskFunction | None = None,
               validate: Callable[[dict], None] | None = None) -> FastAPI:
    """Build the service.

    Parameters
    ----------
    settings : service settings; default from the environment (``RELOCATE_*``)
    task : the computation run for each job; default :func:`relocate.tasks.run_task`
        (tests of the queue logic may pass a small function of their own)
    validate : the check of a request before it is stored (raises ValueError with the
        message for the client: a 422; any other exception is a 500 with an error id);
        default :func:`relocate.tasks.validate_request`

    Returns
    -------
    FastAPI
        The application; its store and runner start with it (lifespan) and are then
        ``app.state.store`` and ``app.state.runner``.
    """
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        store = JobStore(settings.db)
        runner = Runner(store, concurrency=settings.workers, task=task,
                        max_crashes=settings.max_crashes)
        runner.start()
        app.state.store, app.state.runner = store, runner
        log.info("relocate service: store %s (schema %d), %d worker(s)", store.path,
                 store.schema_version, settings.workers)
        try:
            yield
        finally:
            runner.stop()
            store.close()

    app = FastAPI(
        title=settings.title,
        version=relocate.__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        separate_input_output_schemas=False,
        generate_unique_id_function=lambda route: route.name,
    )
    app.state.settings = settings
    app.state.validate = validate
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(JobNotFound, _not_found)
    app.add_exception_handler(JobStateError, _state_error)
    app.add_exception_handler(LimitExceeded, _limit_error)
    app.add_exception_handler(SpecError, _spec_error)
    app.add_exception_handler(Exception, _unexpected)
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes)
    if settings.token is not None:  # outermost: runs first
        app.add_middleware(TokenMiddleware, token=settings.token.get_secret_value())
    app.include_router(health.router)
    app.include_router(systems.router)
    app.include_router(jobs.router)
    app.include_router(ui.router)
    return app
