"""Second-order deformation kinematics (issue 14 B): the floating-frame model with the
axial foreshortening of bent parts.

The linear model (relocate.model.system) displaces a material point at ``(x, y)`` of a
body to ``p = p0 + S q_e``. Here the displacement field gets its second-order term,

    p = p0 + S q_e - 1/2 [q_e^T Q_x q_e, q_e^T Q_y q_e],

with, for a point at station ``x`` (arclength along the undeformed axis),

    Q_x(x) = int_0^x psi(xi) psi(xi)^T dxi,      Q_y = y psi(x) psi(x)^T,

``psi`` the slope row (n) of the shape functions (``dv/dx``; on a rigid part the constant
rotation of the part). ``Q_x`` is the foreshortening of the bent axis (the axial
shortening -1/2 int (w')^2 dx of an inextensible bent beam): it accumulates over every
elastic part before ``x``, and on a rigid part it adds ``d psi psi^T``, the cosine term of
the part's rotation by ``psi`` over its length ``d`` from its start node, so the rigid
parts beyond a segment, the end-effector, the next body's joint and the loop-closure
points carry the shortening of everything before them. ``Q_y`` is the cosine term of
the rotation of an off-axis point (a cross-section or a rigid part's centre off the axis).
The transverse displacement and the slope (the attachment frame of a child body) stay
linear: both are exact to second order for an inextensible beam parametrised by
arclength (sin psi = v', the angle is v' + O(v'^3)).

Equations of motion: from the kinetic energy of the *same* displacement field, evaluated
on the mass-point quadrature of ArmFE.mass_points (4 Gauss points per element; rigid
parts a point mass at their centre plus their rotary inertia): with ``r_k = R + A(theta)
p_k(q)`` and ``rdd_k = J_k qdd + a_k``, ``M = sum m_k J_k^T J_k + sum J_j j_j^T j_j`` and
``k = sum m_k J_k^T a_k + sum J_j j_j^T alpha_j``. So ``k`` is the Christoffel form of
``M`` and energy is conserved exactly by the equations (the quadrature defines T), and the
geometric (centrifugal) stiffening comes out of T: the term ``-1/2 w^2 m x q^T Q_x q``.
The elastic strain energy stays ``1/2 q^T K q`` and the damping ``D qd`` (the usual
choice: the axial strain of an inextensible bending mode is of higher order), and in-plane
gravity acts on the same mass points.

``dynamics`` runs a compiled kernel of its own (relocate.model._quadratic_kernels; the
array code ``_dynamics_numpy`` is its reference). ``kernel_data`` (the linear kernels'
arrays, which relocate.inversion's compiled integrators take) is absent: it raises
AttributeError, so compiled callers that test for it fall back to their array paths, and
those that need it fail loudly instead of silently running the linear kinematics.
``quadratic_kernel_data`` gives the quadratic kernels' arrays instead, to the one compiled
engine that implements these kinematics (the serial criterion's step 2,
relocate.inversion.classical_compiled).
"""

from __future__ import annotations

import functools

import numpy as np

from ._quadratic_kernels import (
    quadratic_data,
    quadratic_dynamics,
    quadratic_point_padded,
    quadratic_point_position,
)
from .beam import ArmFE, ElasticPart, hermite
from .body import E2, Body
from .system import FlexibleMultibodySystem, MarkedPoint, PointKinematics, _Frame

__all__ = ["KINEMATICS", "MAX_COMPILED_MODES", "foreshortening_matrix", "quadratic_term",
           "QuadraticSystem", "FORESHORTENING_GAUSS"]

#: the model options
KINEMATICS = ("linear", "quadratic")

#: the most shape functions of a body for the compiled kernels: their body tensors
#: (relocate.model._quadratic_kernels) hold about 3/4 (n + 1)^4 numbers per body and as
#: many multiply-adds per state; a model with more (an unreduced FE model, as the
#: fidelity note's reference) runs the array code, which sums over the mass points
MAX_COMPILED_MODES = 16

#: Gauss-Legendre points per (partial) element of the foreshortening integral: the slope
#: of a Hermite cubic is quadratic, so psi psi^T is of degree 4 and 3 points are exact.
FORESHORTENING_GAUSS = 3


def foreshortening_matrix(fe: ArmFE, Phi: np.ndarray, x: float) -> np.ndarray:
    """``Q_x(x) = int_0^x psi psi^T dxi`` (n x n) along the arm's axis.

    Parameters
    ----------
    fe : the arm's finite-element model
    Phi : its shape vectors (n_dof, n)
    x : station on the axis (m)

    Returns
    -------
    (n, n) symmetric positive semi-definite matrix; the axial displacement of the axis
    point at ``x`` is ``-1/2 q^T Q_x q``.
    """
    gx, gw = np.polynomial.legendre.leggauss(FORESHORTENING_GAUSS)
    gx, gw = 0.5 * (gx + 1.0), 0.5 * gw
    nd = fe.node_dofs(Phi)
    n = Phi.shape[1]
    Q = np.zeros((n, n))
    tol = 1e-12 * max(fe.length, 1.0)
    for k, p in enumerate(fe.parts):
        if x <= p.start + tol:
            break
        i0, i1 = fe.part_span(k)
        if isinstance(p, ElasticPart):
            for e in range(i0, i1):
                a, b = fe.nodes[e], fe.nodes[e + 1]
                if x <= a + tol:
                    break
                Le = b - a
                span = min(x, b) - a
                _, dN = hermite(gx * span / Le, Le)
                bend = np.stack([nd[e, 1], nd[e, 2], nd[e + 1, 1], nd[e + 1, 2]])
                psi = dN @ bend  # (g, n)
                Q += span * np.einsum("g,ga,gb->ab", gw, psi, psi)
        else:
            psi = nd[i0, 2]
            Q += (min(x, p.end) - p.start) * np.outer(psi, psi)
    return Q


def quadratic_term(body: Body, x: float, y: float = 0.0) -> np.ndarray:
    """The quadratic term ``Q`` (2, n, n) of the material point ``(x, y)`` of ``body``:
    its displacement is ``S q - 1/2 [q^T Q[0] q, q^T Q[1] q]`` (module docstring)."""
    Qx = foreshortening_matrix(body.fe, body.Phi, x)
    _, psi = body.shape_at(x, y)
    return np.stack([Qx, y * np.outer(psi, psi)])


class QuadraticSystem(FlexibleMultibodySystem):
    """FlexibleMultibodySystem with second-order deformation kinematics (module
    docstring). Same constructor, coordinates and interface; ``kinematics`` is
    ``"quadratic"``. ``dynamics`` and ``point_position`` are compiled
    (relocate.model._quadratic_kernels); ``point``, frames and energies are array code.
    """

    kinematics = "quadratic"

    def __init__(self, bodies, joints, points=None, gravity=(0.0, 0.0), name="system"):
        super().__init__(bodies, joints, points, gravity, name)
        self._attach_Q = [None if j.parent < 0 else quadratic_term(bodies[j.parent], *j.at)
                          for j in self.joints]
        self._Q_cache: dict = {}
        self._mass = []
        for b in self.bodies:
            m, p0, S, J, Psi = b.fe.mass_points(b.Phi)
            Q = np.stack([quadratic_term(b, px, py) for px, py in p0]) if len(m) else \
                np.zeros((0, 2, b.n_modes, b.n_modes))
            self._mass.append((m, p0, S, Q, J, Psi))

    def quadratic_term(self, mp: MarkedPoint):
        """The second-order term Q (2, n, n) of a marked point (cached)."""
        key = (mp.body, mp.x, mp.y)
        if key not in self._Q_cache:
            self._Q_cache[key] = quadratic_term(self.bodies[mp.body], mp.x, mp.y)
        return self._Q_cache[key]

    def point(self, q, qd=None, name="end_effector") -> PointKinematics:
        """Position, velocity, Jacobian H and local acceleration of a marked point, with
        the second-order term of its displacement."""
        q, qd, single = self._batch(q, qd)
        mp, S, Psi = self._marked(name)
        fr = self._frames(q, qd)[mp.body]
        r, v, H, a = self._point_on(fr, np.array([mp.x, mp.y]), S, Psi, mp.body, q, qd,
                                    self.quadratic_term(mp))
        if single:
            return PointKinematics(r[0], v[0], H[0], a[0])
        return PointKinematics(r, v, H, a)

    @property
    def kernel_data(self):
        """Absent: the linear kernels' arrays (relocate.model._kernels) do not hold the
        second-order terms, so compiled callers must not run on them."""
        raise AttributeError("the compiled kernels of relocate.model._kernels implement "
                             "linear kinematics only")

    def quadratic_kernel_data(self, name: str | MarkedPoint = "end_effector"):
        """``(QuadraticData, body, p0, S, Q)``: the quadratic kernels' arrays
        (relocate.model._quadratic_kernels) and a marked point's p0, S and Q zero-padded
        to their nmax, for compiled callers that implement these kinematics
        (relocate.inversion.classical_compiled). Raises ValueError for a model beyond
        MAX_COMPILED_MODES."""
        if not self.compiled:
            raise ValueError(f"the quadratic kinematics' compiled kernels take at most "
                             f"{MAX_COMPILED_MODES} shape functions per body, not "
                             f"{max(b.n_modes for b in self.bodies)} (their body tensors "
                             "grow as n^4)")
        mp, S, _ = self._marked(name)
        data = self._quadratic_data
        Sp, Qp = quadratic_point_padded(data, S, self.quadratic_term(mp))
        return data, int(mp.body), np.array([mp.x, mp.y], float), Sp, Qp

    @property
    def _tree_data(self):
        raise AttributeError("the compiled kernels implement linear kinematics only")

    # ------------------------------------------------------------------ mass points
    def _mass_point_kinematics(self, b: int, fr: _Frame, q, qd):
        """Positions r (B, K, 2), Jacobians J (B, K, 2, f) and local accelerations
        a (B, K, 2) of body ``b``'s mass points."""
        m, p0, S, Q, _, _ = self._mass[b]
        sl = self.e_slices[b]
        qe, qed = q[:, sl], qd[:, sl]
        Qq = np.einsum("kiab,Bb->Bkia", Q, qe)  # (B, K, 2, n)
        p = p0 + np.einsum("kia,Ba->Bki", S, qe) - 0.5 * np.einsum("Bkia,Ba->Bki", Qq, qe)
        P = S[None] - Qq  # dp/dq_e
        Pqd = np.einsum("Bkia,Ba->Bki", P, qed)
        pdd = -np.einsum("kiab,Ba,Bb->Bki", Q, qed, qed)
        A = fr.A
        Ap = np.einsum("Bij,Bkj->Bki", A, p)
        AEp = Ap @ E2.T
        J = fr.JR[:, None] + AEp[..., None] * fr.Jth[:, None, None, :]
        J[..., sl] += np.einsum("Bij,Bkja->Bkia", A, P)
        a = (fr.aR[:, None] + fr.ath[:, None, None] * AEp - (fr.w**2)[:, None, None] * Ap
             + 2.0 * fr.w[:, None, None] * (np.einsum("Bij,Bkj->Bki", A, Pqd) @ E2.T)
             + np.einsum("Bij,Bkj->Bki", A, pdd))
        return fr.R[:, None] + Ap, J, a

    def dynamics(self, q, qd):
        """``M(q)``, ``k(q, qd)``, ``g(q, qd)`` of Eq. (1) from the kinetic energy of the
        quadratic displacement field (module docstring); shapes as the linear model's.
        Evaluated by the compiled kernel of relocate.model._quadratic_kernels (the frames
        of ``_dynamics_numpy``, its sums over the mass points taken once per body through
        shape integrals, per member); beyond MAX_COMPILED_MODES by ``_dynamics_numpy``."""
        if not self.compiled:
            return self._dynamics_numpy(q, qd)
        q, qd, single = self._batch(q, qd)
        M, k, g = quadratic_dynamics(self._quadratic_data, q, qd)
        if single:
            return M[0], k[0], g[0]
        return M, k, g

    @property
    def compiled(self) -> bool:
        """Whether the compiled kernels run this model (every body has at most
        MAX_COMPILED_MODES shape functions)."""
        return max([0] + [b.n_modes for b in self.bodies]) <= MAX_COMPILED_MODES

    @functools.cached_property
    def _quadratic_data(self):
        return quadratic_data(self)

    def _dynamics_numpy(self, q, qd):
        """``dynamics`` in array code over the batch: the reference of the kernel."""
        q, qd, single = self._batch(q, qd)
        nB, f = q.shape
        frames = self._frames(q, qd)
        M = np.zeros((nB, f, f))
        k = np.zeros((nB, f))
        g = -(q @ self._K.T) - (qd @ self._D.T)
        grav = bool(np.any(self.gravity))
        for b, fr in enumerate(frames):
            m, _, _, _, Jr, Psi = self._mass[b]
            if len(m):
                _, J, a = self._mass_point_kinematics(b, fr, q, qd)
                M += np.einsum("k,Bkif,Bkig->Bfg", m, J, J)
                k += np.einsum("k,Bkif,Bki->Bf", m, J, a)
                if grav:
                    g += np.einsum("k,Bkif,i->Bf", m, J, self.gravity)
            if len(Jr):
                jr = np.broadcast_to(fr.Jth[:, None, :], (nB, len(Jr), f)).copy()
                jr[..., self.e_slices[b]] += Psi
                M += np.einsum("j,Bjf,Bjg->Bfg", Jr, jr, jr)
                k += np.einsum("j,Bjf,B->Bf", Jr, jr, fr.ath)
        if single:
            return M[0], k[0], g[0]
        return M, k, g

    def point_position(self, q, name="end_effector") -> np.ndarray:
        """Only the position r (B, 2) of a marked point (``point(q).r``), by the compiled
        kernel (relocate.model._quadratic_kernels; beyond MAX_COMPILED_MODES ``point``)."""
        if not self.compiled:
            return self.point(q, name=name).r
        q, _, single = self._batch(q)
        mp, S, _ = self._marked(name)
        r = quadratic_point_position(self._quadratic_data, q, mp.body, (mp.x, mp.y), S,
                                     self.quadratic_term(mp))
        return r[0] if single else r

    def potential_energy(self, q):
        """Elastic strain energy 1/2 q^T K q plus the potential of in-plane gravity on the
        mass points (J)."""
        q, _, single = self._batch(q)
        V = 0.5 * np.einsum("bi,ij,bj->b", q, self._K, q)
        if np.any(self.gravity):
            qd = np.zeros_like(q)
            for b, fr in enumerate(self._frames(q, qd)):
                m = self._mass[b][0]
                if len(m):
                    r, _, _ = self._mass_point_kinematics(b, fr, q, qd)
                    V = V - np.einsum("k,Bki,i->B", m, r, self.gravity)
        return V[0] if single else V

