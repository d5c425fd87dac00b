"""The data of the dashboard's methods view (``#/methods/<id>``): a ``compare`` job's
rows and every method's e_abs(t), side by side.

It reads the job's ``result.json`` (through the store) and the fixed file names
``<method>.csv`` of its own folder for the methods the result lists (the names of
relocate.baselines.compare.METHODS only); no path comes from the client.
"""

from __future__ import annotations

import csv
from typing import Any

from relocate.jobs import JobStateError, JobStatus, JobStore

from .data import ErrorsUnavailable, _thin

__all__ = ["compare_methods", "METHOD_NAMES"]

#: the CSV names a compare job's folder may hold (relocate.baselines.compare.METHODS)
METHOD_NAMES = ("rigid", "zv", "zvd", "ei", "relocation", "exact", "ocp")


def _series(path) -> dict[str, list[float]] | None:
    """t and e_abs (the project's simulation with the PID) of a method's CSV."""
    try:
        with path.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except FileNotFoundError:
        return None
    if not rows or "e_abs" not in rows[0]:
        return None
    return _thin({"t": [float(r["t"]) for r in rows],
                  "e_abs": [float(r["e_abs"]) for r in rows]})


def compare_methods(store: JobStore, job_id: str) -> dict[str, Any]:
    """A succeeded compare job's ``rows`` (relocate.baselines.compare.ROW_KEYS and the
    method's extras), ``standing`` (relocation against the OCP), ``system``,
    ``kinematics`` and per method ``series`` (t, e_abs, thinned). ErrorsUnavailable
    (409) for a job that is not a succeeded compare job."""
    info = store.get(job_id)
    if info.kind != "compare":
        raise ErrorsUnavailable(f"job {job_id} is a {info.kind!r} job, not 'compare'")
    if info.status != JobStatus.succeeded:
        raise ErrorsUnavailable(f"job {job_id} is {info.status.value}: no comparison yet")
    try:
        result = store.result(job_id)
    except (JobStateError, ValueError) as exc:
        raise ErrorsUnavailable(f"job {job_id} has no result: {exc}") from exc
    folder = store.folder(job_id)
    series = {}
    for row in result.get("rows", []):
        m = row.get("method")
        if m in METHOD_NAMES and row.get("csv") == f"{m}.csv":
            s = _series(folder / f"{m}.csv")
            if s is not None:
                series[m] = s
    return {"job": info.model_dump(mode="json"), "system": result.get("system"),
            "kinematics": result.get("kinematics"), "rows": result.get("rows", []),
            "standing": result.get("standing"), "series": series}
