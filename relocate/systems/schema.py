"""The pydantic schema of a user-defined planar manipulator, and its loader.

A manipulator is data: bodies made of rigid and elastic parts along their axes, joints,
material, the number of shape functions and the reduction, the end-effector point and a
test trajectory. ``ManipulatorSpec.build()`` turns it into a FlexibleMultibodySystem.
Units are SI, angles in rad.

Example (YAML)::

    name: my_arm
    material: {E: 2.1e11, rho: 7850, damping: 1.0e-3}
    modes: 2
    bodies:
      - name: arm1
        joint: {kind: revolute, parent: ground, at: [0, 0], angle: -1.5707963267948966}
        parts:
          - {kind: rigid, start: 0, end: 0.05, mass: 0.5, inertia: 3.0e-4}
          - {kind: elastic, start: 0.05, end: 0.30, thickness: 1.0e-3, height: 0.05}
    end_effector: {body: arm1}
    trajectory: {start: [0.1, -0.25], end: [0.2, -0.25]}
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    Discriminator,
    Field,
    Tag,
    field_validator,
    model_validator,
)

from ..model import (
    Body,
    ElasticPart,
    FlexibleMultibodySystem,
    Joint,
    MarkedPoint,
    RigidPart,
)
from ..model.constraints import ConstrainedSystem, LoopClosure
from ..model.quadratic import QuadraticSystem
from .motion import (
    TASKS,
    ArcSpec,
    JointTrajectorySpec,
    SamplesSpec,
    Trajectory,
    TrajectorySpec,
    WaypointsSpec,
    _Strict,
    check_task,
)

__all__ = [
    "Material",
    "RigidPartSpec",
    "ElasticPartSpec",
    "JointSpec",
    "BodySpec",
    "PointSpec",
    "TrajectorySpec",
    "JointTrajectorySpec",
    "ArcSpec",
    "WaypointsSpec",
    "SamplesSpec",
    "TASKS",
    "LoopSpec",
    "ManipulatorSpec",
]

_GAP_TOL = 1e-9  # m: parts closer than this count as touching


class Material(_Strict):
    """Elastic material: Young's modulus ``E`` (Pa), density ``rho`` (kg/m^3) and the
    stiffness-proportional Kelvin-Voigt damping factor ``damping`` (s): D = damping * K."""

    E: float = Field(2.1e11, gt=0)
    rho: float = Field(7850.0, gt=0)
    damping: float = Field(1.0e-3, ge=0)


class RigidPartSpec(_Strict):
    """A rigid part from ``start`` to ``end`` (m) along the body axis with ``mass`` (kg),
    ``inertia`` about its centre (kg m^2) and its centre (default: the middle, on the axis)."""

    kind: Literal["rigid"]
    start: float = Field(ge=0)
    end: float = Field(ge=0)
    mass: float = Field(ge=0)
    inertia: float = Field(ge=0)
    centre: float | None = None
    centre_y: float = 0.0

    @model_validator(mode="after")
    def _order(self):
        if self.end < self.start:
            raise ValueError(f"negative length: end {self.end} < start {self.start}")
        if self.centre is not None and not self.start <= self.centre <= self.end:
            raise ValueError(f"centre {self.centre} outside the part [{self.start}, {self.end}]")
        return self


class ElasticPartSpec(_Strict):
    """A uniform elastic beam from ``start`` to ``end`` (m) with bending ``thickness`` and
    ``height`` (m), ``elements`` finite elements, and optional material overrides."""

    kind: Literal["elastic"]
    start: float = Field(ge=0)
    end: float = Field(ge=0)
    thickness: float = Field(gt=0)
    height: float = Field(gt=0)
    elements: int = Field(16, ge=1, le=400)
    E: float | None = Field(None, gt=0)
    rho: float | None = Field(None, gt=0)
    damping: float | None = Field(None, ge=0)

    @model_validator(mode="after")
    def _order(self):
        if self.end <= self.start:
            raise ValueError(
                f"negative or zero length: end {self.end} <= start {self.start}")
        return self


PartSpec = Annotated[RigidPartSpec | ElasticPartSpec, Field(discriminator="kind")]


def _at_tag(value: Any) -> str:
    return "Point" if isinstance(value, list | tuple) else "Station"


#: a station on the parent's axis (m) or a point [x, y] on the ground
JointPlace = Annotated[Annotated[float, Tag("Station")]
                       | Annotated[tuple[float, float], Tag("Point")], Discriminator(_at_tag)]


class JointSpec(_Strict):
    """Joint of a body to its ``parent`` (a body name listed earlier, or ``ground``).

    ``at``: the station on the parent's axis (m), or ``[x, y]`` on the ground; ``angle``:
    the body's angle relative to the attachment frame at zero joint coordinate (rad);
    ``axis``: slide direction of a prismatic joint in the attachment frame (rad).
    """

    kind: Literal["revolute", "prismatic"] = "revolute"
    parent: str = "ground"
    at: JointPlace = 0.0
    angle: float = 0.0
    axis: float = 0.0
    actuated: bool = True


class BodySpec(_Strict):
    """A body: its parts (contiguous from 0, no gaps, no overlaps), its joint and,
    optionally, its own number of shape functions per elastic part."""

    name: str = Field(min_length=1, max_length=64)
    joint: JointSpec = JointSpec()
    parts: list[PartSpec] = Field(min_length=1, max_length=64)
    modes: int | None = Field(None, ge=1, le=50)

    @field_validator("parts")
    @classmethod
    def _contiguous(cls, parts):
        parts = sorted(parts, key=lambda p: p.start)
        if abs(parts[0].start) > _GAP_TOL:
            raise ValueError(f"the first part must start at 0, not {parts[0].start}")
        for a, b in zip(parts, parts[1:], strict=False):
            if b.start < a.end - _GAP_TOL:
                raise ValueError(f"parts overlap: [{a.start}, {a.end}] and [{b.start}, {b.end}]")
            if b.start > a.end + _GAP_TOL:
                raise ValueError(f"gap between parts: {a.end} to {b.start}")
        return parts

    @property
    def length(self) -> float:
        return max(p.end for p in self.parts)


class PointSpec(_Strict):
    """A point on body ``body`` at ``x`` along its axis (default: the body's far end)."""

    body: str
    x: float | None = None
    y: float = 0.0


class LoopSpec(_Strict):
    """A cut revolute joint closing a kinematic loop (Eq. (24)): the point at ``x_a`` (m)
    on the axis of body ``body_a`` and the point at ``x_b`` on body ``body_b`` must
    coincide. Example: ``{body_a: short_arm, x_a: 0.56, body_b: long_arm, x_b: 0.5405}``."""

    body_a: str
    x_a: float = Field(ge=0)
    body_b: str
    x_b: float = Field(ge=0)
    name: str = Field("loop", min_length=1, max_length=64)


class ManipulatorSpec(_Strict):
    """A planar flexible manipulator (see the module docstring for an example).

    With ``loops`` (cut joints of kinematic loops), ``build()`` returns a
    ConstrainedSystem (relocate.model.constraints) wrapping the cut tree; without loops
    it returns the FlexibleMultibodySystem as before. ``build_tree()`` always returns the
    cut tree.
    """

    name: str = Field("manipulator", min_length=1, max_length=64)
    material: Material = Material()
    modes: int = Field(2, ge=1, le=50, description="shape functions per elastic part")
    reduction: Literal["bare", "arm", "full"] = "bare"
    kinematics: Literal["linear", "quadratic"] = Field(
        "linear", description="deformation kinematics of the floating-frame model: "
        "'linear' (p = p0 + S q_e, the paper's) or 'quadratic' (adds the axial "
        "foreshortening -1/2 int (w')^2 dx of bent parts and the geometric stiffening that "
        "comes with it; relocate.model.quadratic). Left out it is 'linear', the paper's "
        "model, as modes and reduction default to the paper's; the presets serial, "
        "serial-1.27 and parallel set 'quadratic', chosen by the independent engine's "
        "verification")
    elements: int | None = Field(None, ge=1, le=400,
                                 description="override the element count of every elastic part")
    bodies: list[BodySpec] = Field(min_length=1, max_length=16)
    end_effector: PointSpec
    task: Literal["end_effector", "pose", "joints"] = Field(
        "end_effector", description="what the trajectory prescribes: 'end_effector' the "
        "point (x, y), 'pose' the point and the end-effector body's axis angle phi, "
        "'joints' the actuated joint coordinates; as many task coordinates as actuators")
    trajectory: Trajectory | None = None
    gravity: tuple[float, float] = (0.0, 0.0)
    loops: list[LoopSpec] = Field(default_factory=list, max_length=8)

    @model_validator(mode="after")
    def _task(self):
        check_task(self)
        return self

    @model_validator(mode="after")
    def _loops(self):
        names = [b.name for b in self.bodies]
        for i, lp in enumerate(self.loops):
            for side in ("a", "b"):
                body, x = getattr(lp, f"body_{side}"), getattr(lp, f"x_{side}")
                if body not in names:
                    raise ValueError(f"loops[{i}].body_{side}: unknown body {body!r}")
                L = self.bodies[names.index(body)].length
                if not 0 <= x <= L + _GAP_TOL:
                    raise ValueError(f"loops[{i}].x_{side}: {x} outside {body!r} [0, {L}]")
            if lp.body_a == lp.body_b:
                raise ValueError(f"loops[{i}]: body_a and body_b are both {lp.body_a!r}")
        return self

    @model_validator(mode="after")
    def _references(self):
        names = [b.name for b in self.bodies]
        if len(set(names)) != len(names):
            raise ValueError(f"body names must be unique: {names}")
        for i, b in enumerate(self.bodies):
            p = b.joint.parent
            if p != "ground" and p not in names[:i]:
                raise ValueError(
                    f"bodies[{i}].joint.parent: {p!r} is not a body listed before {b.name!r}")
            if p == "ground" and isinstance(b.joint.at, float | int) and b.joint.at != 0:
                raise ValueError(f"bodies[{i}].joint.at: give [x, y] for a joint on the ground")
            if p != "ground":
                if not isinstance(b.joint.at, float | int):
                    raise ValueError(f"bodies[{i}].joint.at: a station (m) on {p!r}")
                L = self.bodies[names.index(p)].length
                if not 0 <= b.joint.at <= L + _GAP_TOL:
                    raise ValueError(f"bodies[{i}].joint.at: {b.joint.at} outside {p!r} [0, {L}]")
        if self.end_effector.body not in names:
            raise ValueError(f"end_effector.body: unknown body {self.end_effector.body!r}")
        eb = self.bodies[names.index(self.end_effector.body)]
        if self.end_effector.x is not None and not 0 <= self.end_effector.x <= eb.length:
            raise ValueError(f"end_effector.x: {self.end_effector.x} outside [0, {eb.length}]")
        return self

    def with_options(self, modes: int | None = None, reduction: str | None = None,
                     elements: int | None = None,
                     kinematics: str | None = None) -> ManipulatorSpec:
        """A copy with other modes / reduction / element count / kinematics (validated
        again)."""
        data = self.model_dump()
        if kinematics is not None:
            data["kinematics"] = kinematics
        if modes is not None:
            data["modes"] = modes
            for b in data["bodies"]:
                b["modes"] = None
        if reduction is not None:
            data["reduction"] = reduction
        if elements is not None:
            data["elements"] = elements
        return ManipulatorSpec.model_validate(data)

    def build(self):
        """Assemble the flexible multibody system of this spec: a FlexibleMultibodySystem,
        or, when the spec has ``loops``, a ConstrainedSystem around it (Eq. (25))."""
        tree = self.build_tree()
        tree.spec = self  # the data it was built from (jobs and workers rebuild from it)
        if not self.loops:
            return tree
        names = [b.name for b in self.bodies]
        loops = [LoopClosure(MarkedPoint(names.index(lp.body_a), float(lp.x_a)),
                             MarkedPoint(names.index(lp.body_b), float(lp.x_b)), lp.name)
                 for lp in self.loops]
        return ConstrainedSystem(tree, loops)

    def build_tree(self) -> FlexibleMultibodySystem:
        """Assemble the flexible multibody system (the cut tree if there are loops)."""
        mat = self.material
        names = [b.name for b in self.bodies]
        bodies, joints = [], []
        for i, b in enumerate(self.bodies):
            parts = []
            for p in b.parts:
                if p.kind == "rigid":
                    parts.append(RigidPart(p.start, p.end, p.mass, p.inertia, p.centre,
                                           p.centre_y))
                else:
                    parts.append(ElasticPart(
                        p.start, p.end, p.E or mat.E, p.rho or mat.rho, p.thickness, p.height,
                        self.elements or p.elements,
                        mat.damping if p.damping is None else p.damping))
            bodies.append(Body(b.name, parts, modes=b.modes or self.modes,
                               reduction=self.reduction))
            j = b.joint
            parent = -1 if j.parent == "ground" else names.index(j.parent)
            at = (tuple(float(a) for a in j.at) if isinstance(j.at, tuple | list)
                  else (float(j.at), 0.0))
            joints.append(Joint(i, parent, j.kind, at, j.angle, j.axis, j.actuated))
        ee = self.end_effector
        bi = names.index(ee.body)
        x = self.bodies[bi].length if ee.x is None else ee.x
        cls = QuadraticSystem if self.kinematics == "quadratic" else FlexibleMultibodySystem
        return cls(bodies, joints, {"end_effector": MarkedPoint(bi, x, ee.y)},
                   gravity=self.gravity, name=self.name)
