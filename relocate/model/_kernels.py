"""Compiled (numba) kernels of the tree dynamics M(q), k(q, qd), g(q, qd) of Eq. (1).

The same recursion as the array code of ``FlexibleMultibodySystem._dynamics_numpy``
(body frames from the ground outwards, then the floating-frame body matrices projected
with the body Jacobians), written per batch member with scalar loops. A right-hand side
of the swarm's batched integrator calls the dynamics of a few dozen small systems
(f ~ 6-13) several hundred thousand times per optimisation; in array code every call
cost ~0.2-0.3 ms of interpreter and dispatch overhead whatever the batch size, here ~6 us
for one state and under 1 us per state in batches (benchmarks/bench_model.py). The array
code stays as the independent reference the tests compare this kernel with. The module
also holds the positions-only kernel of a marked point (``tree_point_position``).

The tree is passed as padded arrays (``TreeData``): per body its parent, joint kind,
attachment on the parent and the shape integrals, zero-padded to the largest number of
shape functions of any body.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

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
                self.e0, self.n, self.mass, self.c0, self.C1, self.I0, self.I1, self.Mt,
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
        S=S, Psi=Psi, e0=e0, n=n, mass=mass, c0=c0, C1=C1, I0=I0, I1=I1, Mt=Mt, Mee=Mee,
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
    return (np.zeros((nb, 2)), np.zeros(nb), np.zeros((nb, 2, f)), np.zeros((nb, f)),
            np.zeros((nb, 2)), np.zeros(nb), np.zeros((nb, 2, 2)), np.zeros((2, f)),
            np.zeros(f), np.zeros((nJ, nJ)), np.zeros((nJ, f)), np.zeros((nJ, f)),
            np.zeros(nJ), np.zeros(2))


@numba.njit(cache=True)
def _dynamics(q, qd, parent, prismatic, angle, axis, at, S, Psi, e0, n, mass, c0, C1, I0, I1,
              Mt, Mee, G0, Gs, K, D, grav, M, k, g):  # pragma: no cover - compiled
    """M, k and g of Eq. (1) for a batch of states, written into M, k, g (the compiled
    counterpart of FlexibleMultibodySystem._dynamics_numpy)."""
    ws = dynamics_workspace(parent.shape[0], q.shape[1], C1.shape[2])
    for b in range(q.shape[0]):
        dynamics_state(q[b], qd[b], parent, prismatic, angle, axis, at, S, Psi, e0, n, mass,
                       c0, C1, I0, I1, Mt, Mee, G0, Gs, K, D, grav, ws, 0, M[b], k[b],
                       g[b])


@numba.njit(cache=True, inline="always")
def dynamics_state(qb, qdb, parent, prismatic, angle, axis, at, S, Psi, e0, n, mass, c0, C1,
                   I0, I1, Mt, Mee, G0, Gs, K, D, grav, ws, row0, M, k,
                   g):  # pragma: no cover - compiled
    """M (f, f), k (f,) and g (f,) of Eq. (1) at one state, written into M, k, g, with the
    scratch arrays ``ws`` of ``dynamics_workspace`` (the per-state core of ``_dynamics``,
    also called by the compiled internal dynamics of relocate.inversion.classical_compiled).
    Only the rows row0.. of M and k are computed (the others stay zero): 0 for all, n_r
    for the elastic rows that the internal dynamics Eq. (9) need.

    This kernel is longer than the 110 lines the project allows a function: one pass over
    the bodies computes each frame and accumulates M, k and g from it, sharing every
    intermediate (positions, Jacobians, local accelerations of the frames and of each
    body's mass distribution); split into compiled helpers, each would recompute them or
    take a dozen arrays per body, on the swarm's hot path."""
    # Every frame angle is linear in q (joint angles plus slopes Psi q_e of the parents),
    # so the local angular accelerations vanish and only the frames' origins carry local
    # accelerations aR, as in the array code.
    R, th, JR, Jth, aR, w, A, JP, Jb, Mb, Jbody, MJ, fb, pa = ws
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
    # ---------------------------------------------------------------- frames
    for i in range(nb):
        p = parent[i]
        if p < 0:
            Ap00, Ap01, Ap10, Ap11 = 1.0, 0.0, 0.0, 1.0
            Rp0 = Rp1 = thp = wp = aRp0 = aRp1 = 0.0
            for c in range(f):
                JP[0, c] = 0.0
                JP[1, c] = 0.0
                Jb[c] = 0.0
            pa[0], pa[1] = at[i, 0], at[i, 1]
            beta = 0.0
            np_ = 0
            ep = 0
        else:
            Ap00, Ap01, Ap10, Ap11 = A[p, 0, 0], A[p, 0, 1], A[p, 1, 0], A[p, 1, 1]
            Rp0, Rp1, thp, wp = R[p, 0], R[p, 1], th[p], w[p]
            aRp0, aRp1 = aR[p, 0], aR[p, 1]
            for c in range(f):
                JP[0, c] = JR[p, 0, c]
                JP[1, c] = JR[p, 1, c]
                Jb[c] = Jth[p, c]
            np_ = n[p]
            ep = e0[p]
            pa[0], pa[1] = at[i, 0], at[i, 1]
            beta = thp
            for m in range(np_):
                pa[0] += S[i, 0, m] * qb[ep + m]
                pa[1] += S[i, 1, m] * qb[ep + m]
                Jb[ep + m] += Psi[i, m]
                beta += Psi[i, m] * qb[ep + m]
        # attachment point P on the parent
        Apa0 = Ap00 * pa[0] + Ap01 * pa[1]
        Apa1 = Ap10 * pa[0] + Ap11 * pa[1]
        AEpa0, AEpa1 = -Apa1, Apa0
        P0, P1 = Rp0 + Apa0, Rp1 + Apa1
        if p >= 0:
            for c in range(f):
                JP[0, c] += AEpa0 * Jth[p, c]
                JP[1, c] += AEpa1 * Jth[p, c]
        aP0 = aRp0 - wp * wp * Apa0
        aP1 = aRp1 - wp * wp * Apa1
        if p >= 0 and np_ > 0:
            v0 = 0.0
            v1 = 0.0
            for m in range(np_):
                AS0 = Ap00 * S[i, 0, m] + Ap01 * S[i, 1, m]
                AS1 = Ap10 * S[i, 0, m] + Ap11 * S[i, 1, m]
                JP[0, ep + m] += AS0
                JP[1, ep + m] += AS1
                v0 += AS0 * qdb[ep + m]
                v1 += AS1 * qdb[ep + m]
            # + 2 w E (A S qed)
            aP0 += 2.0 * wp * (-v1)
            aP1 += 2.0 * wp * v0
        wb = 0.0
        for c in range(f):
            wb += Jb[c] * qdb[c]
        s = qb[i]
        sd = qdb[i]
        if prismatic[i]:
            thi = beta + angle[i]
            d0, d1 = np.cos(beta + axis[i]), np.sin(beta + axis[i])
            Ed0, Ed1 = -d1, d0
            R[i, 0], R[i, 1] = P0 + d0 * s, P1 + d1 * s
            for c in range(f):
                JR[i, 0, c] = JP[0, c] + Ed0 * s * Jb[c]
                JR[i, 1, c] = JP[1, c] + Ed1 * s * Jb[c]
                Jth[i, c] = Jb[c]
            JR[i, 0, i] += d0
            JR[i, 1, i] += d1
            aR[i, 0] = aP0 - wb * wb * s * d0 + 2.0 * wb * sd * Ed0
            aR[i, 1] = aP1 - wb * wb * s * d1 + 2.0 * wb * sd * Ed1
        else:
            thi = beta + angle[i] + s
            R[i, 0], R[i, 1] = P0, P1
            for c in range(f):
                JR[i, 0, c] = JP[0, c]
                JR[i, 1, c] = JP[1, c]
                Jth[i, c] = Jb[c]
            Jth[i, i] += 1.0
            aR[i, 0], aR[i, 1] = aP0, aP1
        th[i] = thi
        ct, st = np.cos(thi), np.sin(thi)
        A[i, 0, 0], A[i, 0, 1], A[i, 1, 0], A[i, 1, 1] = ct, -st, st, ct
        wi = 0.0
        for c in range(f):
            wi += Jth[i, c] * qdb[c]
        w[i] = wi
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
    _point_position(q, data.parent, data.prismatic, data.angle, data.axis, data.at, data.S,
                    data.Psi, data.e0, data.n, int(body), np.asarray(p0, float),
                    np.ascontiguousarray(S, dtype=float), out)
    return out


@numba.njit(cache=True)
def _point_position(q, parent, prismatic, angle, axis, at, S, Psi, e0, n, body, p0, Sp,
                    out):  # pragma: no cover - compiled
    nB = q.shape[0]
    nb = parent.shape[0]
    R = np.zeros((nb, 2))
    th = np.zeros(nb)
    for b in range(nB):
        qb = q[b]
        for i in range(body + 1):
            p = parent[i]
            pa0, pa1 = at[i, 0], at[i, 1]
            if p < 0:
                beta, Rp0, Rp1 = 0.0, 0.0, 0.0
            else:
                beta, Rp0, Rp1 = th[p], R[p, 0], R[p, 1]
                ep = e0[p]
                for m in range(n[p]):
                    pa0 += S[i, 0, m] * qb[ep + m]
                    pa1 += S[i, 1, m] * qb[ep + m]
                    beta += Psi[i, m] * qb[ep + m]
            # the attachment point in the parent frame, rotated by the parent's angle
            thp = th[p] if p >= 0 else 0.0
            ct, st = np.cos(thp), np.sin(thp)
            P0 = Rp0 + ct * pa0 - st * pa1
            P1 = Rp1 + st * pa0 + ct * pa1
            if prismatic[i]:
                th[i] = beta + angle[i]
                R[i, 0] = P0 + np.cos(beta + axis[i]) * qb[i]
                R[i, 1] = P1 + np.sin(beta + axis[i]) * qb[i]
            else:
                th[i] = beta + angle[i] + qb[i]
                R[i, 0], R[i, 1] = P0, P1
        x0, x1 = p0[0], p0[1]
        e = e0[body]
        for m in range(n[body]):
            x0 += Sp[0, m] * qb[e + m]
            x1 += Sp[1, m] * qb[e + m]
        ct, st = np.cos(th[body]), np.sin(th[body])
        out[b, 0] = R[body, 0] + ct * x0 - st * x1
        out[b, 1] = R[body, 1] + st * x0 + ct * x1
