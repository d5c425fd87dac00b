"""The motion of a manipulator spec: its task (what the trajectory prescribes) and the
kinds of its trajectory (``line``, ``joint``, ``arc``, ``waypoints``, ``samples``), as
pydantic models, and the rule that ties the task to the machine (``check_task``). Units
SI, angles in rad. The paths themselves are relocate.kinematics.paths."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, model_validator

__all__ = ["TASKS", "TrajectorySpec", "JointTrajectorySpec", "ArcSpec", "WaypointsSpec",
           "SamplesSpec", "Trajectory", "check_task"]


class _Strict(BaseModel):
    # allow_inf_nan=False: every float of a spec is finite (NaN and +/-Inf, which Python's
    # and pydantic's JSON readers accept, are refused with the field's path)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


#: the tasks of a spec: what its trajectory prescribes (relocate.kinematics.RigidKinematics)
TASKS = ("end_effector", "pose", "joints")
#: one point of a path: (x, y) for the end-effector task, (x, y, phi) for the pose task,
#: one value per actuated joint for the joints task and the ``joint`` kind
Coordinates = Annotated[tuple[float, ...], Field(min_length=1, max_length=16)]


class _Timed(_Strict):
    """What every trajectory kind shares: the analysis horizon ``[0, horizon]`` (s) and an
    optional ``guess`` of the joint coordinates at the start (rad or m, one per body: it
    selects the branch of the rigid inverse kinematics)."""

    horizon: float = Field(1.6, gt=0, le=60)
    guess: Coordinates | None = None


class _RestToRest(_Timed):
    """A motion on the ninth-order rest-to-rest polynomial from ``t0`` to ``tf`` (s)."""

    t0: float = Field(0.2, ge=0)
    tf: float = Field(1.2, gt=0)

    @model_validator(mode="after")
    def _times(self):
        if not self.t0 < self.tf <= self.horizon:
            raise ValueError(f"need t0 < tf <= horizon, got {self.t0}, {self.tf}, {self.horizon}")
        return self


class TrajectorySpec(_RestToRest):
    """Straight-line test trajectory (``kind: line``, the default) of the end-effector
    from ``start`` to ``end`` (m; for the pose task (x, y, phi) with phi in rad, for the
    joints task the joint coordinates), with the ninth-order rest-to-rest polynomial from
    ``t0`` to ``tf`` (s) on the analysis horizon ``[0, horizon]`` (s)."""

    kind: Literal["line"] = "line"
    start: Coordinates
    end: Coordinates


class JointTrajectorySpec(_RestToRest):
    """``kind: joint``: rest-to-rest between two joint configurations ``start`` and
    ``end`` (one value per actuated joint, rad or m), for any task (the desired
    end-effector is the rigid one along the joint motion)."""

    kind: Literal["joint"]
    start: Coordinates
    end: Coordinates


class ArcSpec(_RestToRest):
    """``kind: arc``: the end-effector on a circle about ``centre`` (m) of ``radius`` (m)
    from ``start_angle`` to ``end_angle`` (rad from the x axis), the angle on the
    rest-to-rest polynomial; for the pose task ``phi`` = [start, end] of the orientation
    (rad) on the same law."""

    kind: Literal["arc"]
    centre: tuple[float, float]
    radius: float = Field(gt=0)
    start_angle: float
    end_angle: float
    phi: tuple[float, float] | None = None

    @model_validator(mode="after")
    def _moves(self):
        if self.start_angle == self.end_angle:
            raise ValueError("end_angle: equal to start_angle, the arc does not move")
        return self


class WaypointsSpec(_Timed):
    """``kind: waypoints``: through ``points`` (task coordinates, as for ``line``)
    reached at ``times`` (s, increasing, one per point). ``blend: rest`` (default) stops
    at every point, each segment rest-to-rest on the ninth-order polynomial (a
    pick-and-place); ``blend: smooth`` passes the inner points without stopping (an
    interpolating spline of degree 9, C^4 at the rests at both ends)."""

    kind: Literal["waypoints"]
    points: list[Coordinates] = Field(min_length=2, max_length=64)
    times: list[float] = Field(min_length=2, max_length=64)
    blend: Literal["rest", "smooth"] = "rest"

    @model_validator(mode="after")
    def _times(self):
        if len(self.times) != len(self.points):
            raise ValueError(f"times: one per point, {len(self.times)} times for "
                             f"{len(self.points)} points")
        t = self.times
        if t[0] < 0 or any(b <= a for a, b in zip(t, t[1:], strict=False)):
            raise ValueError(f"times: need 0 <= times[0] < times[1] < ..., got {t}")
        if t[-1] > self.horizon:
            raise ValueError(f"times: the last time {t[-1]} is after the horizon "
                             f"{self.horizon}")
        return self


class SamplesSpec(_Timed):
    """``kind: samples``: the user's own motion, times ``t`` (s, increasing) and the task
    coordinates ``points`` at them (one row per time), at rest at the first and the last
    sample; interpolated by a spline of degree 9 (C^8 inside, C^4 at the rests). Given
    inline here; the CLI also reads them from a CSV file named by ``csv`` (columns t and
    the coordinates), relative to the spec's file."""

    kind: Literal["samples"]
    t: list[float] = Field(min_length=2, max_length=20_000)
    points: list[Coordinates] = Field(min_length=2, max_length=20_000)

    @model_validator(mode="after")
    def _times(self):
        if len(self.t) != len(self.points):
            raise ValueError(f"points: one row per time, {len(self.points)} rows for "
                             f"{len(self.t)} times")
        if self.t[0] < 0 or self.t[-1] > self.horizon:
            raise ValueError(f"t: the samples must lie in [0, horizon = {self.horizon}], "
                             f"got [{self.t[0]}, {self.t[-1]}]")
        return self


def _trajectory_kind(value: Any) -> str:
    if isinstance(value, dict):
        return str(value.get("kind", "line"))
    return str(getattr(value, "kind", "line"))


#: a trajectory of any kind; ``kind`` left out is ``line``
Trajectory = Annotated[
    Annotated[TrajectorySpec, Tag("line")] | Annotated[JointTrajectorySpec, Tag("joint")]
    | Annotated[ArcSpec, Tag("arc")] | Annotated[WaypointsSpec, Tag("waypoints")]
    | Annotated[SamplesSpec, Tag("samples")],
    Discriminator(_trajectory_kind)]


def check_task(spec) -> None:
    """The task rule of a ManipulatorSpec with a trajectory (without one the task
    prescribes nothing: describe, fidelity and the models take any tree): as many task
    coordinates as actuators, task plus loop equations as many as joint coordinates,
    and the trajectory's points of the task's (or for the ``joint`` kind the actuated
    joints') dimension. Raises ValueError naming the field."""
    if spec.trajectory is None:
        return
    n_r, n_c = len(spec.bodies), 2 * len(spec.loops)
    n_act = sum(1 for b in spec.bodies if b.joint.actuated)
    n_task = {"end_effector": 2, "pose": 3}.get(spec.task, n_act)
    if n_task != n_act or n_task + n_c != n_r:
        raise ValueError(
            f"task: {spec.task!r} prescribes {n_task} coordinates for {n_act} actuated "
            f"joints, and with {n_c} loop-closure equations for n_r = {n_r} joint "
            "coordinates: a spec needs as many task coordinates as actuators and as "
            "many joint coordinates as equations (task plus loop closures)")
    tr = spec.trajectory
    dim = n_act if tr.kind == "joint" else n_task
    where = "the actuated joints" if dim == n_act and (
        tr.kind == "joint" or spec.task == "joints") else f"the task {spec.task!r}"
    for name in ("start", "end"):
        value = getattr(tr, name, None)
        if value is not None and len(value) != dim:
            raise ValueError(f"trajectory.{name}: {len(value)} values, {where} has "
                             f"{dim}")
    for i, p in enumerate(getattr(tr, "points", None) or []):
        if len(p) != dim:
            raise ValueError(f"trajectory.points[{i}]: {len(p)} values, {where} has {dim}")
    if tr.kind == "arc" and spec.task == "joints":
        raise ValueError("trajectory.kind: an arc is a path of the end-effector; the "
                         "joints task takes line, joint, waypoints or samples")
    if tr.kind == "arc" and (tr.phi is None) == (spec.task == "pose"):
        raise ValueError("trajectory.phi: give [start, end] of the orientation for the "
                         "pose task (and only for it)")
    if tr.guess is not None and len(tr.guess) != n_r:
        raise ValueError(f"trajectory.guess: {len(tr.guess)} values for n_r = {n_r} "
                         "joint coordinates")
