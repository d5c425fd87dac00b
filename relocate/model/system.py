"""A planar flexible multibody system in tree structure: Eq. (1) of the paper,

    M(q) qdd + k(q, qd) = g(q, qd) + B(q) u,

assembled from bodies (relocate.model.body) connected by revolute and prismatic joints.

Generalized coordinates ``q = [q_r, q_e]``: one joint coordinate per body (in body order),
then the elastic coordinates of every body (in body order). Joint coordinates are
relative (the child's angle or slide relative to the attachment frame on the parent, which
follows the parent's elastic deformation: tangent frames), so a joint torque or force acts
on its own coordinate only: ``B_r`` selects the actuated joints, ``B_e = 0``.

Every method takes a batch of states on the leading axis, ``q`` and ``qd`` of shape
``(n_batch, f)`` (a single state ``(f,)`` is accepted and returns unbatched results), and
is vectorised over the batch: ``dynamics`` and ``point_position`` (the swarm's hot path)
by compiled kernels (relocate.model._kernels) that loop over the batch in machine code,
the rest in array code whose only Python loop runs over the bodies of the tree.
The equations are those of Newton-Euler / d'Alembert with the body-level mass matrix and
quadratic velocity vector of the floating frame of reference formulation (Shabana,
Dynamics of Multibody Systems, ch. 5, reduced to the plane).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ._kernels import tree_data, tree_dynamics, tree_point_position
from .body import E2, Body
from .frames import second_order_terms

__all__ = ["Joint", "MarkedPoint", "FlexibleMultibodySystem", "PointKinematics", "rot"]


def rot(theta: np.ndarray) -> np.ndarray:
    """Rotation matrices A(theta), shape theta.shape + (2, 2)."""
    theta = np.asarray(theta, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    A = np.empty(theta.shape + (2, 2))
    A[..., 0, 0] = c
    A[..., 0, 1] = -s
    A[..., 1, 0] = s
    A[..., 1, 1] = c
    return A


def _mv(A, x):
    """Batched matrix-vector product (B, i, j) x (B, j) -> (B, i)."""
    return (A @ x[..., None])[..., 0]


def _vm(x, A):
    """Batched vector-matrix product (B, j) x (B, j, k) -> (B, k)."""
    return (x[..., None, :] @ A)[..., 0, :]


@dataclass(frozen=True)
class Joint:
    """Joint of ``body`` to its ``parent`` (body index, or -1 for the ground).

    ``kind`` is ``revolute`` or ``prismatic``. ``at`` is the attachment point on the
    parent's axis (body frame of the parent, m; on the ground: inertial coordinates);
    ``angle`` the child's frame angle relative to the attachment frame at zero joint
    coordinate (rad); ``axis`` the slide direction of a prismatic joint, an angle in the
    attachment frame (rad). ``actuated`` joints get a column of B (a torque or a force).
    """

    body: int
    parent: int
    kind: str = "revolute"
    at: tuple[float, float] = (0.0, 0.0)
    angle: float = 0.0
    axis: float = 0.0
    actuated: bool = True


@dataclass(frozen=True)
class MarkedPoint:
    """A material point ``(x, y)`` in the frame of ``body`` (for example the end-effector)."""

    body: int
    x: float
    y: float = 0.0


@dataclass
class PointKinematics:
    """Position ``r`` (B, 2), velocity ``v`` (B, 2), Jacobian ``H`` (B, 2, f) with
    ``v = H qd``, and local acceleration ``a`` (B, 2) with ``rdd = H qdd + a``."""

    r: np.ndarray
    v: np.ndarray
    H: np.ndarray
    a: np.ndarray


@dataclass
class _Frame:
    R: np.ndarray  # (B, 2)
    th: np.ndarray  # (B,)
    JR: np.ndarray  # (B, 2, f)
    Jth: np.ndarray  # (B, f)
    aR: np.ndarray  # (B, 2)   local acceleration of the origin
    ath: np.ndarray  # (B,)    local angular acceleration
    A: np.ndarray  # (B, 2, 2)
    w: np.ndarray  # (B,)     angular velocity


class FlexibleMultibodySystem:
    """Planar tree of flexible bodies. See the module docstring for conventions.

    Parameters
    ----------
    bodies : list of Body, parents before children
    joints : one Joint per body, ``joints[i].body == i``
    points : named marked points, e.g. ``{"end_effector": MarkedPoint(1, 0.2875)}``
    gravity : in-plane gravity vector (m/s^2); the paper's machines move in a horizontal
        plane, so the default is zero
    name : label
    """

    def __init__(self, bodies: list[Body], joints: list[Joint],
                 points: dict[str, MarkedPoint] | None = None,
                 gravity=(0.0, 0.0), name: str = "system"):
        if len(joints) != len(bodies):
            raise ValueError("one joint per body is needed")
        for i, j in enumerate(joints):
            if j.body != i:
                raise ValueError(f"joint {i} must belong to body {i}, not {j.body}")
            if not -1 <= j.parent < i:
                raise ValueError(f"joint {i}: parent {j.parent} must be listed before body {i}")
            if j.kind not in ("revolute", "prismatic"):
                raise ValueError(f"joint {i}: unknown kind {j.kind!r}")
        self.name = name
        self.bodies = list(bodies)
        self.joints = list(joints)
        self.points = dict(points or {})
        self.gravity = np.asarray(gravity, dtype=float)
        self.n_r = len(bodies)
        n_e = [b.n_modes for b in bodies]
        self.n_e = int(sum(n_e))
        self.f = self.n_r + self.n_e
        offs = self.n_r + np.concatenate([[0], np.cumsum(n_e)])
        #: slice of q holding the elastic coordinates of each body
        self.e_slices = [slice(int(offs[i]), int(offs[i + 1])) for i in range(len(bodies))]
        self.actuated = [i for i, j in enumerate(joints) if j.actuated]
        self.m = len(self.actuated)
        # attachment shape data on the parents
        self._attach = []
        for j in joints:
            if j.parent < 0:
                self._attach.append((np.asarray(j.at, float), None, None))
            else:
                S, Psi = bodies[j.parent].shape_at(*j.at)
                self._attach.append((np.array(j.at, float), S, Psi))
        self._attach_Q = [None] * len(joints)  # second-order terms (relocate.model.quadratic)
        self._K = np.zeros((self.f, self.f))
        self._D = np.zeros((self.f, self.f))
        for b, sl in zip(bodies, self.e_slices, strict=True):
            self._K[sl, sl] = b.integrals.K
            self._D[sl, sl] = b.integrals.D
        self._point_cache: dict = {}
        self._eyes = [np.eye(b.n_modes) for b in bodies]
        self._B = np.zeros((self.f, self.m))
        for c, i in enumerate(self.actuated):
            self._B[i, c] = 1.0
        self._B.setflags(write=False)

    # ------------------------------------------------------------------ helpers
    @functools.cached_property
    def _tree_data(self):
        """The packed arrays of the compiled kernels (relocate.model._kernels)."""
        return tree_data(self)

    @property
    def r_slice(self) -> slice:
        return slice(0, self.n_r)

    @property
    def e_slice(self) -> slice:
        return slice(self.n_r, self.f)

    @property
    def stiffness(self) -> np.ndarray:
        """Constant stiffness matrix K (f x f): g contains ``-K q``."""
        return self._K

    @property
    def damping(self) -> np.ndarray:
        """Constant damping matrix D (f x f): g contains ``-D qd``."""
        return self._D

    @staticmethod
    def _batch(q, qd=None):
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        q = np.atleast_2d(q)
        qd = np.zeros_like(q) if qd is None else np.atleast_2d(np.asarray(qd, dtype=float))
        return q, qd, single

    def _point_on(self, fr: _Frame, p0, S, Psi, body: int | None, q, qd, Q=None):
        """Kinematics of a material point p = p0 + S q_e(body) (+ Q's terms) in ``fr``."""
        nB = q.shape[0]
        if body is None or S is None or S.shape[1] == 0:
            pa = np.broadcast_to(p0, (nB, 2))
            qe = qed = pdd = None
        else:
            sl = self.e_slices[body]
            qe, qed = q[:, sl], qd[:, sl]
            dp, P, pdd = (0.0, S, None) if Q is None else second_order_terms(Q, S, qe, qed)
            pa, S = p0 + qe @ S.T + dp, P  # S: d p / d q_e
        Apa = _mv(fr.A, pa)
        AEpa = Apa @ E2.T
        r = fr.R + Apa
        H = fr.JR + AEpa[:, :, None] * fr.Jth[:, None, :]
        a = fr.aR + fr.ath[:, None] * AEpa - (fr.w**2)[:, None] * Apa
        if qe is not None:
            AS = fr.A @ S
            H = H.copy()
            H[:, :, self.e_slices[body]] += AS
            a = a + 2.0 * fr.w[:, None] * (_mv(AS, qed) @ E2.T)
            if pdd is not None:
                a = a + _mv(fr.A, pdd)
        v = _mv(H, qd)
        return r, v, H, a

    def _frames(self, q, qd) -> list[_Frame]:
        nB = q.shape[0]
        f = self.f
        ground = _Frame(
            R=np.zeros((nB, 2)), th=np.zeros(nB), JR=np.zeros((nB, 2, f)),
            Jth=np.zeros((nB, f)), aR=np.zeros((nB, 2)), ath=np.zeros(nB),
            A=np.broadcast_to(np.eye(2), (nB, 2, 2)), w=np.zeros(nB),
        )
        frames: list[_Frame] = []
        for i, jt in enumerate(self.joints):
            par = ground if jt.parent < 0 else frames[jt.parent]
            pbody = None if jt.parent < 0 else jt.parent
            p0, S, Psi = self._attach[i]
            P, _, JP, aP = self._point_on(par, p0, S, Psi, pbody, q, qd, self._attach_Q[i])
            # attachment frame angle beta = theta_p + Psi q_e(parent)
            Jb = par.Jth.copy()
            beta = par.th.copy()
            if S is not None and S.shape[1]:
                sl = self.e_slices[pbody]
                Jb[:, sl] += Psi
                beta = beta + q[:, sl] @ Psi
            wb = np.sum(Jb * qd, axis=1)
            s = q[:, i]
            sd = qd[:, i]
            if jt.kind == "revolute":
                th = beta + jt.angle + s
                Jth = Jb.copy()
                Jth[:, i] += 1.0
                R, JR, aR = P, JP, aP
            else:
                th = beta + jt.angle
                Jth = Jb
                d = rot(beta + jt.axis) @ np.array([1.0, 0.0])  # (B, 2)
                Ed = d @ E2.T
                R = P + d * s[:, None]
                JR = JP + (Ed * s[:, None])[:, :, None] * Jb[:, None, :]
                JR[:, :, i] += d
                aR = (aP + par.ath[:, None] * Ed * s[:, None] - (wb**2 * s)[:, None] * d
                      + 2.0 * (wb * sd)[:, None] * Ed)
            w = np.sum(Jth * qd, axis=1)
            frames.append(_Frame(R=R, th=th, JR=JR, Jth=Jth, aR=aR, ath=par.ath, A=rot(th), w=w))
        return frames

    # ------------------------------------------------------------ equations of motion
    def dynamics(self, q, qd):
        """``M(q)``, ``k(q, qd)`` and ``g(q, qd)`` of Eq. (1) in one pass.

        Returns arrays of shape (B, f, f), (B, f), (B, f) (unbatched for a single state).
        ``k`` holds the Coriolis, centrifugal and gyroscopic terms; ``g`` the elastic and
        damping forces ``-K q_e - D qd_e`` and gravity. Evaluated by the compiled kernel
        of relocate.model._kernels (the recursion of ``_dynamics_numpy``, per member).
        """
        q, qd, single = self._batch(q, qd)
        M, k, g = tree_dynamics(self._tree_data, q, qd)
        if single:
            return M[0], k[0], g[0]
        return M, k, g

    def _dynamics_numpy(self, q, qd):
        """``dynamics`` in array code over the batch: the reference implementation the
        compiled kernel is tested against (tests/test_model.py)."""
        q, qd, single = self._batch(q, qd)
        nB, f = q.shape
        frames = self._frames(q, qd)
        M = np.zeros((nB, f, f))
        k = np.zeros((nB, f))
        g = -(q @ self._K.T) - (qd @ self._D.T)
        for b, (body, fr) in enumerate(zip(self.bodies, frames, strict=True)):
            I = body.integrals
            n = I.n
            sl = self.e_slices[b]
            qe, qed = q[:, sl], qd[:, sl]
            A = fr.A
            cq = I.c0 + qe @ I.C1.T  # (B, 2) first moment of the deformed body
            Acq = _mv(A, cq)
            AEc = Acq @ E2.T  # A E c
            AC1 = A @ I.C1  # (B, 2, n)
            Mb = np.zeros((nB, 3 + n, 3 + n))
            Mb[:, 0, 0] = Mb[:, 1, 1] = I.mass
            Mb[:, :2, 2] = Mb[:, 2, :2] = AEc
            Mb[:, 2, 2] = I.I0 + 2.0 * qe @ I.I1 + np.sum((qe @ I.Mt) * qe, axis=1)
            Mb[:, :2, 3:] = AC1
            Mb[:, 3:, :2] = AC1.transpose(0, 2, 1)
            Mte = I.G0 + qe @ I.Gs.T  # (B, n)
            Mb[:, 2, 3:] = Mte
            Mb[:, 3:, 2] = Mte
            Mb[:, 3:, 3:] = I.Mee
            w = fr.w
            AEC1qd = _mv(AC1, qed) @ E2.T
            kb = np.empty((nB, 3 + n))
            kb[:, :2] = -(w**2)[:, None] * Acq + 2.0 * w[:, None] * AEC1qd
            ps = I.I1 + qe @ I.Mt  # sum m S^T p  (B, n)
            kb[:, 2] = 2.0 * w * np.sum(ps * qed, axis=1)
            kb[:, 3:] = -(w**2)[:, None] * ps + 2.0 * w[:, None] * (qed @ I.Gs.T)
            ab = np.zeros((nB, 3 + n))
            ab[:, :2] = fr.aR
            ab[:, 2] = fr.ath
            Jb = np.zeros((nB, 3 + n, f))
            Jb[:, :2] = fr.JR
            Jb[:, 2] = fr.Jth
            Jb[:, 3:, sl] = self._eyes[b]
            MJ = Mb @ Jb
            M += Jb.transpose(0, 2, 1) @ MJ
            k += _vm(_mv(Mb, ab) + kb, Jb)
            if np.any(self.gravity):
                Fb = np.zeros((nB, 3 + n))
                Fb[:, :2] = I.mass * self.gravity
                Fb[:, 2] = AEc @ self.gravity
                Fb[:, 3:] = self.gravity @ AC1
                g += _vm(Fb, Jb)
        if single:
            return M[0], k[0], g[0]
        return M, k, g

    def mass_matrix(self, q):
        """M(q), shape (B, f, f)."""
        return self.dynamics(q, np.zeros_like(np.asarray(q, dtype=float)))[0]

    def input_matrix(self, q=None) -> np.ndarray:
        """B (f x m): unit columns on the actuated joint coordinates (constant; a
        read-only array)."""
        return self._B

    def accelerations(self, q, qd, u=None):
        """qdd from Eq. (1) for inputs ``u`` (B, m) (zero if omitted)."""
        M, k, g = self.dynamics(q, qd)
        rhs = g - k
        if u is not None:
            rhs = rhs + np.asarray(u, float) @ self.input_matrix().T
        return np.linalg.solve(M, rhs[..., None])[..., 0]

    # -------------------------------------------------------------------- kinematics
    def _marked(self, name):
        mp = self.points[name] if isinstance(name, str) else name
        key = (mp.body, mp.x, mp.y)
        if key not in self._point_cache:
            self._point_cache[key] = self.bodies[mp.body].shape_at(mp.x, mp.y)
        return mp, *self._point_cache[key]

    def point(self, q, qd=None, name: str | MarkedPoint = "end_effector") -> PointKinematics:
        """Position, velocity, Jacobian H and local acceleration of a marked point."""
        q, qd, single = self._batch(q, qd)
        mp, S, Psi = self._marked(name)
        fr = self._frames(q, qd)[mp.body]
        r, v, H, a = self._point_on(fr, np.array([mp.x, mp.y]), S, Psi, mp.body, q, qd)
        if single:
            return PointKinematics(r[0], v[0], H[0], a[0])
        return PointKinematics(r, v, H, a)

    def point_position(self, q, name: str | MarkedPoint = "end_effector") -> np.ndarray:
        """Only the position r (B, 2) of a marked point (``point(q).r``), by the compiled
        kernel: for observers that sample r along many states."""
        q, _, single = self._batch(q)
        mp, S, _ = self._marked(name)
        r = tree_point_position(self._tree_data, q, mp.body, (mp.x, mp.y), S)
        return r[0] if single else r

    def kernel_data(self, name: str | MarkedPoint = "end_effector"):
        """``(TreeData, body, p0, S)``: the compiled kernels' arrays of the tree and of a
        marked point p0 + S q_e(body), for compiled callers
        (relocate.inversion.classical_compiled)."""
        mp, S, _ = self._marked(name)
        return (self._tree_data, int(mp.body), np.array([mp.x, mp.y], float),
                np.ascontiguousarray(S, dtype=float))

    def frame(self, q, qd=None, body: int = 0):
        """Body frame of ``body``: ``(R, theta, R_dot, theta_dot, JR, Jtheta)``."""
        q, qd, single = self._batch(q, qd)
        fr = self._frames(q, qd)[body]
        Rd = np.einsum("bif,bf->bi", fr.JR, qd)
        out = (fr.R, fr.th, Rd, fr.w, fr.JR, fr.Jth)
        return tuple(x[0] for x in out) if single else out

    # ----------------------------------------------------------------------- energy
    def kinetic_energy(self, q, qd):
        """1/2 qd^T M(q) qd (J)."""
        q, qd, single = self._batch(q, qd)
        T = 0.5 * np.einsum("bi,bij,bj->b", qd, self.mass_matrix(q), qd)
        return T[0] if single else T

    def potential_energy(self, q):
        """Elastic strain energy 1/2 q^T K q plus the potential of in-plane gravity (J)."""
        q, _, single = self._batch(q)
        V = 0.5 * np.einsum("bi,ij,bj->b", q, self._K, q)
        if np.any(self.gravity):
            frames = self._frames(q, np.zeros_like(q))
            for b, (body, fr) in enumerate(zip(self.bodies, frames, strict=True)):
                I = body.integrals
                cq = I.c0 + q[:, self.e_slices[b]] @ I.C1.T
                rc = fr.R * I.mass + np.einsum("bij,bj->bi", fr.A, cq)
                V = V - rc @ self.gravity
        return V[0] if single else V
