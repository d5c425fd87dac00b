"""The arrays of the quadratic model's compiled kernels (relocate.model._quadratic_kernels):
the frames' attachments and, per body, the shape integrals of its mass points as
polynomial coefficient tensors over index pairs (that module's docstring derives them)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["QuadraticData", "quadratic_data"]


@dataclass(frozen=True)
class QuadraticData:
    """A QuadraticSystem as padded arrays (nmax: the most shape functions of a body,
    N = nmax + 1: the quadratic forms' index range over z = [1, q_e])."""

    parent: np.ndarray  # (nb,) int
    prismatic: np.ndarray  # (nb,) bool
    angle: np.ndarray  # (nb,)
    axis: np.ndarray  # (nb,)
    at: np.ndarray  # (nb, 2)
    S: np.ndarray  # (nb, 2, nmax) attachment shape on the parent
    Psi: np.ndarray  # (nb, nmax) attachment slope on the parent
    Q: np.ndarray  # (nb, 2, nmax, nmax) attachment second-order term on the parent
    e0: np.ndarray  # (nb,) int
    n: np.ndarray  # (nb,) int
    K: np.ndarray  # (f, f)
    D: np.ndarray  # (f, f)
    gravity: np.ndarray  # (2,)
    mass: np.ndarray  # (nb,) total mass of the mass points
    Cs: np.ndarray  # (nb, 2, N, N) sum m C_k
    G: np.ndarray  # (nb, 3, P, P) Wd, Wc, Me over index pairs (_pair_tensors)
    Jr: np.ndarray  # (nb, N, N) rotary inertias: sum J [1, Psi_r]^T [1, Psi_r]
    pairs: np.ndarray  # (P, 2) int the index pairs a <= b < N, by max(a, b)

    def arrays(self):
        return (self.parent, self.prismatic, self.angle, self.axis, self.at, self.S, self.Psi,
                self.Q, self.e0, self.n, self.K, self.D, self.gravity, self.mass, self.Cs,
                self.G, self.Jr, self.pairs)


def _pairs(N):
    """The index pairs (a, b), a <= b < N, ordered by b: those of a body with N_i <= N
    indices are the first N_i (N_i + 1) / 2."""
    return np.array([(a, b) for b in range(N) for a in range(b + 1)], dtype=np.int64)


def _pair_tensors(Wd, Wc, pairs):
    """The fourth-order tensors over index pairs, G[t, r, p] (p = (a, b), r = (c, d)) with
    Sum_{a, b, c, d} T[a, b, c, d] x_a y_b z_c u_d = Sum_{p, r} G[t, r, p] xy_p zu_r for
    the symmetric products xy_p = (x_a y_b + x_b y_a) / 2, zu_r likewise, of
    T = Wd (t = 0), Wc (1) and Me (2) with Me[b, d, a, c] = 4 Wd[a, b, c, d]
    (sum m P_a . P_c = Me(z, z, a, c))."""

    def reduce(T):  # (N, N, N, N) -> (P, P): symmetrise over each pair, weight 1 or 2
        T = 0.25 * (T + T.transpose(1, 0, 2, 3) + T.transpose(0, 1, 3, 2)
                    + T.transpose(1, 0, 3, 2))
        a, b = pairs[:, 0], pairs[:, 1]
        w = np.where(a == b, 1.0, 2.0)
        return T[a, b][:, a, b] * w[:, None] * w[None, :]

    Me = 4.0 * Wd.transpose(1, 3, 0, 2)
    # stored (3, r, p): the kernel sums over p along contiguous rows
    return np.stack([reduce(Wd).T, reduce(Wc).T, reduce(Me).T])


def quadratic_data(system) -> QuadraticData:
    """Pack a QuadraticSystem (its joints, attachments, mass points) into arrays: the
    frames' attachments and, per body, the shape integrals of its mass points (module
    docstring) and of the rotary inertias of its rigid parts."""
    nb = len(system.bodies)
    nmax = max([1] + [b.n_modes for b in system.bodies])
    N = nmax + 1
    S, Psi = np.zeros((nb, 2, nmax)), np.zeros((nb, nmax))
    Q = np.zeros((nb, 2, nmax, nmax))
    for i, ((_, Sa, Pa), Qa) in enumerate(zip(system._attach, system._attach_Q, strict=True)):
        if Sa is not None and Sa.shape[1]:
            k = Sa.shape[1]
            S[i, :, :k], Psi[i, :k], Q[i, :, :k, :k] = Sa, Pa, Qa
    pairs = _pairs(N)
    P = len(pairs)
    mass, Cs = np.zeros(nb), np.zeros((nb, 2, N, N))
    G, Jr = np.zeros((nb, 3, P, P)), np.zeros((nb, N, N))
    for b, (m, p0, Sm, Qm, J, Pr) in enumerate(system._mass):
        k = system.bodies[b].n_modes
        C = np.zeros((len(m), 2, N, N))  # zero-padded: the pairs beyond the body's are 0
        C[:, :, 0, 0] = p0
        C[:, :, 0, 1:k + 1] = C[:, :, 1:k + 1, 0] = 0.5 * Sm
        C[:, :, 1:k + 1, 1:k + 1] = -0.25 * (Qm + Qm.transpose(0, 1, 3, 2))
        mass[b] = np.sum(m)
        Cs[b] = np.einsum("k,kiab->iab", m, C)
        Wd = np.einsum("k,kiab,kicd->abcd", m, C, C)
        Wc = (np.einsum("k,kab,kcd->abcd", m, C[:, 0], C[:, 1])
              - np.einsum("k,kab,kcd->abcd", m, C[:, 1], C[:, 0]))
        G[b] = _pair_tensors(Wd, Wc, pairs)
        jr = np.zeros((len(J), N))
        jr[:, 0] = 1.0
        jr[:, 1:k + 1] = np.reshape(Pr, (len(J), k))
        Jr[b] = np.einsum("j,ja,jb->ab", np.asarray(J, float), jr, jr)
    return QuadraticData(
        parent=np.array([j.parent for j in system.joints], dtype=np.int64),
        prismatic=np.array([j.kind == "prismatic" for j in system.joints]),
        angle=np.array([j.angle for j in system.joints], float),
        axis=np.array([j.axis for j in system.joints], float),
        at=np.array([j.at for j in system.joints], float), S=S, Psi=Psi, Q=Q,
        e0=np.array([sl.start for sl in system.e_slices], dtype=np.int64),
        n=np.array([b.n_modes for b in system.bodies], dtype=np.int64),
        K=np.ascontiguousarray(system.stiffness, float),
        D=np.ascontiguousarray(system.damping, float),
        gravity=np.ascontiguousarray(system.gravity, float), mass=mass, Cs=Cs, G=G, Jr=Jr,
        pairs=pairs)
