"""What a nightly run compares with the previous one: the criterion, the errors, the
verdict and the status of every job, and the model each result was computed on."""

from __future__ import annotations

import math
from typing import Any

from .config import DEFAULT_TOLERANCE

__all__ = ["cost_of", "metrics_of", "verdict_of", "model_of", "model_changes",
           "compare_reports", "METRICS", "MODEL_FIELDS"]


def cost_of(result: dict[str, Any] | None) -> float | None:
    """The criterion value of a result: ``best_cost`` of an optimization, else the
    maximum end-effector error ``max_e_abs_m`` of an inversion."""
    if not result:
        return None
    for key in ("best_cost", "max_e_abs_m"):
        value = result.get(key)
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    case = result.get("case")
    return cost_of(case) if isinstance(case, dict) else None


#: the numbers of a result compared night to night (m; larger is worse): the criterion
#: of an optimization, the inverse model's and the simulation's end-effector errors, and
#: for a ``verify`` job the independent engine's errors and their gap to the prediction
METRICS = ("best_cost", "max_e_inverse_m", "max_e_abs_m", "engine_open_loop_m",
           "engine_pid_m", "engine_gap_m")


def metrics_of(result: dict[str, Any] | None) -> dict[str, Any]:
    """What the nightly comparison looks at in a result, for every kind of job: the
    result's ``status`` (an inversion's ``ok``, ``diverged``, ...; None for an
    optimization) and each of :data:`METRICS` (None when the result has no finite value
    for it). An inversion case nested under ``case`` counts as the result."""
    result = result or {}
    case = result.get("case") if isinstance(result.get("case"), dict) else {}
    source = {**case, **result}
    status = source.get("status")
    out: dict[str, Any] = {"status": status if isinstance(status, str) else None}
    for key in METRICS:
        value = source.get(key)
        ok = (isinstance(value, int | float) and not isinstance(value, bool)
              and math.isfinite(value))
        out[key] = float(value) if ok else None
    return out


def verdict_of(result: dict[str, Any] | None) -> Any:
    """The verdict of a result (of the zero dynamics, or of an inversion case)."""
    if not result:
        return None
    if "verdict" in result:
        return result["verdict"]
    case = result.get("case")
    return case.get("verdict") if isinstance(case, dict) else None


#: the fields of a result's fidelity note (relocate.plant.Plant.fidelity_note) that name
#: the model it was computed on
MODEL_FIELDS = ("kinematics", "reduction", "shape_functions", "elastic_coordinates",
                "reference")
#: relative change of the fidelity note's largest frequency error beyond rounding: the
#: same fields but another discretisation (elements, a part's data) is another model
_FREQUENCY_REL = 1e-6


def model_of(result: dict[str, Any] | None, version: str | None = None) -> dict | None:
    """The model a result was computed on: its fidelity note's MODEL_FIELDS, the largest
    relative frequency error against the unreduced model (``max_frequency_error``), and
    the relocate ``version`` that computed it (the result's, else ``version``). None
    for a result without a fidelity note (a failed job)."""
    note = (result or {}).get("fidelity")
    if not isinstance(note, dict):
        return None
    out: dict[str, Any] = {k: note.get(k) for k in MODEL_FIELDS}
    out["max_frequency_error"] = note.get("max_frequency_error")
    out["version"] = (result or {}).get("version") or version
    return out


def _model_differences(old: dict, new: dict) -> list[str]:
    diffs = [f"{k} {old.get(k)!r} -> {new.get(k)!r}" for k in MODEL_FIELDS
             if old.get(k) != new.get(k)]
    a, b = old.get("max_frequency_error"), new.get("max_frequency_error")
    if (a is None) != (b is None) or (a is not None and abs(b - a) > _FREQUENCY_REL * abs(a)):
        diffs.append(f"max_frequency_error {a!r} -> {b!r}")
    return diffs


def model_changes(current: dict[str, Any], previous: dict[str, Any]) -> list[str]:
    """The jobs of ``current`` whose model differs from ``previous``'s (one line each,
    naming the fields that changed and both versions). A version alone is no change of
    model: the same model on new code is what the regressions compare. Jobs without a
    recorded model (failed, or a report from before the models were recorded) are not
    compared."""
    before = {j["name"]: j for j in previous.get("jobs", [])}
    out = []
    for job in current.get("jobs", []):
        was, now = (before.get(job["name"]) or {}).get("model"), job.get("model")
        if not was or not now:
            continue
        diffs = _model_differences(was, now)
        if diffs:
            out.append(f"{job['name']}: model changed ({'; '.join(diffs)}; version "
                       f"{was.get('version')} -> {now.get('version')})")
    return out


def compare_reports(current: dict[str, Any], previous: dict[str, Any],
                    tolerance: float = DEFAULT_TOLERANCE) -> list[str]:
    """The regressions of ``current`` against ``previous`` (one line each).

    Per job name present in both, for every kind of job:

    - a job that succeeded before and now fails;
    - a changed verdict (of the zero dynamics);
    - a result status that was ``ok`` and is not any more (an inversion that now
      diverges, fails or loses its simulation);
    - a metric (``best_cost``, ``max_e_inverse_m``, ``max_e_abs_m`` and the engine's
      ``engine_open_loop_m``, ``engine_pid_m``, ``engine_gap_m``, see metrics_of)
      larger than ``before * (1 + tolerance)`` (the job's own tolerance if it has one),
      or without a value now where it had one (unless the status change says why).

    A job whose model changed (model_changes) is not compared beyond its failure: its
    numbers describe another model, and the change is reported as such. Reports written
    before the metrics were recorded are compared by their ``cost`` (f) only. New or
    dropped jobs are not regressions, nor are improvements."""
    before = {j["name"]: j for j in previous.get("jobs", [])}
    changed = {line.split(":", 1)[0] for line in model_changes(current, previous)}
    out = []
    for job in current.get("jobs", []):
        old = before.get(job["name"])
        if old is None:
            continue
        name = job["name"]
        if old.get("status") == "succeeded" and job.get("status") != "succeeded":
            out.append(f"{name}: {job.get('status')} (succeeded before): {job.get('error')}")
            continue
        if (job.get("status") != "succeeded" or old.get("status") != "succeeded"
                or name in changed):
            continue
        if job.get("verdict") != old.get("verdict"):
            out.append(f"{name}: verdict changed from {old.get('verdict')!r} to "
                       f"{job.get('verdict')!r}")
        tol = job.get("tolerance")
        tol = tolerance if tol is None else tol
        was, now = old.get("metrics"), job.get("metrics")
        if was is None or now is None:  # a report from before the metrics: f only
            was, now = {"f": old.get("cost")}, {"f": job.get("cost")}
        status_lost = was.get("status") == "ok" and now.get("status") != "ok"
        if status_lost:
            out.append(f"{name}: status changed from 'ok' to {now.get('status')!r}")
        for key, f_old in was.items():
            if key == "status" or f_old is None:
                continue
            f_new = now.get(key)
            if f_new is None:
                if not status_lost:
                    out.append(f"{name}: {key} has no value now (it was {f_old:.6g})")
            elif f_new > f_old * (1 + tol) + 1e-15:
                worse = (f_new / f_old - 1) * 100 if f_old else float("inf")
                out.append(f"{name}: {key} = {f_new:.6g} is worse than {f_old:.6g} by "
                           f"{worse:.1f} % (tolerance {tol * 100:g} %)")
    return out
