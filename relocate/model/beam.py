"""Planar Euler-Bernoulli beam finite elements and the finite-element model of one arm.

An *arm* is a straight body along its local x axis, made of consecutive parts: elastic
beam segments (Hermite cubic bending, linear axial) and rigid parts (mass, centre,
inertia). Its reference frame sits at x = 0 and is clamped there (tangent frame):
u = v = theta = 0 at x = 0. A rigid part moves with the node at its start (linearised
small rotation), which ties the nodes at its two ends together.

Units: SI. Node degrees of freedom are ordered ``[u, v, theta]`` (axial, transverse,
slope), with ``theta = dv/dx``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "ElasticPart",
    "RigidPart",
    "ArmFE",
    "beam_element_matrices",
    "hermite",
    "GAUSS_POINTS",
]

#: Gauss-Legendre points per element for the shape integrals: exact for the degree-6
#: products of Hermite cubics (4 points integrate polynomials up to degree 7 exactly).
GAUSS_POINTS = 4


@dataclass(frozen=True)
class ElasticPart:
    """A uniform Euler-Bernoulli beam segment from ``start`` to ``end`` (m) on the arm axis.

    ``E`` Young's modulus (Pa), ``rho`` density (kg/m^3), ``thickness`` the bending
    thickness and ``height`` the other cross-section dimension (m), ``elements`` the number
    of finite elements, ``damping`` the stiffness-proportional Kelvin-Voigt factor (s).
    """

    start: float
    end: float
    E: float
    rho: float
    thickness: float
    height: float
    elements: int = 16
    damping: float = 1.0e-3

    @property
    def length(self) -> float:
        return self.end - self.start

    @property
    def area(self) -> float:
        return self.thickness * self.height

    @property
    def second_moment(self) -> float:
        """Area moment of inertia for bending in the arm's plane (m^4)."""
        return self.height * self.thickness**3 / 12.0

    @property
    def mass(self) -> float:
        return self.rho * self.area * self.length


@dataclass(frozen=True)
class RigidPart:
    """A rigid part from ``start`` to ``end`` (m) with mass ``mass`` (kg), centre at
    ``(centre, centre_y)`` in the arm frame (default: the middle, on the axis) and moment
    of inertia ``inertia`` about its centre (kg m^2)."""

    start: float
    end: float
    mass: float
    inertia: float
    centre: float | None = None
    centre_y: float = 0.0

    @property
    def length(self) -> float:
        return self.end - self.start

    @property
    def centre_x(self) -> float:
        return 0.5 * (self.start + self.end) if self.centre is None else self.centre


def hermite(xi: np.ndarray, length: float):
    """Hermite cubic shape functions and their x-derivatives on one element.

    Returns ``(N, dN)`` of shape ``(len(xi), 4)`` for the element DOFs
    ``[v1, theta1, v2, theta2]``; ``xi`` in [0, 1].
    """
    xi = np.asarray(xi, dtype=float)
    L = length
    N = np.stack(
        [1 - 3 * xi**2 + 2 * xi**3, L * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3,
         L * (-(xi**2) + xi**3)],
        axis=-1,
    )
    dN = np.stack(
        [(-6 * xi + 6 * xi**2) / L, 1 - 4 * xi + 3 * xi**2, (6 * xi - 6 * xi**2) / L,
         -2 * xi + 3 * xi**2],
        axis=-1,
    )
    return N, dN


def beam_element_matrices(length: float, E: float, A: float, I: float, rho: float):
    """Consistent mass and stiffness matrices (6 x 6) of a planar beam element.

    DOF order ``[u1, v1, theta1, u2, v2, theta2]``: linear axial, Hermite cubic bending;
    rotary inertia of the cross-section is neglected (Euler-Bernoulli).
    """
    L = length
    m = rho * A * L
    M = np.zeros((6, 6))
    K = np.zeros((6, 6))
    ax = [0, 3]
    M[np.ix_(ax, ax)] = m / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])
    K[np.ix_(ax, ax)] = E * A / L * np.array([[1.0, -1.0], [-1.0, 1.0]])
    b = [1, 2, 4, 5]
    M[np.ix_(b, b)] = m / 420.0 * np.array(
        [
            [156, 22 * L, 54, -13 * L],
            [22 * L, 4 * L**2, 13 * L, -3 * L**2],
            [54, 13 * L, 156, -22 * L],
            [-13 * L, -3 * L**2, -22 * L, 4 * L**2],
        ]
    )
    K[np.ix_(b, b)] = E * I / L**3 * np.array(
        [
            [12, 6 * L, -12, 6 * L],
            [6 * L, 4 * L**2, -6 * L, 2 * L**2],
            [-12, -6 * L, 12, -6 * L],
            [6 * L, 2 * L**2, -6 * L, 4 * L**2],
        ]
    )
    return M, K


@dataclass
class ArmFE:
    """Finite-element model of one arm, clamped at x = 0 (tangent frame).

    Nodes sit at every part boundary and inside elastic parts. Rigid parts are rigid
    connections between the node at their start and the node at their end, so the
    independent DOFs are those of the nodes that begin an elastic element.

    Attributes
    ----------
    nodes : x positions of all nodes
    T : (3 * n_nodes, n_dof) map from independent DOFs to all node DOFs
    M, K, D : mass, stiffness and damping matrices on the independent DOFs
    """

    parts: list
    nodes: np.ndarray = field(init=False)
    T: np.ndarray = field(init=False)
    M: np.ndarray = field(init=False)
    K: np.ndarray = field(init=False)
    D: np.ndarray = field(init=False)

    def __post_init__(self):
        parts = sorted(self.parts, key=lambda p: p.start)
        self.parts = parts
        xs = [0.0]
        # node index where each part starts and ends
        self._span = []
        for p in parts:
            i0 = len(xs) - 1
            if isinstance(p, ElasticPart):
                xs.extend(np.linspace(p.start, p.end, p.elements + 1)[1:])
            else:
                xs.append(p.end)
            self._span.append((i0, len(xs) - 1))
        self.nodes = np.array(xs)
        n_nodes = len(xs)
        # Build T node by node: node 0 is clamped; the end node of a rigid part is a
        # rigid image of its start node; any other node brings 3 new DOFs.
        rows = np.zeros((3 * n_nodes, 3 * n_nodes))
        n_dof = 0
        for p, (i0, i1) in zip(parts, self._span, strict=True):
            if isinstance(p, ElasticPart):
                for i in range(i0 + 1, i1 + 1):
                    rows[3 * i : 3 * i + 3, n_dof : n_dof + 3] = np.eye(3)
                    n_dof += 3
            else:
                d = self.nodes[i1] - self.nodes[i0]
                rigid = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, d], [0.0, 0.0, 1.0]])
                rows[3 * i1 : 3 * i1 + 3] = rigid @ rows[3 * i0 : 3 * i0 + 3]
        self.T = rows[:, :n_dof]
        Mf = np.zeros((3 * n_nodes, 3 * n_nodes))
        Kf = np.zeros_like(Mf)
        Df = np.zeros_like(Mf)
        for p, (i0, i1) in zip(parts, self._span, strict=True):
            if isinstance(p, ElasticPart):
                Le = p.length / p.elements
                Me, Ke = beam_element_matrices(Le, p.E, p.area, p.second_moment, p.rho)
                for i in range(i0, i1):
                    idx = slice(3 * i, 3 * i + 6)
                    Mf[idx, idx] += Me
                    Kf[idx, idx] += Ke
                    Df[idx, idx] += p.damping * Ke
            else:
                Tc, _ = self._rigid_maps(p, i0)
                idx = slice(3 * i0, 3 * i0 + 3)
                Mf[idx, idx] += p.mass * Tc.T @ Tc
                Mf[3 * i0 + 2, 3 * i0 + 2] += p.inertia
        self.M = self.T.T @ Mf @ self.T
        self.K = self.T.T @ Kf @ self.T
        self.D = self.T.T @ Df @ self.T

    @property
    def n_dof(self) -> int:
        return self.T.shape[1]

    @property
    def length(self) -> float:
        return float(self.nodes[-1])

    def _rigid_maps(self, part: RigidPart, i0: int):
        """Map from the start-node DOFs [u, v, theta] to the centre displacement (2 x 3)
        and to the rotation (1 x 3) of a rigid part (linearised small rotation)."""
        dx = part.centre_x - self.nodes[i0]
        Tc = np.array([[1.0, 0.0, -part.centre_y], [0.0, 1.0, dx]])
        return Tc, np.array([0.0, 0.0, 1.0])

    def part_span(self, k: int) -> tuple[int, int]:
        """First and last node index of part ``k``."""
        return self._span[k]

    def node_dofs(self, vectors: np.ndarray) -> np.ndarray:
        """All node DOFs ``(n_nodes, 3, n_vec)`` of independent DOF vectors ``(n_dof, n_vec)``."""
        full = self.T @ vectors
        return full.reshape(len(self.nodes), 3, -1)

    def interpolate(self, x, vectors: np.ndarray):
        """Axial and transverse displacement and slope at stations ``x`` (m).

        Parameters
        ----------
        x : stations on the arm axis, shape (n_x,)
        vectors : independent DOF vectors, shape (n_dof, n_vec)

        Returns
        -------
        u, v, psi : arrays of shape (n_x, n_vec)
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        nd = self.node_dofs(vectors)
        n_vec = nd.shape[2]
        u = np.zeros((len(x), n_vec))
        v = np.zeros_like(u)
        psi = np.zeros_like(u)
        tol = 1e-12 * max(self.length, 1.0)
        if np.any(x < -tol) or np.any(x > self.length + tol):
            raise ValueError(f"station outside the arm [0, {self.length}] m: {x}")
        for j, xj in enumerate(x):
            k = self._part_at(xj)
            p = self.parts[k]
            i0, i1 = self._span[k]
            if isinstance(p, ElasticPart):
                e = min(int(np.searchsorted(self.nodes[i0 : i1 + 1], xj, side="right")) - 1,
                        i1 - i0 - 1)
                e = max(e, 0) + i0
                Le = self.nodes[e + 1] - self.nodes[e]
                xi = (xj - self.nodes[e]) / Le
                N, dN = hermite(np.array([xi]), Le)
                a, b = nd[e], nd[e + 1]
                u[j] = (1 - xi) * a[0] + xi * b[0]
                bend = np.stack([a[1], a[2], b[1], b[2]])
                v[j] = N[0] @ bend
                psi[j] = dN[0] @ bend
            else:
                a = nd[i0]
                d = xj - self.nodes[i0]
                u[j] = a[0]
                v[j] = a[1] + d * a[2]
                psi[j] = a[2]
        return u, v, psi

    def _part_at(self, x: float) -> int:
        for k, p in enumerate(self.parts):
            if x <= p.end + 1e-12:
                return k
        return len(self.parts) - 1

    def mass_points(self, vectors: np.ndarray):
        """Quadrature of the arm's mass distribution for the shape integrals.

        Returns ``(m, p0, S, J, Psi)``: point masses ``m`` (n_p,), undeformed positions
        ``p0`` (n_p, 2), shape matrices ``S`` (n_p, 2, n_vec) of the displacement field at
        those points, and the rotary inertias ``J`` (n_r,) of rigid parts with their
        rotation shape rows ``Psi`` (n_r, n_vec). Elastic elements use GAUSS_POINTS
        Gauss-Legendre points (exact for the cubic fields); rigid parts a point mass at the
        centre plus their rotary inertia.
        """
        gx, gw = np.polynomial.legendre.leggauss(GAUSS_POINTS)
        gx = 0.5 * (gx + 1.0)
        gw = 0.5 * gw
        nd = self.node_dofs(vectors)
        ms, p0s, Ss, Js, Psis = [], [], [], [], []
        for k, p in enumerate(self.parts):
            i0, i1 = self._span[k]
            if isinstance(p, ElasticPart):
                for e in range(i0, i1):
                    Le = self.nodes[e + 1] - self.nodes[e]
                    N, _ = hermite(gx, Le)
                    a, b = nd[e], nd[e + 1]
                    bend = np.stack([a[1], a[2], b[1], b[2]])  # (4, n_vec)
                    u = np.outer(1 - gx, a[0]) + np.outer(gx, b[0])
                    v = N @ bend
                    ms.append(p.rho * p.area * Le * gw)
                    p0s.append(np.stack([self.nodes[e] + gx * Le, np.zeros_like(gx)], axis=1))
                    Ss.append(np.stack([u, v], axis=1))
            else:
                Tc, Tr = self._rigid_maps(p, i0)
                a = nd[i0]  # (3, n_vec)
                ms.append(np.array([p.mass]))
                p0s.append(np.array([[p.centre_x, p.centre_y]]))
                Ss.append((Tc @ a)[None])
                Js.append(p.inertia)
                Psis.append(Tr @ a)
        n_vec = nd.shape[2]
        return (
            np.concatenate(ms),
            np.concatenate(p0s),
            np.concatenate(Ss),
            np.array(Js, dtype=float),
            np.array(Psis, dtype=float).reshape(len(Psis), n_vec),
        )
