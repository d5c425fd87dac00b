"""A planar body in the floating frame of reference formulation (small deformation, large
rigid motion) and its shape integrals ("standard input data").

A material point of the body at undeformed position ``p0`` (body frame) is displaced to
``p = p0 + S(p0) q_e``; the body frame has position ``R`` and angle ``theta`` in the
inertial plane, so the point sits at ``r = R + A(theta) p``. Rigid parts attached to the
elastic parts rotate by ``Psi q_e`` relative to the frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .beam import ArmFE, ElasticPart, RigidPart
from .modes import reduce_arm

__all__ = ["ShapeIntegrals", "Body", "E2"]

#: The planar cross-product matrix: ``E2 @ p`` is ``p`` rotated by +90 degrees, and
#: ``d A(theta) / d theta = A(theta) @ E2``.
E2 = np.array([[0.0, -1.0], [1.0, 0.0]])


@dataclass(frozen=True)
class ShapeIntegrals:
    """The volume integrals of the planar floating frame of reference formulation.

    With point masses ``m_k`` at ``p0_k`` and shape matrices ``S_k``, plus rotary inertias
    ``J_j`` rotating by ``Psi_j q_e``:

    - ``mass`` = sum m
    - ``c0`` = sum m p0 (first moment, 2)
    - ``C1`` = sum m S (first moment of the shape functions, 2 x n)
    - ``I0`` = sum m p0.p0 + sum J (second moment about the frame origin)
    - ``I1`` = sum m S^T p0 (n)
    - ``Mt`` = sum m S^T S (translational modal mass, n x n)
    - ``Mee`` = Mt + sum J Psi^T Psi (modal mass, n x n)
    - ``G0`` = sum m S^T E2 p0 + sum J Psi (rotation-deformation coupling, n)
    - ``Gs`` = sum m S^T E2 S (gyroscopic coupling, skew, n x n)
    - ``K``, ``D``: modal stiffness and damping (n x n)
    """

    mass: float
    c0: np.ndarray
    C1: np.ndarray
    I0: float
    I1: np.ndarray
    Mt: np.ndarray
    Mee: np.ndarray
    G0: np.ndarray
    Gs: np.ndarray
    K: np.ndarray
    D: np.ndarray

    @classmethod
    def from_mass_points(cls, m, p0, S, J, Psi, K, D) -> ShapeIntegrals:
        """Integrals from a quadrature of the mass distribution (see ArmFE.mass_points)."""
        Ep0 = p0 @ E2.T
        return cls(
            mass=float(m.sum()),
            c0=np.einsum("k,ki->i", m, p0),
            C1=np.einsum("k,kij->ij", m, S),
            I0=float(np.einsum("k,ki,ki->", m, p0, p0) + J.sum()),
            I1=np.einsum("k,kia,ki->a", m, S, p0),
            Mt=np.einsum("k,kia,kib->ab", m, S, S),
            Mee=np.einsum("k,kia,kib->ab", m, S, S) + np.einsum("j,ja,jb->ab", J, Psi, Psi),
            G0=np.einsum("k,kia,ki->a", m, S, Ep0) + np.einsum("j,ja->a", J, Psi),
            Gs=np.einsum("k,kia,ij,kjb->ab", m, S, E2, S),
            K=K,
            D=D,
        )

    @property
    def n(self) -> int:
        return self.C1.shape[1]


class Body:
    """A straight planar body (an arm, a car) made of rigid and elastic parts along its
    local x axis, with ``modes`` shape functions per elastic part from ``reduction``.

    Parameters
    ----------
    name : label used in descriptions and errors
    parts : list of ElasticPart and RigidPart, contiguous from x = 0
    modes : shape functions per elastic part (``bare``, ``arm``); ignored for ``full``
    reduction : one of ``bare``, ``arm``, ``full`` (see relocate.model.modes)
    """

    def __init__(self, name: str, parts: list, modes: int = 2, reduction: str = "bare"):
        self.name = name
        self.fe = ArmFE(list(parts))
        self.parts = self.fe.parts
        self.reduction = reduction
        self.Phi, self.mode_omega = reduce_arm(self.fe, reduction, modes)
        n = self.Phi.shape[1]
        m, p0, S, J, Psi = self.fe.mass_points(self.Phi)
        K = self.Phi.T @ self.fe.K @ self.Phi
        D = self.Phi.T @ self.fe.D @ self.Phi
        self.integrals = ShapeIntegrals.from_mass_points(m, p0, S, J, Psi, K, D)
        self.n_modes = n

    @property
    def length(self) -> float:
        return self.fe.length

    @property
    def elastic_parts(self) -> list[ElasticPart]:
        return [p for p in self.parts if isinstance(p, ElasticPart)]

    @property
    def rigid_parts(self) -> list[RigidPart]:
        return [p for p in self.parts if isinstance(p, RigidPart)]

    def shape_at(self, x: float, y: float = 0.0):
        """Displacement shape matrix ``S`` (2 x n) and rotation row ``Psi`` (n) of the
        material point at ``(x, y)`` (body frame; on the axis for y = 0)."""
        u, v, psi = self.fe.interpolate([x], self.Phi)
        S = np.stack([u[0] - y * psi[0], v[0]])
        return S, psi[0]

    def tip_values(self):
        """Per shape function: ``Phi`` (transverse displacement) and ``Psi`` (slope) at the
        tip of the elastic part it belongs to (bare) or at the arm's end (arm, full)."""
        if self.reduction == "bare":
            out_phi, out_psi = [], []
            per = self.n_modes // max(len(self.elastic_parts), 1)
            for k, p in enumerate(self.elastic_parts):
                _, v, psi = self.fe.interpolate([p.end], self.Phi[:, k * per : (k + 1) * per])
                out_phi.extend(v[0])
                out_psi.extend(psi[0])
            return np.array(out_phi), np.array(out_psi)
        _, v, psi = self.fe.interpolate([self.length], self.Phi)
        return v[0], psi[0]
