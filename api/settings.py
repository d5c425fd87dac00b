"""Settings of the service, from the environment (prefix ``RELOCATE_``) or from
``relocate serve`` options, and the job-size limits they set.

=========================  ===========================  ==============================
variable                   default                      meaning
=========================  ===========================  ==============================
RELOCATE_TOKEN             (none)                       bearer token; when set, every
                                                        endpoint but /health needs it
RELOCATE_DB                ./relocate-jobs/jobs.db      the job store; job folders
                                                        are created beside it
RELOCATE_WORKERS           1                            jobs running at once (0: keep
                                                        jobs queued, run none)
RELOCATE_MAX_BODY_BYTES    1000000                      largest request body
RELOCATE_MAX_EVALUATIONS   20000                        particles x iterations
RELOCATE_MAX_PARTICLES     1000                         swarm size
RELOCATE_MAX_MODES         12                           shape functions per part
RELOCATE_MAX_HORIZON       10.0                         trajectory horizon (s)
RELOCATE_MAX_ELEMENTS      400                          finite elements of a system
RELOCATE_MAX_TASK_WORKERS  number of CPUs               joblib workers of one job
RELOCATE_EVENTS_MAX_SECONDS 300                         longest event stream (then a
                                                        ``timeout`` event; reconnect)
RELOCATE_MAX_CRASHES       3                            attempts a job may crash the
                                                        server in; then it ends failed
=========================  ===========================  ==============================
"""

from __future__ import annotations

import os
from pathlib import Path

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from relocate.jobs.models import JobRequest
from relocate.jobs.store import DEFAULT_MAX_CRASHES
from relocate.systems import ManipulatorSpec, preset

__all__ = ["Settings", "LimitExceeded", "DEFAULT_DB"]

DEFAULT_DB = Path("relocate-jobs") / "jobs.db"


def _at(loc: str, field: str) -> str:
    return f"{loc}.{field}" if loc else field


class LimitExceeded(ValueError):
    """A request beyond a limit of the service; ``loc`` names the field."""

    def __init__(self, loc: str, message: str):
        self.loc = loc
        super().__init__(message)


class Settings(BaseSettings):
    """Service settings (environment variables ``RELOCATE_<NAME>``, see the module)."""

    model_config = SettingsConfigDict(env_prefix="RELOCATE_", extra="ignore")

    token: SecretStr | None = Field(None, description="bearer token of every endpoint "
                                                      "but /health")
    db: Path = Field(DEFAULT_DB, description="SQLite job store")
    workers: int = Field(1, ge=0, le=64, description="jobs running at once")
    max_body_bytes: int = Field(1_000_000, ge=1024)
    max_evaluations: int = Field(20_000, ge=1, description="particles x iterations (x "
                                 "ensemble members for the robust criterion)")
    max_particles: int = Field(1000, ge=1)
    max_modes: int = Field(12, ge=1)
    max_horizon: float = Field(10.0, gt=0, description="s")
    max_elements: int = Field(400, ge=1, description="finite elements of one system")
    max_task_workers: int = Field(default_factory=lambda: os.cpu_count() or 1, ge=1)
    events_max_seconds: float = Field(300.0, gt=0, description="longest event stream; "
                                      "the client reconnects after its 'timeout' event")
    max_crashes: int = Field(DEFAULT_MAX_CRASHES, ge=1, le=1000, description="a job "
                             "during which the server died this many times ends failed "
                             "(a poison job) instead of being run again")
    title: str = "relocate"

    @field_validator("token", mode="before")
    @classmethod
    def _empty_token(cls, value):
        return None if value in ("", None) else value

    def check_spec(self, spec: ManipulatorSpec, loc: str = "system") -> None:
        """Raise LimitExceeded when the system is larger than the limits allow."""
        modes = max([spec.modes, *(b.modes or 0 for b in spec.bodies)])
        if spec.reduction != "full" and modes > self.max_modes:
            raise LimitExceeded(_at(loc, "modes"), f"{modes} shape functions per part exceed "
                                f"the limit of {self.max_modes}")
        elements = sum(spec.elements or p.elements for b in spec.bodies for p in b.parts
                       if p.kind == "elastic")
        if elements > self.max_elements:
            raise LimitExceeded(_at(loc, "bodies"), f"{elements} finite elements exceed the "
                                f"limit of {self.max_elements}")
        if spec.trajectory is not None and spec.trajectory.horizon > self.max_horizon:
            raise LimitExceeded(_at(loc, "trajectory.horizon"),
                                f"horizon {spec.trajectory.horizon} s exceeds the limit of "
                                f"{self.max_horizon} s")

    def check_job(self, request: JobRequest) -> None:
        """Raise LimitExceeded (answered with 422 and the limit) for a job beyond the
        limits that apply to its kind: the swarm's (particles x iterations, particles,
        joblib workers) for ``optimize`` only, the system's (modes, elements, horizon)
        for every kind. An unknown preset is left to the task's validation."""
        o = request.options
        swarm = request.kind == "compare" and request.compare.relocation is None \
            and "relocation" in request.compare.methods
        if request.kind == "optimize" or swarm:
            if o.particles > self.max_particles:
                raise LimitExceeded("options.particles", f"{o.particles} particles exceed "
                                    f"the limit of {self.max_particles}")
            if request.evaluations > self.max_evaluations:
                what, count = "particles x iterations", f"{o.particles} x {o.iterations}"
                if request.robust is not None:  # each member is a simulation of its own
                    members = request.evaluations // (o.particles * o.iterations)
                    what, count = what + " x ensemble members", count + f" x {members}"
                raise LimitExceeded("options", f"{what} = {count} = {request.evaluations} "
                                    f"exceeds the limit of {self.max_evaluations}")
            if o.workers is not None and o.workers > self.max_task_workers:
                raise LimitExceeded("options.workers", f"{o.workers} workers exceed the "
                                    f"limit of {self.max_task_workers}")
        motions = [("trajectory", request.trajectory)] if request.trajectory else []
        if request.motions is not None:
            motions += [(f"motions.{i}", m) for i, m in
                        enumerate(request.motions.trajectories())]
        for loc, tr in motions:
            if tr.horizon > self.max_horizon:
                raise LimitExceeded(f"{loc}.horizon", f"horizon {tr.horizon} s exceeds the "
                                    f"limit of {self.max_horizon} s")
        if request.modes is not None and request.modes > self.max_modes:
            raise LimitExceeded("modes", f"{request.modes} shape functions per part exceed "
                                f"the limit of {self.max_modes}")
        if isinstance(request.system, ManipulatorSpec):
            spec = request.system
        else:
            try:
                spec = preset(request.system)
            except KeyError:
                return
        if request.modes is not None or request.reduction is not None:
            spec = spec.with_options(modes=request.modes, reduction=request.reduction)
        self.check_spec(spec)
