"""Nightly runs: a fixed list of jobs, a dated report, and a comparison with the last one.

The config (YAML) names the jobs and the tolerance::

    tolerance: 0.05          # relative: a best f worse by more than 5 % is a regression
    jobs:
      - name: serial-gamma
        request: {kind: optimize, system: serial,
                  options: {particles: 12, iterations: 4, seed: 3}}

:func:`run_nightly` runs every job (in this process with :func:`relocate.tasks.run_task`,
or on a relocate server through :class:`relocate.client.Client`), writes
``<out>/<YYYY-MM-DD>/report.md``, ``report.json`` and each job's figures, and compares
with the newest earlier report in ``<out>``: a changed verdict, a failed job that
succeeded before, a result status that was ``ok`` and is not (an inversion that now
diverges or fails), or a metric (the criterion ``best_cost``, the errors
``max_e_inverse_m`` and ``max_e_abs_m``) worse than the previous one by more than the
tolerance is a regression, for every kind of job. An invert job with ``verify: true`` is
also replayed in the independent engine (kind ``verify``): its errors there and their gap
to the project's prediction (``engine_open_loop_m``, ``engine_pid_m``,
``engine_gap_m``) are compared the same way, so a growing gap is a regression.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import re
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

import relocate

from .jobs.models import JobRequest
from .report import to_jsonable

__all__ = ["NightlyConfig", "NightlyJob", "NightlyOutcome", "load_config", "run_nightly",
           "compare_reports", "previous_report", "cost_of", "metrics_of", "METRICS",
           "DEFAULT_TOLERANCE"]

#: relative tolerance on the criterion value f before a worse f counts as a regression
DEFAULT_TOLERANCE = 0.05
#: figures copied into the report
FIGURE_SUFFIXES = (".png", ".svg")
_DATE = re.compile(r"\d{4}-\d{2}-\d{2}")


class NightlyJob(BaseModel):
    """One job of the nightly list: a unique ``name`` (a folder of the report) and the
    request (as for ``POST /jobs``)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
    request: JobRequest
    tolerance: float | None = Field(None, ge=0, description="overrides the config's")
    verify: bool = Field(False, description="an invert job also replayed in the "
                         "independent engine (kind 'verify'): its errors and their gap to "
                         "the prediction are compared too")

    @model_validator(mode="after")
    def _verify_an_inversion(self):
        if self.verify:
            if self.request.kind == "optimize":
                raise ValueError("verify: true applies to an invert job")
            self.request = self.request.model_copy(update={"kind": "verify"})
        return self


class NightlyConfig(BaseModel):
    """The nightly config: the jobs and the relative tolerance on f."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    tolerance: float = Field(DEFAULT_TOLERANCE, ge=0)
    jobs: list[NightlyJob] = Field(min_length=1)

    @field_validator("jobs")
    @classmethod
    def _unique(cls, jobs):
        names = [j.name for j in jobs]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"job names must be unique: {', '.join(dupes)}")
        return jobs


def _inline_system_files(data, folder: Path):
    """A job's ``system_file: FILE`` (a spec file, relative to the config's folder) read
    into its request's ``system`` as an inline spec: the request stays data, as the
    service takes it."""
    from .systems import load_spec

    for job in (data or {}).get("jobs") or []:
        if isinstance(job, dict) and "system_file" in job:
            spec = load_spec(folder / str(job.pop("system_file")))
            job.setdefault("request", {})["system"] = spec.model_dump(mode="json")
    return data


def load_config(path: str | Path) -> NightlyConfig:
    """Read and validate a nightly config (YAML or JSON); ValueError names the problem. A
    job may name its machine by ``system_file`` (a spec file relative to the config),
    which is read into the request as an inline spec."""
    path = Path(path)
    try:
        data = _inline_system_files(yaml.safe_load(path.read_text()), path.parent)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from exc
    try:
        return NightlyConfig.model_validate(data)
    except ValidationError as exc:
        lines = "; ".join(f"{'.'.join(str(x) for x in e['loc'])}: {e['msg']}"
                          for e in exc.errors())
        raise ValueError(f"{path}: {lines}") from exc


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


@dataclass
class NightlyOutcome:
    """What a nightly run wrote and found."""

    folder: Path
    report: dict[str, Any]
    regressions: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    previous: Path | None = None

    @property
    def exit_code(self) -> int:
        """1 if a job regressed or failed, else 0."""
        return 1 if self.regressions or self.failures else 0

    def summary(self) -> str:
        """A few lines for the terminal."""
        lines = [f"nightly report: {self.folder / 'report.md'}"]
        for job in self.report["jobs"]:
            cost = job.get("cost")
            lines.append(f"  {job['name']}: {job['status']}"
                         + (f", f = {cost:.6g}" if cost is not None else "")
                         + (f", verdict {job['verdict']}" if job.get("verdict") else ""))
        lines.append(f"compared with: {self.previous}" if self.previous
                     else "no previous report to compare with")
        lines += [f"REGRESSION: {r}" for r in self.regressions]
        lines += [f"FAILED: {f}" for f in self.failures]
        if not self.regressions and not self.failures:
            lines.append("no regression")
        return "\n".join(lines)


def previous_report(out: Path, before: str) -> Path | None:
    """The newest ``<out>/<YYYY-MM-DD>/report.json`` dated before ``before``."""
    if not out.is_dir():
        return None
    dates = sorted(p.name for p in out.iterdir()
                   if p.is_dir() and _DATE.fullmatch(p.name) and p.name < before
                   and (p / "report.json").is_file())
    return out / dates[-1] / "report.json" if dates else None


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

    Reports written before the metrics were recorded are compared by their ``cost``
    (f) only. New or dropped jobs are not regressions, nor are improvements."""
    before = {j["name"]: j for j in previous.get("jobs", [])}
    out = []
    for job in current.get("jobs", []):
        old = before.get(job["name"])
        if old is None:
            continue
        name = job["name"]
        if old.get("status") == "succeeded" and job.get("status") != "succeeded":
            out.append(f"{name}: {job.get('status')} (succeeded before): {job.get('error')}")
            continue
        if job.get("status") != "succeeded" or old.get("status") != "succeeded":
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


def _run_local(request: dict[str, Any], workdir: Path) -> tuple[dict[str, Any], list[Path]]:
    from .tasks import run_task

    result = run_task(request, workdir)
    return result, sorted(workdir.iterdir())


def _run_remote(client, request: dict[str, Any], workdir: Path,
                progress: bool) -> tuple[dict[str, Any], list[Path]]:
    from .client import ApiError

    job_id = client.submit(request)
    job = client.wait(job_id, progress=progress)
    if job["status"] != "succeeded":
        raise ApiError(409, f"job {job_id} {job['status']}: {job.get('error')}")
    result = client.result(job_id)
    files = []
    for art in client.artifacts(job_id):
        if art["name"].endswith(FIGURE_SUFFIXES) or art["name"].endswith(".csv"):
            files.append(client.artifact(job_id, art["name"], workdir / art["name"]))
    return result, files


def run_nightly(config: NightlyConfig | str | Path, out: str | Path,
                server: str | None = None, token: str | None = None,
                date: dt.date | None = None, progress: bool = False,
                log: Callable[[str], None] | None = None) -> NightlyOutcome:
    """Run the nightly jobs, write the dated report and compare with the previous one.

    Parameters
    ----------
    config : a NightlyConfig or the path of its YAML file
    out : the reports folder; this run writes ``out/<date>/``
    server : a relocate server's URL; None runs the jobs in this process
    token : the server's bearer token
    date : the report's date (default: today, local time)
    progress : progress bars while waiting for server jobs
    log : called with one line per job as it finishes

    Returns
    -------
    NightlyOutcome
        The report folder, the report data, the regressions and failed jobs.
    """
    if not isinstance(config, NightlyConfig):
        config = load_config(config)
    out = Path(out)
    day = (date or dt.date.today()).isoformat()
    folder = out / day
    client = None
    if server:
        from .client import Client

        client = Client(server, token=token)
    jobs, failures = [], []
    folder.mkdir(parents=True, exist_ok=True)
    try:
        for job in config.jobs:
            request = job.request.model_dump(mode="json")
            entry: dict[str, Any] = {"name": job.name, "request": request,
                                     "tolerance": job.tolerance}
            job_dir = folder / job.name
            if job_dir.exists():
                shutil.rmtree(job_dir)
            job_dir.mkdir(parents=True)
            t0 = time.perf_counter()
            try:
                with tempfile.TemporaryDirectory(prefix="relocate-nightly-") as tmp:
                    if client is None:
                        result, files = _run_local(request, Path(tmp))
                    else:
                        result, files = _run_remote(client, request, Path(tmp), progress)
                    figures = []
                    for f in files:
                        if f.is_file() and f.suffix in (*FIGURE_SUFFIXES, ".csv"):
                            shutil.copy2(f, job_dir / f.name)
                            if f.suffix in FIGURE_SUFFIXES:
                                figures.append(f"{job.name}/{f.name}")
                (job_dir / "result.json").write_text(json.dumps(to_jsonable(result), indent=2))
                entry.update(status="succeeded", cost=cost_of(result),
                             verdict=verdict_of(result), metrics=metrics_of(result),
                             figures=figures, error=None)
            except Exception as exc:  # noqa: BLE001 - a failed job is reported, not raised
                entry.update(status="failed", cost=None, verdict=None,
                             metrics=metrics_of(None), figures=[],
                             error=f"{type(exc).__name__}: {exc}")
                failures.append(f"{job.name}: {entry['error']}")
            entry["runtime_s"] = round(time.perf_counter() - t0, 3)
            jobs.append(entry)
            if log:
                log(f"{job.name}: {entry['status']}"
                    + (f", f = {entry['cost']:.6g}" if entry.get("cost") is not None else ""))
    finally:
        if client is not None:
            client.close()
    report = {
        "date": day,
        "created_at": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "relocate_version": relocate.__version__,
        "server": server,
        "tolerance": config.tolerance,
        "jobs": jobs,
    }
    prev_path = previous_report(out, day)
    regressions: list[str] = []
    if prev_path is not None:
        previous = json.loads(prev_path.read_text())
        regressions = compare_reports(report, previous, config.tolerance)
        report["previous"] = {"date": previous.get("date", prev_path.parent.name),
                              "path": str(prev_path)}
    else:
        report["previous"] = None
    report["regressions"] = regressions
    report["failures"] = failures
    (folder / "report.json").write_text(json.dumps(to_jsonable(report), indent=2))
    (folder / "report.md").write_text(_markdown(report, prev_path))
    return NightlyOutcome(folder, report, regressions, failures, prev_path)


def _markdown(report: dict[str, Any], prev_path: Path | None) -> str:
    lines = [f"# relocate nightly report {report['date']}", "",
             f"relocate {report['relocate_version']}; jobs run "
             + (f"on {report['server']}" if report["server"] else "in process")
             + f"; tolerance {report['tolerance'] * 100:g} % on f.", ""]
    if report["regressions"] or report["failures"]:
        lines += ["**Regressions or failures:**", ""]
        lines += [f"- regression: {r}" for r in report["regressions"]]
        lines += [f"- failed: {f}" for f in report["failures"]]
    else:
        lines.append("No regression.")
    lines += ["", f"Compared with: {prev_path.parent.name if prev_path else '(none)'}", "",
              "| job | status | f | verdict | result status | max e inverse (m) | "
              "max e_abs (m) | runtime (s) |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]

    def num(x):
        return "" if x is None else f"{x:.6g}"

    for j in report["jobs"]:
        m = j.get("metrics") or {}
        lines.append(f"| {j['name']} | {j['status']} | {num(j.get('cost'))} | "
                     f"{j.get('verdict') or ''} | {m.get('status') or ''} | "
                     f"{num(m.get('max_e_inverse_m'))} | {num(m.get('max_e_abs_m'))} | "
                     f"{j['runtime_s']} |")
    for j in report["jobs"]:
        lines += ["", f"## {j['name']}", "", "```json", json.dumps(j["request"]), "```"]
        if j.get("error"):
            lines += ["", f"Error: {j['error']}"]
        for fig in j.get("figures", []):
            lines += ["", f"![{fig}]({fig})"]
    return "\n".join(lines) + "\n"
