"""A set of motions of one machine (the workspace an output is chosen for): a list of
trajectories of any kind (relocate.systems.motion.Trajectory), or ``random`` rest-to-rest
lines between points drawn in a box, and how the criterion aggregates the motions' f
(``worst``, the default, or ``mean``). Read from YAML or JSON (``motions:`` or
``random:``). Units SI, angles in rad."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, model_validator

from .motion import Coordinates, Trajectory, TrajectorySpec

__all__ = ["MotionSet", "RandomMotions", "load_motions", "load_trajectory",
           "with_trajectory", "SETTLE"]

#: after a random line's end, the horizon runs this much longer (s): the paper's test
#: path moves from 0.2 s to 1.2 s and is analysed to 1.6 s
SETTLE = 0.4


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RandomMotions(_Strict):
    """``count`` rest-to-rest lines (``kind: line``) between points drawn uniformly in
    ``box`` = [[x_min, y_min], [x_max, y_max]] (task coordinates, m), each moving for
    ``duration`` (s) from ``t0`` (s), analysed to ``t0 + duration + SETTLE`` (or
    ``horizon``); the draw is seeded by ``seed``."""

    count: int = Field(ge=1, le=200)
    box: tuple[Coordinates, Coordinates]
    duration: float = Field(1.0, gt=0, le=30)
    seed: int = Field(0, ge=0, le=2**32 - 1)
    t0: float = Field(0.2, ge=0)
    horizon: float | None = Field(None, gt=0, le=60)

    @model_validator(mode="after")
    def _box(self):
        lo, hi = self.box
        if len(lo) != len(hi):
            raise ValueError(f"box: corners of {len(lo)} and {len(hi)} coordinates")
        if any(a >= b for a, b in zip(lo, hi, strict=True)):
            raise ValueError(f"box: need min < max in every coordinate, got {lo}, {hi}")
        if self.horizon is not None and self.horizon < self.t0 + self.duration:
            raise ValueError(f"horizon: {self.horizon} s ends before the motion does "
                             f"(t0 + duration = {self.t0 + self.duration} s)")
        return self

    def lines(self) -> list[TrajectorySpec]:
        """The drawn lines, in order (the same for the same seed)."""
        rng = np.random.default_rng(self.seed)
        lo, hi = (np.asarray(c, float) for c in self.box)
        ends = lo + (hi - lo) * rng.random((self.count, 2, lo.size))
        tf = self.t0 + self.duration
        horizon = self.horizon or tf + SETTLE
        return [TrajectorySpec(start=tuple(a.tolist()), end=tuple(b.tolist()), t0=self.t0,
                               tf=tf, horizon=horizon) for a, b in ends]


class MotionSet(_Strict):
    """The motions of a workspace: ``motions`` (trajectories of any kind) and/or
    ``random`` (RandomMotions), and ``aggregate``: the worst (default) or the mean of the
    motions' f in step 2 of the criterion."""

    motions: list[Trajectory] = Field(default_factory=list, max_length=200)
    random: RandomMotions | None = None
    aggregate: Literal["worst", "mean"] = "worst"

    @model_validator(mode="after")
    def _some(self):
        if not self.motions and self.random is None:
            raise ValueError("motions: give a list of trajectories or random: {count, box, "
                             "duration, seed}")
        if len(self.motions) + (self.random.count if self.random else 0) > 200:
            raise ValueError("motions: at most 200 motions in a set")
        return self

    def trajectories(self) -> list:
        """Every motion as a trajectory spec: the listed ones, then the random lines."""
        return list(self.motions) + (self.random.lines() if self.random else [])

    def __len__(self) -> int:
        return len(self.motions) + (self.random.count if self.random else 0)


def _read(path) -> dict:
    path = Path(path)
    text = path.read_text()
    data = yaml.safe_load(text) if path.suffix in (".yaml", ".yml") else json.loads(text)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a mapping is needed at the top level")
    return data


def _first_error(exc: ValidationError, source) -> ValueError:
    e = exc.errors()[0]
    where = ".".join(str(x) for x in e["loc"])
    msg = e["msg"].removeprefix("Value error, ")
    return ValueError(f"{source}: {where + ': ' if where else ''}{msg}")


def load_motions(source) -> MotionSet:
    """A MotionSet from a YAML/JSON file or a dict (``motions:`` and/or ``random:``,
    optional ``aggregate``); ValueError naming the field."""
    data = source if isinstance(source, dict) else _read(source)
    try:
        return MotionSet.model_validate(data)
    except ValidationError as exc:
        raise _first_error(exc, "motions" if isinstance(source, dict) else source) from None


def load_trajectory(source):
    """One trajectory spec (any kind) from a YAML/JSON file or a dict: the document
    itself, or its ``trajectory`` entry (so a machine's spec file serves too)."""
    data = source if isinstance(source, dict) else _read(source)
    if "trajectory" in data and isinstance(data["trajectory"], dict):
        data = data["trajectory"]
    try:
        return TypeAdapter(Trajectory).validate_python(data)
    except ValidationError as exc:
        raise _first_error(exc, "trajectory" if isinstance(source, dict) else source) \
            from None


def with_trajectory(spec, trajectory):
    """A copy of the ManipulatorSpec ``spec`` moving along ``trajectory`` (a spec of any
    kind or its dict), validated again (relocate.systems.motion.check_task)."""
    from .schema import ManipulatorSpec

    tr = trajectory.model_dump(mode="json") if hasattr(trajectory, "model_dump") \
        else dict(trajectory)
    data = spec.model_dump(mode="json")
    data["trajectory"] = tr
    return ManipulatorSpec.model_validate(data)
