"""Equations of motion of a system with kinematic loops in minimal form by coordinate
partitioning, paper Eq. (26)-(33).

The coordinates of the cut tree are split into independent and dependent ones,
q = [q_i, q_d] (Eq. (26)). With the constraints on acceleration level,
C_d qdd_d + C_i qdd_i + c'' = 0 (Eq. (28)), and C_d regular,

    qdd = J_c qdd_i + b'',   J_c = [I; -C_d^-1 C_i],   b'' = [0; -C_d^-1 c'']   (Eq. (29)-(30))

and the projection with J_c^T (J_c^T C^T = 0, Eq. (32)) removes the reactions:

    Mbar qdd_i + kbar = gbar + Bbar u                                        (Eq. (33))
    Mbar = J_c^T M J_c,  kbar = J_c^T (k + M b''),  gbar = J_c^T g,  Bbar = J_c^T B.

For the parallel manipulator q_i = [s1, alpha, q_e] (n_r = 2 rigid independent
coordinates and all elastic ones) and q_d = [s2, beta].

``MinimalCoordinates`` has the duck-typed interface of FlexibleMultibodySystem that the
inverse-model code uses (``n_r``, ``n_e``, ``f``, ``m``, ``dynamics``, ``mass_matrix``,
``input_matrix``, ``point``), in the independent coordinates. Differences:

- ``input_matrix(q)`` needs the state: Bbar = J_c^T B depends on q (its elastic rows do not
  vanish: car 2's force acts on the independent coordinates through the loop);
- the dependent coordinates are found by Newton's method from c(q) = 0 at every call
  (position level, tolerance ``tol``), and their velocities from C qd = 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..kinematics.closed_forms import deformed_closure
from ..kinematics.guesses import RigidStart
from ..kinematics.newton import chain_coordinates, two_car_topology
from ..model.constraints import ASSEMBLY_TOL, COND_MAX, ConstrainedSystem
from ..model.system import MarkedPoint, PointKinematics

__all__ = ["MinimalCoordinates", "Partition", "parallel_minimal", "loop_minimal"]


@dataclass
class Partition:
    """The coordinate partitioning at a batch of states (Eq. (26)-(30)).

    ``q``, ``qd`` (B, f_tree) full coordinates; ``Jc`` (B, f_tree, f) and ``b`` (B, f_tree)
    with qdd = Jc qdd_i + b (Eq. (30)); ``cond`` (B,) condition numbers of C_d.
    """

    q: np.ndarray
    qd: np.ndarray
    Jc: np.ndarray
    b: np.ndarray
    cond: np.ndarray


class MinimalCoordinates:
    """Minimal form Eq. (33) of a ConstrainedSystem by coordinate partitioning.

    Parameters
    ----------
    system : the ConstrainedSystem (tree plus loop closures)
    dependent : indices (into the tree's q) of the n_c dependent coordinates; they must be
        rigid (joint) coordinates
    guess : optional ``guess(q) -> q_d`` (B, n_c): a starting point for the Newton
        iterations given the full q with the independent entries set; default: the
        dependent entries of ``system.reference`` (or zero)
    tol : Newton tolerance on |c| (m)
    cond_max : largest accepted condition number of C_d (a larger one raises
        SingularConstraintError naming the configuration and the condition number)

    Notes
    -----
    Independent coordinates keep the tree's order with the dependent ones removed, so
    the rigid independent coordinates come first and the elastic ones after them
    (``n_r`` = rigid independent, ``n_e`` = tree's elastic).
    """

    def __init__(self, system: ConstrainedSystem, dependent, guess: Callable | None = None,
                 tol: float = ASSEMBLY_TOL, cond_max: float = COND_MAX):
        self.system = system
        self.tree = system.tree
        self.dependent = [int(i) for i in dependent]
        if len(self.dependent) != system.n_c:
            raise ValueError(f"{len(self.dependent)} dependent coordinates for "
                             f"{system.n_c} constraints")
        if any(not 0 <= i < self.tree.n_r for i in self.dependent):
            raise ValueError("dependent coordinates must be rigid (joint) coordinates")
        self.independent = [i for i in range(self.tree.f) if i not in self.dependent]
        self.n_r = self.tree.n_r - len(self.dependent)
        self.n_e = self.tree.n_e
        self.f = len(self.independent)
        self.m = self.tree.m
        self.n_c = system.n_c
        self.gravity = self.tree.gravity
        self.points = self.tree.points
        self.name = f"{self.tree.name} (minimal)"
        self.guess = guess
        self.tol = tol
        self.cond_max = cond_max
        self.coordinate_names = [system.coordinate_names[i] for i in self.independent]

    @property
    def r_slice(self) -> slice:
        return slice(0, self.n_r)

    @property
    def e_slice(self) -> slice:
        return slice(self.n_r, self.f)

    # ------------------------------------------------------------ partitioning
    def full_coordinates(self, q_i) -> np.ndarray:
        """Full q (B, f_tree) with the dependent coordinates solved from c(q) = 0."""
        q_i = np.atleast_2d(np.asarray(q_i, float))
        q = np.zeros((q_i.shape[0], self.tree.f))
        q[:, self.independent] = q_i
        if self.guess is not None:
            q[:, self.dependent] = self.guess(q)
        elif self.system.reference is not None:
            q[:, self.dependent] = self.system.reference[self.dependent]
        return self.system.solve_positions(q, self.dependent, self.tol, cond_max=self.cond_max)

    def partition(self, q_i, qd_i=None) -> Partition:
        """Full q, qd, J_c, b'' and cond(C_d) at independent states (B, f) (Eq. (26)-(30))."""
        q_i = np.atleast_2d(np.asarray(q_i, float))
        qd_i = np.zeros_like(q_i) if qd_i is None else np.atleast_2d(np.asarray(qd_i, float))
        q = self.full_coordinates(q_i)
        nB = q.shape[0]
        ck = self.system.constraints(q)
        Cd = ck.C[:, :, self.dependent]
        Ci = ck.C[:, :, self.independent]
        cond = self.system._check_Cd(q, Cd, self.dependent, self.cond_max)
        qd = np.zeros_like(q)
        qd[:, self.independent] = qd_i
        qd[:, self.dependent] = -np.linalg.solve(
            Cd, np.einsum("bcf,bf->bc", Ci, qd_i)[..., None])[..., 0]
        local = self.system.constraints(q, qd).local
        Jc = np.zeros((nB, self.tree.f, self.f))
        Jc[:, self.independent, np.arange(self.f)] = 1.0
        Jc[:, self.dependent, :] = -np.linalg.solve(Cd, Ci)
        b = np.zeros((nB, self.tree.f))
        b[:, self.dependent] = -np.linalg.solve(Cd, local[..., None])[..., 0]
        return Partition(q, qd, Jc, b, cond)

    def reduce(self, q_i, qd_i=None):
        """Partition and the minimal-form terms of Eq. (33) at once:
        ``(part, Mbar, kbar, gbar, Bbar)`` with shapes (B, f, f), (B, f), (B, f), (B, f, m)."""
        part = self.partition(q_i, qd_i)
        M, k, g = self.tree.dynamics(part.q, part.qd)
        JcT = part.Jc.transpose(0, 2, 1)
        Mbar = JcT @ M @ part.Jc
        kbar = np.einsum("bif,bf->bi", JcT, k + np.einsum("bij,bj->bi", M, part.b))
        gbar = np.einsum("bif,bf->bi", JcT, g)
        Bbar = JcT @ self.tree.input_matrix()
        return part, Mbar, kbar, gbar, Bbar

    # ------------------------------------------------- FlexibleMultibodySystem duck type
    def dynamics(self, q_i, qd_i):
        """Mbar (B, f, f), kbar (B, f), gbar (B, f) of Eq. (33) (unbatched for one state)."""
        single = np.ndim(q_i) == 1
        _, Mbar, kbar, gbar, _ = self.reduce(q_i, qd_i)
        return (Mbar[0], kbar[0], gbar[0]) if single else (Mbar, kbar, gbar)

    def mass_matrix(self, q_i):
        """Mbar(q_i) (B, f, f)."""
        single = np.ndim(q_i) == 1
        Mbar = self.reduce(q_i)[1]
        return Mbar[0] if single else Mbar

    def input_matrix(self, q_i) -> np.ndarray:
        """Bbar = J_c^T B (B, f, m) of Eq. (33): state dependent, so q_i is required."""
        single = np.ndim(q_i) == 1
        part = self.partition(q_i)
        Bbar = part.Jc.transpose(0, 2, 1) @ self.tree.input_matrix()
        return Bbar[0] if single else Bbar

    def accelerations(self, q_i, qd_i, u=None):
        """qdd_i from Eq. (33) for inputs u (B, m) (zero if omitted)."""
        single = np.ndim(q_i) == 1
        _, Mbar, kbar, gbar, Bbar = self.reduce(q_i, qd_i)
        rhs = gbar - kbar
        if u is not None:
            rhs = rhs + np.einsum("bim,bm->bi", Bbar, np.atleast_2d(np.asarray(u, float)))
        qdd = np.linalg.solve(Mbar, rhs[..., None])[..., 0]
        return qdd[0] if single else qdd

    def point(self, q_i, qd_i=None, name: str | MarkedPoint = "end_effector") -> PointKinematics:
        """Point kinematics in the independent coordinates: H_i = H J_c, a_i = a + H b''."""
        single = np.ndim(q_i) == 1
        part = self.partition(q_i, qd_i)
        pk = self.tree.point(part.q, part.qd, name)
        H = pk.H @ part.Jc
        a = pk.a + np.einsum("bif,bf->bi", pk.H, part.b)
        if single:
            return PointKinematics(pk.r[0], pk.v[0], H[0], a[0])
        return PointKinematics(pk.r, pk.v, H, a)

    def kinetic_energy(self, q_i, qd_i):
        """1/2 qd_i^T Mbar qd_i (J): the tree's kinetic energy of the consistent state."""
        single = np.ndim(q_i) == 1
        part = self.partition(q_i, qd_i)
        T = self.tree.kinetic_energy(part.q, part.qd)
        return T[0] if single else T

    @property
    def stiffness(self) -> np.ndarray:
        """K of the independent coordinates (f x f), constant: the dependent coordinates
        are rigid, so J_c^T K J_c = K[i, i] (K acts on the elastic coordinates only, whose
        rows of J_c are the identity). At rest (g = 0) -K dq_i is the exact linearization
        of gbar; off rest gbar = J_c^T g is what the dynamics use."""
        ind = self.independent
        return self.tree.stiffness[np.ix_(ind, ind)]

    @property
    def damping(self) -> np.ndarray:
        """D of the independent coordinates (f x f), constant (see ``stiffness``)."""
        ind = self.independent
        return self.tree.damping[np.ix_(ind, ind)]

    def independent_of(self, q) -> np.ndarray:
        """The independent coordinates of full states q (..., f_tree)."""
        return np.asarray(q)[..., self.independent]


def parallel_minimal(system: ConstrainedSystem, **kwargs) -> MinimalCoordinates:
    """Minimal form of the parallel manipulator with q_i = [s1, alpha, q_e] and
    q_d = [s2, beta]; the Newton iterations start from the closed-form closure of the
    deformed arms (relocate.kinematics.deformed_closure), which also fixes the branch
    beta in (90, 180) deg."""
    tree = system.tree
    lp = system.loops[0]
    long_b, short_b = lp.b.body, lp.a.body
    S_long, _ = tree.bodies[long_b].shape_at(lp.b.x)
    S_short, _ = tree.bodies[short_b].shape_at(lp.a.x)
    sl_long, sl_short = tree.e_slices[long_b], tree.e_slices[short_b]

    def guess(q):
        s2, beta = deformed_closure(q[:, 0], q[:, 2], S_long, q[:, sl_long], S_short,
                                    q[:, sl_short], lp.b.x, lp.a.x)
        return np.stack([s2, beta], axis=1)

    kwargs.setdefault("guess", guess)
    return MinimalCoordinates(system, [1, 3], **kwargs)


def loop_minimal(system: ConstrainedSystem, rigid=None, **kwargs) -> MinimalCoordinates:
    """Minimal form of any machine with loops: q_i = [the actuated joints, q_e], q_d the
    passive joints (as many as loop equations; else the joints off the end-effector's
    chain, chain_coordinates). Newton starts from the rigid trajectory ``rigid`` (a
    KinematicTrajectory: the node nearest in the independent joint coordinates,
    RigidStart), else from the spec's joint configuration. The two-car topology keeps
    parallel_minimal (q_i = [s1, alpha, q_e], its closed-form start)."""
    if two_car_topology(system) is not None:
        return parallel_minimal(system, **kwargs)
    tree = system.tree
    act = set(tree.actuated)
    dependent = [i for i in range(tree.n_r) if i not in act]
    if len(dependent) != system.n_c:
        chain = chain_coordinates(system)
        dependent = [i for i in range(tree.n_r) if i not in chain]
    if len(dependent) != system.n_c:
        raise ValueError(f"{system.name!r}: no {tree.n_r - system.n_c} independent joint "
                         "coordinates (the actuated joints or the end-effector's chain) for "
                         "the minimal form")
    indep = [i for i in range(tree.n_r) if i not in dependent]
    if rigid is not None and "guess" not in kwargs:
        start = RigidStart(rigid, indep)
        kwargs["guess"] = lambda q: start(q[:, indep])[:, dependent]
    return MinimalCoordinates(system, dependent, **kwargs)
