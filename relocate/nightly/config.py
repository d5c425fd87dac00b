"""The nightly configuration: the list of jobs and the tolerance (YAML or JSON)."""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ..jobs.models import JobRequest

__all__ = ["NightlyConfig", "NightlyJob", "load_config", "DEFAULT_TOLERANCE"]

#: relative tolerance on the criterion value f before a worse f counts as a regression
DEFAULT_TOLERANCE = 0.05


class NightlyJob(BaseModel):
    """One job of the nightly list: a unique ``name`` (a folder of the report) and either
    the request (as for ``POST /jobs``) or ``check``: the entries of ``relocate cases
    --check`` to rerun against their stored references (relocate.cases.check; ``[all]``
    for every entry), run in this process; a mismatch fails the job."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
    request: JobRequest | None = None
    check: list[str] | None = Field(None, min_length=1)
    tolerance: float | None = Field(None, ge=0, description="overrides the config's")
    verify: bool = Field(False, description="an invert job also replayed in the "
                         "independent engine (kind 'verify'): its errors and their gap to "
                         "the prediction are compared too")

    @model_validator(mode="after")
    def _verify_an_inversion(self):
        if (self.request is None) == (self.check is None):
            raise ValueError("a job has either a request or a check")
        if self.check is not None:
            from ..cases.check import ENTRIES

            unknown = [n for n in self.check if n != "all" and n not in ENTRIES]
            if unknown or self.verify:
                raise ValueError(f"check: unknown entries {unknown} (entries: "
                                 f"{', '.join(ENTRIES)}, or all)" if unknown else
                                 "verify: true applies to an invert job")
            return self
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
    from ..systems import load_spec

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
