"""The web dashboard at ``/ui``: jobs list, job page, compare, submit.

One HTML page with plain JavaScript and CSS (``api/ui/static``; no CDN, no charting
library: the charts are SVG drawn by ``app.js``). The page and its two static files are
open without the token (:data:`PUBLIC_PATHS`), so that the page can ask for it; every
call the page makes goes to the token-protected API (``/jobs``, ``/systems``) or to the
dashboard's read-only JSON endpoints below (``/ui/api/...``, token-protected too):

- ``GET /ui/api/jobs``: the jobs list, filtered by status and system, sorted by best f;
- ``GET /ui/api/jobs/{id}/view``: what the job page shows (history, eigenvalues,
  parameter table);
- ``GET /ui/api/jobs/{id}/errors``: the end-effector errors against time;
- ``GET /ui/api/series``: repeated runs of one request (nightly) as series of best f;
- ``GET /ui/api/jobs/{id}/methods``: a compare job's methods side by side (the view
  ``#/methods/<id>``, ``static/methods.js``).

The dashboard's routes are not part of the OpenAPI description of the service.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import FileResponse, HTMLResponse

from relocate.jobs import JobStatus

from ..deps import StoreDep, TokenDep
from . import data, methods

__all__ = ["router", "PUBLIC_PATHS", "STATIC"]

STATIC = Path(__file__).parent / "static"
#: the static files served, by name, with their media types
_FILES = {"app.js": "text/javascript; charset=utf-8", "app.css": "text/css; charset=utf-8",
          "favicon.svg": "image/svg+xml", "methods.js": "text/javascript; charset=utf-8"}
#: paths the token middleware lets through: the page and its static files only
PUBLIC_PATHS = frozenset({"/ui", "/ui/", *(f"/ui/static/{n}" for n in _FILES)})

#: the page's security headers: nothing but this origin, no framing
_HEADERS = {"Content-Security-Policy": "default-src 'self'; img-src 'self' blob: data:; "
                                       "style-src 'self'; script-src 'self'; "
                                       "frame-ancestors 'none'; form-action 'self'",
            "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer",
            "Cache-Control": "no-cache"}

router = APIRouter(include_in_schema=False)
api = APIRouter(prefix="/ui/api", dependencies=[TokenDep], include_in_schema=False)


@router.get("/ui", response_class=HTMLResponse)
@router.get("/ui/", response_class=HTMLResponse)
def page(request: Request) -> HTMLResponse:
    """The dashboard's single page (its views are chosen by the URL's ``#`` part); its
    static files are named under the app's root path (a proxy's prefix)."""
    root = request.scope.get("root_path", "").rstrip("/")
    html = (STATIC / "index.html").read_text(encoding="utf-8")
    return HTMLResponse(html.replace('"/ui/static/', f'"{root}/ui/static/'),
                        headers=_HEADERS)


@router.get("/ui/static/{name}")
def static(name: str) -> FileResponse:
    """One of the dashboard's static files (``app.js``, ``app.css``, ``favicon.svg``)."""
    if name not in _FILES:
        raise HTTPException(404, f"no static file {name!r}")
    return FileResponse(STATIC / name, media_type=_FILES[name], headers=_HEADERS)


@api.get("/jobs")
def ui_jobs(
    store: StoreDep,
    status: Annotated[JobStatus | None, Query()] = None,
    system: Annotated[str | None, Query(max_length=200)] = None,
    sort: Annotated[str, Query(pattern="^(created|best_cost)$")] = "created",
    order: Annotated[str | None, Query(pattern="^(asc|desc)$")] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 20,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
) -> dict:
    """A page of the jobs list: each job as in ``GET /jobs/{id}`` plus its ``system``
    name and zero-dynamics ``verdict``; filtered by ``status`` and ``system``, sorted
    newest first (``sort=created``) or by best f (``sort=best_cost``, smallest first;
    ``order=desc`` reverses). ``total`` counts the matching jobs, ``systems`` names every
    system in the store."""
    descending = None if order is None else order == "desc"
    return data.list_jobs(store, status, system or None, sort, descending, limit, offset)


@api.get("/jobs/{job_id}/view")
def ui_job_view(job_id: str, store: StoreDep) -> dict:
    """What the job page shows: the job, its convergence history (from the checkpoint
    while it runs), the eigenvalue sets of the zero dynamics, the design against its
    references and bounds, a summary of the result. 404 for an unknown job."""
    return data.job_view(store, job_id)


@api.get("/jobs/{job_id}/errors")
def ui_job_errors(job_id: str, store: StoreDep) -> dict:
    """The end-effector errors ``e_ip``, ``e_op``, ``e_abs`` (m) against ``t`` (s) of a
    succeeded job, with their ``source`` and largest magnitudes ``max``; 409 with the
    reason when the job has none (not finished, failed, or no inverse model)."""
    try:
        return data.end_effector_errors(store, job_id)
    except data.ErrorsUnavailable as exc:
        raise HTTPException(409, str(exc)) from exc


@api.get("/jobs/{job_id}/methods")
def ui_job_methods(job_id: str, store: StoreDep) -> dict:
    """A compare job's methods side by side: its rows, the standing of relocation
    against the OCP and every method's e_abs(t); 409 with the reason for a job that is
    not a succeeded compare job."""
    try:
        return methods.compare_methods(store, job_id)
    except data.ErrorsUnavailable as exc:
        raise HTTPException(409, str(exc)) from exc


@api.get("/series")
def ui_series(store: StoreDep) -> list[dict]:
    """Repeated runs of the same request (what a nightly config submits every night):
    one series per request with two or more succeeded jobs, best f per job by date."""
    return data.series(store)


router.include_router(api)
