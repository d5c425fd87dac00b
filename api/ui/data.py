"""The data behind the dashboard's pages, shaped from the job store.

Everything here reads: the store's rows, a job's ``result.json`` (through the store) and
fixed file names of the job's own folder (``checkpoint.json`` while a job runs,
``errors.csv`` of a finished job). No path comes from the client; job ids are looked
up in the store first (JobNotFound otherwise).
"""

from __future__ import annotations

import csv
import json
import math
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Any

from relocate.jobs import FINISHED, JobInfo, JobStateError, JobStatus, JobStore
from relocate.report import to_jsonable

__all__ = ["system_name", "list_jobs", "job_view", "end_effector_errors", "series",
           "ErrorsUnavailable", "SORT_KEYS"]

#: orders the jobs list knows: newest first (the API's), and by best f
SORT_KEYS = ("created", "best_cost")
#: the most points a time series is sent with (e(t) has one per millisecond)
MAX_POINTS = 400


class ErrorsUnavailable(LookupError):
    """The job has no end-effector error history (answered with 409 and the reason)."""


def system_name(request: dict[str, Any]) -> str:
    """The name of a request's system: the preset's, or the inline spec's ``name``."""
    system = request.get("system", "serial")
    if isinstance(system, dict):
        return str(system.get("name") or "(inline spec)")
    return str(system)


def _result(store: JobStore, info: JobInfo) -> dict[str, Any] | None:
    if info.status != JobStatus.succeeded:
        return None
    try:
        return store.result(info.id)
    except (JobStateError, ValueError):
        return None


def _row(store: JobStore, info: JobInfo, with_result: bool) -> dict[str, Any]:
    data = info.model_dump(mode="json")
    data["system"] = system_name(info.request)
    data["verdict"] = None
    if with_result:
        result = _result(store, info)
        if result is not None:
            data["verdict"] = result.get("verdict")
            if data["progress"].get("best_cost") is None and result.get("best_cost") is not None:
                data["progress"]["best_cost"] = result.get("best_cost")
    return data


def list_jobs(store: JobStore, status: JobStatus | None = None, system: str | None = None,
              sort: str = "created", descending: bool | None = None, limit: int = 20,
              offset: int = 0) -> dict[str, Any]:
    """A page of jobs for the jobs list: filtered by status and system name, sorted
    newest first (``created``) or by best f (``best_cost``, smallest first, jobs without
    a value last), each with its system name and zero-dynamics verdict.

    Returns ``{"items", "total", "limit", "offset", "systems", "sort"}``; ``systems`` is
    every system name in the store (for the filter's choices)."""
    if sort not in SORT_KEYS:
        raise ValueError(f"sort must be one of {', '.join(SORT_KEYS)}, not {sort!r}")
    everything, _ = store.list(None, limit=10**9)
    systems = sorted({system_name(j.request) for j in everything})
    jobs = [j for j in everything if (status is None or j.status == status)
            and (system is None or system_name(j.request) == system)]
    if sort == "best_cost":
        desc = bool(descending)
        valued = [j for j in jobs if j.progress.best_cost is not None]
        rest = [j for j in jobs if j.progress.best_cost is None]
        valued.sort(key=lambda j: j.progress.best_cost, reverse=desc)
        jobs = valued + rest
    elif descending is False:
        jobs = jobs[::-1]
    page = jobs[offset:offset + limit]
    return {"items": [_row(store, j, True) for j in page], "total": len(jobs),
            "limit": limit, "offset": offset, "systems": systems, "sort": sort}


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # not written yet, or being replaced
    return data if isinstance(data, dict) else None


def _history(items: list[dict[str, Any]] | None) -> list[dict[str, Any]]:
    out = []
    for h in items or []:
        if isinstance(h, dict) and "iteration" in h:
            out.append({"iteration": h.get("iteration"), "best_cost": h.get("best_cost"),
                        "feasible_fraction": h.get("feasible_fraction")})
    return out


def _parameter_rows(result: dict[str, Any], mask: list | None) -> list[dict[str, Any]]:
    """The design as table rows: name, value, reference (geometric Gamma entry, or the
    exact output's weight 1), lower and upper bound."""
    params = result.get("best_parameters")
    bounds = result.get("bounds") or {}
    lower, upper = bounds.get("lower") or [], bounds.get("upper") or []

    def at(seq, k):
        return seq[k] if k < len(seq) else None

    if params is None:  # an inversion: the output it used
        gamma = result.get("Gamma") or result.get("gamma")
        rows = []
        if isinstance(gamma, list):
            for i, line in enumerate(gamma):
                for j, v in enumerate(line):
                    rows.append({"name": f"Gamma[{i + 1},{j + 1}]", "value": v,
                                 "reference": None, "lower": None, "upper": None})
        for k, v in enumerate(result.get("weights") or []):
            rows.append({"name": f"w{k + 1}", "value": v, "reference": None,
                         "lower": None, "upper": None})
        return rows
    geometric = result.get("gamma_geometric")
    if result.get("parameters") == "weights" or geometric is None:
        return [{"name": f"w{k + 1}", "value": v, "reference": 1.0, "lower": at(lower, k),
                 "upper": at(upper, k)} for k, v in enumerate(params)]
    cells = []
    for i, line in enumerate(geometric):
        for j, g in enumerate(line):
            selected = mask[i][j] if mask is not None else g != 0
            if selected:
                cells.append((i, j, g))
    if len(cells) != len(params):  # cannot place them: list them in order
        cells = [(None, k, None) for k in range(len(params))]
    rows = []
    for k, ((i, j, g), v) in enumerate(zip(cells, params, strict=True)):
        name = f"Gamma[{i + 1},{j + 1}]" if i is not None else f"p{k + 1}"
        rows.append({"name": name, "value": v, "reference": g, "lower": at(lower, k),
                     "upper": at(upper, k)})
    return rows


def _eigenvalue_sets(result: dict[str, Any]) -> dict[str, list]:
    names = {"eigenvalues": "optimum" if result.get("best_parameters") is not None
             else "output", "eigenvalues_geometric": "geometric",
             "eigenvalues_rigid": "rigid (w = 0)", "eigenvalues_exact": "exact (w = 1)"}
    return {label: result[key] for key, label in names.items()
            if isinstance(result.get(key), list)}


def job_view(store: JobStore, job_id: str) -> dict[str, Any]:
    """Everything the job page shows, for a job in any state: the job (as in
    ``GET /jobs/{id}`` with its system name and verdict), the convergence history (from
    the result, or from the checkpoint while the job runs), the eigenvalue sets of the
    zero dynamics, the design as a table against its references and bounds, and a
    summary of the result (best f, verdict, margin, stop reason, seconds, options), and
    the desired path with the machine at its start and end (``drawing``, or None)."""
    info = store.get(job_id)
    job = _row(store, info, False)
    result = _result(store, info)
    folder = store.folder(job_id)
    checkpoint = _read_json(folder / "checkpoint.json")
    mask = ((checkpoint or {}).get("meta") or {}).get("mask")
    view: dict[str, Any] = {"job": job, "history": [], "eigenvalues": {}, "parameters": [],
                            "summary": None, "drawing": None}
    if result is not None:
        job["verdict"] = result.get("verdict")
        view["history"] = _history(result.get("history"))
        view["eigenvalues"] = _eigenvalue_sets(result)
        view["parameters"] = _parameter_rows(result, mask)
        view["drawing"] = result.get("drawing") if isinstance(result.get("drawing"),
                                                               dict) else None
        view["summary"] = {k: result.get(k) for k in (
            "best_cost", "verdict", "margin", "stopped", "iterations_run", "seconds",
            "options", "max_e_inverse_m", "max_e_abs_m", "status", "message", "method",
            "output", "version")}
    elif checkpoint is not None:
        view["history"] = _history(checkpoint.get("history"))
    return to_jsonable(view)


# ------------------------------------------------------------------ e(t)
_cache: OrderedDict[tuple[str, str], dict[str, Any]] = OrderedDict()
_cache_lock = threading.Lock()
_CACHE_SIZE = 32


def _thin(columns: dict[str, list[float]], n: int = MAX_POINTS) -> dict[str, list[float]]:
    length = len(columns["t"])
    if length <= n:
        return columns
    step = math.ceil(length / n)
    idx = list(range(0, length, step))
    if idx[-1] != length - 1:
        idx.append(length - 1)
    # keep each column's largest magnitude, which the thinning could drop
    for values in columns.values():
        k = max(range(length), key=lambda i: abs(values[i]))
        if k not in idx:
            idx.append(k)
    idx.sort()
    return {name: [values[i] for i in idx] for name, values in columns.items()}


def _from_csv(path: Path) -> dict[str, list[float]]:
    """The columns t, e_ip, e_op, e_abs of a job's errors.csv (relocate.tasks)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or not {"t", "e_ip", "e_op", "e_abs"} <= set(rows[0]):
        raise ErrorsUnavailable("errors.csv has no error columns")
    return {name: [float(r[name]) for r in rows] for name in ("t", "e_ip", "e_op", "e_abs")}


def end_effector_errors(store: JobStore, job_id: str) -> dict[str, Any]:
    """The end-effector errors e_ip, e_op, e_abs (m) against time t (s) of a succeeded
    job, thinned to at most MAX_POINTS points (each column's extreme kept).

    They come from the job's ``errors.csv`` (relocate.tasks writes it beside
    ``error.png``: an inversion's simulation when it was verified, else its inverse
    model; an optimization's best output by classical inversion), kept in memory for the
    last few jobs. Raises ErrorsUnavailable with the reason."""
    info = store.get(job_id)
    if info.status != JobStatus.succeeded:
        raise ErrorsUnavailable(f"job {job_id} is {info.status.value}: no errors yet"
                                if info.status not in FINISHED
                                else f"job {job_id} is {info.status.value}: it has no result")
    key = (str(store.path), job_id)
    with _cache_lock:
        if key in _cache:
            _cache.move_to_end(key)
            return _cache[key]
    result = store.result(job_id)
    csv_path = store.folder(job_id) / "errors.csv"
    if not csv_path.is_file() or csv_path.is_symlink():
        raise ErrorsUnavailable("this job has no end-effector error history (errors.csv)")
    cols = _from_csv(csv_path)
    source = (f"{result['errors_source']} (errors.csv)" if "errors_source" in result else
              "inverse model of the best output, classical inversion (errors.csv)")
    data = to_jsonable({"source": source, **_thin(cols),
                     "max": {k: max(abs(v) for v in cols[k]) for k in
                             ("e_ip", "e_op", "e_abs")}})
    with _cache_lock:
        _cache[key] = data
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return data


# ------------------------------------------------------------------ series
def _canonical(request: dict[str, Any]) -> str:
    return json.dumps(request, sort_keys=True, separators=(",", ":"))


def _label(request: dict[str, Any]) -> str:
    o = request.get("options") or {}
    head = f"{request.get('kind', 'optimize')} {system_name(request)}"
    if request.get("kind", "optimize") == "optimize":
        return (f"{head} {request.get('parameters', 'gamma')}, {o.get('particles')} x "
                f"{o.get('iterations')}, seed {o.get('seed')}")
    out = request.get("output")
    return f"{head} {out if isinstance(out, str) else 'given output'}, {request.get('method')}"


def series(store: JobStore, min_runs: int = 2) -> list[dict[str, Any]]:
    """Repeated runs of one configuration (a nightly config entry submits the same
    request every night): the succeeded jobs grouped by identical request, each group
    with at least ``min_runs`` jobs, as ``{"label", "request", "points"}`` with one point
    ``{"id", "date", "best_cost", "verdict"}`` per job in order of finishing."""
    jobs, _ = store.list(JobStatus.succeeded, limit=10**9)
    groups: dict[str, list[JobInfo]] = {}
    for j in jobs:
        groups.setdefault(_canonical(j.request), []).append(j)
    out = []
    for items in groups.values():
        if len(items) < min_runs:
            continue
        items.sort(key=lambda j: j.finished_at or j.created_at)
        points = []
        for j in items:
            result = _result(store, j) or {}
            points.append({"id": j.id, "date": j.finished_at, "best_cost":
                           result.get("best_cost", j.progress.best_cost),
                           "verdict": result.get("verdict")})
        out.append({"label": _label(items[0].request), "request": items[0].request,
                    "points": points})
    out.sort(key=lambda s: s["label"])
    return to_jsonable(out)
