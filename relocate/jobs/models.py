"""Pydantic models of a job: the request a client submits and the records the service
answers with.

A job is data only (DESIGN.md, "Numbers are data"): a preset name or an inline
:class:`~relocate.systems.schema.ManipulatorSpec`, the output parameterization, the
bounds of the search and the swarm options. ``JobRequest.model_dump(mode="json")`` is
what the store keeps and what :func:`relocate.tasks.run_task` receives.
"""

from __future__ import annotations

from datetime import datetime
from enum import StrEnum
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, model_validator

from ..systems.motion import Trajectory
from ..systems.motions import MotionSet
from ..systems.schema import ManipulatorSpec

__all__ = [
    "JobStatus",
    "FINISHED",
    "RelativeBounds",
    "ExplicitBounds",
    "GammaOutput",
    "WeightsOutput",
    "SwarmOptions",
    "VerifyOptions",
    "RobustOptions",
    "CompareJobOptions",
    "JobRequest",
    "JobProgress",
    "JobInfo",
    "JobList",
    "JobCreated",
    "JobDeleted",
    "JobResult",
    "Artifact",
    "ErrorDetail",
    "ErrorResponse",
]


class _Strict(BaseModel):
    # every float of a request (options, bounds, Gamma, weights) is finite: NaN and
    # +/-Inf are refused here, with the field's path, not later by the computation
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class JobStatus(StrEnum):
    """Life cycle of a job: ``queued`` -> ``running`` -> one of the finished states."""

    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"


#: the states a job never leaves
FINISHED = frozenset({JobStatus.succeeded, JobStatus.failed, JobStatus.cancelled})


class RelativeBounds(_Strict):
    """Search box of +/- ``relative`` around the reference design (the geometric Gamma
    or unit weights): the paper's +/- 20 %."""

    relative: float = Field(0.2, gt=0, le=10, description="half width, relative (0.2 = 20 %)")


class ExplicitBounds(_Strict):
    """Search box given by its corners, one entry per optimized parameter."""

    lower: list[float] = Field(min_length=1, max_length=1000)
    upper: list[float] = Field(min_length=1, max_length=1000)

    @model_validator(mode="after")
    def _corners(self):
        if len(self.lower) != len(self.upper):
            raise ValueError(f"lower has {len(self.lower)} entries but upper has "
                             f"{len(self.upper)}")
        for i, (lo, hi) in enumerate(zip(self.lower, self.upper, strict=True)):
            if lo > hi:
                raise ValueError(f"bound {i}: lower {lo} > upper {hi}")
        return self


class GammaOutput(_Strict):
    """A given output matrix Gamma (m x f_e, rows per joint) of y = q_r + Gamma q_e."""

    gamma: list[list[float]] = Field(min_length=1, max_length=64)


class WeightsOutput(_Strict):
    """Given weights w of the weighted end-effector output y(q; w)."""

    weights: list[float] = Field(min_length=1, max_length=1000)


class VerifyOptions(_Strict):
    """The replay of a ``verify`` job in the independent engine (relocate.verify: Exudyn,
    ANCF cable elements, generalized-alpha steps)."""

    elements: int = Field(8, ge=2, le=32, description="ANCF elements per elastic part")
    step: float = Field(1e-4, ge=2e-5, le=1e-3, description="time step (s)")
    feedback: bool = Field(True, description="also replay with the joint (car) PID")
    bandwidth_hz: float | None = Field(
        None, gt=0, le=100, description="the PID's bandwidth (Hz; default the project's "
        "5 Hz design on the rigid inertia)")


class RobustOptions(_Strict):
    """The robust criterion of an ``optimize`` job (relocate.relocation.robust): the
    output is scored by the worst (or mean) end-effector error of its nominal
    feedforward on an ensemble of varied machines, with the joint PID."""

    ranges: dict[str, float] = Field(
        min_length=1, max_length=8, description="parameter -> relative half width in (0, "
        "1): payload, E, damping or BODY.PART (a rigid part's mass), e.g. {'payload': 0.2}")
    ensemble: int | None = Field(None, ge=2, le=64, description="members K; default "
                                 "2^n + 1, the corners and the centre; another K: the "
                                 "centre and K - 1 points of a seeded Latin hypercube")
    aggregate: Literal["worst", "mean"] = Field("worst", description="over the members")
    margin: float = Field(0.0, ge=0, le=1000, description="step 1 requires the zero "
                          "dynamics' largest real part <= -margin (1/s)")
    seed: int = Field(0, ge=0, le=2**32 - 1, description="seed of the Latin hypercube")
    bandwidth_hz: float = Field(5.0, gt=0, le=100, description="the joint PID (Hz)")

    @model_validator(mode="after")
    def _widths(self):
        for name, w in self.ranges.items():
            if not 0 < w < 1:
                raise ValueError(f"ranges.{name}: the half width must be in (0, 1), not {w}")
        return self


class SwarmOptions(_Strict):
    """Particle-swarm options and the seed of the run; those left out (None) take the
    defaults of :class:`relocate.relocation.swarm.SwarmOptions`."""

    particles: int = Field(100, ge=1, description="swarm size")
    iterations: int = Field(50, ge=1, description="PSO iterations")
    c1: float | None = Field(None, ge=0, le=10, description="cognitive coefficient "
                             "(default: relocate.relocation.swarm's, Clerc-Kennedy 1.49618)")
    c2: float | None = Field(None, ge=0, le=10, description="social coefficient "
                             "(default: relocate.relocation.swarm's, 1.49618)")
    w: float | None = Field(None, ge=0, le=10, description="inertia weight "
                            "(default: relocate.relocation.swarm's, 0.7298)")
    seed: int = Field(0, ge=0, le=2**32 - 1, description="seed of every random step")
    tol: float | None = Field(None, ge=0, description="stop early when the relative "
                              "improvement of the best f stays below tol")
    tol_iterations: int | None = Field(None, ge=1, le=10_000, description="iterations "
                                       "the improvement must stall for tol to stop")
    velocity_clamp: float | None = Field(None, gt=0, le=10, description="largest velocity "
                                         "component, as a fraction of the bound width")
    workers: int | None = Field(None, ge=1, description="joblib workers evaluating the "
                                "swarm (default: 2 threads where the compiled engine "
                                "applies, else 1)")


#: the methods of a ``compare`` job (relocate.baselines.compare.METHODS)
CompareMethod = Literal["rigid", "zv", "zvd", "ei", "relocation", "exact", "ocp"]


class CompareJobOptions(_Strict):
    """A ``compare`` job (relocate.baselines.compare): the feedforward methods side by
    side on the system's test trajectory, verified by the project's simulation with the
    PID and (``engine``) replayed in the independent engine."""

    methods: list[CompareMethod] = Field(
        ["rigid", "zv", "zvd", "ei", "relocation", "exact", "ocp"], min_length=1,
        max_length=7, description="the methods, in order")
    engine: bool = Field(False, description="also replay each feedforward in the engine "
                         "(Exudyn), open loop and with the PID")
    shaper_modes: Literal[1, 2] = Field(2, description="modes the shapers are tuned to")
    relocation: GammaOutput | WeightsOutput | None = Field(
            None, description="the relocated output; default: the swarm's (case S3 or P2) "
            "with this request's swarm options")
    ocp_dt: float = Field(5e-3, ge=1e-3, le=0.05, description="the OCP's collocation "
                          "interval (s)")
    ocp_rate_weight: float = Field(1e-6, gt=0, le=1, description="the OCP's weight on "
                                   "the input rate")

    @model_validator(mode="after")
    def _unique(self):
        if len(set(self.methods)) != len(self.methods):
            raise ValueError("methods: each method once")
        return self


def _system_tag(value: Any) -> str:
    return "PresetName" if isinstance(value, str) else "ManipulatorSpec"


def _bounds_tag(value: Any) -> str:
    if isinstance(value, dict):
        return ("ExplicitBounds" if "lower" in value or "upper" in value
                else "RelativeBounds")
    return "ExplicitBounds" if isinstance(value, ExplicitBounds) else "RelativeBounds"


def _output_tag(value: Any) -> str:
    if isinstance(value, str):
        return "OutputName"
    if isinstance(value, dict):
        return ("WeightsOutput" if "weights" in value and "gamma" not in value
                else "GammaOutput")
    return "WeightsOutput" if isinstance(value, WeightsOutput) else "GammaOutput"


# Discriminated unions: the input's own shape picks the member, so a bad inline spec is
# reported at its field (system.bodies.0.joint.angle), not once per union member. The
# tags are class-like names, never keys of an input, so that
# relocate.systems.schema.input_path leaves them out of the paths it reports.
SystemChoice = Annotated[
    Annotated[str, Tag("PresetName")] | Annotated[ManipulatorSpec, Tag("ManipulatorSpec")],
    Discriminator(_system_tag)]
BoundsChoice = Annotated[
    Annotated[RelativeBounds, Tag("RelativeBounds")]
    | Annotated[ExplicitBounds, Tag("ExplicitBounds")],
    Discriminator(_bounds_tag)]
OutputChoice = Annotated[
    Annotated[Literal["rigid", "geometric", "exact"], Tag("OutputName")]
    | Annotated[GammaOutput, Tag("GammaOutput")]
    | Annotated[WeightsOutput, Tag("WeightsOutput")],
    Discriminator(_output_tag)]


class JobRequest(_Strict):
    """A job: what to compute for which manipulator.

    ``kind="optimize"`` searches the output parameters (Gamma or weights) by particle
    swarm; ``kind="invert"`` runs one inverse model for a given output and reports the
    end-effector error; ``kind="verify"`` is an ``invert`` job with the verification
    simulation whose feedforward is then replayed in the independent, geometrically exact
    engine (``verify`` options), open loop and with the PID; ``kind="feedforward"``
    inverts one output along a new motion (``trajectory``) and exports it at ``rate``
    (the fast path: no swarm); ``kind="compare"`` runs the
    feedforward methods users pick instead of relocation beside it (``compare``
    options; the relocation swarm takes ``options``). Everything but the system
    has a default; the smallest request is ``{"system": "serial", "options":
    {"particles": 12, "iterations": 4}}``.
    """

    kind: Literal["optimize", "invert", "verify", "compare", "feedforward"] = Field(
        "optimize", description="what to compute")
    system: SystemChoice = Field(
        "serial", description="a preset name (GET /systems) or an inline manipulator spec")
    modes: int | None = Field(None, ge=1, le=12,
                              description="shape functions per elastic part (override)")
    reduction: Literal["bare", "arm"] | None = Field(
        None, description="modal reduction (override of the spec's)")
    kinematics: Literal["linear", "quadratic"] | None = Field(
        None, description="deformation kinematics of the model (override of the spec's): "
        "'linear', the paper's, or 'quadratic' with the foreshortening of bent parts")
    parameters: Literal["gamma", "weights"] = Field(
        "gamma", description="the output parameterization that is optimized")
    bounds: BoundsChoice | None = Field(
        None, description="search box of the swarm; default: +/-20 % around the geometric "
        "Gamma for parameters 'gamma', [-1, 1] for 'weights'")
    output: OutputChoice = Field(
        "geometric", description="for kind 'invert': the output to invert")
    method: Literal["classical", "stable"] = Field(
        "classical", description="for kind 'invert': the inverse model")
    approach: Literal["servo", "transform"] | None = Field(
        None, description="for kind 'invert' of a parallel manipulator: servo-constraints "
        "(Sec. 6) or coordinate transformation (Sec. 5); default by the output (servo "
        "for rigid, exact and weights, transform for geometric and gamma)")
    simulate: bool = Field(False, description="verify by a forward simulation with PID")
    options: SwarmOptions = Field(default_factory=SwarmOptions)
    verify: VerifyOptions = Field(default_factory=VerifyOptions,
                                  description="for kind 'verify': the engine's replay")
    compare: CompareJobOptions = Field(default_factory=CompareJobOptions,
                                       description="for kind 'compare': the methods")
    robust: RobustOptions | None = Field(
        None, description="for kind 'optimize' of a serial manipulator's Gamma: the "
        "robust criterion over an ensemble of varied machines (default: the nominal one)")
    motions: MotionSet | None = Field(
        None, description="for kind 'optimize': the criterion over a set of motions "
        "(docs/workspace.md), their f aggregated (worst or mean)")
    trajectory: Trajectory | None = Field(
        None, description="for kind 'feedforward': the motion (any kind; default the "
        "system's own trajectory)")
    rate: float = Field(1000.0, ge=1, le=100_000, description="for kind 'feedforward': "
                        "the grid of the exported feedforward (Hz)")

    @property
    def evaluations(self) -> int:
        """Criterion evaluations of the swarm: particles x iterations, times the ensemble's
        members for the robust criterion (each member is a simulation of its own)."""
        n = self.options.particles * self.options.iterations
        if self.robust is not None:
            n *= self.robust.ensemble or 2 ** len(self.robust.ranges) + 1
        if self.motions is not None:  # each motion is an inversion of its own
            n *= len(self.motions)
        return n


class JobProgress(BaseModel):
    """Progress of a running job: iteration ``iteration`` of ``iterations`` and the best
    criterion value f so far (m, the maximum end-effector error)."""

    iteration: int = 0
    iterations: int | None = None
    best_cost: float | None = None
    feasible_fraction: float | None = None


class JobInfo(BaseModel):
    """A job as the store knows it. Times are UTC."""

    id: str
    kind: str
    status: JobStatus
    progress: JobProgress = Field(default_factory=JobProgress)
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    error: str | None = Field(None, description="why the job failed (or was cancelled)")
    cancel_requested: bool = False
    attempts: int = Field(0, description="how often a runner started it (restarts resume)")
    crashes: int = Field(0, description="attempts during which the server died; a job "
                         "that crashed the server max_crashes times (RELOCATE_MAX_CRASHES, "
                         "default 3) ends failed")
    request: dict[str, Any] = Field(description="the stored request")


class JobList(BaseModel):
    """One page of jobs, newest first."""

    items: list[JobInfo]
    total: int = Field(description="jobs matching the filter")
    limit: int
    offset: int


class JobCreated(BaseModel):
    """Answer to a submission: the id and where the job lives."""

    id: str
    status: JobStatus
    location: str = Field(description="URL path of the job (also the Location header)")


class JobDeleted(BaseModel):
    """Answer to a deletion."""

    id: str
    deleted: bool = True


class JobResult(BaseModel):
    """The result JSON of a finished job (result.json of its folder). The keys depend on
    the kind; an optimization has at least the ones below."""

    model_config = ConfigDict(extra="allow")

    best_cost: Any = Field(None, description="best criterion value f (m)")
    best_parameters: Any = Field(None, description="the design found (Gamma entries or w)")
    verdict: Any = Field(None, description="stability verdict of the zero dynamics")


class Artifact(BaseModel):
    """A file of a job's folder (CSV history, PNG figures, result JSON)."""

    name: str
    size: int = Field(description="bytes")
    media_type: str


class ErrorDetail(BaseModel):
    """One problem of a request: where (a dotted field path) and why."""

    loc: str
    msg: str


class ErrorResponse(BaseModel):
    """Every error answer: a message naming the problem, and field details for 422."""

    detail: str
    errors: list[ErrorDetail] | None = None
    error_id: str | None = Field(None, description="of a 500 only: the id under which the "
                                 "server log has the traceback")
