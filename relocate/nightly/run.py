"""Running the nightly jobs (in process or on a server) and writing the dated report."""

from __future__ import annotations

import datetime as dt
import json
import re
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import relocate

from ..report import to_jsonable
from .compare import compare_reports, cost_of, metrics_of, model_changes, model_of, verdict_of
from .config import NightlyConfig, load_config

__all__ = ["NightlyOutcome", "previous_report", "run_nightly", "FIGURE_SUFFIXES"]

#: figures copied into the report
FIGURE_SUFFIXES = (".png", ".svg")
_DATE = re.compile(r"\d{4}-\d{2}-\d{2}")


@dataclass
class NightlyOutcome:
    """What a nightly run wrote and found."""

    folder: Path
    report: dict[str, Any]
    regressions: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    previous: Path | None = None
    model_changes: list[str] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        """1 if a job regressed or failed, else 0 (a change of model is no regression)."""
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
        lines += [f"MODEL CHANGED: {m}" for m in self.model_changes]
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


def _run_local(request: dict[str, Any], workdir: Path) -> tuple[dict[str, Any], list[Path]]:
    from ..tasks import run_task

    result = run_task(request, workdir)
    return result, sorted(workdir.iterdir())


def _run_check(names: list[str], workdir: Path) -> tuple[dict[str, Any], list[Path]]:
    """A ``check`` job: ``relocate cases --check`` on ``names`` in this process; a
    mismatch raises (the job fails, naming every mismatch)."""
    from ..cases.check import check
    from ..tasks import run_task

    result = check(None if "all" in names else names, run_task=run_task)
    if result.mismatches:
        raise AssertionError("; ".join(result.mismatches))
    return {"kind": "check", "entries": dict(result)}, []


def _run_remote(client, request: dict[str, Any], workdir: Path,
                progress: bool) -> tuple[dict[str, Any], list[Path]]:
    from ..client import ApiError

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
        from ..client import Client

        client = Client(server, token=token)
    jobs, failures = [], []
    folder.mkdir(parents=True, exist_ok=True)
    try:
        for job in config.jobs:
            request = (job.request.model_dump(mode="json") if job.request is not None
                       else {"kind": "check", "check": job.check})
            entry: dict[str, Any] = {"name": job.name, "request": request,
                                     "tolerance": job.tolerance}
            job_dir = folder / job.name
            if job_dir.exists():
                shutil.rmtree(job_dir)
            job_dir.mkdir(parents=True)
            t0 = time.perf_counter()
            try:
                with tempfile.TemporaryDirectory(prefix="relocate-nightly-") as tmp:
                    if job.check is not None:
                        result, files = _run_check(job.check, Path(tmp))
                    elif client is None:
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
                             model=model_of(result, relocate.__version__),
                             figures=figures, error=None)
            except Exception as exc:  # noqa: BLE001 - a failed job is reported, not raised
                entry.update(status="failed", cost=None, verdict=None,
                             metrics=metrics_of(None), model=None, figures=[],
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
    changes: list[str] = []
    if prev_path is not None:
        previous = json.loads(prev_path.read_text())
        regressions = compare_reports(report, previous, config.tolerance)
        changes = model_changes(report, previous)
        report["previous"] = {"date": previous.get("date", prev_path.parent.name),
                              "path": str(prev_path)}
    else:
        report["previous"] = None
    report["regressions"] = regressions
    report["failures"] = failures
    report["model_changes"] = changes
    (folder / "report.json").write_text(json.dumps(to_jsonable(report), indent=2))
    (folder / "report.md").write_text(_markdown(report, prev_path))
    return NightlyOutcome(folder, report, regressions, failures, prev_path, changes)


def _model_cell(model: dict | None) -> str:
    """``quadratic, arm 3+3, 1.2.0``: kinematics, reduction, shape functions, version."""
    if not model:
        return ""
    shapes = "+".join(str(n) for n in model.get("shape_functions") or [])
    return f"{model.get('kinematics')}, {model.get('reduction')} {shapes}, {model.get('version')}"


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
    if report.get("model_changes"):
        lines += ["", "**Changes of model** (these jobs' numbers are not compared):", ""]
        lines += [f"- {m}" for m in report["model_changes"]]
    lines += ["", f"Compared with: {prev_path.parent.name if prev_path else '(none)'}", "",
              "| job | status | f | verdict | result status | max e inverse (m) | "
              "max e_abs (m) | model | runtime (s) |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]

    def num(x):
        return "" if x is None else f"{x:.6g}"

    for j in report["jobs"]:
        m = j.get("metrics") or {}
        lines.append(f"| {j['name']} | {j['status']} | {num(j.get('cost'))} | "
                     f"{j.get('verdict') or ''} | {m.get('status') or ''} | "
                     f"{num(m.get('max_e_inverse_m'))} | {num(m.get('max_e_abs_m'))} | "
                     f"{_model_cell(j.get('model'))} | {j['runtime_s']} |")
    for j in report["jobs"]:
        lines += ["", f"## {j['name']}", "", "```json", json.dumps(j["request"]), "```"]
        if j.get("error"):
            lines += ["", f"Error: {j['error']}"]
        for fig in j.get("figures", []):
            lines += ["", f"![{fig}]({fig})"]
    return "\n".join(lines) + "\n"
