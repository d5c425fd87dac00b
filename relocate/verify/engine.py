"""A geometrically exact model of a ManipulatorSpec in Exudyn (the independent engine),
built from the spec's data alone, not from the project's modal model:

- every elastic part: ``elements`` ANCF cable elements (``ObjectANCFCable2D``: planar
  Euler-Bernoulli, exact kinematics, nonlinear axial strain and curvature, no shear, no
  rotary inertia of the cross-section); touching elastic parts share their node;
- touching rigid parts: one ``ObjectRigidBody2D`` (relocate.verify.segments), clamped to
  the touching cable nodes (``ObjectJointGeneric``: positions and slope angle);
- revolute joints ``ObjectJointRevolute2D`` (the parent's point at ``at`` to the child's
  x = 0), prismatic joints on the ground ``ObjectJointPrismatic2D`` (rotation locked), a
  cut loop joint one more ``ObjectJointRevolute2D``;
- damping: the project's Kelvin-Voigt D = beta_d K becomes ``bendingDamping = beta_d E I``
  and ``axialDamping = beta_d E A`` (bending moment ``EI kappa + bendingDamping kappa_dot``,
  axial force ``EA eps + axialDamping eps_dot``: linearized, beta_d times the stiffness).

Joint coordinates follow the project (relocate/model/system.py): a revolute angle is the
child frame's angle minus the attachment frame's (the rigid part, or cable node, that
carries the station) minus the joint's ``angle``; a prismatic one the slide along the
axis. Inputs, PID and time integration: relocate.verify.run (``EngineModel.simulate``).
"""

from __future__ import annotations

import math

import numpy as np

from .availability import EngineUnavailable, import_exudyn
from .kinematics import close_loops, frame_rates, rigid_frames, rot, start_configuration
from .linear import frequencies, lock_joints
from .run import DEFAULT_STEP, SPECTRAL_RADIUS, EngineRun, PIDGains, simulate
from .segments import rigid_group, segments
from .statics import add_gravity, static_coordinates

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
_TOL = 1e-9  # m: stations closer than this coincide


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
    static_start : with in-plane gravity, start from the static equilibrium with the
        joints held at q_r0 (relocate.verify.statics; ``start_coordinates``,
        ``static_start_info``), else undeformed
    """

    def __init__(self, spec, q_r0, qd_r0=None, *, elements: int = DEFAULT_ELEMENTS,
                 lock: bool = False, stiffness_factor: float = 1.0, damping: bool = True,
                 static_start: bool = True):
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
        self.q_r0 = close_loops(spec, q_r0) if spec.loops else q_r0.copy()
        self.lock = lock
        self.stiffness_factor = float(stiffness_factor)
        self.damping = bool(damping)
        self._build()
        self.start_coordinates, self.static_start_info = None, None
        if static_start and not lock and np.any(spec.gravity):
            self.start_coordinates, self.static_start_info = static_coordinates(
                EngineModel, spec, self.q_r0, elements=elements,
                stiffness_factor=stiffness_factor, damping=damping)

    # ------------------------------------------------------------------ building
    def _build(self):
        exu = self.exu
        from exudyn.itemInterface import ObjectGround

        self.SC = exu.SystemContainer()
        self.mbs = self.SC.AddSystem()
        self.ground = self.mbs.AddObject(ObjectGround())
        frames = rigid_frames(self.spec, self.q_r0)
        rates = frame_rates(self.spec, self.q_r0, self.qd_r0)
        self.bodies = []
        self.coordinates = {"rigid": 0, "cable": 0}
        for b, frame, rate in zip(self.spec.bodies, frames, rates, strict=True):
            segs = segments(b)
            shared = None  # the last cable node of the previous elastic segment
            for s in segs:
                if s.kind == "rigid":
                    self._add_rigid(s, frame, rate)
                    shared = None
                else:
                    shared = self._add_cable(s, frame, rate, shared)
            self._add_clamps(segs)
            self.bodies.append(segs)
        self.joint_info = [self._add_joint(i, b) for i, b in enumerate(self.spec.bodies)]
        self._add_loops()
        ee = self.spec.end_effector
        bi = self.names.index(ee.body)
        x_ee = self.spec.bodies[bi].length if ee.x is None else ee.x
        if abs(ee.y) > 0:
            raise ValueError("the engine takes end-effector points on the body axis (y = 0)")
        self.ee_segment, self.x_ee = self._segment_at(bi, x_ee, prefer="rigid"), x_ee
        self.ee_marker = self._point_marker(self.ee_segment, x_ee)
        if np.any(self.spec.gravity):
            add_gravity(self)
        if self.lock:
            lock_joints(self)
        self.mbs.Assemble()
        self._q_offsets = np.zeros(self.n_r)
        # the engine's joint coordinates equal q_r0 at the start by construction; the
        # offsets only absorb rounding (and 2 pi turns of the start angles)
        self._q_offsets = self.q_r0 - self._joint_coordinates()[0]
        turns = np.round(self._q_offsets / (2 * np.pi)) * 2 * np.pi
        if np.abs(self._q_offsets - turns).max() > 1e-9:
            raise RuntimeError(f"engine joint coordinates off by {self._q_offsets}")

    def _add_rigid(self, s, frame, rate):
        """One rigid body for the rigid parts of segment ``s``: total mass at their centre,
        inertia about it (parallel-axis theorem)."""
        from exudyn.itemInterface import NodeRigidBody2D, ObjectRigidBody2D

        (R, th), (Rd, thd) = frame, rate
        A = rot(th)

        m, (xc, yc), J = rigid_group(s.parts)
        s.centre = (xc, yc)
        pos = R + A @ np.array([xc, yc])
        vel = Rd + thd * (A @ np.array([-yc, xc]))
        s.node = self.mbs.AddNode(NodeRigidBody2D(referenceCoordinates=[pos[0], pos[1], th],
                                                  initialVelocities=[vel[0], vel[1], thd]))
        s.obj = self.mbs.AddObject(ObjectRigidBody2D(nodeNumber=s.node, mass=m, inertia=J))
        s.angle0, s.mass, s.inertia = th, m, J
        self.coordinates["rigid"] += 3

    def _add_cable(self, s, frame, rate, shared):
        """The ANCF cable elements of elastic segment ``s``; returns its last node.
        Damping: bendingDamping = beta_d E I, axialDamping = beta_d E A (see the module
        docstring)."""
        from exudyn.itemInterface import NodePoint2DSlope1, ObjectANCFCable2D

        (R, th), (Rd, thd) = frame, rate
        A = rot(th)
        p, mat = s.part, self.spec.material
        E = (p.E or mat.E) * self.stiffness_factor
        rho = p.rho or mat.rho
        beta_d = (mat.damping if p.damping is None else p.damping) if self.damping else 0.0
        area, I2 = p.thickness * p.height, p.height * p.thickness**3 / 12.0
        n = self.elements
        s.le = (p.end - p.start) / n
        d = A @ np.array([1.0, 0.0])
        s.slope0 = d.copy()
        sd = thd * (A @ np.array([0.0, 1.0]))
        for k in range(n + 1):
            if k == 0 and shared is not None:
                s.nodes.append(shared)
                continue
            x = p.start + k * s.le
            pos = R + A @ np.array([x, 0.0])
            vel = Rd + thd * (A @ np.array([0.0, x]))
            s.nodes.append(self.mbs.AddNode(NodePoint2DSlope1(
                referenceCoordinates=[pos[0], pos[1], d[0], d[1]],
                initialVelocities=[vel[0], vel[1], sd[0], sd[1]])))
            self.coordinates["cable"] += 4
        for k in range(n):
            s.elements.append(self.mbs.AddObject(ObjectANCFCable2D(
                nodeNumbers=[s.nodes[k], s.nodes[k + 1]], length=s.le,
                massPerLength=rho * area, bendingStiffness=E * I2, axialStiffness=E * area,
                bendingDamping=beta_d * E * I2, axialDamping=beta_d * E * area)))
        return s.nodes[-1]

    def _add_clamps(self, segs):
        """Clamp touching rigid and elastic segments: positions and slope angle."""
        from exudyn.itemInterface import ObjectJointGeneric

        for a, c in zip(segs, segs[1:], strict=False):
            if a.kind == c.kind == "elastic":
                continue  # they share their node
            m0, m1 = self._frame_marker(a, a.end), self._frame_marker(c, a.end)
            self.mbs.AddObject(ObjectJointGeneric(markerNumbers=[m0, m1],
                                                  constrainedAxes=[1, 1, 0, 0, 0, 1]))

    def _add_joint(self, i, b):
        """The joint of body ``i`` (revolute, or prismatic on the ground); its data for
        the readers, the loads and the PID."""
        from exudyn.itemInterface import (
            MarkerBodyRigid,
            ObjectJointPrismatic2D,
            ObjectJointRevolute2D,
        )

        j = b.joint
        child = self._segment_at(i, 0.0)
        at, parent_seg = None, None
        if j.parent == "ground":
            at = np.array(j.at if isinstance(j.at, tuple | list) else (0.0, 0.0), float)
            mp = mpp = self.mbs.AddMarker(MarkerBodyRigid(bodyNumber=self.ground,
                                                          localPosition=[at[0], at[1], 0.0]))
        else:
            x = float(j.at)
            parent_seg = self._segment_at(self.names.index(j.parent), x, prefer="rigid")
            mpp = self._point_marker(parent_seg, x)
            framed = parent_seg.kind == "rigid" or self._node_at(parent_seg, x) is not None
            mp = self._frame_marker(parent_seg, x) if framed else None
            if mp is None:
                raise ValueError(f"body {b.name!r}: its joint sits inside an elastic part of "
                                 f"{j.parent!r} away from a node; the engine needs a rigid "
                                 "part or a node there")
        mc = self._frame_marker(child, 0.0)
        if j.kind == "revolute":
            self.mbs.AddObject(ObjectJointRevolute2D(
                markerNumbers=[mpp, self._point_marker(child, 0.0)]))
        else:
            if j.parent != "ground":
                raise ValueError(f"body {b.name!r}: the engine supports prismatic joints on "
                                 "the ground only")
            nrm = rot(-j.angle) @ np.array([-math.sin(j.axis), math.cos(j.axis)])
            self.mbs.AddObject(ObjectJointPrismatic2D(
                markerNumbers=[mp, mc], axisMarker0=[math.cos(j.axis), math.sin(j.axis), 0.0],
                normalMarker1=[nrm[0], nrm[1], 0.0], constrainRotation=True))
        return {"kind": j.kind, "parent_seg": parent_seg, "child": child, "m_parent": mp,
                "m_child": mc, "at": at, "axis": j.axis, "angle": j.angle,
                "x_parent": None if j.parent == "ground" else float(j.at)}

    def _add_loops(self):
        """One revolute joint per cut loop joint."""
        from exudyn.itemInterface import ObjectJointRevolute2D

        self.loop_markers = []
        for lp in self.spec.loops:
            sa = self._segment_at(self.names.index(lp.body_a), lp.x_a, prefer="rigid")
            sb = self._segment_at(self.names.index(lp.body_b), lp.x_b, prefer="rigid")
            ma, mb = self._point_marker(sa, lp.x_a), self._point_marker(sb, lp.x_b)
            self.mbs.AddObject(ObjectJointRevolute2D(markerNumbers=[ma, mb]))
            self.loop_markers.append((ma, mb))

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
        from exudyn.itemInterface import MarkerBodyRigid, MarkerNodeRigid

        key = ("rigid", id(s), round(x, 12))
        cache = self.__dict__.setdefault("_markers", {})
        if key in cache:
            return cache[key]
        if s.kind == "rigid":
            xc, yc = s.centre
            m = self.mbs.AddMarker(MarkerBodyRigid(bodyNumber=s.obj,
                                                   localPosition=[x - xc, -yc, 0.0]))
        else:
            node = self._node_at(s, x)
            if node is None:
                raise ValueError(f"no cable node at station {x}")
            m = self.mbs.AddMarker(MarkerNodeRigid(nodeNumber=node))
        cache[key] = m
        return m

    def _point_marker(self, s, x):
        """A position marker of segment ``s`` at station ``x`` on the body axis."""
        from exudyn.itemInterface import MarkerBodyPosition

        if s.kind == "rigid":
            return self._frame_marker(s, x)
        k = min(int((x - s.start) / s.le), len(s.elements) - 1)
        xl = x - s.start - k * s.le
        return self.mbs.AddMarker(MarkerBodyPosition(bodyNumber=s.elements[k],
                                                     localPosition=[xl, 0.0, 0.0]))

    def ground_node(self):
        """A ground node (created once) for coordinate markers."""
        if getattr(self, "_gnode", None) is None:
            from exudyn.itemInterface import NodePointGround

            self._gnode = self.mbs.AddNode(NodePointGround(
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

    def end_effector_angle(self) -> float:
        """The current angle (rad) of the end-effector body's axis at the end-effector
        (phi of the pose task): of its rigid part, or the cable's slope at its node."""
        return self._angle(self.ee_segment, self.x_ee)[0]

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
        """Undamped natural frequencies (Hz) linearized at the start (at rest): see
        relocate.verify.linear.frequencies."""
        return frequencies(self, n)

    @property
    def rigid_modes(self) -> int:
        """Degrees of freedom of the rigid mechanism (0 with locked joints)."""
        return 0 if self.lock else self.n_r - 2 * len(self.spec.loops)

    # ------------------------------------------------------------------ simulate
    def simulate(self, horizon: float, u_ff, **options) -> EngineRun:
        """Integrate the model (once) over [0, horizon] with the inputs ``u_ff(t)``, open
        loop or with a PID: relocate.verify.run.simulate (its keyword options: ``step``,
        ``references``, ``gains``, ``loads``, ``output_dt``, ``spectral_radius``,
        ``newton_tol``, ``newton_atol``).

        Returns
        -------
        EngineRun
        """
        return simulate(self, horizon, u_ff, **options)
