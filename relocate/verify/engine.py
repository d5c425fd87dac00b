"""A geometrically exact model of a ManipulatorSpec in Exudyn (the independent engine).

The model is built from the spec's data alone (``relocate.systems.ManipulatorSpec``), not
from the project's modal model:

- every elastic part is a chain of ``elements`` ANCF cable elements
  (``ObjectANCFCable2D``: a planar Euler-Bernoulli beam with exact kinematics, axial strain
  and curvature measured nonlinearly, no shear, no rotary inertia of the cross-section);
  consecutive elastic parts share their node;
- consecutive rigid parts of a body are one ``ObjectRigidBody2D`` (their total mass at
  their common centre of mass, the inertia about it by the parallel-axis theorem);
- a rigid part and an elastic part that touch are clamped (``ObjectJointGeneric`` between
  the rigid body and the cable node: both positions and the slope angle);
- a revolute joint is ``ObjectJointRevolute2D`` between the parent's point at the station
  ``at`` (or the ground point) and the child's frame point (x = 0); a prismatic joint on the
  ground is ``ObjectJointPrismatic2D`` (rotation locked); the cut joint of a kinematic loop
  is one more ``ObjectJointRevolute2D``;
- material damping: the project's Kelvin-Voigt D = beta_d K becomes the cable's
  ``bendingDamping = beta_d E I`` and ``axialDamping = beta_d E A``: the element's bending
  moment is ``EI kappa + bendingDamping kappa_dot`` and its axial force
  ``EA eps + axialDamping eps_dot``, whose linearization about the straight beam is
  exactly beta_d times the stiffness terms;
- inputs (the actuated joints in body order, as the project's B): a joint torque acts on
  the child's frame body and its reaction on the parent's body at the joint (a
  ``LoadTorqueVector`` pair); a car force along the rail on the car (``LoadForceVector``).

The joint coordinates are those of the project (``relocate.model.system``): a revolute
joint's angle is the child frame's angle minus the attachment frame's angle minus the
joint's ``angle``, where the attachment frame follows the parent's deformation (the
rigid part that carries the station); a prismatic coordinate is the slide along the axis.

Time integration: Exudyn's generalized-alpha (index-3 constraints, spectral radius 0.9
by default), a fixed step ``step``; the joint PID is a torsional spring-damper per
revolute joint (``ObjectConnectorTorsionalSpringDamper``, its offset and velocity offset
set to the references before every step, so the proportional and derivative parts are
implicit), a coordinate spring-damper per car (``ObjectConnectorCoordinateSpringDamperExt``)
and, explicitly from the state at the start of every step, the integral part and any
off-diagonal gain.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "EngineUnavailable",
    "import_exudyn",
    "start_configuration",
    "EngineModel",
    "EngineRun",
    "PIDGains",
    "DEFAULT_ELEMENTS",
    "DEFAULT_STEP",
    "SPECTRAL_RADIUS",
]

#: ANCF cable elements per elastic part (default)
DEFAULT_ELEMENTS = 8
#: time step of the generalized-alpha integration (s)
DEFAULT_STEP = 1e-4
#: spectral radius at infinity of the generalized-alpha method (Exudyn's default)
SPECTRAL_RADIUS = 0.9
_TOL = 1e-9  # m: stations closer than this coincide
VERBOSE = 0
#: absolute Newton tolerance on the residual (forces, N and N m). Exudyn's default 1e-10
#: is below the residual's round-off floor of this model (about 2e-8, seen while the
#: inputs are still zero), so Newton would never converge; 1e-6 N on masses of the order
#: of 0.1-1 kg is an acceleration error below 1e-5 m/s^2.
NEWTON_ATOL = 1e-6


class EngineUnavailable(ImportError):
    """Exudyn is not installed (``pip install "relocate[verify]"``)."""


def import_exudyn():
    """Import Exudyn, or raise EngineUnavailable with the install command.

    Returns
    -------
    module
        the ``exudyn`` module.
    """
    try:
        import exudyn  # noqa: F401
        import exudyn.itemInterface  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise EngineUnavailable(
            "the engine 'exudyn' is not installed: pip install 'relocate[verify]' "
            "(or pip install 'exudyn>=1.9,<2')") from exc
    return exudyn


def start_configuration(spec) -> np.ndarray:
    """Joint coordinates at the start of the spec's trajectory, by rigid inverse
    kinematics of a two-link arm (the serial presets and user arms of that topology).

    Two revolute joints in a chain from the ground, the end-effector on the second body:
    the arms taken rigid, the elbow on the branch where the second body's angle relative
    to the first lies in (0, pi) (the branch 0 < y2 < pi of the paper's Eq. (10) for the
    presets). Computed here from the spec alone, in closed form.

    Parameters
    ----------
    spec : ManipulatorSpec with a ``trajectory``

    Returns
    -------
    ndarray (2,), the joint coordinates (project convention, joint ``angle`` offsets
    removed)

    Raises
    ------
    ValueError for another topology (give the start by a feedforward CSV instead: its
    first row) or a start out of reach.
    """
    b = spec.bodies
    ok = (not spec.loops and spec.trajectory is not None and len(b) == 2
          and all(x.joint.kind == "revolute" for x in b) and b[0].joint.parent == "ground"
          and b[1].joint.parent == b[0].name and spec.end_effector.body == b[1].name
          and abs(spec.end_effector.y) == 0.0)
    if not ok:
        raise ValueError(f"{spec.name!r}: the start configuration is computed for two-link "
                         "arms only; give a feedforward CSV (its first row is the start)")
    at = b[0].joint.at
    P0 = np.array(at if isinstance(at, tuple | list) else (0.0, 0.0), float)
    l1 = float(b[1].joint.at)
    l2 = b[1].length if spec.end_effector.x is None else float(spec.end_effector.x)
    target = np.asarray(spec.trajectory.start, float) - P0
    d2 = float(target @ target)
    c = (d2 - l1**2 - l2**2) / (2 * l1 * l2)
    if not -1.0 <= c <= 1.0:
        raise ValueError(f"{spec.name!r}: the trajectory start {spec.trajectory.start} is out "
                         "of reach")
    gamma = math.acos(c)
    theta1 = math.atan2(target[1], target[0]) - math.atan2(l2 * math.sin(gamma),
                                                          l1 + l2 * math.cos(gamma))
    return np.array([theta1 - b[0].joint.angle, gamma - b[1].joint.angle])


@dataclass(frozen=True)
class PIDGains:
    """Joint (or car) PID gains, matrices over the actuated joints (m x m):
    ``u_fb = kp e + ki int(e) dt + kd de/dt`` with ``e = q_ref - q``; ``label`` says how
    they were obtained."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    label: str = ""

    def to_dict(self) -> dict:
        """The gains as JSON-able lists."""
        return {"kp": np.asarray(self.kp).tolist(), "ki": np.asarray(self.ki).tolist(),
                "kd": np.asarray(self.kd).tolist(), "label": self.label}


@dataclass
class EngineRun:
    """A time integration of the engine model.

    ``t`` (T,) output times; ``r_ee`` (T, 2) end-effector (far end of the end-effector
    point, exact kinematics); ``q_r``, ``qd_r`` (T, n_r) joint coordinates and rates;
    ``u`` (T, m) the total inputs at the start of each step (feedforward + feedback);
    ``loop_residual`` (T,) the largest distance of the two points of a cut loop joint
    (m, 0 without loops); ``status`` ``ok`` or ``failed`` (``message``); ``info`` solver data.
    """

    t: np.ndarray
    r_ee: np.ndarray
    q_r: np.ndarray
    qd_r: np.ndarray
    u: np.ndarray
    loop_residual: np.ndarray
    status: str = "ok"
    message: str = ""
    info: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True if the integration reached the end."""
        return self.status == "ok"


def _rot(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


class _Segment:
    """A run of parts of one body: a rigid group or an elastic part."""

    def __init__(self, kind, start, end):
        self.kind, self.start, self.end = kind, start, end
        self.node = None      # rigid: node index
        self.obj = None       # rigid: object index
        self.centre = None    # rigid: (xc, yc) in the body frame
        self.nodes = []       # elastic: node indices
        self.elements = []    # elastic: object indices
        self.le = None        # elastic: element length


class EngineModel:
    """The Exudyn model of a ManipulatorSpec at a given start configuration.

    Parameters
    ----------
    spec : ManipulatorSpec (relocate.systems); its ``modes``/``reduction``/``elements``
        play no role here
    q_r0 : joint coordinates of the start configuration (n_r,), in the project's
        convention (body order); the arms start undeformed there, at rest unless
        ``qd_r0`` is given. For a spec with loops, q_r0 is first projected onto the
        rigid loop closure (smallest change, Gauss-Newton).
    qd_r0 : joint rates at the start (n_r,), default 0 (rigid-body velocity field)
    elements : ANCF elements per elastic part
    lock : lock every joint (for the locked-joint frequencies)
    stiffness_factor : multiplies E of every elastic part (rigid-limit studies)
    damping : use the spec's material damping (False: undamped)
    """

    def __init__(self, spec, q_r0, qd_r0=None, *, elements: int = DEFAULT_ELEMENTS,
                 lock: bool = False, stiffness_factor: float = 1.0, damping: bool = True):
        self.exu = import_exudyn()
        self.spec = spec
        self.elements = int(elements)
        if self.elements < 1:
            raise ValueError("elements must be >= 1")
        self.names = [b.name for b in spec.bodies]
        self.n_r = len(spec.bodies)
        self.actuated = [i for i, b in enumerate(spec.bodies) if b.joint.actuated]
        self.m = len(self.actuated)
        q_r0 = np.asarray(q_r0, float).reshape(-1)
        if q_r0.size != self.n_r:
            raise ValueError(f"q_r0 has {q_r0.size} entries, the spec {self.n_r} joints")
        self.qd_r0 = np.zeros(self.n_r) if qd_r0 is None else np.asarray(qd_r0, float)
        self.q_r0 = self._close_loops(q_r0) if spec.loops else q_r0.copy()
        self.lock = lock
        self.stiffness_factor = float(stiffness_factor)
        self.damping = bool(damping)
        self._build()

    # ------------------------------------------------------------ rigid kinematics
    def _rigid_frames(self, q_r):
        """(origin (2,), angle) of every body frame for joint coordinates q_r, undeformed."""
        frames = []
        for i, b in enumerate(self.spec.bodies):
            j = b.joint
            if j.parent == "ground":
                P = np.array(j.at if isinstance(j.at, tuple | list) else (0.0, 0.0), float)
                beta = 0.0
            else:
                R, th = frames[self.names.index(j.parent)]
                P = R + _rot(th) @ np.array([float(j.at), 0.0])
                beta = th
            if j.kind == "revolute":
                frames.append((P, beta + j.angle + q_r[i]))
            else:
                d = _rot(beta + j.axis) @ np.array([1.0, 0.0])
                frames.append((P + d * q_r[i], beta + j.angle))
        return frames

    def _rigid_point(self, q_r, body: int, x: float):
        R, th = self._rigid_frames(q_r)[body]
        return R + _rot(th) @ np.array([x, 0.0])

    def _loop_residual_rigid(self, q_r):
        out = []
        for lp in self.spec.loops:
            a = self._rigid_point(q_r, self.names.index(lp.body_a), lp.x_a)
            b = self._rigid_point(q_r, self.names.index(lp.body_b), lp.x_b)
            out.append(a - b)
        return np.concatenate(out)

    def _close_loops(self, q):
        q = q.copy()
        for _ in range(50):
            c = self._loop_residual_rigid(q)
            if np.abs(c).max() < 1e-14:
                break
            J = np.empty((c.size, q.size))
            for k in range(q.size):
                dq = np.zeros_like(q)
                dq[k] = 1e-7
                J[:, k] = (self._loop_residual_rigid(q + dq) - c) / 1e-7
            q = q - np.linalg.pinv(J) @ c
        if np.abs(self._loop_residual_rigid(q)).max() > 1e-10:
            raise ValueError("the start configuration does not close the kinematic loop")
        return q

    # ------------------------------------------------------------------ building
    def _segments(self, body):
        segs = []
        for p in sorted(body.parts, key=lambda p: p.start):
            if p.kind == "rigid":
                if segs and segs[-1].kind == "rigid":
                    segs[-1].end = max(segs[-1].end, p.end)
                    segs[-1].parts.append(p)
                else:
                    s = _Segment("rigid", p.start, p.end)
                    s.parts = [p]
                    segs.append(s)
            else:
                s = _Segment("elastic", p.start, p.end)
                s.part = p
                segs.append(s)
        return segs

    def _build(self):
        exu = self.exu
        from exudyn.itemInterface import (
            MarkerBodyPosition,
            MarkerBodyRigid,
            MarkerNodeCoordinate,
            MarkerNodeRigid,
            NodePoint2DSlope1,
            NodePointGround,
            NodeRigidBody2D,
            ObjectANCFCable2D,
            ObjectGround,
            ObjectJointGeneric,
            ObjectJointPrismatic2D,
            ObjectJointRevolute2D,
            ObjectRigidBody2D,
        )

        self._I = {"MarkerBodyPosition": MarkerBodyPosition, "MarkerBodyRigid": MarkerBodyRigid,
                   "MarkerNodeCoordinate": MarkerNodeCoordinate,
                   "MarkerNodeRigid": MarkerNodeRigid, "NodePointGround": NodePointGround}
        self.SC = exu.SystemContainer()
        mbs = self.mbs = self.SC.AddSystem()
        mat = self.spec.material
        self.ground = mbs.AddObject(ObjectGround())
        frames = self._rigid_frames(self.q_r0)
        frames_d = self._frame_rates()
        self.bodies = []
        self.coordinates = {"rigid": 0, "cable": 0}
        for i, b in enumerate(self.spec.bodies):
            R, th = frames[i]
            Rd, thd = frames_d[i]
            A = _rot(th)
            segs = self._segments(b)
            shared = None  # the last cable node of the previous elastic segment
            for s in segs:
                if s.kind == "rigid":
                    m = sum(p.mass for p in s.parts)
                    if m > 0:
                        xc = sum(p.mass * (p.centre if p.centre is not None
                                           else 0.5 * (p.start + p.end)) for p in s.parts) / m
                        yc = sum(p.mass * p.centre_y for p in s.parts) / m
                    else:
                        xc, yc = 0.5 * (s.start + s.end), 0.0
                    J = 0.0
                    for p in s.parts:
                        px = p.centre if p.centre is not None else 0.5 * (p.start + p.end)
                        J += p.inertia + p.mass * ((px - xc) ** 2 + (p.centre_y - yc) ** 2)
                    s.centre = (xc, yc)
                    pos = R + A @ np.array([xc, yc])
                    vel = Rd + thd * (A @ np.array([-yc, xc]))
                    s.node = mbs.AddNode(NodeRigidBody2D(
                        referenceCoordinates=[pos[0], pos[1], th],
                        initialVelocities=[vel[0], vel[1], thd]))
                    s.obj = mbs.AddObject(ObjectRigidBody2D(nodeNumber=s.node, mass=m,
                                                            inertia=J))
                    s.angle0 = th
                    s.mass, s.inertia = m, J
                    self.coordinates["rigid"] += 3
                    shared = None
                else:
                    p = s.part
                    E = (p.E or mat.E) * self.stiffness_factor
                    rho = p.rho or mat.rho
                    beta_d = mat.damping if p.damping is None else p.damping
                    if not self.damping:
                        beta_d = 0.0
                    Acs = p.thickness * p.height
                    I2 = p.height * p.thickness**3 / 12.0
                    n = self.elements
                    s.le = (p.end - p.start) / n
                    d = A @ np.array([1.0, 0.0])
                    s.slope0 = d.copy()
                    for k in range(n + 1):
                        if k == 0 and shared is not None:
                            s.nodes.append(shared)
                            continue
                        x = p.start + k * s.le
                        pos = R + A @ np.array([x, 0.0])
                        vel = Rd + thd * (A @ np.array([0.0, x]))
                        sd = thd * (A @ np.array([0.0, 1.0]))
                        s.nodes.append(mbs.AddNode(NodePoint2DSlope1(
                            referenceCoordinates=[pos[0], pos[1], d[0], d[1]],
                            initialVelocities=[vel[0], vel[1], sd[0], sd[1]])))
                        self.coordinates["cable"] += 4
                    for k in range(n):
                        s.elements.append(mbs.AddObject(ObjectANCFCable2D(
                            nodeNumbers=[s.nodes[k], s.nodes[k + 1]], length=s.le,
                            massPerLength=rho * Acs, bendingStiffness=E * I2,
                            axialStiffness=E * Acs, bendingDamping=beta_d * E * I2,
                            axialDamping=beta_d * E * Acs)))
                    shared = s.nodes[-1]
            # clamps between touching rigid and elastic segments
            for a, c in zip(segs, segs[1:], strict=False):
                if a.kind == c.kind == "elastic":
                    continue
                x = a.end
                m0 = self._frame_marker(a, x)
                m1 = self._frame_marker(c, x)
                mbs.AddObject(ObjectJointGeneric(markerNumbers=[m0, m1],
                                                 constrainedAxes=[1, 1, 0, 0, 0, 1]))
            self.bodies.append(segs)
        # joints
        self.joint_info = []
        for i, b in enumerate(self.spec.bodies):
            j = b.joint
            child = self._segment_at(i, 0.0)
            if j.parent == "ground":
                at = np.array(j.at if isinstance(j.at, tuple | list) else (0.0, 0.0), float)
                parent_seg = None
                mp = mbs.AddMarker(MarkerBodyRigid(bodyNumber=self.ground,
                                                   localPosition=[at[0], at[1], 0.0]))
                mpp = mp
            else:
                pi = self.names.index(j.parent)
                parent_seg = self._segment_at(pi, float(j.at), prefer="rigid")
                mpp = self._point_marker(parent_seg, float(j.at))
                mp = self._frame_marker(parent_seg, float(j.at)) if (
                    parent_seg.kind == "rigid" or self._node_at(parent_seg, float(j.at))
                    is not None) else None
                at = None
            mc = self._frame_marker(child, 0.0)
            if j.kind == "revolute":
                mcp = self._point_marker(child, 0.0)
                mbs.AddObject(ObjectJointRevolute2D(markerNumbers=[mpp, mcp]))
            else:
                if j.parent != "ground":
                    raise ValueError(f"body {b.name!r}: the engine supports prismatic joints "
                                     "on the ground only")
                d = np.array([math.cos(j.axis), math.sin(j.axis), 0.0])
                th_c = j.angle
                nrm_global = np.array([-math.sin(j.axis), math.cos(j.axis)])
                nrm_local = _rot(-th_c) @ nrm_global
                mbs.AddObject(ObjectJointPrismatic2D(
                    markerNumbers=[mp, mc], axisMarker0=d.tolist(),
                    normalMarker1=[nrm_local[0], nrm_local[1], 0.0], constrainRotation=True))
            if mp is None and j.kind == "revolute":
                raise ValueError(f"body {b.name!r}: its joint sits inside an elastic part of "
                                 f"{j.parent!r} away from a node; the engine needs a rigid part "
                                 "or a node there")
            self.joint_info.append({"kind": j.kind, "parent_seg": parent_seg, "child": child,
                                    "m_parent": mp, "m_child": mc, "at": at,
                                    "axis": j.axis, "angle": j.angle,
                                    "x_parent": None if j.parent == "ground" else float(j.at)})
        # loop joints
        self.loop_markers = []
        for lp in self.spec.loops:
            sa = self._segment_at(self.names.index(lp.body_a), lp.x_a, prefer="rigid")
            sb = self._segment_at(self.names.index(lp.body_b), lp.x_b, prefer="rigid")
            ma = self._point_marker(sa, lp.x_a)
            mb = self._point_marker(sb, lp.x_b)
            mbs.AddObject(ObjectJointRevolute2D(markerNumbers=[ma, mb]))
            self.loop_markers.append((ma, mb))
        # end-effector
        ee = self.spec.end_effector
        bi = self.names.index(ee.body)
        x_ee = self.spec.bodies[bi].length if ee.x is None else ee.x
        if abs(ee.y) > 0:
            raise ValueError("the engine takes end-effector points on the body axis (y = 0)")
        self.ee_marker = self._point_marker(self._segment_at(bi, x_ee, prefer="rigid"), x_ee)
        if self.lock:
            self._lock_joints()
        mbs.Assemble()
        self._q_offsets = np.zeros(self.n_r)
        # the engine's joint coordinates equal q_r0 at the start by construction; the
        # offsets only absorb rounding (and 2 pi turns of the start angles)
        self._q_offsets = self.q_r0 - self._joint_coordinates()[0]
        if np.abs(self._q_offsets - np.round(self._q_offsets / (2 * np.pi)) * 2 * np.pi).max() \
                > 1e-9:
            raise RuntimeError(f"engine joint coordinates off by {self._q_offsets}")

    def _frame_rates(self):
        """(origin velocity, angular velocity) of every body frame at (q_r0, qd_r0)."""
        h = 1e-7
        f0 = self._rigid_frames(self.q_r0)
        f1 = self._rigid_frames(self.q_r0 + h * self.qd_r0)
        return [((R1 - R0) / h, (t1 - t0) / h) for (R0, t0), (R1, t1) in zip(f0, f1, strict=True)]

    def _segment_at(self, body: int, x: float, prefer: str = "rigid"):
        segs = self.bodies[body]
        hits = [s for s in segs if s.start - _TOL <= x <= s.end + _TOL]
        if not hits:
            raise ValueError(f"station {x} outside body {self.names[body]!r}")
        for s in hits:
            if s.kind == prefer:
                return s
        return hits[0]

    def _node_at(self, s, x):
        if s.kind != "elastic":
            return None
        k = (x - s.start) / s.le
        if abs(k - round(k)) * s.le < _TOL:
            return s.nodes[int(round(k))]
        return None

    def _frame_marker(self, s, x):
        """A rigid marker (position + orientation) of segment ``s`` at station ``x``."""
        key = ("rigid", id(s), round(x, 12))
        cache = self.__dict__.setdefault("_markers", {})
        if key in cache:
            return cache[key]
        if s.kind == "rigid":
            xc, yc = s.centre
            m = self.mbs.AddMarker(self._I["MarkerBodyRigid"](
                bodyNumber=s.obj, localPosition=[x - xc, -yc, 0.0]))
        else:
            node = self._node_at(s, x)
            if node is None:
                raise ValueError(f"no cable node at station {x}")
            m = self.mbs.AddMarker(self._I["MarkerNodeRigid"](nodeNumber=node))
        cache[key] = m
        return m

    def _point_marker(self, s, x):
        """A position marker of segment ``s`` at station ``x`` on the body axis."""
        if s.kind == "rigid":
            return self._frame_marker(s, x)
        k = min(int((x - s.start) / s.le), len(s.elements) - 1)
        xl = x - s.start - k * s.le
        return self.mbs.AddMarker(self._I["MarkerBodyPosition"](
            bodyNumber=s.elements[k], localPosition=[xl, 0.0, 0.0]))

    def _lock_joints(self):
        from exudyn.itemInterface import ObjectJointGeneric

        for info in self.joint_info:
            if info["kind"] == "revolute":
                if info["m_parent"] is None:
                    raise ValueError("cannot lock a joint inside an elastic part")
                self.mbs.AddObject(ObjectJointGeneric(
                    markerNumbers=[info["m_parent"], info["m_child"]],
                    constrainedAxes=[0, 0, 0, 0, 0, 1]))
            else:
                from exudyn.itemInterface import ObjectConnectorCoordinate

                seg = info["child"]
                c = 0 if abs(math.cos(info["axis"])) >= abs(math.sin(info["axis"])) else 1
                mg = self.mbs.AddMarker(self._I["MarkerNodeCoordinate"](
                    nodeNumber=self._ground_node(), coordinate=0))
                mn = self.mbs.AddMarker(self._I["MarkerNodeCoordinate"](
                    nodeNumber=seg.node, coordinate=c))
                self.mbs.AddObject(ObjectConnectorCoordinate(markerNumbers=[mg, mn]))

    def _ground_node(self):
        if getattr(self, "_gnode", None) is None:
            self._gnode = self.mbs.AddNode(self._I["NodePointGround"](
                referenceCoordinates=[0, 0, 0]))
        return self._gnode

    # ------------------------------------------------------------- state readers
    def _angle(self, s, x):
        """(angle, rate) of the frame of segment ``s`` at station ``x`` now."""
        ov = self.exu.OutputVariableType
        if s.kind == "rigid":
            c = self.mbs.GetNodeOutput(s.node, ov.Coordinates)
            cd = self.mbs.GetNodeOutput(s.node, ov.Coordinates_t)
            return float(s.angle0 + c[2]), float(cd[2])
        node = self._node_at(s, x)
        slope = s.slope0 + np.asarray(self.mbs.GetNodeOutput(node, ov.Coordinates))[2:4]
        sd = np.asarray(self.mbs.GetNodeOutput(node, ov.Coordinates_t))[2:4]
        ang = math.atan2(slope[1], slope[0])
        # continue the reference angle (no jump at +-pi)
        ang0 = math.atan2(s.slope0[1], s.slope0[0])
        ang = ang0 + (ang - ang0 + math.pi) % (2 * math.pi) - math.pi
        rate = (slope[0] * sd[1] - slope[1] * sd[0]) / float(slope @ slope)
        return ang, rate

    def _joint_coordinates(self):
        """Joint coordinates and rates (n_r,) now, in the project's convention."""
        ov = self.exu.OutputVariableType
        q = np.zeros(self.n_r)
        qd = np.zeros(self.n_r)
        for i, info in enumerate(self.joint_info):
            ch, chd = self._angle(info["child"], 0.0)
            if info["kind"] == "revolute":
                if info["parent_seg"] is None:
                    pa, pad = 0.0, 0.0
                else:
                    pa, pad = self._angle(info["parent_seg"], info["x_parent"])
                q[i] = ch - pa - info["angle"]
                qd[i] = chd - pad
            else:
                r = np.asarray(self.mbs.GetMarkerOutput(info["m_child"], ov.Position))[:2]
                v = np.asarray(self.mbs.GetMarkerOutput(info["m_child"], ov.Velocity))[:2]
                d = np.array([math.cos(info["axis"]), math.sin(info["axis"])])
                q[i] = (r - info["at"]) @ d
                qd[i] = v @ d
        return q + self._q_offsets, qd

    def joint_state(self):
        """The current joint coordinates and rates (n_r,), project convention.

        Returns
        -------
        q_r, qd_r : ndarray (n_r,)
        """
        return self._joint_coordinates()

    def end_effector(self):
        """The current end-effector position (2,) (m)."""
        ov = self.exu.OutputVariableType
        return np.asarray(self.mbs.GetMarkerOutput(self.ee_marker, ov.Position))[:2]

    def loop_residual(self):
        """The largest distance (m) between the two points of a cut loop joint now."""
        ov = self.exu.OutputVariableType
        out = 0.0
        for ma, mb in self.loop_markers:
            a = np.asarray(self.mbs.GetMarkerOutput(ma, ov.Position))[:2]
            b = np.asarray(self.mbs.GetMarkerOutput(mb, ov.Position))[:2]
            out = max(out, float(np.linalg.norm(a - b)))
        return out

    # ------------------------------------------------------------- linearization
    def frequencies(self, n: int | None = None) -> np.ndarray:
        """Undamped natural frequencies (Hz) of the model linearized at its start
        configuration (at rest), constraints included by Exudyn's null-space projection.

        Parameters
        ----------
        n : only the lowest ``n`` elastic frequencies (default: all)

        Returns
        -------
        ndarray, ascending. With free joints the mechanism's rigid-body modes (as many
        as its degrees of freedom, ``n_r - 2 * loops``) are dropped.
        """
        sim = self.exu.SimulationSettings()
        w2, _ = self.mbs.ComputeODE2Eigenvalues(simulationSettings=sim,
                                                useAbsoluteValues=True)
        f = np.sort(np.sqrt(np.abs(np.asarray(w2, float))) / (2 * np.pi))
        f = f[self.rigid_modes:]
        return f if n is None else f[:n]

    @property
    def rigid_modes(self) -> int:
        """Degrees of freedom of the rigid mechanism (0 with locked joints)."""
        return 0 if self.lock else self.n_r - 2 * len(self.spec.loops)

    # ------------------------------------------------------------------ simulate
    def simulate(self, horizon: float, u_ff, *, step: float = DEFAULT_STEP,
                 references=None, gains: PIDGains | None = None,
                 loads=None, output_dt: float | None = None,
                 spectral_radius: float = SPECTRAL_RADIUS,
                 newton_tol: float = 1e-8, newton_atol: float | None = None) -> EngineRun:
        """Integrate the model over [0, horizon] with the inputs ``u_ff(t)`` (+ PID).

        Parameters
        ----------
        horizon : end time (s)
        u_ff : callable t -> (m,) feedforward inputs of the actuated joints (N m or N)
        step : fixed time step (s)
        references : callable t -> (q_ref (m,), qd_ref (m,)) of the actuated joint
            coordinates, needed with ``gains``
        gains : PIDGains, or None for the open loop
        loads : optional list of (marker-less) extra loads: callables
            ``f(engine) -> None`` run once before assembling (tests add tip forces)
        output_dt : sampling of the result (s; default ``step``)
        spectral_radius : of the generalized-alpha method
        newton_tol : relative tolerance of Newton's method per step (Exudyn's default)
        newton_atol : its absolute tolerance on the residual (N, N m; default NEWTON_ATOL
            times ``stiffness_factor`` when above 1: the round-off floor scales with it)

        Returns
        -------
        EngineRun
        """
        exu = self.exu
        from exudyn.itemInterface import (
            LoadForceVector,
            LoadTorqueVector,
            NodeGenericData,
            ObjectConnectorCoordinateSpringDamperExt,
            ObjectConnectorTorsionalSpringDamper,
        )

        if getattr(self, "_simulated", False):
            raise RuntimeError("an EngineModel integrates once; build a new one")
        self._simulated = True
        t_wall = time.perf_counter()
        mbs = self.mbs
        m = self.m
        u_now = np.zeros(m)       # total input of the current step (recorded)
        u_explicit = np.zeros(m)  # integral + off-diagonal feedback, held over a step
        state = {"t": 0.0}
        use_fb = gains is not None
        if use_fb and references is None:
            raise ValueError("a PID needs the joint references")
        kp = np.atleast_2d(gains.kp) if use_fb else np.zeros((m, m))
        kd = np.atleast_2d(gains.kd) if use_fb else np.zeros((m, m))
        ki = np.atleast_2d(gains.ki) if use_fb else np.zeros((m, m))
        kp_off = kp - np.diag(np.diag(kp))
        kd_off = kd - np.diag(np.diag(kd))
        pd_connectors = []
        # the inputs: one load (pair) per actuated joint
        for c, i in enumerate(self.actuated):
            info = self.joint_info[i]

            def uf(mbs_, t, load, c=c):
                return float(u_ff(t)[c]) + u_explicit[c]

            if info["kind"] == "revolute":
                def tq(mbs_, t, load, c=c, uf=uf):
                    return [0.0, 0.0, uf(mbs_, t, load)]

                def tq_r(mbs_, t, load, c=c, uf=uf):
                    return [0.0, 0.0, -uf(mbs_, t, load)]

                mbs.AddLoad(LoadTorqueVector(markerNumber=info["m_child"],
                                             loadVectorUserFunction=tq))
                if info["m_parent"] is not None and info["parent_seg"] is not None:
                    mbs.AddLoad(LoadTorqueVector(markerNumber=info["m_parent"],
                                                 loadVectorUserFunction=tq_r))
                if use_fb:
                    gn = mbs.AddNode(NodeGenericData(initialCoordinates=[0.0],
                                                     numberOfDataCoordinates=1))
                    mp = info["m_parent"]
                    oc = mbs.AddObject(ObjectConnectorTorsionalSpringDamper(
                        markerNumbers=[mp, info["m_child"]], nodeNumber=gn,
                        stiffness=float(kp[c, c]), damping=float(kd[c, c])))
                    pd_connectors.append(("revolute", c, oc))
            else:
                d = [math.cos(info["axis"]), math.sin(info["axis"]), 0.0]

                def fv(mbs_, t, load, c=c, uf=uf, d=d):
                    v = uf(mbs_, t, load)
                    return [v * d[0], v * d[1], 0.0]

                mbs.AddLoad(LoadForceVector(markerNumber=info["m_child"],
                                            loadVectorUserFunction=fv))
                if use_fb:
                    if abs(math.sin(info["axis"])) > 1e-12:
                        raise ValueError("the engine's car PID needs rails along x")
                    mg = mbs.AddMarker(self._I["MarkerNodeCoordinate"](
                        nodeNumber=self._ground_node(), coordinate=0))
                    mn = mbs.AddMarker(self._I["MarkerNodeCoordinate"](
                        nodeNumber=info["child"].node, coordinate=0))
                    oc = mbs.AddObject(ObjectConnectorCoordinateSpringDamperExt(
                        markerNumbers=[mg, mn], stiffness=float(kp[c, c]),
                        damping=float(kd[c, c])))
                    pd_connectors.append(("prismatic", c, oc))
        for extra in loads or []:
            extra(self)
        mbs.Assemble()
        # measured joint coordinate = connector's coordinate + offset: calibrate
        conn_offset = {}
        if use_fb:
            q_now, _ = self._joint_coordinates()
            for kind, c, oc in pd_connectors:
                i = self.actuated[c]
                if kind == "revolute":
                    rot0 = float(mbs.GetObjectOutput(oc, exu.OutputVariableType.Rotation))
                    conn_offset[c] = q_now[i] - rot0
                else:
                    # marker coordinate = displacement of the car node from its reference
                    conn_offset[c] = q_now[i]
            # the offsets before the first step: the initial accelerations are computed
            # with them (a zero offset would kick the joints at t = 0)
            q_ref, qd_ref = references(0.0)
            for _kind, c, oc in pd_connectors:
                mbs.SetObjectParameter(oc, "offset", float(q_ref[c] - conn_offset[c]))
                mbs.SetObjectParameter(oc, "velocityOffset", float(qd_ref[c]))
        nsteps = int(round(horizon / step))
        dt_out = step if output_dt is None else output_dt
        every = max(1, int(round(dt_out / step)))
        rec_t, rec_r, rec_q, rec_qd, rec_u, rec_c = [], [], [], [], [], []
        integral = np.zeros(m)
        last = {"t": None, "k": 0}

        def record(t):
            q, qd = self._joint_coordinates()
            rec_t.append(t)
            rec_r.append(self.end_effector())
            rec_q.append(q)
            rec_qd.append(qd)
            rec_u.append(u_now.copy())
            rec_c.append(self.loop_residual())

        def prestep(mbs_, t_end):
            # Exudyn calls this before each step with the step's END time; the state is
            # still the one at the step's start
            t = t_end - step
            q, qd = self._joint_coordinates()
            qa, qda = q[self.actuated], qd[self.actuated]
            if use_fb:
                if last["t"] is not None:
                    integral[:] += (t - last["t"]) * e_prev[0]
                q_ref, qd_ref = references(t_end)
                q_ref0, qd_ref0 = references(t)
                e_prev[0] = q_ref0 - qa
                u_explicit[:] = (ki @ integral + kp_off @ (q_ref0 - qa)
                                 + kd_off @ (qd_ref0 - qda))
                for _kind, c, oc in pd_connectors:
                    # implicit P and D: the spring's offset is the reference at the step's end
                    mbs_.SetObjectParameter(oc, "offset", float(q_ref[c] - conn_offset[c]))
                    mbs_.SetObjectParameter(oc, "velocityOffset", float(qd_ref[c]))
                fb_pd = kp.diagonal() * (q_ref0 - qa) + kd.diagonal() * (qd_ref0 - qda)
                u_now[:] = u_ff(t) + u_explicit + fb_pd
            else:
                u_now[:] = u_ff(t)
            if last["k"] % every == 0:
                record(t)
            last["k"] += 1
            last["t"] = t
            state["t"] = t
            return True

        e_prev = [np.zeros(m)]
        mbs.SetPreStepUserFunction(prestep)
        sim = exu.SimulationSettings()
        ti = sim.timeIntegration
        ti.numberOfSteps = nsteps
        ti.endTime = nsteps * step
        ti.verboseMode = VERBOSE
        ti.adaptiveStep = False
        ti.generalizedAlpha.spectralRadius = spectral_radius
        ti.newton.relativeTolerance = newton_tol
        ti.newton.absoluteTolerance = (NEWTON_ATOL * max(1.0, self.stiffness_factor)
                                       if newton_atol is None else newton_atol)
        ti.newton.useModifiedNewton = True
        sim.solution.file.write = False
        status, message = "ok", ""
        exu.config.printToConsole = False  # the per-step allocation note of user functions
        try:
            ok = exu.SolveDynamic(mbs, sim, solverType=exu.DynamicSolverType.GeneralizedAlpha,
                                  showHints=False, showCausingItems=False)
            if not ok:
                status, message = "failed", f"Exudyn stopped at t = {state['t']:.6g} s"
        except Exception as exc:  # noqa: BLE001 - Exudyn raises plain RuntimeError/ValueError
            status, message = "failed", f"Exudyn failed at t = {state['t']:.6g} s: {exc}"
        finally:
            exu.config.printToConsole = True
        if status == "ok" and last["k"] % every == 0:
            record(nsteps * step)
        info = {"engine": "exudyn", "engine_version": self.exu.__version__,
                "integrator": "generalized-alpha (index 3)", "spectral_radius": spectral_radius,
                "step": step, "steps": nsteps, "elements": self.elements,
                "coordinates": dict(self.coordinates), "seconds": time.perf_counter() - t_wall}
        if use_fb:
            info["gains"] = gains.to_dict()
        return EngineRun(np.asarray(rec_t), np.asarray(rec_r), np.asarray(rec_q),
                         np.asarray(rec_qd), np.asarray(rec_u), np.asarray(rec_c), status,
                         message, info)
