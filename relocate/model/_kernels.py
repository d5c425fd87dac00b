"""Compiled (numba) kernels of the tree dynamics M(q), k(q, qd), g(q, qd) of Eq. (1).

The same recursion as the array code of ``FlexibleMultibodySystem._dynamics_numpy``
(body frames from the ground outwards: relocate.model.frames, the recursion every
compiled kernel shares; then the floating-frame body matrices projected with the body
Jacobians), written per batch member with scalar loops. A right-hand side
of the swarm's batched integrator calls the dynamics of a few dozen small systems
(f ~ 6-13) several hundred thousand times per optimisation; in array code every call
cost ~0.2-0.3 ms of interpreter and dispatch overhead whatever the batch size, here ~6 us
for one state and under 1 us per state in batches (benchmarks/bench_model.py). The array
code stays as the independent reference the tests compare this kernel with. The module
also gives the positions of a marked point (``tree_point_position``: frames'
positions-only pass).

The tree is passed as padded arrays (``TreeData``): per body its parent, joint kind,
attachment on the parent and the shape integrals, zero-padded to the largest number of
shape functions of any body.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .frames import (  # noqa: F401 (symbolic rebinds them here)
    LINEAR,
    frames,
    frames_workspace,
    material_point,
    point_positions,
)

__all__ = ["TreeData", "tree_data", "tree_dynamics", "tree_point_position"]


@dataclass(frozen=True)
class TreeData:
    """The tree of a FlexibleMultibodySystem as arrays for ``tree_dynamics``."""

    parent: np.ndarray  # (nb,) int, -1 for the ground
    prismatic: np.ndarray  # (nb,) bool
    angle: np.ndarray  # (nb,)
    axis: np.ndarray  # (nb,)
    at: np.ndarray  # (nb, 2)  attachment point on the parent (or the ground)
    S: np.ndarray  # (nb, 2, nmax) shape matrix of the attachment point on the parent
    Psi: np.ndarray  # (nb, nmax)    rotation row of the attachment point on the parent
    Q: np.ndarray  # (nb, 2, 0, 0)  no second-order terms (relocate.model.frames)
    e0: np.ndarray  # (nb,) int first elastic coordinate of the body
    n: np.ndarray  # (nb,) int number of shape functions of the body
    mass: np.ndarray  # (nb,)
    c0: np.ndarray  # (nb, 2)
    C1: np.ndarray  # (nb, 2, nmax)
    I0: np.ndarray  # (nb,)
    I1: np.ndarray  # (nb, nmax)
    Mt: np.ndarray  # (nb, nmax, nmax)
    Mee: np.ndarray  # (nb, nmax, nmax)
    G0: np.ndarray  # (nb, nmax)
    Gs: np.ndarray  # (nb, nmax, nmax)
    K: np.ndarray  # (f, f)
    D: np.ndarray  # (f, f)
    gravity: np.ndarray  # (2,)

    def arrays(self):
        return (self.parent, self.prismatic, self.angle, self.axis, self.at, self.S, self.Psi,
                self.Q, self.e0, self.n, self.mass, self.c0, self.C1, self.I0, self.I1, self.Mt,
                self.Mee, self.G0, self.Gs, self.K, self.D, self.gravity)


def tree_data(system) -> TreeData:
    """Pack the bodies, joints and stiffness of ``system`` into a TreeData."""
    nb = len(system.bodies)
    nmax = max([1] + [b.n_modes for b in system.bodies])
    z = np.zeros
    S, Psi = z((nb, 2, nmax)), z((nb, nmax))
    C1, I1, G0 = z((nb, 2, nmax)), z((nb, nmax)), z((nb, nmax))
    Mt, Mee, Gs = z((nb, nmax, nmax)), z((nb, nmax, nmax)), z((nb, nmax, nmax))
    mass, I0, c0 = z(nb), z(nb), z((nb, 2))
    n = np.array([b.n_modes for b in system.bodies], dtype=np.int64)
    e0 = np.array([sl.start for sl in system.e_slices], dtype=np.int64)
    for i, (body, (_, Sa, Pa)) in enumerate(zip(system.bodies, system._attach, strict=True)):
        if Sa is not None and Sa.shape[1]:
            S[i, :, :Sa.shape[1]] = Sa
            Psi[i, :Sa.shape[1]] = Pa
        I = body.integrals
        k = body.n_modes
        mass[i], I0[i], c0[i] = I.mass, I.I0, I.c0
        if k:
            C1[i, :, :k] = I.C1
            I1[i, :k], G0[i, :k] = I.I1, I.G0
            Mt[i, :k, :k], Mee[i, :k, :k], Gs[i, :k, :k] = I.Mt, I.Mee, I.Gs
    return TreeData(
        parent=np.array([j.parent for j in system.joints], dtype=np.int64),
        prismatic=np.array([j.kind == "prismatic" for j in system.joints]),
        angle=np.array([j.angle for j in system.joints], float),
        axis=np.array([j.axis for j in system.joints], float),
        at=np.array([j.at for j in system.joints], float),
        S=S, Psi=Psi, Q=np.zeros((nb, 2, 0, 0)), e0=e0, n=n, mass=mass, c0=c0, C1=C1, I0=I0,
        I1=I1, Mt=Mt, Mee=Mee,
        G0=G0, Gs=Gs, K=np.ascontiguousarray(system.stiffness, float),
        D=np.ascontiguousarray(system.damping, float),
        gravity=np.ascontiguousarray(system.gravity, float))


def tree_dynamics(data: TreeData, q, qd):
    """M (B, f, f), k (B, f), g (B, f) of a batch of states q, qd (B, f)."""
    q = np.ascontiguousarray(q, dtype=float)
    qd = np.ascontiguousarray(qd, dtype=float)
    nB, f = q.shape
    M = np.zeros((nB, f, f))
    k = np.zeros((nB, f))
    g = np.zeros((nB, f))
    _dynamics(q, qd, *data.arrays(), M, k, g)
    return M, k, g


@numba.njit(cache=True)
def dynamics_workspace(nb, f, nmax):  # pragma: no cover - compiled
    """The scratch arrays of ``dynamics_state`` for nb bodies, f coordinates and at most
    nmax shape functions per body (allocated once per batch, not per state)."""
    nJ = 3 + nmax
    return frames_workspace(nb, f) + (np.zeros((nJ, nJ)), np.zeros((nJ, f)),
                                      np.zeros((nJ, f)), np.zeros(nJ))


@numba.njit(cache=True)
def _dynamics(q, qd, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, mass, c0, C1, I0,
              I1, Mt, Mee, G0, Gs, K, D, grav, M, k, g):  # pragma: no cover - compiled
    """M, k and g of Eq. (1) for a batch of states, written into M, k, g (the compiled
    counterpart of FlexibleMultibodySystem._dynamics_numpy)."""
    ws = dynamics_workspace(parent.shape[0], q.shape[1], C1.shape[2])
    for b in range(q.shape[0]):
        dynamics_state(q[b], qd[b], parent, prismatic, angle, axis, at, S, Psi, Q, e0, n,
                       mass, c0, C1, I0, I1, Mt, Mee, G0, Gs, K, D, grav, ws, 0, M[b],
                       k[b], g[b])


@numba.njit(cache=True, inline="always")
def dynamics_state(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, mass, c0,
                   C1, I0, I1, Mt, Mee, G0, Gs, K, D, grav, ws, row0, M, k,
                   g):  # pragma: no cover - compiled
    """M (f, f), k (f,) and g (f,) of Eq. (1) at one state, written into M, k, g, with the
    scratch arrays ``ws`` of ``dynamics_workspace`` (the per-state core of ``_dynamics``,
    also called by the compiled internal dynamics of relocate.inversion.classical_compiled).
    Only the rows row0.. of M and k are computed (the others stay zero): 0 for all, n_r
    for the elastic rows that the internal dynamics Eq. (9) need.

    The frames come from relocate.model.frames (no second-order terms: Q empty, LINEAR
    compiled in). This kernel is longer than the 110 lines the project allows a
    function: one pass over the bodies accumulates M, k and g, sharing every intermediate
    of a body's mass distribution; split, the pieces would take a dozen arrays per body
    on the swarm's hot path."""
    JR, Jth, aR, A = ws[3], ws[4], ws[5], ws[6]
    Mb, Jbody, MJ, fb = ws[14], ws[15], ws[16], ws[17]
    w = ws[2]
    f = qb.shape[0]
    nb = parent.shape[0]
    M[:, :] = 0.0
    k[:] = 0.0
    # elastic and damping forces
    for i in range(f):
        acc = 0.0
        for j in range(f):
            acc -= K[i, j] * qb[j] + D[i, j] * qdb[j]
        g[i] = acc
    frames(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, Q, e0, n, ws, False, LINEAR)
    # -------------------------------------------------------- body matrices
    for i in range(nb):
        ni = n[i]
        e = e0[i]
        nJi = 3 + ni
        A00, A01, A10, A11 = A[i, 0, 0], A[i, 0, 1], A[i, 1, 0], A[i, 1, 1]
        cq0, cq1 = c0[i, 0], c0[i, 1]
        for m in range(ni):
            cq0 += C1[i, 0, m] * qb[e + m]
            cq1 += C1[i, 1, m] * qb[e + m]
        Acq0 = A00 * cq0 + A01 * cq1
        Acq1 = A10 * cq0 + A11 * cq1
        AEc0, AEc1 = -Acq1, Acq0
        for r in range(nJi):
            for c in range(nJi):
                Mb[r, c] = 0.0
        Mb[0, 0] = mass[i]
        Mb[1, 1] = mass[i]
        Mb[0, 2] = Mb[2, 0] = AEc0
        Mb[1, 2] = Mb[2, 1] = AEc1
        m22 = I0[i]
        for m in range(ni):
            m22 += 2.0 * qb[e + m] * I1[i, m]
            for l in range(ni):
                m22 += qb[e + m] * Mt[i, m, l] * qb[e + l]
        Mb[2, 2] = m22
        wi = w[i]
        # k_b and the elastic rows
        AEC1qd0 = 0.0
        AEC1qd1 = 0.0
        kb2 = 0.0
        for m in range(ni):
            AC0 = A00 * C1[i, 0, m] + A01 * C1[i, 1, m]
            AC1_ = A10 * C1[i, 0, m] + A11 * C1[i, 1, m]
            Mb[0, 3 + m] = Mb[3 + m, 0] = AC0
            Mb[1, 3 + m] = Mb[3 + m, 1] = AC1_
            mte = G0[i, m]
            for l in range(ni):
                mte += Gs[i, m, l] * qb[e + l]
                Mb[3 + m, 3 + l] = Mee[i, m, l]
            Mb[2, 3 + m] = Mb[3 + m, 2] = mte
            AEC1qd0 -= AC1_ * qdb[e + m]
            AEC1qd1 += AC0 * qdb[e + m]
        # Jacobian of the body coordinates [R, theta, q_e]
        for c in range(f):
            Jbody[0, c] = JR[i, 0, c]
            Jbody[1, c] = JR[i, 1, c]
            Jbody[2, c] = Jth[i, c]
        for m in range(ni):
            for c in range(f):
                Jbody[3 + m, c] = 0.0
            Jbody[3 + m, e + m] = 1.0
        # fb = Mb ab + kb with ab = [aR, 0 (ath), 0...]
        fb[0] = -wi * wi * Acq0 + 2.0 * wi * AEC1qd0
        fb[1] = -wi * wi * Acq1 + 2.0 * wi * AEC1qd1
        for m in range(ni):
            ps = I1[i, m]
            for l in range(ni):
                ps += qb[e + l] * Mt[i, l, m]
            kb2 += ps * qdb[e + m]
            gq = 0.0
            for l in range(ni):
                gq += Gs[i, m, l] * qdb[e + l]
            fb[3 + m] = -wi * wi * ps + 2.0 * wi * gq
        fb[2] = 2.0 * wi * kb2
        for r in range(nJi):
            fb[r] += Mb[r, 0] * aR[i, 0] + Mb[r, 1] * aR[i, 1]
        # M += J^T Mb J, k += J^T fb; the rows 3.. of J are unit rows (the body's own
        # elastic coordinates e..e+ni), so only its first three rows need products
        for r in range(nJi):
            for c in range(f):
                MJ[r, c] = Mb[r, 0] * Jbody[0, c] + Mb[r, 1] * Jbody[1, c] \
                    + Mb[r, 2] * Jbody[2, c]
            for m in range(ni):
                MJ[r, e + m] += Mb[r, 3 + m]
        for a_ in range(row0, f):
            J0, J1, J2 = Jbody[0, a_], Jbody[1, a_], Jbody[2, a_]
            k[a_] += J0 * fb[0] + J1 * fb[1] + J2 * fb[2]
            for c in range(f):
                M[a_, c] += J0 * MJ[0, c] + J1 * MJ[1, c] + J2 * MJ[2, c]
        for m in range(ni):
            k[e + m] += fb[3 + m]
            for c in range(f):
                M[e + m, c] += MJ[3 + m, c]
        if grav[0] != 0.0 or grav[1] != 0.0:
            fb[0] = mass[i] * grav[0]
            fb[1] = mass[i] * grav[1]
            fb[2] = AEc0 * grav[0] + AEc1 * grav[1]
            for m in range(ni):
                fb[3 + m] = Mb[0, 3 + m] * grav[0] + Mb[1, 3 + m] * grav[1]
            for a_ in range(row0, f):
                acc = 0.0
                for r in range(nJi):
                    acc += Jbody[r, a_] * fb[r]
                g[a_] += acc


def tree_point_position(data: TreeData, q, body: int, p0, S):
    """Position (B, 2) of the material point p0 + S q_e(body) of ``body`` (S: 2 x n_body),
    the positions-only part of the frame recursion."""
    q = np.ascontiguousarray(q, dtype=float)
    out = np.empty((q.shape[0], 2))
    point_positions(q, data.parent, data.prismatic, data.angle, data.axis, data.at, data.S,
                    data.Psi, data.e0, data.n, int(body), np.asarray(p0, float),
                    np.ascontiguousarray(S, dtype=float), out)
    return out


_point_position = point_positions  # the name relocate.baselines.symbolic calls
